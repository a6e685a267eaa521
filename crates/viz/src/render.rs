//! Software rendering of triangle meshes: orthographic camera, z-buffer, two-sided Lambert
//! shading under a head-light, per-vertex (interpolated) or per-face colours, optional edges,
//! polylines and points drawn over the surface with depth test, supersampled anti-aliasing.
//!
//! The camera first turns the chosen `up` axis of the model to the screen's vertical, then
//! rotates by the azimuth about that vertical and tilts by the elevation, and frames the
//! bounding box (the mesh's, or one given so that several renders share a scale).

use crate::error::{Error, Result};
use crate::image::{Image, Rgb};
use opsurf_mesh_io::TriMesh;

/// A model axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Axis {
    /// The x axis.
    X,
    /// The y axis (the usual "up" of scanned and Sumner meshes).
    #[default]
    Y,
    /// The z axis (the "up" of CAD models and some TOSCA shapes).
    Z,
}

/// Where the camera looks from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// The model axis shown vertical on screen.
    pub up: Axis,
    /// Rotation about the vertical, degrees; 0 views the up-aligned model from its +z side.
    pub azimuth_deg: f64,
    /// Tilt, degrees; positive looks down on the model.
    pub elevation_deg: f64,
}

impl Default for Camera {
    fn default() -> Self {
        Self { up: Axis::Y, azimuth_deg: 30.0, elevation_deg: 15.0 }
    }
}

/// How face shading varies inside a triangle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Shading {
    /// Area-weighted vertex normals interpolated across faces.
    #[default]
    Smooth,
    /// One normal per face (shows the tessellation).
    Flat,
}

/// Settings of [`Scene::render`].
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Output width in pixels (default 640).
    pub width: usize,
    /// Output height in pixels (default 640).
    pub height: usize,
    /// The view (default: y up, azimuth 30°, elevation 15°).
    pub camera: Camera,
    /// Background colour (default white).
    pub background: Rgb,
    /// Smooth or flat shading (default smooth).
    pub shading: Shading,
    /// Colour of triangle edges, if drawn (default none).
    pub edges: Option<Rgb>,
    /// Supersampling factor per side for anti-aliasing (default 2; 1 disables).
    pub supersample: usize,
    /// World-space box `(min, max)` to frame instead of the mesh's bounding box, so that several
    /// renders share one scale (default: the mesh's box).
    pub bounds: Option<([f64; 3], [f64; 3])>,
    /// Width of overlay polylines in output pixels (default 1.5).
    pub line_width: f64,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            width: 640,
            height: 640,
            camera: Camera::default(),
            background: Rgb::WHITE,
            shading: Shading::Smooth,
            edges: None,
            supersample: 2,
            bounds: None,
            line_width: 1.5,
        }
    }
}

/// The colours of a mesh.
#[derive(Debug, Clone, Copy)]
pub enum Coloring<'a> {
    /// Every face one colour.
    Uniform(Rgb),
    /// One colour per vertex, interpolated across faces.
    PerVertex(&'a [Rgb]),
    /// One colour per face.
    PerFace(&'a [Rgb]),
}

/// A mesh with its colouring and overlays, ready to render.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    mesh: &'a TriMesh,
    coloring: Coloring<'a>,
    polylines: Vec<(Vec<[f64; 3]>, Rgb)>,
    points: Vec<([f64; 3], Rgb, f64)>,
}

/// The axis-aligned bounding box of `points`.
pub fn bounds(points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// Model → camera rotation (rows are the camera axes in model coordinates).
fn rotation(camera: &Camera) -> [[f64; 3]; 3] {
    // Turn `up` to +y (proper rotations only).
    let align: [[f64; 3]; 3] = match camera.up {
        Axis::Y => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        Axis::Z => [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
        Axis::X => [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
    };
    let (sa, ca) = camera.azimuth_deg.to_radians().sin_cos();
    let (se, ce) = camera.elevation_deg.to_radians().sin_cos();
    let yaw = [[ca, 0.0, sa], [0.0, 1.0, 0.0], [-sa, 0.0, ca]];
    let pitch = [[1.0, 0.0, 0.0], [0.0, ce, -se], [0.0, se, ce]];
    let mul = |a: [[f64; 3]; 3], b: [[f64; 3]; 3]| {
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
            }
        }
        c
    };
    mul(pitch, mul(yaw, align))
}

fn apply(r: &[[f64; 3]; 3], p: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2])
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn normalized(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n > 0.0 { a.map(|v| v / n) } else { [0.0, 0.0, 1.0] }
}

/// The projection of a scene to (supersampled) pixels.
struct Projector {
    r: [[f64; 3]; 3],
    scale: f64,
    centre: [f64; 3],
    half: [f64; 2],
}

impl Projector {
    /// Pixel x, pixel y (down), depth (larger is nearer).
    fn project(&self, p: [f64; 3]) -> [f64; 3] {
        let q = apply(&self.r, sub(p, self.centre));
        [self.half[0] + self.scale * q[0], self.half[1] - self.scale * q[1], self.scale * q[2]]
    }
}

impl<'a> Scene<'a> {
    /// A scene of `mesh` with the given colouring.
    pub fn new(mesh: &'a TriMesh, coloring: Coloring<'a>) -> Self {
        Self { mesh, coloring, polylines: Vec::new(), points: Vec::new() }
    }

    /// Adds a polyline (e.g. a flow trajectory) drawn over the surface where visible.
    pub fn polyline(mut self, points: Vec<[f64; 3]>, color: Rgb) -> Self {
        self.polylines.push((points, color));
        self
    }

    /// Adds a marker of `radius` output pixels at a world position (e.g. a landmark).
    pub fn point(mut self, position: [f64; 3], color: Rgb, radius: f64) -> Self {
        self.points.push((position, color, radius));
        self
    }

    fn check(&self) -> Result<()> {
        let (nv, nf) = (self.mesh.n_vertices(), self.mesh.faces().len());
        if nf == 0 {
            return Err(Error::Empty("mesh without faces"));
        }
        match self.coloring {
            Coloring::PerVertex(c) if c.len() != nv => {
                Err(Error::LengthMismatch { what: "vertex colours", expected: nv, got: c.len() })
            }
            Coloring::PerFace(c) if c.len() != nf => {
                Err(Error::LengthMismatch { what: "face colours", expected: nf, got: c.len() })
            }
            _ => {
                for (points, _) in &self.polylines {
                    if let Some((index, p)) =
                        points.iter().enumerate().find(|(_, p)| !p.iter().all(|v| v.is_finite()))
                    {
                        let value = p.iter().copied().find(|v| !v.is_finite()).unwrap_or(f64::NAN);
                        return Err(Error::NonFinite { what: "polyline point", index, value });
                    }
                }
                Ok(())
            }
        }
    }

    /// Renders the scene.
    ///
    /// # Errors
    /// [`Error::Empty`] for a mesh without faces, [`Error::LengthMismatch`] for a colouring of
    /// the wrong length, [`Error::NonFinite`] for a non-finite overlay point,
    /// [`Error::InvalidSize`] for a bad image size.
    pub fn render(&self, options: &RenderOptions) -> Result<Image> {
        self.check()?;
        let ss = options.supersample.clamp(1, 4);
        let (w, h) = (options.width * ss, options.height * ss);
        let mut image = Image::new(w, h, options.background)?;
        if options.width == 0 || options.height == 0 {
            return Err(Error::InvalidSize { width: options.width, height: options.height });
        }
        let positions = self.mesh.positions();
        let faces = self.mesh.faces();
        let r = rotation(&options.camera);
        let (lo, hi) = options.bounds.unwrap_or_else(|| bounds(positions));
        let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])];
        // Frame the rotated box corners (given bounds) or the rotated vertices, with a 5% margin.
        let framed: Vec<[f64; 3]> = match options.bounds {
            Some(_) => {
                (0..8).map(|c| [0, 1, 2].map(|k| if c >> k & 1 == 1 { hi[k] } else { lo[k] })).collect()
            }
            None => positions.to_vec(),
        };
        let (mut qlo, mut qhi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &p in &framed {
            let q = apply(&r, sub(p, centre));
            for k in 0..2 {
                qlo[k] = qlo[k].min(q[k]);
                qhi[k] = qhi[k].max(q[k]);
            }
        }
        let fit = |pixels: usize, e: f64| if e > 0.0 { 0.9 * pixels as f64 / e } else { 1.0 };
        let scale = fit(w, qhi[0] - qlo[0]).min(fit(h, qhi[1] - qlo[1]));
        let mid = [0.5 * (qlo[0] + qhi[0]), 0.5 * (qlo[1] + qhi[1])];
        let proj = Projector {
            r,
            scale,
            centre,
            half: [0.5 * w as f64 - scale * mid[0], 0.5 * h as f64 + scale * mid[1]],
        };
        let screen: Vec<[f64; 3]> = positions.iter().map(|&p| proj.project(p)).collect();

        // Camera-space normals (only their direction matters; shading is two-sided).
        let face_normals: Vec<[f64; 3]> = faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| apply(&r, positions[i as usize]));
                cross(sub(b, a), sub(c, a))
            })
            .collect();
        let vertex_normals: Vec<[f64; 3]> = if options.shading == Shading::Smooth {
            let mut n = vec![[0.0; 3]; positions.len()];
            for (f, fnorm) in faces.iter().zip(&face_normals) {
                for &i in f {
                    for k in 0..3 {
                        n[i as usize][k] += fnorm[k];
                    }
                }
            }
            n.into_iter().map(normalized).collect()
        } else {
            Vec::new()
        };
        let light = normalized([-0.35, 0.45, 1.0]);
        let shade = |n: [f64; 3]| 0.25 + 0.75 * (n[0] * light[0] + n[1] * light[1] + n[2] * light[2]).abs();

        let mut depth = vec![f64::NEG_INFINITY; w * h];
        let edge_px = ss as f64;
        for (fi, f) in faces.iter().enumerate() {
            let [i0, i1, i2] = f.map(|i| i as usize);
            let [p0, p1, p2] = [screen[i0], screen[i1], screen[i2]];
            let area2 = (p1[0] - p0[0]) * (p2[1] - p0[1]) - (p1[1] - p0[1]) * (p2[0] - p0[0]);
            if area2.abs() < 1e-12 || !area2.is_finite() {
                continue;
            }
            let colors: [[f64; 3]; 3] = match self.coloring {
                Coloring::Uniform(c) => [c.to_unit(); 3],
                Coloring::PerVertex(c) => [c[i0].to_unit(), c[i1].to_unit(), c[i2].to_unit()],
                Coloring::PerFace(c) => [c[fi].to_unit(); 3],
            };
            let normals = if options.shading == Shading::Smooth {
                [vertex_normals[i0], vertex_normals[i1], vertex_normals[i2]]
            } else {
                [normalized(face_normals[fi]); 3]
            };
            // Altitudes in pixels, for the edge overlay: the distance to edge i is b_i · h_i.
            let len = |a: [f64; 3], b: [f64; 3]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
            let alt = [area2.abs() / len(p1, p2), area2.abs() / len(p2, p0), area2.abs() / len(p0, p1)];
            let x0 = p0[0].min(p1[0]).min(p2[0]).floor().max(0.0) as usize;
            let x1 = (p0[0].max(p1[0]).max(p2[0]).ceil() as usize).min(w - 1);
            let y0 = p0[1].min(p1[1]).min(p2[1]).floor().max(0.0) as usize;
            let y1 = (p0[1].max(p1[1]).max(p2[1]).ceil() as usize).min(h - 1);
            for y in y0..=y1 {
                let py = y as f64 + 0.5;
                for x in x0..=x1 {
                    let px = x as f64 + 0.5;
                    let b1 = ((px - p0[0]) * (p2[1] - p0[1]) - (py - p0[1]) * (p2[0] - p0[0])) / area2;
                    let b2 = ((p1[0] - p0[0]) * (py - p0[1]) - (p1[1] - p0[1]) * (px - p0[0])) / area2;
                    let b0 = 1.0 - b1 - b2;
                    if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                        continue;
                    }
                    let z = b0 * p0[2] + b1 * p1[2] + b2 * p2[2];
                    let slot = &mut depth[y * w + x];
                    if z <= *slot {
                        continue;
                    }
                    *slot = z;
                    let b = [b0, b1, b2];
                    let n = normalized([0, 1, 2].map(|k| (0..3).map(|v| b[v] * normals[v][k]).sum()));
                    let s = shade(n);
                    let c = [0, 1, 2].map(|k| s * (0..3).map(|v| b[v] * colors[v][k]).sum::<f64>());
                    let mut color = Rgb::from_unit(c[0], c[1], c[2]);
                    if let Some(edge) = options.edges {
                        let d = (0..3).map(|v| b[v] * alt[v]).fold(f64::INFINITY, f64::min);
                        // Edges fade out on triangles only a few pixels across, which they would blacken.
                        let visibility =
                            ((alt.iter().copied().fold(f64::INFINITY, f64::min) / edge_px - 2.0) / 6.0)
                                .clamp(0.0, 1.0);
                        if d < edge_px && visibility > 0.0 {
                            color = color.mix(edge, visibility * (0.3 + 0.7 * (1.0 - d / edge_px)));
                        }
                    }
                    image.set(x as i64, y as i64, color);
                }
            }
        }

        // Overlays: visible where in front of (or within a small depth slack of) the surface.
        let slack = 0.01
            * proj.scale
            * ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2) + (hi[2] - lo[2]).powi(2)).sqrt();
        let visible = |q: [f64; 3]| -> bool {
            let (x, y) = (q[0].floor(), q[1].floor());
            if x < 0.0 || y < 0.0 || x >= w as f64 || y >= h as f64 {
                return false;
            }
            q[2] + slack >= depth[y as usize * w + x as usize]
        };
        let radius = 0.5 * options.line_width * ss as f64;
        for (points, color) in &self.polylines {
            for pair in points.windows(2) {
                let (a, b) = (proj.project(pair[0]), proj.project(pair[1]));
                let steps = (len2(a, b).sqrt() / (0.5 * ss as f64)).ceil().max(1.0) as usize;
                for s in 0..=steps {
                    let t = s as f64 / steps as f64;
                    let q = [0, 1, 2].map(|k| a[k] + t * (b[k] - a[k]));
                    if visible(q) {
                        image.disc([q[0], q[1]], radius, *color);
                    }
                }
            }
        }
        for (p, color, rad) in &self.points {
            let q = proj.project(*p);
            if visible(q) {
                image.disc([q[0], q[1]], rad * ss as f64, *color);
            }
        }
        Ok(image.downsample(ss))
    }
}

fn len2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use opsurf_mesh_io::generate;

    fn non_background(img: &Image, bg: Rgb) -> usize {
        (0..img.height())
            .flat_map(|y| (0..img.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| img.get(x, y) != Some(bg))
            .count()
    }

    #[test]
    fn a_sphere_fills_a_disc_of_the_framed_size() {
        let mesh = generate::icosphere(4);
        let opts = RenderOptions { width: 200, height: 200, supersample: 1, ..RenderOptions::default() };
        let img = Scene::new(&mesh, Coloring::Uniform(Rgb([200, 100, 50])))
            .render(&opts)
            .expect("valid test input");
        // The unit sphere's outline has diameter 2 from every view: framed to 90% of the width,
        // its radius is 90 pixels (the inscribed polyhedron is slightly smaller; allow 3%).
        let radius = 0.45 * 200.0;
        let expected = std::f64::consts::PI * radius * radius;
        let covered = non_background(&img, Rgb::WHITE) as f64;
        assert!((covered - expected).abs() < 0.03 * expected, "covered {covered}, expected {expected}");
        // The centre is lit (bright, the colour's hue) and the background stays white.
        let c = img.get(100, 100).expect("valid test input");
        assert!(c.0[0] > c.0[1] && c.0[1] > c.0[2], "{c:?}");
        assert_eq!(img.get(0, 0), Some(Rgb::WHITE));
    }

    #[test]
    fn the_nearer_surface_hides_the_farther() {
        // Two parallel squares facing the camera; the front one is red.
        let positions = vec![
            [-1.0, -1.0, 0.0],
            [1.0, -1.0, 0.0],
            [1.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
            [-1.0, -1.0, -1.0],
            [1.0, -1.0, -1.0],
            [1.0, 1.0, -1.0],
            [-1.0, 1.0, -1.0],
        ];
        let faces = vec![[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]];
        let mesh = TriMesh::new(positions, faces).expect("valid test input");
        let colors = [Rgb([255, 0, 0]), Rgb([255, 0, 0]), Rgb([0, 0, 255]), Rgb([0, 0, 255])];
        let opts = RenderOptions {
            width: 64,
            height: 64,
            supersample: 1,
            camera: Camera { up: Axis::Y, azimuth_deg: 0.0, elevation_deg: 0.0 },
            ..RenderOptions::default()
        };
        let img = Scene::new(&mesh, Coloring::PerFace(&colors)).render(&opts).expect("valid test input");
        let c = img.get(32, 32).expect("valid test input");
        assert!(c.0[0] > 100 && c.0[2] == 0, "{c:?}");
    }

    #[test]
    fn wrong_lengths_and_empty_meshes_are_errors() {
        let mesh = generate::icosphere(1);
        let few = [Rgb::BLACK; 3];
        let err = Scene::new(&mesh, Coloring::PerVertex(&few))
            .render(&RenderOptions::default())
            .expect_err("3 colours for 42 vertices");
        assert!(matches!(err, Error::LengthMismatch { what: "vertex colours", got: 3, .. }));
        let bad =
            Scene::new(&mesh, Coloring::Uniform(Rgb::BLACK)).polyline(vec![[0.0, f64::NAN, 0.0]], Rgb::BLACK);
        assert!(matches!(bad.render(&RenderOptions::default()), Err(Error::NonFinite { index: 0, .. })));
    }

    #[test]
    fn overlays_show_in_front_only() {
        let mesh = generate::icosphere(3);
        let opts = RenderOptions {
            width: 100,
            height: 100,
            supersample: 1,
            camera: Camera { up: Axis::Y, azimuth_deg: 0.0, elevation_deg: 0.0 },
            ..RenderOptions::default()
        };
        let green = Rgb([0, 255, 0]);
        // A marker on the near pole is drawn; one on the far pole is hidden by the sphere.
        let front = Scene::new(&mesh, Coloring::Uniform(Rgb::WHITE))
            .point([0.0, 0.0, 1.0], green, 3.0)
            .render(&opts)
            .expect("valid test input");
        let back = Scene::new(&mesh, Coloring::Uniform(Rgb::WHITE))
            .point([0.0, 0.0, -1.0], green, 3.0)
            .render(&opts)
            .expect("valid test input");
        assert_eq!(front.get(50, 50), Some(green));
        assert_ne!(back.get(50, 50), Some(green));
    }
}
