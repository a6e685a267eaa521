//! Differentiable intrinsic and offset geometry of an embedding, with forward (J v) and adjoint
//! (Jᵀ g) derivatives:
//!
//! `X ↦ P = X + t N(X) ↦ x(P)` (squared edge lengths) `↦ a(x)` (Heron) and
//! `w(x) = Σ_{T∋e} c_{e,T}`, `c_{e,T} = (x_o1 + x_o2 − x_e)/(8 a_T)`, whose derivatives are
//! `∂a_T/∂x_e = c_{e,T}/2` and `∂c_{e,T}/∂x_f = (±1)/(8a_T) − c_{e,T} c_{f,T}/(2 a_T)` (spec §1.3).
//!
//! N is the unit area-weighted vertex normal, the normalised sum of the face cross products
//! `(p₁ − p₀) × (p₂ − p₀)` around the vertex — the rule of
//! `opsurf_fem_operators::vertex_normals(.., VertexNormalWeighting::Area)`.

use crate::topology::{Topology, cross, dot, sub};

/// Geometry of an embedding, linearised.
pub(crate) struct Geometry<'a> {
    pub(crate) topo: &'a Topology,
    /// Positions X (n).
    pub(crate) X: Vec<[f64; 3]>,
    /// Offset distance t (0: no offset).
    pub(crate) t: f64,
    /// Unnormalised vertex normals n_i and their norms (only when t ≠ 0).
    nraw: Vec<[f64; 3]>,
    nlen: Vec<f64>,
    /// Offset positions P.
    pub(crate) P: Vec<[f64; 3]>,
    /// Squared lengths of P (|E|).
    pub(crate) x: Vec<f64>,
    /// Areas of P (m).
    pub(crate) a: Vec<f64>,
    /// Per face, per corner: c_{c,T}.
    pub(crate) c: Vec<[f64; 3]>,
    /// Per-edge cotangent weights w.
    pub(crate) w: Vec<f64>,
}

impl<'a> Geometry<'a> {
    pub(crate) fn new(topo: &'a Topology, X: &[[f64; 3]], t: f64) -> Self {
        let n = X.len();
        let (nraw, nlen, P) = if t != 0.0 {
            let mut nraw = vec![[0.0; 3]; n];
            for f in topo.faces() {
                let q = f.map(|i| X[i as usize]);
                let cr = cross(sub(q[1], q[0]), sub(q[2], q[0]));
                for &v in f {
                    let e = &mut nraw[v as usize];
                    for d in 0..3 {
                        e[d] += cr[d];
                    }
                }
            }
            let nlen: Vec<f64> = nraw.iter().map(|v| dot(*v, *v).sqrt()).collect();
            let P = X
                .iter()
                .zip(nraw.iter().zip(&nlen))
                .map(|(x, (nr, &l))| {
                    let s = if l > 0.0 { t / l } else { 0.0 };
                    [x[0] + s * nr[0], x[1] + s * nr[1], x[2] + s * nr[2]]
                })
                .collect();
            (nraw, nlen, P)
        } else {
            (Vec::new(), Vec::new(), X.to_vec())
        };
        let x = topo.squared_lengths(&P);
        let a = topo.areas(&P);
        let c: Vec<[f64; 3]> = topo
            .face_edges()
            .iter()
            .zip(&a)
            .map(|(fe, &at)| {
                let xs = fe.map(|e| x[e as usize]);
                let inv = if at > 0.0 { 1.0 / (8.0 * at) } else { 0.0 };
                [0, 1, 2].map(|k| (xs[(k + 1) % 3] + xs[(k + 2) % 3] - xs[k]) * inv)
            })
            .collect();
        let mut w = vec![0.0; topo.n_edges()];
        for (fe, cc) in topo.face_edges().iter().zip(&c) {
            for k in 0..3 {
                w[fe[k] as usize] += cc[k];
            }
        }
        Self { topo, X: X.to_vec(), t, nraw, nlen, P, x, a, c, w }
    }

    /// dP = dX + t dN(dX).
    fn d_offset(&self, dX: &[[f64; 3]]) -> Vec<[f64; 3]> {
        if self.t == 0.0 {
            return dX.to_vec();
        }
        let mut dn = vec![[0.0; 3]; dX.len()];
        for f in self.topo.faces() {
            let q = f.map(|i| self.X[i as usize]);
            let dq = f.map(|i| dX[i as usize]);
            let (a, b) = (sub(q[1], q[0]), sub(q[2], q[0]));
            let (da, db) = (sub(dq[1], dq[0]), sub(dq[2], dq[0]));
            let u = cross(da, b);
            let v = cross(a, db);
            for &i in f {
                let e = &mut dn[i as usize];
                for d in 0..3 {
                    e[d] += u[d] + v[d];
                }
            }
        }
        dX.iter()
            .enumerate()
            .map(|(i, dx)| {
                let l = self.nlen[i];
                if l == 0.0 {
                    return *dx;
                }
                let N = self.nraw[i].map(|v| v / l);
                let g = dn[i];
                let pr = dot(N, g);
                let s = self.t / l;
                [
                    dx[0] + s * (g[0] - pr * N[0]),
                    dx[1] + s * (g[1] - pr * N[1]),
                    dx[2] + s * (g[2] - pr * N[2]),
                ]
            })
            .collect()
    }

    /// Adjoint of [`Self::d_offset`].
    fn d_offset_t(&self, gP: Vec<[f64; 3]>) -> Vec<[f64; 3]> {
        if self.t == 0.0 {
            return gP;
        }
        // g_n_i = (t/|n_i|)(I − N Nᵀ) g_P_i.
        let gn: Vec<[f64; 3]> = gP
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let l = self.nlen[i];
                if l == 0.0 {
                    return [0.0; 3];
                }
                let N = self.nraw[i].map(|v| v / l);
                let pr = dot(N, *g);
                let s = self.t / l;
                [s * (g[0] - pr * N[0]), s * (g[1] - pr * N[1]), s * (g[2] - pr * N[2])]
            })
            .collect();
        let mut gX = gP;
        for f in self.topo.faces() {
            let q = f.map(|i| self.X[i as usize]);
            let (a, b) = (sub(q[1], q[0]), sub(q[2], q[0]));
            let mut g = [0.0; 3];
            for &i in f {
                for d in 0..3 {
                    g[d] += gn[i as usize][d];
                }
            }
            // ⟨g, da × b⟩ = ⟨b × g, da⟩, ⟨g, a × db⟩ = ⟨g × a, db⟩.
            let ga = cross(b, g);
            let gb = cross(g, a);
            let [i0, i1, i2] = f.map(|i| i as usize);
            for d in 0..3 {
                gX[i1][d] += ga[d];
                gX[i2][d] += gb[d];
                gX[i0][d] -= ga[d] + gb[d];
            }
        }
        gX
    }

    /// Forward: dX ↦ (dx per edge).
    pub(crate) fn d_lengths(&self, dX: &[[f64; 3]]) -> Vec<f64> {
        let dP = self.d_offset(dX);
        self.topo
            .edges()
            .iter()
            .map(|&[i, j]| {
                let (i, j) = (i as usize, j as usize);
                2.0 * dot(sub(self.P[i], self.P[j]), sub(dP[i], dP[j]))
            })
            .collect()
    }

    /// Adjoint: per-edge g_x ↦ g_X.
    pub(crate) fn d_lengths_t(&self, gx: &[f64]) -> Vec<[f64; 3]> {
        let mut gP = vec![[0.0; 3]; self.P.len()];
        for (&[i, j], &g) in self.topo.edges().iter().zip(gx) {
            let (i, j) = (i as usize, j as usize);
            let d = sub(self.P[i], self.P[j]);
            for k in 0..3 {
                gP[i][k] += 2.0 * g * d[k];
                gP[j][k] -= 2.0 * g * d[k];
            }
        }
        self.d_offset_t(gP)
    }

    /// Forward: dx ↦ (da per face, dw per edge).
    pub(crate) fn d_area_weights(&self, dx: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let mut da = vec![0.0; self.a.len()];
        let mut dw = vec![0.0; self.w.len()];
        for (t, fe) in self.topo.face_edges().iter().enumerate() {
            let at = self.a[t];
            if !(at > 0.0) {
                continue;
            }
            let cc = self.c[t];
            let dxs = fe.map(|e| dx[e as usize]);
            let dat: f64 = (0..3).map(|k| 0.5 * cc[k] * dxs[k]).sum();
            da[t] = dat;
            for k in 0..3 {
                let dc = (dxs[(k + 1) % 3] + dxs[(k + 2) % 3] - dxs[k]) / (8.0 * at) - cc[k] * dat / at;
                dw[fe[k] as usize] += dc;
            }
        }
        (da, dw)
    }

    /// Adjoint: (g_a per face, g_w per edge) ↦ g_x per edge.
    pub(crate) fn d_area_weights_t(&self, ga: &[f64], gw: &[f64]) -> Vec<f64> {
        let mut gx = vec![0.0; self.x.len()];
        for (t, fe) in self.topo.face_edges().iter().enumerate() {
            let at = self.a[t];
            if !(at > 0.0) {
                continue;
            }
            let cc = self.c[t];
            let gc = fe.map(|e| gw[e as usize]);
            // Through c directly.
            let mut g_at = ga[t];
            for k in 0..3 {
                let s = gc[k] / (8.0 * at);
                gx[fe[(k + 1) % 3] as usize] += s;
                gx[fe[(k + 2) % 3] as usize] += s;
                gx[fe[k] as usize] -= s;
                g_at -= gc[k] * cc[k] / at;
            }
            for k in 0..3 {
                gx[fe[k] as usize] += g_at * 0.5 * cc[k];
            }
        }
        gx
    }
}
