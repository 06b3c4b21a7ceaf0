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
//! | `/hw_events` | heel strikes detected from the encoders, and the stop (why the loop ended) |
//! | `/faults` | on every tick where something went wrong: `stale` joints and `motor_fault` joints (bit masks), the `bus_error` kind, new `corrupt_frames`, the walker's safety stop; totals by kind in `/loop_report`'s `faults` |
//! | `/loop_report` | the run's summary (timing percentiles, stop reason), once at the end |
//! | `/virtual_robot` | the virtual robot only, every 10 ms of plant time ([`VIRTUAL_ROBOT_SCHEMA`], [`virtual_robot_schema`]): its ground truth ([`FootSample`]) — `stance` leg, absolute foot angles `psi` (`[A, B]`, and `stance_psi`, `swing_psi`), `stance_flat`, the `zmp` along the stance sole and the rolling `pivot` (`null` when undefined / flat), leg angles `theta`, `hip` and `stance_foot` positions, `steps`, plant time `t_plant`, `mono_ns`, `seq` and the tap's `dropped` count; stamped on the log's time base |
//!
//! Their JSON Schemas ([`hardware_schemas`]) are registered when the log opens, before the first
//! tick, so that a live view declares every channel before a viewer connects
//! ([`log_channels`]).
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
use ecc_sim::log::schema::{
    array_of, boolean as flag, integer as int, integers as ints, number as num, numbers as nums, object,
    string as text,
};
use ecc_sim::log::{
    write_log, ChannelSpec, Feet, FigureStyle, LogError, LogMeta, LogOptions, McapLogger, SampleRecord, Tee,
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

// The hardware channels' JSON Schemas follow the simulator's convention (`ecc_sim::log::schema`):
// every object has `properties`, every array typed `items`, no type unions (Foxglove's reader
// takes none); a number that may be undefined is written `null` and says so in its description.

/// The JSON Schema of `/virtual_robot`.
pub fn virtual_robot_schema() -> serde_json::Value {
    let leg_pair = |d: &str| nums(2, d);
    object(
        VIRTUAL_ROBOT_SCHEMA,
        "The virtual robot's ground truth (its truth tap), every 10 ms of plant time",
        vec![
            ("t", num("log time base: the walker's time, s")),
            ("t_plant", num("plant time since the release, s")),
            ("mono_ns", int("CLOCK_MONOTONIC of the sample, ns")),
            ("seq", int("sample number")),
            (
                "stance",
                json!({"type": "string", "enum": ["A", "B"], "description": "stance leg"}),
            ),
            ("psi", nums(2, "absolute foot angles [A, B], rad (flat: phi)")),
            ("stance_psi", num("the stance foot's absolute angle, rad")),
            ("swing_psi", num("the swing foot's absolute angle, rad")),
            ("stance_flat", flag("the stance sole flat on the ground")),
            (
                "zmp",
                num("ZMP along the stance sole from the ankle, m; null when undefined"),
            ),
            (
                "pivot",
                num("the edge the stance foot rolls about, m from the ankle; null when flat"),
            ),
            ("theta", leg_pair("leg angles [theta1, theta2], rad")),
            ("hip", leg_pair("hip position [x, y], m")),
            ("stance_foot", leg_pair("stance ankle position [x, y], m")),
            ("steps", int("heel strikes so far")),
            ("dropped", int("samples the tap dropped")),
        ],
        &[],
    )
}

fn latency_schema(d: &str) -> serde_json::Value {
    object(
        "",
        d,
        vec![
            ("count", int("samples")),
            ("min_us", num("smallest, us")),
            ("mean_us", num("mean, us")),
            ("p50_us", num("median, us (1 us bins)")),
            ("p99_us", num("99th percentile, us")),
            ("p999_us", num("99.9th percentile, us")),
            ("max_us", num("largest, us")),
        ],
        &[],
    )
}

/// The schemas of the channels the log thread writes besides the simulator's and
/// `/virtual_robot`: `(topic, schema name, JSON Schema)`. Declared when the log opens, so that a
/// live view knows every channel before its first client connects (`ecc_sim::log::live`).
pub fn hardware_schemas() -> Vec<(&'static str, &'static str, serde_json::Value)> {
    let bus_kinds = [
        "timeout",
        "disconnected",
        "corrupt",
        "motor_fault",
        "invalid_command",
        "config",
        "other",
    ];
    let bus: Vec<(&str, serde_json::Value)> = bus_kinds
        .iter()
        .map(|k| (*k, int("failed reads and writes")))
        .collect();
    vec![
        (
            "/loop",
            "ecc.loop",
            object(
                "ecc.loop",
                "The loop's timing per tick",
                vec![
                    ("period_us", num("time since the previous tick, us")),
                    ("compute_us", num("read + update + write, us")),
                    ("skipped", int("deadlines skipped by an overrun before this tick")),
                    ("fresh", int("joints with a fresh reading (bit mask: hip, ankle A, ankle B)")),
                ],
                &[],
            ),
        ),
        (
            "/reference",
            "ecc.reference",
            object(
                "ecc.reference",
                "The VIM's reference and its torque per tick",
                vec![
                    ("theta_d", nums(2, "reference leg angles, rad")),
                    ("dtheta_d", nums(2, "reference leg velocities, rad/s")),
                    ("u_vim", nums(2, "the VIM's torques [u1, u2], N m")),
                ],
                &[],
            ),
        ),
        (
            "/motors",
            "ecc.motors",
            object(
                "ecc.motors",
                "What the motors read and were sent per tick",
                vec![
                    ("q", nums(3, "joint positions [hip, ankle A, ankle B], rad")),
                    ("tau", nums(3, "commanded torques [hip, ankle A, ankle B], N m")),
                    ("swing_foot", num("the swing foot's measured absolute angle, rad")),
                    ("stance", json!({"type": "string", "enum": ["A", "B"], "description": "stance leg"})),
                    ("clamped", flag("a torque was clamped by the safety limits")),
                ],
                &[],
            ),
        ),
        (
            "/faults",
            "ecc.faults",
            object(
                "ecc.faults",
                "What went wrong on a tick (only ticks where something did)",
                vec![
                    ("stale", int("joints without a fresh reading (bit mask)")),
                    ("motor_fault", int("joints reporting a motor fault (bit mask)")),
                    ("bus_error", text("the failed read's or write's kind; null when none")),
                    ("corrupt_frames", int("frames the link could not read since the previous tick")),
                    ("walker", text("the walker's safety stop; null when none")),
                ],
                &[],
            ),
        ),
        (
            "/hw_events",
            "ecc.hw_events",
            object(
                "ecc.hw_events",
                "Heel strikes detected from the encoders, and the stop",
                vec![
                    ("kind", json!({"type": "string", "enum": ["heel_strike", "stop"], "description": "what happened"})),
                    ("step", int("heel strikes so far")),
                    ("stance", text("the new stance leg (A or B); empty for the stop")),
                    ("description", text("in words")),
                ],
                &[],
            ),
        ),
        (
            "/loop_report",
            "ecc.loop_report",
            object(
                "ecc.loop_report",
                "The run's summary, once at the end (the --json output)",
                vec![
                    ("stop", text("why the loop ended")),
                    ("normal_stop", flag("duration reached or stopped by request")),
                    ("ticks", int("ticks run")),
                    ("elapsed", num("wall time from the first tick to the last, s")),
                    ("steps", int("heel strikes detected")),
                    ("distance", num("distance walked, m")),
                    ("speed", num("distance / elapsed, m/s")),
                    ("period", latency_schema("measured periods")),
                    ("wake", latency_schema("wake-up latency: actual wake-up - deadline")),
                    (
                        "wake_histogram_us",
                        array_of(ints(2, "[us, ticks]"), "every 1 us bin that has any"),
                    ),
                    ("compute", latency_schema("read + update + write per tick")),
                    ("overruns", int("ticks that woke a whole period or more late")),
                    ("skipped", int("deadlines skipped by those overruns")),
                    (
                        "voluntary_switches",
                        int("the loop thread's waits over the ticks: one per tick is its sleep; null where the kernel does not count them"),
                    ),
                    (
                        "involuntary_switches",
                        int("the loop thread's preemptions over the ticks; null where the kernel does not count them"),
                    ),
                    ("stale_ticks", int("ticks on which some joint had no fresh reading")),
                    ("bus_errors", int("failed reads or writes")),
                    ("clamped_ticks", int("ticks with a torque clamped by the safety limits")),
                    (
                        "faults",
                        object(
                            "",
                            "faults by kind",
                            vec![
                                ("stale", ints(3, "stale ticks per joint")),
                                ("max_stale_run", ints(3, "longest run of stale ticks per joint")),
                                ("bus", object("", "failed reads and writes by kind", bus, &[])),
                                ("corrupt_frames", int("frames the link could not read")),
                                ("corrupt_frames_after_stop", int("the same, during the safe stop")),
                                ("motor_faults", ints(3, "readings carrying a motor fault code, per joint")),
                            ],
                            &[],
                        ),
                    ),
                    (
                        "ranges",
                        object(
                            "",
                            "energy, ZMP and torque ranges",
                            vec![
                                ("energy", nums(2, "[min, max] total energy E, J")),
                                ("zmp", nums(2, "[min, max] ZMP from the stance ankle, m")),
                                ("max_torque", nums(3, "largest |tau| per motor, N m")),
                                ("zmp_margin", num("smallest ZMP distance from the sole's edges after the first heel strike, m; null before it")),
                                ("sole_limited", int("ticks whose stance-ankle torque the sole bound clamped")),
                                ("stance_torque_p99", num("99th percentile of |u1| after the first heel strike, N m; null before it")),
                            ],
                            &[],
                        ),
                    ),
                    ("log_dropped", int("ticks the log missed (its channel full)")),
                    ("sched_fifo", int("SCHED_FIFO priority got; null when none")),
                    ("mlocked", flag("memory locked")),
                    ("cpu", int("the CPU the loop was pinned to; null when not pinned")),
                    (
                        "cpu_dma_latency_us",
                        int("the CPUs' idle exit latency held while the loop ran (PM QoS), us; null when none was held"),
                    ),
                    ("rt_warnings", array_of(text(""), "what the real-time setup could not get")),
                    ("disable_error", text("the final disable's error (the motors may still be enabled!); null when none")),
                ],
                &[],
            ),
        ),
    ]
}

/// Registers every channel the log thread writes beyond the simulator's: `/virtual_robot` on
/// the virtual robot, then [`hardware_schemas`].
fn register_channels<W: std::io::Write + std::io::Seek>(
    log: &mut McapLogger<W>,
    truth: bool,
) -> Result<(), LogError> {
    if truth {
        log.register_json(VIRTUAL_ROBOT_TOPIC, VIRTUAL_ROBOT_SCHEMA, &virtual_robot_schema())?;
    }
    for (topic, name, schema) in hardware_schemas() {
        log.register_json(topic, name, &schema)?;
    }
    Ok(())
}

/// The log's options: the stick figure every 20 ticks, stamped from `start_time_ns`.
fn log_options(start_time_ns: u64) -> LogOptions {
    LogOptions {
        start_time_ns,
        scene_every: 20,
        ..Default::default()
    }
}

/// The channels of the log a [`LogThread`] of `model` writes (`truth`: with the virtual robot's
/// truth tap), in its order: what a live view declares before it serves
/// ([`ecc_sim::log::live::LiveServer::start`]).
///
/// # Errors
/// [`LogError`] if a channel cannot be registered (none can fail today).
pub fn log_channels(model: &CompassModel, truth: bool) -> Result<Vec<ChannelSpec>, LogError> {
    let meta = LogMeta::new("", "");
    let mut log = McapLogger::with_options(
        std::io::Cursor::new(Vec::new()),
        &meta,
        Some(model),
        log_options(0),
    )?;
    register_channels(&mut log, truth)?;
    Ok(log.channels())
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
        let opts = log_options(start_time_ns);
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
    register_channels(log, scene.truth.is_some())?;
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
        "voluntary_switches": r.switches.map(|s| s.voluntary),
        "involuntary_switches": r.switches.map(|s| s.involuntary),
        "stale_ticks": r.stale_ticks,
        "bus_errors": r.bus_errors,
        "clamped_ticks": r.clamped_ticks,
        "faults": r.faults,
        "ranges": r.ranges,
        "log_dropped": dropped,
        "sched_fifo": r.rt.fifo_priority,
        "mlocked": r.rt.mlocked,
        "cpu": r.rt.cpu,
        "cpu_dma_latency_us": r.rt.cpu_dma_latency_us,
        "rt_warnings": r.rt.warnings,
        "disable_error": r.disable_error,
    })
}
