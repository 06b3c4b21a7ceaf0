//! The fixed colours: a colour-blind-safe categorical palette and a viridis-like colormap.

use crate::canvas::Rgb;

/// Okabe & Ito's colour-blind-safe palette (2008), reordered so the first categories (a basin's
/// "falls", "period 1", "period 2", …) are the most distinct: blue, orange, bluish green, reddish
/// purple, sky blue, vermillion, yellow, black. Category `i` gets `PALETTE[i % 8]`.
pub const PALETTE: [[u8; 3]; 8] = [
    [0x00, 0x72, 0xB2],
    [0xE6, 0x9F, 0x00],
    [0x00, 0x9E, 0x73],
    [0xCC, 0x79, 0xA7],
    [0x56, 0xB4, 0xE9],
    [0xD5, 0x5E, 0x00],
    [0xF0, 0xE4, 0x42],
    [0x00, 0x00, 0x00],
];

/// A `category_map` cell of [`crate::MISSING_CATEGORY`]: mid grey, outside the palette.
pub const MISSING_COLOUR: [u8; 3] = [0xBB, 0xBB, 0xBB];

/// The two greys of a `heat_map`'s hatch for NaN cells (light ground, darker diagonal stripes).
pub const HATCH_COLOURS: [[u8; 3]; 2] = [[0xE4, 0xE4, 0xE4], [0x99, 0x99, 0x99]];

/// The colour of category `i` in `category_map` and of series `i` in `lines`.
pub fn category_colour(i: u16) -> [u8; 3] {
    if i == crate::MISSING_CATEGORY {
        MISSING_COLOUR
    } else {
        PALETTE[usize::from(i) % PALETTE.len()]
    }
}

/// Viridis (matplotlib's perceptually uniform colormap) at nine evenly spaced points.
const VIRIDIS: [Rgb; 9] = [
    [68, 1, 84],
    [72, 40, 120],
    [62, 73, 137],
    [49, 104, 142],
    [38, 130, 142],
    [31, 158, 137],
    [53, 183, 121],
    [109, 205, 89],
    [253, 231, 37],
];

/// The heat-map colormap at `t` ∈ [0, 1] (clamped; NaN reads as 0): viridis, dark purple → yellow,
/// interpolated linearly between its control points. `colormap(0.0)` is the colour of a map's
/// minimum, `colormap(1.0)` of its maximum.
pub fn colormap(t: f64) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    core::array::from_fn(|k| (f64::from(a[k]) + (f64::from(b[k]) - f64::from(a[k])) * f).round() as u8)
}

/// Whether pixel (x, y) is on a stripe of the NaN hatch.
pub(crate) fn hatch(x: i32, y: i32) -> Rgb {
    if (x + y).rem_euclid(6) == 0 {
        HATCH_COLOURS[1]
    } else {
        HATCH_COLOURS[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_ends_are_the_control_points() {
        assert_eq!(colormap(0.0), VIRIDIS[0]);
        assert_eq!(colormap(1.0), VIRIDIS[8]);
        assert_eq!(colormap(0.5), VIRIDIS[4]);
        assert_eq!(colormap(f64::NAN), VIRIDIS[0]);
        assert_eq!(colormap(7.0), VIRIDIS[8]);
    }
}
