//! Matrix-free LSQR (Paige and Saunders 1982) with a diagonal right preconditioner, for the
//! truncated recovery systems whose matrices are never formed (spec §3.4 "Scale").

/// A linear map given by its products with vectors and with its transpose.
pub(crate) trait LinOp: Sync {
    /// Number of rows.
    fn nrows(&self) -> usize;
    /// Number of columns.
    fn ncols(&self) -> usize;
    /// `y = A x`.
    fn apply(&self, x: &[f64]) -> Vec<f64>;
    /// `x = Aᵀ y`.
    fn apply_t(&self, y: &[f64]) -> Vec<f64>;
}

/// Report of an LSQR run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LsqrInfo {
    /// Iterations performed.
    pub iterations: usize,
    /// Whether the stopping test was met before the iteration cap.
    pub converged: bool,
    /// Final `‖A x − b‖`.
    pub residual_norm: f64,
    /// Final `‖Aᵀ(A x − b)‖ / (‖A‖ ‖A x − b‖)` (LSQR's estimate).
    pub normal_residual: f64,
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Solves `min ‖A x − b‖` from x = 0 with right preconditioner `diag(d)` (x = d ⊙ y), stopping
/// when `‖Aᵀ r‖ ≤ atol ‖A‖ ‖r‖` or `‖r‖ ≤ btol ‖b‖`.
pub(crate) fn lsqr(
    A: &dyn LinOp,
    b: &[f64],
    d: &[f64],
    atol: f64,
    btol: f64,
    max_iter: usize,
) -> (Vec<f64>, LsqrInfo) {
    let n = A.ncols();
    debug_assert_eq!(b.len(), A.nrows());
    let scaled = |y: &[f64]| -> Vec<f64> { y.iter().zip(d).map(|(a, b)| a * b).collect() };
    let mut x = vec![0.0; n];
    let mut u = b.to_vec();
    let mut beta = norm(&u);
    let bnorm = beta;
    let mut info = LsqrInfo::default();
    if beta == 0.0 {
        info.converged = true;
        return (x, info);
    }
    u.iter_mut().for_each(|v| *v /= beta);
    let mut v = scaled(&A.apply_t(&u));
    let mut alpha = norm(&v);
    if alpha == 0.0 {
        info.converged = true;
        info.residual_norm = bnorm;
        return (x, info);
    }
    v.iter_mut().for_each(|x| *x /= alpha);
    let mut w = v.clone();
    let mut y = vec![0.0; n];
    let (mut phibar, mut rhobar) = (beta, alpha);
    let mut anorm_sq = 0.0;
    for it in 0..max_iter {
        // Bidiagonalisation.
        let Av = A.apply(&scaled(&v));
        for (ui, ai) in u.iter_mut().zip(&Av) {
            *ui = ai - alpha * *ui;
        }
        beta = norm(&u);
        if beta > 0.0 {
            u.iter_mut().for_each(|x| *x /= beta);
            let Atu = scaled(&A.apply_t(&u));
            for (vi, ai) in v.iter_mut().zip(&Atu) {
                *vi = ai - beta * *vi;
            }
            alpha = norm(&v);
            if alpha > 0.0 {
                v.iter_mut().for_each(|x| *x /= alpha);
            }
        }
        anorm_sq += alpha * alpha + beta * beta;
        // Plane rotation.
        let rho = (rhobar * rhobar + beta * beta).sqrt();
        let (c, s) = (rhobar / rho, beta / rho);
        let theta = s * alpha;
        rhobar = -c * alpha;
        let phi = c * phibar;
        phibar *= s;
        for i in 0..n {
            y[i] += (phi / rho) * w[i];
            w[i] = v[i] - (theta / rho) * w[i];
        }
        info.iterations = it + 1;
        info.residual_norm = phibar;
        let arnorm = phibar * alpha * c.abs();
        let anorm = anorm_sq.sqrt();
        info.normal_residual = if phibar > 0.0 { arnorm / (anorm * phibar) } else { 0.0 };
        if phibar <= btol * bnorm || info.normal_residual <= atol || alpha == 0.0 || beta == 0.0 {
            info.converged = true;
            break;
        }
    }
    for i in 0..n {
        x[i] = y[i] * d[i];
    }
    (x, info)
}
