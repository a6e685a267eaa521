//! Conversions between point maps and functional maps.
//!
//! Direction convention: the point map `T_21` sends vertices of shape 2 to vertices of shape 1;
//! the functional map `C_12` (k2 × k1) sends coefficients of functions on shape 1 to
//! coefficients on shape 2 (the pull-back by `T_21`).
//!
//! * [`p2p_to_fmap`]: `C_12 = Φ2ᵀ A2 Π_21 Φ1`, the A2-orthogonal projection of the pulled-back
//!   basis functions `φ1_j ∘ T_21` onto the basis of shape 2 (spec §2.2; ZoomOut eq. 1).
//!   Computed as a row gather `Φ1[T_21, :]` followed by one GEMM with `A2 Φ2`.
//! * [`p2p_to_fmap_lstsq`]: the least-squares fit `argmin_C ‖Φ2[S, :] C − Φ1[T_21(S), :]‖_F`
//!   over a subset S of vertices of shape 2 (no mass; pyFM's `p2p_to_FM` without `A2`, the
//!   fast ZoomOut).
//! * [`fmap_to_p2p`]: for every vertex y of shape 2, the nearest neighbour in a spectral
//!   embedding, standard (`emb1 = Φ1 C_12ᵀ`, `emb2 = Φ2`; Ovsjanikov et al. 2012, ZoomOut eq. 2)
//!   or adjoint (`emb1 = Φ1`, `emb2 = Φ2 C_12`; pyFM's `use_adj`). For square orthogonal
//!   `C_12` both give the same map, since `‖Φ1(x) C_12ᵀ − Φ2(y)‖ = ‖Φ1(x) − Φ2(y) C_12‖`.

use faer::linalg::matmul::matmul;
use faer::linalg::solvers::SolveLstsqCore;
use faer::{Accum, Conj, Mat, MatRef, Par, get_global_parallelism};
use rayon::prelude::*;

use crate::nn::{Neighbors, nearest_neighbors};
use crate::types::mismatch;
use crate::{Error, FunctionalMap, PointMap, Result, ShapeBasis};

/// Rows of shape 2 per chunk of the gathered product (fixed, so the sum order is fixed).
const GATHER_CHUNK: usize = 4096;

/// How [`fmap_to_p2p`] builds the spectral embeddings it matches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum P2pMethod {
    /// `emb1 = Φ1[:, :k1] C_12ᵀ` (n1 × k2) against `emb2 = Φ2[:, :k2]` (n2 × k2): the
    /// closed-form minimiser over point maps of `‖Π_21 Φ1 C_12ᵀ − Φ2‖_F` (ZoomOut eq. 2, 8).
    #[default]
    Standard,
    /// `emb1 = Φ1[:, :k1]` (n1 × k1) against `emb2 = Φ2[:, :k2] C_12` (n2 × k1): the
    /// push-forward of the delta at y, `Φ2(y) C_12 ≈ Φ1(T_21(y))` (pyFM `use_adj=True`).
    Adjoint,
}

/// The functional map `C_12 = Φ2[:, :k2]ᵀ A2 Π_21 Φ1[:, :k1]` (k2 × k1) of the point map
/// `T_21` (vertices of shape 2 → vertices of shape 1).
///
/// The pull-back `f ↦ f ∘ T_21` of the first k1 basis functions of shape 1, projected
/// A2-orthogonally onto the first k2 of shape 2. The mass `A2` is the one of `basis2`
/// (lumped: a row scaling; Galerkin: a sparse product). For an isometry between shapes with
/// simple spectra and its ground-truth map, `C_12 ≈ diag(±1)`; for `T_21 = id`, `C_12 = I`.
/// Cost `O(n2 k1 k2)`, parallel over fixed row chunks (deterministic).
///
/// # Errors
/// [`Error::ShapeMismatch`] when `T_21` does not go from `basis2`'s shape to `basis1`'s,
/// [`Error::BasisTooSmall`] / [`Error::Empty`] for `k1`, `k2` out of `1..=k`.
pub fn p2p_to_fmap(
    T_21: &PointMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    k1: usize,
    k2: usize,
) -> Result<FunctionalMap> {
    check_point_map("p2p_to_fmap", T_21, basis1, basis2)?;
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let A2Phi2 = basis2.mass_times(Phi2);
    FunctionalMap::new(gathered_product(A2Phi2.as_ref(), Phi1, T_21.T_21()))
}

/// `Bᵀ Φ1[T, :]` (B is n2 × k2, Φ1 is n1 × k1, T has n2 entries): k2 × k1, summed over fixed
/// chunks of rows in a fixed order.
pub(crate) fn gathered_product(B: MatRef<'_, f64>, Phi1: MatRef<'_, f64>, T: &[u32]) -> Mat<f64> {
    let (n2, k2) = B.shape();
    let k1 = Phi1.ncols();
    debug_assert_eq!(T.len(), n2);
    let n_chunks = n2.div_ceil(GATHER_CHUNK);
    let partials: Vec<Mat<f64>> = (0..n_chunks)
        .into_par_iter()
        .map(|c| {
            let r0 = c * GATHER_CHUNK;
            let rows = GATHER_CHUNK.min(n2 - r0);
            let G = Mat::from_fn(rows, k1, |r, j| Phi1[(T[r0 + r] as usize, j)]);
            let mut out = Mat::<f64>::zeros(k2, k1);
            matmul(out.as_mut(), Accum::Replace, B.subrows(r0, rows).transpose(), G.as_ref(), 1.0, Par::Seq);
            out
        })
        .collect();
    let mut C = Mat::<f64>::zeros(k2, k1);
    for P in &partials {
        C += P;
    }
    C
}

/// The least-squares functional map `C_12 = argmin_C ‖Φ2[S, :k2] C − Φ1[T_21(S), :k1]‖_F`
/// (k2 × k1) over the vertices `S` of shape 2 (`None`: all vertices), without mass weights.
///
/// This is the sub-sampled conversion of the fast ZoomOut and of pyFM's `p2p_to_FM` without a
/// mass; on all vertices of an irregular mesh it differs from the A-weighted [`p2p_to_fmap`]
/// (spec §2.9). Solved by a Householder QR of `Φ2[S, :k2]`.
///
/// # Errors
/// As [`p2p_to_fmap`]; [`Error::SampleOutOfRange`] for a sample `≥ n2`,
/// [`Error::TooFewSamples`] when `|S| < k2`, [`Error::NotPositiveDefinite`] when `Φ2[S, :k2]`
/// is numerically rank deficient (samples that do not separate the basis functions).
pub fn p2p_to_fmap_lstsq(
    T_21: &PointMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    k1: usize,
    k2: usize,
    samples: Option<&[u32]>,
) -> Result<FunctionalMap> {
    check_point_map("p2p_to_fmap_lstsq", T_21, basis1, basis2)?;
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let n2 = basis2.n_vertices();
    let all: Vec<u32>;
    let S = match samples {
        Some(s) => {
            if let Some(&sample) = s.iter().find(|&&v| v as usize >= n2) {
                return Err(Error::SampleOutOfRange { sample, n2 });
            }
            s
        }
        None => {
            all = (0..n2).map(|v| v as u32).collect();
            &all
        }
    };
    if S.len() < k2 {
        return Err(Error::TooFewSamples { samples: S.len(), k2 });
    }
    let T = T_21.T_21();
    let B2 = Mat::from_fn(S.len(), k2, |r, j| Phi2[(S[r] as usize, j)]);
    let mut rhs = Mat::from_fn(S.len(), k1, |r, j| Phi1[(T[S[r] as usize] as usize, j)]);
    let qr = B2.qr();
    let R = qr.R();
    let r_max = (0..k2).map(|i| R[(i, i)].abs()).fold(0.0_f64, f64::max);
    let tol = r_max * f64::EPSILON * S.len() as f64;
    if let Some(row) = (0..k2).find(|&i| R[(i, i)].is_nan() || R[(i, i)].abs() <= tol) {
        return Err(Error::NotPositiveDefinite { what: "sampled basis Phi2[S, :] (rank deficient)", row });
    }
    qr.solve_lstsq_in_place_with_conj(Conj::No, rhs.as_mut());
    FunctionalMap::new(rhs.as_ref().subrows(0, k2).to_owned())
}

/// The point map `T_21` (vertices of shape 2 → vertices of shape 1) of the functional map
/// `C_12` (k2 × k1), by nearest neighbours in a spectral embedding (see [`P2pMethod`]).
///
/// Exact brute-force search ([`nearest_neighbors`]), smallest vertex index on exact ties.
/// With `C_12 = I` on a shape matched to itself this returns the identity whenever no two rows
/// of `Φ[:, :k]` coincide. Cost `O(n1 n2 k)` in GEMM, parallel over tiles of shape 2.
///
/// # Errors
/// [`Error::BasisTooSmall`] when a basis has fewer functions than `C_12` needs.
pub fn fmap_to_p2p(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    method: P2pMethod,
) -> Result<PointMap> {
    let nn = fmap_to_p2p_neighbors(C_12.C_12(), basis1, basis2, method)?;
    PointMap::new(nn.index, basis1.n_vertices())
}

/// [`fmap_to_p2p`] on a plain matrix, keeping the squared embedding distances.
pub(crate) fn fmap_to_p2p_neighbors(
    C_12: MatRef<'_, f64>,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
    method: P2pMethod,
) -> Result<Neighbors> {
    let (k2, k1) = C_12.shape();
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    match method {
        P2pMethod::Standard => nearest_neighbors(Phi2, mapped_embedding_1(Phi1, C_12).as_ref()),
        P2pMethod::Adjoint => nearest_neighbors(mapped_embedding_2(Phi2, C_12).as_ref(), Phi1),
    }
}

/// `Φ1 C_12ᵀ` (n1 × k2): the spectral embedding of shape 1 pushed into shape 2's coefficients.
pub(crate) fn mapped_embedding_1(Phi1: MatRef<'_, f64>, C_12: MatRef<'_, f64>) -> Mat<f64> {
    let mut emb1 = Mat::<f64>::zeros(Phi1.nrows(), C_12.nrows());
    matmul(emb1.as_mut(), Accum::Replace, Phi1, C_12.transpose(), 1.0, get_global_parallelism());
    emb1
}

/// `Φ2 C_12` (n2 × k1): the spectral embedding of shape 2 pulled back into shape 1's
/// coefficients (the adjoint conversion and the reverse map).
pub(crate) fn mapped_embedding_2(Phi2: MatRef<'_, f64>, C_12: MatRef<'_, f64>) -> Mat<f64> {
    let mut emb2 = Mat::<f64>::zeros(Phi2.nrows(), C_12.ncols());
    matmul(emb2.as_mut(), Accum::Replace, Phi2, C_12, 1.0, get_global_parallelism());
    emb2
}

/// Both point maps of `C_12` (k2 × k1) from one product: the standard conversion `T_21`
/// (nearest rows of `Φ1 C_12ᵀ` to each `Φ2(y)`) and the reverse map `T_12` of
/// [`crate::reverse_point_map`] (nearest rows of `Φ2 C_12` to each `Φ1(x)`), which share the
/// products `Φ1 C_12ᵀ Φ2ᵀ` ([`crate::nn::nearest_neighbors_two_way`]). Equal to the two
/// conversions run separately.
///
/// # Errors
/// [`Error::BasisTooSmall`] when a basis has fewer functions than `C_12` needs; the errors of
/// [`crate::nn::nearest_neighbors_two_way`].
pub(crate) fn fmap_to_p2p_two_way(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
) -> Result<(PointMap, PointMap)> {
    let (k2, k1) = (C_12.k2(), C_12.k1());
    let C = C_12.C_12();
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let (emb1, emb2) = (mapped_embedding_1(Phi1, C), mapped_embedding_2(Phi2, C));
    // Each embedding's rounding moves a cross product by at most (k + 2) ε ‖Φ1(x)‖ ‖C‖_F ‖Φ2(y)‖.
    let gamma = 2.0 * (k1 + k2 + 4) as f64 * f64::EPSILON * C.norm_l2();
    let (forward, reverse) =
        crate::nn::nearest_neighbors_two_way(Phi2, emb1.as_ref(), Phi1, emb2.as_ref(), gamma)?;
    Ok((
        PointMap::new(forward.index, basis1.n_vertices())?,
        PointMap::new(reverse.index, basis2.n_vertices())?,
    ))
}

fn check_point_map(
    operation: &'static str,
    T_21: &PointMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
) -> Result<()> {
    if T_21.n1() != basis1.n_vertices() {
        return Err(mismatch(
            operation,
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "Phi1",
            basis1.Phi().shape(),
        ));
    }
    if T_21.n2() != basis2.n_vertices() {
        return Err(mismatch(
            operation,
            "T_21 (n2 × n1)",
            (T_21.n2(), T_21.n1()),
            "Phi2",
            basis2.Phi().shape(),
        ));
    }
    Ok(())
}
