//! The whole matching job in one call: Laplace–Beltrami bases, WKS descriptors, the estimated
//! functional map, optional ICP, ZoomOut, and the final point maps ([`match_shapes`]).
//!
//! Direction convention (spec part 1 §1.1), as everywhere in this crate: the result's point
//! map `T_21` sends every vertex of **shape 2** to a vertex of **shape 1**, and its functional map
//! `C_12` (k2 × k1) transfers functions from shape 1 to shape 2. To obtain, for every vertex of a
//! SOURCE mesh, its TARGET vertex (the file `map.txt` of `opsurf match`), pass the TARGET as
//! shape 1 and the SOURCE as shape 2: `T_21` is then the SOURCE → TARGET vertex map.
//!
//! # Stages
//!
//! 0. **units**: by default ([`PipelineConfig::normalize_area`]) every stage runs on copies of
//!    the shapes scaled to unit area, `x ↦ x/√area`. Without it the result depends on the units
//!    of the meshes: the A-normalised descriptors scale like `1/√area`, and so do the
//!    descriptor-commutativity operators `Φᵀ A diag(f) Φ`, while the descriptor projections
//!    `Φᵀ A f` do not, so the balance of the terms moves with the scale (TOSCA cat0 → cat1 5k
//!    scaled by 0.01: 2,744 of 5,000 vertices mapped differently, as pyFM would). With it the maps are the
//!    same at every scale, and the results are expressed in the bases of the given meshes
//!    (`Φ = Φ' s`, `Λ = Λ' s²`, `C_12 = C'_12 s1/s2` for `s = 1/√area`). The energies in
//!    [`PipelineInfo`] are those of the unit-area shapes.
//! 1. **bases**: the `k_basis` smallest eigenpairs of `W φ = λ A φ` on both shapes
//!    ([`opsurf_spectral::laplacian_basis`], the two shapes solved concurrently);
//! 2. **descriptors**: pyFM's WKS (`mesh_WKS`: [`WksSampling::PyFm`] energies, divided by the band
//!    sums) from the first `descriptor_k` eigenpairs, every `descriptor_step`-th column kept,
//!    then A-normalised;
//! 3. **fit**: descriptor preservation + Laplacian commutativity (+ descriptor commutativity and
//!    the orientation term when their weights are set) at `k_fit × k_fit`, solved exactly
//!    ([`crate::fit_with_meshes`]: per-row closed form, or one SPD system / CG). The default
//!    `k_fit = 30` and the ICP stage come from the extended verify (TOSCA, gorilla/human pairs):
//!    at 50 × 50 the fit mixes direct and mirrored components on the hires michael pair
//!    (ZoomOut error 0.308, flip rate 0.36), at 30 × 30 followed by ICP it does not (0.0135,
//!    0.017), and every TOSCA family gains or stays (see `ARCHITECTURE.md`);
//! 4. **icp** (on by default): orthogonal ICP at the size of the fit, by default fast
//!    ([`crate::icp_sampled`]: 2000 farthest-point samples of shape 2 as queries, every vertex
//!    of shape 1 as candidate), or dense ([`crate::icp`]);
//! 5. **zoomout** (on by default): from the leading `k0 × k0` block of the fitted (or ICP) map
//!    up to `k_max × k_max` ([`crate::zoomout`], or [`crate::zoomout_sampled`] on
//!    farthest-point samples);
//! 6. **final map** (after fast ZoomOut, [`PipelineConfig::final_projection`], on by default):
//!    one dense ZoomOut step at `k_max`, the A-weighted projection of ZoomOut's dense point map
//!    converted once more; the returned `C_12` is the projection of the final point map;
//! 7. **point maps**: `T_21` of every stage and, when asked, the reverse map `T_12`
//!    (every vertex of shape 1 → a vertex of shape 2) by nearest neighbours of `Φ1(x)` among the
//!    rows of `Φ2 C_12` (the push-forward of deltas, exact for orthonormal `C_12`); after the
//!    final step, of the map that step converted, from the same product as its `T_21`
//!    ([`crate::nn::nearest_neighbors_two_way`]).
//!
//! The library never prints: each stage start and end is reported to the [`Progress`] callback,
//! and timings and energies are returned in [`PipelineInfo`].

use std::time::Instant;

use faer::Mat;
use opsurf_fem_operators::{MassKind, mass};
use opsurf_mesh_io::TriMesh;
use opsurf_spectral::descriptors::{WksSampling, wks_auto};
use opsurf_spectral::{Basis, EigsInfo, EigsOptions, laplacian_basis};

use crate::FpsMetric;
use crate::convert::fmap_to_p2p_two_way;
use crate::nn::nearest_neighbors;
use crate::{
    Error, FitConfig, FitInfo, FunctionalMap, IcpConfig, IcpInfo, P2pMethod, PointMap, Result, ShapeBasis,
    ZoomOutConfig, ZoomOutInfo, farthest_point_sampling, fit_with_meshes, fmap_to_p2p, icp, icp_sampled,
    p2p_to_fmap, zoomout, zoomout_sampled,
};

/// The stages of [`match_shapes`], in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Stage {
    /// Laplace–Beltrami bases of both shapes.
    Bases,
    /// WKS descriptors of both shapes.
    Descriptors,
    /// The estimated functional map.
    Fit,
    /// Conversion of the fitted map to a point map.
    InitialPointMap,
    /// ICP refinement.
    Icp,
    /// ZoomOut refinement (it ends with its own point map).
    ZoomOut,
    /// The dense step after fast ZoomOut ([`PipelineConfig::final_projection`]), with the
    /// reverse map when asked.
    FinalMap,
    /// The reverse point map `T_12`.
    ReversePointMap,
}

impl Stage {
    /// A short lower-case name (`"bases"`, `"zoomout"`, ...), as used in reports.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Bases => "bases",
            Self::Descriptors => "descriptors",
            Self::Fit => "fit",
            Self::InitialPointMap => "initial_point_map",
            Self::Icp => "icp",
            Self::ZoomOut => "zoomout",
            Self::FinalMap => "final_map",
            Self::ReversePointMap => "reverse_point_map",
        }
    }
}

/// A progress event of [`match_shapes`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Event {
    /// A stage starts.
    Started(Stage),
    /// A stage ended after `seconds` of wall time.
    Finished {
        /// The stage.
        stage: Stage,
        /// Its wall time.
        seconds: f64,
    },
}

/// Receives the progress of [`match_shapes`] (called on the calling thread, between stages).
pub trait Progress {
    /// Called at the start and end of every stage that runs.
    fn event(&mut self, event: Event);
}

/// A [`Progress`] that ignores every event.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn event(&mut self, _event: Event) {}
}

impl<F: FnMut(Event)> Progress for F {
    fn event(&mut self, event: Event) {
        self(event);
    }
}

/// Settings of [`match_shapes`]. The defaults are those of `opsurf match`: pyFM 1.3.1's
/// `preprocess(n_descr = 100, descr_type = "WKS")` and `fit(K = 30, w_descr = 0.1, w_lap = 1e-3,
/// w_dcomm = 1, w_orient = 1)` with the squared-difference Laplacian mask (operator terms on
/// every 5th descriptor), then 10 ICP iterations and fast ZoomOut 30 → 100 in steps of 5 on
/// 500 farthest-point samples. Descriptors + Laplacian alone (`FitConfig::default()`) give the mirrored map on
/// left/right-symmetric shapes (TOSCA cat: mean error 0.49); the orientation term fixes it.
/// [`PipelineConfig::plain`] is the descriptor + Laplacian energy with dense ZoomOut.
#[derive(Clone, Debug)]
pub struct PipelineConfig {
    /// Eigenpairs computed per shape (default 100); at least `k_fit`, `descriptor_k` and the
    /// ZoomOut `k_max`.
    pub k_basis: usize,
    /// The mass matrix of the bases (default lumped, as pyFM).
    pub mass: MassKind,
    /// Eigensolver options (default [`EigsOptions::default`]).
    pub eigs: EigsOptions,
    /// Number of WKS energies (default 100, pyFM's `n_descr`).
    pub n_descriptors: usize,
    /// Eigenpairs used by the WKS (default 100; pyFM's `k_descr` is 128 with 200 computed).
    pub descriptor_k: usize,
    /// Keep every `descriptor_step`-th WKS column (default 1, pyFM's `subsample_step`).
    pub descriptor_step: usize,
    /// The estimation; its `k1 = k2` is the fit size `k_fit` (default 30 × 30, w_d = 0.1,
    /// w_l = 1e-3, w_dc = 1, w_o = 1 relative and orientation-preserving, operator stride 5).
    pub fit: FitConfig,
    /// ICP after the fit (default `Some`: 10 iterations); ZoomOut then starts from the ICP
    /// map. `None`: off.
    pub icp: Option<IcpConfig>,
    /// Fast ICP ([`crate::icp_sampled`]) with this many Euclidean farthest-point samples of
    /// shape 2 as the queries and **every vertex of shape 1** as candidates (default
    /// `Some(2000)`; `None`: dense ICP, every vertex of both shapes). The cost per iteration is
    /// `O(s n1 k)` instead of `O(n2 n1 k)`. Measured (mean error after ZoomOut with heat
    /// geodesics, dense → 2000 samples): hires cat 0.0331 → 0.0330, hires michael 0.0146 →
    /// 0.0151; the ICP stage (final dense point map included) 6.2 s → 1.1 s and 24 s → 2.5 s on
    /// two threads. The extended verify (exact geodesics) moves by at most 0.0005 per family. Sampling shape 1 as well (as fast ZoomOut does) is not robust: with 500
    /// samples of each shape the hires cat ends partly mirrored (0.112), and 500 queries are
    /// too few even against every vertex (same error).
    pub icp_samples: Option<usize>,
    /// ZoomOut after the fit / ICP (default `Some`, k_fit → 100 in steps of 5: pyFM's
    /// `zoomout_refine(nit = 14, step = 5)` from 30). `None` keeps the fitted (or ICP) map.
    pub zoomout: Option<ZoomOutConfig>,
    /// The size `k0` of the leading block of the fitted map ZoomOut starts from (default
    /// `None`: the whole fitted map, `k0 = k_fit`).
    pub zoomout_k0: Option<usize>,
    /// Fast ZoomOut (ZoomOut §4.2.2, [`crate::zoomout_sampled`]): iterate on this many
    /// Euclidean farthest-point samples of each shape (from vertex 0) and convert densely only
    /// at the end (default `Some(500)`; `None`: dense ZoomOut). ZoomOut uses 100–500 samples;
    /// at least `k_max` are needed. With at least as many samples as vertices every vertex is
    /// a sample.
    pub zoomout_samples: Option<usize>,
    /// The conversion of the fitted map to its point map (default standard).
    pub p2p_method: P2pMethod,
    /// Also compute the reverse point map `T_12` of the final map (default `false`).
    pub reverse_map: bool,
    /// After fast ZoomOut, one dense ZoomOut step at `k_max` (default `true`): its last map, a
    /// least-squares fit on the samples (approximate where a sample's image is not a sample),
    /// is replaced by the A-weighted projection of its dense point map, which is converted once
    /// more; the returned `C_12` is the projection of that final point map. Measured on six
    /// TOSCA remeshed 5k pairs (mean geodesic error of `opsurf match`'s map, cat0 → cat1, 2, 3,
    /// 10, centaur0 → centaur1, 2): 0.0416 → 0.0410, 0.0514 → 0.0505, 0.0236 → 0.0228,
    /// 0.0177 → 0.0167, 0.0237 → 0.0217, 0.0179 → 0.0167 (1–8% lower); hires michael 0.0151 →
    /// 0.0135. The reverse map, when asked, shares the step's product
    /// ([`crate::nn::nearest_neighbors_two_way`]); that joint conversion measured 1.25–1.4× one
    /// single conversion (5k: 0.11 s against 0.085 s on one thread; 52k, two threads: 5.9 s
    /// against 4.2 s), so with [`PipelineConfig::reverse_map`] the step costs that much more
    /// than the reverse map alone, and without it one dense conversion. No effect with dense
    /// ZoomOut or without ZoomOut.
    pub final_projection: bool,
    /// Run every stage on copies of the shapes scaled to unit area (default `true`), so that
    /// the maps do not depend on the units of the meshes (see [`match_shapes`]). `false`
    /// reproduces pyFM on meshes loaded without `area_normalize`.
    pub normalize_area: bool,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self {
            k_basis: 100,
            mass: MassKind::Lumped,
            eigs: EigsOptions::default(),
            n_descriptors: 100,
            descriptor_k: 100,
            descriptor_step: 1,
            fit: FitConfig {
                k1: 30,
                k2: 30,
                descriptor_commutativity_weight: 1.0,
                orientation_weight: 1.0,
                operator_stride: 5,
                ..FitConfig::default()
            },
            icp: Some(IcpConfig::default()),
            icp_samples: Some(2000),
            zoomout: Some(ZoomOutConfig { k_max: 100, step: 5, ..ZoomOutConfig::default() }),
            zoomout_k0: None,
            zoomout_samples: Some(500),
            p2p_method: P2pMethod::Standard,
            reverse_map: false,
            final_projection: true,
            normalize_area: true,
        }
    }
}

impl PipelineConfig {
    /// The settings for shapes that are far from isometric (different species: cat ↔ lion,
    /// gorilla ↔ human): the fit at 50 × 50 and fast ZoomOut 50 → 100 straight from it, without
    /// ICP; otherwise as [`PipelineConfig::default`].
    ///
    /// No one setting serves both kinds of pairs. Mean geodesic error after ZoomOut (heat
    /// geodesics), default → this preset: hires michael 0.015 → 0.31 and hires cat 0.033 →
    /// 0.035 (isometric: the larger fit mixes direct and mirrored parts, which ICP at 30
    /// avoids); lion → cat (Sumner, `lion2cat`) 0.383 → 0.188, gorilla → man/woman 0.662 /
    /// 0.644 / 0.625 / 0.618 → 0.576 / 0.567 / 0.616 / 0.526 (ICP's orthogonal projection
    /// assumes an isometry). A random map scores about
    /// 0.66 on the gorilla pairs, so those maps remain poor.
    #[must_use]
    pub fn non_isometric() -> Self {
        let defaults = Self::default();
        Self { fit: FitConfig { k1: 50, k2: 50, ..defaults.fit }, icp: None, ..defaults }
    }

    /// The descriptor + Laplacian-commutativity energy only (pyFM's `fit(w_dcomm = 0)` at 50 × 50,
    /// solved by the per-row closed form), no ICP and dense ZoomOut; otherwise as
    /// [`PipelineConfig::default`].
    #[must_use]
    pub fn plain() -> Self {
        Self { fit: FitConfig::default(), icp: None, zoomout_samples: None, ..Self::default() }
    }
}

/// Wall time of every stage that ran, in seconds (0 for a stage that did not run).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// Both bases (run concurrently; operator assembly included).
    pub bases: f64,
    /// Both descriptor sets.
    pub descriptors: f64,
    /// The estimation.
    pub fit: f64,
    /// The point map of the fitted map.
    pub initial_point_map: f64,
    /// ICP (its final point map included).
    pub icp: f64,
    /// ZoomOut (its final point map included).
    pub zoomout: f64,
    /// The dense step after fast ZoomOut (projection and conversion; the reverse map too when
    /// both were asked, computed from the same product).
    pub final_map: f64,
    /// The reverse map `T_12`.
    pub reverse_point_map: f64,
    /// Everything.
    pub total: f64,
}

/// What [`match_shapes`] did: per-stage timings, solver reports and energies.
#[derive(Clone, Debug)]
pub struct PipelineInfo {
    /// Wall time of each stage.
    pub timings: StageTimings,
    /// The eigensolver reports of shape 1 and shape 2.
    pub eigs: [EigsInfo; 2],
    /// Number of descriptors p used in the fit.
    pub n_descriptors: usize,
    /// The estimation report (energies at the solution).
    pub fit: FitInfo,
    /// The ICP report, when ICP ran.
    pub icp: Option<IcpInfo>,
    /// The ZoomOut report, when ZoomOut ran.
    pub zoomout: Option<ZoomOutInfo>,
    /// Mean squared spectral-embedding distance of the initial point map (the fit's NN energy).
    pub initial_nn_energy: f64,
}

/// The maps produced by [`match_shapes`], each in the crate's direction convention
/// (`T_21`: vertices of shape 2 → vertices of shape 1; `C_12`: functions on 1 → functions on 2).
#[derive(Clone, Debug)]
pub struct MatchResult {
    /// The Laplace–Beltrami basis of shape 1 (`k_basis` functions).
    pub basis1: Basis,
    /// The Laplace–Beltrami basis of shape 2.
    pub basis2: Basis,
    /// The fitted map (`k_fit × k_fit`).
    pub C_12_fit: FunctionalMap,
    /// Its point map.
    pub T_21_fit: PointMap,
    /// The ICP map and point map, when ICP ran.
    pub icp: Option<(FunctionalMap, PointMap)>,
    /// The final functional map (ZoomOut's `k_max × k_max`, else ICP's, else the fit).
    pub C_12: FunctionalMap,
    /// The final point map `T_21` (length n2, values in shape 1).
    pub T_21: PointMap,
    /// The reverse map `T_12` of the final map (length n1, values in shape 2), when asked.
    /// Stored as a [`PointMap`] whose "shape 2" is shape 1 and whose codomain is shape 2.
    pub T_12: Option<PointMap>,
    /// Timings and energies.
    pub info: PipelineInfo,
}

/// Runs the whole matching job between `mesh1` (shape 1) and `mesh2` (shape 2); see the
/// module docs for the stages and the direction convention.
///
/// # Errors
/// [`Error::InvalidParameter`] for sizes that do not fit together (`k_fit`, `descriptor_k`,
/// `zoomout_k0` or `k_max` above `k_basis`, `descriptor_step = 0`, no descriptor left);
/// [`Error::Descriptor`] for eigensolver or descriptor failures (degenerate meshes, `k_basis`
/// not below the number of vertices); the errors of [`crate::fit`], [`crate::icp`] and
/// [`crate::zoomout`].
pub fn match_shapes(
    mesh1: &TriMesh,
    mesh2: &TriMesh,
    config: &PipelineConfig,
    progress: &mut dyn Progress,
) -> Result<MatchResult> {
    check_config(config)?;
    let t_total = Instant::now();
    let mut timings = StageTimings::default();
    let ((scaled1, s1), (scaled2, s2)) = if config.normalize_area {
        (unit_area_copy(mesh1), unit_area_copy(mesh2))
    } else {
        ((None, 1.0), (None, 1.0))
    };
    let mesh1 = scaled1.as_ref().unwrap_or(mesh1);
    let mesh2 = scaled2.as_ref().unwrap_or(mesh2);

    progress.event(Event::Started(Stage::Bases));
    let t = Instant::now();
    let (r1, r2) = rayon::join(
        || laplacian_basis(mesh1, config.k_basis, config.mass, &config.eigs),
        || laplacian_basis(mesh2, config.k_basis, config.mass, &config.eigs),
    );
    let ((basis1, eigs1), (basis2, eigs2)) = (r1?, r2?);
    let (A1, A2) = rayon::join(|| mass(mesh1, config.mass), || mass(mesh2, config.mass));
    timings.bases = finish(progress, Stage::Bases, t);

    progress.event(Event::Started(Stage::Descriptors));
    let t = Instant::now();
    let (F1, F2) = rayon::join(|| descriptors(&basis1, config), || descriptors(&basis2, config));
    let (F1, F2) = (F1?, F2?);
    timings.descriptors = finish(progress, Stage::Descriptors, t);

    let b1 = ShapeBasis::from_basis(&basis1, A1.as_ref())?;
    let b2 = ShapeBasis::from_basis(&basis2, A2.as_ref())?;

    progress.event(Event::Started(Stage::Fit));
    let t = Instant::now();
    let (C_fit, fit_info) = fit_with_meshes(&b1, &b2, mesh1, mesh2, F1.as_ref(), F2.as_ref(), &config.fit)?;
    timings.fit = finish(progress, Stage::Fit, t);

    progress.event(Event::Started(Stage::InitialPointMap));
    let t = Instant::now();
    let nn = crate::convert::fmap_to_p2p_neighbors(C_fit.C_12(), &b1, &b2, config.p2p_method)?;
    let initial_nn_energy = mean(&nn.sq_dist);
    let T_fit = PointMap::new(nn.index, b1.n_vertices())?;
    timings.initial_point_map = finish(progress, Stage::InitialPointMap, t);

    let mut C = C_fit.clone();
    let mut T = T_fit.clone();
    let mut icp_out = None;
    let mut icp_info = None;
    // Farthest-point samples of both shapes for fast ICP and fast ZoomOut: one run with the
    // larger count, each stage taking its prefix (farthest-point sampling is incremental, so a
    // prefix is the sampling with that count). Their time is counted in the first of the two
    // stages that runs.
    let t_samples = Instant::now();
    // Fast ICP samples only shape 2; fast ZoomOut samples both.
    let wanted = |n: Option<usize>, on: bool| if on { n.unwrap_or(0) } else { 0 };
    let n_icp = wanted(config.icp_samples, config.icp.is_some());
    let n_zoomout = wanted(config.zoomout_samples, config.zoomout.is_some());
    let fps = |mesh: &TriMesh, n: usize| {
        if n == 0 { Ok(Vec::new()) } else { farthest_point_sampling(mesh, n, FpsMetric::Euclidean, 0) }
    };
    let (samples1, samples2) = rayon::join(|| fps(mesh1, n_zoomout), || fps(mesh2, n_icp.max(n_zoomout)));
    let (samples1, samples2) = (samples1?, samples2?);
    fn prefix(samples: &[u32], n: usize) -> &[u32] {
        &samples[..n.min(samples.len())]
    }
    let mut sampling = t_samples.elapsed().as_secs_f64();
    if let Some(icp_config) = &config.icp {
        progress.event(Event::Started(Stage::Icp));
        let t = Instant::now();
        let (C_icp, T_icp, info) = if n_icp > 0 {
            let every1: Vec<u32> = (0..mesh1.n_vertices()).map(|v| v as u32).collect();
            icp_sampled(&C, &b1, &b2, &every1, prefix(&samples2, n_icp), icp_config)?
        } else {
            icp(&C, &b1, &b2, icp_config)?
        };
        timings.icp = finish(progress, Stage::Icp, t) + std::mem::take(&mut sampling);
        C = C_icp.clone();
        T = T_icp.clone();
        icp_out = Some((C_icp, T_icp));
        icp_info = Some(info);
    }

    let mut zoomout_info = None;
    if let Some(zo) = &config.zoomout {
        progress.event(Event::Started(Stage::ZoomOut));
        let t = Instant::now();
        let k0 = config.zoomout_k0.unwrap_or(C.k1().min(C.k2()));
        let start = C.truncated(k0, k0)?;
        let (C_zo, T_zo, info) = if n_zoomout > 0 {
            let (s1, s2) = (prefix(&samples1, n_zoomout), prefix(&samples2, n_zoomout));
            zoomout_sampled(&start, &b1, &b2, s1, s2, zo)?
        } else {
            zoomout(&start, &b1, &b2, zo)?
        };
        timings.zoomout = finish(progress, Stage::ZoomOut, t) + sampling;
        C = C_zo;
        T = T_zo;
        zoomout_info = Some(info);
    }

    let mut T_12 = None;
    if n_zoomout > 0 && config.zoomout.is_some() && config.final_projection {
        progress.event(Event::Started(Stage::FinalMap));
        let t = Instant::now();
        let C_proj = p2p_to_fmap(&T, &b1, &b2, C.k1(), C.k2())?;
        let method = config.zoomout.map_or(P2pMethod::Standard, |z| z.method);
        if config.reverse_map && method == P2pMethod::Standard {
            let (forward, reverse) = fmap_to_p2p_two_way(&C_proj, &b1, &b2)?;
            (T, T_12) = (forward, Some(reverse));
        } else {
            T = fmap_to_p2p(&C_proj, &b1, &b2, method)?;
        }
        // The returned map is the projection of the returned point map (it describes exactly
        // the map's action on the basis functions; diag(±1) for a permuted isometric copy).
        C = p2p_to_fmap(&T, &b1, &b2, C.k1(), C.k2())?;
        timings.final_map = finish(progress, Stage::FinalMap, t);
    }
    let T_12 = if T_12.is_some() {
        T_12
    } else if config.reverse_map {
        progress.event(Event::Started(Stage::ReversePointMap));
        let t = Instant::now();
        let map = reverse_point_map(&C, &b1, &b2)?;
        timings.reverse_point_map = finish(progress, Stage::ReversePointMap, t);
        Some(map)
    } else {
        None
    };
    timings.total = t_total.elapsed().as_secs_f64();

    let info = PipelineInfo {
        timings,
        eigs: [eigs1, eigs2],
        n_descriptors: F1.ncols(),
        fit: fit_info,
        icp: icp_info,
        zoomout: zoomout_info,
        initial_nn_energy,
    };
    drop((b1, b2));
    // Back to the bases of the given meshes: Φ = Φ' s, Λ = Λ' s², C_12 = C'_12 s1 / s2.
    let c = s1 / s2;
    let icp_out = match icp_out {
        Some((C_icp, T_icp)) => Some((rescaled(&C_icp, c)?, T_icp)),
        None => None,
    };
    Ok(MatchResult {
        basis1: rescaled_basis(basis1, s1),
        basis2: rescaled_basis(basis2, s2),
        C_12_fit: rescaled(&C_fit, c)?,
        T_21_fit: T_fit,
        icp: icp_out,
        C_12: rescaled(&C, c)?,
        T_21: T,
        T_12,
        info,
    })
}

/// A copy of `mesh` scaled to unit area and the factor `s = 1/√area`, or `(None, 1)` when the
/// area is not a positive finite number or the scaled positions would not be finite (the basis
/// stage then reports the degenerate mesh).
fn unit_area_copy(mesh: &TriMesh) -> (Option<TriMesh>, f64) {
    let area: f64 = opsurf_fem_operators::face_areas(mesh).iter().sum();
    let s = 1.0 / area.sqrt();
    if !(area.is_finite() && area > 0.0 && s.is_finite()) || s == 1.0 {
        return (None, 1.0);
    }
    let positions = mesh.positions().iter().map(|p| [p[0] * s, p[1] * s, p[2] * s]).collect();
    match mesh.with_positions(positions) {
        Ok(scaled) => (Some(scaled), s),
        Err(_) => (None, 1.0),
    }
}

/// The basis of the mesh scaled by `s`, expressed for the unscaled mesh: a mesh scaled by s
/// has the same W, mass s² A, eigenvalues λ / s² and A-orthonormal eigenvectors φ / s.
fn rescaled_basis(mut basis: Basis, s: f64) -> Basis {
    if s != 1.0 {
        for l in &mut basis.Lambda {
            *l *= s * s;
        }
        for j in 0..basis.Phi.ncols() {
            for x in basis.Phi.col_mut(j).iter_mut() {
                *x *= s;
            }
        }
    }
    basis
}

/// `c · C_12` (the map between the scaled shapes in the bases of the unscaled ones).
fn rescaled(C: &FunctionalMap, c: f64) -> Result<FunctionalMap> {
    if c == 1.0 {
        return Ok(C.clone());
    }
    FunctionalMap::new(Mat::from_fn(C.k2(), C.k1(), |i, j| c * C.C_12()[(i, j)]))
}

/// The reverse point map `T_12` (every vertex x of shape 1 → a vertex of shape 2) of `C_12`
/// (k2 × k1): `T_12(x) = argmin_y ‖Φ2(y) C_12 − Φ1(x)‖` over the first k2 / k1 functions, the
/// nearest push-forward of a delta. For orthonormal `C_12` this is the standard conversion of
/// the inverse map `C_21 = C_12ᵀ`. Returned as a [`PointMap`] of length n1 with values `< n2`.
///
/// # Errors
/// [`Error::BasisTooSmall`] when a basis has fewer functions than `C_12` needs.
pub fn reverse_point_map(
    C_12: &FunctionalMap,
    basis1: &ShapeBasis<'_>,
    basis2: &ShapeBasis<'_>,
) -> Result<PointMap> {
    let (k2, k1) = (C_12.k2(), C_12.k1());
    let Phi1 = basis1.leading(k1, 1)?;
    let Phi2 = basis2.leading(k2, 2)?;
    let nn = nearest_neighbors(Phi1, crate::convert::mapped_embedding_2(Phi2, C_12.C_12()).as_ref())?;
    PointMap::new(nn.index, basis2.n_vertices())
}

fn check_config(config: &PipelineConfig) -> Result<()> {
    let k_fit = config.fit.k1.max(config.fit.k2);
    let invalid = |name: &'static str, value: usize, expected: &'static str| {
        Err(Error::InvalidParameter { name, value: value as f64, expected })
    };
    if config.k_basis < 2 {
        return invalid("k_basis", config.k_basis, "at least 2 eigenpairs");
    }
    if k_fit > config.k_basis {
        return invalid("fit.k1 / fit.k2", k_fit, "at most k_basis");
    }
    if config.fit.k1 != config.fit.k2 && config.zoomout.is_some() {
        return invalid("fit.k1", config.fit.k1, "equal to fit.k2 when ZoomOut runs (a square map)");
    }
    if config.descriptor_k < 2 || config.descriptor_k > config.k_basis {
        return invalid("descriptor_k", config.descriptor_k, "between 2 and k_basis");
    }
    if config.descriptor_step == 0 {
        return invalid("descriptor_step", 0, "at least 1");
    }
    if config.n_descriptors == 0 {
        return invalid("n_descriptors", 0, "at least 1");
    }
    if let Some(zo) = &config.zoomout {
        if zo.k_max > config.k_basis {
            return invalid("zoomout.k_max", zo.k_max, "at most k_basis");
        }
        if let Some(k0) = config.zoomout_k0
            && (k0 == 0 || k0 > k_fit || k0 > zo.k_max)
        {
            return invalid("zoomout_k0", k0, "between 1 and min(k_fit, k_max)");
        }
    }
    Ok(())
}

/// pyFM's `mesh_WKS(num_E, k = descriptor_k)`, every `descriptor_step`-th column.
fn descriptors(basis: &Basis, config: &PipelineConfig) -> Result<Mat<f64>> {
    let k = config.descriptor_k;
    let D = wks_auto(
        &basis.Lambda[..k],
        basis.Phi.as_ref().subcols(0, k),
        config.n_descriptors,
        WksSampling::PyFm,
    )?;
    let cols: Vec<usize> = (0..D.ncols()).step_by(config.descriptor_step).collect();
    Ok(Mat::from_fn(D.nrows(), cols.len(), |i, j| D[(i, cols[j])]))
}

fn finish(progress: &mut dyn Progress, stage: Stage, t: Instant) -> f64 {
    let seconds = t.elapsed().as_secs_f64();
    progress.event(Event::Finished { stage, seconds });
    seconds
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}
