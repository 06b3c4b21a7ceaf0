//! MCAP logs: writing a `SimResult` with ecc-sim's logger, and reading an ecc log back into
//! arrays with the Rust `mcap` crate (the reader the writer is built on; it is already in the
//! dependency tree, so the wheel needs no extra Python package, and the decoding runs with the
//! GIL released). The tests check both against the official Python `mcap` reader.

use crate::control::controller_repr;
use crate::convert::IntArg;
use crate::convert::{array2, float_or_none, freeze};
use crate::errors::{read_io_error, Error, Result};
use crate::interrupt::detach_polling;
use crate::sim::{apply_overrides, fspath, scenario_arg, PyOutcome, PySimConfig, PySimResult};
use ecc_sim::log::{write_result_with, LogError, LogMeta, LogObserver, LogOptions, McapLogger};
use ecc_sim::output::{OutputKind, OutputPath};
use ecc_sim::record::Outcome;
use ecc_sim::run::{run_observed, Polled};
use ecc_sim::scenario::Scenario;
use mcap::records::Record;
use numpy::ndarray::Array1;
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use serde::{Deserialize, Deserializer};
use std::collections::BTreeMap;
use std::path::Path;

/// Writes a run as an MCAP log that opens and animates in Foxglove (channels `/joint_state`,
/// `/torque`, `/energy`, `/contact`, `/events`, `/steps`, `/outcome`, the stick figure
/// `/walker` and `/tf` every `scene_every`-th sample; see `ecc_sim::log`). The path is checked
/// first (a directory or a missing directory raises `IsADirectoryError` / `FileNotFoundError`);
/// a new name or a regular file is written atomically (a temporary file renamed over `path`), a
/// character device or FIFO written through, never replaced. `name` names the scenario in the
/// metadata (default: the scenario's name); `params` adds key/value pairs to `ecc.params`.
#[pyfunction]
#[pyo3(signature = (path, result, *, name = None, params = None, scene_every = IntArg::of(10), compress = true))]
#[pyo3(text_signature = "(path, result, *, name=None, params=None, scene_every=10, compress=True)")]
pub fn write_mcap(
    path: &Bound<'_, PyAny>,
    result: &Bound<'_, PySimResult>,
    name: Option<&str>,
    params: Option<Bound<'_, PyDict>>,
    scene_every: IntArg,
    compress: bool,
) -> Result<()> {
    write_result(
        result,
        path,
        name,
        params,
        scene_every.to_u32("scene_every")?,
        compress,
    )
}

/// See [`write_mcap`].
pub fn write_result(
    result: &Bound<'_, PySimResult>,
    path: &Bound<'_, PyAny>,
    name: Option<&str>,
    params: Option<Bound<'_, PyDict>>,
    scene_every: u32,
    compress: bool,
) -> Result<()> {
    let py = result.py();
    let path = fspath(path)?;
    // Decided before any work: a directory or a missing directory is refused here.
    OutputPath::check(Path::new(&path)).map_err(LogError::from)?;
    let r = result.get();
    let rust = r.to_rust(py)?;
    let sc = r.scenario();
    let meta = log_meta(sc, name, params, Some(&rust.outcome))?;
    let opts = LogOptions {
        scene_every,
        compress,
        ..LogOptions::default()
    };
    let model = r.model();
    py.detach(move || write_result_with(Path::new(&path), &meta, &model, &rust, &opts))?;
    Ok(())
}

/// The metadata of a log written from Python.
fn log_meta(
    sc: &Scenario,
    name: Option<&str>,
    params: Option<Bound<'_, PyDict>>,
    outcome: Option<&Outcome>,
) -> Result<LogMeta> {
    let x = &sc.x0;
    let mut meta = LogMeta::new(name.unwrap_or(&sc.name), controller_repr(&sc.controller))
        .with_param("description", &sc.description)
        .with_param("law", sc.controller.name())
        .with_controller(&sc.controller)
        .with_param("duration_s", sc.sim.duration)
        .with_param("h_s", sc.sim.h)
        .with_param("record_every", sc.sim.record_every)
        .with_param("x0.theta", format!("[{}, {}]", x.theta[0], x.theta[1]))
        .with_param("x0.dtheta", format!("[{}, {}]", x.dtheta[0], x.dtheta[1]));
    if let Some(o) = outcome {
        meta = meta.with_param("outcome", o);
    }
    meta = meta.with_param("tool", concat!("ecc-py ", env!("CARGO_PKG_VERSION")));
    if let Some(p) = params {
        for (k, v) in p.iter() {
            meta = meta.with_param(k.str()?.to_string(), v.str()?.to_string());
        }
    }
    Ok(meta)
}

/// Simulates a scenario (a `Scenario`, a name or a TOML path; keyword overrides as `simulate`)
/// and streams its MCAP log to `path` while it runs, in bounded memory whatever the duration
/// (the log is the one `write_mcap(path, simulate(...))` would write, but no arrays are kept:
/// read it back with `read_mcap`). `record_every = 0` is taken as 1 (a log needs samples). The
/// path is checked before anything runs; a new name or a regular file is written atomically, a
/// character device or FIFO written through. Runs with the GIL released; Ctrl-C raises
/// `KeyboardInterrupt` within milliseconds and leaves no temporary file (an existing file at
/// `path` is left as it was). Returns the run's `Outcome`.
#[pyfunction]
#[pyo3(signature = (scenario, path, /, *, config = None, duration = None, h = None, max_steps = None, record_every = None, name = None, params = None, scene_every = IntArg::of(10), compress = true))]
#[pyo3(
    text_signature = "(scenario, path, /, *, config=None, duration=None, h=None, max_steps=None, record_every=None, name=None, params=None, scene_every=10, compress=True)"
)]
#[allow(clippy::too_many_arguments)]
pub fn simulate_to_file(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    path: &Bound<'_, PyAny>,
    config: Option<PySimConfig>,
    #[pyo3(from_py_with = float_or_none)] duration: Option<f64>,
    #[pyo3(from_py_with = float_or_none)] h: Option<f64>,
    max_steps: Option<IntArg>,
    record_every: Option<IntArg>,
    name: Option<&str>,
    params: Option<Bound<'_, PyDict>>,
    scene_every: IntArg,
    compress: bool,
) -> Result<PyOutcome> {
    let Some(mut sc) = scenario_arg(scenario)? else {
        return Err(Error::Type(
            "simulate_to_file(scenario, path): the first argument must be a scenario".into(),
        ));
    };
    let scene_every = scene_every.to_u32("scene_every")?;
    apply_overrides(&mut sc.sim, config, duration, h, max_steps, record_every)?;
    if sc.sim.record_every == 0 {
        sc.sim.record_every = 1;
    }
    sc.x0.check_finite()?;
    let path = fspath(path)?;
    let out = OutputPath::check(Path::new(&path)).map_err(LogError::from)?;
    let meta = log_meta(&sc, name, params, None)?;
    let opts = LogOptions {
        scene_every,
        compress,
        ..LogOptions::default()
    };
    let end = detach_polling(py, move |poll| -> Result<Outcome> {
        let file = out.create_interruptible(poll).map_err(LogError::from)?;
        let mut log = McapLogger::on_output(file, &meta, Some(&sc.model), opts)?;
        let mut obs = LogObserver::new(&mut log);
        let end = run_observed(
            &sc.model,
            &sc.sim,
            sc.controller,
            &sc.x0,
            &mut Polled {
                inner: &mut obs,
                interrupted: poll,
            },
        )?;
        if let Some(e) = obs.take_error() {
            return Err(e.into());
        }
        if end.stopped {
            if out.kind() == OutputKind::WriteThrough {
                // A device or FIFO has had the run so far: end its log properly for the reader.
                log.stream_interrupted(
                    end.t_final,
                    "sigint",
                    "interrupted (KeyboardInterrupt)",
                    &end.x_final,
                    end.rk4_steps,
                )?;
                log.finish()?.commit().map_err(LogError::from)?;
            }
            // Otherwise dropped with the logger: the temporary file is removed.
            return Err(Error::Map(ecc_sim::poincare::MapError::Interrupted));
        }
        log.stream_end(end.t_final, &end.outcome, &end.x_final, end.rk4_steps)?;
        log.write_metadata("ecc.result", &[("outcome".to_owned(), end.outcome.to_string())])?;
        log.finish()?.commit().map_err(LogError::from)?;
        Ok(end.outcome)
    })??;
    Ok(PyOutcome::from(end))
}

/// Writes `data` (bytes) to `path` by the rule every writer of the package follows: the path is
/// checked first (a directory or a missing directory raises `IsADirectoryError` /
/// `FileNotFoundError`); a new name or a regular file is written atomically (a temporary file in
/// the same directory, synced, renamed over `path`: a reader sees the old file or the new one,
/// never half of one); a character device or FIFO is written through, never replaced. For the
/// figures a script draws: `fig.savefig(buf := io.BytesIO(), format="png")`, then
/// `write_file(path, buf.getvalue())`. Waiting for a FIFO's reader answers Ctrl-C.
#[pyfunction]
#[pyo3(signature = (path, data, /))]
pub fn write_file(py: Python<'_>, path: &Bound<'_, PyAny>, data: &[u8]) -> Result<()> {
    use std::io::Write;
    let path = fspath(path)?;
    let out = OutputPath::check(Path::new(&path)).map_err(LogError::from)?;
    let data = data.to_vec();
    detach_polling(
        py,
        move |poll| -> std::result::Result<(), ecc_sim::output::OutputError> {
            let mut f = out.create_interruptible(poll)?;
            f.write_all(&data)
                .map_err(|source| ecc_sim::output::OutputError::Io {
                    op: "write",
                    path: out.path().to_path_buf(),
                    source,
                })?;
            f.commit()
        },
    )?
    .map_err(|e| LogError::from(e).into())
}

/// `null` (a non-finite number in the log) as NaN.
fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nan_pair<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<[f64; 2], D::Error> {
    let v = <[Option<f64>; 2]>::deserialize(d)?;
    Ok([v[0].unwrap_or(f64::NAN), v[1].unwrap_or(f64::NAN)])
}

#[derive(Deserialize)]
struct JointState {
    #[serde(deserialize_with = "nan_if_null")]
    t: f64,
    #[serde(deserialize_with = "nan_pair")]
    theta: [f64; 2],
    #[serde(deserialize_with = "nan_pair")]
    dtheta: [f64; 2],
    step: u32,
    mode: u8,
}

#[derive(Deserialize)]
struct Torque {
    #[serde(deserialize_with = "nan_pair")]
    u: [f64; 2],
    status: u8,
}

#[derive(Deserialize)]
struct Energy {
    #[serde(rename = "E", deserialize_with = "nan_if_null")]
    e: f64,
    #[serde(rename = "E_phi", deserialize_with = "nan_if_null")]
    e_phi: f64,
}

#[derive(Deserialize)]
struct Contact {
    #[serde(deserialize_with = "nan_if_null")]
    zmp: f64,
    #[serde(deserialize_with = "nan_if_null")]
    r_n: f64,
    #[serde(deserialize_with = "nan_if_null")]
    r_t: f64,
    #[serde(deserialize_with = "nan_pair")]
    stance_foot: [f64; 2],
}

/// What a log holds, decoded without the GIL.
#[derive(Default)]
struct Decoded {
    t: Vec<f64>,
    theta: Vec<[f64; 2]>,
    dtheta: Vec<[f64; 2]>,
    step: Vec<u32>,
    mode: Vec<u8>,
    u: Vec<[f64; 2]>,
    status: Vec<u8>,
    energy: Vec<f64>,
    virtual_energy: Vec<f64>,
    zmp: Vec<f64>,
    r_n: Vec<f64>,
    r_t: Vec<f64>,
    stance_foot: Vec<[f64; 2]>,
    /// Raw JSON of `/events`, `/steps`, `/outcome`, decoded by Python's `json`.
    events: Vec<Vec<u8>>,
    steps: Vec<Vec<u8>>,
    outcome: Option<Vec<u8>>,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    counts: BTreeMap<String, u64>,
}

fn parse<'a, T: Deserialize<'a>>(topic: &str, i: u64, data: &'a [u8]) -> Result<T> {
    serde_json::from_slice(data)
        .map_err(|e| Error::LogRead(format!("message {i} on `{topic}` is not an ecc message: {e}")))
}

fn decode(path: &str) -> Result<Decoded> {
    let buf = std::fs::read(path).map_err(|e| read_io_error(path, &e))?;
    let mut d = Decoded::default();
    for rec in mcap::read::LinearReader::new(&buf)? {
        if let Record::Metadata(m) = rec? {
            d.metadata.insert(m.name, m.metadata);
        }
    }
    for msg in mcap::MessageStream::new(&buf)? {
        let msg = msg?;
        let topic = msg.channel.topic.as_str();
        let count = d.counts.entry(topic.to_string()).or_insert(0);
        let i = *count;
        *count += 1;
        let data: &[u8] = &msg.data;
        match topic {
            "/joint_state" => {
                let m: JointState = parse(topic, i, data)?;
                d.t.push(m.t);
                d.theta.push(m.theta);
                d.dtheta.push(m.dtheta);
                d.step.push(m.step);
                d.mode.push(m.mode);
            }
            "/torque" => {
                let m: Torque = parse(topic, i, data)?;
                d.u.push(m.u);
                d.status.push(m.status);
            }
            "/energy" => {
                let m: Energy = parse(topic, i, data)?;
                d.energy.push(m.e);
                d.virtual_energy.push(m.e_phi);
            }
            "/contact" => {
                let m: Contact = parse(topic, i, data)?;
                d.zmp.push(m.zmp);
                d.r_n.push(m.r_n);
                d.r_t.push(m.r_t);
                d.stance_foot.push(m.stance_foot);
            }
            "/events" => d.events.push(data.to_vec()),
            "/steps" => d.steps.push(data.to_vec()),
            "/outcome" => d.outcome = Some(data.to_vec()),
            _ => {}
        }
    }
    let n = d.t.len();
    for (topic, len) in [
        ("/torque", d.u.len()),
        ("/energy", d.energy.len()),
        ("/contact", d.zmp.len()),
    ] {
        if len != n {
            return Err(Error::LogRead(format!(
                "`{path}`: {len} messages on `{topic}` but {n} on `/joint_state`; the sample channels \
                 of an ecc log have one message per sample each"
            )));
        }
    }
    Ok(d)
}

/// An ecc MCAP log read back (`read_mcap`): the samples as arrays named as in `SimResult`
/// (`t`, `theta`, `dtheta`, `u`, `E`, `E_phi`, `zmp` (NaN where the log has `null`), `R_n`,
/// `R_t`, `mode`, `status`, `step`, `stance_foot`), the `/events` and `/steps` messages and the
/// `/outcome` as dicts (as written: see `ecc_sim::log::schema`), the metadata records by name
/// (`ecc.run`, `ecc.params`, `ecc.model`), and the number of messages on every topic.
#[pyclass(name = "McapLog", module = "ecc", frozen, get_all)]
pub struct PyMcapLog {
    /// Time, s.
    pub t: Py<PyAny>,
    /// `[theta1, theta2]`, rad.
    pub theta: Py<PyAny>,
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: Py<PyAny>,
    /// `[u1, u2]`, N·m.
    pub u: Py<PyAny>,
    /// Total energy, J.
    #[pyo3(name = "E")]
    pub energy: Py<PyAny>,
    /// Virtual energy, J.
    #[pyo3(name = "E_phi")]
    pub virtual_energy: Py<PyAny>,
    /// ZMP, m (NaN where undefined).
    pub zmp: Py<PyAny>,
    /// Normal ground reaction, N.
    #[pyo3(name = "R_n")]
    pub r_n: Py<PyAny>,
    /// Tangential ground reaction, N.
    #[pyo3(name = "R_t")]
    pub r_t: Py<PyAny>,
    /// Controller mode.
    pub mode: Py<PyAny>,
    /// Controller status bits.
    pub status: Py<PyAny>,
    /// Heel strikes before the sample.
    pub step: Py<PyAny>,
    /// Stance-foot position, m.
    pub stance_foot: Py<PyAny>,
    /// `/events` messages (dicts).
    pub events: Py<PyTuple>,
    /// `/steps` messages (dicts).
    pub steps: Py<PyTuple>,
    /// The `/outcome` message (a dict), `None` if the log has none.
    pub outcome: Py<PyAny>,
    /// Metadata records by name.
    pub metadata: Py<PyDict>,
    /// Messages per topic.
    pub topics: Py<PyDict>,
}

#[pymethods]
impl PyMcapLog {
    fn __len__(&self, py: Python<'_>) -> PyResult<usize> {
        self.t.bind(py).len()
    }
    fn __repr__(&self, py: Python<'_>) -> String {
        format!("<McapLog: {} samples>", self.t.bind(py).len().unwrap_or(0))
    }
}

/// Reads an ecc MCAP log (written by `write_mcap`, `ecc-sim run` or the hardware loop) back into
/// arrays: an `McapLog`. Raises `FileNotFoundError` / `OSError` when the file cannot be read
/// and `LogError` when it is not an ecc MCAP log.
#[pyfunction]
pub fn read_mcap(py: Python<'_>, path: &Bound<'_, PyAny>) -> Result<PyMcapLog> {
    let path = fspath(path)?;
    let d = py.detach(move || decode(&path))?;
    let json = py.import("json")?;
    let loads = |b: &[u8]| -> PyResult<Py<PyAny>> { Ok(json.call_method1("loads", (b,))?.unbind()) };
    let f1 = |v: Vec<f64>| freeze(Array1::from(v).into_pyarray(py)).map(|b| b.unbind());
    let f2 = |v: Vec<[f64; 2]>| array2(py, v).and_then(freeze).map(|b| b.unbind());
    let events: Vec<Py<PyAny>> = d.events.iter().map(|b| loads(b)).collect::<PyResult<_>>()?;
    let steps: Vec<Py<PyAny>> = d.steps.iter().map(|b| loads(b)).collect::<PyResult<_>>()?;
    let outcome = match &d.outcome {
        Some(b) => loads(b)?,
        None => py.None(),
    };
    let metadata = PyDict::new(py);
    for (k, v) in &d.metadata {
        let m = PyDict::new(py);
        for (a, b) in v {
            m.set_item(a, b)?;
        }
        metadata.set_item(k, m)?;
    }
    let topics = PyDict::new(py);
    for (k, v) in &d.counts {
        topics.set_item(k, v)?;
    }
    Ok(PyMcapLog {
        t: f1(d.t)?,
        theta: f2(d.theta)?,
        dtheta: f2(d.dtheta)?,
        u: f2(d.u)?,
        energy: f1(d.energy)?,
        virtual_energy: f1(d.virtual_energy)?,
        zmp: f1(d.zmp)?,
        r_n: f1(d.r_n)?,
        r_t: f1(d.r_t)?,
        mode: freeze(Array1::from(d.mode).into_pyarray(py))?.unbind(),
        status: freeze(Array1::from(d.status).into_pyarray(py))?.unbind(),
        step: freeze(Array1::from(d.step).into_pyarray(py))?.unbind(),
        stance_foot: f2(d.stance_foot)?,
        events: PyTuple::new(py, events)?.unbind(),
        steps: PyTuple::new(py, steps)?.unbind(),
        outcome,
        metadata: metadata.unbind(),
        topics: topics.unbind(),
    })
}

/// Registers the log functions.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMcapLog>()?;
    m.add_function(pyo3::wrap_pyfunction!(write_mcap, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(simulate_to_file, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(read_mcap, m)?)?;
    m.add_function(pyo3::wrap_pyfunction!(write_file, m)?)?;
    Ok(())
}
