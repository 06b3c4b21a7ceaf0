//! Text in embedded-graphics' built-in bitmap fonts: no font files, no rasteriser.
//!
//! Each font exists in one charset per ISO 8859 part with the same metrics, so a label is drawn
//! glyph by glyph from Latin-1 (ASCII, `µ`, `°`, `±`, `×`) or, for Greek letters (`σ`, `λ`, `θ`,
//! the paper's symbols), from ISO 8859-7, and stays monospaced. A few common symbols outside both
//! (`→`, `≤`, `−`, `∞`, …) become ASCII spellings; anything else draws as `?`.

use embedded_graphics::mono_font::{iso_8859_1, iso_8859_7, mapping, MonoFont, MonoTextStyle};
use embedded_graphics::pixelcolor::{BinaryColor, Rgb888};
use embedded_graphics::prelude::*;
use embedded_graphics::text::{Baseline, Text};

use crate::canvas::{Canvas, Mask, Rgb};

/// One size of font in both charsets.
#[derive(Clone, Copy)]
pub(crate) struct Font {
    latin: &'static MonoFont<'static>,
    greek: &'static MonoFont<'static>,
    /// Whether `λ` comes from the 6×12 font: in embedded-graphics 0.8's ISO 8859-7 6×10, 7×13,
    /// 8×13 and 9×15 fonts the glyph at λ's place is not a λ (it reads like `ә`), and λ is the
    /// paper's energy-input rate, on many axes.
    borrow_lambda: bool,
}

/// Tick labels and legends of the colour bar.
pub(crate) static TICK: Font = Font {
    latin: &iso_8859_1::FONT_6X12,
    greek: &iso_8859_7::FONT_6X12,
    borrow_lambda: false,
};
/// Axis labels and legend entries.
pub(crate) static LABEL: Font = Font {
    latin: &iso_8859_1::FONT_7X13,
    greek: &iso_8859_7::FONT_7X13,
    borrow_lambda: true,
};
/// The chart title.
pub(crate) static TITLE: Font = Font {
    latin: &iso_8859_1::FONT_9X15_BOLD,
    greek: &iso_8859_7::FONT_9X15_BOLD,
    borrow_lambda: true,
};

/// Horizontal or vertical placement of text relative to its anchor.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Align {
    /// Anchor at the left (or top) edge.
    Start,
    /// Anchor at the centre.
    Center,
    /// Anchor at the right (or bottom) edge.
    End,
}

impl Font {
    /// Horizontal distance from one glyph to the next.
    pub(crate) fn advance(&self) -> i32 {
        (self.latin.character_size.width + self.latin.character_spacing) as i32
    }

    /// Glyph height.
    pub(crate) fn height(&self) -> i32 {
        self.latin.character_size.height as i32
    }

    /// Width in pixels of `s` as it would be drawn (before truncation).
    pub(crate) fn width(&self, s: &str) -> i32 {
        (glyphs(s).len() as i32).saturating_mul(self.advance())
    }

    /// The glyphs of `s` cut to at most `max_w` pixels, ending in `..` when cut.
    fn fit(&self, s: &str, max_w: i32) -> Vec<(char, bool)> {
        let mut g = glyphs(s);
        let max_n = (max_w.max(0) / self.advance()) as usize;
        if g.len() > max_n {
            g.truncate(max_n.saturating_sub(2));
            if max_n >= 3 {
                g.extend([('.', false), ('.', false)]);
            }
        }
        g
    }

    /// Draws `s` with its top-left corner at (x, y).
    fn draw_glyphs<D>(&self, target: &mut D, g: &[(char, bool)], x: i32, y: i32, colour: D::Color)
    where
        D: DrawTarget,
    {
        let mut buf = [0u8; 4];
        for (i, &(c, greek)) in g.iter().enumerate() {
            let mut at = Point::new(x.saturating_add(i as i32 * self.advance()), y);
            let font = match (greek, c) {
                (true, 'λ') if self.borrow_lambda => {
                    // Centred in the cell, on the same baseline.
                    let small = &iso_8859_7::FONT_6X12;
                    at += Point::new(
                        (self.latin.character_size.width as i32 - small.character_size.width as i32) / 2,
                        self.latin.baseline as i32 - small.baseline as i32,
                    );
                    small
                }
                (true, _) => self.greek,
                (false, _) => self.latin,
            };
            let style = MonoTextStyle::new(font, colour);
            // Drawing into the canvas or the mask cannot fail (their error type is Infallible).
            let _ = Text::with_baseline(c.encode_utf8(&mut buf), at, style, Baseline::Top).draw(target);
        }
    }

    /// Draws `s` horizontally, placed by `h`/`v` around (x, y), cut to `max_w` pixels. Returns the
    /// drawn width.
    #[allow(clippy::too_many_arguments)] // the text, its place and its look: all needed
    pub(crate) fn draw(
        &self,
        canvas: &mut Canvas,
        s: &str,
        (x, y): (i32, i32),
        h: Align,
        v: Align,
        max_w: i32,
        colour: Rgb,
    ) -> i32 {
        let g = self.fit(s, max_w);
        let w = g.len() as i32 * self.advance();
        let x = match h {
            Align::Start => x,
            Align::Center => x - w / 2,
            Align::End => x - w,
        };
        let y = match v {
            Align::Start => y,
            Align::Center => y - self.height() / 2,
            Align::End => y - self.height(),
        };
        self.draw_glyphs(canvas, &g, x, y, Rgb888::new(colour[0], colour[1], colour[2]));
        w
    }

    /// Draws `s` rotated a quarter turn anticlockwise (reading bottom to top, as a y-axis label),
    /// centred on (cx, cy) and cut to `max_len` pixels long.
    pub(crate) fn draw_vertical(
        &self,
        canvas: &mut Canvas,
        s: &str,
        (cx, cy): (i32, i32),
        max_len: i32,
        colour: Rgb,
    ) {
        let g = self.fit(s, max_len);
        if g.is_empty() {
            return;
        }
        let len = g.len() as i32 * self.advance();
        let mut mask = Mask::new(len as u32, self.height() as u32);
        self.draw_glyphs(&mut mask, &g, 0, 0, BinaryColor::On);
        // Mask column mx becomes canvas row bottom − mx; mask row my becomes column left + my, so
        // the tops of the letters face left.
        let (left, bottom) = (cx - self.height() / 2, cy + len / 2);
        for my in 0..mask.height {
            for mx in 0..mask.width {
                if mask.is_set(mx, my) {
                    canvas.set(left + my as i32, bottom - mx as i32, colour);
                }
            }
        }
    }
}

/// The glyphs to draw for `s`: (character, from the Greek charset).
fn glyphs(s: &str) -> Vec<(char, bool)> {
    let mut out = Vec::with_capacity(s.len());
    for c in s.chars() {
        match charset(c) {
            Some(greek) => out.push((c, greek)),
            None if c.is_control() => out.push((' ', false)),
            None => {
                let spelt = ascii_spelling(c).unwrap_or("?");
                out.extend(spelt.chars().map(|c| (c, charset(c) == Some(true))));
            }
        }
    }
    out
}

/// Which charset draws `c`: `Some(false)` Latin-1, `Some(true)` Greek, `None` neither.
fn charset(c: char) -> Option<bool> {
    if c.is_control() {
        None
    } else if c.is_ascii() || mapping::ISO_8859_1.contains(c) {
        Some(false)
    } else if mapping::ISO_8859_7.contains(c) {
        Some(true)
    } else {
        None
    }
}

/// ASCII for the symbols a gait-analysis label is likely to hold that neither charset has.
fn ascii_spelling(c: char) -> Option<&'static str> {
    Some(match c {
        '→' | '⟶' => "->",
        '←' => "<-",
        '↔' => "<->",
        '≤' => "<=",
        '≥' => ">=",
        '≠' => "!=",
        '≈' | '∼' => "~",
        '−' | '–' | '—' => "-",
        '…' => "...",
        '∞' => "inf",
        '‘' | '’' | '′' => "'",
        '“' | '”' | '″' => "\"",
        '√' => "sqrt",
        '∆' => "Δ",
        '·' | '⋅' | '•' => "·",
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn greek_comes_from_its_own_charset_and_arrows_become_ascii() {
        assert_eq!(glyphs("σ=1"), vec![('σ', true), ('=', false), ('1', false)]);
        assert_eq!(glyphs("1→2").iter().map(|g| g.0).collect::<String>(), "1->2");
        assert_eq!(glyphs("µ°\n").iter().map(|g| g.0).collect::<String>(), "µ° ");
        assert_eq!(glyphs("☃").iter().map(|g| g.0).collect::<String>(), "?");
    }

    #[test]
    fn text_is_cut_with_dots() {
        let g = LABEL.fit("abcdefghij", 5 * LABEL.advance());
        assert_eq!(g.iter().map(|g| g.0).collect::<String>(), "abc..");
        assert!(LABEL.fit("abc", 0).is_empty());
    }
}
