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

#[test]
fn a_short_run_prints_a_json_summary() {
    let (code, out, err) = run(&["--duration", "2", "--no-log", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["stop"], "duration reached");
    assert!(v["ticks"].as_u64().unwrap() > 1000, "{v}");
    assert!(v["steps"].as_u64().unwrap() >= 2, "{v}");
    assert!(v["compute"]["p50_us"].as_f64().unwrap() > 0.0);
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
