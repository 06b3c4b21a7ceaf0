//! Output paths, streaming writers and interrupts, as a user meets them: nothing the user has is
//! destroyed (a device or FIFO is written through, a directory or a duplicate output refused up
//! front), an interrupted run leaves no temporary file and says what was kept, the streamed log is
//! the log of the finished run, and random options and scenario files never panic or hang.

// `is_multiple_of` needs Rust 1.87; the workspace supports 1.85.
#![allow(clippy::manual_is_multiple_of)]

use ecc_sim::log::{LogMeta, LogObserver, LogOptions, McapLogger};
use ecc_sim::run::run_observed;
use ecc_sim::scenario::Scenario;
use std::io::{Cursor, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

fn temp_dir(tag: &str) -> PathBuf {
    static N: AtomicU32 = AtomicU32::new(0);
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "ecc-sim-out-{}-{tag}-{}",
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

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Exit 2 with one `error: ...` line naming `what`.
fn expect_refused(o: &Output, what: &str) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(
        lines[0].starts_with("error: ") && lines[0].contains(what),
        "{err}"
    );
    lines[0].to_owned()
}

fn is_char_device(p: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_char_device())
}

/// A character device equal to `/dev/null` at `dir/name` (made with `mknod`, which needs root);
/// `None` with the reason printed when it cannot be made.
fn null_device(dir: &Path, name: &str) -> Option<PathBuf> {
    let p = dir.join(name);
    match Command::new("mknod").arg(&p).args(["c", "1", "3"]).output() {
        Ok(o) if o.status.success() && is_char_device(&p) => Some(p),
        Ok(o) => {
            println!(
                "skipped: cannot make a character device with mknod (not root?): {}",
                String::from_utf8_lossy(&o.stderr).trim()
            );
            None
        }
        Err(e) => {
            println!("skipped: no mknod ({e})");
            None
        }
    }
}

fn mkfifo(p: &Path) {
    let o = Command::new("mkfifo").arg(p).output().expect("run mkfifo");
    assert!(
        o.status.success(),
        "mkfifo: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Messages of an MCAP file by the official Python reader: `(topic, log_time, data)` digests.
fn python_messages(path: &Path) -> Vec<String> {
    let script = r#"
import sys, hashlib
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    for schema, channel, message in r.iter_messages(log_time_order=False):
        print(channel.topic, message.log_time, hashlib.sha1(message.data).hexdigest())
"#;
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(path)
        .output()
        .expect("python3 with `pip install mcap`");
    assert!(
        o.status.success(),
        "mcap reader: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(str::to_owned)
        .collect()
}

/// The log streamed while running is byte for byte the log of the finished run (the same
/// order of messages, the stick figure on the last sample), for a walking run, a run with the
/// ZMP controller's many switch events, and a fall.
#[test]
fn streaming_a_run_writes_the_bytes_of_the_finished_run() {
    for (name, duration) in [("fig7", 4.0), ("fig5", 3.0), ("fig3", 2.5)] {
        let mut sc = Scenario::named(name).expect("named scenario");
        sc.sim.duration = duration;
        let meta = LogMeta::new(name, "test");
        let result = ecc_sim::simulate(&sc.model, &sc.sim, sc.controller, &sc.x0).unwrap();
        let mut whole = McapLogger::new(Cursor::new(Vec::new()), &meta, Some(&sc.model)).unwrap();
        whole.log_result(&result).unwrap();
        let whole = whole.finish().unwrap().into_inner();

        let mut log = McapLogger::with_options(
            Cursor::new(Vec::new()),
            &meta,
            Some(&sc.model),
            LogOptions::default(),
        )
        .unwrap();
        let mut obs = LogObserver::new(&mut log);
        let end = run_observed(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut obs).unwrap();
        assert!(obs.take_error().is_none());
        assert!(!end.stopped);
        assert_eq!(end.samples as usize, result.series.len(), "{name}");
        assert_eq!(end.events as usize, result.events.len(), "{name}");
        log.stream_end(end.t_final, &end.outcome, &end.x_final, end.rk4_steps)
            .unwrap();
        let streamed = log.finish().unwrap().into_inner();
        assert!(whole.len() > 10_000, "{name}: a real log");
        assert!(
            streamed == whole,
            "{name}: streamed {} bytes, whole {} bytes",
            streamed.len(),
            whole.len()
        );
    }
}

/// `--out` on a character device writes through it: the device stays a device (as root, where
/// the old rename replaced `/dev/full`), the run succeeds, nothing else appears.
#[test]
fn a_character_device_is_written_through_never_replaced() {
    let dir = temp_dir("chardev");
    let Some(dev) = null_device(&dir, "null") else {
        return;
    };
    let o = ecc_sim(
        &dir,
        &[
            "run",
            "fig7",
            "--duration",
            "2",
            "--out",
            "null",
            "--csv",
            "null2",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(is_char_device(&dev), "the device was replaced");
    assert_eq!(files_in(&dir), vec!["null", "null2"]);
    // The CSV over a device too.
    let o = ecc_sim(
        &dir,
        &["run", "fig7", "--duration", "1", "--no-log", "--csv", "null"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(is_char_device(&dev));
    // Sweep and kneed outputs follow the same rule.
    let o = ecc_sim(
        &dir,
        &[
            "sweep", "fig9", "--param", "zeta", "--from", "0", "--to", "1", "--steps", "2", "--csv", "null",
            "-q",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = ecc_sim(&dir, &["run", "fig12", "--duration", "1", "--out", "null"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(is_char_device(&dev));
    assert_eq!(files_in(&dir), vec!["null", "null2"]);
}

/// A FIFO is written through (no rename, no truncation): its reader gets a complete, valid MCAP
/// log — the same messages as a regular file of the same run.
#[test]
fn a_fifo_gets_the_whole_log_for_its_reader() {
    let dir = temp_dir("fifo");
    let fifo = dir.join("pipe");
    mkfifo(&fifo);
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            std::fs::File::open(&fifo)
                .unwrap()
                .read_to_end(&mut bytes)
                .unwrap();
            bytes
        })
    };
    let o = ecc_sim(&dir, &["run", "fig7", "--duration", "3", "--out", "pipe"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let bytes = reader.join().unwrap();
    let got = dir.join("got.mcap");
    std::fs::write(&got, &bytes).unwrap();
    let o = ecc_sim(&dir, &["run", "fig7", "--duration", "3", "--out", "file.mcap"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let via_fifo = python_messages(&got);
    assert!(via_fifo.len() > 1000, "{}", via_fifo.len());
    assert_eq!(via_fifo, python_messages(&dir.join("file.mcap")));
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}

/// Refused before any work, exit 2, the path named: a directory, a missing directory, the same
/// file given for `--out` and `--csv` (however spelled), a block-device-like place.
#[test]
fn bad_output_paths_are_refused_up_front() {
    let dir = temp_dir("refused");
    std::fs::create_dir(dir.join("sub")).unwrap();
    std::fs::write(dir.join("sub/keep"), b"x").unwrap();
    let started = Instant::now();
    // A long run would take minutes: refusing first means it never starts.
    let long = ["run", "fig7", "--duration", "100000"];
    let line = expect_refused(&ecc_sim(&dir, &[&long[..], &["--out", "sub"]].concat()), "`sub`");
    assert!(line.contains("directory"), "{line}");
    expect_refused(
        &ecc_sim(&dir, &[&long[..], &["--out", "nope/x.mcap"]].concat()),
        "nope",
    );
    let line = expect_refused(
        &ecc_sim(
            &dir,
            &[&long[..], &["--out", "a.mcap", "--csv", "a.mcap"]].concat(),
        ),
        "a.mcap",
    );
    assert!(line.contains("--out") && line.contains("--csv"), "{line}");
    // The same file spelled another way.
    let other = format!("../{}/./a.mcap", dir.file_name().unwrap().to_str().unwrap());
    expect_refused(
        &ecc_sim(&dir, &[&long[..], &["--out", "a.mcap", "--csv", &other]].concat()),
        "a.mcap",
    );
    std::fs::write(dir.join("old.csv"), b"old").unwrap();
    expect_refused(
        &ecc_sim(
            &dir,
            &[&long[..], &["--out", "old.csv", "--csv", "old.csv"]].concat(),
        ),
        "old.csv",
    );
    expect_refused(
        &ecc_sim(
            &dir,
            &[
                "sweep", "fig9", "--param", "zeta", "--from", "0", "--to", "1", "--csv", "sub",
            ],
        ),
        "`sub`",
    );
    expect_refused(&ecc_sim(&dir, &["run", "fig12", "--csv", "sub"]), "`sub`");
    assert!(started.elapsed() < Duration::from_secs(60), "no run started");
    assert_eq!(files_in(&dir), vec!["old.csv", "sub"]);
    assert_eq!(files_in(&dir.join("sub")), vec!["keep"]);
    assert_eq!(std::fs::read(dir.join("old.csv")).unwrap(), b"old");
}

/// SIGINT and SIGTERM stop a long logged run within milliseconds: exit 130 / 143, one line
/// naming the signal (SIGTERM is not called Ctrl-C) and saying what was kept, no temporary
/// file left, an existing file at `--out` untouched.
#[test]
fn signals_stop_a_run_and_leave_nothing_behind() {
    for (sig, code, words) in [("INT", 130, "Ctrl-C (SIGINT)"), ("TERM", 143, "SIGTERM")] {
        let dir = temp_dir("signal");
        std::fs::write(dir.join("keep.mcap"), b"previous log").unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
            .args([
                "run",
                "fig7",
                "--duration",
                "3000",
                "--out",
                "keep.mcap",
                "--csv",
                "new.csv",
                "-q",
            ])
            .current_dir(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Let it write for a while (the run takes minutes).
        std::thread::sleep(Duration::from_millis(1500));
        let t0 = Instant::now();
        let k = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(k.success());
        let out = child.wait_with_output().unwrap();
        let delay = t0.elapsed();
        println!("SIG{sig}: answered in {:.1} ms", delay.as_secs_f64() * 1e3);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{err}");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{err}");
        assert!(
            lines[0].starts_with(&format!("ecc-sim: interrupted by {words}")),
            "{err}"
        );
        if sig == "TERM" {
            assert!(!err.contains("Ctrl-C"), "{err}");
        }
        assert!(
            lines[0].contains("`keep.mcap` left as it was") && lines[0].contains("`new.csv` not created"),
            "{err}"
        );
        assert_eq!(files_in(&dir), vec!["keep.mcap"], "no temporary file");
        assert_eq!(std::fs::read(dir.join("keep.mcap")).unwrap(), b"previous log");
        // The run was far from done: a run that ignored the signal would take minutes.
        assert!(delay < Duration::from_secs(30), "{delay:?}");
    }
}

/// A tiny deterministic generator (the test must not depend on a crate's stream of numbers).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn pick<'a>(&mut self, v: &[&'a str]) -> &'a str {
        v[(self.next() % v.len() as u64) as usize]
    }
}

/// A random scenario document: the keys of the format with values of random types (numbers,
/// strings, arrays of random length and content, tables), sometimes an unknown key.
fn random_toml(g: &mut Lcg) -> String {
    let num = [
        "0.34", "-1", "0", "1e308", "nan", "inf", "10", "0.2", "\"x\"", "[1, 2]", "{a = 1}", "true", "-0.0",
        "1e-300",
    ];
    let arr = [
        "[-0.2, 0.2]",
        "[0.9, 0.8]",
        "[-0.2, 0.2, \"x\", {a=1}]",
        "[]",
        "[1]",
        "[\"a\", \"b\"]",
        "[0.1, nan]",
        "[1e308, -1e308]",
        "[[1, 2], [3, 4]]",
        "0.5",
        "\"theta\"",
        "[-0.2, 0.2, 0.3]",
        "[1, 2]",
    ];
    let law = [
        "\"ecc_ratio\"",
        "\"passive\"",
        "\"ecc_zmp\"",
        "\"energy_feedback\"",
        "\"nope\"",
        "1",
        "\"virtual_gravity\"",
    ];
    let mut s = String::new();
    if g.next() % 4 != 0 {
        s += &format!("name = {}\n", g.pick(&["\"f\"", "1", "\"\"", "\"../x\""]));
    }
    if g.next() % 2 == 0 {
        s += &format!("[model]\npreset = {}\n", g.pick(&["\"table1\"", "\"x\"", "3"]));
        for k in ["m_h", "m", "a", "b", "l", "g", "phi"] {
            if g.next() % 4 == 0 {
                s += &format!("{k} = {}\n", g.pick(&num));
            }
        }
    }
    s += &format!("[controller]\nlaw = {}\n", g.pick(&law));
    for k in [
        "lambda",
        "mu",
        "zeta",
        "e0",
        "u_plus",
        "u_minus",
        "psi",
        "phi_virtual",
        "u1_max",
        "bogus",
    ] {
        if g.next() % 3 == 0 {
            s += &format!("{k} = {}\n", g.pick(&num));
        }
    }
    if g.next() % 8 != 0 {
        s += &format!("[initial]\ntheta = {}\ndtheta = {}\n", g.pick(&arr), g.pick(&arr));
    }
    if g.next() % 2 == 0 {
        s += "[sim]\n";
        s += &format!(
            "duration = {}\n",
            g.pick(&["0.5", "-1", "nan", "1e308", "\"1\"", "0"])
        );
        if g.next() % 2 == 0 {
            s += &format!("h = {}\n", g.pick(&["0.001", "0.05", "0", "1e308", "-1"]));
        }
        if g.next() % 3 == 0 {
            s += &format!(
                "record_every = {}\n",
                g.pick(&["1", "0", "-1", "99999999999", "2.5"])
            );
        }
    }
    s
}

/// Random option values and random scenario files through every command: exit 0, 1 or 2 (2 with
/// exactly one `error:` line), never a panic or a hang past its bound, never a replaced device,
/// never a leftover temporary file.
#[test]
fn random_options_and_scenario_files_never_panic_hang_or_litter() {
    let dir = temp_dir("fuzz");
    let dev = null_device(&dir, "dev");
    let mut g = Lcg(0x5eed_0012);
    // Valid values come up more often than each kind of invalid one, so that runs do work too.
    let durations = [
        "0.3", "0.8", "0.3", "0", "-1", "nan", "inf", "1e308", "x", "1e-300",
    ];
    let hs = [
        "0.001", "0.002", "0.001", "0.05", "0", "1e-300", "1e308", "-0.001", "nan",
    ];
    let outs = [
        "o.mcap", "o.mcap", "dev", "c.csv", "c.csv", ".", "nope/x", "", "s.toml",
    ];
    let ints = [
        "0",
        "1",
        "3",
        "2",
        "3",
        "-1",
        "4000000000",
        "99999999999999999999",
        "x",
    ];
    let tols = ["1e-11", "1e-9", "1e-11", "0", "-1", "nan", "1e308", "x"];
    let fds = ["1e-6", "1e-5", "1e-6", "0", "-1", "nan", "1e308", "x"];
    let floats = ["0", "0.5", "1", "2", "-1", "nan", "1e308", "x"];
    let mut runs = 0;
    let mut by_code = [0u32; 3];
    let budget = Instant::now();
    for i in 0..150 {
        std::fs::write(dir.join("s.toml"), random_toml(&mut g)).unwrap();
        let scenario = g.pick(&[
            "s.toml", "fig7", "fig5", "fig9", "fig12", "fig7", "nope", "s.toml",
        ]);
        let mut args: Vec<String> = Vec::new();
        match i % 3 {
            0 => {
                args.extend(["run".into(), scenario.into(), "-q".into()]);
                args.extend(["--duration".into(), g.pick(&durations).into()]);
                if g.next() % 2 == 0 {
                    args.extend(["--h".into(), g.pick(&hs).into()]);
                }
                match g.next() % 3 {
                    0 => args.push("--no-log".into()),
                    _ => args.extend(["--out".into(), g.pick(&outs).into()]),
                }
                if g.next() % 2 == 0 {
                    args.extend(["--csv".into(), g.pick(&outs).into()]);
                }
            }
            1 => {
                args.extend(["fixed-point".into(), scenario.into(), "-q".into()]);
                args.extend(["--warmup".into(), g.pick(&ints).into()]);
                args.extend([
                    "--max-iter".into(),
                    g.pick(&["5", "1", "5", "0", "-2", "99999999999"]).into(),
                ]);
                if g.next() % 2 == 0 {
                    args.extend(["--tol".into(), g.pick(&tols).into()]);
                }
                if g.next() % 2 == 0 {
                    args.extend(["--fd-step".into(), g.pick(&fds).into()]);
                }
                if g.next() % 3 == 0 {
                    args.extend(["--min-step-length".into(), g.pick(&floats).into()]);
                }
            }
            _ => {
                args.extend(["sweep".into(), scenario.into(), "-q".into()]);
                args.extend([
                    "--param".into(),
                    g.pick(&["zeta", "zeta", "lambda", "mu", "m_h", "nope", ""])
                        .into(),
                ]);
                args.extend(["--from".into(), g.pick(&floats).into()]);
                args.extend(["--to".into(), g.pick(&floats).into()]);
                args.extend(["--steps".into(), g.pick(&["1", "2", "2", "0", "-3", "x"]).into()]);
                args.extend(["--warmup".into(), g.pick(&["0", "2", "4000000000"]).into()]);
                args.extend(["--max-iter".into(), "4".into()]);
                if g.next() % 2 == 0 {
                    args.extend(["--csv".into(), g.pick(&outs).into()]);
                }
            }
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
            .args(&args)
            .current_dir(&dir)
            .env_remove("RUST_BACKTRACE")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = child.kill();
                panic!("hang: ecc-sim {}", args.join(" "));
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        let mut err = String::new();
        child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        let code = status.code();
        let cmd = format!(
            "ecc-sim {}\n{}",
            args.join(" "),
            String::from_utf8_lossy(&std::fs::read(dir.join("s.toml")).unwrap_or_default())
        );
        assert!(matches!(code, Some(0..=2)), "exit {code:?}: {cmd}\n{err}");
        assert!(
            !err.contains("panicked") && !err.contains("RUST_BACKTRACE"),
            "{cmd}\n{err}"
        );
        if code == Some(2) {
            let lines: Vec<&str> = err.lines().collect();
            // clap's usage errors print their own multi-line help; ours are one line.
            assert!(lines[0].starts_with("error: "), "{cmd}\n{err}");
            let clap = err.contains("Usage:") || err.contains("For more information");
            assert!(clap || lines.len() == 1, "{cmd}\n{err}");
        }
        let litter: Vec<String> = files_in(&dir)
            .into_iter()
            .filter(|f| f.starts_with('.'))
            .collect();
        assert!(litter.is_empty(), "temporary files left: {litter:?}: {cmd}");
        if let Some(d) = &dev {
            assert!(is_char_device(d), "the device was replaced: {cmd}");
        }
        by_code[code.unwrap_or(0) as usize] += 1;
        runs += 1;
    }
    println!(
        "{runs} random runs in {:.1} s: exit 0 x{}, 1 x{}, 2 x{}",
        budget.elapsed().as_secs_f64(),
        by_code[0],
        by_code[1],
        by_code[2]
    );
    // The generator reaches both the work and the refusals.
    assert!(by_code[0] >= 3 && by_code[2] >= 3, "{by_code:?}");
}

/// The kneed log of a fig12 scenario run for `duration`: streamed while running through the one run
/// driver, replayed from the finished run, and written by `write_mcap`: the same bytes, for a
/// walking run and for runs that leave Fig. 11's sequence.
#[test]
fn streaming_a_kneed_run_writes_the_bytes_of_the_finished_run() {
    use ecc_core::model::kneed::KneedState;
    use ecc_sim::kneed::{self, KneedLog};
    let dir = temp_dir("kneed-stream");
    let walking = kneed::fig12().x0;
    // Knee bent and already extending: it strikes in phase I (out of sequence) within 0.2 s.
    let strikes_early = KneedState::new([-0.25, 0.25, 0.30], [1.0, 0.5, -2.5]);
    for (what, x0, duration) in [("walking", walking, 3.0), ("out of sequence", strikes_early, 2.0)] {
        let mut sc = kneed::fig12();
        sc.x0 = x0;
        sc.sim.duration = duration;
        let r = sc.simulate().unwrap();
        let opts = LogOptions::default();
        let new_log = || {
            let log =
                McapLogger::with_options(Cursor::new(Vec::new()), &kneed::log_meta(&sc), None, opts).unwrap();
            KneedLog::new(log, &sc, opts).unwrap()
        };
        let mut whole = new_log();
        whole.replay(&r).unwrap();
        let whole = whole.finish().unwrap().into_inner();

        let mut log = new_log();
        let end = kneed::run_observed(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut log).unwrap();
        assert!(log.take_error().is_none());
        assert_eq!(end, r.run_end(), "{what}");
        log.end(&end).unwrap();
        let streamed = log.finish().unwrap().into_inner();
        assert!(whole.len() > 5_000, "{what}: a real log ({} bytes)", whole.len());
        assert!(
            streamed == whole,
            "{what}: streamed {} bytes, whole {} bytes",
            streamed.len(),
            whole.len()
        );
        let path = dir.join("k.mcap");
        kneed::write_mcap(&path, &sc, &r).unwrap();
        assert!(std::fs::read(&path).unwrap() == whole, "{what}: write_mcap");
        if what != "walking" {
            assert!(!r.outcome.is_walking() && r.t_final < duration, "{}", r.outcome);
        }
    }
}

/// Per-topic message counts and the outcome's JSON by the official Python reader.
fn python_topic_counts(path: &Path) -> (std::collections::BTreeMap<String, usize>, serde_json::Value) {
    let script = r#"
import sys, json, collections
from mcap.reader import make_reader
counts = collections.Counter()
last = None
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
        counts[channel.topic] += 1
        if channel.topic == "/kneed/outcome":
            last = json.loads(message.data)
print(json.dumps({"counts": counts, "outcome": last}))
"#;
    let o = Command::new("python3")
        .args(["-c", script])
        .arg(path)
        .output()
        .expect("python3 with `pip install mcap`");
    assert!(
        o.status.success(),
        "mcap reader: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("reader output");
    let counts = v["counts"]
        .as_object()
        .expect("counts")
        .iter()
        .map(|(k, n)| (k.clone(), n.as_u64().unwrap() as usize))
        .collect();
    (counts, v["outcome"].clone())
}

/// `ecc-sim run fig12` streams its outputs: the log is byte for byte `write_mcap` of the same run
/// in memory (and reads back with the official reader), the CSV is `write_csv`'s, and stdout is the
/// run report of the finished run.
#[test]
fn the_kneed_cli_run_streams_the_log_csv_and_report_of_the_finished_run() {
    use ecc_sim::kneed;
    let dir = temp_dir("kneed-cli");
    let o = ecc_sim(
        &dir,
        &[
            "run",
            "fig12",
            "--duration",
            "3",
            "--out",
            "s.mcap",
            "--csv",
            "s.csv",
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let mut sc = kneed::fig12();
    sc.sim.duration = 3.0;
    let r = sc.simulate().unwrap();
    assert!(r.outcome.is_walking() && r.steps.len() >= 3, "{}", r.outcome);
    kneed::write_mcap(&dir.join("w.mcap"), &sc, &r).unwrap();
    let streamed = std::fs::read(dir.join("s.mcap")).unwrap();
    assert!(
        streamed == std::fs::read(dir.join("w.mcap")).unwrap(),
        "log bytes differ"
    );
    let mut csv = Vec::new();
    kneed::write_csv(&mut csv, &r.series).unwrap();
    assert!(std::fs::read(dir.join("s.csv")).unwrap() == csv, "CSV differs");
    let mut report = Vec::new();
    kneed::write_run_report(&mut report, &sc, &r).unwrap();
    let report = String::from_utf8(report).unwrap() + "wrote log s.mcap\nwrote s.csv\n";
    assert_eq!(String::from_utf8_lossy(&o.stdout), report);

    let (counts, outcome) = python_topic_counts(&dir.join("s.mcap"));
    let n = r.series.len();
    for topic in [
        "/kneed/joint_state",
        "/kneed/torque",
        "/kneed/energy",
        "/kneed/contact",
    ] {
        assert_eq!(counts[topic], n, "{topic}");
    }
    assert_eq!(counts["/kneed/events"], r.events.len());
    assert_eq!(counts["/kneed/steps"], r.steps.len());
    assert_eq!(counts["/kneed/outcome"], 1);
    assert_eq!(
        counts[kneed::WALKER_TOPIC],
        n.div_ceil(10) + usize::from((n - 1) % 10 != 0)
    );
    assert_eq!(outcome["kind"], "walking");
    assert_eq!(outcome["steps"], r.steps.len());
    assert_eq!(outcome["rk4_steps"], r.rk4_steps);
}

/// Waits (with a generous limit, so that a broken build fails instead of hanging) until `ready`.
fn wait_until(what: &str, mut ready: impl FnMut() -> bool) {
    let limit = Instant::now() + Duration::from_secs(120);
    while !ready() {
        assert!(Instant::now() < limit, "never ready: {what}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// SIGINT and SIGTERM during a long streamed kneed run: exit 130 / 143, one line naming the
/// signal and what was kept, no temporary file left, the file that was at `--out` untouched.
#[test]
fn signals_stop_a_kneed_run_and_leave_nothing_behind() {
    for (sig, code, words) in [("INT", 130, "Ctrl-C (SIGINT)"), ("TERM", 143, "SIGTERM")] {
        let dir = temp_dir("kneed-signal");
        std::fs::write(dir.join("p"), b"previous log").unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
            .args([
                "run",
                "fig12",
                "--duration",
                "1e5",
                "--out",
                "p",
                "--csv",
                "new.csv",
                "-q",
            ])
            .current_dir(&dir)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Ready: both temporary files exist and the log's has data (the run is streaming).
        wait_until("the run writes its temporary files", || {
            let tmp: Vec<_> = std::fs::read_dir(&dir)
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
                .collect();
            tmp.len() == 2 && tmp.iter().all(|e| e.metadata().is_ok_and(|m| m.len() > 0))
        });
        let t0 = Instant::now();
        let k = Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(k.success());
        let out = child.wait_with_output().unwrap();
        println!(
            "fig12 SIG{sig}: answered in {:.1} ms",
            t0.elapsed().as_secs_f64() * 1e3
        );
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{err}");
        let lines: Vec<&str> = err.lines().collect();
        assert_eq!(lines.len(), 1, "{err}");
        assert!(
            lines[0].starts_with(&format!("ecc-sim: interrupted by {words}: stopped at t = ")),
            "{err}"
        );
        assert!(
            lines[0].contains("`p` left as it was") && lines[0].contains("`new.csv` not created"),
            "{err}"
        );
        assert_eq!(files_in(&dir), vec!["p"], "no temporary file");
        assert_eq!(std::fs::read(dir.join("p")).unwrap(), b"previous log");
    }
}

/// A FIFO at `--out` of an interrupted kneed run gets a properly ended log: its reader parses it
/// with the official reader, and the outcome says `interrupted` by which signal.
#[test]
fn an_interrupted_kneed_run_ends_its_log_on_a_fifo() {
    use std::sync::atomic::AtomicUsize;
    use std::sync::Arc;
    let dir = temp_dir("kneed-fifo");
    let fifo = dir.join("pipe");
    mkfifo(&fifo);
    let got = Arc::new(AtomicUsize::new(0));
    let reader = {
        let (fifo, got) = (fifo.clone(), Arc::clone(&got));
        std::thread::spawn(move || {
            let mut f = std::fs::File::open(&fifo).unwrap();
            let (mut bytes, mut buf) = (Vec::new(), [0u8; 65536]);
            loop {
                let n = f.read(&mut buf).unwrap();
                if n == 0 {
                    break bytes;
                }
                bytes.extend_from_slice(&buf[..n]);
                got.store(bytes.len(), Ordering::Relaxed);
            }
        })
    };
    let child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
        .args(["run", "fig12", "--duration", "1e5", "--out", "pipe", "-q"])
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Ready: the header and at least one whole chunk have come through.
    wait_until("a chunk through the FIFO", || {
        got.load(Ordering::Relaxed) > 100_000
    });
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let out = child.wait_with_output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        err.contains("log `pipe` received the run up to the stop"),
        "{err}"
    );
    let bytes = reader.join().unwrap();
    let copy = dir.join("copy.mcap");
    std::fs::write(&copy, &bytes).unwrap();
    let (counts, outcome) = python_topic_counts(&copy);
    assert!(counts["/kneed/joint_state"] > 1000, "{counts:?}");
    assert_eq!(counts["/kneed/outcome"], 1);
    assert_eq!(outcome["kind"], "interrupted");
    assert_eq!(outcome["reason"], "sigint");
    assert_eq!(outcome["walking"], false);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::metadata(&fifo).unwrap().file_type().is_fifo());
}

/// SIGINT during `fixed-point fig12` with a warm-up of hours: exit 130 and one line.
#[test]
fn sigint_stops_the_kneed_fixed_point_warm_up() {
    let dir = temp_dir("kneed-fp");
    let started = Instant::now();
    let child = Command::new(env!("CARGO_BIN_EXE_ecc-sim"))
        .args(["fixed-point", "fig12", "--warmup", "200000", "-q"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Ready: the process has been working for a while (the warm-up alone takes hours).
    wait_until("300 ms of work", || {
        started.elapsed() > Duration::from_millis(300)
    });
    let k = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(k.success());
    let out = child.wait_with_output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert_eq!(
        err.trim_end(),
        "ecc-sim: interrupted by Ctrl-C (SIGINT): stopped during the warm-up walk; nothing was written"
    );
    // As for a compass scenario: the report's head (scenario, controller, section), and nothing of
    // a result.
    let head: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(head.len(), 3, "{head:?}");
    assert!(head[0].starts_with("scenario:   fig12") && head[1].starts_with("controller: kneed ECC"));
    assert!(
        head[2].starts_with("section:    x = [theta2+ - theta1+"),
        "{head:?}"
    );
    assert!(files_in(&dir).is_empty());
}
