//! Refinement of a functional map: ICP (Ovsjanikov et al. 2012; spec §2.6) and ZoomOut
//! (Melzi et al. 2019; spec §2.7).
//!
//! Direction convention: `C_12` (k2 × k1) transfers functions from shape 1 to shape 2, the
//! point maps `T_21` go from vertices of shape 2 to vertices of shape 1.
//!
//! * **ICP** alternates `T_21 ← NN(Φ2, Φ1 C_12ᵀ)` ([`crate::fmap_to_p2p`]),
//!   `C' ← Φ2ᵀ A2 Π_21 Φ1` ([`crate::p2p_to_fmap`]) and the orthogonal projection
//!   `C_12 ← U I Vᵀ` of the SVD `C' = U Σ Vᵀ` (the closest matrix with orthonormal rows or
//!   columns). It decreases `‖Π_21 Φ1 C_12ᵀ − Φ2‖²_F` over point maps and orthogonal C, and
//!   stops after `max_iterations` or when `max |ΔC| ≤ tol`.
//! * **ZoomOut** grows a square map from k0 to `k_max` by `step`: at size k,
//!   `T_21 ← NN(Φ2[:, :k], Φ1[:, :k] C_12ᵀ)`, then `C_12 ← Φ2[:, :k']ᵀ A2 Π_21 Φ1[:, :k']` with
//!   `k' = min(k + step, k_max)`; finally `T_21 ← NN` at `k_max`. It is half-quadratic splitting
//!   of `Σ_k (1/k) ‖C_kᵀ C_k − I‖²_F` over maps that come from point maps (ZoomOut §4.4),
//!   whose value at each step is reported.

use faer::Mat;

use crate::convert::{fmap_to_p2p_neighbors, gathered_product};
use crate::{Error, FunctionalMap, P2pMethod, PointMap, Result, ShapeBasis};

/// Options of [`icp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpConfig {
    /// Maximum number of iterations (default 10, as pyFM).
    pub max_iterations: usize,
    /// Stop when `max_ij |C_new − C_old|_ij ≤ tol` (default `1e-10`, as pyFM). Must be ≥ 0.
    pub tol: f64,
    /// The point-map conversion of each step (default [`P2pMethod::Standard`]).
    pub method: P2pMethod,
}

impl Default for IcpConfig {
    fn default() -> Self {
        Self { max_iterations: 10, tol: 1e-10, method: P2pMethod::Standard }
    }
}

/// One ICP iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IcpIteration {
    /// `(1/n2) Σ_y ‖emb1(T_21(y)) − emb2(y)‖²`, the mean squared embedding distance of this
    /// step's nearest-neighbour map (the energy ICP decreases).
    pub energy: f64,
    /// `max_ij |C_new − C_old|`.
    pub change: f64,
}

/// The report of [`icp`].
#[derive(Clone, Debug, PartialEq)]
pub struct IcpInfo {
    /// One entry per iteration run.
    pub iterations: Vec<IcpIteration>,
    /// Whether the change fell below `tol` (otherwise `max_iterations` was reached).
    pub converged: bool,
    /// The mean squared embedding distance of the returned point map.
    pub final_energy: f64,
}

/// ICP refinement of `C_12` (k2 × k1; shape 1 → shape 2 for functions) with the A2-weighted
/// conversion. Returns the refined `C_12` (same size, orthonormal rows or columns), its point
/// map `T_21` (shape 2 → shape 1) and the per-iteration energies.
///
/// # Errors
/// [`Error::BasisTooSmall`] when a basis has fewer functions than `C_12` needs,
/// [`Error::InvalidParameter`] for a negative or NaN `tol`, [`Error::Factorization`] if an
/// SVD fails.
pub fn icp(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    config: &IcpConfig,
) -> Result<(FunctionalMap, PointMap, IcpInfo)> {
    if config.tol.is_nan() || config.tol < 0.0 {
        return Err(Error::InvalidParameter { name: "tol", value: config.tol, expected: "a value ≥ 0" });
    }
    let (k2, k1) = (C_12.k2(), C_12.k1());
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let A2Phi2 = basis2.mass_times(Phi2);
    icp_iterate(C_12, basis1, basis2, config, |C| {
        let nn = fmap_to_p2p_neighbors(C, basis1, basis2, config.method)?;
        Ok((mean(&nn.sq_dist), gathered_product(A2Phi2.as_ref(), Phi1, &nn.index)))
    })
}

/// The ICP loop shared by [`icp`] and [`icp_sampled`]: `step(C)` returns the energy of C's
/// nearest-neighbour map and the (unprojected) map fitted to it; the projection onto
/// orthonormal maps, the stopping rule and the final dense point map are common.
fn icp_iterate(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    config: &IcpConfig,
    mut step: impl FnMut(faer::MatRef<'_, f64>) -> Result<(f64, Mat<f64>)>,
) -> Result<(FunctionalMap, PointMap, IcpInfo)> {
    let mut C = C_12.C_12().to_owned();
    let mut iterations = Vec::new();
    let mut converged = false;
    for _ in 0..config.max_iterations {
        let (energy, Cp) = step(C.as_ref())?;
        let C_new = orthogonal_projection(&Cp)?;
        let change = max_abs_diff(&C_new, &C);
        C = C_new;
        iterations.push(IcpIteration { energy, change });
        if change <= config.tol {
            converged = true;
            break;
        }
    }
    let nn = fmap_to_p2p_neighbors(C.as_ref(), basis1, basis2, config.method)?;
    let info = IcpInfo { iterations, converged, final_energy: mean(&nn.sq_dist) };
    Ok((FunctionalMap::new(C)?, PointMap::new(nn.index, basis1.n_vertices())?, info))
}

/// Options of [`zoomout`], [`zoomout_rectangular`] and [`zoomout_sampled`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZoomOutConfig {
    /// The final number of columns `k1_max` of the map (basis functions of shape 1; default
    /// 100). Basis 1 needs at least that many functions; must be at least the initial k1.
    pub k_max: usize,
    /// Growth of k1 per iteration (default 1, "always a safe choice" per ZoomOut; 2–5 also
    /// work). Must be ≥ 1.
    pub step: usize,
    /// The point-map conversion of each step (default [`P2pMethod::Standard`], as ZoomOut).
    pub method: P2pMethod,
}

impl Default for ZoomOutConfig {
    fn default() -> Self {
        Self { k_max: 100, step: 1, method: P2pMethod::Standard }
    }
}

/// The sizes of shape 2 for [`zoomout_rectangular`]: the rows of `C_12` grow from the initial
/// k2 by `step2` up to `k2_max`, independently of the columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RectangularZoomOut {
    /// Final number of rows (basis functions of shape 2); at least the initial k2.
    pub k2_max: usize,
    /// Growth of k2 per iteration; at least 1.
    pub step2: usize,
}

/// One ZoomOut iteration (from size `k` to the next size).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ZoomOutIteration {
    /// The size k of the map converted to a point map in this iteration.
    pub k: usize,
    /// `(1/n2) Σ_y ‖Φ1(T_21(y)) C_kᵀ − Φ2(y)‖²` over the first k functions: the
    /// nearest-neighbour energy at size k.
    pub nn_energy: f64,
    /// `(1/k') ‖C_{k'}ᵀ C_{k'} − I‖²_F` of the map of size `k'` built in this iteration, the
    /// ZoomOut energy term at that size (0 for an isometry).
    pub orthogonality_defect: f64,
    /// Number of vertices of shape 2 whose image changed from the previous iteration's point
    /// map (n2 in the first iteration).
    pub changed_vertices: usize,
}

/// The report of [`zoomout`].
#[derive(Clone, Debug, PartialEq)]
pub struct ZoomOutInfo {
    /// One entry per growth step.
    pub iterations: Vec<ZoomOutIteration>,
    /// The nearest-neighbour energy of the returned point map at `k_max`.
    pub final_energy: f64,
}

/// ZoomOut refinement of `C_12` (k2 × k1; shape 1 → shape 2 for functions) up to
/// `k_max × k_max`, with the A2-weighted conversion. Returns the final `C_12`, its point map
/// `T_21` (shape 2 → shape 1) and the per-iteration report.
///
/// Both sizes grow by `step` (each clamped at `k_max`) until both reach `k_max`; with
/// `k_max` equal to the initial sizes it is a single conversion to a point map. For a
/// rectangular final map see [`zoomout_rectangular`].
///
/// # Errors
/// [`Error::InvalidParameter`] for `step = 0` or `k_max` below an initial size,
/// [`Error::BasisTooSmall`] when a basis has fewer than `k_max` functions.
pub fn zoomout(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    config: &ZoomOutConfig,
) -> Result<(FunctionalMap, PointMap, ZoomOutInfo)> {
    let schedule = Schedule::new(C_12, config, None)?;
    zoomout_with(C_12, basis1, basis2, config, &schedule)
}

/// Rectangular ZoomOut (k1 ≠ k2, e.g. for partial shapes, ZoomOut §5.2.5): the columns grow
/// by `config.step` up to `config.k_max`, the rows by `rect.step2` up to `rect.k2_max`, each
/// clamped at its maximum, until both are reached. Otherwise as [`zoomout`].
///
/// # Errors
/// As [`zoomout`]; [`Error::InvalidParameter`] for `step2 = 0` or `k2_max` below the initial
/// k2.
pub fn zoomout_rectangular(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    config: &ZoomOutConfig,
    rect: &RectangularZoomOut,
) -> Result<(FunctionalMap, PointMap, ZoomOutInfo)> {
    let schedule = Schedule::new(C_12, config, Some(rect))?;
    zoomout_with(C_12, basis1, basis2, config, &schedule)
}

fn zoomout_with(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    config: &ZoomOutConfig,
    schedule: &Schedule,
) -> Result<(FunctionalMap, PointMap, ZoomOutInfo)> {
    let Phi1 = basis1.leading(schedule.k1_max, 1)?;
    let Phi2 = basis2.leading(schedule.k2_max, 2)?;
    let A2Phi2 = basis2.mass_times(Phi2);
    let mut C = C_12.C_12().to_owned();
    let mut previous: Option<Vec<u32>> = None;
    let mut iterations = Vec::new();
    let (mut k1, mut k2) = (C_12.k1(), C_12.k2());
    while let Some((n1, n2)) = schedule.next(k1, k2) {
        let nn = fmap_to_p2p_neighbors(C.as_ref(), basis1, basis2, config.method)?;
        C = gathered_product(A2Phi2.as_ref().subcols(0, n2), Phi1.subcols(0, n1), &nn.index);
        let changed_vertices = match &previous {
            Some(p) => p.iter().zip(&nn.index).filter(|(a, b)| a != b).count(),
            None => nn.index.len(),
        };
        iterations.push(ZoomOutIteration {
            k: k1,
            nn_energy: mean(&nn.sq_dist),
            orthogonality_defect: orthogonality_defect(&C),
            changed_vertices,
        });
        previous = Some(nn.index);
        (k1, k2) = (n1, n2);
    }
    let nn = fmap_to_p2p_neighbors(C.as_ref(), basis1, basis2, config.method)?;
    let info = ZoomOutInfo { iterations, final_energy: mean(&nn.sq_dist) };
    Ok((FunctionalMap::new(C)?, PointMap::new(nn.index, basis1.n_vertices())?, info))
}

/// Fast (sub-sampled) ZoomOut (ZoomOut §4.2.2): every iteration uses only the sampled
/// vertices, `samples1` of shape 1 and `samples2` of shape 2 (e.g. from
/// [`crate::farthest_point_sampling`]; ZoomOut uses ~100–500 samples):
///
/// ```text
/// T_21(y) = argmin_{x ∈ samples1} ‖Φ1[x, :k1] C_12ᵀ − Φ2[y, :k2]‖     for y ∈ samples2,
/// C_12    = argmin_C ‖Φ2[samples2, :k2'] C − Φ1[T_21(samples2), :k1']‖_F   (least squares)
/// ```
///
/// and only the final point map is computed densely, on all vertices (with the chosen
/// conversion). Cost per iteration `O(s1 s2 k + s2 k²)` instead of `O(n1 n2 k)`. The returned
/// info's energies are over the samples, except `final_energy` (all vertices).
///
/// # Errors
/// As [`zoomout`]; [`Error::SampleOutOfRange`] for a sample that is not a vertex,
/// [`Error::Empty`] for no sample, [`Error::TooFewSamples`] when `samples2` has fewer than
/// `k_max` vertices, [`Error::NotPositiveDefinite`] when the sampled basis is rank deficient.
pub fn zoomout_sampled(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    samples1: &[u32],
    samples2: &[u32],
    config: &ZoomOutConfig,
) -> Result<(FunctionalMap, PointMap, ZoomOutInfo)> {
    let schedule = Schedule::new(C_12, config, None)?;
    let (S1, S2) = sampled_bases(basis1, basis2, samples1, samples2, schedule.k1_max, schedule.k2_max)?;
    let lstsq = SampledLstsq::new(S2.as_ref());
    let n1 = basis1.n_vertices();
    let mut C = C_12.C_12().to_owned();
    let mut previous: Option<Vec<u32>> = None;
    let mut iterations = Vec::new();
    let (mut k1, mut k2) = (C_12.k1(), C_12.k2());
    while let Some((m1, m2)) = schedule.next(k1, k2) {
        let nn = sampled_neighbors(C.as_ref(), S1.as_ref(), S2.as_ref(), config.method)?;
        C = lstsq.solve(S1.as_ref(), &nn.index, m1, m2)?;
        let changed_vertices = match &previous {
            Some(p) => p.iter().zip(&nn.index).filter(|(a, b)| a != b).count(),
            None => nn.index.len(),
        };
        iterations.push(ZoomOutIteration {
            k: k1,
            nn_energy: mean(&nn.sq_dist),
            orthogonality_defect: orthogonality_defect(&C),
            changed_vertices,
        });
        previous = Some(nn.index);
        (k1, k2) = (m1, m2);
    }
    let nn = fmap_to_p2p_neighbors(C.as_ref(), basis1, basis2, config.method)?;
    let info = ZoomOutInfo { iterations, final_energy: mean(&nn.sq_dist) };
    Ok((FunctionalMap::new(C)?, PointMap::new(nn.index, n1)?, info))
}

/// Fast (sub-sampled) ICP: the iterations of [`icp`] on the sampled vertices only, as
/// [`zoomout_sampled`] does for ZoomOut, at the fixed size of `C_12`:
///
/// ```text
/// T_21(y) = argmin_{x ∈ samples1} ‖Φ1[x, :k1] C_12ᵀ − Φ2[y, :k2]‖     for y ∈ samples2,
/// C_12    = orth( argmin_C ‖Φ2[samples2, :k2] C − Φ1[T_21(samples2), :k1]‖_F )
/// ```
///
/// (`orth`: the nearest matrix with orthonormal columns or rows, as in [`icp`]); only the final
/// point map is dense. Cost per iteration `O(s1 s2 k + s2 k²)` instead of `O(n1 n2 k)`; the
/// energies of the info are over the samples, except `final_energy` (all vertices).
///
/// # Errors
/// As [`icp`]; [`Error::SampleOutOfRange`], [`Error::Empty`], [`Error::TooFewSamples`] (fewer
/// than k2 samples of shape 2) and [`Error::NotPositiveDefinite`] as [`zoomout_sampled`].
pub fn icp_sampled(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    samples1: &[u32],
    samples2: &[u32],
    config: &IcpConfig,
) -> Result<(FunctionalMap, PointMap, IcpInfo)> {
    if config.tol.is_nan() || config.tol < 0.0 {
        return Err(Error::InvalidParameter { name: "tol", value: config.tol, expected: "a value ≥ 0" });
    }
    let (k2, k1) = (C_12.k2(), C_12.k1());
    let (S1, S2) = sampled_bases(basis1, basis2, samples1, samples2, k1, k2)?;
    let lstsq = SampledLstsq::new(S2.as_ref());
    icp_iterate(C_12, basis1, basis2, config, |C| {
        let nn = sampled_neighbors(C, S1.as_ref(), S2.as_ref(), config.method)?;
        Ok((mean(&nn.sq_dist), lstsq.solve(S1.as_ref(), &nn.index, k1, k2)?))
    })
}

/// The rows of the samples of the leading `k1` / `k2` basis functions (`S1`, `S2`), after
/// checking the sample sets (non-empty, vertices of their shape, at least `k2` of shape 2 so
/// that the sampled least squares are determined).
fn sampled_bases(
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    samples1: &[u32],
    samples2: &[u32],
    k1: usize,
    k2: usize,
) -> Result<(Mat<f64>, Mat<f64>)> {
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    for (samples, n) in [(samples1, basis1.n_vertices()), (samples2, basis2.n_vertices())] {
        if samples.is_empty() {
            return Err(Error::Empty { what: "sample set" });
        }
        if let Some(&sample) = samples.iter().find(|&&v| v as usize >= n) {
            return Err(Error::SampleOutOfRange { sample, n2: n });
        }
    }
    if samples2.len() < k2 {
        return Err(Error::TooFewSamples { samples: samples2.len(), k2 });
    }
    let S1 = Mat::from_fn(samples1.len(), k1, |r, j| Phi1[(samples1[r] as usize, j)]);
    let S2 = Mat::from_fn(samples2.len(), k2, |r, j| Phi2[(samples2[r] as usize, j)]);
    Ok((S1, S2))
}

/// Nearest neighbours between sampled embeddings (indices into the sample list of shape 1).
fn sampled_neighbors(
    C: faer::MatRef<'_, f64>,
    S1: faer::MatRef<'_, f64>,
    S2: faer::MatRef<'_, f64>,
    method: P2pMethod,
) -> Result<crate::nn::Neighbors> {
    let (k2, k1) = C.shape();
    let (B1, B2) = (S1.subcols(0, k1), S2.subcols(0, k2));
    match method {
        P2pMethod::Standard => crate::nn::nearest_neighbors(B2, (B1 * C.transpose()).as_ref()),
        P2pMethod::Adjoint => crate::nn::nearest_neighbors((B2 * C).as_ref(), B1),
    }
}

/// The sampled least squares `argmin_C ‖S2[:, :m2] C − S1[T, :m1]‖_F` (m2 × m1) of the fast
/// ICP and ZoomOut iterations, for any leading block `m2` of the sampled basis `S2`.
///
/// One thin QR `S2 = Q R` serves every iteration: Householder QR treats the columns in order,
/// so `Q[:, :m2] R[:m2, :m2]` is the QR of the leading `m2` columns, and the solution is
/// `R[:m2, :m2]⁻¹ Q[:, :m2]ᵀ S1[T, :m1]` (a GEMM and a triangular solve per iteration instead
/// of a factorisation).
struct SampledLstsq {
    Q: Mat<f64>,
    R: Mat<f64>,
}

impl SampledLstsq {
    fn new(S2: faer::MatRef<'_, f64>) -> Self {
        let qr = S2.qr();
        Self { Q: qr.compute_thin_Q(), R: qr.thin_R().to_owned() }
    }

    /// # Errors
    /// [`Error::NotPositiveDefinite`] when `S2[:, :m2]` is numerically rank deficient.
    fn solve(&self, S1: faer::MatRef<'_, f64>, T: &[u32], m1: usize, m2: usize) -> Result<Mat<f64>> {
        use faer::linalg::matmul::matmul;
        use faer::linalg::triangular_solve::solve_upper_triangular_in_place;
        let R = self.R.as_ref().submatrix(0, 0, m2, m2);
        let r_max = (0..m2).map(|i| R[(i, i)].abs()).fold(0.0_f64, f64::max);
        let tol = r_max * f64::EPSILON * T.len() as f64;
        if let Some(row) = (0..m2).find(|&i| R[(i, i)].is_nan() || R[(i, i)].abs() <= tol) {
            return Err(Error::NotPositiveDefinite {
                what: "sampled basis Phi2[samples, :] (rank deficient)",
                row,
            });
        }
        let rhs = Mat::from_fn(T.len(), m1, |r, j| S1[(T[r] as usize, j)]);
        let mut X = Mat::<f64>::zeros(m2, m1);
        let Q = self.Q.as_ref().subcols(0, m2);
        matmul(X.as_mut(), faer::Accum::Replace, Q.transpose(), rhs.as_ref(), 1.0, faer::Par::Seq);
        solve_upper_triangular_in_place(R, X.as_mut(), faer::Par::Seq);
        Ok(X)
    }
}

/// The ZoomOut size schedule: (k1, k2) grow by (step, step2) up to (k1_max, k2_max).
struct Schedule {
    k1_max: usize,
    k2_max: usize,
    step1: usize,
    step2: usize,
}

impl Schedule {
    fn new(C_12: &FunctionalMap, config: &ZoomOutConfig, rect: Option<&RectangularZoomOut>) -> Result<Self> {
        let step2 = rect.map_or(config.step, |r| r.step2);
        if config.step == 0 {
            return Err(Error::InvalidParameter { name: "step", value: 0.0, expected: "a step ≥ 1" });
        }
        if step2 == 0 {
            return Err(Error::InvalidParameter { name: "step2", value: 0.0, expected: "a step ≥ 1" });
        }
        let k2_max = rect.map_or(config.k_max, |r| r.k2_max);
        if config.k_max < C_12.k1() {
            return Err(Error::InvalidParameter {
                name: "k_max",
                value: config.k_max as f64,
                expected: "at least the size k1 of the initial map",
            });
        }
        if k2_max < C_12.k2() {
            return Err(Error::InvalidParameter {
                name: "k2_max",
                value: k2_max as f64,
                expected: "at least the size k2 of the initial map",
            });
        }
        Ok(Self { k1_max: config.k_max, k2_max, step1: config.step, step2 })
    }

    /// The sizes after (k1, k2), or `None` when both are at their maximum.
    fn next(&self, k1: usize, k2: usize) -> Option<(usize, usize)> {
        if k1 >= self.k1_max && k2 >= self.k2_max {
            return None;
        }
        Some(((k1 + self.step1).min(self.k1_max), (k2 + self.step2).min(self.k2_max)))
    }
}

/// `U Vᵀ` from the thin SVD `C = U Σ Vᵀ`: the nearest matrix (Frobenius) with orthonormal
/// columns (k2 ≥ k1) or rows (k2 < k1).
pub(crate) fn orthogonal_projection(C: &Mat<f64>) -> Result<Mat<f64>> {
    let svd = C.thin_svd().map_err(|_| Error::Factorization { what: "SVD of the functional map" })?;
    Ok(svd.U() * svd.V().transpose())
}

/// `(1/k1) ‖Cᵀ C − I‖²_F` for a k2 × k1 matrix C.
fn orthogonality_defect(C: &Mat<f64>) -> f64 {
    let CtC = C.transpose() * C;
    let k = CtC.nrows();
    let mut s = 0.0;
    for j in 0..k {
        for i in 0..k {
            let e = CtC[(i, j)] - if i == j { 1.0 } else { 0.0 };
            s += e * e;
        }
    }
    s / k as f64
}

fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
    let mut m = 0.0_f64;
    for j in 0..a.ncols() {
        for i in 0..a.nrows() {
            m = m.max((a[(i, j)] - b[(i, j)]).abs());
        }
    }
    m
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use faer::linalg::solvers::SolveLstsqCore;

    /// Every leading block solved from the one factorisation equals its own least-squares
    /// solution (a QR of just those columns), and a rank-deficient block is refused.
    #[test]
    fn one_factorisation_solves_every_leading_block() {
        let mut state = 7_u64;
        let mut rand = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (s, k2, n1, k1) = (60, 12, 40, 9);
        let S2 = Mat::from_fn(s, k2, |_, _| rand());
        let S1 = Mat::from_fn(n1, k1, |_, _| rand());
        let T: Vec<u32> = (0..s).map(|r| ((r * 7) % n1) as u32).collect();
        let lstsq = SampledLstsq::new(S2.as_ref());
        for (m1, m2) in [(3, 4), (9, 12), (5, 7), (9, 1)] {
            let X = lstsq.solve(S1.as_ref(), &T, m1, m2).unwrap();
            let B = S2.as_ref().subcols(0, m2).to_owned();
            let mut rhs = Mat::from_fn(s, m1, |r, j| S1[(T[r] as usize, j)]);
            B.qr().solve_lstsq_in_place_with_conj(faer::Conj::No, rhs.as_mut());
            let diff = (0..m2)
                .flat_map(|i| (0..m1).map(move |j| (i, j)))
                .map(|(i, j)| (X[(i, j)] - rhs[(i, j)]).abs())
                .fold(0.0_f64, f64::max);
            assert!(diff < 1e-12, "m1 {m1} m2 {m2}: {diff:e}");
        }
        let mut deficient = S2.clone();
        for r in 0..s {
            deficient[(r, 5)] = 2.0 * deficient[(r, 1)];
        }
        let lstsq = SampledLstsq::new(deficient.as_ref());
        assert!(lstsq.solve(S1.as_ref(), &T, 3, 5).is_ok());
        assert!(matches!(lstsq.solve(S1.as_ref(), &T, 3, 6), Err(Error::NotPositiveDefinite { row: 5, .. })));
    }
}
