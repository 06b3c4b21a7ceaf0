//! The RGB framebuffer every chart draws into, a one-bit mask for rotated text, and PNG encoding.
//!
//! embedded-graphics draws into anything that implements [`DrawTarget`]; a `Vec` of RGB triples is
//! the simplest such thing that can also be handed to the `png` encoder as it is. Its own
//! `Framebuffer` type needs the size as a const generic, and chart sizes are chosen at run time.

use core::convert::Infallible;

use embedded_graphics::pixelcolor::{BinaryColor, Rgb888, RgbColor};
use embedded_graphics::prelude::*;
use embedded_graphics::primitives::{Line, PrimitiveStyle};

use crate::PlotError;

/// An 8-bit RGB colour, the PNG's own pixel layout.
pub(crate) type Rgb = [u8; 3];

/// A rectangle of pixels, corners included.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Rect {
    pub(crate) x0: i32,
    pub(crate) y0: i32,
    pub(crate) x1: i32,
    pub(crate) y1: i32,
}

/// A width × height RGB image, row-major from the top-left corner.
pub(crate) struct Canvas {
    pub(crate) width: u32,
    pub(crate) height: u32,
    px: Vec<Rgb>,
}

impl Canvas {
    /// A canvas filled with `background`. The caller bounds the size (`crate::check_size`).
    pub(crate) fn new(width: u32, height: u32, background: Rgb) -> Self {
        Canvas {
            width,
            height,
            px: vec![background; width as usize * height as usize],
        }
    }

    /// The whole canvas as a [`Rect`].
    pub(crate) fn bounds(&self) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: self.width as i32 - 1,
            y1: self.height as i32 - 1,
        }
    }

    /// Sets one pixel; pixels off the canvas are dropped, so callers never clip single points.
    pub(crate) fn set(&mut self, x: i32, y: i32, c: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            self.px[y as usize * self.width as usize + x as usize] = c;
        }
    }

    /// The pixel at (x, y), `None` off the canvas.
    #[cfg(test)]
    pub(crate) fn get(&self, x: i32, y: i32) -> Option<Rgb> {
        (x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height)
            .then(|| self.px[y as usize * self.width as usize + x as usize])
    }

    /// Fills the rectangle with corners (x0, y0) and (x1, y1), both included, in either order;
    /// clipped to the canvas first so a huge rectangle costs no more than the canvas.
    pub(crate) fn fill_rect(&mut self, x0: i32, y0: i32, x1: i32, y1: i32, c: Rgb) {
        let b = self.bounds();
        let (xa, xb) = (x0.min(x1).max(b.x0), x0.max(x1).min(b.x1));
        let (ya, yb) = (y0.min(y1).max(b.y0), y0.max(y1).min(b.y1));
        for y in ya..=yb {
            let row = y as usize * self.width as usize;
            for x in xa..=xb {
                self.px[row + x as usize] = c;
            }
        }
    }

    /// The outline of a rectangle, one pixel wide.
    pub(crate) fn stroke_rect(&mut self, r: Rect, c: Rgb) {
        self.fill_rect(r.x0, r.y0, r.x1, r.y0, c);
        self.fill_rect(r.x0, r.y1, r.x1, r.y1, c);
        self.fill_rect(r.x0, r.y0, r.x0, r.y1, c);
        self.fill_rect(r.x1, r.y0, r.x1, r.y1, c);
    }

    /// A straight line between two points in pixel coordinates, clipped to `clip` before it is
    /// rasterised: data can map far outside the canvas, and Bresenham over a billion pixels that
    /// are then thrown away would take seconds. Non-finite ends draw nothing.
    pub(crate) fn line(&mut self, a: (f64, f64), b: (f64, f64), clip: Rect, c: Rgb, width: u32) {
        let Some((a, b)) = clip_segment(a, b, clip) else {
            return;
        };
        let p = |q: (f64, f64)| Point::new(q.0.round() as i32, q.1.round() as i32);
        let style = PrimitiveStyle::with_stroke(Rgb888::new(c[0], c[1], c[2]), width.max(1));
        let Ok(()) = Line::new(p(a), p(b)).into_styled(style).draw(self);
    }

    /// A vertical dashed line at column `x` from `y0` to `y1` (`dash` on, `gap` off).
    pub(crate) fn dashed_vline(&mut self, x: i32, y0: i32, y1: i32, dash: i32, gap: i32, c: Rgb) {
        let mut y = y0.min(y1);
        while y <= y0.max(y1) {
            self.fill_rect(x, y, x, (y + dash - 1).min(y0.max(y1)), c);
            y = y.saturating_add(dash + gap);
        }
    }

    /// The image as PNG bytes (8-bit RGB).
    pub(crate) fn encode_png(&self) -> Result<Vec<u8>, PlotError> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let encode_err = |e: png::EncodingError| PlotError::Encode(e.to_string());
        let mut writer = enc.write_header().map_err(encode_err)?;
        writer
            .write_image_data(self.px.as_flattened())
            .map_err(encode_err)?;
        writer.finish().map_err(encode_err)?;
        Ok(out)
    }
}

impl OriginDimensions for Canvas {
    fn size(&self) -> Size {
        Size::new(self.width, self.height)
    }
}

impl DrawTarget for Canvas {
    type Color = Rgb888;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            self.set(p.x, p.y, [c.r(), c.g(), c.b()]);
        }
        Ok(())
    }
}

/// A one-bit image: text is drawn here first when it has to be rotated onto the canvas.
pub(crate) struct Mask {
    pub(crate) width: u32,
    pub(crate) height: u32,
    bits: Vec<bool>,
}

impl Mask {
    /// An all-clear mask.
    pub(crate) fn new(width: u32, height: u32) -> Self {
        Mask {
            width,
            height,
            bits: vec![false; width as usize * height as usize],
        }
    }

    /// Whether (x, y) is set; false off the mask.
    pub(crate) fn is_set(&self, x: u32, y: u32) -> bool {
        x < self.width && y < self.height && self.bits[y as usize * self.width as usize + x as usize]
    }
}

impl OriginDimensions for Mask {
    fn size(&self) -> Size {
        Size::new(self.width, self.height)
    }
}

impl DrawTarget for Mask {
    type Color = BinaryColor;
    type Error = Infallible;

    fn draw_iter<I>(&mut self, pixels: I) -> Result<(), Self::Error>
    where
        I: IntoIterator<Item = Pixel<Self::Color>>,
    {
        for Pixel(p, c) in pixels {
            if p.x >= 0 && p.y >= 0 && (p.x as u32) < self.width && (p.y as u32) < self.height {
                self.bits[p.y as usize * self.width as usize + p.x as usize] = c.is_on();
            }
        }
        Ok(())
    }
}

/// Liang–Barsky: the part of segment a–b inside `r`, or `None` when none of it is (or an end is
/// not finite).
///
/// A clipped end is computed on the edge that cut it (x fixed, y from the slope), not as
/// `a + t (b − a)`: with ends at ±1e300 the parameter form loses every digit of the result.
fn clip_segment(a: (f64, f64), b: (f64, f64), r: Rect) -> Option<((f64, f64), (f64, f64))> {
    if ![a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    if !(dx.is_finite() && dy.is_finite()) {
        // Ends so far apart the difference overflows: halve both and try again (nothing visible
        // can be lost, the canvas is a few thousand pixels).
        return clip_segment((a.0 / 2.0, a.1 / 2.0), (b.0 / 2.0, b.1 / 2.0), half(r))
            .map(|(p, q)| ((p.0 * 2.0, p.1 * 2.0), (q.0 * 2.0, q.1 * 2.0)));
    }
    let (x0, x1, y0, y1) = (f64::from(r.x0), f64::from(r.x1), f64::from(r.y0), f64::from(r.y1));
    // (p, q, the edge): the segment is inside the edge where p t ≤ q.
    let edges = [
        (-dx, a.0 - x0, Edge::X(x0)),
        (dx, x1 - a.0, Edge::X(x1)),
        (-dy, a.1 - y0, Edge::Y(y0)),
        (dy, y1 - a.1, Edge::Y(y1)),
    ];
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    let (mut e0, mut e1) = (None, None);
    for (p, q, edge) in edges {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 && t > t0 {
                (t0, e0) = (t, Some(edge));
            } else if p > 0.0 && t < t1 {
                (t1, e1) = (t, Some(edge));
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let on = |edge: Option<Edge>, end: (f64, f64)| -> (f64, f64) {
        let p = match edge {
            None => end,
            Some(Edge::X(x)) => (x, a.1 + (x - a.0) / dx * dy),
            Some(Edge::Y(y)) => (a.0 + (y - a.1) / dy * dx, y),
        };
        (p.0.clamp(x0, x1), p.1.clamp(y0, y1))
    };
    Some((on(e0, a), on(e1, b)))
}

/// A clipping edge: a column or a row.
#[derive(Clone, Copy)]
enum Edge {
    X(f64),
    Y(f64),
}

/// `r` with its coordinates halved (rounded outwards).
fn half(r: Rect) -> Rect {
    Rect {
        x0: r.x0.div_euclid(2),
        y0: r.y0.div_euclid(2),
        x1: (r.x1 + 1).div_euclid(2),
        y1: (r.y1 + 1).div_euclid(2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_keeps_the_inside_part() {
        let r = Rect {
            x0: 0,
            y0: 0,
            x1: 10,
            y1: 10,
        };
        let (a, b) = clip_segment((-1e12, 5.0), (1e12, 5.0), r).unwrap();
        assert_eq!((a, b), ((0.0, 5.0), (10.0, 5.0)));
        assert!(clip_segment((-5.0, -5.0), (-1.0, 20.0), r).is_none());
        assert!(clip_segment((f64::NAN, 0.0), (1.0, 1.0), r).is_none());
        let (a, b) = clip_segment((5.0, 5.0), (5.0, -1e300), r).unwrap();
        assert_eq!((a, b), ((5.0, 5.0), (5.0, 0.0)));
        let (a, b) = clip_segment((-f64::MAX, 2.0), (f64::MAX, 2.0), r).unwrap();
        assert_eq!((a, b), ((0.0, 2.0), (10.0, 2.0)));
    }

    #[test]
    fn a_huge_line_is_cheap_and_stays_on_the_canvas() {
        let mut c = Canvas::new(20, 10, [255; 3]);
        c.line((-1e300, 5.0), (1e300, 5.0), c.bounds(), [0; 3], 1);
        assert_eq!(c.get(0, 5), Some([0; 3]));
        assert_eq!(c.get(19, 5), Some([0; 3]));
        assert_eq!(c.get(5, 4), Some([255; 3]));
    }
}
