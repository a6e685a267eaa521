//! Levenberg–Marquardt for nonlinear least squares `min ½‖r(p)‖²` with matrix-free Jacobians:
//! each step solves `(JᵀJ + λ I) δ = −Jᵀ r` by conjugate gradients (no Jacobian is formed), and
//! λ follows Nielsen's update (decrease on good steps, doubling growth on rejected ones).
//! Rigid motions are in the null space of every Jacobian of this crate; the damping λ and CG
//! started from zero keep the steps orthogonal to them.

/// A residual and its Jacobian at one point.
pub(crate) trait Linearized {
    /// r(p).
    fn residual(&self) -> &[f64];
    /// J v.
    fn jv(&self, v: &[f64]) -> Vec<f64>;
    /// Jᵀ r.
    fn jtr(&self, r: &[f64]) -> Vec<f64>;
}

/// A symmetric positive definite metric P on the parameters: the LM damping is `λ δᵀPδ` and P
/// preconditions the inner CG.
pub(crate) trait Metric {
    /// P v.
    fn apply(&self, v: &[f64]) -> Vec<f64>;
    /// P⁻¹ v.
    fn solve(&self, v: &[f64]) -> Vec<f64>;
}

/// Options of the Levenberg–Marquardt solver.
#[derive(Clone, Copy, Debug)]
pub struct LmOptions {
    /// Maximum outer iterations (default 50).
    pub max_iterations: usize,
    /// Maximum CG iterations per step (default 200).
    pub max_cg: usize,
    /// CG relative tolerance (default 1e-10).
    pub cg_tol: f64,
    /// Stop when the relative cost decrease of an accepted step is below this (default 1e-14).
    pub ftol: f64,
    /// Stop when ‖Jᵀr‖ falls below `gtol` times its initial value (default 1e-12).
    pub gtol: f64,
    /// Initial damping relative to the estimated ‖J‖² (default 1e-4).
    pub lambda0: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self { max_iterations: 50, max_cg: 200, cg_tol: 1e-10, ftol: 1e-14, gtol: 1e-12, lambda0: 1e-4 }
    }
}

/// Report of a Levenberg–Marquardt run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LmInfo {
    /// Accepted plus rejected steps.
    pub iterations: usize,
    /// Total CG iterations.
    pub cg_iterations: usize,
    /// Residual evaluations (linearisations).
    pub evaluations: usize,
    /// ½‖r‖² at the start.
    pub initial_cost: f64,
    /// ½‖r‖² at the end.
    pub final_cost: f64,
    /// Whether a stopping test (ftol, gtol) was met before the iteration cap.
    pub converged: bool,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Preconditioned CG on `(JᵀJ + λP) δ = b` (P = I without a metric; preconditioner P⁻¹).
fn cg(
    lin: &dyn Linearized,
    metric: Option<&dyn Metric>,
    lambda: f64,
    b: &[f64],
    tol: f64,
    max_iter: usize,
) -> (Vec<f64>, usize) {
    let n = b.len();
    let precond = |r: &[f64]| metric.map_or_else(|| r.to_vec(), |m| m.solve(r));
    let mut x = vec![0.0; n];
    let mut r = b.to_vec();
    let b2 = dot(&r, &r);
    if b2 == 0.0 {
        return (x, 0);
    }
    let mut z = precond(&r);
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut it = 0;
    while it < max_iter && dot(&r, &r) > tol * tol * b2 {
        let Jp = lin.jv(&p);
        let mut Ap = lin.jtr(&Jp);
        let Pp = metric.map_or_else(|| p.clone(), |m| m.apply(&p));
        for i in 0..n {
            Ap[i] += lambda * Pp[i];
        }
        let pAp = dot(&p, &Ap);
        if !(pAp > 0.0) {
            break;
        }
        let alpha = rz / pAp;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * Ap[i];
        }
        z = precond(&r);
        let rz_new = dot(&r, &z);
        let beta = rz_new / rz;
        rz = rz_new;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
        it += 1;
    }
    (x, it)
}

/// Estimate of the largest μ of `JᵀJ v = μ P v` (‖J‖² in the metric P), the scale of the
/// initial damping: [`POWER_STEPS`] steps of the power iteration `v ← P⁻¹JᵀJ v` from a fixed
/// probe, so it is deterministic. A single Rayleigh quotient of a rough probe is not enough:
/// with a Sobolev metric a rough vector has a large P-norm and a small `‖Jv‖`, so it
/// underestimates the scale by orders of magnitude and the first steps are all rejected.
fn largest_curvature(lin: &dyn Linearized, metric: Option<&dyn Metric>, n: usize) -> f64 {
    let mut v: Vec<f64> = (0..n).map(|i| ((i * 7919 % 1013) as f64 / 1013.0) - 0.5).collect();
    let mut mu = 0.0f64;
    for _ in 0..POWER_STEPS {
        let Pv = metric.map_or_else(|| v.clone(), |m| m.apply(&v));
        let vPv = dot(&v, &Pv);
        if !(vPv > 0.0) {
            break;
        }
        let JtJv = lin.jtr(&lin.jv(&v));
        mu = mu.max(dot(&v, &JtJv) / vPv);
        let next = metric.map_or_else(|| JtJv.clone(), |m| m.solve(&JtJv));
        let norm = dot(&next, &next).sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            break;
        }
        v = next.into_iter().map(|x| x / norm).collect();
    }
    mu.max(f64::MIN_POSITIVE)
}

/// Power-iteration steps of the damping scale estimate.
const POWER_STEPS: usize = 8;

/// Minimises `½‖r(p)‖²` from `p0`; `linearize(p)` returns r and J at p, and `progress`
/// receives (iteration, cost) after each accepted step.
pub(crate) fn levenberg_marquardt<'a, L: Linearized + 'a>(
    p0: Vec<f64>,
    linearize: &dyn Fn(&[f64]) -> L,
    metric: Option<&dyn Metric>,
    options: &LmOptions,
    progress: &mut dyn FnMut(usize, f64),
) -> (Vec<f64>, LmInfo) {
    let mut p = p0;
    let mut lin = linearize(&p);
    let mut info = LmInfo { evaluations: 1, ..LmInfo::default() };
    let mut cost = 0.5 * dot(lin.residual(), lin.residual());
    info.initial_cost = cost;
    let jnorm2 = largest_curvature(&lin, metric, p.len());
    let mut lambda = options.lambda0 * jnorm2;
    let mut nu = 2.0;
    let g0 = {
        let g = lin.jtr(lin.residual());
        dot(&g, &g).sqrt()
    };
    for it in 0..options.max_iterations {
        info.iterations = it + 1;
        let g = lin.jtr(lin.residual());
        let gn = dot(&g, &g).sqrt();
        if cost == 0.0 || gn <= options.gtol * g0 {
            info.converged = true;
            break;
        }
        let b: Vec<f64> = g.iter().map(|v| -v).collect();
        let (delta, cgi) = cg(&lin, metric, lambda, &b, options.cg_tol, options.max_cg);
        info.cg_iterations += cgi;
        // Predicted decrease: −gᵀδ − ½ δᵀJᵀJδ.
        let Jd = lin.jv(&delta);
        let pred = -dot(&g, &delta) - 0.5 * dot(&Jd, &Jd);
        let p_new: Vec<f64> = p.iter().zip(&delta).map(|(a, b)| a + b).collect();
        let lin_new = linearize(&p_new);
        info.evaluations += 1;
        let cost_new = 0.5 * dot(lin_new.residual(), lin_new.residual());
        if cost_new.is_finite() && cost_new < cost {
            let rho = if pred > 0.0 { (cost - cost_new) / pred } else { 1.0 };
            let rel = (cost - cost_new) / cost;
            p = p_new;
            lin = lin_new;
            cost = cost_new;
            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            progress(it, cost);
            if rel <= options.ftol {
                info.converged = true;
                break;
            }
        } else {
            lambda *= nu;
            nu *= 2.0;
            if lambda > 1e16 * jnorm2 {
                info.converged = true;
                break;
            }
        }
    }
    info.final_cost = cost;
    (p, info)
}
