//! Colour maps for scalar fields and the position colouring used to show correspondences.

use crate::error::{Error, Result};
use crate::image::Rgb;

/// A colour map from [0, 1] to colours, by piecewise-linear interpolation of anchor colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Colormap {
    /// Perceptually uniform dark-blue → green → yellow (matplotlib's viridis anchor colours):
    /// the default for non-negative fields such as distances and errors.
    #[default]
    Viridis,
    /// Diverging blue → light grey → red, for signed fields centred on 0.
    Coolwarm,
    /// Light grey → black, for print.
    Greys,
}

impl Colormap {
    fn anchors(self) -> &'static [[u8; 3]] {
        match self {
            Colormap::Viridis => &[
                [0x44, 0x01, 0x54],
                [0x47, 0x2d, 0x7b],
                [0x3b, 0x52, 0x8b],
                [0x2c, 0x72, 0x8e],
                [0x21, 0x91, 0x8c],
                [0x28, 0xae, 0x80],
                [0x5e, 0xc9, 0x62],
                [0xad, 0xdc, 0x30],
                [0xfd, 0xe7, 0x25],
            ],
            Colormap::Coolwarm => &[
                [0x3b, 0x4c, 0xc0],
                [0x8d, 0xb0, 0xfe],
                [0xdd, 0xdd, 0xdd],
                [0xf4, 0x9a, 0x7b],
                [0xb4, 0x04, 0x26],
            ],
            Colormap::Greys => &[[0xf0, 0xf0, 0xf0], [0x00, 0x00, 0x00]],
        }
    }

    /// The colour at `t` (clamped to [0, 1]; NaN gives the lowest colour).
    pub fn at(self, t: f64) -> Rgb {
        let anchors = self.anchors();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let s = t * (anchors.len() - 1) as f64;
        let i = (s.floor() as usize).min(anchors.len() - 2);
        Rgb(anchors[i]).mix(Rgb(anchors[i + 1]), s - i as f64)
    }
}

/// One colour per value: `values` mapped linearly from `range` (default: their min and max;
/// for [`Colormap::Coolwarm`] the default is symmetric about 0) onto `map`.
///
/// # Errors
/// [`Error::NonFinite`] naming the first NaN or infinite value; [`Error::Empty`] for no value.
pub fn scalar_colors(values: &[f64], map: Colormap, range: Option<(f64, f64)>) -> Result<Vec<Rgb>> {
    if values.is_empty() {
        return Err(Error::Empty("no scalar value"));
    }
    if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NonFinite { what: "scalar field", index, value });
    }
    let (lo, hi) = range.unwrap_or_else(|| {
        let lo = values.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if map == Colormap::Coolwarm {
            let m = lo.abs().max(hi.abs());
            (-m, m)
        } else {
            (lo, hi)
        }
    });
    let span = if hi > lo { hi - lo } else { 1.0 };
    Ok(values.iter().map(|v| map.at((v - lo) / span)).collect())
}

/// The classic correspondence colouring: each vertex coloured by its position normalised to
/// the bounding box (x → red, y → green, z → blue, lifted to [0.15, 0.95] so no colour is black).
/// Transferring these colours through a map shows where each part of the source lands.
pub fn position_colors(positions: &[[f64; 3]]) -> Vec<Rgb> {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    positions
        .iter()
        .map(|p| {
            let t = |k: usize| {
                let span = hi[k] - lo[k];
                0.15 + 0.8 * if span > 0.0 { (p[k] - lo[k]) / span } else { 0.5 }
            };
            Rgb::from_unit(t(0), t(1), t(2))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_hit_their_end_anchors() {
        assert_eq!(Colormap::Viridis.at(0.0), Rgb([0x44, 0x01, 0x54]));
        assert_eq!(Colormap::Viridis.at(1.0), Rgb([0xfd, 0xe7, 0x25]));
        assert_eq!(Colormap::Coolwarm.at(0.5), Rgb([0xdd, 0xdd, 0xdd]));
        assert_eq!(Colormap::Greys.at(2.0), Rgb::BLACK);
    }

    #[test]
    fn scalar_colors_use_the_range_and_reject_nan() {
        let c = scalar_colors(&[0.0, 5.0, 10.0], Colormap::Greys, None).expect("valid test input");
        assert_eq!(c[0], Rgb([0xf0, 0xf0, 0xf0]));
        assert_eq!(c[2], Rgb::BLACK);
        // Signed fields are centred: 0 maps to the middle colour.
        let s = scalar_colors(&[-1.0, 0.0, 0.5], Colormap::Coolwarm, None).expect("valid test input");
        assert_eq!(s[1], Rgb([0xdd, 0xdd, 0xdd]));
        assert!(matches!(
            scalar_colors(&[1.0, f64::NAN], Colormap::Viridis, None),
            Err(Error::NonFinite { index: 1, .. })
        ));
    }

    #[test]
    fn position_colors_span_the_box() {
        let c = position_colors(&[[0.0, 0.0, 0.0], [2.0, 1.0, 4.0]]);
        assert_eq!(c[0], Rgb::from_unit(0.15, 0.15, 0.15));
        assert_eq!(c[1], Rgb::from_unit(0.95, 0.95, 0.95));
    }
}
