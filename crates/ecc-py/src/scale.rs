//! The analyses at scale of `ecc_sim::analysis` — `cycle`, `bifurcation`, `locate_doublings`,
//! `basin`, `mfpt`, `markov_mfpt`, `mfpt_estimate`, `design_map` — for either walker, on every
//! core.
//!
//! Each returns a dict of numpy arrays (a table: `pandas.DataFrame` takes its columns), with
//! the GIL released while rayon runs the work on `threads` threads (default: one per core). The
//! results do not depend on `threads`, and the `cells`, `rollouts` and `rows` ranges compute a
//! part of a table that is the same, item for item, as the whole one: what `ecc.dask` cuts the
//! work into.
//!
//! Ctrl-C: the work runs on a scoped thread while the calling thread polls Python's signal
//! handlers (every 20 ms, [`crate::interrupt`]); a handler that raises sets the stop flag the
//! workers read inside every return map, the work ends within milliseconds, and the exception
//! (`KeyboardInterrupt`) is raised with the table computed so far as its `partial` attribute
//! (the items not computed marked `not_computed`).

use crate::convert::{array2, ArrayIn, IntArg};
use crate::errors::{Error, Result};
use ecc_sim::analysis::basin::{self, BasinConfig, Fate};
use ecc_sim::analysis::bifurcation::{self, BifurcationConfig, Row, RowStatus, WalkerFamily, WalkerMap};
use ecc_sim::analysis::design::{self, DesignConfig, MfptAt};
use ecc_sim::analysis::markov::{self, MarkovConfig};
use ecc_sim::analysis::period::Regime;
use ecc_sim::analysis::terrain::{self, Ground, Rollout, TerrainConfig};
use ecc_sim::analysis::{stats, AnalysisError, Control, Study};
use ecc_sim::kneed::KneedScenario;
use ecc_sim::poincare::{GaitCriteria, PoincareConfig, Return, SectionPoint};
use ecc_sim::scenario::Scenario;
use ecc_sim::walker::WalkerModel;
use numpy::ndarray::{Array1, Array2};
use numpy::{AllowTypeChange, IntoPyArray, PyArrayLike1};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyTuple};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// A scenario of either walker.
#[derive(Clone)]
enum AnyStudy {
    Compass(Scenario),
    Kneed(KneedScenario),
}

/// Calls a generic function on the scenario of either walker.
macro_rules! on_study {
    ($s:expr, |$x:ident| $body:expr) => {
        match $s {
            AnyStudy::Compass($x) => $body,
            AnyStudy::Kneed($x) => $body,
        }
    };
}

fn study_arg(obj: &Bound<'_, PyAny>, call: &str) -> Result<AnyStudy> {
    if let Some(c) = crate::kneed_sim::kneed_case_arg(obj, call)? {
        return Ok(AnyStudy::Kneed(KneedScenario {
            name: c.name,
            description: c.description,
            model: c.model,
            controller: c.controller,
            x0: c.x0,
            sim: c.sim,
        }));
    }
    match crate::sim::scenario_arg(obj)? {
        Some(s) => Ok(AnyStudy::Compass(s)),
        None => Err(Error::Type(format!(
            "{call}(scenario, ...): the first argument must be a Scenario, a KneedScenario, a scenario name or a path to a TOML file"
        ))),
    }
}

fn analysis_err(e: AnalysisError) -> Error {
    match e {
        AnalysisError::Scenario(s) => Error::Scenario(s),
        AnalysisError::Param(p) => Error::Param(p),
        other => Error::Value(other.to_string()),
    }
}

fn f64s(name: &str, a: &ArrayIn<'_>) -> Result<Vec<f64>> {
    let v = a.as_array();
    if v.ndim() != 1 {
        return Err(Error::Value(format!("`{name}` must be a 1-D array")));
    }
    let out: Vec<f64> = v.iter().copied().collect();
    if let Some(i) = out.iter().position(|x| !x.is_finite()) {
        return Err(Error::State {
            field: name.into(),
            index: Some(i),
        });
    }
    Ok(out)
}

fn range_arg(name: &str, r: Option<(IntArg, IntArg)>, n: usize) -> Result<core::ops::Range<usize>> {
    let Some((a, b)) = r else { return Ok(0..n) };
    let (a, b) = (a.to::<u64>(name)? as usize, b.to::<u64>(name)? as usize);
    if a > b || b > n {
        return Err(Error::Value(format!(
            "`{name}` = ({a}, {b}) must satisfy 0 <= start <= stop <= {n}"
        )));
    }
    Ok(a..b)
}

/// Runs `work` with the GIL released on a pool of `threads` threads, answering Ctrl-C: the
/// second value says whether a signal handler raised (then returned as the error, after
/// `partial` made a table of what was computed).
fn parallel<T, W>(py: Python<'_>, threads: Option<IntArg>, work: W) -> Result<(T, Option<PyErr>)>
where
    T: Send,
    W: FnOnce(&Control) -> T + Send,
{
    let threads = threads.map(|t| t.to::<u32>("threads")).transpose()?;
    let pool = match threads {
        Some(0) => return Err(Error::Value("`threads` must be at least 1".into())),
        Some(n) => Some(
            rayon::ThreadPoolBuilder::new()
                .num_threads(n as usize)
                .build()
                .map_err(|e| Error::Value(format!("cannot start {n} threads: {e}")))?,
        ),
        None => None,
    };
    let stop = AtomicBool::new(false);
    let mut raised: Option<PyErr> = None;
    let value = {
        let raised = &mut raised;
        let stop = &stop;
        py.detach(move || {
            std::thread::scope(|sc| {
                let h = sc.spawn(move || {
                    let stopped = || stop.load(Ordering::Relaxed);
                    let ctl = Control {
                        stop: &stopped,
                        progress: &|_| {},
                    };
                    match &pool {
                        Some(p) => p.install(|| work(&ctl)),
                        None => work(&ctl),
                    }
                });
                let mut last = std::time::Instant::now();
                while !h.is_finished() {
                    std::thread::sleep(Duration::from_millis(2));
                    if raised.is_none() && last.elapsed() >= crate::interrupt::CHECK_EVERY {
                        last = std::time::Instant::now();
                        if let Err(e) = Python::attach(|py| py.check_signals()) {
                            *raised = Some(e);
                            stop.store(true, Ordering::Relaxed);
                        }
                    }
                }
                h.join()
            })
        })
    };
    let value = value.map_err(|_| Error::Value("an analysis thread panicked".into()))?;
    Ok((value, raised))
}

/// Returns `table`, or raises `err` with the table as its `partial` attribute.
fn table_or_raise<'py>(
    py: Python<'py>,
    table: Bound<'py, PyDict>,
    err: Option<PyErr>,
) -> Result<Bound<'py, PyDict>> {
    match err {
        None => Ok(table),
        Some(e) => {
            let _ = e.value(py).setattr("partial", &table);
            Err(Error::Py(e))
        }
    }
}

fn arr_f<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyAny> {
    Array1::from(v).into_pyarray(py).into_any()
}
fn arr_i<'py>(py: Python<'py>, v: Vec<i64>) -> Bound<'py, PyAny> {
    Array1::from(v).into_pyarray(py).into_any()
}
fn points3(v: &[SectionPoint]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p[0], p[1], p[2]]).collect()
}

/// The gait's attracting cycle from the scenario's initial state (`transient` steps, then the
/// period of the next `window`, then Newton on the k-fold return map): a dict with `k`,
/// `points` (k, 3) section points, `multipliers` (3,) complex, `spectral_radius`, `duration`.
/// `PoincareError`-like `ValueError` when the walk falls or is not periodic.
#[pyfunction(name = "cycle")]
#[pyo3(signature = (scenario, /, *, transient = IntArg::of(200), window = IntArg::of(64), tol = 1e-6))]
#[pyo3(text_signature = "(scenario, /, *, transient=200, window=64, tol=1e-6)")]
pub fn py_cycle<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    transient: IntArg,
    window: IntArg,
    tol: f64,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "cycle")?;
    let cfg = BifurcationConfig {
        transient: transient.to_u32("transient")?,
        window: window.to_u32("window")?,
        tol,
        ..BifurcationConfig::default()
    };
    let (o, err) = parallel(py, None, |ctl| on_study!(&s, |x| find_cycle(x, &cfg, ctl)))?;
    if let Some(e) = err {
        return Err(Error::Py(e));
    }
    let o = o?;
    let d = PyDict::new(py);
    d.set_item("k", o.k)?;
    d.set_item("points", array2(py, points3(&o.points))?)?;
    let m: Vec<numpy::Complex64> = o
        .multipliers
        .iter()
        .map(|c| numpy::Complex64::new(c.re, c.im))
        .collect();
    d.set_item("multipliers", Array1::from(m).into_pyarray(py))?;
    d.set_item("spectral_radius", o.spectral_radius())?;
    d.set_item("duration", o.duration)?;
    Ok(d)
}

fn find_cycle<S: Study>(s: &S, cfg: &BifurcationConfig, ctl: &Control) -> Result<bifurcation::Orbit> {
    let m = WalkerMap::new(s.clone()).map_err(analysis_err)?;
    bifurcation::attractor(&m, cfg, &mut ctl.stopper()).map_err(|e| Error::Value(e.to_string()))
}

/// The cycle's points given as a (k, 3) array.
fn given_cycle(given: Option<ArrayIn<'_>>) -> Result<Option<Vec<SectionPoint>>> {
    match given {
        None => Ok(None),
        Some(a) => {
            let v = a.as_array();
            if v.ndim() != 2 || v.shape()[1] != 3 || v.shape()[0] == 0 {
                return Err(Error::Value(
                    "`cycle` must be a (k, 3) array of section points".into(),
                ));
            }
            let pts: Vec<SectionPoint> = (0..v.shape()[0])
                .map(|i| SectionPoint::new(v[[i, 0]], v[[i, 1]], v[[i, 2]]))
                .collect();
            if pts.iter().any(|p| !p.iter().all(|x| x.is_finite())) {
                return Err(Error::State {
                    field: "cycle".into(),
                    index: None,
                });
            }
            Ok(Some(pts))
        }
    }
}

/// A `start=` argument: a (3,) section point.
fn start_arg(a: &ArrayIn<'_>) -> Result<SectionPoint> {
    let v = f64s("start", a)?;
    if v.len() != 3 {
        return Err(Error::Value("`start` must be a (3,) section point".into()));
    }
    Ok(SectionPoint::new(v[0], v[1], v[2]))
}

/// The cycle's points: `given`, or found from the scenario's initial state.
fn cycle_points(s: &AnyStudy, given: Option<Vec<SectionPoint>>, ctl: &Control) -> Result<Vec<SectionPoint>> {
    match given {
        Some(p) => Ok(p),
        None => on_study!(s, |x| find_cycle(x, &BifurcationConfig::default(), ctl)).map(|o| o.points),
    }
}

/// A `start=` point, or the cycle's first point when none was given.
fn start_point(s: &AnyStudy, given: Option<SectionPoint>, ctl: &Control) -> Result<SectionPoint> {
    match given {
        Some(p) => Ok(p),
        None => Ok(cycle_points(s, None, ctl)?[0]),
    }
}

/// The bifurcation diagram over `values` of the parameter `param`: per value `transient` steps,
/// then `window` recorded steps, their period; and every period doubling located by bisection
/// on the parameter and confirmed by a multiplier of the period-k orbit crossing −1 (unless
/// `locate` is false). Each value continues from the one before it (the branch is kept); the
/// values are cut into chunks (`bifurcation_chunks`) whose heads continue one another in
/// sequence and whose rest runs in parallel (`walk="chunked"`). The parts a cluster cuts this
/// into (`ecc.dask`): `walk="heads"` walks every value as a chunk head (in sequence, each from the last head that
/// walked, retried from the initial state after a fall); `walk="chain"` walks the values as the
/// rest of one chunk, from `start` (a (3,) section point: the head's last state; default the
/// initial state).
///
/// Returns a dict: `param`, `value` (n,), `status` (n-tuple of `periodic`, `unsettled`,
/// `aperiodic`, `fell`, `invalid`, `not_computed`), `period` (n,) int (0 unless periodic),
/// `fell_after` (n,) int (-1 unless fell), `why` (n-tuple of str or None), the recorded steps
/// `point_row` (m,) int (the row of each), `step_period` (m,), `length` (m,), `x` (m, 3);
/// `doublings` (a list of dicts: `k`, `value` (None when not confirmed), `bracket`,
/// `multipliers`, `bisections`, `note`); `complete`.
#[pyfunction(name = "bifurcation")]
#[pyo3(signature = (scenario, param, values, /, *, transient = IntArg::of(200), window = IntArg::of(64), tol = 1e-6, locate = true, walk = "chunked", start = None, threads = None))]
#[pyo3(
    text_signature = "(scenario, param, values, /, *, transient=200, window=64, tol=1e-6, locate=True, walk='chunked', start=None, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_bifurcation<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    param: &str,
    values: ArrayIn<'py>,
    transient: IntArg,
    window: IntArg,
    tol: f64,
    locate: bool,
    walk: &str,
    start: Option<ArrayIn<'py>>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "bifurcation")?;
    let vals = f64s("values", &values)?;
    let walk = match walk {
        "chunked" => Walk::Chunked,
        "heads" => Walk::Heads,
        "chain" => Walk::Chain,
        other => {
            return Err(Error::Value(format!(
                "`walk` must be \"chunked\", \"heads\" or \"chain\", not {other:?}"
            )))
        }
    };
    let start = match start {
        Some(a) => {
            let v = f64s("start", &a)?;
            if v.len() != 3 {
                return Err(Error::Value("`start` must be a (3,) section point".into()));
            }
            if walk != Walk::Chain {
                return Err(Error::Value("`start` is for walk=\"chain\" only".into()));
            }
            Some(SectionPoint::new(v[0], v[1], v[2]))
        }
        None => None,
    };
    let window = window.to_u32("window")?;
    let cfg = BifurcationConfig {
        transient: transient.to_u32("transient")?,
        window,
        tol,
        max_period: window / 2,
        locate,
        ..BifurcationConfig::default()
    };
    let (res, err) = parallel(py, threads, |ctl| {
        on_study!(&s, |x| diagram_of(x, param, &vals, &cfg, walk, start, ctl))
    })?;
    let (rows, doublings) = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let table = bifurcation_table(py, param, &rows, &doublings)?;
    table_or_raise(py, table, err)
}

/// The doublings as a list of dicts.
fn doublings_list<'py>(py: Python<'py>, doublings: &[bifurcation::Doubling]) -> Result<Bound<'py, PyList>> {
    let dl = PyList::empty(py);
    for db in doublings {
        let e = PyDict::new(py);
        e.set_item("k", db.k)?;
        e.set_item("value", db.value)?;
        e.set_item("bracket", db.bracket)?;
        e.set_item("multipliers", db.multipliers)?;
        e.set_item("bisections", db.bisections)?;
        e.set_item("note", &db.note)?;
        dl.append(e)?;
    }
    Ok(dl)
}

type Diagram = (Vec<Row>, Vec<bifurcation::Doubling>);

/// How `bifurcation` walks its values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Walk {
    /// `bifurcation::rows`: chunk heads in sequence, the rest in parallel.
    Chunked,
    /// `bifurcation::skeleton`: every value a chunk head.
    Heads,
    /// `bifurcation::fill` of one chunk.
    Chain,
}

fn diagram_of<S: Study>(
    s: &S,
    param: &str,
    vals: &[f64],
    cfg: &BifurcationConfig,
    walk: Walk,
    start: Option<SectionPoint>,
    ctl: &Control,
) -> Result<Diagram> {
    let f = WalkerFamily::new(s.clone(), param).map_err(analysis_err)?;
    let rows = match walk {
        Walk::Chunked => bifurcation::rows(&f, vals, cfg, ctl).map_err(analysis_err)?,
        Walk::Heads => {
            bifurcation::check(cfg, vals).map_err(analysis_err)?;
            bifurcation::skeleton(&f, vals, cfg, ctl)
        }
        Walk::Chain => {
            bifurcation::check(cfg, vals).map_err(analysis_err)?;
            bifurcation::fill(&f, &[(start, vals)], cfg, ctl)
                .pop()
                .unwrap_or_default()
        }
    };
    let d = bifurcation::doublings(&f, &rows, cfg, ctl);
    Ok((rows, d))
}

fn doublings_of<S: Study>(
    s: &S,
    param: &str,
    rows: &[Row],
    cfg: &BifurcationConfig,
    ctl: &Control,
) -> Result<Vec<bifurcation::Doubling>> {
    let f = WalkerFamily::new(s.clone(), param).map_err(analysis_err)?;
    Ok(bifurcation::doublings(&f, rows, cfg, ctl))
}

fn bifurcation_table<'py>(
    py: Python<'py>,
    param: &str,
    rows: &[Row],
    doublings: &[bifurcation::Doubling],
) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("param", param)?;
    d.set_item("value", arr_f(py, rows.iter().map(|r| r.value).collect()))?;
    let status: Vec<&str> = rows
        .iter()
        .map(|r| match &r.status {
            RowStatus::Walking(Regime::Periodic(_)) => "periodic",
            RowStatus::Walking(Regime::Unsettled) => "unsettled",
            RowStatus::Walking(Regime::Aperiodic) => "aperiodic",
            RowStatus::Fell { .. } => "fell",
            RowStatus::Invalid(_) => "invalid",
            RowStatus::NotComputed => "not_computed",
        })
        .collect();
    d.set_item("status", PyTuple::new(py, status)?)?;
    d.set_item(
        "period",
        arr_i(
            py,
            rows.iter()
                .map(|r| i64::from(r.status.period().unwrap_or(0)))
                .collect(),
        ),
    )?;
    d.set_item(
        "fell_after",
        arr_i(
            py,
            rows.iter()
                .map(|r| match &r.status {
                    RowStatus::Fell { after, .. } => i64::from(*after),
                    _ => -1,
                })
                .collect(),
        ),
    )?;
    let why: Vec<Option<&str>> = rows
        .iter()
        .map(|r| match &r.status {
            RowStatus::Fell { why, .. } | RowStatus::Invalid(why) => Some(why.as_str()),
            _ => None,
        })
        .collect();
    d.set_item("why", PyTuple::new(py, why)?)?;
    let pts: Vec<(usize, &Return)> = rows
        .iter()
        .enumerate()
        .flat_map(|(i, r)| r.points.iter().map(move |p| (i, p)))
        .collect();
    d.set_item(
        "point_row",
        arr_i(py, pts.iter().map(|(i, _)| *i as i64).collect()),
    )?;
    d.set_item(
        "step_period",
        arr_f(py, pts.iter().map(|(_, p)| p.period).collect()),
    )?;
    d.set_item("length", arr_f(py, pts.iter().map(|(_, p)| p.length).collect()))?;
    d.set_item(
        "x",
        array2(
            py,
            pts.iter()
                .map(|(_, p)| [p.x_next[0], p.x_next[1], p.x_next[2]])
                .collect(),
        )?,
    )?;
    d.set_item("doublings", doublings_list(py, doublings)?)?;
    d.set_item(
        "complete",
        rows.iter().all(|r| r.status != RowStatus::NotComputed),
    )?;
    Ok(d)
}

/// The lengths of the chunks `bifurcation` cuts `n` values into, in order (each `⌈√r⌉`, `r` the
/// values not yet in a chunk: long chunks first, short ones last), so that a table computed in
/// parts (`ecc.dask`) continues its values as `bifurcation` does.
#[pyfunction(name = "bifurcation_chunks")]
#[pyo3(signature = (n, /))]
pub fn py_bifurcation_chunks(n: IntArg) -> Result<Vec<usize>> {
    Ok(BifurcationConfig::default()
        .chunk
        .lengths(n.to_u32("n")? as usize))
}

/// The period doublings of a bifurcation table computed in parts (`ecc.dask`): `value`,
/// `status`, `period` per row and `x` (n, 3) the last recorded section point of each row (NaN
/// for rows without one), as `bifurcation` with `locate=True` would locate them.
#[pyfunction(name = "locate_doublings")]
#[pyo3(signature = (scenario, param, value, status, period, x, /, *, threads = None))]
#[allow(clippy::too_many_arguments)]
pub fn py_locate_doublings<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    param: &str,
    value: ArrayIn<'py>,
    status: Vec<String>,
    period: Vec<i64>,
    x: ArrayIn<'py>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyList>> {
    let s = study_arg(scenario, "locate_doublings")?;
    let vals = f64s("value", &value)?;
    let xa = x.as_array();
    let n = vals.len();
    if status.len() != n || period.len() != n || xa.ndim() != 2 || xa.shape() != [n, 3] {
        return Err(Error::Value(format!(
            "`status`, `period` and `x` must have {n} rows like `value`"
        )));
    }
    let mut rows = Vec::with_capacity(n);
    for i in 0..n {
        let k = u32::try_from(period[i]).unwrap_or(0);
        let st = match status[i].as_str() {
            "periodic" if k > 0 => RowStatus::Walking(Regime::Periodic(k)),
            "unsettled" => RowStatus::Walking(Regime::Unsettled),
            "aperiodic" => RowStatus::Walking(Regime::Aperiodic),
            "fell" => RowStatus::Fell {
                after: 0,
                why: String::new(),
            },
            "invalid" => RowStatus::Invalid(String::new()),
            "not_computed" => RowStatus::NotComputed,
            other => return Err(Error::Value(format!("row {i}: unknown status `{other}`"))),
        };
        let p = SectionPoint::new(xa[[i, 0]], xa[[i, 1]], xa[[i, 2]]);
        let points = if p.iter().all(|v| v.is_finite()) {
            vec![Return {
                x_next: p,
                period: f64::NAN,
                length: f64::NAN,
            }]
        } else {
            Vec::new()
        };
        rows.push(Row {
            value: vals[i],
            status: st,
            points,
        });
    }
    let cfg = BifurcationConfig::default();
    let (res, err) = parallel(py, threads, |ctl| {
        on_study!(&s, |x| doublings_of(x, param, &rows, &cfg, ctl))
    })?;
    if let Some(e) = err {
        return Err(Error::Py(e));
    }
    doublings_list(py, &res?)
}

fn fate_code(f: &Fate) -> i8 {
    match f {
        Fate::Converged { .. } => 0,
        Fate::Fell { .. } => 1,
        Fate::Undecided => 2,
        Fate::NotComputed => -1,
    }
}

/// The basin of attraction on the grid `xs` × `ys` of two section coordinates (`axes`: 0 =
/// theta2+ - theta1+, 1 = dtheta1+, 2 = dtheta2+), the third at `fixed` (default: the
/// cycle's). From each cell the return map is iterated until the state is within `conv_tol`
/// of a point of the cycle (`cycle`: a (k, 3) array, default `ecc.cycle(scenario)["points"]`),
/// the walker falls, or `max_steps` pass. `cells=(start, stop)` computes only those flat cells
/// (y outer).
///
/// Returns a dict: `fate` int8 (0 converged, 1 fell, 2 undecided, -1 not computed) and `steps`
/// (shape (len(ys), len(xs)), or flat for a part), `why` (tuple of str or None), `cycle`,
/// `fixed` (index, value), `cells`, `complete`.
#[pyfunction(name = "basin")]
#[pyo3(signature = (scenario, xs, ys, /, *, axes = (0, 1), fixed = None, max_steps = IntArg::of(30), conv_tol = 1e-3, cycle = None, cells = None, threads = None))]
#[pyo3(
    text_signature = "(scenario, xs, ys, /, *, axes=(0, 1), fixed=None, max_steps=30, conv_tol=1e-3, cycle=None, cells=None, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_basin<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    xs: ArrayIn<'py>,
    ys: ArrayIn<'py>,
    axes: (usize, usize),
    fixed: Option<f64>,
    max_steps: IntArg,
    conv_tol: f64,
    cycle: Option<ArrayIn<'py>>,
    cells: Option<(IntArg, IntArg)>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "basin")?;
    let cfg = BasinConfig {
        axes: [axes.0, axes.1],
        xs: f64s("xs", &xs)?,
        ys: f64s("ys", &ys)?,
        fixed,
        max_steps: max_steps.to_u32("max_steps")?,
        conv_tol,
    };
    let n = cfg.xs.len() * cfg.ys.len();
    let range = range_arg("cells", cells, n)?;
    let part = range != (0..n);
    let cycle = given_cycle(cycle)?;
    let (res, err) = parallel(py, threads, |ctl| -> Result<(Vec<SectionPoint>, Vec<Fate>)> {
        let pts = cycle_points(&s, cycle, ctl)?;
        let fates = on_study!(&s, |x| {
            let m = WalkerMap::new(x.clone()).map_err(analysis_err)?;
            basin::cells(&m, &pts, &cfg, range.clone(), ctl).map_err(analysis_err)
        })?;
        Ok((pts, fates))
    })?;
    let (pts, fates) = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let d = PyDict::new(py);
    let codes: Vec<i8> = fates.iter().map(fate_code).collect();
    let steps: Vec<u32> = fates.iter().map(Fate::steps).collect();
    if part {
        d.set_item("fate", Array1::from(codes).into_pyarray(py))?;
        d.set_item("steps", Array1::from(steps).into_pyarray(py))?;
    } else {
        let shape = (cfg.ys.len(), cfg.xs.len());
        let bad = |e: numpy::ndarray::ShapeError| Error::Value(e.to_string());
        d.set_item(
            "fate",
            Array2::from_shape_vec(shape, codes)
                .map_err(bad)?
                .into_pyarray(py),
        )?;
        d.set_item(
            "steps",
            Array2::from_shape_vec(shape, steps)
                .map_err(bad)?
                .into_pyarray(py),
        )?;
    }
    let why: Vec<Option<&str>> = fates
        .iter()
        .map(|f| match f {
            Fate::Fell { why, .. } => Some(why.as_str()),
            _ => None,
        })
        .collect();
    d.set_item("why", PyTuple::new(py, why)?)?;
    d.set_item("cycle", array2(py, points3(&pts))?)?;
    let third = 3 - axes.0 - axes.1.min(2);
    d.set_item("fixed", (third, fixed.unwrap_or(pts[0][third.min(2)])))?;
    d.set_item("cells", (range.start, range.end))?;
    d.set_item("complete", !fates.contains(&Fate::NotComputed))?;
    table_or_raise(py, d, err)
}

/// A kind of rough ground by name (`slope` or `height`).
fn ground_arg(what: &str, v: &str) -> Result<Ground> {
    v.parse()
        .map_err(|e: String| Error::Value(format!("`{what}`: {e}")))
}

/// The mean first-passage time (steps to a fall) on rough ground: with `ground="slope"` every
/// step on a slope `phi0 + sigma z` (sigma in rad), with `ground="height"` every foothold
/// `sigma z` m below the one before on the scenario's slope (z standard normal, a new one per
/// step); for each sigma `rollouts` seeded rollouts of at most `cap` steps from the cycle
/// (`start`: its (3,) section point, default the cycle's first point).
/// `rollouts_range=(start, stop)` runs only those rollouts of each sigma.
///
/// Returns a dict: `ground`, `sigma`, `rollouts`, `falls`, `steps` (steps tried), `mfpt`, `mfpt_lo`,
/// `mfpt_hi` (95 % or `level` interval; inf when none fell), `rollout_steps` and `rollout_fell`
/// (shape (len(sigma), rollouts in the range); steps -1 when not run), `rollouts_range`,
/// `complete`.
#[pyfunction(name = "mfpt")]
#[pyo3(signature = (scenario, sigmas, /, *, ground = "slope", rollouts = IntArg::of(200), cap = IntArg::of(1000), seed = IntArg::of(1), start = None, rollouts_range = None, level = 0.95, threads = None))]
#[pyo3(
    text_signature = "(scenario, sigmas, /, *, ground='slope', rollouts=200, cap=1000, seed=1, start=None, rollouts_range=None, level=0.95, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_mfpt<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    sigmas: ArrayIn<'py>,
    ground: &str,
    rollouts: IntArg,
    cap: IntArg,
    seed: IntArg,
    start: Option<ArrayIn<'py>>,
    rollouts_range: Option<(IntArg, IntArg)>,
    level: f64,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "mfpt")?;
    let cfg = TerrainConfig {
        ground: ground_arg("ground", ground)?,
        sigmas: f64s("sigmas", &sigmas)?,
        rollouts: rollouts.to_u32("rollouts")?,
        cap: cap.to_u32("cap")?,
        seed: seed.to::<u64>("seed")?,
        level,
    };
    let range = range_arg("rollouts_range", rollouts_range, cfg.rollouts as usize)?;
    let start_pt = start.map(|a| start_arg(&a)).transpose()?;
    let r32 = range.start as u32..range.end as u32;
    let (res, err) = parallel(py, threads, |ctl| -> Result<Vec<Vec<Option<Rollout>>>> {
        let x = start_point(&s, start_pt, ctl)?;
        on_study!(&s, |sc| {
            let st = sc.model().state_from_section(&x);
            terrain::rollouts(sc, &st, &cfg, r32.clone(), ctl).map_err(analysis_err)
        })
    })?;
    let all = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let rows: Vec<terrain::MfptRow> = cfg
        .sigmas
        .iter()
        .zip(&all)
        .map(|(&sg, rs)| terrain::row(sg, &rs.iter().flatten().copied().collect::<Vec<_>>(), level))
        .collect();
    let d = PyDict::new(py);
    d.set_item("ground", cfg.ground.name())?;
    d.set_item("sigma", arr_f(py, cfg.sigmas.clone()))?;
    d.set_item(
        "rollouts",
        arr_i(py, rows.iter().map(|r| i64::from(r.rollouts)).collect()),
    )?;
    d.set_item(
        "falls",
        arr_i(py, rows.iter().map(|r| i64::from(r.falls)).collect()),
    )?;
    d.set_item("steps", arr_i(py, rows.iter().map(|r| r.steps as i64).collect()))?;
    d.set_item("mfpt", arr_f(py, rows.iter().map(|r| r.mfpt.mean).collect()))?;
    d.set_item("mfpt_lo", arr_f(py, rows.iter().map(|r| r.mfpt.lo).collect()))?;
    d.set_item("mfpt_hi", arr_f(py, rows.iter().map(|r| r.mfpt.hi).collect()))?;
    let w = range.len();
    let bad = |e: numpy::ndarray::ShapeError| Error::Value(e.to_string());
    let steps: Vec<i64> = all
        .iter()
        .flatten()
        .map(|r| r.map_or(-1, |r| i64::from(r.steps)))
        .collect();
    let fell: Vec<bool> = all.iter().flatten().map(|r| r.is_some_and(|r| r.fell)).collect();
    d.set_item(
        "rollout_steps",
        Array2::from_shape_vec((all.len(), w), steps)
            .map_err(bad)?
            .into_pyarray(py),
    )?;
    d.set_item(
        "rollout_fell",
        Array2::from_shape_vec((all.len(), w), fell)
            .map_err(bad)?
            .into_pyarray(py),
    )?;
    d.set_item("rollouts_range", (range.start, range.end))?;
    d.set_item("complete", all.iter().flatten().all(Option::is_some))?;
    table_or_raise(py, d, err)
}

/// The mean first-passage time on rough slopes (each step on a slope `phi0 + sigma z`) from the
/// discretised step-to-step Markov chain, to set beside `mfpt`'s Monte Carlo: the chain's
/// state is the post-impact section point and the slope it was struck on, its mesh a grid of
/// `nodes` along the principal axes of a `pilot`-step walk (seeded by `seed`), each node's
/// transitions exact in the slope, landings spread over the mesh by cubic weights.
/// `start`: the (3,) section point the estimate starts from, default the cycle's first point.
///
/// Returns a dict: `sigma`, `lambda2` (the largest eigenvalue of the chain without its fall
/// state: the per-step probability of not falling, metastably), `mfpt` (`1 / (1 - lambda2)`),
/// `mfpt_start` (the expected steps tried from `start`, the falling one included: what `mfpt`
/// estimates), `outside` and `outside_max` (the probability per step of landing outside the
/// mesh's box in the quasi-stationary walk, and its largest over the nodes), `states`,
/// `transitions`, `steps` (steps walked), `pilot_steps` and `pilot_falls` (the pilot walks in
/// rounds of `pilot` steps until it has fallen 50 times, at most 200 000 steps: fewer falls
/// say the mesh may not reach the states the walk falls from), `iterations`, `complete`.
/// `mfpt` and `mfpt_start` are NaN when `lambda2 >= 1`: a fall rate below the mesh's
/// resolution; all three are NaN when the chain's iterations do not settle (20 000 rounds) or
/// its mass goes negative. A chain past 2**26 transitions is a `ValueError` naming `nodes`;
/// `pilot` above 200 000 raises the pilot's cap with it.
#[pyfunction(name = "markov_mfpt")]
#[pyo3(signature = (scenario, sigma, /, *, nodes = (IntArg::of(20), IntArg::of(16), IntArg::of(10), IntArg::of(4)), pilot = IntArg::of(4000), seed = IntArg::of(0), start = None, threads = None))]
#[pyo3(
    text_signature = "(scenario, sigma, /, *, nodes=(20, 16, 10, 4), pilot=4000, seed=0, start=None, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_markov_mfpt<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    sigma: f64,
    nodes: (IntArg, IntArg, IntArg, IntArg),
    pilot: IntArg,
    seed: IntArg,
    start: Option<ArrayIn<'py>>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "markov_mfpt")?;
    let cfg = markov_config(sigma, &nodes, &pilot, &seed)?;
    let start_pt = start.map(|a| start_arg(&a)).transpose()?;
    let (res, err) = parallel(py, threads, |ctl| -> Result<markov::MarkovMfpt> {
        let x = start_point(&s, start_pt, ctl)?;
        on_study!(&s, |sc| {
            let st = sc.model().state_from_section(&x);
            markov::markov_mfpt(sc, &st, &cfg, ctl).map_err(analysis_err)
        })
    })?;
    let m = match res {
        Ok(m) => m,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    table_or_raise(py, markov_dict(py, sigma, &m)?, err)
}

/// The dict of `markov_mfpt` and `markov_estimate`.
fn markov_dict<'py>(py: Python<'py>, sigma: f64, m: &markov::MarkovMfpt) -> Result<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("sigma", sigma)?;
    d.set_item("lambda2", m.lambda2)?;
    d.set_item("mfpt", m.mfpt)?;
    d.set_item("mfpt_start", m.mfpt_start)?;
    d.set_item("outside", m.outside)?;
    d.set_item("outside_max", m.outside_max)?;
    d.set_item("states", m.states)?;
    d.set_item("transitions", m.transitions)?;
    d.set_item("steps", m.steps)?;
    d.set_item("pilot_steps", m.pilot_steps)?;
    d.set_item("pilot_falls", m.pilot_falls)?;
    d.set_item("iterations", m.iterations)?;
    d.set_item("complete", m.complete)?;
    Ok(d)
}

/// The settings of `markov_mfpt`'s arguments, checked.
fn markov_config(
    sigma: f64,
    nodes: &(IntArg, IntArg, IntArg, IntArg),
    pilot: &IntArg,
    seed: &IntArg,
) -> Result<MarkovConfig> {
    let n = |v: &IntArg| v.to::<usize>("nodes");
    let cfg = MarkovConfig {
        sigma,
        nodes: [n(&nodes.0)?, n(&nodes.1)?, n(&nodes.2)?, n(&nodes.3)?],
        pilot: pilot.to_u32("pilot")?,
        seed: seed.to::<u64>("seed")?,
        ..MarkovConfig::default()
    };
    // The pilot's cap is not an argument here: a longer `pilot` raises it rather than being
    // refused in the name of a setting the caller cannot see.
    let cfg = MarkovConfig {
        pilot_max: cfg.pilot_max.max(cfg.pilot),
        ..cfg
    };
    cfg.validate().map_err(analysis_err)?;
    Ok(cfg)
}

/// The first part of `markov_mfpt`, for a cluster (`ecc.dask.markov_mfpt`): the pilot walk and
/// the mesh around its cloud, as numbers that carry it exactly to other processes.
///
/// Returns a dict: `plan` (41,) (for `markov_rows` and `markov_estimate`, as it is), `start`
/// (3,) (the section point the rows start from: `start`, or the cycle's first point),
/// `sigma`, `nodes`, `states` (the chain has `states + 1` rows: the mesh nodes and the start),
/// `pilot_steps`, `pilot_falls`, `complete` (false when stopped: no plan).
#[pyfunction(name = "markov_plan")]
#[pyo3(signature = (scenario, sigma, /, *, nodes = (IntArg::of(20), IntArg::of(16), IntArg::of(10), IntArg::of(4)), pilot = IntArg::of(4000), seed = IntArg::of(0), start = None, threads = None))]
#[pyo3(
    text_signature = "(scenario, sigma, /, *, nodes=(20, 16, 10, 4), pilot=4000, seed=0, start=None, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_markov_plan<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    sigma: f64,
    nodes: (IntArg, IntArg, IntArg, IntArg),
    pilot: IntArg,
    seed: IntArg,
    start: Option<ArrayIn<'py>>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "markov_plan")?;
    let cfg = markov_config(sigma, &nodes, &pilot, &seed)?;
    let start_pt = start.map(|a| start_arg(&a)).transpose()?;
    let (res, err) = parallel(
        py,
        threads,
        |ctl| -> Result<(SectionPoint, Option<markov::MarkovPlan>)> {
            let x = start_point(&s, start_pt, ctl)?;
            on_study!(&s, |sc| {
                let st = sc.model().state_from_section(&x);
                markov::plan(sc, &st, &cfg, ctl)
                    .map(|p| (x, p))
                    .map_err(analysis_err)
            })
        },
    )?;
    let (x, plan) = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let d = PyDict::new(py);
    d.set_item(
        "plan",
        arr_f(
            py,
            plan.as_ref()
                .map_or_else(Vec::new, markov::MarkovPlan::to_numbers),
        ),
    )?;
    d.set_item("start", arr_f(py, vec![x[0], x[1], x[2]]))?;
    d.set_item("sigma", sigma)?;
    d.set_item("nodes", (cfg.nodes[0], cfg.nodes[1], cfg.nodes[2], cfg.nodes[3]))?;
    d.set_item("states", plan.as_ref().map_or(0, markov::MarkovPlan::states))?;
    d.set_item("pilot_steps", plan.as_ref().map_or(0, |p| p.pilot_steps))?;
    d.set_item("pilot_falls", plan.as_ref().map_or(0, |p| p.pilot_falls))?;
    d.set_item("complete", plan.is_some())?;
    table_or_raise(py, d, err)
}

fn plan_arg(a: &ArrayIn<'_>) -> Result<markov::MarkovPlan> {
    let v = a.as_array();
    if v.ndim() != 1 {
        return Err(Error::Value(
            "`plan` must be the 1-D array of markov_plan(...)[\"plan\"]".into(),
        ));
    }
    let v: Vec<f64> = v.iter().copied().collect();
    markov::MarkovPlan::from_numbers(&v).map_err(analysis_err)
}

/// Rows `rows=(start, stop)` of the chain of `plan` (`markov_plan`), default all
/// `states + 1` of them, in parallel on the worker: row `i < states` is mesh node `i`'s, row
/// `states` the start's own. Each row is the same whatever the range it is computed in.
/// `start` is the plan's (`markov_plan(...)["start"]`).
///
/// Returns a dict: `rows` (the range), the rows in compressed form: `indptr` (m + 1,) int,
/// `columns` (nnz,) int and `probabilities` (nnz,) (row `k`'s entries at
/// `indptr[k]:indptr[k + 1]`), `outside` (m,) and `steps` (m,) int; `complete` (false when
/// stopped: then nothing).
#[pyfunction(name = "markov_rows")]
#[pyo3(signature = (scenario, plan, start, /, *, rows = None, threads = None))]
#[pyo3(text_signature = "(scenario, plan, start, /, *, rows=None, threads=None)")]
pub fn py_markov_rows<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    plan: ArrayIn<'py>,
    start: ArrayIn<'py>,
    rows: Option<(IntArg, IntArg)>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "markov_rows")?;
    let plan = plan_arg(&plan)?;
    let x = start_arg(&start)?;
    let range = range_arg("rows", rows, plan.states() + 1)?;
    let cfg = MarkovConfig {
        sigma: plan.sigma,
        nodes: plan.nodes(),
        ..MarkovConfig::default()
    };
    let r = range.clone();
    let (res, err) = parallel(py, threads, |ctl| -> Result<Option<Vec<markov::Row>>> {
        on_study!(&s, |sc| {
            let st = sc.model().state_from_section(&x);
            markov::chain_rows(sc, &st, &plan, &cfg, r, ctl).map_err(analysis_err)
        })
    })?;
    let got = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let all = got.unwrap_or_default();
    let mut indptr = Vec::with_capacity(all.len() + 1);
    indptr.push(0i64);
    let nnz: usize = all.iter().map(|r| r.entries.len()).sum();
    let (mut cols, mut probs) = (Vec::with_capacity(nnz), Vec::with_capacity(nnz));
    for r in &all {
        for &(c, p) in &r.entries {
            cols.push(i64::from(c));
            probs.push(p);
        }
        indptr.push(cols.len() as i64);
    }
    let d = PyDict::new(py);
    d.set_item("rows", (range.start, range.end))?;
    d.set_item("indptr", arr_i(py, indptr))?;
    d.set_item("columns", arr_i(py, cols))?;
    d.set_item("probabilities", arr_f(py, probs))?;
    d.set_item("outside", arr_f(py, all.iter().map(|r| r.outside).collect()))?;
    d.set_item("steps", arr_i(py, all.iter().map(|r| r.steps as i64).collect()))?;
    d.set_item("complete", all.len() == range.len())?;
    table_or_raise(py, d, err)
}

/// The last part of `markov_mfpt`: its estimates from the `plan` (`markov_plan`) and all the
/// chain's rows in the compressed form of `markov_rows` (`states + 1` rows, in order). Serial;
/// answers Ctrl-C every iteration. The same dict as `markov_mfpt`, bit for bit when the rows
/// are the same.
#[pyfunction(name = "markov_estimate")]
#[pyo3(signature = (plan, indptr, columns, probabilities, outside, steps, /))]
#[pyo3(text_signature = "(plan, indptr, columns, probabilities, outside, steps, /)")]
pub fn py_markov_estimate<'py>(
    py: Python<'py>,
    plan: ArrayIn<'py>,
    indptr: PyArrayLike1<'py, i64, AllowTypeChange>,
    columns: PyArrayLike1<'py, i64, AllowTypeChange>,
    probabilities: ArrayIn<'py>,
    outside: ArrayIn<'py>,
    steps: PyArrayLike1<'py, i64, AllowTypeChange>,
) -> Result<Bound<'py, PyDict>> {
    let plan = plan_arg(&plan)?;
    let (indptr, columns, steps) = (indptr.as_array(), columns.as_array(), steps.as_array());
    let probs: Vec<f64> = probabilities.as_array().iter().copied().collect();
    let outside: Vec<f64> = outside.as_array().iter().copied().collect();
    let m = outside.len();
    let bad = |why: &str| Error::Value(format!("markov_estimate: {why}"));
    if indptr.len() != m + 1 || steps.len() != m {
        return Err(bad(
            "`indptr` has one more entry than `outside` and `steps` have rows",
        ));
    }
    if columns.len() != probs.len() || indptr[0] != 0 || indptr[m] != columns.len() as i64 {
        return Err(bad(
            "`indptr` runs from 0 to the number of `columns` and `probabilities`",
        ));
    }
    let mut rows = Vec::with_capacity(m);
    for k in 0..m {
        let (a, b) = (indptr[k], indptr[k + 1]);
        if a > b || steps[k] < 0 {
            return Err(bad("`indptr` never decreases and `steps` are not negative"));
        }
        let (a, b) = (a as usize, b as usize);
        let mut entries = Vec::with_capacity(b - a);
        for j in a..b {
            let c = u32::try_from(columns[j]).map_err(|_| bad("`columns` are row numbers of the mesh"))?;
            entries.push((c, probs[j]));
        }
        rows.push(markov::Row {
            entries,
            outside: outside[k],
            steps: steps[k] as u64,
        });
    }
    let sigma = plan.sigma;
    let (res, err) = parallel(py, None, |ctl| {
        markov::estimate(&plan, rows, ctl).map_err(analysis_err)
    })?;
    let m = match res {
        Ok(m) => m,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    table_or_raise(py, markov_dict(py, sigma, &m)?, err)
}

/// The MFPT estimate from `falls` falls in `steps` steps tried (the censored geometric mean and
/// its exact `level` interval): `(mfpt, lo, hi)`, inf when `falls` is 0.
#[pyfunction(name = "mfpt_estimate")]
#[pyo3(signature = (falls, steps, /, level = 0.95))]
#[pyo3(text_signature = "(falls, steps, /, level=0.95)")]
pub fn py_mfpt_estimate(falls: IntArg, steps: IntArg, level: f64) -> Result<(f64, f64, f64)> {
    if !(level > 0.0 && level < 1.0) {
        return Err(Error::Value("`level` must lie in (0, 1)".into()));
    }
    let m = stats::mfpt(falls.to::<u64>("falls")?, steps.to::<u64>("steps")?, level);
    Ok((m.mean, m.lo, m.hi))
}

/// A design map over `x_param` = `xs` × `y_param` = `ys`: per cell the period-1 fixed point
/// (continued along each row), its stability, one step on the cycle for torques, ZMP range and
/// cost of transport, and with `mfpt_sigma` the MFPT at that roughness (of `mfpt_ground`: `slope`, rad, or `height`, m). `rows=(start, stop)`
/// computes only those y rows.
///
/// Returns a dict: `x`, `y` (per cell, y outer), `status` (tuple: `gait`, `unstable`,
/// `not_walking`, `no_fixed_point`, `invalid`, `not_computed`), `why`, `speed`, `period`,
/// `length`, `spectral_radius`, `max_abs_u1`, `max_abs_u2`, `zmp_min`, `zmp_max`,
/// `cost_of_transport`, `mfpt` (NaN where not computed), `rows`, `complete`.
#[pyfunction(name = "design_map")]
#[pyo3(signature = (scenario, x_param, xs, y_param, ys, /, *, warmup = IntArg::of(20), mfpt_sigma = None, mfpt_ground = "slope", rollouts = IntArg::of(50), cap = IntArg::of(500), seed = IntArg::of(1), rows = None, threads = None))]
#[pyo3(
    text_signature = "(scenario, x_param, xs, y_param, ys, /, *, warmup=20, mfpt_sigma=None, mfpt_ground='slope', rollouts=50, cap=500, seed=1, rows=None, threads=None)"
)]
#[allow(clippy::too_many_arguments)]
pub fn py_design_map<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    x_param: &str,
    xs: ArrayIn<'py>,
    y_param: &str,
    ys: ArrayIn<'py>,
    warmup: IntArg,
    mfpt_sigma: Option<f64>,
    mfpt_ground: &str,
    rollouts: IntArg,
    cap: IntArg,
    seed: IntArg,
    rows: Option<(IntArg, IntArg)>,
    threads: Option<IntArg>,
) -> Result<Bound<'py, PyDict>> {
    let s = study_arg(scenario, "design_map")?;
    let cfg = DesignConfig {
        px: x_param.into(),
        xs: f64s("xs", &xs)?,
        py: y_param.into(),
        ys: f64s("ys", &ys)?,
        warmup: warmup.to_u32("warmup")?,
        poincare: PoincareConfig::default(),
        gait: GaitCriteria::default(),
        mfpt: match mfpt_sigma {
            Some(sigma) => Some(MfptAt {
                ground: ground_arg("mfpt_ground", mfpt_ground)?,
                sigma,
                rollouts: rollouts.to_u32("rollouts")?,
                cap: cap.to_u32("cap")?,
                seed: seed.to::<u64>("seed")?,
            }),
            None => None,
        },
    };
    let range = range_arg("rows", rows, cfg.ys.len())?;
    let (res, err) = parallel(py, threads, |ctl| {
        on_study!(&s, |x| design::rows(x, &cfg, range.clone(), ctl)
            .map_err(analysis_err))
    })?;
    let cells = match res {
        Ok(v) => v,
        Err(e) => return Err(err.map_or(e, Error::Py)),
    };
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&design::Cell) -> f64| arr_f(py, cells.iter().map(f).collect());
    d.set_item("x", col(&|c| c.x))?;
    d.set_item("y", col(&|c| c.y))?;
    d.set_item("status", PyTuple::new(py, cells.iter().map(|c| c.status.name()))?)?;
    d.set_item("why", PyTuple::new(py, cells.iter().map(|c| c.status.why()))?)?;
    d.set_item("speed", col(&|c| c.metrics.speed))?;
    d.set_item("period", col(&|c| c.metrics.period))?;
    d.set_item("length", col(&|c| c.metrics.length))?;
    d.set_item("spectral_radius", col(&|c| c.metrics.spectral_radius))?;
    d.set_item("max_abs_u1", col(&|c| c.metrics.max_abs_u1))?;
    d.set_item("max_abs_u2", col(&|c| c.metrics.max_abs_u2))?;
    d.set_item("zmp_min", col(&|c| c.metrics.zmp[0]))?;
    d.set_item("zmp_max", col(&|c| c.metrics.zmp[1]))?;
    d.set_item("cost_of_transport", col(&|c| c.metrics.cost_of_transport))?;
    d.set_item("mfpt", col(&|c| c.metrics.mfpt))?;
    d.set_item("rows", (range.start, range.end))?;
    d.set_item(
        "complete",
        cells.iter().all(|c| c.status != design::CellStatus::NotComputed),
    )?;
    table_or_raise(py, d, err)
}
