//! MCAP logging: files written by `ecc_sim::log` are read back with the official Python `mcap`
//! reader (CRCs validated), and the temporary-file handling never leaves a stray file.
//!
//! Needs `python3` with `pip install mcap`; without it the Python-backed tests fail and say so.

use ecc_core::control::EccZmp;
use ecc_core::model::compass::CompassModel;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use ecc_sim::log::{write_result, LogError, LogMeta, LogOptions, McapLogger, SampleRecord, Topic};
use ecc_sim::{simulate, EventKind, SimConfig, SimResult};
use serde_json::{json, Value};
use std::io::{Cursor, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};

fn model() -> CompassModel {
    CompassModel::new(CompassParams::table1()).unwrap()
}

fn walk_3s(model: &CompassModel) -> SimResult {
    let cfg = SimConfig {
        duration: 3.0,
        ..Default::default()
    };
    let x0 = CompassState::new([-0.14, 0.14], [0.68, 0.62]);
    let r = simulate(model, &cfg, EccZmp::fig5(), &x0).unwrap();
    assert!(r.outcome.is_walking(), "fig5 should walk: {}", r.outcome);
    r
}

fn meta() -> LogMeta {
    LogMeta::new(
        "fig5",
        "ecc_zmp: lambda = 0.07 J/s, u+ = 0.15, u- = -0.05 N m, psi = 0.05 rad",
    )
    .with_param("duration", 3.0)
    .with_param("h", 1e-3)
}

/// A fresh, empty directory under the system temp dir, removed when dropped (also when the
/// test fails).
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        static N: AtomicU32 = AtomicU32::new(0);
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let d = std::env::temp_dir().join(format!(
            "ecc-mcap-{tag}-{}-{nanos}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn dir_entries(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Reads an MCAP file with the official Python reader and reports what it found as JSON.
/// The script fails (non-zero) on a CRC error, a message that is not strict JSON (`NaN`), or a
/// message that does not conform to its channel's JSON Schema.
const READER: &str = r#"
import json, sys
try:
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
except ImportError as e:
    print("IMPORT_ERROR", e)
    sys.exit(3)

def reject(name):
    raise ValueError("non-standard JSON constant " + name)

def conform(v, s, path, errors):
    if len(errors) > 20:
        return
    if "oneOf" in s:
        if v not in [a["const"] for a in s["oneOf"]]:
            errors.append(f"{path}: {v!r} not in oneOf")
        return
    t = s.get("type")
    if v is None:  # non-finite numbers and undefined values are null
        return
    if t == "object":
        if not isinstance(v, dict):
            errors.append(f"{path}: not an object"); return
        props = s["properties"]
        for k in s.get("required", []):
            if k not in v:
                errors.append(f"{path}: missing {k}")
        for k, x in v.items():
            if k not in props:
                errors.append(f"{path}: unexpected field {k}")
            else:
                conform(x, props[k], path + "." + k, errors)
    elif t == "array":
        if not isinstance(v, list):
            errors.append(f"{path}: not an array"); return
        if "minItems" in s and len(v) < s["minItems"] or "maxItems" in s and len(v) > s["maxItems"]:
            errors.append(f"{path}: length {len(v)}")
        for i, x in enumerate(v):
            conform(x, s["items"], f"{path}[{i}]", errors)
    elif t == "number":
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            errors.append(f"{path}: not a number")
    elif t == "integer":
        if isinstance(v, bool) or not isinstance(v, int):
            errors.append(f"{path}: not an integer")
    elif t == "string":
        if not isinstance(v, str):
            errors.append(f"{path}: not a string")
    elif t == "boolean":
        if not isinstance(v, bool):
            errors.append(f"{path}: not a boolean")
    else:
        errors.append(f"{path}: schema type {t!r}")

path = sys.argv[1]
out = {"counts": {}, "schemas": {}, "encodings": {}, "first": {}, "last": {}, "errors": []}
with open(path, "rb") as f:
    # Every record, validating chunk, data-section and summary CRCs.
    n_records = sum(1 for _ in StreamReader(f, validate_crcs=True).records)
with open(path, "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    header = reader.get_header()
    summary = reader.get_summary()
    schemas = {}
    prev_time = -1
    for schema, channel, message in reader.iter_messages():
        topic = channel.topic
        out["counts"][topic] = out["counts"].get(topic, 0) + 1
        out["schemas"][topic] = schema.name
        out["encodings"][topic] = [channel.message_encoding, schema.encoding]
        if schema.id not in schemas:
            schemas[schema.id] = json.loads(schema.data)
        msg = json.loads(message.data, parse_constant=reject)
        conform(msg, schemas[schema.id], topic, out["errors"])
        if message.log_time != message.publish_time:
            out["errors"].append(f"{topic}: log_time != publish_time")
        if message.log_time < prev_time:
            out["errors"].append(f"{topic}: log time went backwards")
        prev_time = message.log_time
        out["first"].setdefault(topic, {"log_time": message.log_time, "msg": msg})
        out["last"][topic] = {"log_time": message.log_time, "msg": msg}
    st = summary.statistics if summary is not None else None
    out["stats"] = None if st is None else {
        "message_count": st.message_count,
        "channel_count": st.channel_count,
        "schema_count": st.schema_count,
        "metadata_count": st.metadata_count,
        "chunk_count": st.chunk_count,
        "message_start_time": st.message_start_time,
        "message_end_time": st.message_end_time,
        "channel_message_counts": {
            summary.channels[c].topic: n for c, n in st.channel_message_counts.items()
        },
    }
    out["summary_channels"] = sorted(c.topic for c in summary.channels.values()) if summary else []
    out["metadata"] = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    out["library"] = header.library
    out["records"] = n_records
print(json.dumps(out))
"#;

/// Runs [`READER`] on `path`.
fn read_with_python(path: &Path) -> Value {
    let out = match Command::new("python3").arg("-c").arg(READER).arg(path).output() {
        Ok(o) => o,
        Err(e) => panic!("cannot run python3 ({e}); install Python 3 and `pip install mcap`"),
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) || stdout.contains("IMPORT_ERROR") {
        panic!(
            "the official Python MCAP reader is missing: run `pip install mcap` ({})",
            stdout.trim()
        );
    }
    assert!(
        out.status.success(),
        "the Python mcap reader rejected {}:\n{stderr}\n{stdout}",
        path.display()
    );
    let v: Value = serde_json::from_str(stdout.trim()).expect("reader output is JSON");
    let errors = v["errors"].as_array().unwrap();
    assert!(errors.is_empty(), "schema violations: {errors:#?}");
    v
}

fn count(v: &Value, topic: &str) -> u64 {
    v["counts"][topic].as_u64().unwrap_or(0)
}

#[test]
fn a_walking_run_reads_back_with_the_official_reader() {
    let model = model();
    let r = walk_3s(&model);
    let dir = Scratch::new("walk");
    let path = dir.join("fig5.mcap");
    write_result(&path, &meta(), &model, &r).unwrap();
    assert_eq!(dir_entries(&dir), vec!["fig5.mcap".to_owned()], "no stray files");
    let size = std::fs::metadata(&path).unwrap().len();
    eprintln!(
        "fig5, 3 s: {} samples, {} events, {} steps -> {size} bytes",
        r.series.len(),
        r.events.len(),
        r.steps.len()
    );

    let v = read_with_python(&path);
    let n = r.series.len() as u64;
    let opts = LogOptions::default();
    // Decimated every 10th sample, plus the last one.
    let every = opts.scene_every as usize;
    let scenes =
        (0..n).step_by(every).count() as u64 + u64::from((0..n).step_by(every).last() != Some(n - 1));

    // Topics and schemas.
    for t in Topic::ALL {
        assert_eq!(v["schemas"][t.name()], t.schema_name(), "{}", t.name());
        assert_eq!(v["encodings"][t.name()], json!(["json", "jsonschema"]));
    }
    let mut topics: Vec<&str> = Topic::ALL.iter().map(|t| t.name()).collect();
    topics.sort_unstable();
    assert_eq!(v["summary_channels"], json!(topics));

    // Counts.
    for t in ["/joint_state", "/torque", "/energy", "/contact"] {
        assert_eq!(count(&v, t), n, "{t}");
    }
    assert_eq!(count(&v, "/events"), r.events.len() as u64);
    assert!(r.events.iter().any(|e| e.kind == EventKind::HeelStrike));
    assert_eq!(count(&v, "/steps"), r.steps.len() as u64);
    assert!(!r.steps.is_empty());
    assert_eq!(count(&v, "/outcome"), 1);
    assert_eq!(count(&v, "/walker"), scenes);
    assert_eq!(count(&v, "/tf"), 2 * scenes);

    // Summary statistics agree with what was read.
    let st = &v["stats"];
    assert!(st.is_object(), "no statistics record");
    let total: u64 = v["counts"]
        .as_object()
        .unwrap()
        .values()
        .map(|c| c.as_u64().unwrap())
        .sum();
    assert_eq!(st["message_count"].as_u64(), Some(total));
    assert_eq!(st["channel_message_counts"], v["counts"]);
    assert_eq!(st["channel_count"].as_u64(), Some(Topic::ALL.len() as u64));
    assert_eq!(st["metadata_count"].as_u64(), Some(3));
    assert!(st["chunk_count"].as_u64().unwrap() >= 1);
    assert_eq!(st["message_start_time"].as_u64(), Some(0));
    assert_eq!(
        st["message_end_time"].as_u64(),
        Some((r.t_final * 1e9).round() as u64)
    );

    // Metadata.
    let md = &v["metadata"];
    assert_eq!(md["ecc.run"]["scenario"], "fig5");
    assert!(md["ecc.run"]["controller"]
        .as_str()
        .unwrap()
        .starts_with("ecc_zmp"));
    assert_eq!(md["ecc.params"]["duration"], "3");
    assert_eq!(md["ecc.model"]["m_h"], "3");
    assert_eq!(md["ecc.model"]["l"], "0.68");
    assert!(v["library"].as_str().unwrap().starts_with("ecc-sim"));

    // Content spot checks.
    let js = &v["first"]["/joint_state"]["msg"];
    assert_eq!(js["theta"], json!([-0.14, 0.14]));
    assert_eq!(js["step"], 0);
    let last = &v["last"]["/joint_state"];
    assert_eq!(last["msg"]["t"].as_f64(), Some(*r.series.t.last().unwrap()));
    let e = &v["first"]["/energy"]["msg"];
    assert!((e["E"].as_f64().unwrap() - r.series.energy[0]).abs() < 1e-12);
    let out = &v["last"]["/outcome"]["msg"];
    assert_eq!(out["kind"], "walking");
    assert_eq!(out["walking"], true);
    assert_eq!(out["steps"].as_u64(), Some(r.steps.len() as u64));
    assert!(out["x_final"].is_object());
    let ev = &v["first"]["/events"]["msg"];
    assert!(ev["pre"]["theta"].is_array() && ev["impulse"].is_array());

    // The stick figure: two legs meeting at the hip, hip at l from the stance foot.
    let scene = &v["first"]["/walker"]["msg"];
    let walker = &scene["entities"][0];
    assert_eq!(walker["id"], "walker");
    assert_eq!(walker["frame_id"], "world");
    assert_eq!(walker["timestamp"], json!({ "sec": 0, "nsec": 0 }));
    let lines = walker["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 2);
    let p = |l: &Value, i: usize| {
        let q = &l["points"][i];
        [
            q["x"].as_f64().unwrap(),
            q["y"].as_f64().unwrap(),
            q["z"].as_f64().unwrap(),
        ]
    };
    assert_eq!(p(&lines[0], 1), p(&lines[1], 1), "legs meet at the hip");
    let (foot, hip) = (p(&lines[0], 0), p(&lines[0], 1));
    let leg = ((hip[0] - foot[0]).powi(2) + (hip[2] - foot[2]).powi(2)).sqrt();
    assert!((leg - 0.68).abs() < 1e-12 && hip[1] == 0.0);
    assert!(walker["spheres"].as_array().unwrap().len() >= 3);
    assert_eq!(scene["entities"][1]["id"], "ground");
    let tf = &v["first"]["/tf"]["msg"];
    assert_eq!(tf["parent_frame_id"], "world");
    assert_eq!(tf["child_frame_id"], "stance_foot");
}

#[test]
fn non_finite_values_are_written_as_null() {
    let model = model();
    let mut r = walk_3s(&model);
    let n = r.series.len();
    r.series.energy[0] = f64::NAN;
    r.series.u[1] = [f64::INFINITY, f64::NEG_INFINITY];
    r.series.theta[n - 1] = [f64::NAN, f64::NAN];
    r.series.t[n / 2] = f64::NAN;
    r.series.stance_foot[n / 3] = [f64::NAN, 0.0];
    r.events[0].energy_change = f64::NAN;
    r.steps[0].zmp_range = [f64::INFINITY, f64::NEG_INFINITY];
    r.t_final = f64::NAN;
    let dir = Scratch::new("nan");
    let path = dir.join("nan.mcap");
    write_result(&path, &meta(), &model, &r).unwrap();
    let v = read_with_python(&path); // strict JSON: `NaN` would be rejected
    assert_eq!(count(&v, "/joint_state"), n as u64);
    assert_eq!(v["first"]["/energy"]["msg"]["E"], Value::Null);
    assert_eq!(v["last"]["/joint_state"]["msg"]["theta"], json!([null, null]));
    assert_eq!(v["last"]["/outcome"]["msg"]["t"], Value::Null);
}

#[test]
fn a_missing_directory_is_an_error_and_leaves_nothing() {
    let model = model();
    let r = walk_3s(&model);
    let base = Scratch::new("missing");
    let missing = base.join("does-not-exist");
    let path = missing.join("run.mcap");
    let err = write_result(&path, &meta(), &model, &r).unwrap_err();
    assert!(matches!(err, LogError::Io { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(msg.contains(&*path.to_string_lossy()), "names the path: {msg}");
    assert!(std::error::Error::source(&err).is_some());
    assert!(!missing.exists());
    assert!(dir_entries(&base).is_empty());
}

#[test]
fn a_failed_rename_removes_the_temporary_file() {
    let model = model();
    let r = walk_3s(&model);
    let dir = Scratch::new("rename");
    // The destination is a non-empty directory: everything succeeds except the rename.
    let target = dir.join("run.mcap");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    let err = write_result(&target, &meta(), &model, &r).unwrap_err();
    assert!(err.to_string().contains("rename"), "{err}");
    assert_eq!(dir_entries(&dir), vec!["run.mcap".to_owned()]);
    assert_eq!(dir_entries(&target), vec!["keep".to_owned()]);
}

#[test]
fn rewriting_replaces_the_file_and_leaves_no_stray_files() {
    let model = model();
    let r = walk_3s(&model);
    let dir = Scratch::new("replace");
    let path = dir.join("run.mcap");
    std::fs::write(&path, b"old contents").unwrap();
    write_result(&path, &meta(), &model, &r).unwrap();
    write_result(&path, &meta(), &model, &r).unwrap();
    assert_eq!(dir_entries(&dir), vec!["run.mcap".to_owned()]);
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
}

#[test]
fn invalid_inputs_are_errors_not_panics() {
    let model = model();
    let mut r = walk_3s(&model);
    let dir = Scratch::new("invalid");
    // A path without a file name.
    let err = write_result(&dir.join(".."), &meta(), &model, &r).unwrap_err();
    assert!(matches!(err, LogError::InvalidPath { .. }), "{err:?}");
    // Columns of different lengths.
    r.series.energy.pop();
    let err = write_result(&dir.join("bad.mcap"), &meta(), &model, &r).unwrap_err();
    assert!(matches!(err, LogError::InvalidInput(_)), "{err:?}");
    assert!(dir_entries(&dir).is_empty());
}

/// The hardware loop's use: plain samples, an extra channel, an in-memory writer.
#[test]
fn incremental_logging_with_plain_values_and_extra_channels() {
    let model = model();
    let opts = LogOptions {
        start_time_ns: 1_700_000_000_000_000_000,
        scene_every: 5,
        transforms: false,
        compress: false,
    };
    let meta = LogMeta::new("hardware", "ecc_zmp (VIM + PID)");
    let mut log = McapLogger::with_options(Cursor::new(Vec::new()), &meta, Some(&model), opts).unwrap();
    for i in 0..100u32 {
        let t = f64::from(i) * 1e-3;
        let s = SampleRecord {
            t,
            theta: [-0.14 + 0.68 * t, 0.14 + 0.62 * t],
            dtheta: [0.68, 0.62],
            u: [0.15, -0.01],
            status: if i == 50 { 2 } else { 0 },
            energy: 21.9,
            virtual_energy: 21.9,
            zmp: (i % 2 == 0).then_some(0.01),
            r_n: 37.0,
            r_t: 0.1,
            stance_foot: [0.0, 0.0],
            mode: 1,
            step: 0,
            feet: None,
        };
        log.log_sample(&s).unwrap();
        log.log_json(
            "/loop_timing",
            t,
            &json!({ "period_us": 1000.0 + f64::from(i % 3), "overruns": 0 }),
        )
        .unwrap();
    }
    log.log_json("/note", 0.1, &json!("plain string")).unwrap();
    assert!(matches!(
        log.log_json("/energy", 0.1, &json!({})),
        Err(LogError::ReservedTopic(_))
    ));
    log.log_outcome(0.1, &ecc_sim::Outcome::Walking { steps: 0 })
        .unwrap();
    assert_eq!(log.samples_logged(), 100);
    let bytes = log.finish().unwrap().into_inner();

    let dir = Scratch::new("hw");
    let path = dir.join("hw.mcap");
    std::fs::write(&path, &bytes).unwrap();
    let v = read_with_python(&path);
    assert_eq!(count(&v, "/joint_state"), 100);
    assert_eq!(count(&v, "/walker"), 20);
    assert_eq!(count(&v, "/tf"), 0);
    assert_eq!(count(&v, "/loop_timing"), 100);
    assert_eq!(v["schemas"]["/loop_timing"], "ecc.loop_timing");
    assert_eq!(v["first"]["/note"]["msg"], json!({ "value": "plain string" }));
    assert_eq!(
        v["first"]["/joint_state"]["log_time"],
        json!(1_700_000_000_000_000_000u64)
    );
    assert_eq!(v["first"]["/contact"]["msg"]["zmp"], json!(0.01));
    let contact_1 = v["last"]["/contact"]["msg"]["zmp"].clone();
    assert_eq!(contact_1, Value::Null, "odd samples have no ZMP");
    assert_eq!(v["metadata"]["ecc.run"]["scenario"], "hardware");
}

/// A `Write + Seek` that fails once `limit` bytes have been written.
struct FailingWriter {
    inner: Cursor<Vec<u8>>,
    limit: u64,
}

impl Write for FailingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        if self.inner.position() + buf.len() as u64 > self.limit {
            return Err(std::io::Error::other("disk full"));
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FailingWriter {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn writer_failures_are_errors_not_panics() {
    let model = model();
    let r = walk_3s(&model);
    for limit in [0, 10, 500, 5_000, 50_000] {
        let w = FailingWriter {
            inner: Cursor::new(Vec::new()),
            limit,
        };
        let result = McapLogger::new(w, &meta(), Some(&model)).and_then(|mut log| {
            log.log_result(&r)?;
            log.finish().map(|_| ())
        });
        let err = result.expect_err("the writer is too small");
        assert!(matches!(err, LogError::Mcap { .. }), "{err:?}");
        assert!(err.to_string().contains("MCAP"), "{err}");
    }
}

#[test]
fn schemas_follow_foxglove_json_schema_rules() {
    // Foxglove's `parseJsonSchema`: objects need `properties`; arrays need typed `items`; no
    // type unions; `oneOf` only of numeric constants.
    fn check(s: &Value, path: &str) {
        assert_eq!(s["type"], "object", "{path}");
        for (name, p) in s["properties"].as_object().unwrap_or_else(|| panic!("{path}")) {
            let here = format!("{path}.{name}");
            if let Some(alts) = p.get("oneOf") {
                assert!(
                    alts.as_array().unwrap().iter().all(|a| a["const"].is_number()),
                    "{here}"
                );
                continue;
            }
            match p["type"].as_str() {
                Some("boolean" | "number" | "integer" | "string") => {}
                Some("object") => check(p, &here),
                Some("array") => match p["items"]["type"].as_str() {
                    Some("boolean" | "number" | "integer" | "string") => {}
                    Some("object") => check(&p["items"], &here),
                    other => panic!("{here}: items {other:?}"),
                },
                other => panic!("{here}: {other:?}"),
            }
        }
    }
    for t in Topic::ALL {
        check(&t.schema(), t.name());
    }
    // The fields Foxglove's 3D panel reads.
    let scene = Topic::Walker.schema();
    let entity = &scene["properties"]["entities"]["items"];
    let line = &entity["properties"]["lines"]["items"]["properties"];
    for f in [
        "type",
        "pose",
        "thickness",
        "scale_invariant",
        "points",
        "color",
        "colors",
        "indices",
    ] {
        assert!(line.get(f).is_some(), "LinePrimitive.{f}");
    }
    let tf = Topic::Tf.schema();
    for f in [
        "timestamp",
        "parent_frame_id",
        "child_frame_id",
        "translation",
        "rotation",
    ] {
        assert!(tf["properties"].get(f).is_some(), "FrameTransform.{f}");
    }
}

#[test]
fn the_ground_is_tilted_by_the_slope() {
    let phi = 0.05;
    let model = CompassModel::new(CompassParams {
        phi,
        ..CompassParams::table1()
    })
    .unwrap();
    let opts = LogOptions {
        scene_every: 1,
        ..LogOptions::default()
    };
    let meta = LogMeta::new("slope", "passive");
    let mut log = McapLogger::with_options(Cursor::new(Vec::new()), &meta, Some(&model), opts).unwrap();
    let s = SampleRecord {
        theta: [-0.1, 0.2],
        stance_foot: [1.0, -0.05],
        zmp: Some(0.02),
        ..SampleRecord::default()
    };
    log.log_sample(&s).unwrap();
    let bytes = log.finish().unwrap().into_inner();
    let mut scene = None;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/walker" {
            scene = Some(serde_json::from_slice::<Value>(&m.data).unwrap());
        }
    }
    let scene = scene.expect("a scene");
    let ground = &scene["entities"][1]["lines"][0]["points"];
    let (a, b) = (&ground[0], &ground[1]);
    let dx = b["x"].as_f64().unwrap() - a["x"].as_f64().unwrap();
    let dz = b["z"].as_f64().unwrap() - a["z"].as_f64().unwrap();
    assert!((dz / dx + phi.tan()).abs() < 1e-12, "downhill toward +x");
    // The ZMP sphere sits on the ground, 2 cm ahead of the stance foot.
    let zmp = &scene["entities"][0]["spheres"][3]["pose"]["position"];
    assert!((zmp["x"].as_f64().unwrap() - (1.0 + 0.02 * phi.cos())).abs() < 1e-12);
    assert!((zmp["z"].as_f64().unwrap() - (-0.05 - 0.02 * phi.sin())).abs() < 1e-12);
}
