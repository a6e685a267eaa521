//! Learning the descriptor weights `w` on the simplex `Δ = {w ≥ 0, Σ w = 1}` from training
//! pairs with ground truth (spec §4.3).
//!
//! * **Objective**: `L(w) = (1/m) Σ_i ‖C_i(w) − X_i‖²_F + ρ ‖w‖²` with the exact adjoint
//!   gradient of [`crate::loss_and_gradient`].
//! * **Optimiser**: projected gradient `w ← Π_Δ(w − α ∇L)` (Euclidean projection onto the
//!   simplex by sorting, Duchi et al. 2008), or mirror descent / exponentiated gradient
//!   `w ← w ⊙ exp(−α ∇L) / Σ(…)`; both with Armijo backtracking
//!   `L(w⁺) ≤ L(w) + 10⁻⁴ ∇L·(w⁺ − w)` (the step halves on failure and doubles after a success).
//!   Stop after `max_iterations` or when the relative decrease over one step is below `tol`.
//! * **Restarts**: start 0 is the uniform weight (or the convex surrogate's minimiser), the
//!   others mix the uniform weight with a Dirichlet(1) draw from a fixed-seed generator; the
//!   lowest final loss wins (the earliest on ties).
//! * **Convex surrogate** (optional initialiser): require the ground truth to satisfy the
//!   weighted normal equations, `S(w) = Σ_{i,r} ‖H_{i,r}(w) x*_{i,r} − b_{i,r}(w)‖²`. The
//!   residual `P1' Ω u_{i,r} + (μ M_r + ε) ⊙ x*_{i,r}` with `u = P1ᵀ X[r, :]ᵀ − P2[r, :]ᵀ` is
//!   affine in w, so `S(w) = wᵀ Q w + 2 gᵀ w + const` with
//!   `Q = (P1'ᵀ P1') ⊙ (Uᵀ U)` summed over pairs (U = X P1 − P2, k2 × p); it is minimised on Δ
//!   by projected gradient with step `1/(2 ‖Q‖_F)`.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};

use crate::weighted::{PairProblem, WeightedConfig, loss_and_gradient};
use crate::{Error, Result};

/// The optimiser of [`train`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Optimizer {
    /// Euclidean projected gradient onto the simplex.
    #[default]
    ProjectedGradient,
    /// Exponentiated gradient (mirror descent with the entropy).
    MirrorDescent,
}

/// Options of [`train`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainConfig {
    /// The weighted map's parameters.
    pub weighted: WeightedConfig,
    /// `ρ` of the smoothness regulariser `ρ ‖w‖²` (default 0).
    pub rho: f64,
    /// The optimiser (default projected gradient).
    pub optimizer: Optimizer,
    /// Iterations per restart (default 300).
    pub max_iterations: usize,
    /// Stop when `(L_old − L_new) / L_old < tol` (default `1e-6`).
    pub tol: f64,
    /// Number of starts, the first one uniform or surrogate (default 3).
    pub restarts: usize,
    /// Start the first run at the convex surrogate's minimiser (default true).
    pub surrogate_init: bool,
    /// Seed of the restarts' generator (default 1).
    pub seed: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            weighted: WeightedConfig::default(),
            rho: 0.0,
            optimizer: Optimizer::ProjectedGradient,
            max_iterations: 300,
            tol: 1e-6,
            restarts: 3,
            surrogate_init: true,
            seed: 1,
        }
    }
}

/// One optimisation run.
#[derive(Clone, Debug, PartialEq)]
pub struct RestartInfo {
    /// The starting weights.
    pub start: Vec<f64>,
    /// `L(w)` at the start and after every iteration.
    pub loss_curve: Vec<f64>,
    /// The final weights.
    pub weights: Vec<f64>,
    /// Loss evaluations spent (line-search trials included).
    pub evaluations: usize,
    /// Whether the relative decrease fell below `tol` (else the iteration limit was hit or the
    /// line search could not decrease the loss).
    pub converged: bool,
}

/// The report of [`train`].
#[derive(Clone, Debug, PartialEq)]
pub struct TrainInfo {
    /// One entry per restart.
    pub restarts: Vec<RestartInfo>,
    /// The index of the winning restart.
    pub best: usize,
    /// `L` at uniform weights.
    pub uniform_loss: f64,
    /// `L` at the learned weights.
    pub final_loss: f64,
    /// The convex surrogate's minimiser, when it was used.
    pub surrogate_weights: Option<Vec<f64>>,
}

/// Progress of [`train`], reported after every iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainProgress {
    /// The restart running.
    pub restart: usize,
    /// Its iteration.
    pub iteration: usize,
    /// The current loss.
    pub loss: f64,
}

/// Learns the weights (module docs); returns the best `w ∈ Δ` and the report.
///
/// # Errors
/// [`Error::Empty`] for no pair or no ground truth, [`Error::InvalidParameter`] for a negative
/// `rho` / `tol` or zero restarts; the errors of [`loss_and_gradient`].
pub fn train(pairs: &[PairProblem], config: &TrainConfig) -> Result<(Vec<f64>, TrainInfo)> {
    train_with_progress(pairs, config, &mut |_| {})
}

/// [`train`] calling `progress` after every iteration.
///
/// # Errors
/// As [`train`].
pub fn train_with_progress(
    pairs: &[PairProblem],
    config: &TrainConfig,
    progress: &mut dyn FnMut(TrainProgress),
) -> Result<(Vec<f64>, TrainInfo)> {
    for (name, value) in [("rho", config.rho), ("tol", config.tol)] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(Error::InvalidParameter { name, value, expected: "a finite value ≥ 0" });
        }
    }
    if config.restarts == 0 {
        return Err(Error::InvalidParameter { name: "restarts", value: 0.0, expected: "≥ 1" });
    }
    if pairs.is_empty() {
        return Err(Error::Empty { what: "training pairs" });
    }
    let p = pairs[0].n_descriptors();
    let uniform = vec![1.0 / p as f64; p];
    let uniform_loss = loss_and_gradient(pairs, &uniform, &config.weighted, config.rho)?.loss;
    let surrogate_weights =
        if config.surrogate_init { Some(surrogate_minimiser(pairs, &config.weighted)?) } else { None };
    let mut rng = SplitMix64(config.seed);
    let mut restarts = Vec::with_capacity(config.restarts);
    for restart in 0..config.restarts {
        let start = if restart == 0 {
            surrogate_weights.clone().unwrap_or_else(|| uniform.clone())
        } else {
            let draw: Vec<f64> = (0..p).map(|_| -(1.0 - rng.next_f64()).ln()).collect();
            let s: f64 = draw.iter().sum();
            draw.iter().map(|d| 0.5 / p as f64 + 0.5 * d / s).collect()
        };
        restarts.push(run(pairs, config, start, restart, progress)?);
    }
    let best = (0..restarts.len())
        .min_by(|&a, &b| {
            let (la, lb) = (last(&restarts[a].loss_curve), last(&restarts[b].loss_curve));
            la.total_cmp(&lb).then(a.cmp(&b))
        })
        .unwrap_or(0);
    let weights = restarts[best].weights.clone();
    let final_loss = last(&restarts[best].loss_curve);
    Ok((weights, TrainInfo { restarts, best, uniform_loss, final_loss, surrogate_weights }))
}

fn last(v: &[f64]) -> f64 {
    v.last().copied().unwrap_or(f64::INFINITY)
}

fn run(
    pairs: &[PairProblem],
    config: &TrainConfig,
    start: Vec<f64>,
    restart: usize,
    progress: &mut dyn FnMut(TrainProgress),
) -> Result<RestartInfo> {
    let mut w = start.clone();
    let mut eval = loss_and_gradient(pairs, &w, &config.weighted, config.rho)?;
    let mut evaluations = 1;
    let mut loss_curve = vec![eval.loss];
    let gmax = eval.gradient.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
    let p = w.len() as f64;
    // First trial step: move the weights by about 1/p.
    let mut alpha = match config.optimizer {
        Optimizer::ProjectedGradient => {
            if gmax > 0.0 {
                1.0 / (p * gmax)
            } else {
                1.0
            }
        }
        Optimizer::MirrorDescent => {
            if gmax > 0.0 {
                1.0 / gmax
            } else {
                1.0
            }
        }
    };
    let mut converged = false;
    for iteration in 0..config.max_iterations {
        let mut accepted = None;
        for _ in 0..40 {
            let trial = step(&w, &eval.gradient, alpha, config.optimizer);
            let decrease: f64 = eval.gradient.iter().zip(&trial).zip(&w).map(|((g, a), b)| g * (a - b)).sum();
            if decrease >= 0.0 {
                // No descent direction at this step (a stationary point on the simplex).
                alpha *= 0.5;
                if alpha < 1e-300 {
                    break;
                }
                continue;
            }
            let e = loss_and_gradient(pairs, &trial, &config.weighted, config.rho)?;
            evaluations += 1;
            if e.loss <= eval.loss + 1e-4 * decrease {
                accepted = Some((trial, e));
                break;
            }
            alpha *= 0.5;
        }
        let Some((trial, e)) = accepted else {
            converged = true;
            break;
        };
        let old = eval.loss;
        w = trial;
        eval = e;
        loss_curve.push(eval.loss);
        progress(TrainProgress { restart, iteration, loss: eval.loss });
        alpha *= 2.0;
        if old > 0.0 && (old - eval.loss) / old < config.tol {
            converged = true;
            break;
        }
    }
    Ok(RestartInfo { start, loss_curve, weights: w, evaluations, converged })
}

fn step(w: &[f64], g: &[f64], alpha: f64, optimizer: Optimizer) -> Vec<f64> {
    match optimizer {
        Optimizer::ProjectedGradient => {
            let v: Vec<f64> = w.iter().zip(g).map(|(a, b)| a - alpha * b).collect();
            project_simplex(&v)
        }
        Optimizer::MirrorDescent => {
            let gmin = g.iter().fold(f64::INFINITY, |m, &x| m.min(x));
            let u: Vec<f64> = w.iter().zip(g).map(|(a, b)| a * (-alpha * (b - gmin)).exp()).collect();
            let s: f64 = u.iter().sum();
            if s > 0.0 && s.is_finite() { u.iter().map(|x| x / s).collect() } else { w.to_vec() }
        }
    }
}

/// The Euclidean projection of `v` onto the simplex `{w ≥ 0, Σ w = 1}` (sort-based, exact).
#[must_use]
pub fn project_simplex(v: &[f64]) -> Vec<f64> {
    if v.is_empty() {
        return Vec::new();
    }
    let mut u = v.to_vec();
    u.sort_by(|a, b| b.total_cmp(a));
    let mut cumsum = 0.0;
    let mut theta = 0.0;
    for (j, &uj) in u.iter().enumerate() {
        cumsum += uj;
        let t = (cumsum - 1.0) / (j + 1) as f64;
        if uj - t > 0.0 {
            theta = t;
        }
    }
    v.iter().map(|&x| (x - theta).max(0.0)).collect()
}

/// The minimiser on the simplex of the convex surrogate of the module docs.
///
/// # Errors
/// [`Error::Empty`] for no pair or a pair without ground truth.
pub fn surrogate_minimiser(pairs: &[PairProblem], config: &WeightedConfig) -> Result<Vec<f64>> {
    if pairs.is_empty() {
        return Err(Error::Empty { what: "training pairs" });
    }
    let p = pairs[0].n_descriptors();
    let mut Q = Mat::<f64>::zeros(p, p);
    let mut g = vec![0.0; p];
    for pair in pairs {
        let X = pair.X.as_ref().ok_or(Error::Empty { what: "ground truth of a training pair" })?;
        if pair.n_descriptors() != p {
            return Err(Error::SizeMismatch {
                what: "descriptors of a pair",
                expected: p,
                found: pair.n_descriptors(),
            });
        }
        let (k1, k2) = (pair.k1(), pair.k2());
        if k1 < 2 {
            continue;
        }
        let m = k1 - 1;
        let P1f = pair.P1.as_ref().subrows(1, m);
        // U = X P1 − P2 (k2 × p): row r is u_rᵀ.
        let mut U = Mat::<f64>::zeros(k2, p);
        matmul(U.as_mut(), Accum::Replace, X.as_ref(), pair.P1.as_ref(), 1.0, Par::Seq);
        U -= &pair.P2;
        let mut UtU = Mat::<f64>::zeros(p, p);
        matmul(UtU.as_mut(), Accum::Replace, U.transpose(), U.as_ref(), 1.0, Par::Seq);
        let mut PtP = Mat::<f64>::zeros(p, p);
        matmul(PtP.as_mut(), Accum::Replace, P1f.transpose(), P1f, 1.0, Par::Seq);
        let eps = pair_ridge(pair, config.ridge);
        // V (m × k2): v_r = (μ M_r + ε) ⊙ X[r, 2..].
        let V = Mat::from_fn(m, k2, |c, r| (config.mu * pair.mask[(r, c + 1)] + eps) * X[(r, c + 1)]);
        let mut PV = Mat::<f64>::zeros(p, k2);
        matmul(PV.as_mut(), Accum::Replace, P1f.transpose(), V.as_ref(), 1.0, Par::Seq);
        for b in 0..p {
            for a in 0..p {
                Q[(a, b)] += PtP[(a, b)] * UtU[(a, b)];
            }
            g[b] += (0..k2).map(|r| U[(r, b)] * PV[(b, r)]).sum::<f64>();
        }
    }
    let norm = (0..p).map(|j| Q.col(j).iter().map(|x| x * x).sum::<f64>()).sum::<f64>().sqrt();
    let mut w = vec![1.0 / p as f64; p];
    if norm == 0.0 {
        return Ok(w);
    }
    let step = 1.0 / (2.0 * norm);
    for _ in 0..2000 {
        let grad: Vec<f64> =
            (0..p).map(|a| 2.0 * ((0..p).map(|b| Q[(a, b)] * w[b]).sum::<f64>() + g[a])).collect();
        let v: Vec<f64> = w.iter().zip(&grad).map(|(x, d)| x - step * d).collect();
        let next = project_simplex(&v);
        let change = next.iter().zip(&w).fold(0.0_f64, |m, (a, b)| m.max((a - b).abs()));
        w = next;
        if change < 1e-12 {
            break;
        }
    }
    Ok(w)
}

/// `ε` at `Σ w = 1` for a pair (the ridge of [`crate::weighted`]).
fn pair_ridge(pair: &PairProblem, ridge: f64) -> f64 {
    let (k1, p) = (pair.k1(), pair.n_descriptors());
    let tr: f64 = (1..k1).map(|c| (0..p).map(|q| pair.P1[(c, q)].powi(2)).sum::<f64>()).sum();
    let mean = tr / (p as f64 * (k1 - 1).max(1) as f64);
    ridge * if mean > 0.0 { mean } else { 1.0 }
}

/// A small deterministic generator (SplitMix64) for the restarts.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}
