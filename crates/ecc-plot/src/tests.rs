//! The charts decoded back from PNG: sizes, colours where the axis mapping puts them, errors.

use super::*;
use proptest::prelude::*;

/// A decoded RGB image.
struct Img {
    w: u32,
    h: u32,
    px: Vec<u8>,
}

impl Img {
    fn get(&self, x: i32, y: i32) -> [u8; 3] {
        assert!(
            x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h,
            "({x}, {y}) is off the image"
        );
        let i = (y as usize * self.w as usize + x as usize) * 3;
        [self.px[i], self.px[i + 1], self.px[i + 2]]
    }

    /// The plot frame: the first and last rows holding a long run of the frame colour, and the
    /// run's ends. Found in the pixels, so the tests do not take the layout's word for it.
    fn frame(&self) -> Rect {
        let run = |y: i32| {
            let (mut best, mut start, mut cur) = ((0, 0), 0, 0);
            for x in 0..self.w as i32 {
                if self.get(x, y) == INK {
                    if cur == 0 {
                        start = x;
                    }
                    cur += 1;
                    if cur > best.1 - best.0 + 1 || best == (0, 0) {
                        best = (start, x);
                    }
                } else {
                    cur = 0;
                }
            }
            best
        };
        let runs: Vec<(i32, i32)> = (0..self.h as i32).map(run).collect();
        let longest = runs.iter().map(|r| r.1 - r.0).max().unwrap();
        let rows: Vec<usize> = (0..runs.len())
            .filter(|&y| runs[y].1 - runs[y].0 == longest)
            .collect();
        let (top, bottom) = (*rows.first().unwrap(), *rows.last().unwrap());
        assert!(bottom > top + 50, "frame rows {top}, {bottom}");
        Rect {
            x0: runs[top].0,
            y0: top as i32,
            x1: runs[top].1,
            y1: bottom as i32,
        }
    }
}

fn decode(png_bytes: &[u8]) -> Img {
    let mut reader = png::Decoder::new(std::io::Cursor::new(png_bytes))
        .read_info()
        .expect("a PNG header");
    let mut px = vec![0; reader.output_buffer_size().expect("a buffer size")];
    let info = reader.next_frame(&mut px).expect("a PNG frame");
    assert_eq!(
        (info.color_type, info.bit_depth),
        (png::ColorType::Rgb, png::BitDepth::Eight)
    );
    px.truncate(info.buffer_size());
    Img {
        w: info.width,
        h: info.height,
        px,
    }
}

/// Pixel column of x in [lo, hi] mapped onto the frame's columns.
fn col(f: Rect, x: f64, (lo, hi): (f64, f64)) -> i32 {
    (f64::from(f.x0) + (x - lo) / (hi - lo) * f64::from(f.x1 - f.x0)).round() as i32
}

/// Pixel row of y in [lo, hi] mapped onto the frame's rows (lo at the bottom).
fn row(f: Rect, y: f64, (lo, hi): (f64, f64)) -> i32 {
    (f64::from(f.y1) - (y - lo) / (hi - lo) * f64::from(f.y1 - f.y0)).round() as i32
}

fn axes() -> Axes {
    Axes::new("A title with σ and →", "slope γ (rad)", "step period (s)")
}

#[test]
fn every_chart_has_the_size_asked_for() {
    let a = axes();
    let img = decode(&scatter(&a, &[(0.0, 0.0), (1.0, 2.0)], &[]).unwrap());
    assert_eq!((img.w, img.h), DEFAULT_SIZE);
    let small = a.clone().with_size(MIN_SIZE.0, MIN_SIZE.1);
    let img = decode(&category_map(&small, 2, 1, (0.0, 1.0), (0.0, 0.0), &[0, 1], &[]).unwrap());
    assert_eq!((img.w, img.h), MIN_SIZE);
    let wide = a.clone().with_size(1600, 400);
    let img = decode(
        &heat_map(
            &wide,
            2,
            2,
            (0.0, 1.0),
            (0.0, 1.0),
            &[1.0, 2.0, 3.0, f64::NAN],
            "v",
        )
        .unwrap(),
    );
    assert_eq!((img.w, img.h), (1600, 400));
    let img = decode(&lines(&a, &[Series::new("ECC", vec![(0.1, 10.0, 5.0, 20.0)])], true).unwrap());
    assert_eq!((img.w, img.h), DEFAULT_SIZE);
}

#[test]
fn scatter_dots_sit_where_the_axes_say() {
    // x spans [0, 1] and y [0, 10]: the axes are those with a 4 % margin each side.
    let points = [
        (0.0, 0.0),
        (1.0, 10.0),
        (0.25, 7.5),
        (0.8, 2.0),
        (f64::NAN, 3.0),
        (0.5, f64::INFINITY),
    ];
    let img = decode(&scatter(&axes(), &points, &[(0.6, "1->2".into())]).unwrap());
    let f = img.frame();
    let (xr, yr) = ((-0.04, 1.04), (-0.4, 10.4));
    for &(x, y) in &points[..4] {
        let (px, py) = (col(f, x, xr), row(f, y, yr));
        assert_eq!(
            img.get(px, py),
            DOT_COLOUR,
            "dot ({x}, {y}) at pixel ({px}, {py}) in frame {f:?}"
        );
    }
    // The mark is a dashed line in its colour at x = 0.6, somewhere down the plot.
    let px = col(f, 0.6, xr);
    let marked = (f.y0 + 1..f.y1)
        .filter(|&y| img.get(px, y) == MARK_COLOUR)
        .count();
    assert!(marked as i32 > (f.y1 - f.y0) / 3, "{marked} mark pixels");
    // Nothing outside the frame is a dot.
    assert_ne!(img.get(f.x0 - 2, row(f, 0.0, yr)), DOT_COLOUR);
}

#[test]
fn category_cells_have_their_legend_colours() {
    // 3 × 2 cells, centres x ∈ {0, 1, 2}, y ∈ {10, 20}; row 0 (y = 10) first.
    let cells = [0, 1, 2, MISSING_CATEGORY, 1, 9];
    let legend = ["falls".to_string(), "period 1".into(), "period 2".into()];
    let img = decode(&category_map(&axes(), 3, 2, (0.0, 2.0), (10.0, 20.0), &cells, &legend).unwrap());
    let f = img.frame();
    let (xr, yr) = ((-0.5, 2.5), (5.0, 25.0));
    for (i, &c) in cells.iter().enumerate() {
        let (x, y) = ((i % 3) as f64, 10.0 + 10.0 * (i / 3) as f64);
        let want = if c == MISSING_CATEGORY {
            MISSING_COLOUR
        } else {
            category_colour(c)
        };
        assert_eq!(
            img.get(col(f, x, xr), row(f, y, yr)),
            want,
            "cell {i} (category {c})"
        );
    }
    assert_eq!(category_colour(9), PALETTE[1], "the palette repeats after eight");
    // The legend, right of the frame, shows every category's colour and the grey of "missing".
    let in_legend = |c: [u8; 3]| (f.x1 + 1..img.w as i32).any(|x| (f.y0..f.y1).any(|y| img.get(x, y) == c));
    for c in [PALETTE[0], PALETTE[1], PALETTE[2], MISSING_COLOUR] {
        assert!(in_legend(c), "legend lacks {c:?}");
    }
    // Without missing cells, no grey entry.
    let img = decode(&category_map(&axes(), 2, 1, (0.0, 1.0), (0.0, 0.0), &[0, 1], &legend).unwrap());
    let f = img.frame();
    assert!(!(f.x1 + 1..img.w as i32).any(|x| (f.y0..f.y1).any(|y| img.get(x, y) == MISSING_COLOUR)));
}

#[test]
fn heat_map_ends_and_missing_cells() {
    // 4 × 3 cells over x ∈ [1, 4], y ∈ [0, 1]; min −2 at (ix 0, iy 0), max 7 at (3, 2), NaN at (1, 1).
    let mut values: Vec<f64> = (0..12).map(|i| f64::from(i) * 0.5).collect();
    values[0] = -2.0;
    values[11] = 7.0;
    values[5] = f64::NAN;
    values[6] = f64::INFINITY;
    let img = decode(&heat_map(&axes(), 4, 3, (1.0, 4.0), (0.0, 1.0), &values, "speed (m/s)").unwrap());
    let f = img.frame();
    let (xr, yr) = ((0.5, 4.5), (-0.25, 1.25));
    let at = |ix: usize, iy: usize| img.get(col(f, 1.0 + ix as f64, xr), row(f, iy as f64 * 0.5, yr));
    assert_eq!(at(0, 0), colormap(0.0));
    assert_eq!(at(3, 2), colormap(1.0));
    assert!(HATCH_COLOURS.contains(&at(1, 1)), "NaN cell is {:?}", at(1, 1));
    assert!(HATCH_COLOURS.contains(&at(2, 1)), "inf cell is {:?}", at(2, 1));
    // A cell in between has a colour strictly between the ends, from the colormap.
    let mid = at(2, 0);
    assert!(mid != colormap(0.0) && mid != colormap(1.0));
    // The colour bar (right of the frame) holds both end colours.
    let bar_has = |c: [u8; 3]| (f.x1 + 1..img.w as i32).any(|x| (f.y0..=f.y1).any(|y| img.get(x, y) == c));
    assert!(bar_has(colormap(0.0)) && bar_has(colormap(1.0)) && bar_has(HATCH_COLOURS[1]));
}

#[test]
fn heat_map_of_one_value_is_the_middle_colour() {
    let img = decode(&heat_map(&axes(), 2, 2, (0.0, 1.0), (0.0, 1.0), &[3.0; 4], "").unwrap());
    let f = img.frame();
    assert_eq!(
        img.get((f.x0 + f.x1) / 2 + 10, (f.y0 + f.y1) / 2 + 10),
        colormap(0.5)
    );
}

#[test]
fn lines_draw_markers_bars_and_inf_arrows() {
    let ecc = Series::new(
        "ECC",
        vec![
            (0.0, 1.0, 0.5, 2.0),
            (1.0, 100.0, 50.0, f64::INFINITY),
            (2.0, f64::INFINITY, 1e3, f64::NAN),
        ],
    );
    let img = decode(&lines(&axes(), &[ecc], true).unwrap());
    let f = img.frame();
    // y spans 0.5 … 1000 (the finite ends of the bars too), log-padded by 4 %.
    let (a, b) = (0.5f64.log10(), 3.0);
    let pad = (b - a) * 0.04;
    let yr = (a - pad, b + pad);
    let xr = (-0.08, 2.08);
    let c = PALETTE[0];
    assert_eq!(img.get(col(f, 0.0, xr), row(f, 0.0, yr)), c, "marker at (0, 1)");
    assert_eq!(img.get(col(f, 1.0, xr), row(f, 2.0, yr)), c, "marker at (1, 100)");
    // Its bar runs from 50 up to the top edge (hi = +inf).
    let x = col(f, 1.0, xr);
    assert_eq!(img.get(x, row(f, 50f64.log10(), yr) - 1), c);
    assert_eq!(img.get(x, f.y0 + 2), c);
    // y = +inf at x = 2 is an arrow at the top.
    assert_eq!(img.get(col(f, 2.0, xr), f.y0 + 5), c);
}

#[test]
fn errors_are_errors_not_panics() {
    let a = axes();
    let e = |r: Result<Vec<u8>, PlotError>| r.unwrap_err();
    assert!(matches!(e(scatter(&a, &[], &[])), PlotError::EmptyData { .. }));
    assert!(matches!(
        e(scatter(&a, &[(f64::NAN, 1.0), (1.0, f64::INFINITY)], &[])),
        PlotError::NoFiniteData { .. }
    ));
    assert!(matches!(
        e(scatter(&a, &[(-f64::MAX, 0.0), (f64::MAX, 1.0)], &[])),
        PlotError::NonFiniteRange { what: "x", .. }
    ));
    assert!(matches!(
        e(category_map(&a, 3, 2, (0.0, 1.0), (0.0, 1.0), &[0; 5], &[])),
        PlotError::GridMismatch { nx: 3, ny: 2, len: 5 }
    ));
    assert!(matches!(
        e(category_map(
            &a,
            usize::MAX,
            2,
            (0.0, 1.0),
            (0.0, 1.0),
            &[0; 5],
            &[]
        )),
        PlotError::GridMismatch { .. }
    ));
    assert!(matches!(
        e(category_map(&a, 0, 2, (0.0, 1.0), (0.0, 1.0), &[], &[])),
        PlotError::EmptyGrid { nx: 0, ny: 2 }
    ));
    assert!(matches!(
        e(category_map(
            &a,
            2,
            2,
            (0.0, f64::INFINITY),
            (0.0, 1.0),
            &[0; 4],
            &[]
        )),
        PlotError::NonFiniteRange { what: "x_range", .. }
    ));
    assert!(matches!(
        e(category_map(&a, 2, 2, (0.0, 1.0), (1.0, 0.0), &[0; 4], &[])),
        PlotError::EmptyRange { what: "y_range", .. }
    ));
    assert!(matches!(
        e(category_map(&a, 2, 2, (0.0, 1.0), (1.0, 1.0), &[0; 4], &[])),
        PlotError::EmptyRange { .. }
    ));
    assert!(matches!(
        e(heat_map(&a, 2, 2, (0.0, 1.0), (0.0, 1.0), &[f64::NAN; 4], "")),
        PlotError::NoFiniteData { .. }
    ));
    assert!(matches!(
        e(heat_map(&a, 2, 2, (0.0, 1.0), (0.0, 1.0), &[1.0; 3], "")),
        PlotError::GridMismatch { .. }
    ));
    assert!(matches!(
        e(heat_map(&a, 2, 2, (f64::NAN, 1.0), (0.0, 1.0), &[1.0; 4], "")),
        PlotError::NonFiniteRange { .. }
    ));
    assert!(matches!(
        e(heat_map(
            &a,
            2,
            2,
            (-f64::MAX, f64::MAX),
            (0.0, 1.0),
            &[1.0; 4],
            ""
        )),
        PlotError::NonFiniteRange { .. }
    ));
    assert!(matches!(e(lines(&a, &[], false)), PlotError::EmptyData { .. }));
    assert!(matches!(
        e(lines(&a, &[Series::new("s", vec![])], false)),
        PlotError::EmptyData { .. }
    ));
    let nan = Series::new("s", vec![(f64::NAN, 1.0, 0.0, 2.0), (1.0, f64::NAN, 0.0, 2.0)]);
    assert!(matches!(
        e(lines(&a, &[nan], false)),
        PlotError::NoFiniteData { .. }
    ));
    let negative = Series::new("s", vec![(1.0, -1.0, -2.0, 0.0)]);
    assert!(matches!(
        e(lines(&a, &[negative], true)),
        PlotError::NoFiniteData { .. }
    ));
    let big = a.clone().with_size(MAX_SIDE + 1, 100);
    assert!(matches!(
        e(scatter(&big, &[(0.0, 0.0)], &[])),
        PlotError::ImageTooLarge { .. }
    ));
    let tiny = a.clone().with_size(100, 100);
    assert!(matches!(
        e(lines(&tiny, &[], false)),
        PlotError::ImageTooSmall {
            width: 100,
            height: 100
        }
    ));
    // The messages say what is wrong.
    let msg = e(category_map(&a, 3, 2, (0.0, 1.0), (0.0, 1.0), &[0; 5], &[])).to_string();
    assert_eq!(msg, "a 3 × 2 grid needs nx·ny values, got 5");
}

#[test]
fn odd_but_valid_inputs_draw() {
    let a = axes();
    // One point, one cell, a single y value, only +inf values, huge and tiny magnitudes.
    decode(&scatter(&a, &[(5.0, 5.0)], &[(f64::NAN, "x".into()), (1e9, "far".into())]).unwrap());
    decode(&scatter(&a, &[(1e-300, -1e300), (2e-300, 1e300)], &[]).unwrap());
    decode(&scatter(&a, &[(0.0, 1e-320), (1.0, 2e-320)], &[]).unwrap());
    decode(&category_map(&a, 1, 1, (0.0, 0.0), (3.0, 3.0), &[MISSING_CATEGORY], &[]).unwrap());
    decode(&heat_map(&a, 1, 1, (2.0, 2.0), (-1.0, -1.0), &[f64::MAX], "").unwrap());
    decode(&heat_map(&a, 2, 1, (0.0, 1.0), (0.0, 0.0), &[-f64::MAX, f64::MAX], "").unwrap());
    let inf = Series::new(
        "",
        vec![
            (1.0, f64::INFINITY, f64::NAN, f64::NAN),
            (2.0, f64::INFINITY, 3.0, f64::INFINITY),
        ],
    );
    decode(&lines(&a, std::slice::from_ref(&inf), true).unwrap());
    decode(&lines(&a, &[inf], false).unwrap());
    let long = "a very long name that will never fit into any legend panel whatever its width".repeat(20);
    let many: Vec<Series> = (0..60)
        .map(|i| Series::new(long.clone(), vec![(f64::from(i), 1.0, 0.0, 2.0)]))
        .collect();
    let a = Axes::new(long.clone(), long.clone(), long.clone());
    decode(&lines(&a, &many, false).unwrap());
    let legend: Vec<String> = (0..300).map(|i| format!("basin {i}")).collect();
    let cells: Vec<u16> = (0..300).collect();
    decode(&category_map(&a, 20, 15, (0.0, 1.0), (0.0, 1.0), &cells, &legend).unwrap());
}

fn value() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -1e6f64..1e6,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

fn range() -> impl Strategy<Value = (f64, f64)> {
    (-1e6f64..1e6, 1e-6f64..1e6).prop_map(|(lo, w)| (lo, lo + w))
}

fn size() -> impl Strategy<Value = (u32, u32)> {
    (MIN_SIZE.0..1000, MIN_SIZE.1..700)
}

/// A PNG of the stated size, decodable.
fn check(png_bytes: &[u8], (w, h): (u32, u32)) -> Result<(), TestCaseError> {
    let img = decode(png_bytes);
    prop_assert_eq!((img.w, img.h), (w, h));
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn scatter_never_panics(pts in prop::collection::vec((value(), value()), 1..300), sz in size(), mark in value()) {
        let axes = axes().with_size(sz.0, sz.1);
        let any = pts.iter().any(|p| p.0.is_finite() && p.1.is_finite());
        match scatter(&axes, &pts, &[(mark, "m".into())]) {
            Ok(bytes) => check(&bytes, sz)?,
            Err(e) => prop_assert!(!any && matches!(e, PlotError::NoFiniteData { .. }), "{e}"),
        }
    }

    #[test]
    fn maps_never_panic(
        nx in 1usize..12, ny in 1usize..12, xr in range(), yr in range(), sz in size(),
        raw in prop::collection::vec((value(), 0u16..12), 144),
    ) {
        let axes = axes().with_size(sz.0, sz.1);
        let n = nx * ny;
        let cells: Vec<u16> = raw[..n].iter().map(|&(v, c)| if v.is_nan() { MISSING_CATEGORY } else { c }).collect();
        let legend = vec!["a".to_string(), "b".into(), "c".into()];
        check(&category_map(&axes, nx, ny, xr, yr, &cells, &legend).unwrap(), sz)?;
        let values: Vec<f64> = raw[..n].iter().map(|p| p.0).collect();
        match heat_map(&axes, nx, ny, xr, yr, &values, "value") {
            Ok(bytes) => check(&bytes, sz)?,
            Err(e) => prop_assert!(values.iter().all(|v| !v.is_finite()) && matches!(e, PlotError::NoFiniteData { .. }), "{e}"),
        }
    }

    #[test]
    fn lines_never_panic(
        series in prop::collection::vec(prop::collection::vec((value(), value(), value(), value()), 1..20), 1..6),
        log_y in any::<bool>(),
        sz in size(),
    ) {
        let axes = axes().with_size(sz.0, sz.1);
        let series: Vec<Series> = series.into_iter().enumerate().map(|(i, p)| Series::new(format!("s{i}"), p)).collect();
        match lines(&axes, &series, log_y) {
            Ok(bytes) => check(&bytes, sz)?,
            Err(e) => prop_assert!(matches!(e, PlotError::NoFiniteData { .. }), "{e}"),
        }
    }
}
