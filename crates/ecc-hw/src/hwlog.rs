//! The loop's MCAP log, written by its own thread.
//!
//! The 1 ms loop must never wait for a disk, so it hands each [`TickRecord`] to a bounded
//! channel with `try_send` (a full channel drops the record and counts it) and this thread
//! turns them into the simulator's schemas ([`ecc_sim::log`]: `/joint_state`, `/torque`,
//! `/energy`, `/contact`, the `/walker` stick figure) plus the hardware channels.
//!
//! The `/walker` scene's entity `walker` is what the controller believes, with feet
//! ([`ecc_sim::log::Feet`]): the stance foot assumed flat, the swing foot at its measured angle
//! (`WalkerSample::swing_foot`), both of the walker's sole ([`LogScene::sole`]). On the virtual
//! robot a second entity, `robot_truth` (muted colours), draws the robot's ground truth from its
//! truth tap ([`crate::virtual_robot::tap`], [`LogScene::truth`]) every 20 ms: the legs and both
//! feet at their true angles — a rolling stance foot shows there, tilted about its edge, next to
//! the flat foot the controller assumes.
//!
//!
//! | topic | content |
//! |---|---|
//! | `/loop` | `period_us`, `compute_us`, `skipped`, `fresh` (bit mask) per tick |
//! | `/reference` | the VIM's `theta_d`, `dtheta_d`, `u_vim` per tick |
//! | `/motors` | joint positions `q`, commanded torques `tau`, `stance` leg per tick |
//! | `/hw_events` | heel strikes detected from the encoders, faults |
//! | `/faults` | on every tick where something went wrong: `stale` joints and `motor_fault` joints (bit masks), the `bus_error` kind, new `corrupt_frames`, the walker's safety stop; totals by kind in `/loop_report`'s `faults` |
//! | `/loop_report` | the run's summary (timing percentiles, stop reason), once at the end |
//! | `/virtual_robot` | the virtual robot only, every 10 ms of plant time ([`VIRTUAL_ROBOT_SCHEMA`]): its ground truth ([`FootSample`]) — `stance` leg, absolute foot angles `psi` (`[A, B]`, and `stance_psi`, `swing_psi`), `stance_flat`, the `zmp` along the stance sole and the rolling `pivot` (`null` when undefined / flat), leg angles `theta`, `hip` and `stance_foot` positions, `steps`, plant time `t_plant`, `mono_ns`, `seq` and the tap's `dropped` count; stamped on the log's time base |
//!
//! The metadata record `ecc.params` carries the walker's sole (`sole.heel`, `sole.toe`,
//! `sole.margin`, m) and torque limits (`torque_max`, `[hip, ankle_a, ankle_b]` in N·m), and on
//! the virtual robot its feet (`feet.heel`, `feet.toe`, m; `feet.contact`) and the tap's period
//! (`truth_every`, s); see `app::wiring`.
//!
//! The path follows the rule of [`ecc_sim::output`], checked before any device opens
//! ([`check_path`]): a new name or a regular file appears only when complete (a temporary file
//! next to it, renamed at the end and removed on any error, so a failed run never leaves a
//! half-written log behind); a character device or FIFO is written through, never replaced; a
//! directory or a missing directory is refused up front.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use ecc_core::contact::contact;
use ecc_core::model::compass::CompassModel;
use ecc_sim::log::{
    write_log, Feet, FigureStyle, LogError, LogMeta, LogOptions, McapLogger, SampleRecord, Tee,
};
use ecc_sim::output::OutputPath;
use serde_json::json;

use crate::runner::{LoopReport, TickRecord};
use crate::virtual_robot::FootSample;
use crate::walker::SoleConfig;

/// The `/virtual_robot` channel's topic.
pub const VIRTUAL_ROBOT_TOPIC: &str = "/virtual_robot";
/// The entity id of the virtual robot's ground truth in the `/walker` scene.
pub const ROBOT_TRUTH_ENTITY: &str = "robot_truth";
/// Draw the `robot_truth` figure on every n-th truth sample (20 ms at the tap's 10 ms).
const TRUTH_FIGURE_EVERY: u64 = 2;

/// What the log knows of the feet, for the `/walker` scene and `/virtual_robot`, and where else
/// its messages go.
#[derive(Default)]
pub struct LogScene {
    /// The walker's sole: the feet of the controller's own figure.
    pub sole: SoleConfig,
    /// On the virtual robot: its truth tap.
    pub truth: Option<TruthTap>,
    /// The live view: every message of the log, handed over as it is written, on this thread
    /// ([`ecc_sim::log::live`]).
    pub live: Option<Box<dyn Tee>>,
}

impl std::fmt::Debug for LogScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LogScene")
            .field("sole", &self.sole)
            .field("truth", &self.truth)
            .field("live", &self.live.is_some())
            .finish()
    }
}

/// The virtual robot's truth tap as the log reads it.
#[derive(Debug)]
pub struct TruthTap {
    /// The tap ([`crate::virtual_robot::VirtualRobotHandle::take_truth_tap`]).
    pub rx: Receiver<FootSample>,
    /// The robot's sole behind the ankle, m.
    pub heel: f64,
    /// The robot's sole ahead of the ankle, m.
    pub toe: f64,
}

/// The JSON Schema of `/virtual_robot`.
pub fn virtual_robot_schema() -> serde_json::Value {
    let num = json!({"type": "number"});
    let opt = json!({"type": ["number", "null"]});
    let pair = json!({"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2});
    let int = json!({"type": "integer", "minimum": 0});
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": VIRTUAL_ROBOT_SCHEMA,
        "description": "The virtual robot's ground truth (its truth tap), every 10 ms of plant time",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "log time base: the walker's time, s"},
            "t_plant": {"type": "number", "description": "plant time since the release, s"},
            "mono_ns": int, "seq": int,
            "stance": {"type": "string", "enum": ["A", "B"]},
            "psi": {"description": "absolute foot angles [A, B], rad (flat: phi)", "type": "array",
                    "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
            "stance_psi": num, "swing_psi": num,
            "stance_flat": {"type": "boolean"},
            "zmp": opt, "pivot": opt,
            "theta": pair.clone(), "hip": pair.clone(), "stance_foot": pair,
            "steps": int, "dropped": int
        },
        "required": ["t", "t_plant", "mono_ns", "seq", "stance", "psi", "stance_psi", "swing_psi",
                     "stance_flat", "zmp", "pivot", "theta", "hip", "stance_foot", "steps", "dropped"]
    })
}

/// The schema name of `/virtual_robot`.
pub const VIRTUAL_ROBOT_SCHEMA: &str = "ecc.VirtualRobot";

/// Records the channel holds before the loop starts dropping (4 s at 1 kHz).
pub const CHANNEL_CAPACITY: usize = 4096;

// Records travel by value: boxing them would allocate on every tick of the real-time loop.
#[allow(clippy::large_enum_variant)]
enum Msg {
    Tick(TickRecord),
    Report(serde_json::Value),
}

/// What the log thread wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct LogStats {
    /// The log's path.
    pub path: PathBuf,
    /// Ticks written.
    pub samples: u64,
    /// Ticks the loop dropped because the channel was full.
    pub dropped: u64,
}

/// A running log thread.
pub struct LogThread {
    tx: Option<SyncSender<Msg>>,
    handle: Option<JoinHandle<Result<u64, LogError>>>,
    dropped: Arc<AtomicU64>,
    path: PathBuf,
}

/// Decides, before any device opens, whether a log can be written at `path` (see
/// [`ecc_sim::output::OutputPath::check`]).
///
/// # Errors
/// [`LogError::InvalidPath`] for a path without a file name; [`LogError::Io`] naming the path
/// and the reason for a directory, a missing directory, a block device or an unwritable place.
pub fn check_path(path: &Path) -> Result<OutputPath, LogError> {
    Ok(OutputPath::check(path)?)
}

impl LogThread {
    /// Starts writing `path`. Fails at once — before any motor is enabled — when the path is
    /// refused ([`check_path`]).
    ///
    /// # Errors
    /// As [`check_path`].
    pub fn spawn(path: &Path, meta: LogMeta, model: CompassModel) -> Result<Self, LogError> {
        Self::spawn_with(path, meta, model, LogScene::default())
    }

    /// [`Self::spawn`] with the feet to draw and, on the virtual robot, its truth tap.
    ///
    /// # Errors
    /// As [`check_path`].
    pub fn spawn_with(
        path: &Path,
        meta: LogMeta,
        model: CompassModel,
        scene: LogScene,
    ) -> Result<Self, LogError> {
        let out = check_path(path)?;
        let (tx, rx) = sync_channel(CHANNEL_CAPACITY);
        let start_time_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0);
        let opts = LogOptions {
            start_time_ns,
            scene_every: 20,
            ..Default::default()
        };
        let handle = std::thread::Builder::new()
            .name("ecc-log".into())
            // The file is opened here, not before the thread: a FIFO waits for its reader, which
            // must not hold up the loop.
            .spawn(move || {
                let mut scene = scene;
                write_log(&out, &meta, Some(&model), opts, |log| {
                    if let Some(tee) = scene.live.take() {
                        log.set_tee(tee);
                    }
                    drain(log, &model, rx, scene)
                })
            })
            .map_err(|source| LogError::Io {
                op: "start the log thread for",
                path: path.to_path_buf(),
                source,
            })?;
        Ok(Self {
            tx: Some(tx),
            handle: Some(handle),
            dropped: Arc::new(AtomicU64::new(0)),
            path: path.to_path_buf(),
        })
    }

    /// Hands a record to the thread without blocking; counts it as dropped when the channel is
    /// full (or the thread has died).
    pub fn send(&self, r: &TickRecord) {
        if let Some(tx) = &self.tx {
            match tx.try_send(Msg::Tick(*r)) {
                Ok(()) => {}
                Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                    self.dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Writes the report, closes the file and waits for the thread.
    ///
    /// # Errors
    /// The thread's [`LogError`] (the log then does not exist at its path).
    pub fn finish(mut self, report: &LoopReport) -> Result<LogStats, LogError> {
        let dropped = self.dropped.load(Ordering::Relaxed);
        if let Some(tx) = self.tx.take() {
            // Blocking is fine now: the loop is over.
            let _ = tx.send(Msg::Report(report_json(report, dropped)));
        }
        let samples = match self.handle.take().map(JoinHandle::join) {
            Some(Ok(r)) => r?,
            Some(Err(_)) | None => return Err(LogError::InvalidInput("the log thread panicked")),
        };
        Ok(LogStats {
            path: self.path.clone(),
            samples,
            dropped,
        })
    }
}

impl Drop for LogThread {
    fn drop(&mut self) {
        // Closing the channel ends the thread, which completes the file.
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Maps the robot's monotonic time onto the log's: the first tick's `(t, mono_ns)`.
#[derive(Debug, Clone, Copy)]
struct TimeBase {
    t: f64,
    mono_ns: u64,
}

impl TimeBase {
    fn t(&self, mono_ns: u64) -> f64 {
        self.t + (mono_ns as f64 - self.mono_ns as f64) * 1e-9
    }
}

/// Writes every truth sample waiting in the tap: `/virtual_robot`, and the `robot_truth` figure.
fn drain_truth<W: std::io::Write + std::io::Seek>(
    log: &mut McapLogger<W>,
    tap: &TruthTap,
    base: TimeBase,
) -> Result<(), LogError> {
    loop {
        let f = match tap.rx.try_recv() {
            Ok(f) => f,
            Err(TryRecvError::Empty | TryRecvError::Disconnected) => return Ok(()),
        };
        let t = base.t(f.mono_ns);
        let pivot = if f.stance_flat { None } else { f.zmp };
        log.log_json(
            VIRTUAL_ROBOT_TOPIC,
            t,
            &json!({"t": t, "t_plant": f.t, "mono_ns": f.mono_ns, "seq": f.seq,
                    "stance": f.stance.name(), "psi": f.psi, "stance_psi": f.stance_psi(),
                    "swing_psi": f.swing_psi(), "stance_flat": f.stance_flat, "zmp": f.zmp,
                    "pivot": pivot, "theta": f.theta, "hip": f.hip, "stance_foot": f.stance_foot,
                    "steps": f.steps, "dropped": f.dropped}),
        )?;
        if f.seq % TRUTH_FIGURE_EVERY == 0 {
            let s = SampleRecord {
                t,
                theta: f.theta,
                zmp: f.zmp,
                stance_foot: f.stance_foot,
                step: f.steps,
                feet: Some(Feet {
                    psi: [f.stance_psi(), f.swing_psi()],
                    heel: tap.heel,
                    toe: tap.toe,
                    pivot,
                }),
                ..SampleRecord::default()
            };
            log.log_figure(&s, ROBOT_TRUTH_ENTITY, FigureStyle::Muted)?;
        }
    }
}

fn drain<W: std::io::Write + std::io::Seek>(
    log: &mut McapLogger<W>,
    model: &CompassModel,
    rx: Receiver<Msg>,
    scene: LogScene,
) -> Result<u64, LogError> {
    let mut n = 0;
    let phi = model.params().phi;
    let (sp, cp) = (phi.sin(), phi.cos());
    let sole = scene.sole;
    let mut base: Option<TimeBase> = None;
    if scene.truth.is_some() {
        log.register_json(VIRTUAL_ROBOT_TOPIC, VIRTUAL_ROBOT_SCHEMA, &virtual_robot_schema())?;
    }
    for msg in rx {
        if let (Some(tap), Some(b)) = (&scene.truth, base) {
            drain_truth(log, tap, b)?;
        }
        match msg {
            Msg::Tick(r) => {
                let s = &r.sample;
                base.get_or_insert(TimeBase {
                    t: s.t,
                    mono_ns: r.mono_ns,
                });
                let c = contact(model, &s.x, &s.u);
                log.log_sample(&SampleRecord {
                    t: s.t,
                    theta: [s.x.theta[0], s.x.theta[1]],
                    dtheta: [s.x.dtheta[0], s.x.dtheta[1]],
                    u: [s.u[0], s.u[1]],
                    status: s.status,
                    energy: model.energy(&s.x),
                    virtual_energy: model.virtual_energy(&s.x),
                    zmp: c.zmp,
                    r_n: c.reaction.r_n,
                    r_t: c.reaction.r_t,
                    // Along the surface from the start.
                    stance_foot: [r.distance * cp, -r.distance * sp],
                    mode: s.mode,
                    step: s.steps,
                    // What the controller believes: the stance foot flat, the swing foot at
                    // its measured angle.
                    feet: Some(Feet {
                        psi: [phi, s.swing_foot],
                        heel: sole.heel,
                        toe: sole.toe,
                        pivot: None,
                    }),
                })?;
                log.log_json(
                    "/loop",
                    s.t,
                    &json!({"period_us": r.period_us, "compute_us": r.compute_us,
                            "skipped": r.skipped, "fresh": r.fresh.0}),
                )?;
                log.log_json(
                    "/reference",
                    s.t,
                    &json!({"theta_d": [s.reference.theta[0], s.reference.theta[1]],
                            "dtheta_d": [s.reference.dtheta[0], s.reference.dtheta[1]],
                            "u_vim": [s.u_vim[0], s.u_vim[1]]}),
                )?;
                log.log_json(
                    "/motors",
                    s.t,
                    &json!({"q": r.q, "tau": s.tau, "swing_foot": s.swing_foot,
                            "stance": s.stance.name(), "clamped": s.clamped}),
                )?;
                if !r.faults.is_empty() {
                    let f = &r.faults;
                    log.log_json(
                        "/faults",
                        s.t,
                        &json!({"stale": f.stale.0, "motor_fault": f.motor_fault.0,
                                "bus_error": f.bus_error.map(|k| k.name()),
                                "corrupt_frames": f.corrupt_frames,
                                "walker": f.walker.map(|w| w.to_string())}),
                    )?;
                }
                if s.heel_strike {
                    log.log_json(
                        "/hw_events",
                        s.t,
                        &json!({"kind": "heel_strike", "step": s.steps, "stance": s.stance.name(),
                                "description": format!("heel strike {} detected from the encoders", s.steps)}),
                    )?;
                }
                n += 1;
            }
            Msg::Report(v) => {
                if let (Some(tap), Some(b)) = (&scene.truth, base) {
                    drain_truth(log, tap, b)?;
                }
                let t = v.get("elapsed").and_then(|x| x.as_f64()).unwrap_or(0.0);
                if let Some(stop) = v.get("stop").and_then(|x| x.as_str()) {
                    log.log_json(
                        "/hw_events",
                        t,
                        &json!({"kind": "stop", "step": v.get("steps").cloned().unwrap_or(json!(0)),
                                "stance": "", "description": stop}),
                    )?;
                }
                log.log_json("/loop_report", t, &v)?;
            }
        }
    }
    Ok(n)
}

/// The report as JSON (the `/loop_report` message and `--json` output).
pub fn report_json(r: &LoopReport, dropped: u64) -> serde_json::Value {
    json!({
        "stop": r.stop_message(),
        "normal_stop": r.stop.is_normal(),
        "ticks": r.ticks,
        "elapsed": r.elapsed,
        "steps": r.steps,
        "distance": r.distance,
        "speed": r.speed(),
        "period": r.period,
        "wake": r.wake,
        "wake_histogram_us": r.wake_histogram,
        "compute": r.compute,
        "overruns": r.overruns,
        "skipped": r.skipped,
        "stale_ticks": r.stale_ticks,
        "bus_errors": r.bus_errors,
        "clamped_ticks": r.clamped_ticks,
        "faults": r.faults,
        "ranges": r.ranges,
        "log_dropped": dropped,
        "sched_fifo": r.rt.fifo_priority,
        "mlocked": r.rt.mlocked,
        "cpu": r.rt.cpu,
        "rt_warnings": r.rt.warnings,
        "disable_error": r.disable_error,
    })
}
