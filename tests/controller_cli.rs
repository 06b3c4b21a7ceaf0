//! `ecc-controller`, the binary `cargo run --release` starts: exit codes and messages on bad
//! input (no motor is ever enabled then), and a short run against the virtual robot.

use std::process::Command;

fn controller() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ecc-controller"))
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = controller().args(args).output().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_missing_serial_port_is_a_clear_error_and_nothing_is_enabled() {
    let (code, _, err) = run(&["--port", "/dev/ttyACM9", "--no-log"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("/dev/ttyACM9"), "{err}");
    assert!(err.contains("no motor was enabled"), "{err}");
}

/// DYNAMIXEL: a baud rate no servo can be set to, a zero torque constant, a duplicate id and a
/// missing port are each named, with exit status 2 and nothing enabled.
#[test]
fn bad_dynamixel_configuration_names_the_problem() {
    let (code, _, err) = run(&[
        "--bus",
        "dynamixel",
        "--port",
        "/dev/ttyUSB9",
        "--baud",
        "400000",
        "--no-log",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("baud rate 400000 is not one a servo can be set to"),
        "{err}"
    );
    assert!(err.contains("no motor was enabled"), "{err}");
    let (code, _, err) = run(&["--bus", "dynamixel", "--port", "/dev/ttyUSB9", "--no-log"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("/dev/ttyUSB9") && err.contains("no motor was enabled"),
        "{err}"
    );

    let dir = std::env::temp_dir().join(format!("ecc-controller-cli-dxl-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let motors = |hip: &str| {
        format!(
            "[bus]\nkind = \"dynamixel\"\nport = \"/dev/ttyUSB9\"\n[[motors]]\njoint = \"hip\"\n{hip}\n\
             [[motors]]\njoint = \"ankle_a\"\nid = 2\n[[motors]]\njoint = \"ankle_b\"\nid = 3\n"
        )
    };
    for (text, needle) in [
        (
            motors("id = 1\ntorque_constant = 0.0"),
            "motors.hip.torque_constant",
        ),
        (motors("id = 2"), "id 2 is used by another motor"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, &text).unwrap();
        let (code, _, err) = run(&["--config", p.to_str().unwrap(), "--no-log"]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(
            err.contains(needle) && err.contains("no motor was enabled"),
            "{text}: {err}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn socketcan_without_the_feature_says_how_to_get_it() {
    let (code, _, err) = run(&["--can", "can0", "--no-log"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("socketcan"), "{err}");
}

#[test]
fn bad_configuration_files_name_the_problem() {
    let dir = std::env::temp_dir().join(format!("ecc-controller-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (text, needle) in [
        ("speed = 3", "speed"),
        ("[walker]\nlambda = -\n", "lambda"),
        (
            "[[motors]]\njoint = \"hip\"\nid = 1\n",
            "no motor configured for joint \"ankle_a\"",
        ),
        (
            "[[motors]]\njoint = \"hip\"\nid = 1\nt_max = 0.5\n[[motors]]\njoint = \"ankle_a\"\nid = 2\n\
             [[motors]]\njoint = \"ankle_b\"\nid = 3\n",
            "cannot hold the commanded torque",
        ),
        ("[virtual_robot]\nmismatch = 0.9\n", "mismatch"),
    ] {
        let p = dir.join("bad.toml");
        std::fs::write(&p, text).unwrap();
        let (code, _, err) = run(&["--config", p.to_str().unwrap(), "--no-log"]);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(needle), "{text}: {err}");
    }
    let (code, _, err) = run(&["--config", "/nonexistent.toml"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent.toml"), "{err}");
    let (code, _, err) = run(&["--log", "/nonexistent-dir/x.mcap", "--duration", "1"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent-dir/x.mcap"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs `--config` with `text` (written to a fresh file) and returns the exit status and stderr.
fn run_config(name: &str, text: &str) -> (i32, String) {
    let dir = std::env::temp_dir().join(format!("ecc-controller-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("robot.toml");
    std::fs::write(&p, text).unwrap();
    let (code, _, err) = run(&["--config", p.to_str().unwrap(), "--no-log"]);
    std::fs::remove_dir_all(&dir).ok();
    (code, err)
}

/// Arrays of the wrong length are refused whatever the extra items are, naming the key (shown
/// on its line) before anything starts.
#[test]
fn arrays_of_the_wrong_length_are_errors_naming_the_field() {
    for (text, line) in [
        ("[walker.safety]\ntorque_max = [4.0, 2.0, 2.0, \"junk\"]\n", 2),
        (
            "duration = 5\n[walker.safety]\ntorque_max = [4.0, 2.0, 2.0, 5.0]\n",
            3,
        ),
        ("[walker.safety]\njoint_max = [1.2, 0.9]\n", 2),
        ("[walker]\ntheta0 = [-0.2, 0.2, \"x\", {a = 1}]\n", 2),
        (
            "[virtual_robot.initial]\ntheta = [-0.2, 0.2, \"x\", {a = 1}]\n",
            2,
        ),
        ("\n[virtual_robot.motors]\nids = [1, 2, 3, 4]\n", 3),
    ] {
        let (code, err) = run_config("array", text);
        assert_eq!(code, 2, "{text}: {err}");
        let key = text.lines().find(|l| l.contains(" = [")).unwrap();
        assert!(err.contains(key), "the key's line is shown: {text}: {err}");
        assert!(err.contains(&format!("line {line}")), "{text}: {err}");
        assert!(
            err.contains("invalid length") || err.contains("invalid type"),
            "{text}: {err}"
        );
        assert!(err.contains("no motor was enabled"), "{text}: {err}");
    }
}

/// Torque limits are named as the configuration names them, `torque_max[i]`, never by the
/// controller's internal u1_max/u2_max (the hip, `torque_max[0]`, used to be "u2_max").
#[test]
fn torque_limit_errors_name_torque_max_i() {
    for (limits, i) in [
        ("[0.0, 2.0, 2.0]", 0),
        ("[4.0, -1.0, 2.0]", 1),
        ("[4.0, 2.0, 0.0]", 2),
    ] {
        let text = format!("[walker.safety]\ntorque_max = {limits}\n");
        let (code, err) = run_config("torque", &text);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(&format!("torque_max[{i}]")), "{text}: {err}");
        assert!(
            !err.contains("u1_max") && !err.contains("u2_max"),
            "{text}: {err}"
        );
        assert!(err.contains("no motor was enabled"), "{text}: {err}");
    }
}

/// A bad key in `[virtual_robot]` is reported at its own line of the file (the table used to be
/// printed back to text and parsed again, so every error said line 1).
#[test]
fn virtual_robot_key_errors_report_the_keys_line() {
    for (text, line, needle) in [
        (
            "duration = 5\n\n[walker]\nlambda = 0.075\n\n[virtual_robot]\nslope = 0.0\nidz = 3\n",
            8,
            "idz",
        ),
        (
            "[virtual_robot]\nmismatch = 0.1\n[virtual_robot.motors]\nreply_latency_us = \"fast\"\n",
            4,
            "reply_latency_us",
        ),
        ("[virtual_robot]\n\n\nbus = \"canbus\"\n", 4, "canbus"),
    ] {
        let (code, err) = run_config("vr-line", text);
        assert_eq!(code, 2, "{text}: {err}");
        assert!(err.contains(&format!("line {line}")), "{text}: {err}");
        assert!(err.contains(needle), "{text}: {err}");
        assert!(err.contains("no motor was enabled"), "{text}: {err}");
    }
    // A value out of range is still named by its dotted key, before the robot starts.
    let (code, err) = run_config("vr-range", "[virtual_robot]\noutput_queue = 0\n");
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("output_queue") && err.contains("no motor was enabled"),
        "{err}"
    );
}

#[test]
fn a_short_run_prints_a_json_summary() {
    let (code, out, err) = run(&["--duration", "2", "--no-log", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["stop"], "duration reached");
    assert!(v["ticks"].as_u64().unwrap() > 1000, "{v}");
    assert!(v["steps"].as_u64().unwrap() >= 2, "{v}");
    assert!(v["compute"]["p50_us"].as_f64().unwrap() > 0.0);
    // stderr is a pipe here: no status line.
    assert!(!err.contains("\x1b[2K") && !err.contains("wake p99"), "{err:?}");
}

/// Runs the controller with stderr on a real pseudo-terminal (stdout a pipe): what it drew there
/// and what it printed.
fn run_on_a_terminal(args: &[&str]) -> (i32, String, String) {
    run_on_a_terminal_held(args, None)
}

/// As [`run_on_a_terminal`], the terminal's output suspended (as Ctrl-S does) for the first
/// `held` of the run.
fn run_on_a_terminal_held(args: &[&str], held: Option<std::time::Duration>) -> (i32, String, String) {
    use std::io::Read as _;
    use std::os::fd::AsRawFd as _;
    let pty = ecc_hw::pty::Pty::open().unwrap();
    let slave = std::fs::OpenOptions::new().write(true).open(pty.path()).unwrap();
    let flow = slave.try_clone().unwrap();
    let resume = held.map(|d| {
        // SAFETY: tcflow on an open terminal descriptor we own.
        assert_eq!(unsafe { libc::tcflow(flow.as_raw_fd(), libc::TCOOFF) }, 0);
        std::thread::spawn(move || {
            std::thread::sleep(d);
            // SAFETY: as above.
            assert_eq!(unsafe { libc::tcflow(flow.as_raw_fd(), libc::TCOON) }, 0);
        })
    });
    let mut master = pty.try_clone_master().unwrap();
    // The terminal's reader: until every slave handle is closed (the master then reads EIO).
    let reader = std::thread::spawn(move || {
        let (mut all, mut chunk) = (Vec::new(), [0u8; 4096]);
        while let Ok(n @ 1..) = master.read(&mut chunk) {
            all.extend_from_slice(&chunk[..n]);
        }
        all
    });
    let mut cmd = controller();
    cmd.args(args).stderr(slave);
    let out = cmd.output().unwrap();
    drop(cmd);
    if let Some(r) = resume {
        r.join().unwrap();
    }
    drop(pty);
    let drawn = reader.join().unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&drawn).into_owned(),
    )
}

/// Issue 17, item 1: on a terminal the run redraws one status line on stderr a few times a
/// second — time, steps, speed, energy, ZMP margin, wake-up p99, faults — and erases it before
/// the summary; `--no-status` draws none.
#[test]
fn a_terminal_gets_a_live_status_line() {
    let (code, out, drawn) = run_on_a_terminal(&["--duration", "2", "--no-log"]);
    assert_eq!(code, 0, "{drawn}");
    assert!(out.contains("stopped       duration reached"), "{out}");
    let lines: Vec<&str> = drawn.split("\r\x1b[2K").filter(|l| l.starts_with("t ")).collect();
    // Every 250 ms of a 2 s walk; a starved status thread may draw fewer, never none.
    assert!(lines.len() >= 2, "{drawn:?}");
    let field = |l: &str, pre: &str, post: &str| -> f64 {
        let rest = &l[l.find(pre).unwrap_or_else(|| panic!("{pre} in {l:?}")) + pre.len()..];
        rest[..rest.find(post).unwrap()].trim().parse().unwrap()
    };
    let (mut t_prev, mut faults_prev) = (-1.0, 0.0);
    for l in &lines {
        for part in [
            " steps | ",
            " m/s | E ",
            " J | ZMP margin ",
            " mm | wake p99 ",
            " µs | fault ticks ",
        ] {
            assert!(l.contains(part), "{part:?} in {l:?}");
        }
        let t = field(l, "t ", "/2 s");
        assert!(t > t_prev && t <= 2.0, "{l:?}");
        t_prev = t;
        // Ticks with any fault so far (a stale joint counts: the virtual robot's bus misses
        // replies now and then, as a real one does).
        let faults: f64 = l[l.rfind("fault ticks ").unwrap() + 12..].trim().parse().unwrap();
        assert!(faults >= faults_prev, "{l:?}");
        faults_prev = faults;
        assert!(field(l, "| E ", " J").is_finite(), "{l:?}");
        assert!(field(l, "wake p99 ", " µs") >= 0.0, "{l:?}");
    }
    // The last line has the walk under way, and the line is erased at the end.
    assert!(field(lines[lines.len() - 1], " | ", " steps") >= 1.0, "{lines:?}");
    assert!(drawn.ends_with("\r\x1b[2K"), "{drawn:?}");

    let (code, _, drawn) = run_on_a_terminal(&["--duration", "1", "--no-log", "--no-status"]);
    assert_eq!(code, 0, "{drawn}");
    assert!(!drawn.contains("wake p99"), "{drawn:?}");
}

/// A terminal whose output is held (Ctrl-S) for longer than the walk blocks the status thread's
/// writes; the loop does not wait for it: the walk runs its duration, the records the status
/// thread could not take are counted and reported once the terminal takes output again.
#[test]
fn a_held_terminal_costs_redraws_not_ticks() {
    let (code, out, drawn) = run_on_a_terminal_held(
        &["--duration", "2", "--no-log", "--json"],
        Some(std::time::Duration::from_secs(4)),
    );
    assert_eq!(code, 0, "{drawn}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["stop"], "duration reached", "{v}");
    // Every deadline of the 2 s was a tick (or a counted skip).
    let (ticks, skipped) = (v["ticks"].as_u64().unwrap(), v["skipped"].as_u64().unwrap());
    assert!(ticks + skipped >= 1999, "{v}");
    let missed = drawn
        .split("the status line missed ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap_or_else(|| panic!("no missed-records note in {drawn:?}"));
    // The status thread took what the terminal's buffer let it draw before the hold bit, plus its
    // channel's 256 records (about 500 in all here, 420 on a host that skipped a third of the
    // deadlines); every other record of the walk was dropped and counted, however many ticks
    // the host allowed. A loop that waited for the terminal would miss none.
    println!("held terminal: {missed} of {ticks} records missed by the status line");
    assert!(
        missed * 2 >= ticks && ticks.saturating_sub(missed) <= 800,
        "{missed} of {ticks}: {drawn:?}"
    );
}

/// Issue 13, item 1: real-time is asked for by default and a refusal is not an error. The
/// program runs here without CAP_SYS_NICE and CAP_IPC_LOCK (util-linux `setpriv` drops them
/// from the bounding set) and with RLIMIT_RTPRIO and RLIMIT_MEMLOCK at 0 (`prlimit`): the kernel
/// refuses SCHED_FIFO and mlockall for real. The walk still runs; the refusal is one warning at
/// the start that says how to grant it, and the summary says so too. Without the two tools the
/// test is skipped, saying why.
#[test]
fn refused_real_time_is_one_warning_and_the_walk_goes_on() {
    let have = |tool: &str| {
        Command::new(tool)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !(have("setpriv") && have("prlimit")) {
        eprintln!("SKIPPED refused_real_time_is_one_warning_and_the_walk_goes_on: needs util-linux setpriv and prlimit");
        return;
    }
    let out = Command::new("prlimit")
        .args(["--rtprio=0:0", "--memlock=0:0", "--"])
        .args([
            "setpriv",
            "--inh-caps=-all",
            "--bounding-set=-sys_nice,-ipc_lock",
            "--",
        ])
        .arg(env!("CARGO_BIN_EXE_ecc-controller"))
        .args(["--duration", "2", "--no-log"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("stopped       duration reached"), "{stdout}");
    // One warning per refused request, before the walk; each once.
    assert_eq!(
        stderr.matches("SCHED_FIFO priority 80 not granted").count(),
        1,
        "{stderr}"
    );
    assert_eq!(stderr.matches("mlockall refused").count(), 1, "{stderr}");
    assert!(stderr.contains("setcap cap_sys_nice"), "{stderr}");
    assert!(stderr.contains("/etc/security/limits.d"), "{stderr}");
    // The virtual robot's threads were refused too, and said so.
    assert!(
        stderr.contains("virtual robot: SCHED_FIFO priority 90"),
        "{stderr}"
    );
    assert!(
        stdout.contains("realtime      SCHED_FIFO refused, mlockall refused"),
        "{stdout}"
    );
    assert!(stdout.contains("rtprio 99"), "{stdout}");

    // --no-rt asks for nothing, so nothing is refused.
    let out = Command::new("prlimit")
        .args(["--rtprio=0:0", "--memlock=0:0", "--"])
        .args([
            "setpriv",
            "--inh-caps=-all",
            "--bounding-set=-sys_nice,-ipc_lock",
            "--",
        ])
        .arg(env!("CARGO_BIN_EXE_ecc-controller"))
        .args(["--duration", "1", "--no-log", "--no-rt"])
        .output()
        .unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert_eq!(out.status.code(), Some(0), "{stdout}\n{stderr}");
    assert!(
        !stderr.contains("not granted") && !stderr.contains("refused"),
        "{stderr}"
    );
    assert!(stdout.contains("realtime      off (--no-rt)"), "{stdout}");
}
