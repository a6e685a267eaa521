//! Exact advection of surface points along face-constant tangent fields (spec part 1 §6.6).
//!
//! Inside face t the field `V_t` is constant, so barycentric coordinates move linearly:
//! `ḃ_c = ⟨V_t, ∇φ_c|_t⟩` (`Σ_c ḃ_c = 0`), the same quantity that builds `W_V`. A point
//! therefore moves on a straight segment until it reaches an edge, where it continues in the
//! face across. No time stepping is involved: the flow of the piecewise-constant field is
//! followed exactly, event by event.
//!
//! Events:
//! * **edge crossing**: the exit time is `τ_e = min_{c: ḃ_c < 0} b_c / (−ḃ_c)`; the point is
//!   re-expressed in the face across (the two shared vertices keep their weights);
//! * **colliding edge** (the field of the face across also points back over the edge): the
//!   point slides along the edge with the Filippov velocity, the convex combination
//!   `μ V_t + (1 − μ) V_t'` whose normal component vanishes, `μ = n_t'/(n_t + n_t')` with
//!   `n_t, n_t' ≥ 0` the normal speeds into the edge, until it reaches a vertex;
//! * **vertex passage**: the point leaves a vertex into the incident face whose corner sector
//!   contains that face's velocity (the fastest one if several do), or else slides out along an
//!   incident edge on which both faces push (the fastest), or else it is in a **sink** and
//!   stops;
//! * **boundary**: a point reaching a boundary edge slides along it (tangential component) or
//!   stops, per [`BoundaryRule`];
//! * a bound on the number of events per point ([`AdvectConfig::max_crossings`]) guards against
//!   cycling; a point that hits it stops where it is.
//!
//! Negative times flow along `−V`. Points are independent and processed in parallel with
//! rayon; the result does not depend on the thread count.

use crate::basis::dot;
use crate::error::{Error, Result};
use crate::mesh::{FlowMesh, NO_FACE, SurfaceMap, SurfacePoint};
use rayon::prelude::*;

/// Barycentric coordinates below this are snapped to 0 after an event.
const EPS: f64 = 1e-12;

/// What a point does on a boundary edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum BoundaryRule {
    /// Slide along the boundary with the tangential component of the field (default).
    #[default]
    Slide,
    /// Stop on the boundary.
    Stop,
}

/// Options of [`advect`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdvectConfig {
    /// The largest number of events (edge crossings, slides, vertex passages) per point and
    /// call (default 10⁴).
    pub max_crossings: usize,
    /// Behaviour on boundary edges (default [`BoundaryRule::Slide`]).
    pub boundary: BoundaryRule,
}

impl Default for AdvectConfig {
    fn default() -> Self {
        Self { max_crossings: 10_000, boundary: BoundaryRule::Slide }
    }
}

/// How the advection of one point ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PointStatus {
    /// The point moved for the whole time.
    Done,
    /// The point stopped early in a sink (a vertex or edge that every nearby field points into).
    Sink,
    /// The point stopped on a boundary ([`BoundaryRule::Stop`] or a boundary sink).
    Boundary,
    /// The point hit [`AdvectConfig::max_crossings`].
    CrossingLimit,
}

/// Non-fatal facts about an advection.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AdvectInfo {
    /// Number of points.
    pub n_points: usize,
    /// Total number of events over all points.
    pub total_crossings: u64,
    /// Largest number of events of one point.
    pub max_crossings: usize,
    /// Points that slid along an edge at least once.
    pub n_slid: usize,
    /// Points that stopped in a sink.
    pub n_sink: usize,
    /// Points that stopped on a boundary.
    pub n_boundary: usize,
    /// Points that hit the event bound.
    pub n_crossing_limit: usize,
}

/// Advects `points` along the face-constant field (one vector per face of `mesh`) for time
/// `time` (negative: along `−field`), in place.
///
/// # Errors
/// [`Error::SizeMismatch`] when `field` does not have one vector per face,
/// [`Error::NonFinite`] for a non-finite field component or time, [`Error::FaceOutOfRange`]
/// for a point on a face the mesh lacks.
pub fn advect(
    mesh: &FlowMesh,
    field: &[[f64; 3]],
    points: &mut [SurfacePoint],
    time: f64,
    config: &AdvectConfig,
) -> Result<AdvectInfo> {
    if field.len() != mesh.n_faces() {
        return Err(Error::SizeMismatch {
            operation: "advect",
            left: "field",
            left_size: field.len().to_string(),
            right: "mesh faces",
            right_size: mesh.n_faces().to_string(),
        });
    }
    if !time.is_finite() {
        return Err(Error::NonFinite { what: "advection time", index: 0, value: time });
    }
    for (t, v) in field.iter().enumerate() {
        if let Some(&value) = v.iter().find(|x| !x.is_finite()) {
            return Err(Error::NonFinite { what: "field", index: t, value });
        }
    }
    for (i, p) in points.iter().enumerate() {
        if p.face as usize >= mesh.n_faces() {
            return Err(Error::FaceOutOfRange { point: i, face: p.face, n_faces: mesh.n_faces() });
        }
    }
    let tracer = Tracer { mesh, field, sign: if time < 0.0 { -1.0 } else { 1.0 }, config };
    let results: Vec<(PointStatus, usize, bool)> =
        points.par_iter_mut().with_min_len(256).map(|p| tracer.run(p, time.abs())).collect();
    let mut info = AdvectInfo { n_points: points.len(), ..AdvectInfo::default() };
    for (status, crossings, slid) in results {
        info.total_crossings += crossings as u64;
        info.max_crossings = info.max_crossings.max(crossings);
        info.n_slid += usize::from(slid);
        match status {
            PointStatus::Done => {}
            PointStatus::Sink => info.n_sink += 1,
            PointStatus::Boundary => info.n_boundary += 1,
            PointStatus::CrossingLimit => info.n_crossing_limit += 1,
        }
    }
    Ok(info)
}

/// [`advect`] applied to the images of a map: returns `ψ_time ∘ T`.
///
/// # Errors
/// As [`advect`].
pub fn advect_map(
    mesh: &FlowMesh,
    field: &[[f64; 3]],
    map: &SurfaceMap,
    time: f64,
    config: &AdvectConfig,
) -> Result<(SurfaceMap, AdvectInfo)> {
    let mut out = map.clone();
    let info = advect(mesh, field, out.points_mut(), time, config)?;
    Ok((out, info))
}

/// The trajectory of one point: its 3-D positions at `n_steps + 1` equally spaced times in
/// `[0, time]` (each step is exact; the polyline joins the sampled positions).
///
/// # Errors
/// As [`advect`]; [`Error::InvalidParameter`] for `n_steps = 0`.
pub fn trajectory(
    mesh: &FlowMesh,
    field: &[[f64; 3]],
    start: SurfacePoint,
    time: f64,
    n_steps: usize,
    config: &AdvectConfig,
) -> Result<Vec<[f64; 3]>> {
    if n_steps == 0 {
        return Err(Error::InvalidParameter { name: "n_steps", value: 0.0, expected: "at least 1" });
    }
    let mut p = [start];
    let mut out = vec![mesh.position(&start)];
    for _ in 0..n_steps {
        advect(mesh, field, &mut p, time / n_steps as f64, config)?;
        out.push(mesh.position(&p[0]));
    }
    Ok(out)
}

struct Tracer<'a> {
    mesh: &'a FlowMesh,
    field: &'a [[f64; 3]],
    sign: f64,
    config: &'a AdvectConfig,
}

/// Where a point leaves a vertex to.
enum Leave {
    Face(u32, usize),
    /// Slide along edge `j` of face `t`, starting from corner `from`.
    Edge(u32, usize, usize),
    Rest,
    Sink,
}

impl Tracer<'_> {
    fn velocity(&self, t: u32) -> [f64; 3] {
        let v = self.field[t as usize];
        let v = [self.sign * v[0], self.sign * v[1], self.sign * v[2]];
        self.mesh.grads[t as usize].map(|g| dot(v, g))
    }

    fn field_at(&self, t: u32) -> [f64; 3] {
        self.field[t as usize].map(|x| self.sign * x)
    }

    /// Unit vector along edge j of t from corner j+1 to corner j+2, and its length.
    fn edge(&self, t: u32, j: usize) -> ([f64; 3], f64) {
        let f = self.mesh.faces[t as usize];
        let a = self.mesh.positions[f[(j + 1) % 3] as usize];
        let b = self.mesh.positions[f[(j + 2) % 3] as usize];
        let e = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let l = dot(e, e).sqrt();
        if l > 0.0 { (e.map(|x| x / l), l) } else { ([0.0; 3], 0.0) }
    }

    /// Speed of the field of t towards edge j (positive: towards the edge), in length units.
    fn normal_speed_into_edge(&self, t: u32, j: usize, bdot: [f64; 3]) -> f64 {
        let g = self.mesh.grads[t as usize][j];
        let gn = dot(g, g).sqrt();
        if gn > 0.0 { -bdot[j] / gn } else { 0.0 }
    }

    /// The Filippov sliding speed along edge j of t (towards corner j+2), with the face across
    /// (if any) also pushing into the edge.
    fn sliding_speed(&self, t: u32, j: usize) -> f64 {
        let (e, _) = self.edge(t, j);
        let (t2, c2) = self.mesh.neighbour[t as usize][j];
        let w1 = dot(self.field_at(t), e);
        if t2 == NO_FACE {
            return w1;
        }
        let n1 = self.normal_speed_into_edge(t, j, self.velocity(t)).max(0.0);
        let n2 = self.normal_speed_into_edge(t2, c2 as usize, self.velocity(t2)).max(0.0);
        let w2 = dot(self.field_at(t2), e);
        let mu = if n1 + n2 > 0.0 { n2 / (n1 + n2) } else { 0.5 };
        mu * w1 + (1.0 - mu) * w2
    }

    fn run(&self, p: &mut SurfacePoint, time: f64) -> (PointStatus, usize, bool) {
        let mut tau = time;
        let mut t = p.face;
        let mut b = p.bary;
        let mut events = 0usize;
        let mut slid = false;
        let status = loop {
            if tau <= 0.0 {
                break PointStatus::Done;
            }
            if events >= self.config.max_crossings {
                break PointStatus::CrossingLimit;
            }
            if let Some(c) = vertex_corner(&b) {
                let v = self.mesh.faces[t as usize][c];
                match self.leave_vertex(v) {
                    Leave::Face(f, cf) => {
                        if f != t {
                            events += 1;
                        }
                        t = f;
                        b = [0.0; 3];
                        b[cf] = 1.0;
                    }
                    Leave::Edge(f, j, from) => {
                        events += 1;
                        slid = true;
                        t = f;
                        b = [0.0; 3];
                        b[from] = 1.0;
                        match self.slide(&mut t, j, &mut b, &mut tau) {
                            Some(status) => break status,
                            None => continue,
                        }
                    }
                    Leave::Rest => break PointStatus::Done,
                    Leave::Sink if self.is_boundary_vertex(v) => break PointStatus::Boundary,
                    Leave::Sink => break PointStatus::Sink,
                }
            }
            let bd = self.velocity(t);
            let mut exit = f64::INFINITY;
            let mut jstar = 3;
            for c in 0..3 {
                if bd[c] < 0.0 {
                    let te = b[c].max(0.0) / -bd[c];
                    if te < exit {
                        exit = te;
                        jstar = c;
                    }
                }
            }
            if exit >= tau {
                for c in 0..3 {
                    b[c] += tau * bd[c];
                }
                normalise(&mut b);
                break PointStatus::Done;
            }
            for c in 0..3 {
                b[c] += exit * bd[c];
            }
            b[jstar] = 0.0;
            normalise(&mut b);
            tau -= exit;
            if vertex_corner(&b).is_some() {
                continue;
            }
            // On edge jstar of t, leaving t.
            events += 1;
            let (t2, c2) = self.mesh.neighbour[t as usize][jstar];
            if t2 == NO_FACE {
                if self.config.boundary == BoundaryRule::Stop {
                    break PointStatus::Boundary;
                }
                slid = true;
                match self.slide(&mut t, jstar, &mut b, &mut tau) {
                    Some(PointStatus::Sink) => break PointStatus::Boundary,
                    Some(status) => break status,
                    None => continue,
                }
            }
            let b2 = self.across(t, &b, t2, c2 as usize);
            let bd2 = self.velocity(t2);
            if bd2[c2 as usize] > 0.0 {
                t = t2;
                b = b2;
                continue;
            }
            slid = true;
            match self.slide(&mut t, jstar, &mut b, &mut tau) {
                Some(status) => break status,
                None => continue,
            }
        };
        p.face = t;
        p.bary = b;
        (status, events, slid)
    }

    /// Re-expresses a point on edge j of t in face t2 (whose corner c2 is opposite that edge).
    fn across(&self, t: u32, b: &[f64; 3], t2: u32, c2: usize) -> [f64; 3] {
        let f = self.mesh.faces[t as usize];
        let f2 = self.mesh.faces[t2 as usize];
        let mut out = [0.0; 3];
        for c in 0..3 {
            if c == c2 {
                continue;
            }
            if let Some(k) = f.iter().position(|&v| v == f2[c]) {
                out[c] = b[k];
            }
        }
        normalise(&mut out);
        out
    }

    /// Slides the point along edge j of t for at most `tau`; `None` when it reached a vertex
    /// with time left (the caller continues from there), `Some(status)` when it stopped.
    fn slide(&self, t: &mut u32, j: usize, b: &mut [f64; 3], tau: &mut f64) -> Option<PointStatus> {
        let (a_c, b_c) = ((j + 1) % 3, (j + 2) % 3);
        let (_, len) = self.edge(*t, j);
        let w = self.sliding_speed(*t, j);
        if w == 0.0 || w.is_nan() || len == 0.0 {
            return Some(PointStatus::Sink);
        }
        let s = b[b_c];
        let ds = w / len;
        let s_end = s + *tau * ds;
        if (0.0..=1.0).contains(&s_end) {
            b[b_c] = s_end;
            b[a_c] = 1.0 - s_end;
            b[j] = 0.0;
            *tau = 0.0;
            return Some(PointStatus::Done);
        }
        let target = if ds > 0.0 { 1.0 } else { 0.0 };
        *tau -= (target - s) / ds;
        b[j] = 0.0;
        b[b_c] = target;
        b[a_c] = 1.0 - target;
        None
    }

    fn is_boundary_vertex(&self, v: u32) -> bool {
        self.mesh.faces_around(v).iter().any(|&(f, c)| {
            let c = c as usize;
            let n = self.mesh.neighbour[f as usize];
            n[(c + 1) % 3].0 == NO_FACE || n[(c + 2) % 3].0 == NO_FACE
        })
    }

    fn leave_vertex(&self, v: u32) -> Leave {
        let around = self.mesh.faces_around(v);
        let mut best: Option<(f64, u32, usize)> = None;
        let mut moving = false;
        for &(f, c) in around {
            let c = c as usize;
            let bd = self.velocity(f);
            if bd.iter().any(|&x| x != 0.0) {
                moving = true;
            }
            if bd[c] < 0.0 && bd[(c + 1) % 3] >= 0.0 && bd[(c + 2) % 3] >= 0.0 {
                let score = -bd[c];
                if best.is_none_or(|(s, _, _)| score > s) {
                    best = Some((score, f, c));
                }
            }
        }
        if let Some((_, f, c)) = best {
            return Leave::Face(f, c);
        }
        if !moving {
            return Leave::Rest;
        }
        // Slide out along an incident edge on which the adjacent faces push.
        let mut best_edge: Option<(f64, u32, usize, usize)> = None;
        for &(f, c) in around {
            let c = c as usize;
            let bd = self.velocity(f);
            for j in [(c + 1) % 3, (c + 2) % 3] {
                // Edge j of f contains v (corner c); it pushes if this face's field points
                // into it and so does the face across (if any).
                if self.normal_speed_into_edge(f, j, bd) < 0.0 {
                    continue;
                }
                let (t2, c2) = self.mesh.neighbour[f as usize][j];
                if t2 == NO_FACE && self.config.boundary == BoundaryRule::Stop {
                    continue;
                }
                if t2 != NO_FACE && self.normal_speed_into_edge(t2, c2 as usize, self.velocity(t2)) < 0.0 {
                    continue;
                }
                // Speed away from v: the edge runs from corner j+1 to j+2.
                let w = self.sliding_speed(f, j);
                let away = if (j + 1) % 3 == c { w } else { -w };
                if away > 0.0 && best_edge.is_none_or(|(s, _, _, _)| away > s) {
                    best_edge = Some((away, f, j, c));
                }
            }
        }
        match best_edge {
            Some((_, f, j, c)) => Leave::Edge(f, j, c),
            None => Leave::Sink,
        }
    }
}

/// The corner at which the point sits, if it is at a vertex.
fn vertex_corner(b: &[f64; 3]) -> Option<usize> {
    let big: Vec<usize> = (0..3).filter(|&c| b[c] > EPS).collect();
    if big.len() == 1 { Some(big[0]) } else { None }
}

/// Snaps tiny and negative coordinates to 0 and rescales to sum 1.
fn normalise(b: &mut [f64; 3]) {
    for x in b.iter_mut() {
        if *x < EPS {
            *x = 0.0;
        }
    }
    let s: f64 = b.iter().sum();
    if s > 0.0 {
        for x in b.iter_mut() {
            *x /= s;
        }
    }
}
