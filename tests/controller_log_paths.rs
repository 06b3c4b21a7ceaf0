//! `ecc-controller --log` follows the output-path rule of `ecc_sim::output`: a directory is
//! refused before any device opens (exit 2, nothing enabled), a character device or FIFO is
//! written through and never replaced, and SIGINT/SIGTERM end the walk with a complete log and no
//! temporary file.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

fn controller() -> Command {
    Command::new(env!("CARGO_BIN_EXE_ecc-controller"))
}

fn scratch(tag: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("ctl-log-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn names(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn is_char_device(p: &Path) -> bool {
    use std::os::unix::fs::FileTypeExt;
    std::fs::symlink_metadata(p).is_ok_and(|m| m.file_type().is_char_device())
}

/// Messages in an MCAP file, by the official Python reader (which checks the CRCs).
fn message_count(p: &Path) -> u64 {
    let o = Command::new("python3")
        .args([
            "-c",
            "import sys\nfrom mcap.reader import make_reader\nprint(sum(1 for _ in make_reader(open(sys.argv[1], 'rb')).iter_messages()))",
        ])
        .arg(p)
        .output()
        .expect("python3 with `pip install mcap`");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

#[test]
fn a_directory_as_the_log_is_refused_before_anything_opens() {
    let dir = scratch("dir");
    std::fs::create_dir(dir.join("logs")).unwrap();
    let out = controller()
        .args(["--duration", "30", "--log"])
        .arg(dir.join("logs"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("logs") && err.contains("directory"), "{err}");
    assert!(err.contains("no motor was enabled"), "{err}");
    assert_eq!(names(&dir.join("logs")), Vec::<String>::new());
}

#[test]
fn a_character_device_as_the_log_is_written_through() {
    let dir = scratch("dev");
    let dev = dir.join("null");
    let made = Command::new("mknod").arg(&dev).args(["c", "1", "3"]).output();
    if !made.is_ok_and(|o| o.status.success()) {
        println!("skipped: mknod needs root");
        return;
    }
    let out = controller()
        .args(["--duration", "1", "--log"])
        .arg(&dev)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!text.contains("FAILED"), "{text}");
    assert!(is_char_device(&dev), "the device was replaced");
    assert_eq!(names(&dir), vec!["null"]);
}

#[test]
fn a_fifo_as_the_log_gets_a_complete_log() {
    let dir = scratch("fifo");
    let fifo = dir.join("pipe");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let out = controller()
        .args(["--duration", "1", "--log"])
        .arg(&fifo)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = reader.join().unwrap();
    let copy = dir.join("copy.mcap");
    std::fs::write(&copy, bytes).unwrap();
    assert!(message_count(&copy) > 500);
}

/// SIGINT and SIGTERM stop the walk normally: exit 0, the log complete at its path, no
/// temporary file beside it, and the summary names the signal.
#[test]
fn signals_end_the_walk_with_a_complete_log_and_no_litter() {
    for sig in ["INT", "TERM"] {
        let dir = scratch(&format!("sig{sig}"));
        let log = dir.join("walk.mcap");
        let child = controller()
            .args(["--duration", "60", "--log"])
            .arg(&log)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(2000));
        assert!(Command::new("kill")
            .arg(format!("-{sig}"))
            .arg(child.id().to_string())
            .status()
            .unwrap()
            .success());
        let out = child.wait_with_output().unwrap();
        assert_eq!(
            out.status.code(),
            Some(0),
            "SIG{sig}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(names(&dir), vec!["walk.mcap"], "SIG{sig}: no temporary file");
        // The summary names the signal that stopped the walk (SIGTERM is not "Ctrl-C").
        let summary = String::from_utf8_lossy(&out.stdout);
        let said = if sig == "INT" {
            "stopped by Ctrl-C (SIGINT)"
        } else {
            "stopped by SIGTERM"
        };
        assert!(summary.contains(said), "SIG{sig}: {summary}");
        assert!(message_count(&log) > 500, "SIG{sig}");
    }
}
