//! The `ecc-sim` binary as a user runs it: exit codes, what it prints, the files it writes (and
//! does not leave behind on errors).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicU32, Ordering};

/// A fresh, empty directory under Cargo's per-target temporary directory.
fn temp_dir(tag: &str) -> PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "ecc-sim-cli-{}-{tag}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create temp dir");
    d
}

fn ecc_sim(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("run ecc-sim")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Exit code 2 and exactly one `error: ...` line on stderr (no panic, no backtrace); the line.
fn expect_input_error(o: &Output) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "stdout:\n{}\nstderr:\n{err}", stdout(o));
    assert!(!err.contains("panicked") && !err.contains("backtrace"), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "one line expected:\n{err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    lines[0].to_string()
}

/// Files in `dir` (hidden temporary files included).
fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

const BASE_TOML: &str = "\
[controller]
law = \"ecc_ratio\"
lambda = 0.34
mu = 10.0

[initial]
theta = [-0.2, 0.2]
dtheta = [0.9, 0.8]

[sim]
duration = 1.0
";

fn write_toml(dir: &Path, name: &str, text: &str) -> String {
    std::fs::write(dir.join(name), text).expect("write toml");
    name.to_string()
}

#[test]
fn run_fig7_prints_the_table_and_the_outcome_and_writes_the_log() {
    let dir = temp_dir("run");
    let o = ecc_sim(&dir, &["run", "fig7", "--duration", "3"]);
    let out = stdout(&o);
    assert!(o.status.success(), "stdout:\n{out}\nstderr:\n{}", stderr(&o));
    for col in [
        "step", "period", "length", "speed", "E_in", "CoT", "max|u1|", "max|u2|", "ZMP_min", "ZMP_max",
    ] {
        assert!(out.contains(col), "column {col} missing:\n{out}");
    }
    // A 3 s run of fig7 (period about 0.8 s) completes 3 steps: rows "1", "2", "3".
    let rows: Vec<&str> = out
        .lines()
        .filter(|l| {
            l.split_whitespace()
                .next()
                .is_some_and(|w| w.parse::<u32>().is_ok())
        })
        .collect();
    assert_eq!(rows.len(), 3, "{out}");
    for r in &rows {
        assert_eq!(r.split_whitespace().count(), 12, "{r}");
    }
    assert!(out.contains("outcome: walking (3 steps)"), "{out}");
    let log = dir.join("fig7.mcap");
    let bytes = std::fs::read(&log).expect("fig7.mcap written");
    assert!(bytes.starts_with(b"\x89MCAP"), "not an MCAP file");
    assert_eq!(
        files_in(&dir),
        vec!["fig7.mcap".to_string()],
        "no temporary files left"
    );
}

#[test]
fn run_writes_the_csv_time_series() {
    let dir = temp_dir("csv");
    let o = ecc_sim(
        &dir,
        &[
            "run",
            "fig7",
            "--duration",
            "1",
            "--no-log",
            "--csv",
            "ts.csv",
            "--quiet",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("ts.csv")).expect("csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,theta1,theta2,dtheta1,dtheta2,u1,u2,E,E_phi,zmp,R_n,R_t,mode,status,step,foot_x,foot_y")
    );
    let first: Vec<f64> = lines
        .next()
        .expect("a row")
        .split(',')
        .map(|v| v.parse().expect("number"))
        .collect();
    assert_eq!(first.len(), 17);
    assert_eq!(&first[..5], &[0.0, -0.2, 0.2, 0.9, 0.8]);
    // 1000 grid samples, the initial one and two per heel strike.
    assert!(text.lines().count() > 1000);
    assert_eq!(
        files_in(&dir),
        vec!["ts.csv".to_string()],
        "--no-log writes no log"
    );
}

#[test]
fn a_fall_is_a_result_not_an_error() {
    let dir = temp_dir("fall");
    // Far too slow to step over: the walker stops and falls backward.
    let toml = BASE_TOML
        .replace("dtheta = [0.9, 0.8]", "dtheta = [0.2, 0.2]")
        .replace("lambda = 0.34", "lambda = 0.01");
    let f = write_toml(&dir, "slow.toml", &toml);
    let o = ecc_sim(&dir, &["run", &f, "--no-log"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("outcome: fell at t = "), "{}", stdout(&o));
}

#[test]
fn an_unknown_scenario_is_named() {
    let dir = temp_dir("nope");
    let line = expect_input_error(&ecc_sim(&dir, &["run", "nope"]));
    assert!(line.contains("`nope`"), "{line}");
    assert!(files_in(&dir).is_empty());
}

#[test]
fn an_unknown_key_in_a_toml_file_is_named() {
    let dir = temp_dir("key");
    let f = write_toml(
        &dir,
        "bad.toml",
        &BASE_TOML.replace("mu = 10.0", "mu = 10.0\nfrobnicate = 1"),
    );
    let line = expect_input_error(&ecc_sim(&dir, &["run", &f]));
    assert!(
        line.contains("frobnicate") && line.contains("unknown field"),
        "{line}"
    );
    assert!(line.contains("bad.toml"), "{line}");
    assert_eq!(
        files_in(&dir),
        vec!["bad.toml".to_string()],
        "no log for a bad scenario"
    );
}

#[test]
fn a_wrong_type_in_a_toml_file_is_named() {
    let dir = temp_dir("type");
    let f = write_toml(&dir, "bad.toml", &BASE_TOML.replace("mu = 10.0", "mu = \"ten\""));
    let line = expect_input_error(&ecc_sim(&dir, &["run", &f]));
    assert!(
        line.contains("invalid type") && line.contains("\"ten\""),
        "{line}"
    );
}

#[test]
fn an_out_of_range_value_names_the_field() {
    let dir = temp_dir("range");
    let f = write_toml(&dir, "bad.toml", &format!("[model]\nm_h = -1\n\n{BASE_TOML}"));
    let line = expect_input_error(&ecc_sim(&dir, &["run", &f]));
    assert!(line.contains("model.m_h"), "{line}");
}

#[test]
fn an_unwritable_log_path_is_named_and_leaves_no_file() {
    let dir = temp_dir("out");
    let bad = "/nonexistent/dir/x.mcap";
    let line = expect_input_error(&ecc_sim(&dir, &["run", "fig7", "--duration", "1", "--out", bad]));
    assert!(line.contains(bad), "{line}");
    assert!(!Path::new(bad).exists());
    assert!(files_in(&dir).is_empty(), "{:?}", files_in(&dir));

    // A directory in place of the CSV file: nothing is written, not even the log.
    std::fs::create_dir(dir.join("sub")).expect("mkdir");
    let line = expect_input_error(&ecc_sim(
        &dir,
        &["run", "fig7", "--duration", "1", "--csv", "sub"],
    ));
    assert!(line.contains("`sub`"), "{line}");
    assert_eq!(files_in(&dir), vec!["sub".to_string()]);
}

#[test]
fn invalid_option_values_are_errors() {
    let dir = temp_dir("opts");
    let line = expect_input_error(&ecc_sim(&dir, &["run", "fig7", "--h", "0.5", "--no-log"]));
    assert!(line.contains("--h"), "{line}");
    let line = expect_input_error(&ecc_sim(&dir, &["run", "fig7", "--duration", "-1", "--no-log"]));
    assert!(line.contains("--duration"), "{line}");
    let line = expect_input_error(&ecc_sim(
        &dir,
        &["sweep", "fig9", "--param", "nope", "--from", "0", "--to", "1"],
    ));
    assert!(line.contains("nope"), "{line}");
}

#[test]
fn fixed_point_of_fig7_is_stable() {
    let dir = temp_dir("fp");
    let o = ecc_sim(&dir, &["fixed-point", "fig7"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}\n{}", stderr(&o));
    for what in [
        "x*",
        "period",
        "length",
        "speed",
        "E+",
        "eigenvalues",
        "max singular value",
        "finite-difference step",
    ] {
        assert!(out.contains(what), "{what} missing:\n{out}");
    }
    assert!(out.contains("verdict: stable"), "{out}");
    // The paper's E0 = 21.8575 J is fig7's energy just after impact.
    let e_line = out
        .lines()
        .find(|l| l.trim_start().starts_with("E+"))
        .expect("E+ line");
    let e: f64 = e_line
        .split('=')
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("E+ value");
    assert!((e - 21.8575).abs() < 0.01, "{e}");
}

#[test]
fn fixed_point_of_an_unknown_scenario_is_an_input_error() {
    let dir = temp_dir("fpnope");
    let line = expect_input_error(&ecc_sim(&dir, &["fixed-point", "nope"]));
    assert!(line.contains("`nope`"), "{line}");
}

/// `sweep --help` lists every gain the sweep can vary, by its gain-table name, and the
/// controller line of `run` names the gains as the table does.
#[test]
fn sweep_help_and_the_controller_line_use_the_gain_table() {
    let dir = temp_dir("gainhelp");
    let o = ecc_sim(&dir, &["sweep", "--help"]);
    let help = stdout(&o);
    assert!(o.status.success(), "{help}");
    for law in ecc_core::control::AnyController::LAWS {
        for s in ecc_core::control::AnyController::law_gains(law).unwrap() {
            assert!(
                help.contains(s.name),
                "`sweep --help` does not name `{}`:\n{help}",
                s.name
            );
        }
    }
    let o = ecc_sim(&dir, &["run", "fig5", "--duration", "0.1", "--no-log", "-q"]);
    let out = stdout(&o);
    assert!(o.status.success(), "{out}");
    assert!(
        out.contains(
            "controller: ecc_zmp (lambda = 0.07 J/s, u_plus = 0.15 N*m, u_minus = -0.05 N*m, psi = 0.05 rad, ankle_rule = power)"
        ),
        "{out}"
    );
}

#[test]
fn sweep_prints_one_row_per_value_and_writes_csv() {
    let dir = temp_dir("sweep");
    let o = ecc_sim(
        &dir,
        &[
            "sweep", "fig9", "--param", "zeta", "--from", "0", "--to", "2", "--steps", "3", "--csv", "s.csv",
        ],
    );
    let out = stdout(&o);
    assert!(o.status.success(), "{out}\n{}", stderr(&o));
    let rows: Vec<Vec<f64>> = out
        .lines()
        .filter(|l| l.ends_with("stable"))
        .map(|l| {
            l.split_whitespace()
                .take(7)
                .map(|v| v.parse().expect("number"))
                .collect()
        })
        .collect();
    assert_eq!(rows.len(), 3, "{out}");
    assert_eq!(rows.iter().map(|r| r[0]).collect::<Vec<_>>(), vec![0.0, 1.0, 2.0]);
    // Fig. 9: the largest singular value decreases as zeta grows.
    assert!(rows[0][1] > rows[1][1] && rows[1][1] > rows[2][1], "{out}");
    let csv = std::fs::read_to_string(dir.join("s.csv")).expect("csv");
    assert!(
        csv.starts_with("zeta,max_singular_value,spectral_radius,"),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 4);
}

#[test]
fn list_names_every_scenario() {
    let dir = temp_dir("list");
    let o = ecc_sim(&dir, &["list"]);
    assert!(o.status.success());
    let out = stdout(&o);
    for n in ecc_sim::scenario::NAMED {
        assert!(out.contains(n), "{n}:\n{out}");
    }
}

#[test]
fn help_documents_that_a_fall_exits_zero() {
    let dir = temp_dir("help");
    let o = ecc_sim(&dir, &["run", "--help"]);
    assert!(o.status.success());
    let out = stdout(&o);
    assert!(out.contains("Exit status") && out.contains("falls"), "{out}");
}

/// The kneed walker through the same commands: `run fig12` walks Fig. 11's sequence and writes
/// its log, `fixed-point fig12` reports a stable cycle in the compass's report, and `sweep fig12`
/// follows it over a kneed gain (an unknown parameter is an input error naming it).
#[test]
fn fig12_runs_and_has_a_stable_fixed_point() {
    let dir = temp_dir("fig12");
    let o = ecc_sim(&dir, &["run", "fig12", "--duration", "3", "--csv", "fig12.csv"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("outcome: walking (3 steps)"), "{out}");
    assert!(dir.join("fig12.mcap").is_file() && dir.join("fig12.csv").is_file());
    let o = ecc_sim(&dir, &["fixed-point", "fig12"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("verdict: stable"), "{out}");
    assert!(out.contains("period    = 0.810"), "{out}");
    // Three angles in the post-impact state, the swing knee straight: theta3+ = theta2+.
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with("theta+"))
        .unwrap();
    let angles: Vec<&str> = line
        .split('[')
        .nth(1)
        .unwrap()
        .split(']')
        .next()
        .unwrap()
        .split(", ")
        .collect();
    assert_eq!(angles.len(), 3, "{line}");
    assert_eq!(angles[1], angles[2], "{line}");
    let fp_period = out
        .lines()
        .find(|l| l.contains("period    ="))
        .unwrap()
        .to_owned();

    let err = expect_input_error(&ecc_sim(
        &dir,
        &["sweep", "fig12", "--param", "zeta", "--from", "0", "--to", "1"],
    ));
    assert!(err.contains("zeta"), "{err}");
    let o = ecc_sim(
        &dir,
        &[
            "sweep",
            "fig12",
            "--param",
            "lambda",
            "--from",
            "4.5",
            "--to",
            "5.5",
            "--steps",
            "3",
            "--csv",
            "sweep.csv",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(out.contains("3 of 3 values with a fixed point"), "{out}");
    // The middle value is fig12's own lambda: its row is the fixed point's period.
    let period: f64 = fp_period
        .split('=')
        .nth(1)
        .unwrap()
        .trim()
        .trim_end_matches(" s")
        .parse()
        .unwrap();
    let mid = out
        .lines()
        .find(|l| l.trim_start().starts_with("5.0000"))
        .unwrap();
    let row_period: f64 = mid.split_whitespace().nth(3).unwrap().parse().unwrap();
    assert!((row_period - period).abs() <= 1e-5, "{mid} vs {period}");
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
}

/// A kneed scenario file goes through the commands as `fig12` does: the file that writes fig12
/// out has fig12's fixed point, line for line after the scenario's own name.
#[test]
fn a_kneed_scenario_file_is_a_scenario_like_any_other() {
    let dir = temp_dir("kneed-file");
    let file = dir.join("kneed.toml");
    std::fs::write(
        &file,
        "name = \"my-kneed\"\n[model]\npreset = \"table2\"\n[controller]\nlaw = \"ecc_ratio\"\nlambda = 5.0\nmu = 4.0\n\
         [initial]\ntheta = [-0.25, 0.25, 0.25]\ndtheta = [1.0, 0.5, 0.5]\n[sim]\nduration = 10.0\n",
    )
    .unwrap();
    let path = file.to_str().unwrap();
    let from_file = ecc_sim(&dir, &["fixed-point", path, "--quiet"]);
    assert!(from_file.status.success(), "{}", stderr(&from_file));
    let builtin = ecc_sim(&dir, &["fixed-point", "fig12", "--quiet"]);
    let body =
        |o: &std::process::Output| -> Vec<String> { stdout(o).lines().skip(1).map(str::to_owned).collect() };
    assert_eq!(body(&from_file), body(&builtin));
    assert!(stdout(&from_file).starts_with("scenario:   my-kneed"));
    let o = ecc_sim(&dir, &["run", path, "--duration", "2", "--no-log"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("outcome: walking (2 steps)"),
        "{}",
        stdout(&o)
    );
}
