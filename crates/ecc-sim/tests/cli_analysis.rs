//! `ecc-sim bifurcation`, `basin`, `mfpt` and `design-map` as a user runs them: what they print,
//! the CSV and PNG they write, bad input, the same table on any number of threads, and Ctrl-C
//! with the partial table written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

fn temp_dir(tag: &str) -> PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "ecc-sim-analysis-{}-{tag}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

fn goswami() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios/goswami.toml").to_string()
}

fn ecc_sim(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run ecc-sim")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn png_size(p: &Path) -> (u32, u32) {
    let b = std::fs::read(p).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{} is a PNG", p.display());
    let w = u32::from_be_bytes(b[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(b[20..24].try_into().unwrap());
    (w, h)
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn bifurcation_prints_the_located_doubling_and_writes_csv_and_png() {
    let dir = temp_dir("bif");
    let g = goswami();
    let o = ecc_sim(
        &dir,
        &[
            "bifurcation",
            &g,
            "--param",
            "phi",
            "--from",
            "0.066",
            "--to",
            "0.0785",
            "--steps",
            "6",
            "--transient",
            "80",
            "--window",
            "16",
        ],
    );
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", text(&o.stderr));
    let line = out
        .lines()
        .find(|l| l.starts_with("period doubling 1 -> 2 at phi = "))
        .unwrap_or_else(|| panic!("{out}"));
    let v: f64 = line["period doubling 1 -> 2 at phi = ".len()..]
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    // Where the period-1 gait's multiplier crosses -1 (located to 1e-7; the same value from any
    // grid of the diagram).
    assert!((v - 0.0766356).abs() < 2e-6, "{v}");
    assert_eq!(
        files_in(&dir),
        ["goswami-bifurcation.csv", "goswami-bifurcation.png"]
    );
    let csv = std::fs::read_to_string(dir.join("goswami-bifurcation.csv")).unwrap();
    assert!(csv.starts_with("phi,status,period,fell_after,why,step,step_period,length,x0,x1,x2\n"));
    assert_eq!(csv.lines().count(), 1 + 6 * 16);
    // Period 1 below the doubling, period 2 at the last value; the value next to the doubling
    // (multiplier near -1) has not settled within 80 steps.
    let status = |i: usize| {
        csv.lines()
            .nth(1 + 16 * i)
            .unwrap()
            .split(',')
            .nth(1)
            .unwrap()
            .to_string()
    };
    assert_eq!((0..4).map(status).collect::<Vec<_>>(), ["periodic"; 4]);
    assert!(
        csv.lines().nth(1 + 16 * 5).unwrap().contains(",periodic,2,"),
        "{csv}"
    );
    assert_eq!(png_size(&dir.join("goswami-bifurcation.png")), (900, 600));
}

#[test]
fn the_tables_do_not_depend_on_the_threads() {
    let dir = temp_dir("threads");
    let g = goswami();
    for t in ["1", "2"] {
        let csv = format!("basin-{t}.csv");
        let o = ecc_sim(
            &dir,
            &[
                "basin",
                &g,
                "--cells",
                "6",
                "--max-steps",
                "12",
                "--threads",
                t,
                "--csv",
                &csv,
                "--no-png",
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        let csv = format!("mfpt-{t}.csv");
        let o = ecc_sim(
            &dir,
            &[
                "mfpt",
                &g,
                "--sigma",
                "0:0.02",
                "--sigmas",
                "3",
                "--rollouts",
                "6",
                "--cap",
                "40",
                "--threads",
                t,
                "--csv",
                &csv,
                "--no-png",
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    }
    let read = |n: &str| std::fs::read(dir.join(n)).unwrap();
    assert_eq!(read("basin-1.csv"), read("basin-2.csv"));
    assert_eq!(read("mfpt-1.csv"), read("mfpt-2.csv"));
    let basin = text(&read("basin-1.csv"));
    assert_eq!(basin.lines().count(), 1 + 36);
    assert!(
        basin.contains(",converged,") && basin.contains(",fell,"),
        "{basin}"
    );
    let mfpt = text(&read("mfpt-1.csv"));
    let rows: Vec<&str> = mfpt.lines().skip(1).collect();
    assert_eq!(rows.len(), 3);
    // sigma = 0: no fall within the cap, MFPT unbounded.
    assert!(rows[0].starts_with("goswami,slope,0,6,0,240,inf,"), "{mfpt}");
}

/// `ecc-sim design-map fig7` over lambda = 0.25..0.34 x mu = 8..10 on 2 x 2 cells, then `more`.
fn design_fig7(dir: &Path, more: &[&str]) -> Output {
    let base = [
        "design-map",
        "fig7",
        "--x",
        "lambda=0.25:0.34",
        "--y",
        "mu=8:10",
        "--cells",
        "2",
    ];
    ecc_sim(dir, &[&base[..], more].concat())
}

#[test]
fn design_map_finds_gaits_and_writes_its_heat_map() {
    let dir = temp_dir("design");
    let o = design_fig7(&dir, &["--metric", "speed"]);
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", text(&o.stderr));
    let csv = std::fs::read_to_string(dir.join("fig7-design.csv")).unwrap();
    assert_eq!(csv.lines().count(), 5);
    // Each cell's status follows its spectral radius; fig7's own gains are a stable gait with
    // fig7's speed (`ecc-sim fixed-point fig7`: 0.405814 m/s).
    for l in csv.lines().skip(1) {
        let f: Vec<&str> = l.split(',').collect();
        let rho: f64 = f[6].parse().unwrap();
        assert_eq!(f[2], if rho < 1.0 { "gait" } else { "unstable" }, "{l}");
    }
    let fig7 = csv.lines().find(|l| l.starts_with("0.34,10,")).unwrap();
    let speed: f64 = fig7.split(',').nth(3).unwrap().parse().unwrap();
    assert!(
        fig7.starts_with("0.34,10,gait,") && (speed - 0.405814).abs() < 1e-6,
        "{fig7}"
    );
    assert_eq!(png_size(&dir.join("fig7-design.png")), (900, 600));

    // With the MFPT on step heights: the summary says on what ground, every stable gait has its
    // MFPT (fig7 at sigma = 2 mm walks tens of steps, so some rollouts fall within 60).
    let o = design_fig7(
        &dir,
        &[
            "--metric",
            "mfpt",
            "--mfpt-sigma",
            "0.002",
            "--mfpt-ground",
            "height",
            "--rollouts",
            "8",
            "--cap",
            "60",
            "--csv",
            "h.csv",
            "--no-png",
        ],
    );
    let out = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}{}", text(&o.stderr));
    assert!(
        out.contains(
            "mfpt:       rough height sigma = 0.002 m, 8 rollouts of at most 60 steps per gait, seed 1"
        ),
        "{out}"
    );
    let csv = std::fs::read_to_string(dir.join("h.csv")).unwrap();
    for l in csv.lines().skip(1).filter(|l| l.contains(",gait,")) {
        let mfpt: f64 = l.split(',').nth(12).unwrap().parse().unwrap();
        assert!(mfpt.is_finite() && mfpt > 1.0, "{l}");
    }
}

#[test]
fn bad_input_is_one_error_line_and_nothing_written() {
    let dir = temp_dir("bad");
    let g = goswami();
    std::fs::create_dir(dir.join("adir")).unwrap();
    for (args, needle) in [
        (
            vec![
                "bifurcation",
                g.as_str(),
                "--param",
                "nope",
                "--from",
                "0",
                "--to",
                "1",
            ],
            "nope",
        ),
        (
            vec![
                "bifurcation",
                g.as_str(),
                "--param",
                "phi",
                "--from",
                "0.04",
                "--to",
                "0.05",
                "--plot",
                "x9",
            ],
            "--plot",
        ),
        (
            vec!["basin", g.as_str(), "--x-axis", "1", "--y-axis", "1"],
            "--x-axis",
        ),
        (vec!["basin", g.as_str(), "--x-range", "0.1"], "--x-range"),
        (vec!["mfpt", g.as_str(), "--sigma", "-1:0.1"], "--sigma"),
        (
            vec!["mfpt", g.as_str(), "--ground", "height", "--markov"],
            "--ground slope",
        ),
        (
            vec!["mfpt", g.as_str(), "--markov", "--markov-nodes", "8,6,4"],
            "--markov-nodes",
        ),
        (
            vec!["mfpt", g.as_str(), "--markov", "--markov-nodes", "8,6,4,65"],
            "2 to 64 mesh nodes",
        ),
        (
            vec!["design-map", "fig7", "--x", "lambda", "--y", "mu=1:2"],
            "--x",
        ),
        (
            vec![
                "design-map",
                "fig7",
                "--x",
                "lambda=0.2:0.3",
                "--y",
                "mu=1:2",
                "--metric",
                "mfpt",
            ],
            "--mfpt-sigma",
        ),
        (vec!["basin", g.as_str(), "--csv", "adir"], "adir"),
        (vec!["basin", g.as_str(), "--threads", "0"], "--threads"),
    ] {
        let o = ecc_sim(&dir, &args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: {err}"
        );
        assert_eq!(files_in(&dir), ["adir"], "{args:?}");
    }
    // An unknown kind of ground is refused by the argument parser, with the kinds it knows.
    for args in [
        vec!["mfpt", g.as_str(), "--ground", "gravel"],
        vec![
            "design-map",
            "fig7",
            "--x",
            "lambda=0.2:0.3",
            "--y",
            "mu=1:2",
            "--mfpt-sigma",
            "0.01",
            "--mfpt-ground",
            "ice",
        ],
    ] {
        let o = ecc_sim(&dir, &args);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.starts_with("error: ") && err.contains("ground") && err.contains("(slope or height)"),
            "{args:?}: {err}"
        );
        assert_eq!(files_in(&dir), ["adir"], "{args:?}");
    }
}

#[test]
fn ctrl_c_writes_the_partial_table() {
    let dir = temp_dir("sigint");
    let g = goswami();
    let child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
        .args(["basin", &g, "--cells", "400", "--max-steps", "30", "-q"])
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The cycle is found in well under a second; 160 000 cells take minutes.
    std::thread::sleep(Duration::from_millis(2500));
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let out = child.wait_with_output().unwrap();
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        err.starts_with("ecc-sim: interrupted by Ctrl-C (SIGINT): stopped after ")
            && err.contains("partial table"),
        "{err}"
    );
    assert_eq!(files_in(&dir), ["goswami-basin.csv", "goswami-basin.png"]);
    let csv = std::fs::read_to_string(dir.join("goswami-basin.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 400 * 400, "every cell has its row");
    let not = csv.matches(",not_computed,").count();
    assert!(not > 0 && not < 400 * 400, "{not} cells not computed");
}
