//! Line, scatter and bar plots, laid out once and drawn either to SVG (real text, vector) or to
//! a PNG [`Image`] (bitmap font), through one drawing interface so both outputs agree.

use crate::error::{Error, Result};
use crate::image::{Image, Rgb};
use std::fmt::Write as _;
use std::path::Path;

/// Distinct series colours (Tableau 10), used in order when a series has none.
pub const PALETTE: [Rgb; 10] = [
    Rgb([0x1f, 0x77, 0xb4]),
    Rgb([0xff, 0x7f, 0x0e]),
    Rgb([0x2c, 0xa0, 0x2c]),
    Rgb([0xd6, 0x27, 0x28]),
    Rgb([0x94, 0x67, 0xbd]),
    Rgb([0x8c, 0x56, 0x4b]),
    Rgb([0xe3, 0x77, 0xc2]),
    Rgb([0x7f, 0x7f, 0x7f]),
    Rgb([0xbc, 0xbd, 0x22]),
    Rgb([0x17, 0xbe, 0xcf]),
];

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mark {
    /// Points joined in order (e.g. a cumulative error curve).
    #[default]
    Line,
    /// Unjoined markers (e.g. a shape-space embedding).
    Scatter,
    /// Joined points with a marker at each.
    LineAndMarkers,
}

/// One named series of (x, y) points.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend entry (empty: no legend entry).
    pub name: String,
    /// The points.
    pub points: Vec<[f64; 2]>,
    /// Line, markers or both.
    pub mark: Mark,
    /// Colour; `None` takes the next palette colour.
    pub color: Option<Rgb>,
    /// Optional text beside each point (scatter labels such as pose names).
    pub labels: Vec<String>,
}

impl Series {
    /// A line series.
    pub fn line(name: impl Into<String>, points: Vec<[f64; 2]>) -> Self {
        Self { name: name.into(), points, mark: Mark::Line, color: None, labels: Vec::new() }
    }

    /// A scatter series.
    pub fn scatter(name: impl Into<String>, points: Vec<[f64; 2]>) -> Self {
        Self { name: name.into(), points, mark: Mark::Scatter, color: None, labels: Vec::new() }
    }

    /// The same series with per-point labels.
    pub fn with_labels(mut self, labels: Vec<String>) -> Self {
        self.labels = labels;
        self
    }

    /// The same series in a fixed colour.
    pub fn with_color(mut self, color: Rgb) -> Self {
        self.color = Some(color);
        self
    }
}

/// An x–y plot of one or more series, or a bar chart.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plot {
    /// Title above the axes.
    pub title: String,
    /// Label under the x axis.
    pub x_label: String,
    /// Label left of the y axis.
    pub y_label: String,
    /// Fixed x range; default: the data's, padded.
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range; default: the data's, padded.
    pub y_range: Option<(f64, f64)>,
    /// The series.
    pub series: Vec<Series>,
    /// Bars `(label, value)`, drawn at x = 0, 1, 2, … with their labels under the axis.
    pub bars: Vec<(String, f64)>,
}

/// "Nice" tick positions covering `[lo, hi]`: steps of 1, 2 or 5 × 10^e, about `target` of them.
pub fn ticks(lo: f64, hi: f64, target: usize) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / target.max(1) as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|&s| s >= raw).unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

/// A tick label: few digits, no trailing zeros, scientific for very small or large magnitudes.
fn tick_label(v: f64, step: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if v.abs() >= 1e5 || v.abs() < 1e-3 {
        return format!("{v:.1e}");
    }
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    format!("{v:.decimals$}")
}

/// Where text is anchored horizontally.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// The drawing operations a plot needs, in pixel coordinates (y down).
trait Canvas {
    fn line(&mut self, p: [f64; 2], q: [f64; 2], width: f64, c: Rgb);
    fn disc(&mut self, centre: [f64; 2], radius: f64, c: Rgb);
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb);
    /// `size` is the text height in pixels; `y` its vertical centre.
    fn text(&mut self, x: f64, y: f64, s: &str, size: f64, anchor: Anchor, vertical: bool);
}

impl Canvas for Image {
    fn line(&mut self, p: [f64; 2], q: [f64; 2], width: f64, c: Rgb) {
        Image::line(self, p, q, width, c);
    }
    fn disc(&mut self, centre: [f64; 2], radius: f64, c: Rgb) {
        Image::disc(self, centre, radius, c);
    }
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb) {
        self.fill_rect(x0.round() as i64, y0.round() as i64, x1.round() as i64, y1.round() as i64, c);
    }
    fn text(&mut self, x: f64, y: f64, s: &str, size: f64, anchor: Anchor, vertical: bool) {
        let scale = ((size / 7.0).round() as usize).max(1);
        let (tw, th) = Image::text_size(s, scale);
        if vertical {
            // Rotated text is drawn into a small image and copied transposed (reading upwards).
            let Ok(mut tmp) = Image::new(tw.max(1), th.max(1), Rgb::WHITE) else { return };
            tmp.text(0, 0, s, scale, Rgb::BLACK);
            let (x0, y0) = (x - th as f64 / 2.0, y + tw as f64 / 2.0);
            for ty in 0..th {
                for tx in 0..tw {
                    if tmp.get(tx, ty) == Some(Rgb::BLACK) {
                        self.set((x0 + ty as f64) as i64, (y0 - tx as f64) as i64, Rgb::BLACK);
                    }
                }
            }
            return;
        }
        let left = match anchor {
            Anchor::Start => x,
            Anchor::Middle => x - tw as f64 / 2.0,
            Anchor::End => x - tw as f64,
        };
        Image::text(self, left.round() as i64, (y - th as f64 / 2.0).round() as i64, s, scale, Rgb::BLACK);
    }
}

/// An SVG document being written.
struct Svg(String);

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

impl Canvas for Svg {
    fn line(&mut self, p: [f64; 2], q: [f64; 2], width: f64, c: Rgb) {
        let _ = writeln!(
            self.0,
            r#"<line x1="{:.2}" y1="{:.2}" x2="{:.2}" y2="{:.2}" stroke="{}" stroke-width="{width}" stroke-linecap="round"/>"#,
            p[0],
            p[1],
            q[0],
            q[1],
            c.hex()
        );
    }
    fn disc(&mut self, centre: [f64; 2], radius: f64, c: Rgb) {
        let _ = writeln!(
            self.0,
            r#"<circle cx="{:.2}" cy="{:.2}" r="{radius}" fill="{}"/>"#,
            centre[0],
            centre[1],
            c.hex()
        );
    }
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64, c: Rgb) {
        let _ = writeln!(
            self.0,
            r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}" fill="{}"/>"#,
            x0,
            y0,
            x1 - x0,
            y1 - y0,
            c.hex()
        );
    }
    fn text(&mut self, x: f64, y: f64, s: &str, size: f64, anchor: Anchor, vertical: bool) {
        let a = match anchor {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        };
        let rotate =
            if vertical { format!(r#" transform="rotate(-90 {x:.2} {y:.2})""#) } else { String::new() };
        let _ = writeln!(
            self.0,
            r#"<text x="{x:.2}" y="{y:.2}" font-family="sans-serif" font-size="{size}" text-anchor="{a}" dominant-baseline="middle"{rotate}>{}</text>"#,
            escape(s)
        );
    }
}

impl Plot {
    /// The data ranges, padded by 5% (a degenerate range is widened to ±0.5).
    fn ranges(&self) -> Result<((f64, f64), (f64, f64))> {
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        for s in &self.series {
            for (index, p) in s.points.iter().enumerate() {
                if let Some(&value) = p.iter().find(|v| !v.is_finite()) {
                    return Err(Error::NonFinite { what: "plot point", index, value });
                }
                xs.push(p[0]);
                ys.push(p[1]);
            }
        }
        for (index, (_, v)) in self.bars.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::NonFinite { what: "bar value", index, value: *v });
            }
            xs.extend([index as f64 - 0.5, index as f64 + 0.5]);
            ys.extend([0.0, *v]);
        }
        if xs.is_empty() {
            return Err(Error::Empty("plot without data"));
        }
        let pad = |v: &[f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if hi - lo <= 1e-300 {
                (lo - 0.5, hi + 0.5)
            } else {
                (lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
            }
        };
        let x = self.x_range.unwrap_or_else(|| {
            if self.bars.is_empty() { pad(&xs) } else { (-0.6, self.bars.len() as f64 - 0.4) }
        });
        let y = self.y_range.unwrap_or_else(|| pad(&ys));
        Ok((x, y))
    }

    fn draw(&self, canvas: &mut dyn Canvas, width: f64, height: f64) -> Result<()> {
        let ((x_lo, x_hi), (y_lo, y_hi)) = self.ranges()?;
        let font = (height / 40.0).clamp(10.0, 16.0);
        let left = 5.5 * font + if self.y_label.is_empty() { 0.0 } else { 2.0 * font };
        let bottom = 2.5 * font
            + if self.x_label.is_empty() { 0.0 } else { 1.5 * font }
            + if self.bars.is_empty() { 0.0 } else { 1.5 * font };
        let top = if self.title.is_empty() { font } else { 2.5 * font };
        let right = font;
        let (px0, px1, py0, py1) = (left, width - right, top, height - bottom);
        let sx = |x: f64| px0 + (x - x_lo) / (x_hi - x_lo) * (px1 - px0);
        let sy = |y: f64| py1 - (y - y_lo) / (y_hi - y_lo) * (py1 - py0);
        let light = Rgb([225, 225, 225]);
        // Grid and ticks.
        let yt = ticks(y_lo, y_hi, 6);
        let ystep = if yt.len() > 1 { yt[1] - yt[0] } else { 1.0 };
        for &t in &yt {
            canvas.line([px0, sy(t)], [px1, sy(t)], 1.0, light);
            canvas.text(px0 - 0.4 * font, sy(t), &tick_label(t, ystep), font, Anchor::End, false);
        }
        if self.bars.is_empty() {
            let xt = ticks(x_lo, x_hi, 7);
            let xstep = if xt.len() > 1 { xt[1] - xt[0] } else { 1.0 };
            for &t in &xt {
                canvas.line([sx(t), py0], [sx(t), py1], 1.0, light);
                canvas.text(sx(t), py1 + font, &tick_label(t, xstep), font, Anchor::Middle, false);
            }
        }
        // Bars.
        for (i, (label, v)) in self.bars.iter().enumerate() {
            let c = PALETTE[0];
            let (a, b) = (sx(i as f64 - 0.35), sx(i as f64 + 0.35));
            let (y0, y1) = (sy(v.max(0.0)), sy(v.min(0.0)));
            canvas.rect(a, y0, b, y1, c);
            canvas.text(sx(i as f64), py1 + font, label, font, Anchor::Middle, false);
        }
        // Series.
        let mut legend = Vec::new();
        for (k, s) in self.series.iter().enumerate() {
            let c = s.color.unwrap_or(PALETTE[k % PALETTE.len()]);
            let pts: Vec<[f64; 2]> = s.points.iter().map(|p| [sx(p[0]), sy(p[1])]).collect();
            if s.mark != Mark::Scatter {
                for pair in pts.windows(2) {
                    canvas.line(pair[0], pair[1], 2.0, c);
                }
            }
            if s.mark != Mark::Line {
                for p in &pts {
                    canvas.disc(*p, 0.3 * font, c);
                }
            }
            for (p, label) in pts.iter().zip(&s.labels) {
                canvas.text(p[0] + 0.5 * font, p[1] - 0.6 * font, label, 0.8 * font, Anchor::Start, false);
            }
            if !s.name.is_empty() {
                legend.push((s.name.as_str(), c));
            }
        }
        // Frame, labels, title, legend.
        for (p, q) in [
            ([px0, py0], [px1, py0]),
            ([px1, py0], [px1, py1]),
            ([px1, py1], [px0, py1]),
            ([px0, py1], [px0, py0]),
        ] {
            canvas.line(p, q, 1.0, Rgb::GREY);
        }
        if !self.x_label.is_empty() {
            let y = height - font;
            canvas.text(0.5 * (px0 + px1), y, &self.x_label, font, Anchor::Middle, false);
        }
        if !self.y_label.is_empty() {
            canvas.text(font, 0.5 * (py0 + py1), &self.y_label, font, Anchor::Middle, true);
        }
        if !self.title.is_empty() {
            canvas.text(0.5 * (px0 + px1), 1.2 * font, &self.title, 1.2 * font, Anchor::Middle, false);
        }
        if !legend.is_empty() {
            // The legend goes in the corner of the axes that covers the fewest data points.
            let chars = legend.iter().map(|(n, _)| n.chars().count()).max().unwrap_or(0) as f64;
            // The bitmap font is the wider of the two outputs: about 1.15 font sizes per character.
            let (lw, lh) = ((1.15 * chars + 3.5) * font, (legend.len() as f64 + 0.6) * 1.4 * font);
            let pad = 0.5 * font;
            let corners = [
                (px1 - lw - pad, py0 + pad),
                (px0 + pad, py0 + pad),
                (px1 - lw - pad, py1 - lh - pad),
                (px0 + pad, py1 - lh - pad),
            ];
            let inside = |(x, y): (f64, f64)| {
                self.series
                    .iter()
                    .flat_map(|s| s.points.iter())
                    .filter(|p| (x..=x + lw).contains(&sx(p[0])) && (y..=y + lh).contains(&sy(p[1])))
                    .count()
            };
            let (bx, by) = corners.iter().copied().min_by_key(|&c| inside(c)).unwrap_or(corners[0]);
            for (i, (name, c)) in legend.iter().enumerate() {
                let y = by + (i as f64 + 1.0) * 1.4 * font;
                let x = bx + lw - 0.5 * font;
                canvas.line([x - 2.0 * font, y], [x - 0.8 * font, y], 3.0, *c);
                canvas.text(x - 2.4 * font, y, name, font, Anchor::End, false);
            }
        }
        Ok(())
    }

    /// The plot as an SVG document of `width × height` pixels.
    ///
    /// # Errors
    /// [`Error::Empty`] without data, [`Error::NonFinite`] for a NaN or infinite point.
    pub fn to_svg(&self, width: usize, height: usize) -> Result<String> {
        let mut svg = Svg(format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
        ));
        self.draw(&mut svg, width as f64, height as f64)?;
        svg.0.push_str("</svg>\n");
        Ok(svg.0)
    }

    /// The plot rasterised into an image of `width × height` pixels.
    ///
    /// # Errors
    /// As [`Plot::to_svg`], and [`Error::InvalidSize`] for a bad size.
    pub fn to_image(&self, width: usize, height: usize) -> Result<Image> {
        let mut image = Image::new(width, height, Rgb::WHITE)?;
        self.draw(&mut image, width as f64, height as f64)?;
        Ok(image)
    }

    /// Writes the plot to `path`, as SVG if it ends in `.svg`, otherwise as PNG (atomically).
    ///
    /// # Errors
    /// As [`Plot::to_image`], and [`Error::Io`] if the file cannot be written.
    pub fn save(&self, path: impl AsRef<Path>, width: usize, height: usize) -> Result<()> {
        let path = path.as_ref();
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("svg")) {
            crate::write_atomic(path, self.to_svg(width, height)?.as_bytes())
        } else {
            crate::write_atomic(path, &self.to_image(width, height)?.to_png())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 1.0, 5), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        assert_eq!(ticks(-3.0, 12.0, 4), vec![-5.0 + 5.0, 5.0, 10.0]);
        let t = ticks(0.013, 0.087, 6);
        assert!(t.iter().all(|&v| (0.013..=0.087).contains(&v)) && t.len() >= 4, "{t:?}");
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert_eq!(tick_label(2e-5, 1e-5), "2.0e-5");
    }

    #[test]
    fn svg_and_png_draw_the_same_series() {
        let plot = Plot {
            title: "error curve".into(),
            x_label: "geodesic error".into(),
            y_label: "% correspondences".into(),
            series: vec![
                Series::line("opsurf", vec![[0.0, 0.0], [0.05, 0.6], [0.1, 0.9], [0.25, 1.0]]),
                Series::scatter("poses", vec![[0.1, 0.2], [0.2, 0.3]])
                    .with_labels(vec!["a".into(), "b<".into()]),
            ],
            ..Plot::default()
        };
        let svg = plot.to_svg(400, 300).expect("valid test input");
        assert_eq!(svg.matches("<circle").count(), 2);
        assert!(svg.contains(">opsurf</text>") && svg.contains("b&lt;"));
        let png = plot.to_image(400, 300).expect("valid test input");
        // The first series' colour appears in the raster.
        let blue = PALETTE[0];
        let found = (0..300).any(|y| (0..400).any(|x| png.get(x, y) == Some(blue)));
        assert!(found);
    }

    #[test]
    fn empty_and_nan_plots_are_errors() {
        assert!(matches!(Plot::default().to_svg(100, 100), Err(Error::Empty(_))));
        let nan = Plot { series: vec![Series::line("x", vec![[0.0, f64::NAN]])], ..Plot::default() };
        assert!(matches!(nan.to_image(100, 100), Err(Error::NonFinite { index: 0, .. })));
    }

    #[test]
    fn bars_are_drawn_from_zero() {
        let plot = Plot { bars: vec![("hks".into(), 0.7), ("wks".into(), 0.3)], ..Plot::default() };
        let svg = plot.to_svg(300, 200).expect("valid test input");
        assert_eq!(svg.matches("<rect").count(), 3); // background + two bars
        assert!(svg.contains(">hks</text>"));
    }
}
