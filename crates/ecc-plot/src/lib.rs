//! # ecc-plot — the gait-analysis charts as PNG bytes
//!
//! Four charts, each a function from plain data to the bytes of a PNG file, so `ecc-sim` can
//! write a picture next to each CSV of its analysis commands:
//!
//! - [`scatter`]: a bifurcation diagram (or any cloud of points), with dashed vertical marks
//!   for the located period doublings;
//! - [`category_map`]: a basin of attraction, one category per cell of a regular grid;
//! - [`heat_map`]: a design map, a metric over two parameters with "no gait" cells hatched;
//! - [`lines`]: mean first-passage times against noise for several controllers, with
//!   confidence intervals and a log axis.
//!
//! Why [`embedded_graphics`] and [`png`] instead of a plotting stack: the charts are made on
//! headless CI machines and robots' computers that have no system fonts, no Cairo/FreeType or
//! other C libraries and no Python. embedded-graphics brings its own bitmap fonts and draws
//! lines, shapes and text into a framebuffer this crate owns (`Vec<[u8; 3]>`), and the `png`
//! crate encodes it in pure Rust. The output is therefore the same bytes on every machine.
//!
//! No input panics: NaN and infinite values are skipped or drawn as "missing" (each function
//! says which), and what cannot be drawn at all (no data, a grid whose size does not match,
//! ranges that overflow, an absurd image size) is a [`PlotError`].
//!
//! ```
//! use ecc_plot::{scatter, Axes};
//!
//! let points: Vec<(f64, f64)> = (0..200).map(|i| (i as f64 * 1e-4, (i as f64 * 0.1).sin())).collect();
//! let axes = Axes::new("Bifurcation diagram", "slope (rad)", "step period (s)");
//! let png = scatter(&axes, &points, &[(0.0152, "1->2".to_string())]).unwrap();
//! assert_eq!(&png[1..4], b"PNG");
//! ```
#![warn(missing_docs)]
#![deny(unsafe_code)]

mod canvas;
mod chart;
mod colour;
mod text;
mod ticks;

use std::collections::BTreeSet;

use canvas::{Canvas, Rect};
use chart::{AxisSpec, Entry, Marker, Plot, Swatch, INK, WHITE};
use text::{Align, LABEL, TICK};

pub use colour::{category_colour, colormap, HATCH_COLOURS, MISSING_COLOUR, PALETTE};

/// The size of a chart unless [`Axes::size`] says otherwise: (width, height) in pixels.
pub const DEFAULT_SIZE: (u32, u32) = (900, 600);
/// The smallest chart that still has room for its ticks, labels and legend.
pub const MIN_SIZE: (u32, u32) = (320, 240);
/// The largest width or height accepted (8192 × 8192 × 3 bytes is 200 MB of framebuffer).
pub const MAX_SIDE: u32 = 8192;
/// The category of a `category_map` cell that is missing or undecided, drawn in
/// [`MISSING_COLOUR`].
pub const MISSING_CATEGORY: u16 = u16::MAX;
/// The colour of a [`scatter`] point.
pub const DOT_COLOUR: [u8; 3] = PALETTE[0];
/// The colour of a [`scatter`] mark and its label.
pub const MARK_COLOUR: [u8; 3] = PALETTE[5];

/// The words around a chart, and its size.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Axes {
    /// Centred above the plot; empty for none.
    pub title: String,
    /// Below the x axis; empty for none.
    pub x_label: String,
    /// Along the y axis, reading bottom to top; empty for none.
    pub y_label: String,
    /// (width, height) in pixels, between [`MIN_SIZE`] and [`MAX_SIDE`].
    pub size: (u32, u32),
}

impl Axes {
    /// Axes with these texts at [`DEFAULT_SIZE`].
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Self {
        Axes {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            size: DEFAULT_SIZE,
        }
    }

    /// The same axes on an image of `width` × `height` pixels.
    pub fn with_size(mut self, width: u32, height: u32) -> Self {
        self.size = (width, height);
        self
    }
}

impl Default for Axes {
    fn default() -> Self {
        Axes::new("", "", "")
    }
}

/// One line of a [`lines`] chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Its legend entry (`series N` when empty).
    pub name: String,
    /// `(x, y, lo, hi)`: a point and its interval (an error bar from `lo` to `hi`; NaN for none).
    pub points: Vec<(f64, f64, f64, f64)>,
}

impl Series {
    /// A named series.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64, f64, f64)>) -> Self {
        Series {
            name: name.into(),
            points,
        }
    }
}

/// Why a chart cannot be drawn.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlotError {
    /// There is no data at all.
    #[error("nothing to plot: {what} is empty")]
    EmptyData {
        /// What was empty.
        what: &'static str,
    },
    /// There is data, but not one value that can be placed (all NaN or infinite, or for a log
    /// axis all ≤ 0).
    #[error("nothing to plot: {what} has no finite value (all NaN or infinite)")]
    NoFiniteData {
        /// What had no finite value.
        what: &'static str,
    },
    /// A range is not finite, or so wide that its width overflows f64.
    #[error("the {what} range [{lo}, {hi}] cannot be plotted: it is not finite, or its width overflows")]
    NonFiniteRange {
        /// Which range (`x`, `y`, `x_range`, …).
        what: &'static str,
        /// Its low end.
        lo: f64,
        /// Its high end.
        hi: f64,
    },
    /// A grid's range is reversed, or empty although the grid has several cells along it.
    #[error(
        "the {what} [{lo}, {hi}] of a grid {n} cells across is empty or reversed: the first cell centre \
         must be below the last"
    )]
    EmptyRange {
        /// Which range (`x_range` or `y_range`).
        what: &'static str,
        /// The first cell centre.
        lo: f64,
        /// The last cell centre.
        hi: f64,
        /// The cells along it.
        n: usize,
    },
    /// A grid with no cells.
    #[error("nothing to plot: the grid is {nx} × {ny} cells")]
    EmptyGrid {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
    },
    /// A grid whose value count is not nx × ny.
    #[error("a {nx} × {ny} grid needs nx·ny values, got {len}")]
    GridMismatch {
        /// Cells along x.
        nx: usize,
        /// Cells along y.
        ny: usize,
        /// Values given.
        len: usize,
    },
    /// The image is larger than [`MAX_SIDE`] on a side.
    #[error("an image of {width} × {height} pixels is too large: at most {MAX_SIDE} on a side")]
    ImageTooLarge {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// The image is smaller than [`MIN_SIZE`].
    #[error("an image of {width} × {height} pixels is too small for a chart: at least {} × {}", MIN_SIZE.0, MIN_SIZE.1)]
    ImageTooSmall {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// The PNG encoder failed (not expected for an in-memory image; kept as its message).
    #[error("PNG encoding failed: {0}")]
    Encode(String),
}

/// A scatter plot: each finite `(x, y)` a small dot in [`DOT_COLOUR`] (3 × 3 pixels, 2 × 2 above
/// 5000 points so a dense bifurcation diagram stays crisp); points with a NaN or infinite
/// coordinate are skipped. Each `marks` entry is a vertical dashed line at x in [`MARK_COLOUR`]
/// with its label near the top (staggered when labels would touch), e.g. `(0.0152, "1->2")` for a
/// located period doubling (`→` is drawn as `->`); marks at non-finite x are skipped. The x axis
/// spans the points and the marks, the y axis the points, each with a 4 % margin.
///
/// # Errors
/// [`PlotError::EmptyData`] with no points, [`PlotError::NoFiniteData`] when none is finite,
/// [`PlotError::NonFiniteRange`] when the data's width overflows, and the image-size errors.
pub fn scatter(axes: &Axes, points: &[(f64, f64)], marks: &[(f64, String)]) -> Result<Vec<u8>, PlotError> {
    let mut canvas = new_canvas(axes)?;
    if points.is_empty() {
        return Err(PlotError::EmptyData {
            what: "the list of scatter points",
        });
    }
    let finite: Vec<(f64, f64)> = points
        .iter()
        .copied()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
        .collect();
    let (Some(xr), Some(yr)) = (
        extent(finite.iter().map(|p| p.0)),
        extent(finite.iter().map(|p| p.1)),
    ) else {
        return Err(PlotError::NoFiniteData {
            what: "the list of scatter points",
        });
    };
    let mut marks: Vec<(f64, &str)> = marks
        .iter()
        .filter(|m| m.0.is_finite())
        .map(|m| (m.0, m.1.as_str()))
        .collect();
    marks.sort_by(|a, b| a.0.total_cmp(&b.0));
    let xr = extent(marks.iter().map(|m| m.0).chain([xr.0, xr.1])).unwrap_or(xr);
    let (x, y) = (padded(xr, "x")?, padded(yr, "y")?);
    let plot = chart::layout(&canvas, axes, linear(x), linear(y), 0);
    chart::draw_grid(&mut canvas, &plot);
    let inner = plot.inner();
    let (before, after) = if finite.len() <= 5000 { (1, 1) } else { (1, 0) };
    for &(x, y) in &finite {
        let Some((px, py)) = plot.point(x, y) else {
            continue;
        };
        let (cx, cy) = (px.round() as i32, py.round() as i32);
        fill_clipped(
            &mut canvas,
            inner,
            (cx - before, cy - before),
            (cx + after, cy + after),
            DOT_COLOUR,
        );
    }
    draw_marks(&mut canvas, &plot, &marks);
    chart::draw_axes(&mut canvas, &plot, axes);
    canvas.encode_png()
}

/// The dashed lines and staggered labels of [`scatter`]'s marks (sorted by x).
fn draw_marks(canvas: &mut Canvas, plot: &Plot, marks: &[(f64, &str)]) {
    let inner = plot.inner();
    let rows = 4;
    // The right end of the last label in each row, to stagger labels that would overlap.
    let mut row_end = vec![i32::MIN; rows];
    // Lines first, so that no line crosses another mark's label.
    for &(x, _) in marks {
        canvas.dashed_vline(plot.px(x).round() as i32, inner.y0, inner.y1, 6, 4, MARK_COLOUR);
    }
    for &(x, label) in marks {
        let px = plot.px(x).round() as i32;
        if label.is_empty() {
            continue;
        }
        let w = TICK.width(label).min(inner.x1 - inner.x0 - 8);
        let lx = if px + 4 + w <= inner.x1 - 2 {
            px + 4
        } else {
            px - 4 - w
        };
        let row = (0..rows).find(|&r| row_end[r] < lx - 4).unwrap_or(rows - 1);
        row_end[row] = lx + w;
        let ly = inner.y0 + 3 + row as i32 * (TICK.height() + 4);
        canvas.fill_rect(lx - 1, ly - 1, lx + w, ly + TICK.height(), WHITE);
        TICK.draw(
            canvas,
            label,
            (lx, ly),
            Align::Start,
            Align::Start,
            w,
            MARK_COLOUR,
        );
    }
}

/// A categorical map over an `nx` × `ny` grid, such as a basin of attraction.
///
/// `cells` is row-major with x inner: the cell at column `ix` (0 at `x_range.0`) and row `iy`
/// (0 at `y_range.0`, the bottom) is `cells[iy * nx + ix]`. `x_range` and `y_range` are the
/// centres of the first and last cells (so the map reaches half a cell beyond them; a grid one
/// cell across spans its range, or ±5 % around a single centre, ±0.5 around 0). Category `i` is drawn in
/// [`category_colour`]`(i)` and named `legend[i]` in the legend beside the map; categories at or
/// beyond `legend.len()` are named `category i`, and [`MISSING_CATEGORY`] cells are
/// [`MISSING_COLOUR`] grey under "missing / undecided" (listed only when present). The palette
/// has eight colours and repeats after them.
///
/// # Errors
/// [`PlotError::EmptyGrid`] when `nx` or `ny` is 0, [`PlotError::GridMismatch`] when
/// `cells.len() != nx * ny`, [`PlotError::NonFiniteRange`] / [`PlotError::EmptyRange`] for a
/// range that is not finite or not increasing, and the image-size errors.
pub fn category_map(
    axes: &Axes,
    nx: usize,
    ny: usize,
    x_range: (f64, f64),
    y_range: (f64, f64),
    cells: &[u16],
    legend: &[String],
) -> Result<Vec<u8>, PlotError> {
    let mut canvas = new_canvas(axes)?;
    check_grid(nx, ny, cells.len())?;
    let (xe, ye) = (
        cell_edges(nx, x_range, "x_range")?,
        cell_edges(ny, y_range, "y_range")?,
    );
    let present: BTreeSet<u16> = cells.iter().copied().collect();
    let mut entries: Vec<Entry> = legend
        .iter()
        .take(usize::from(MISSING_CATEGORY))
        .enumerate()
        .map(|(i, name)| Entry {
            swatch: Swatch::Fill(category_colour(i as u16)),
            label: if name.is_empty() {
                format!("category {i}")
            } else {
                name.clone()
            },
        })
        .collect();
    for &c in present
        .iter()
        .filter(|&&c| usize::from(c) >= legend.len() && c != MISSING_CATEGORY)
    {
        entries.push(Entry {
            swatch: Swatch::Fill(category_colour(c)),
            label: format!("category {c}"),
        });
    }
    if present.contains(&MISSING_CATEGORY) {
        entries.push(Entry {
            swatch: Swatch::Fill(MISSING_COLOUR),
            label: "missing / undecided".into(),
        });
    }
    let panel = chart::legend_width(&entries, canvas.width as i32 / 3);
    let plot = chart::layout(&canvas, axes, linear(xe), linear(ye), panel);
    fill_cells(&mut canvas, &plot, (nx, ny), (xe, ye), |i, _, _| {
        category_colour(cells[i])
    });
    chart::draw_axes(&mut canvas, &plot, axes);
    let f = plot.frame;
    chart::draw_legend(&mut canvas, (f.x1 + 14, f.y0), panel, f.y1 - f.y0 + 1, &entries);
    canvas.encode_png()
}

/// A continuous heat map over an `nx` × `ny` grid, such as a design map (a metric over two
/// parameters).
///
/// The grid is laid out as in [`category_map`] (`values[iy * nx + ix]`, x inner, row 0 at the
/// bottom; ranges are the first and last cell centres). Finite values are coloured by
/// [`colormap`] from the smallest (`colormap(0.0)`) to the largest (`colormap(1.0)`), shown by a
/// colour bar with the two ends labelled (and nice ticks between) and `value_label` along it.
/// Non-finite cells (NaN: the walker fell, no gait; ±inf alike) are hatched in
/// [`HATCH_COLOURS`] with a legend entry "fell / no gait" below the bar, listed only when present.
/// When every finite value is the same the map is one colour, the middle of the colormap.
///
/// # Errors
/// As [`category_map`], and [`PlotError::NoFiniteData`] when no value is finite.
pub fn heat_map(
    axes: &Axes,
    nx: usize,
    ny: usize,
    x_range: (f64, f64),
    y_range: (f64, f64),
    values: &[f64],
    value_label: &str,
) -> Result<Vec<u8>, PlotError> {
    let mut canvas = new_canvas(axes)?;
    check_grid(nx, ny, values.len())?;
    let (xe, ye) = (
        cell_edges(nx, x_range, "x_range")?,
        cell_edges(ny, y_range, "y_range")?,
    );
    let Some((min, max)) = extent(values.iter().copied().filter(|v| v.is_finite())) else {
        return Err(PlotError::NoFiniteData {
            what: "the heat-map values",
        });
    };
    // Halves, so that a range as wide as f64 allows does not overflow; exact for normal numbers,
    // which keeps t = 1 exactly at the maximum.
    let (vmin, vmax) = if max > min { (min, max) } else { degenerate(min) };
    let t = |v: f64| (v / 2.0 - vmin / 2.0) / (vmax / 2.0 - vmin / 2.0);
    let missing = values.iter().any(|v| !v.is_finite());
    let nan_entry = [Entry {
        swatch: Swatch::Hatch,
        label: "fell / no gait".into(),
    }];
    let bar_labels = colour_bar_labels(vmin, vmax);
    let label_w = bar_labels.iter().map(|l| TICK.width(&l.1)).max().unwrap_or(0);
    let bar_panel = BAR_W
        + 4
        + 3
        + label_w
        + if value_label.is_empty() {
            0
        } else {
            8 + LABEL.height()
        }
        + 4;
    let legend_w = if missing {
        chart::legend_width(&nan_entry, canvas.width as i32 / 3)
    } else {
        0
    };
    let panel = bar_panel.max(legend_w);
    let plot = chart::layout(&canvas, axes, linear(xe), linear(ye), panel);
    fill_cells(&mut canvas, &plot, (nx, ny), (xe, ye), |i, x, y| {
        let v = values[i];
        if v.is_finite() {
            colormap(t(v))
        } else {
            colour::hatch(x, y)
        }
    });
    chart::draw_axes(&mut canvas, &plot, axes);
    let f = plot.frame;
    let bar = Rect {
        x0: f.x1 + 14,
        y0: f.y0,
        x1: f.x1 + 14 + BAR_W - 1,
        y1: if missing { f.y1 - 48 } else { f.y1 },
    };
    draw_colour_bar(&mut canvas, bar, &bar_labels, (vmin, vmax), value_label);
    if missing {
        chart::draw_legend(&mut canvas, (f.x1 + 14, bar.y1 + 14), legend_w, 40, &nan_entry);
    }
    canvas.encode_png()
}

/// Width of a colour bar.
const BAR_W: i32 = 18;

/// The labelled values of a colour bar over [lo, hi]: both ends, with four significant digits,
/// then the nice ticks between.
fn colour_bar_labels(lo: f64, hi: f64) -> Vec<(f64, String)> {
    let mut out = vec![(lo, ticks::format_sig(lo, 4)), (hi, ticks::format_sig(hi, 4))];
    out.extend(
        ticks::linear_ticks(lo, hi, 5)
            .into_iter()
            .map(|t| (t.at, t.label)),
    );
    out
}

/// The colour bar in `bar`, low values at the bottom, its labels to the right (the ends always,
/// the nice ticks where they keep clear of the ends) and `value_label` rotated beyond them.
fn draw_colour_bar(
    canvas: &mut Canvas,
    bar: Rect,
    labels: &[(f64, String)],
    (lo, hi): (f64, f64),
    value_label: &str,
) {
    // The gradient runs inside the outline, so its first and last rows are the colormap's ends.
    let h = f64::from((bar.y1 - bar.y0).max(1));
    let inside = f64::from((bar.y1 - bar.y0 - 2).max(1));
    for y in bar.y0 + 1..bar.y1 {
        canvas.fill_rect(
            bar.x0 + 1,
            y,
            bar.x1 - 1,
            y,
            colormap(f64::from(bar.y1 - 1 - y) / inside),
        );
    }
    canvas.stroke_rect(bar, INK);
    let row = |v: f64| {
        let f = (v / 2.0 - lo / 2.0) / (hi / 2.0 - lo / 2.0);
        (f64::from(bar.y1) - f * h).round() as i32
    };
    let (y_lo, y_hi) = (row(lo), row(hi));
    let lx = bar.x1 + 4 + 3;
    let mut widest = 0;
    for (i, (v, label)) in labels.iter().enumerate() {
        let y = row(*v);
        // The ends are labels 0 and 1; a nice tick too close to either would overprint it.
        if i >= 2 && ((y - y_lo).abs() < TICK.height() + 2 || (y - y_hi).abs() < TICK.height() + 2) {
            continue;
        }
        if !(bar.y0..=bar.y1).contains(&y) {
            continue;
        }
        canvas.fill_rect(bar.x1 + 1, y, bar.x1 + 4, y, INK);
        let w = TICK.draw(
            canvas,
            label,
            (lx, y),
            Align::Start,
            Align::Center,
            canvas.width as i32 - lx,
            INK,
        );
        widest = widest.max(w);
    }
    if !value_label.is_empty() {
        let cx = lx + widest + 8 + LABEL.height() / 2;
        LABEL.draw_vertical(
            canvas,
            value_label,
            (cx, (bar.y0 + bar.y1) / 2),
            bar.y1 - bar.y0,
            INK,
        );
    }
}

/// Lines with error bars, such as the mean first-passage time against the noise level for
/// several controllers.
///
/// Each series gets a colour of [`PALETTE`] and a marker shape (circle, square, diamond,
/// triangles) of its own and a legend entry beside the plot. Its points are joined in the order
/// given; a point with NaN x or y is skipped and breaks the line there. `lo`/`hi` draw an error
/// bar with caps (NaN for none on that side). With `log_y`, the y axis is logarithmic (ticks at
/// decades), values ≤ 0 cannot be shown (an error bar reaching below zero runs to the bottom
/// edge). A y of +inf (never fell within the cap) is drawn as an upward arrow at the top of the
/// plot, with the legend entry "never fell (y = +inf)"; an `hi` of +inf runs the bar to the top.
/// With several series, each is shifted a few pixels sideways so that bars at the same x stay
/// apart.
///
/// # Errors
/// [`PlotError::EmptyData`] when there is no point in any series, [`PlotError::NoFiniteData`]
/// when no point has a finite x and a y that can be drawn, [`PlotError::NonFiniteRange`] when
/// the data's width overflows, and the image-size errors.
pub fn lines(axes: &Axes, series: &[Series], log_y: bool) -> Result<Vec<u8>, PlotError> {
    let mut canvas = new_canvas(axes)?;
    if series.iter().all(|s| s.points.is_empty()) {
        return Err(PlotError::EmptyData {
            what: "the list of series points",
        });
    }
    let shown = |v: f64| v.is_finite() && (!log_y || v > 0.0);
    let points = || {
        series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(|p| p.0.is_finite())
    };
    let Some(xr) = extent(
        points()
            .filter(|p| shown(p.1) || p.1 == f64::INFINITY)
            .map(|p| p.0),
    ) else {
        return Err(PlotError::NoFiniteData {
            what: "the list of series points",
        });
    };
    let any_inf = points().any(|p| p.1 == f64::INFINITY);
    let ys = extent(points().flat_map(|p| [p.1, p.2, p.3]).filter(|&v| shown(v)));
    let x = padded(xr, "x")?;
    let y = match (ys, log_y) {
        (None, false) => (0.0, 1.0),
        (None, true) => (0.0, 1.0),
        (Some(r), false) => padded(r, "y")?,
        (Some((lo, hi)), true) => {
            let (a, b) = (lo.log10(), hi.log10());
            // A single value gets a decade around it, as a log axis needs some width to show.
            padded(if b - a < 1e-9 { (a - 0.5, b + 0.5) } else { (a, b) }, "y")?
        }
    };
    let mut entries: Vec<Entry> = series
        .iter()
        .enumerate()
        .map(|(i, s)| Entry {
            swatch: Swatch::Series(series_colour(i), Marker::nth(i)),
            label: if s.name.is_empty() {
                format!("series {}", i + 1)
            } else {
                s.name.clone()
            },
        })
        .collect();
    if any_inf {
        entries.push(Entry {
            swatch: Swatch::Arrow(INK),
            label: "never fell (y = +inf)".into(),
        });
    }
    let panel = chart::legend_width(&entries, canvas.width as i32 / 3);
    let plot = chart::layout(
        &canvas,
        axes,
        linear(x),
        AxisSpec {
            lo: y.0,
            hi: y.1,
            log: log_y,
        },
        panel,
    );
    chart::draw_grid(&mut canvas, &plot);
    let inner = plot.inner();
    let n = series.len();
    for (i, s) in series.iter().enumerate() {
        let c = series_colour(i);
        let dodge = if n > 1 {
            ((i as f64 - (n - 1) as f64 / 2.0) * 3.0).clamp(-12.0, 12.0)
        } else {
            0.0
        };
        let at = |x: f64, y: f64| plot.point(x, y).map(|(px, py)| (px + dodge, py));
        let mut prev = None;
        for p in &s.points {
            let here = if p.0.is_finite() && shown(p.1) {
                at(p.0, p.1)
            } else {
                None
            };
            if let (Some(a), Some(b)) = (prev, here) {
                canvas.line(a, b, inner, c, 2);
            }
            prev = here;
        }
        for p in s.points.iter().filter(|p| p.0.is_finite() && shown(p.1)) {
            let Some((px, py)) = at(p.0, p.1) else { continue };
            let bar_end = |v: f64| shown(v).then(|| plot.point(p.0, v).map(|q| q.1)).flatten();
            // Beyond the axis: a lower end of −inf (or ≤ 0 on a log axis) runs to the bottom edge,
            // an upper end of +inf to the top, both without a cap.
            let lo = bar_end(p.2)
                .or((p.2 == f64::NEG_INFINITY || (log_y && p.2 <= 0.0)).then_some(f64::from(inner.y1)));
            let hi = bar_end(p.3).or((p.3 == f64::INFINITY).then_some(f64::from(inner.y0)));
            let x = px.round() as i32;
            for (end, capped) in [
                (lo, lo.is_some_and(|_| shown(p.2))),
                (hi, hi.is_some_and(|_| shown(p.3))),
            ] {
                let Some(e) = end else { continue };
                canvas.line((f64::from(x), py), (f64::from(x), e), inner, c, 1);
                if capped {
                    let y = e.round() as i32;
                    if (inner.y0..=inner.y1).contains(&y) {
                        canvas.fill_rect(x - 3, y, x + 3, y, c);
                    }
                }
            }
        }
        for p in s.points.iter().filter(|p| p.0.is_finite()) {
            let Some(xu) = plot.x.unit(p.0) else { continue };
            let px = (plot.px(xu) + dodge).round() as i32;
            if shown(p.1) {
                if let Some((_, py)) = at(p.0, p.1) {
                    chart::draw_marker(&mut canvas, px, py.round() as i32, Marker::nth(i), c);
                }
            } else if p.1 == f64::INFINITY {
                chart::draw_up_arrow(&mut canvas, px, inner.y0 + 1, c);
            }
        }
    }
    chart::draw_axes(&mut canvas, &plot, axes);
    let f = plot.frame;
    chart::draw_legend(&mut canvas, (f.x1 + 14, f.y0), panel, f.y1 - f.y0 + 1, &entries);
    canvas.encode_png()
}

/// The colour of series `i`.
fn series_colour(i: usize) -> [u8; 3] {
    PALETTE[i % PALETTE.len()]
}

/// A blank canvas of the asked size, once the size is checked.
fn new_canvas(axes: &Axes) -> Result<Canvas, PlotError> {
    let (width, height) = axes.size;
    if width > MAX_SIDE || height > MAX_SIDE {
        return Err(PlotError::ImageTooLarge { width, height });
    }
    if width < MIN_SIZE.0 || height < MIN_SIZE.1 {
        return Err(PlotError::ImageTooSmall { width, height });
    }
    Ok(Canvas::new(width, height, WHITE))
}

/// A linear axis over [lo, hi].
fn linear((lo, hi): (f64, f64)) -> AxisSpec {
    AxisSpec { lo, hi, log: false }
}

/// The smallest and largest of `values` (which the caller filtered to finite ones).
fn extent(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// A range around a single value: ±5 % of it, or ±0.5 around zero.
fn degenerate(c: f64) -> (f64, f64) {
    let half = if c.abs() > 1e-300 { c.abs() * 0.05 } else { 0.5 };
    (c - half, c + half)
}

/// A data range [lo, hi] widened by 4 % on each side so points do not sit on the frame (a single
/// value gets [`degenerate`]'s range first).
fn padded((lo, hi): (f64, f64), what: &'static str) -> Result<(f64, f64), PlotError> {
    let err = PlotError::NonFiniteRange { what, lo, hi };
    let span = hi - lo;
    if !span.is_finite() {
        return Err(err);
    }
    let (lo, hi) = if span > lo.abs().max(hi.abs()) * 1e-12 {
        (lo, hi)
    } else {
        degenerate(lo / 2.0 + hi / 2.0)
    };
    let pad = (hi - lo) * 0.04;
    let (a, b) = (lo - pad, hi + pad);
    if a.is_finite() && b.is_finite() && b > a {
        Ok((a, b))
    } else {
        Err(err)
    }
}

/// Checks a grid's shape against its value count.
fn check_grid(nx: usize, ny: usize, len: usize) -> Result<(), PlotError> {
    if nx == 0 || ny == 0 {
        return Err(PlotError::EmptyGrid { nx, ny });
    }
    if nx.checked_mul(ny) != Some(len) {
        return Err(PlotError::GridMismatch { nx, ny, len });
    }
    Ok(())
}

/// The outer edges of `n` cells whose first and last centres are `range` (see [`category_map`]).
fn cell_edges(n: usize, (lo, hi): (f64, f64), what: &'static str) -> Result<(f64, f64), PlotError> {
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(PlotError::NonFiniteRange { what, lo, hi });
    }
    if hi < lo || (n > 1 && hi == lo) {
        return Err(PlotError::EmptyRange { what, lo, hi, n });
    }
    let (a, b) = if n == 1 {
        if hi > lo {
            (lo, hi)
        } else {
            degenerate(lo)
        }
    } else {
        let half = (hi / 2.0 - lo / 2.0) / (n - 1) as f64;
        (lo - half, hi + half)
    };
    if a.is_finite() && b.is_finite() && (b - a).is_finite() && b > a {
        Ok((a, b))
    } else {
        Err(PlotError::NonFiniteRange { what, lo, hi })
    }
}

/// Paints every pixel inside the frame with the colour of the grid cell under its centre:
/// `colour(index, x, y)`. Sampling per pixel, not per cell, costs the same for any grid size and
/// leaves no gaps between cells that do not fall on whole pixels.
fn fill_cells(
    canvas: &mut Canvas,
    plot: &Plot,
    (nx, ny): (usize, usize),
    (xe, ye): ((f64, f64), (f64, f64)),
    mut colour: impl FnMut(usize, i32, i32) -> [u8; 3],
) {
    let r = plot.inner();
    let index = |u: f64, (a, b): (f64, f64), n: usize| {
        // `as` saturates, and NaN goes to 0: any pixel lands in some cell.
        (((u - a) / (b - a) * n as f64).floor().max(0.0) as usize).min(n - 1)
    };
    let cols: Vec<usize> = (r.x0..=r.x1).map(|px| index(plot.x_at(px), xe, nx)).collect();
    for py in r.y0..=r.y1 {
        let row = index(plot.y_at(py), ye, ny) * nx;
        for (px, &ix) in (r.x0..=r.x1).zip(&cols) {
            canvas.set(px, py, colour(row + ix, px, py));
        }
    }
}

/// Fills the rectangle with corners a and b, clipped to `clip`.
fn fill_clipped(canvas: &mut Canvas, clip: Rect, a: (i32, i32), b: (i32, i32), c: [u8; 3]) {
    let (x0, x1) = (a.0.max(clip.x0), b.0.min(clip.x1));
    let (y0, y1) = (a.1.max(clip.y0), b.1.min(clip.y1));
    if x0 <= x1 && y0 <= y1 {
        canvas.fill_rect(x0, y0, x1, y1, c);
    }
}

#[cfg(test)]
mod tests;
