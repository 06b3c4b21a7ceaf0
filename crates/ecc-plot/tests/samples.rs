//! One sample of each chart on made-up but realistic data, written to the folder named by
//! `ECC_PLOT_SAMPLES` (e.g. `ECC_PLOT_SAMPLES=/tmp/ecc-plot-samples cargo test -p ecc-plot --test
//! samples`) for a person to look at. Without the variable it only checks that they draw.

use ecc_plot::{category_map, heat_map, lines, scatter, Axes, Series, MISSING_CATEGORY};

/// A period-doubling cascade: the logistic map's attractor, its parameter stretched over a range
/// of slopes and its state over step periods, with the first doublings marked.
/// Points and labelled marks of a scatter plot.
type Scatter = (Vec<(f64, f64)>, Vec<(f64, String)>);

fn bifurcation() -> Scatter {
    let slope = |r: f64| 0.010 + (r - 2.8) / 1.2 * 0.012;
    let mut points = Vec::new();
    for i in 0..600 {
        let r = 2.8 + 1.2 * f64::from(i) / 599.0;
        let mut x = 0.5;
        for _ in 0..300 {
            x = r * x * (1.0 - x);
        }
        for _ in 0..64 {
            x = r * x * (1.0 - x);
            points.push((slope(r), 0.6 + 0.3 * x));
        }
    }
    let marks = vec![
        (slope(3.0), "1→2".to_string()),
        (slope(3.449), "2→4".into()),
        (slope(3.544), "4→8".into()),
    ];
    (points, marks)
}

fn charts() -> Vec<(&'static str, Vec<u8>)> {
    let (points, marks) = bifurcation();
    let bif = scatter(
        &Axes::new(
            "Period doubling of the passive gait",
            "slope γ (rad)",
            "step period (s)",
        ),
        &points,
        &marks,
    )
    .unwrap();

    // A basin over the initial stance angle and swing velocity: falls outside a tilted ellipse,
    // a period-1 core, a period-2 rim, undecided cells at the border.
    let (nx, ny) = (121, 81);
    let mut cells = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let (x, y) = (-0.3 + 0.3 * ix as f64 / 60.0, -1.0 + 1.5 * iy as f64 / 80.0);
            let r = ((x + 0.14) / 0.1).powi(2) + ((y + 0.2 - 2.0 * (x + 0.14)) / 0.45).powi(2);
            cells.push(match r {
                r if r < 0.6 => 1,
                r if r < 0.95 => 2,
                r if r < 1.05 => MISSING_CATEGORY,
                _ => 0,
            });
        }
    }
    let legend = [
        "falls".to_string(),
        "period-1 gait".into(),
        "period-2 gait".into(),
    ];
    let basin = category_map(
        &Axes::new(
            "Basin of attraction (γ = 0.009)",
            "θ1 at heel strike (rad)",
            "dθ2/dt (rad/s)",
        ),
        nx,
        ny,
        (-0.3, 0.0),
        (-1.0, 0.5),
        &cells,
        &legend,
    )
    .unwrap();

    // Design map: walking speed over ECC's λ and the torque ratio, NaN where it falls.
    let (nx, ny) = (40, 30);
    let mut values = Vec::with_capacity(nx * ny);
    for iy in 0..ny {
        for ix in 0..nx {
            let (lam, ratio) = (0.02 + 0.5 * ix as f64 / 39.0, 0.1 + 0.8 * iy as f64 / 29.0);
            let v = 0.15 + 0.4 * lam.sqrt() * (1.0 - (ratio - 0.4).powi(2));
            values.push(if lam > 0.1 + 0.45 * ratio || (ratio > 0.8 && lam < 0.1) {
                f64::NAN
            } else {
                v
            });
        }
    }
    let design = heat_map(
        &Axes::new("Design map: ECC walking speed", "λ (J/s)", "torque ratio u2/u1"),
        nx,
        ny,
        (0.02, 0.52),
        (0.1, 0.9),
        &values,
        "speed (m/s)",
    )
    .unwrap();

    // MFPT against noise, three controllers, the robust one never falling at low noise.
    let sigmas = [0.002, 0.004, 0.006, 0.008, 0.010, 0.012, 0.016, 0.020];
    let mfpt = |scale: f64, inf_below: f64| -> Vec<(f64, f64, f64, f64)> {
        sigmas
            .iter()
            .map(|&s| {
                if s < inf_below {
                    (s, f64::INFINITY, 2e4, f64::INFINITY)
                } else {
                    let m = (scale / s).exp().min(1e7);
                    (s, m, m * 0.6, m * 1.6)
                }
            })
            .collect()
    };
    let series = [
        Series::new("passive", mfpt(0.03, 0.0)),
        Series::new("ECC ratio", mfpt(0.05, 0.0)),
        Series::new("ECC + ZMP", mfpt(0.09, 0.005)),
    ];
    let mfpt = lines(
        &Axes::new("Mean first-passage time", "noise σ (rad/s)", "MFPT (steps)"),
        &series,
        true,
    )
    .unwrap();
    let mut out = vec![
        ("bifurcation", bif),
        ("basin", basin),
        ("design_map", design),
        ("mfpt", mfpt),
    ];
    out.extend(small_charts(&points, &marks, &series));
    out
}

/// The same kinds of chart at the smallest size, with long texts and awkward values: the layout's
/// worst case.
fn small_charts(
    points: &[(f64, f64)],
    marks: &[(f64, String)],
    series: &[Series],
) -> Vec<(&'static str, Vec<u8>)> {
    let long = Axes::new(
        "A title far too long to fit on a small chart, so it is cut",
        "an x label that is also much too long for this width",
        "a long y label, cut to the height",
    )
    .with_size(ecc_plot::MIN_SIZE.0, ecc_plot::MIN_SIZE.1);
    let big: Vec<(f64, f64)> = points
        .iter()
        .map(|&(x, y)| (x * 1e7 + 123456.0, y * 1e-5))
        .collect();
    let marks: Vec<(f64, String)> = marks
        .iter()
        .map(|(x, l)| (x * 1e7 + 123456.0, l.clone()))
        .collect();
    let legend: Vec<String> = (0..12).map(|i| format!("category number {i}")).collect();
    let cells: Vec<u16> = (0..100).map(|i| (i % 13) as u16).collect();
    let values: Vec<f64> = (0..100)
        .map(|i| {
            if i % 7 == 0 {
                f64::NAN
            } else {
                1e-4 * f64::from(i) + 0.0123
            }
        })
        .collect();
    vec![
        ("small_scatter", scatter(&long, &big, &marks).unwrap()),
        (
            "small_basin",
            category_map(&long, 10, 10, (0.0, 1e-3), (5.0, 50.0), &cells, &legend).unwrap(),
        ),
        (
            "small_design_map",
            heat_map(
                &long,
                10,
                10,
                (-1.0, 1.0),
                (0.0, 1.0),
                &values,
                "a long value label",
            )
            .unwrap(),
        ),
        ("small_mfpt_linear", lines(&long, series, false).unwrap()),
    ]
}

#[test]
fn samples() {
    let charts = charts();
    let Some(dir) = std::env::var_os("ECC_PLOT_SAMPLES") else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in charts {
        std::fs::write(dir.join(format!("{name}.png")), bytes).unwrap();
    }
}
