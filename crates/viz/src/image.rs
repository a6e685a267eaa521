//! An 8-bit RGB raster with the few drawing primitives figures need: anti-aliased lines and
//! discs (coverage from the exact distance to the shape), rectangles, bitmap text, composition.

use crate::error::{Error, Result};
use crate::font;
use std::path::Path;

/// An sRGB colour, 8 bits per channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Rgb(pub [u8; 3]);

impl Rgb {
    /// White.
    pub const WHITE: Rgb = Rgb([255, 255, 255]);
    /// Black.
    pub const BLACK: Rgb = Rgb([0, 0, 0]);
    /// A mid grey for axes and grids.
    pub const GREY: Rgb = Rgb([128, 128, 128]);

    /// From channel values in [0, 1] (clamped; NaN becomes 0).
    pub fn from_unit(r: f64, g: f64, b: f64) -> Self {
        let q = |v: f64| if v.is_nan() { 0 } else { (v.clamp(0.0, 1.0) * 255.0).round() as u8 };
        Rgb([q(r), q(g), q(b)])
    }

    /// Channels in [0, 1].
    pub fn to_unit(self) -> [f64; 3] {
        self.0.map(|c| f64::from(c) / 255.0)
    }

    /// `#rrggbb`, as SVG wants it.
    pub fn hex(self) -> String {
        format!("#{:02x}{:02x}{:02x}", self.0[0], self.0[1], self.0[2])
    }

    /// `(1 − t)·self + t·other`, per channel.
    pub fn mix(self, other: Rgb, t: f64) -> Rgb {
        let [a, b] = [self.to_unit(), other.to_unit()];
        Rgb::from_unit(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]))
    }
}

/// The largest image side accepted.
const MAX_SIDE: usize = 16_384;

/// A row-major RGB image, top row first.
#[derive(Debug, Clone, PartialEq)]
pub struct Image {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl Image {
    /// A `width × height` image filled with `background`.
    ///
    /// # Errors
    /// [`Error::InvalidSize`] if a side is 0 or above 16384.
    pub fn new(width: usize, height: usize, background: Rgb) -> Result<Self> {
        if width == 0 || height == 0 || width > MAX_SIDE || height > MAX_SIDE {
            return Err(Error::InvalidSize { width, height });
        }
        let data = background.0.iter().copied().cycle().take(3 * width * height).collect();
        Ok(Self { width, height, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The RGB bytes, row-major, top row first.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The colour at column `x`, row `y` (`None` outside).
    pub fn get(&self, x: usize, y: usize) -> Option<Rgb> {
        (x < self.width && y < self.height).then(|| {
            let i = 3 * (y * self.width + x);
            Rgb([self.data[i], self.data[i + 1], self.data[i + 2]])
        })
    }

    /// Sets the pixel at (x, y); coordinates outside the image are ignored.
    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        self.blend(x, y, c, 1.0);
    }

    /// Blends `c` over the pixel with opacity `alpha` ∈ [0, 1]; outside pixels are ignored.
    pub fn blend(&mut self, x: i64, y: i64, c: Rgb, alpha: f64) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height || alpha <= 0.0 {
            return;
        }
        let i = 3 * (y as usize * self.width + x as usize);
        let a = alpha.min(1.0);
        for k in 0..3 {
            let old = f64::from(self.data[i + k]);
            self.data[i + k] = (old + a * (f64::from(c.0[k]) - old)).round() as u8;
        }
    }

    /// Fills the axis-aligned rectangle `[x0, x1) × [y0, y1)` (clipped).
    pub fn fill_rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb) {
        for y in y0.max(0)..y1.min(self.height as i64) {
            for x in x0.max(0)..x1.min(self.width as i64) {
                self.set(x, y, c);
            }
        }
    }

    /// Paints every pixel whose centre lies within `reach` of the shape with coverage
    /// `clamp(reach + 0.5 − d, 0, 1)`, where `d(px, py)` is the distance to the shape.
    fn paint_distance(&mut self, bbox: [f64; 4], reach: f64, c: Rgb, d: impl Fn(f64, f64) -> f64) {
        let [x0, y0, x1, y1] = bbox;
        let lo = |v: f64| (v - reach - 1.0).floor().max(-1.0) as i64;
        let hi = |v: f64, max: usize| ((v + reach + 1.0).ceil() as i64).min(max as i64);
        for y in lo(y0)..=hi(y1, self.height) {
            for x in lo(x0)..=hi(x1, self.width) {
                let coverage = (reach + 0.5 - d(x as f64 + 0.5, y as f64 + 0.5)).clamp(0.0, 1.0);
                self.blend(x, y, c, coverage);
            }
        }
    }

    /// An anti-aliased segment from `p` to `q` (pixel coordinates, y down) of the given width.
    pub fn line(&mut self, p: [f64; 2], q: [f64; 2], width: f64, c: Rgb) {
        if !(p.iter().chain(&q).all(|v| v.is_finite())) {
            return;
        }
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        let len2 = dx * dx + dy * dy;
        let bbox = [p[0].min(q[0]), p[1].min(q[1]), p[0].max(q[0]), p[1].max(q[1])];
        self.paint_distance(bbox, 0.5 * width, c, |x, y| {
            let t =
                if len2 > 0.0 { (((x - p[0]) * dx + (y - p[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            ((x - p[0] - t * dx).powi(2) + (y - p[1] - t * dy).powi(2)).sqrt()
        });
    }

    /// An anti-aliased filled disc.
    pub fn disc(&mut self, centre: [f64; 2], radius: f64, c: Rgb) {
        if !(centre[0].is_finite() && centre[1].is_finite() && radius.is_finite()) {
            return;
        }
        let bbox = [centre[0], centre[1], centre[0], centre[1]];
        self.paint_distance(bbox, radius, c, |x, y| {
            ((x - centre[0]).powi(2) + (y - centre[1]).powi(2)).sqrt()
        });
    }

    /// Draws `text` with its top-left corner at (x, y), each font pixel `scale × scale` image pixels.
    pub fn text(&mut self, x: i64, y: i64, text: &str, scale: usize, c: Rgb) {
        let s = scale.max(1) as i64;
        for (i, ch) in text.chars().enumerate() {
            let left = x + i as i64 * (font::WIDTH as i64 + 1) * s;
            for (row, bits) in font::glyph(ch).iter().enumerate() {
                for col in 0..font::WIDTH {
                    if bits >> (font::WIDTH - 1 - col) & 1 == 1 {
                        let (px, py) = (left + col as i64 * s, y + row as i64 * s);
                        self.fill_rect(px, py, px + s, py + s, c);
                    }
                }
            }
        }
    }

    /// The size in pixels `(width, height)` of `text` drawn at `scale`.
    pub fn text_size(text: &str, scale: usize) -> (usize, usize) {
        (font::text_width(text) * scale.max(1), font::HEIGHT * scale.max(1))
    }

    /// Copies `other` with its top-left corner at (x, y) (clipped).
    pub fn paste(&mut self, other: &Image, x: i64, y: i64) {
        for oy in 0..other.height {
            for ox in 0..other.width {
                if let Some(c) = other.get(ox, oy) {
                    self.set(x + ox as i64, y + oy as i64, c);
                }
            }
        }
    }

    /// The images side by side, top-aligned, `gap` pixels apart, on `background`.
    ///
    /// # Errors
    /// [`Error::Empty`] for no image; [`Error::InvalidSize`] if the result is too large.
    pub fn hstack(images: &[Image], gap: usize, background: Rgb) -> Result<Image> {
        if images.is_empty() {
            return Err(Error::Empty("no image to stack"));
        }
        let width = images.iter().map(|i| i.width).sum::<usize>() + gap * (images.len() - 1);
        let height = images.iter().map(|i| i.height).max().unwrap_or(1);
        let mut out = Image::new(width, height, background)?;
        let mut x = 0;
        for image in images {
            out.paste(image, x as i64, 0);
            x += image.width + gap;
        }
        Ok(out)
    }

    /// A copy with `title` centred in a band above the image.
    ///
    /// # Errors
    /// [`Error::InvalidSize`] if the result is too large.
    pub fn with_title(&self, title: &str, scale: usize, background: Rgb) -> Result<Image> {
        let (tw, th) = Image::text_size(title, scale);
        let band = th + 2 * scale.max(1) * 3;
        let mut out = Image::new(self.width.max(tw + 8), self.height + band, background)?;
        out.text(((out.width - tw) / 2) as i64, (band - th) as i64 / 2, title, scale, Rgb::BLACK);
        out.paste(self, ((out.width - self.width) / 2) as i64, band as i64);
        Ok(out)
    }

    /// The image shrunk by an integer factor, each output pixel the mean of a `factor²` block
    /// (used to anti-alias supersampled renders).
    pub fn downsample(&self, factor: usize) -> Image {
        let f = factor.max(1);
        let (w, h) = ((self.width / f).max(1), (self.height / f).max(1));
        let mut data = Vec::with_capacity(3 * w * h);
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                let mut n = 0u32;
                for yy in y * f..((y + 1) * f).min(self.height) {
                    for xx in x * f..((x + 1) * f).min(self.width) {
                        let i = 3 * (yy * self.width + xx);
                        for (s, &v) in sum.iter_mut().zip(&self.data[i..i + 3]) {
                            *s += u32::from(v);
                        }
                        n += 1;
                    }
                }
                data.extend(sum.map(|s| ((s + n / 2) / n.max(1)) as u8));
            }
        }
        Image { width: w, height: h, data }
    }

    /// The PNG file of the image.
    pub fn to_png(&self) -> Vec<u8> {
        crate::png::encode_rgb(&self.data, self.width, self.height)
    }

    /// Writes the image as PNG to `path`, atomically (a temporary file renamed into place).
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be written; nothing is left at `path` then.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        crate::write_atomic(path.as_ref(), &self.to_png())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_empty_and_huge_sizes() {
        assert!(matches!(Image::new(0, 4, Rgb::WHITE), Err(Error::InvalidSize { width: 0, height: 4 })));
        assert!(matches!(Image::new(4, 20_000, Rgb::WHITE), Err(Error::InvalidSize { .. })));
    }

    #[test]
    fn lines_cover_their_pixels_and_nothing_far() {
        let mut img = Image::new(40, 20, Rgb::WHITE).expect("valid test input");
        img.line([5.0, 10.0], [35.0, 10.0], 2.0, Rgb::BLACK);
        // On the segment: fully covered; 3 px away: untouched.
        assert_eq!(img.get(20, 9), Some(Rgb::BLACK));
        assert_eq!(img.get(20, 10), Some(Rgb::BLACK));
        assert_eq!(img.get(20, 14), Some(Rgb::WHITE));
        assert_eq!(img.get(38, 10), Some(Rgb::WHITE));
    }

    #[test]
    fn text_draws_known_glyph_pixels() {
        let mut img = Image::new(20, 10, Rgb::WHITE).expect("valid test input");
        img.text(0, 0, "1", 1, Rgb::BLACK);
        // The glyph "1": its stem is column 2 in every row but the last which spans columns 1..=3.
        for row in 0..7 {
            assert_eq!(img.get(2, row), Some(Rgb::BLACK), "row {row}");
        }
        assert_eq!(img.get(0, 3), Some(Rgb::WHITE));
        assert_eq!(Image::text_size("12", 2), (22, 14));
    }

    #[test]
    fn downsample_averages_blocks() {
        let mut img = Image::new(4, 2, Rgb::WHITE).expect("valid test input");
        img.fill_rect(0, 0, 1, 2, Rgb::BLACK);
        let small = img.downsample(2);
        assert_eq!((small.width(), small.height()), (2, 1));
        assert_eq!(small.get(0, 0), Some(Rgb([128, 128, 128])));
        assert_eq!(small.get(1, 0), Some(Rgb::WHITE));
    }

    #[test]
    fn stacking_places_images_side_by_side() {
        let a = Image::new(3, 2, Rgb::BLACK).expect("valid test input");
        let b = Image::new(2, 4, Rgb([255, 0, 0])).expect("valid test input");
        let s = Image::hstack(&[a, b], 1, Rgb::WHITE).expect("valid test input");
        assert_eq!((s.width(), s.height()), (6, 4));
        assert_eq!(s.get(0, 0), Some(Rgb::BLACK));
        assert_eq!(s.get(3, 0), Some(Rgb::WHITE));
        assert_eq!(s.get(4, 3), Some(Rgb([255, 0, 0])));
        assert_eq!(s.get(0, 3), Some(Rgb::WHITE));
    }
}
