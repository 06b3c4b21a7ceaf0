//! The kneed run as MCAP, with the kneed stick figure.

use super::hybrid::{KneedEvent, KneedOutcome};
use super::record::{KneedRunEnd, KneedSample, KneedSimResult, KneedStepSummary};
use super::scenario::KneedScenario;
use crate::log::order::{Due, TimeOrder};
use crate::log::schema::{
    boolean, integer, line_type, number, numbers, object, step_properties, string, FgColor, FgEntity, FgLine,
    FgPose, FgSceneUpdate, FgSphere, FgTime, FgVec3, StateMsg, StepMsg, Topic,
};
use crate::log::{ChannelSpec, LogError, LogMeta, LogOptions, McapLogger, WORLD_FRAME};
use crate::output::{OutputFile, OutputPath};
use crate::run::{Flow, Progress, RunObserver};
use ecc_core::model::kneed::{KneedModel, KneedParams, KneedState};
use nalgebra::{Vector2, Vector3};
use serde::Serialize;
use serde_json::{json, Value};
use std::io::{Seek, Write};
use std::path::Path;

/// Topic of the kneed stick figure (`foxglove.SceneUpdate`).
pub const WALKER_TOPIC: &str = "/kneed/walker";

const STANCE_COLOR: FgColor = FgColor::rgb(0.12, 0.47, 0.71);
const SWING_COLOR: FgColor = FgColor::rgb(1.0, 0.50, 0.05);
const HIP_COLOR: FgColor = FgColor::rgb(0.20, 0.20, 0.20);
const LOCK_COLOR: FgColor = FgColor::rgb(0.84, 0.15, 0.16);
const GROUND_COLOR: FgColor = FgColor::rgb(0.55, 0.55, 0.55);

/// The stick figure of a sample: stance leg (blue, foot → knee → hip), swing leg (orange,
/// hip → knee → foot), the five masses, the swing knee red while it is locked, and the ground.
fn scene(model: &KneedModel, s: &KneedSample, ns: u64) -> Result<Value, serde_json::Error> {
    let l = model.l1();
    let [fx, fy] = s.stance_foot;
    let k = model.kinematics(&Vector3::from(s.theta));
    let at = |v: Vector2<f64>| FgVec3::planar(fx + v[0], fy + v[1]);
    let foot = FgVec3::planar(fx, fy);
    let stance = [foot, at(k.stance_knee), at(k.hip)];
    let swing = [at(k.hip), at(k.swing_knee), at(k.swing_foot)];
    let (sp, cp) = ecc_core::math::sin_cos(model.params().phi);
    let ground = [
        FgVec3::planar(fx - 4.0 * l * cp, fy + 4.0 * l * sp),
        FgVec3::planar(fx + 4.0 * l * cp, fy - 4.0 * l * sp),
    ];
    let line = |points, thickness, color| FgLine {
        kind: line_type::LINE_STRIP,
        pose: FgPose::IDENTITY,
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: [],
        indices: [],
    };
    let lines = [
        line(&stance[..], 0.03 * l, STANCE_COLOR),
        line(&swing[..], 0.03 * l, SWING_COLOR),
    ];
    let ground_lines = [line(&ground[..], 0.015 * l, GROUND_COLOR)];
    let sphere = |c: FgVec3, d: f64, color: FgColor| FgSphere {
        pose: FgPose::at(c),
        size: FgVec3::splat(d),
        color,
    };
    let locked = matches!(s.phase, 4 | 8);
    let spheres = [
        sphere(at(k.hip), 0.12 * l, HIP_COLOR),
        sphere(at(k.stance_thigh_mass), 0.08 * l, STANCE_COLOR),
        sphere(at(k.stance_shank_mass), 0.07 * l, STANCE_COLOR),
        sphere(at(k.swing_thigh_mass), 0.08 * l, SWING_COLOR),
        sphere(at(k.swing_shank_mass), 0.07 * l, SWING_COLOR),
        sphere(
            at(k.swing_knee),
            0.05 * l,
            if locked { LOCK_COLOR } else { SWING_COLOR },
        ),
    ];
    let stamp = FgTime::from_nanos(ns);
    let entity = |id, spheres, lines| FgEntity {
        timestamp: stamp,
        frame_id: WORLD_FRAME,
        id,
        lifetime: FgTime::ZERO,
        frame_locked: false,
        metadata: [],
        arrows: [],
        cubes: [],
        spheres,
        cylinders: [],
        lines,
        triangles: [],
        texts: [],
        models: [],
    };
    let entities = [
        entity("walker", &spheres[..], &lines[..]),
        entity("ground", &[][..], &ground_lines[..]),
    ];
    serde_json::to_value(FgSceneUpdate {
        deletions: [],
        entities: &entities,
    })
}

/// `/kneed/steps`: the step summary's message of every walker ([`StepMsg`]) and the knee's
/// cycle ([`super::KneeCycle`]) beside it.
#[derive(Serialize)]
struct KneedStepMsg {
    #[serde(flatten)]
    step: StepMsg<StateMsg<[f64; 3]>>,
    t_lock_on: f64,
    t_lock_off: f64,
    t_knee_strike: f64,
    lock_knee_angle: f64,
    energy_change: [f64; 4],
    min_swing_clearance: f64,
}

fn kneed_state_msg(x: &KneedState) -> StateMsg<[f64; 3]> {
    StateMsg {
        theta: [x.theta[0], x.theta[1], x.theta[2]],
        dtheta: [x.dtheta[0], x.dtheta[1], x.dtheta[2]],
    }
}

/// JSON of a state (`theta`, `dtheta`).
fn state_json(x: &KneedState) -> Value {
    json!({
        "theta": [x.theta[0], x.theta[1], x.theta[2]],
        "dtheta": [x.dtheta[0], x.dtheta[1], x.dtheta[2]],
    })
}

/// The metadata of a kneed run's log: the scenario, the controller, every Table 2 parameter, the
/// duration and step. The outcome is not known before the run: [`KneedLog::end`] writes it (the
/// `/kneed/outcome` message and an `ecc.result` metadata record).
pub fn log_meta(sc: &KneedScenario) -> LogMeta {
    let p = sc.model.params();
    // Every Table 2 parameter by its `ParamSpec` name, as the compass's log lists Table 1's.
    let meta = LogMeta::new(sc.name.clone(), super::output::controller_text(&sc.controller))
        .with_gains(&sc.controller)
        .with_param("description", &sc.description)
        .with_param("model", "kneed (Table 2)");
    KneedParams::SPECS
        .iter()
        .filter_map(|s| p.get(s.name).map(|v| (s.name, v)))
        .fold(meta, |m, (name, v)| m.with_param(name, v))
        .with_param("duration_s", sc.sim.duration)
        .with_param("h_s", sc.sim.h)
}

/// The machine-readable kind of an outcome, for `/kneed/outcome`.
fn outcome_kind(o: &KneedOutcome) -> &'static str {
    match o {
        KneedOutcome::Walking { .. } => "walking",
        KneedOutcome::Fell { .. } => "fell",
        KneedOutcome::Error { .. } => "error",
        KneedOutcome::OutOfSequence { .. } => "out_of_sequence",
    }
}

fn kneed_state_schema(d: &str) -> Value {
    object(
        "",
        d,
        vec![
            ("theta", numbers(3, "[theta1, theta2, theta3], rad")),
            ("dtheta", numbers(3, "[dtheta1, dtheta2, dtheta3], rad/s")),
        ],
        &[],
    )
}

/// The JSON Schemas of the kneed channels other than the stick figure: `(topic, schema name,
/// schema)`, registered when the log opens ([`KneedLog::new`]) so that a live view knows every
/// channel before its first client connects ([`crate::log::live`]). A number that may be
/// undefined is written `null` (the convention of [`crate::log::schema`]).
pub fn kneed_schemas() -> Vec<(&'static str, &'static str, Value)> {
    vec![
        (
            "/kneed/joint_state",
            "ecc.kneed.JointState",
            object(
                "ecc.kneed.JointState",
                "Joint angles and rates of the kneed biped",
                vec![
                    ("t", number("time, s")),
                    (
                        "theta",
                        numbers(3, "[theta1 stance, theta2 thigh, theta3 shank], rad"),
                    ),
                    ("dtheta", numbers(3, "rates, rad/s")),
                    ("knee_angle", number("theta3 - theta2, rad")),
                    ("phase", integer("phase, by its Fig. 11 number")),
                    ("step", integer("heel strikes so far")),
                ],
                &[],
            ),
        ),
        (
            "/kneed/torque",
            "ecc.kneed.Torque",
            object(
                "ecc.kneed.Torque",
                "Control torques",
                vec![
                    ("t", number("time, s")),
                    ("u", numbers(2, "[u1 ankle, u2 hip], N m")),
                    ("status", integer("the controller's status bits")),
                ],
                &[],
            ),
        ),
        (
            "/kneed/energy",
            "ecc.kneed.Energy",
            object(
                "ecc.kneed.Energy",
                "Energy, centre of mass and swing clearance",
                vec![
                    ("t", number("time, s")),
                    ("E", number("mechanical energy, J")),
                    ("X_g", number("centre of mass ahead of the stance foot, m")),
                    ("clearance", number("swing foot above the ground, m")),
                ],
                &[],
            ),
        ),
        (
            "/kneed/contact",
            "ecc.kneed.Contact",
            object(
                "ecc.kneed.Contact",
                "Ground reaction at the stance foot",
                vec![
                    ("t", number("time, s")),
                    ("r_n", number("normal ground reaction, N")),
                    ("r_t", number("tangential ground reaction, N")),
                    (
                        "stance_foot",
                        numbers(2, "world position of the stance foot [x, y], m"),
                    ),
                ],
                &[],
            ),
        ),
        (
            "/kneed/events",
            "ecc.kneed.Transition",
            object(
                "ecc.kneed.Transition",
                "A transition of the Fig. 11 sequence, located inside its integration step",
                vec![
                    ("t", number("time, s")),
                    (
                        "transition",
                        string("lock on, lock off, knee strike or heel strike"),
                    ),
                    ("number", integer("the transition's Fig. 11 number")),
                    ("step", integer("heel strikes before it")),
                    ("phase_before", integer("phase before, by its Fig. 11 number")),
                    ("phase_after", integer("phase after")),
                    ("pre", kneed_state_schema("state just before")),
                    ("post", kneed_state_schema("state just after")),
                    ("energy_change", number("mechanical-energy change, J")),
                    ("knee_impulse", number("impulse at the knee stop, N m s")),
                    (
                        "impulse",
                        numbers(2, "ground impulse at the new stance foot [x, y], N s"),
                    ),
                ],
                &[],
            ),
        ),
        (
            "/kneed/steps",
            "ecc.kneed.StepSummary",
            object(
                "ecc.kneed.StepSummary",
                "Summary of one step and its knee cycle, stamped at its end",
                step_properties(kneed_state_schema("post-impact state at the step's end"))
                    .into_iter()
                    .chain([
                        (
                            "t_lock_on",
                            number("lock-on time, s; null when it did not happen"),
                        ),
                        (
                            "t_lock_off",
                            number("lock-off time, s; null when it did not happen"),
                        ),
                        (
                            "t_knee_strike",
                            number("knee-strike time, s; null when it did not happen"),
                        ),
                        ("lock_knee_angle", number("knee angle at the lock, rad")),
                        (
                            "energy_change",
                            numbers(
                                4,
                                "energy change at lock on, lock off, knee strike, heel strike, J",
                            ),
                        ),
                        ("min_swing_clearance", number("smallest swing-foot clearance, m")),
                    ])
                    .collect(),
                &[],
            ),
        ),
        (
            "/kneed/outcome",
            "ecc.kneed.Outcome",
            object(
                "ecc.kneed.Outcome",
                "Why the run ended",
                vec![
                    ("t", number("final time, s")),
                    (
                        "kind",
                        string("walking, fell, error, out_of_sequence or interrupted"),
                    ),
                    ("walking", boolean("still walking at the end")),
                    ("steps", integer("steps completed")),
                    ("description", string("the outcome in words")),
                    ("x_final", kneed_state_schema("final state")),
                    ("phase_final", integer("final phase, by its Fig. 11 number")),
                    ("rk4_steps", integer("integration steps taken")),
                    ("reason", string("why it was interrupted (sigint, ...)")),
                ],
                &["reason"],
            ),
        ),
    ]
}

/// Writes a kneed run as MCAP while it runs, or a finished one ([`write_mcap`] replays it through
/// here: one writer, the same bytes either way). Topics (JSON; the schemas of [`kneed_schemas`]
/// and the stick figure's, all registered when the log opens):
///
/// | topic | content | when |
/// |---|---|---|
/// | `/kneed/joint_state` | `t`, `theta[3]`, `dtheta[3]`, `knee_angle`, `phase` (Fig. 11 number), `step` | every sample |
/// | `/kneed/torque` | `t`, `u[2]`, `status` (bits) | every sample |
/// | `/kneed/energy` | `t`, `E`, `X_g`, `clearance` | every sample |
/// | `/kneed/contact` | `t`, `r_n`, `r_t`, `stance_foot[2]` | every sample |
/// | `/kneed/events` | `t`, `transition`, `number`, `step`, phases, `pre`, `post`, `energy_change`, impulses | each transition |
/// | `/kneed/steps` | every [`KneedStepSummary`] field | each step |
/// | `/kneed/outcome` | `t`, `kind`, `walking`, `steps`, `description`, `x_final`, `phase_final`, `rk4_steps` (and `reason` when interrupted) | at the end |
/// | [`WALKER_TOPIC`] | `foxglove.SceneUpdate`: both legs with their knees, the masses, the ground | every 10th sample and the last |
///
/// The compass logger's fixed channels (`/joint_state`, …) exist in the file but stay empty: their
/// schemas are 2-link.
///
/// Memory is bounded whatever the run's length: the latest sample is held (the run's last sample
/// always gets a stick figure, and only the end says which is last), and each transition or
/// step summary waits only for the first sample not earlier than it (a handful at most), so that
/// every message is written in time order. As an observer ([`RunObserver`]) the first write
/// error stops the run and is kept for [`take_error`](Self::take_error).
pub struct KneedLog<W: Write + Seek> {
    log: McapLogger<W>,
    model: KneedModel,
    opts: LogOptions,
    pending: Option<KneedSample>,
    held: TimeOrder<KneedEvent, KneedStepSummary>,
    /// Samples written so far (the stick figure is drawn on every `scene_every`-th).
    written: u64,
    /// Step summaries received.
    n_steps: u64,
    error: Option<LogError>,
}

impl KneedLog<OutputFile> {
    /// On an output file ([`crate::output::OutputPath::create`]): the header and metadata of
    /// [`log_meta`], seeking only when the file can (not on a device or FIFO).
    ///
    /// # Errors
    /// [`LogError`] when the header or a channel cannot be written.
    pub fn on_output(file: OutputFile, sc: &KneedScenario, opts: LogOptions) -> Result<Self, LogError> {
        Self::new(McapLogger::on_output(file, &log_meta(sc), None, opts)?, sc, opts)
    }
}

impl<W: Write + Seek> KneedLog<W> {
    /// Sends every message from now on to `tee` as well ([`McapLogger::set_tee`]).
    pub fn set_tee(&mut self, tee: Box<dyn crate::log::Tee>) {
        self.log.set_tee(tee);
    }

    /// The log's channels ([`McapLogger::channels`]): all of them, from the start.
    pub fn channels(&self) -> Vec<ChannelSpec> {
        self.log.channels()
    }

    /// Streams a run of `sc` into `log` (made with [`log_meta`], no compass model, the same
    /// `opts`): registers the stick figure's channel.
    ///
    /// # Errors
    /// [`LogError`] when the channel cannot be written.
    pub fn new(mut log: McapLogger<W>, sc: &KneedScenario, opts: LogOptions) -> Result<Self, LogError> {
        for (topic, name, schema) in kneed_schemas() {
            log.register_json(topic, name, &schema)?;
        }
        log.register_json(WALKER_TOPIC, Topic::Walker.schema_name(), &Topic::Walker.schema())?;
        Ok(Self {
            log,
            model: sc.model,
            opts,
            pending: None,
            held: TimeOrder::default(),
            written: 0,
            n_steps: 0,
            error: None,
        })
    }

    /// Writes the MCAP summary and returns the underlying writer (after [`end`](Self::end) or
    /// [`interrupted`](Self::interrupted)).
    ///
    /// # Errors
    /// [`LogError`] when the last chunk or the summary cannot be written.
    pub fn finish(self) -> Result<W, LogError> {
        self.log.finish()
    }

    /// The first write error met as an observer, if any.
    pub fn take_error(&mut self) -> Option<LogError> {
        self.error.take()
    }

    /// Holds a transition until the first sample not earlier than it.
    pub fn event(&mut self, e: &KneedEvent) {
        self.held.push_event(*e);
    }

    /// Holds a step summary until the first sample not earlier than its end.
    pub fn step(&mut self, s: &KneedStepSummary) {
        self.n_steps += 1;
        self.held.push_step(*s);
    }

    /// Takes one sample; the previous one is written (with the transitions and steps due before
    /// it).
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn sample(&mut self, s: &KneedSample) -> Result<(), LogError> {
        if let Some(p) = self.pending.replace(*s) {
            self.write_sample(&p, false)?;
        }
        Ok(())
    }

    /// Ends the run: the held sample (with a stick figure), the transitions and steps still held,
    /// the outcome, and an `ecc.result` metadata record with the outcome in words. Call
    /// [`finish`](Self::finish) after.
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn end(&mut self, end: &KneedRunEnd) -> Result<(), LogError> {
        self.end_with(end, outcome_kind(&end.outcome), None, &end.outcome.to_string())?;
        self.log
            .write_metadata("ecc.result", &[("outcome".to_owned(), end.outcome.to_string())])
    }

    /// [`end`](Self::end) for a run stopped by a signal: the outcome's `kind` is `"interrupted"`,
    /// `walking` false, `reason` and `description` as given (`"sigint"`, `"interrupted by Ctrl-C
    /// (SIGINT) at t = 12.3 s"`); no `ecc.result` record.
    ///
    /// # Errors
    /// [`LogError`] when the writer fails.
    pub fn interrupted(
        &mut self,
        end: &KneedRunEnd,
        reason: &str,
        description: &str,
    ) -> Result<(), LogError> {
        self.end_with(end, "interrupted", Some(reason), description)
    }

    fn end_with(
        &mut self,
        end: &KneedRunEnd,
        kind: &str,
        reason: Option<&str>,
        description: &str,
    ) -> Result<(), LogError> {
        if let Some(p) = self.pending.take() {
            self.write_sample(&p, true)?;
        }
        while let Some(d) = self.held.pop_any() {
            self.write_due(d)?;
        }
        let mut v = json!({
            "t": end.t_final,
            "kind": kind,
            "walking": kind == "walking",
            "steps": self.n_steps,
            "description": description,
            "x_final": state_json(&end.x_final),
            "phase_final": end.mode_final.number(),
            "rk4_steps": end.rk4_steps,
        });
        if let (Some(r), Some(m)) = (reason, v.as_object_mut()) {
            m.insert("reason".to_owned(), Value::from(r));
        }
        self.log.log_json("/kneed/outcome", end.t_final, &v)
    }

    /// Writes `s` after the transitions and steps not later than it (a NaN time counts as not
    /// later: written now rather than never).
    fn write_sample(&mut self, s: &KneedSample, last: bool) -> Result<(), LogError> {
        let t = s.t;
        while let Some(d) = self.held.pop_due(t) {
            self.write_due(d)?;
        }
        let log = &mut self.log;
        let (th, w) = (s.theta, s.dtheta);
        log.log_json(
            "/kneed/joint_state",
            t,
            &json!({"t": t, "theta": th, "dtheta": w, "knee_angle": th[2] - th[1],
                    "phase": s.phase, "step": s.step}),
        )?;
        log.log_json("/kneed/torque", t, &json!({"t": t, "u": s.u, "status": s.status}))?;
        log.log_json(
            "/kneed/energy",
            t,
            &json!({"t": t, "E": s.energy, "X_g": s.x_g, "clearance": s.clearance}),
        )?;
        log.log_json(
            "/kneed/contact",
            t,
            &json!({"t": t, "r_n": s.r_n, "r_t": s.r_t, "stance_foot": s.stance_foot}),
        )?;
        let scene_every = u64::from(self.opts.scene_every.max(1));
        // `is_multiple_of` needs Rust 1.87; the workspace supports 1.85.
        #[allow(clippy::manual_is_multiple_of)]
        let due = last || self.written % scene_every == 0;
        if due {
            let ns = self
                .opts
                .start_time_ns
                .saturating_add((t.max(0.0) * 1e9).round() as u64);
            let v = scene(&self.model, s, ns).map_err(|source| LogError::Json {
                topic: WALKER_TOPIC.to_owned(),
                source,
            })?;
            log.log_json(WALKER_TOPIC, t, &v)?;
        }
        self.written += 1;
        Ok(())
    }

    fn write_due(&mut self, d: Due<KneedEvent, KneedStepSummary>) -> Result<(), LogError> {
        match d {
            Due::Event(e) => self.write_event(&e),
            Due::Step(s) => self.write_step(&s),
        }
    }

    fn write_event(&mut self, e: &KneedEvent) -> Result<(), LogError> {
        let v = json!({
            "t": e.t,
            "transition": e.transition.name(),
            "number": e.transition.number(),
            "step": e.step,
            "phase_before": e.phase_before.number(),
            "phase_after": e.phase_after.number(),
            "pre": state_json(&e.pre),
            "post": state_json(&e.post),
            "energy_change": e.energy_change,
            "knee_impulse": e.knee_impulse,
            "impulse": e.impulse,
        });
        self.log.log_json("/kneed/events", e.t, &v)
    }

    fn write_step(&mut self, s: &KneedStepSummary) -> Result<(), LogError> {
        let c = &s.detail;
        let msg = KneedStepMsg {
            step: StepMsg::of(s, kneed_state_msg(&s.post_impact)),
            t_lock_on: c.t_transitions[0],
            t_lock_off: c.t_transitions[1],
            t_knee_strike: c.t_transitions[2],
            lock_knee_angle: c.lock_knee_angle,
            energy_change: c.energy_change,
            min_swing_clearance: c.min_swing_clearance,
        };
        let v = serde_json::to_value(msg).map_err(|source| LogError::Json {
            topic: "/kneed/steps".to_owned(),
            source,
        })?;
        self.log.log_json("/kneed/steps", s.t_start + s.period, &v)
    }

    /// Replays a finished run: the same calls, in the same order of messages, as streaming it.
    ///
    /// # Errors
    /// [`LogError::InvalidInput`] when the time-series columns differ in length (nothing is
    /// written then); [`LogError`] when the writer fails.
    pub fn replay(&mut self, r: &KneedSimResult) -> Result<(), LogError> {
        if !r.series.is_consistent() {
            return Err(LogError::InvalidInput("time-series columns differ in length"));
        }
        for e in &r.events {
            self.event(e);
        }
        for s in &r.steps {
            self.step(s);
        }
        for s in (0..r.series.len()).filter_map(|i| r.series.get(i)) {
            self.sample(&s)?;
        }
        self.end(&r.run_end())
    }
}

impl<W: Write + Seek> RunObserver<KneedModel> for KneedLog<W> {
    fn sample(&mut self, s: &KneedSample) -> Flow {
        match KneedLog::sample(self, s) {
            Ok(()) => Flow::Continue,
            Err(e) => {
                self.error.get_or_insert(e);
                Flow::Stop
            }
        }
    }
    fn event(&mut self, e: &KneedEvent) -> Flow {
        KneedLog::event(self, e);
        Flow::Continue
    }
    fn step(&mut self, s: &KneedStepSummary) -> Flow {
        KneedLog::step(self, s);
        Flow::Continue
    }
    fn progress(&mut self, _p: &Progress) -> Flow {
        Flow::Continue
    }
}

/// Writes a finished kneed run to `path` as MCAP by the rule of [`crate::output`] (atomically over
/// a new name or a regular file, through to a device or FIFO, never over a directory): a replay of
/// `r` through [`KneedLog`], so the bytes are those of the run streamed as it ran.
///
/// # Errors
/// [`LogError`] when the path is refused or the file cannot be written.
pub fn write_mcap(path: &Path, sc: &KneedScenario, r: &KneedSimResult) -> Result<(), LogError> {
    let opts = LogOptions::default();
    let out = OutputPath::check(path)?;
    let with_path = |e: LogError| e.with_path(path);
    // On any error the output file is dropped unfinished: a temporary file goes with it.
    let mut log = KneedLog::on_output(out.create()?, sc, opts).map_err(with_path)?;
    log.replay(r).map_err(with_path)?;
    log.finish().map_err(with_path)?.commit()?;
    Ok(())
}
