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
}
