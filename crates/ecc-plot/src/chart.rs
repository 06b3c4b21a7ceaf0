//! What every chart shares: margins, the plot rectangle and its axes, ticks, frame, labels, title,
//! legend and markers.

use crate::canvas::{Canvas, Rect, Rgb};
use crate::colour;
use crate::text::{Align, Font, LABEL, TICK, TITLE};
use crate::ticks::{self, Tick};
use crate::Axes;

/// The background.
pub(crate) const WHITE: Rgb = [255; 3];
/// The frame, tick marks and text.
pub(crate) const INK: Rgb = [30; 3];
/// Grid lines at labelled ticks: faint enough that data always stands out.
const GRID: Rgb = [228; 3];
/// The outer margin.
const PAD: i32 = 10;
/// Length of a labelled tick mark (minor ticks are shorter).
const TICK_LEN: i32 = 5;

/// An axis as asked for: [lo, hi] in axis units (log10 of the value when `log`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct AxisSpec {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    pub(crate) log: bool,
}

/// An axis with its ticks.
pub(crate) struct Axis {
    pub(crate) lo: f64,
    pub(crate) hi: f64,
    log: bool,
    ticks: Vec<Tick>,
}

impl Axis {
    /// The axis units of a data value: itself, or its log10; `None` where a log axis cannot show
    /// it (zero, negative) or the value is NaN.
    pub(crate) fn unit(&self, v: f64) -> Option<f64> {
        match (self.log, v) {
            (_, v) if v.is_nan() => None,
            (true, v) if v <= 0.0 => None,
            (true, v) => Some(v.log10()),
            (false, v) => Some(v),
        }
    }

    /// The ticks for `spec`, aiming at `target` labelled ones.
    fn new(spec: AxisSpec, target: usize) -> Axis {
        let ticks = if spec.log {
            ticks::log_ticks(spec.lo, spec.hi, target)
        } else {
            ticks::linear_ticks(spec.lo, spec.hi, target)
        };
        Axis {
            lo: spec.lo,
            hi: spec.hi,
            log: spec.log,
            ticks,
        }
    }

    /// The labelled ticks.
    fn major(&self) -> impl Iterator<Item = &Tick> {
        self.ticks.iter().filter(|t| !t.label.is_empty())
    }
}

/// The plot rectangle (its frame's pixels) with the axes mapped onto it.
pub(crate) struct Plot {
    pub(crate) frame: Rect,
    pub(crate) x: Axis,
    pub(crate) y: Axis,
}

impl Plot {
    /// Pixel column (continuous) of x axis units: `lo` on the left frame line, `hi` on the right.
    pub(crate) fn px(&self, u: f64) -> f64 {
        let f = self.frame;
        f64::from(f.x0) + (u - self.x.lo) / (self.x.hi - self.x.lo) * f64::from(f.x1 - f.x0)
    }

    /// Pixel row (continuous) of y axis units: `lo` on the bottom frame line, `hi` on the top.
    pub(crate) fn py(&self, u: f64) -> f64 {
        let f = self.frame;
        f64::from(f.y1) - (u - self.y.lo) / (self.y.hi - self.y.lo) * f64::from(f.y1 - f.y0)
    }

    /// The pixel position of a data point, `None` where an axis cannot show it.
    pub(crate) fn point(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        Some((self.px(self.x.unit(x)?), self.py(self.y.unit(y)?)))
    }

    /// The x axis units at the centre of pixel column `px` (the inverse of [`Plot::px`]).
    pub(crate) fn x_at(&self, px: i32) -> f64 {
        let f = self.frame;
        self.x.lo + f64::from(px - f.x0) / f64::from(f.x1 - f.x0) * (self.x.hi - self.x.lo)
    }

    /// The y axis units at the centre of pixel row `py` (the inverse of [`Plot::py`]).
    pub(crate) fn y_at(&self, py: i32) -> f64 {
        let f = self.frame;
        self.y.lo + f64::from(f.y1 - py) / f64::from(f.y1 - f.y0) * (self.y.hi - self.y.lo)
    }

    /// The pixels inside the frame.
    pub(crate) fn inner(&self) -> Rect {
        let f = self.frame;
        Rect {
            x0: f.x0 + 1,
            y0: f.y0 + 1,
            x1: f.x1 - 1,
            y1: f.y1 - 1,
        }
    }
}

/// Lays out a chart of `canvas`'s size: title on top, x ticks and label below, y label (rotated)
/// and ticks on the left, and `panel_w` pixels on the right for a legend or colour bar. The tick
/// counts follow the plot's size, and the x ticks thin out until their labels do not touch.
pub(crate) fn layout(canvas: &Canvas, axes: &Axes, x: AxisSpec, y: AxisSpec, panel_w: i32) -> Plot {
    let (w, h) = (canvas.width as i32, canvas.height as i32);
    let top = PAD
        + if axes.title.is_empty() {
            6
        } else {
            TITLE.height() + 10
        };
    let bottom = h
        - 1
        - PAD
        - TICK_LEN
        - 4
        - TICK.height()
        - if axes.x_label.is_empty() {
            0
        } else {
            8 + LABEL.height()
        };
    let y_axis = Axis::new(y, ((bottom - top) / 60).clamp(3, 8) as usize);
    let y_label_w = y_axis.major().map(|t| TICK.width(&t.label)).max().unwrap_or(0);
    let left =
        PAD + if axes.y_label.is_empty() {
            0
        } else {
            LABEL.height() + 8
        } + y_label_w
            + 4
            + TICK_LEN;
    let right = w - 1 - panel_w.clamp(0, w / 3) - 24;
    let mut plot = Plot {
        frame: Rect {
            x0: left,
            y0: top,
            x1: right,
            y1: bottom,
        },
        x: Axis::new(x, 3),
        y: y_axis,
    };
    for target in (3..=10).rev() {
        plot.x = Axis::new(x, target);
        if x_labels_fit(&plot) {
            break;
        }
    }
    thin_x_labels(&mut plot);
    plot
}

/// Whether neighbouring x tick labels keep at least 12 pixels apart.
fn x_labels_fit(plot: &Plot) -> bool {
    let mut placed: Vec<(f64, i32)> = plot
        .x
        .major()
        .map(|t| (plot.px(t.at), TICK.width(&t.label)))
        .collect();
    placed.sort_by(|a, b| a.0.total_cmp(&b.0));
    placed
        .windows(2)
        .all(|p| p[1].0 - p[0].0 >= f64::from(p[0].1 + p[1].1) / 2.0 + 12.0)
}

/// Drops every other x label (keeping the tick) until the rest fit: the last resort of a narrow
/// chart with long labels.
fn thin_x_labels(plot: &mut Plot) {
    while !x_labels_fit(plot) && plot.x.major().count() > 2 {
        let mut keep = true;
        for t in plot.x.ticks.iter_mut().filter(|t| !t.label.is_empty()) {
            if !keep {
                t.label.clear();
            }
            keep = !keep;
        }
    }
}

/// Faint grid lines at the labelled ticks, under the data.
pub(crate) fn draw_grid(canvas: &mut Canvas, plot: &Plot) {
    let r = plot.inner();
    for t in plot.x.major() {
        let x = plot.px(t.at).round() as i32;
        if (r.x0..=r.x1).contains(&x) {
            canvas.fill_rect(x, r.y0, x, r.y1, GRID);
        }
    }
    for t in plot.y.major() {
        let y = plot.py(t.at).round() as i32;
        if (r.y0..=r.y1).contains(&y) {
            canvas.fill_rect(r.x0, y, r.x1, y, GRID);
        }
    }
}

/// The frame, tick marks and labels, axis labels and title, over the data.
pub(crate) fn draw_axes(canvas: &mut Canvas, plot: &Plot, axes: &Axes) {
    let f = plot.frame;
    canvas.stroke_rect(f, INK);
    let mut last_y_label = i32::MIN;
    for t in &plot.y.ticks {
        let y = plot.py(t.at).round() as i32;
        if !(f.y0..=f.y1).contains(&y) {
            continue;
        }
        let len = if t.label.is_empty() { 3 } else { TICK_LEN };
        canvas.fill_rect(f.x0 - len, y, f.x0 - 1, y, INK);
        // Skip a label that would touch the one below it (a very short chart).
        if !t.label.is_empty() && (last_y_label == i32::MIN || last_y_label - y >= TICK.height() + 2) {
            TICK.draw(
                canvas,
                &t.label,
                (f.x0 - TICK_LEN - 4, y),
                Align::End,
                Align::Center,
                f.x0,
                INK,
            );
            last_y_label = y;
        }
    }
    for t in &plot.x.ticks {
        let x = plot.px(t.at).round() as i32;
        if !(f.x0..=f.x1).contains(&x) {
            continue;
        }
        let len = if t.label.is_empty() { 3 } else { TICK_LEN };
        canvas.fill_rect(x, f.y1 + 1, x, f.y1 + len, INK);
        if !t.label.is_empty() {
            TICK.draw(
                canvas,
                &t.label,
                (x, f.y1 + TICK_LEN + 4),
                Align::Center,
                Align::Start,
                i32::MAX,
                INK,
            );
        }
    }
    let w = canvas.width as i32;
    let mid_x = (f.x0 + f.x1) / 2;
    if !axes.x_label.is_empty() {
        let y = f.y1 + TICK_LEN + 4 + TICK.height() + 8;
        centred(canvas, LABEL, &axes.x_label, mid_x, y, f.x1 - f.x0, w);
    }
    if !axes.y_label.is_empty() {
        LABEL.draw_vertical(
            canvas,
            &axes.y_label,
            (PAD + LABEL.height() / 2, (f.y0 + f.y1) / 2),
            f.y1 - f.y0,
            INK,
        );
    }
    if !axes.title.is_empty() {
        centred(canvas, TITLE, &axes.title, mid_x, PAD, f.x1 - f.x0, w);
    }
}

/// Text centred on the plot when it fits there, else on the image, cut to the image's width.
fn centred(canvas: &mut Canvas, font: Font, s: &str, mid_x: i32, y: i32, plot_w: i32, w: i32) {
    let x = if font.width(s) <= plot_w { mid_x } else { w / 2 };
    font.draw(canvas, s, (x, y), Align::Center, Align::Start, w - 2 * PAD, INK);
}

/// The little picture in front of a legend entry.
#[derive(Clone, Copy)]
pub(crate) enum Swatch {
    /// A filled square (a category).
    Fill(Rgb),
    /// The NaN hatch of a heat map.
    Hatch,
    /// A line through a marker (a series).
    Series(Rgb, Marker),
    /// The upward arrow of a value beyond the top (+inf).
    Arrow(Rgb),
}

/// One legend row.
pub(crate) struct Entry {
    pub(crate) swatch: Swatch,
    pub(crate) label: String,
}

/// Width of the swatch column.
const SWATCH_W: i32 = 20;
/// Height of one legend row.
const ROW_H: i32 = 19;

/// The width a legend of `entries` needs, at most `max_w`.
pub(crate) fn legend_width(entries: &[Entry], max_w: i32) -> i32 {
    let text = entries.iter().map(|e| LABEL.width(&e.label)).max().unwrap_or(0);
    (8 + SWATCH_W + 6 + text + 8).min(max_w)
}

/// Draws a framed legend with its top-left corner at (x, y), `w` wide and at most `max_h` tall;
/// entries that do not fit are summed up in a last row "+N more".
pub(crate) fn draw_legend(canvas: &mut Canvas, (x, y): (i32, i32), w: i32, max_h: i32, entries: &[Entry]) {
    if entries.is_empty() {
        return;
    }
    let fit = ((max_h - 8) / ROW_H).max(1) as usize;
    let (shown, more) = if entries.len() > fit {
        (fit - 1, entries.len() - (fit - 1))
    } else {
        (entries.len(), 0)
    };
    let rows = shown + usize::from(more > 0);
    let h = 8 + rows as i32 * ROW_H;
    canvas.fill_rect(x, y, x + w - 1, y + h - 1, WHITE);
    canvas.stroke_rect(
        Rect {
            x0: x,
            y0: y,
            x1: x + w - 1,
            y1: y + h - 1,
        },
        [170; 3],
    );
    let text_x = x + 8 + SWATCH_W + 6;
    let text_w = w - (text_x - x) - 4;
    for (i, e) in entries.iter().take(shown).enumerate() {
        let cy = y + 4 + i as i32 * ROW_H + ROW_H / 2;
        draw_swatch(canvas, x + 8, cy, e.swatch);
        LABEL.draw(
            canvas,
            &e.label,
            (text_x, cy),
            Align::Start,
            Align::Center,
            text_w,
            INK,
        );
    }
    if more > 0 {
        let cy = y + 4 + shown as i32 * ROW_H + ROW_H / 2;
        LABEL.draw(
            canvas,
            &format!("+{more} more"),
            (text_x, cy),
            Align::Start,
            Align::Center,
            text_w,
            INK,
        );
    }
}

/// A swatch whose left edge is `x`, centred on row `cy`.
fn draw_swatch(canvas: &mut Canvas, x: i32, cy: i32, s: Swatch) {
    let (x1, y0, y1) = (x + SWATCH_W - 1, cy - 6, cy + 6);
    match s {
        Swatch::Fill(c) => {
            canvas.fill_rect(x + 3, y0, x1 - 3, y1, c);
            canvas.stroke_rect(
                Rect {
                    x0: x + 3,
                    y0,
                    x1: x1 - 3,
                    y1,
                },
                [120; 3],
            );
        }
        Swatch::Hatch => {
            for yy in y0..=y1 {
                for xx in x + 3..=x1 - 3 {
                    canvas.set(xx, yy, colour::hatch(xx, yy));
                }
            }
            canvas.stroke_rect(
                Rect {
                    x0: x + 3,
                    y0,
                    x1: x1 - 3,
                    y1,
                },
                [120; 3],
            );
        }
        Swatch::Series(c, m) => {
            canvas.fill_rect(x, cy, x1, cy + 1, c);
            draw_marker(canvas, x + SWATCH_W / 2, cy, m, c);
        }
        Swatch::Arrow(c) => draw_up_arrow(canvas, x + SWATCH_W / 2, y0, c),
    }
}

/// Point markers, told apart by shape as well as colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Marker {
    Circle,
    Square,
    Diamond,
    TriangleUp,
    TriangleDown,
}

impl Marker {
    /// The marker of series `i`: five shapes, so with the eight colours the first forty series
    /// all look different.
    pub(crate) fn nth(i: usize) -> Marker {
        [
            Marker::Circle,
            Marker::Square,
            Marker::Diamond,
            Marker::TriangleUp,
            Marker::TriangleDown,
        ][i % 5]
    }
}

/// Radius of a marker in pixels.
const MARKER_R: i32 = 4;

/// A filled marker centred on (cx, cy).
pub(crate) fn draw_marker(canvas: &mut Canvas, cx: i32, cy: i32, m: Marker, c: Rgb) {
    let r = MARKER_R;
    for dy in -r..=r {
        // Half-width of the shape at row dy.
        let half = match m {
            Marker::Circle => (f64::from(r * r - dy * dy).sqrt() + 0.3) as i32,
            Marker::Square => r - 1,
            Marker::Diamond => r - dy.abs(),
            Marker::TriangleUp => (dy + r) / 2,
            Marker::TriangleDown => (r - dy) / 2,
        };
        if m == Marker::Square && dy.abs() > r - 1 {
            continue;
        }
        canvas.fill_rect(cx - half, cy + dy, cx + half, cy + dy, c);
    }
}

/// An upward arrow whose tip is at (cx, tip_y): a value beyond the top of the axis (+inf).
pub(crate) fn draw_up_arrow(canvas: &mut Canvas, cx: i32, tip_y: i32, c: Rgb) {
    for dy in 0..7 {
        canvas.fill_rect(cx - dy * 5 / 7, tip_y + dy, cx + dy * 5 / 7, tip_y + dy, c);
    }
    canvas.fill_rect(cx - 1, tip_y + 7, cx + 1, tip_y + 13, c);
}
