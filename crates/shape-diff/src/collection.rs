//! A collection of shapes with the connectivity of a base shape (a pose sequence): the
//! source-truncated operators of every shape relative to the base, intrinsic and extrinsic,
//! and its PCA shape space (spec §2.5, §3.6, §3.11 item 1).
//!
//! Pipeline ([`analyse`]):
//! 1. the base's Galerkin eigenbasis `Φ` (n × k), `W φ = λ A φ`, `Φᵀ A Φ = I`;
//! 2. for every shape N_i (identity vertex map): `V_i = Φᵀ A_{N_i} Φ` (area),
//!    `D_C,i = Λ⁺ Φᵀ W_{N_i} Φ` (Rustamov) and `R_i = Φᵀ W_{N_i} Φ` (L²-referenced conformal);
//! 3. optionally the offsets of base and shapes by one t ([`crate::OffsetRule`]) and the
//!    extrinsic `V^E_i`, `R^E_i` in the base's basis (not orthonormal on the offset base, hence
//!    the general-basis form `(Φᵀ A_{M_t} Φ)⁻¹ Φᵀ O_{N_i,t} Φ`);
//! 4. PCA of the features built from the area and conformal blocks (plus the extrinsic ones),
//!    each block normalised by its mean Frobenius norm.

use crate::error::{Error, Result};
use crate::offset::{OffsetInfo, OffsetRule, offset_collection};
use crate::sd::{SdKind, full_basis, source_truncated};
use crate::shape_space::{Pca, features, pca};
use crate::topology::{SurfaceOperators, Topology};
use faer::Mat;
use opsurf_fem_operators::MassKind;
use opsurf_fmap::PointMap;
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::{Basis, EigsOptions, laplacian_basis};

/// Options of [`analyse`].
#[derive(Clone, Debug)]
pub struct CollectionOptions {
    /// Number of basis functions k on the base (default 100).
    pub k: usize,
    /// The offset rule for the extrinsic operators; `None` for intrinsic operators only
    /// (default `Some(OffsetRule::default())`).
    pub offset: Option<OffsetRule>,
    /// PCA dimensions (default 2).
    pub dims: usize,
    /// Eigensolver options for the base's basis.
    pub eigs: EigsOptions,
}

impl Default for CollectionOptions {
    fn default() -> Self {
        Self { k: 100, offset: Some(OffsetRule::default()), dims: 2, eigs: EigsOptions::default() }
    }
}

/// The operators of one shape relative to the base (all k × k, in the base's basis).
#[derive(Clone, Debug)]
pub struct ShapeOperators {
    /// Area-based `V = Φᵀ A_N Φ`.
    pub area: Mat<f64>,
    /// Rustamov's conformal `D_C = Λ⁺ Φᵀ W_N Φ`.
    pub conformal: Mat<f64>,
    /// L²-referenced conformal `R = Φᵀ W_N Φ`.
    pub conformal_l2: Mat<f64>,
    /// Extrinsic (offset) area operator `V^E`, when offsets are on.
    pub area_offset: Option<Mat<f64>>,
    /// Extrinsic (offset) L²-conformal operator `R^E`, when offsets are on.
    pub conformal_l2_offset: Option<Mat<f64>>,
}

/// The result of [`analyse`].
#[derive(Clone, Debug)]
pub struct CollectionAnalysis {
    /// The base's Galerkin eigenbasis.
    pub basis: Basis,
    /// One entry per shape, in input order.
    pub operators: Vec<ShapeOperators>,
    /// PCA of the intrinsic features (area + conformal blocks).
    pub pca_intrinsic: Pca,
    /// PCA of the intrinsic + extrinsic features, when offsets are on.
    pub pca_extrinsic: Option<Pca>,
    /// The offset distance used, when offsets are on.
    pub offset: Option<OffsetInfo>,
}

/// Which stage [`analyse`] is at, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Stage {
    /// Computing the base's eigenbasis.
    Basis,
    /// Operators of shape `index` of `count` done.
    Shape {
        /// Shapes done.
        done: usize,
        /// All shapes.
        count: usize,
    },
    /// Embedding.
    ShapeSpace,
}

/// Operators of every shape relative to `base` and the PCA shape space (see the module docs).
/// Every shape must have the base's faces (fixed connectivity; the vertex map is the identity).
/// `progress` is called at each stage (never prints).
///
/// # Errors
/// [`Error::BadSize`] when there are fewer shapes than PCA dimensions or k exceeds n;
/// [`Error::ShapeMismatch`] when a shape's connectivity differs from the base's;
/// eigensolver failures as [`Error::Eigensolver`]; offset failures as in
/// [`crate::offset::offset_collection`].
pub fn analyse(
    base: &TriMesh,
    shapes: &[TriMesh],
    options: &CollectionOptions,
    progress: &dyn Fn(Stage),
) -> Result<CollectionAnalysis> {
    let n = base.n_vertices();
    if options.k == 0 || options.k > n {
        return Err(Error::BadSize { what: "basis functions k", requested: options.k, available: n });
    }
    if shapes.len() < options.dims.max(1) {
        return Err(Error::BadSize {
            what: "shapes (at least the PCA dimensions)",
            requested: options.dims.max(1),
            available: shapes.len(),
        });
    }
    for s in shapes {
        if s.n_vertices() != n || s.faces() != base.faces() {
            return Err(crate::error::mismatch(
                "analyse (fixed connectivity)",
                "shape (vertices × faces)",
                (s.n_vertices(), s.n_faces()),
                "base (vertices × faces)",
                (n, base.n_faces()),
            ));
        }
    }
    progress(Stage::Basis);
    let (basis, _) = laplacian_basis(base, options.k, MassKind::Galerkin, &options.eigs)
        .map_err(|e| Error::Eigensolver { detail: e.to_string() })?;
    let top = Topology::from_mesh(base);
    let id = PointMap::identity(n)?;
    let Phi = basis.Phi.as_ref();
    let lam = &basis.Lambda;
    let offsets = match &options.offset {
        Some(rule) => {
            let mut all: Vec<&TriMesh> = vec![base];
            all.extend(shapes.iter());
            let (offs, info) = offset_collection(&all, rule)?;
            let ops: Vec<SurfaceOperators> =
                offs.iter().map(|o| top.operators(o.mesh.positions())).collect::<Result<_>>()?;
            Some((ops, info))
        }
        None => None,
    };
    let mut operators = Vec::with_capacity(shapes.len());
    for (i, s) in shapes.iter().enumerate() {
        let ops = top.operators(s.positions())?;
        let area = source_truncated(SdKind::Area, Phi, lam, &ops, &id)?;
        let conformal_l2 = source_truncated(SdKind::ConformalL2, Phi, lam, &ops, &id)?;
        let inv = crate::dense::lambda_pinv(lam);
        let conformal = Mat::from_fn(options.k, options.k, |r, c| inv[r] * conformal_l2[(r, c)]);
        let (area_offset, conformal_l2_offset) = match &offsets {
            Some((o, _)) => (
                Some(full_basis(SdKind::Area, &o[0], &o[i + 1], &id)?.project_general(Phi)?),
                Some(full_basis(SdKind::ConformalL2, &o[0], &o[i + 1], &id)?.project_general(Phi)?),
            ),
            None => (None, None),
        };
        operators.push(ShapeOperators { area, conformal, conformal_l2, area_offset, conformal_l2_offset });
        progress(Stage::Shape { done: i + 1, count: shapes.len() });
    }
    progress(Stage::ShapeSpace);
    let k = options.k;
    let eye = Mat::<f64>::identity(k, k);
    let p0 =
        Mat::from_fn(
            k,
            k,
            |r, c| if r == c && lam[r] > crate::dense::LAMBDA_RTOL * lam[k - 1] { 1.0 } else { 0.0 },
        );
    let area: Vec<Mat<f64>> = operators.iter().map(|o| o.area.clone()).collect();
    let conf: Vec<Mat<f64>> = operators.iter().map(|o| o.conformal.clone()).collect();
    let (F, _) = features(&[area.clone(), conf.clone()], &[eye.clone(), p0.clone()])?;
    let pca_intrinsic = pca(F.as_ref(), options.dims)?;
    let pca_extrinsic = match &offsets {
        Some((o, _)) => {
            let idE_A = full_basis(SdKind::Area, &o[0], &o[0], &id)?.project_general(Phi)?;
            let idE_R = full_basis(SdKind::ConformalL2, &o[0], &o[0], &id)?.project_general(Phi)?;
            let ae: Vec<Mat<f64>> = operators.iter().filter_map(|o| o.area_offset.clone()).collect();
            let re: Vec<Mat<f64>> = operators.iter().filter_map(|o| o.conformal_l2_offset.clone()).collect();
            let (F, _) = features(&[area, conf, ae, re], &[eye, p0, idE_A, idE_R])?;
            Some(pca(F.as_ref(), options.dims)?)
        }
        None => None,
    };
    Ok(CollectionAnalysis {
        basis,
        operators,
        pca_intrinsic,
        pca_extrinsic,
        offset: offsets.map(|(_, info)| info),
    })
}
