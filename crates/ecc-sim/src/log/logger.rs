//! [`McapLogger`]: the incremental MCAP writer shared by the simulator and the hardware loop.

use super::error::LogError;
use super::figure;
use super::order::{Due, TimeOrder};
use super::schema::{
    infer_schema, wrap_non_object, ContactMsg, EnergyMsg, EventMsg, FgTime, JointStateMsg, OutcomeMsg,
    StateMsg, StatusText, StepMsg, Topic, TorqueMsg, MESSAGE_ENCODING, SCHEMA_ENCODING,
};
use crate::record::{
    EventKind, FallReason, Outcome, SimErrorKind, SimResult, StepEvent, StepSummary, TimeSeries,
};
use ecc_core::control::{AnyController, Limits};
use ecc_core::gains::GainTable;
use ecc_core::model::compass::CompassModel;
use ecc_core::params::CompassParams;
use ecc_core::state::CompassState;
use serde::Serialize;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

/// What a log describes, written as MCAP metadata records: `ecc.run` (`scenario`, `controller`,
/// `library` and the [`LogOptions`]), `ecc.params` (the free-form `params`) and, when a model is
/// given, `ecc.model` (every [`CompassParams`] field in SI units, by its name in
/// [`CompassParams::SPECS`]).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct LogMeta {
    /// Scenario name (`fig5`, `hardware`, …).
    pub scenario: String,
    /// The controller and its settings in words.
    pub controller: String,
    /// Further parameters as key/value text (a later duplicate key wins).
    pub params: Vec<(String, String)>,
}

impl LogMeta {
    /// With a scenario name and a controller description, no parameters.
    pub fn new(scenario: impl Into<String>, controller: impl Into<String>) -> Self {
        Self {
            scenario: scenario.into(),
            controller: controller.into(),
            params: Vec::new(),
        }
    }

    /// Adds one parameter.
    pub fn with_param(mut self, key: impl Into<String>, value: impl core::fmt::Display) -> Self {
        self.params.push((key.into(), value.to_string()));
        self
    }

    /// Adds every gain of `ctrl` under its gain-table name (`lambda`, `mu`, ...), the names
    /// scenario files use.
    pub fn with_gains(mut self, ctrl: &impl GainTable) -> Self {
        for (spec, v) in ctrl.gain_values() {
            self = self.with_param(spec.name, v);
        }
        self
    }

    /// Adds the output limits under their table names (`u1_max`, `u2_max`, `denom_min`).
    pub fn with_limits(mut self, limits: &Limits) -> Self {
        for spec in &Limits::SPECS {
            if let Some(v) = limits.get(spec.name) {
                self = self.with_param(spec.name, v);
            }
        }
        self
    }

    /// [`Self::with_gains`] of a compass controller, with `ankle_rule` for `ecc_zmp` and the
    /// limits for every law but `passive` (which has none).
    pub fn with_controller(self, ctrl: &AnyController) -> Self {
        let meta = self.with_gains(ctrl);
        match ctrl {
            AnyController::Passive(_) => meta,
            AnyController::EccZmp(z) => meta
                .with_param("ankle_rule", z.gains().rule.name())
                .with_limits(&ctrl.limits()),
            _ => meta.with_limits(&ctrl.limits()),
        }
    }
}

/// How a log is written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogOptions {
    /// Added to every timestamp: `log_time = start_time_ns + round(t * 1e9)` (default 0; the
    /// hardware loop passes the wall-clock time of `t = 0`).
    pub start_time_ns: u64,
    /// Draw the stick figure on every n-th sample (default 10; `0`: never). Needs a model.
    pub scene_every: u32,
    /// Also write `/tf` with the stick figure (default `true`).
    pub transforms: bool,
    /// Compress chunks with zstd (default `true`).
    pub compress: bool,
}

impl Default for LogOptions {
    fn default() -> Self {
        Self {
            start_time_ns: 0,
            scene_every: 10,
            transforms: true,
            compress: true,
        }
    }
}

/// One sample in plain values: what the simulator records and the hardware loop measures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SampleRecord {
    /// Time, s.
    pub t: f64,
    /// `[theta1 (stance), theta2 (swing)]`, rad.
    pub theta: [f64; 2],
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: [f64; 2],
    /// `[u1 (ankle), u2 (hip)]`, N·m.
    pub u: [f64; 2],
    /// Controller status bits ([`ecc_core::control::Status::bits`]).
    pub status: u8,
    /// Total energy `E`, J.
    pub energy: f64,
    /// Virtual energy `E_phi`, J.
    pub virtual_energy: f64,
    /// ZMP from the ankle along the ground, m; `None` when undefined.
    pub zmp: Option<f64>,
    /// Normal ground reaction, N.
    pub r_n: f64,
    /// Tangential ground reaction, N.
    pub r_t: f64,
    /// World position of the stance foot `(x, y)`, m.
    pub stance_foot: [f64; 2],
    /// Controller mode index.
    pub mode: u8,
    /// Heel strikes before this sample.
    pub step: u32,
    /// The feet, drawn in the `/walker` scene when given (`None`: point feet, as ecc-sim's
    /// compass; the scene is then what it always was).
    pub feet: Option<Feet>,
}

/// The pose of two feet with soles, for the `/walker` scene: each foot is drawn from heel to toe
/// through its ankle, along `(cos psi, -sin psi)` toward the toe ([`super::foot_direction`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feet {
    /// Absolute angles `[stance, swing]`, rad (a foot flat on the ground: `phi`).
    pub psi: [f64; 2],
    /// Sole behind the ankle, m.
    pub heel: f64,
    /// Sole ahead of the ankle, m.
    pub toe: f64,
    /// While the stance foot rolls: the edge it pivots about, m from the ankle along the sole
    /// (`toe`, or `-heel`); the sole's extent on the ground is drawn from that edge.
    pub pivot: Option<f64>,
}

impl SampleRecord {
    /// Sample `i` of a time series (a NaN ZMP becomes `None`); `None` when any column is
    /// shorter than `i + 1`.
    pub fn from_series(ts: &TimeSeries, i: usize) -> Option<Self> {
        let zmp = *ts.zmp.get(i)?;
        Some(Self {
            t: *ts.t.get(i)?,
            theta: *ts.theta.get(i)?,
            dtheta: *ts.dtheta.get(i)?,
            u: *ts.u.get(i)?,
            status: *ts.status.get(i)?,
            energy: *ts.energy.get(i)?,
            virtual_energy: *ts.virtual_energy.get(i)?,
            zmp: if zmp.is_nan() { None } else { Some(zmp) },
            r_n: *ts.r_n.get(i)?,
            r_t: *ts.r_t.get(i)?,
            stance_foot: *ts.stance_foot.get(i)?,
            mode: *ts.mode.get(i)?,
            step: *ts.step.get(i)?,
            feet: None,
        })
    }
}

/// Whether every column of `ts` has the same length.
pub(crate) fn series_is_consistent(ts: &TimeSeries) -> bool {
    let n = ts.t.len();
    [
        ts.theta.len(),
        ts.dtheta.len(),
        ts.u.len(),
        ts.energy.len(),
        ts.virtual_energy.len(),
        ts.zmp.len(),
        ts.r_n.len(),
        ts.r_t.len(),
        ts.mode.len(),
        ts.status.len(),
        ts.step.len(),
        ts.stance_foot.len(),
    ]
    .iter()
    .all(|&m| m == n)
}

#[derive(Debug, Clone, Copy)]
struct Chan {
    id: u16,
    seq: u32,
}

/// A second destination for every message a logger writes — a live view
/// ([`crate::log::live`]): told of each channel as the log adds it, then handed each message's
/// bytes and log time as they are written, so that what it serves is the file's content, byte
/// for byte. It runs on the logger's thread, never on a real-time one.
pub trait Tee: Send {
    /// Channel `id` of the log carries `topic`, JSON messages of the JSON Schema `schema`
    /// named `schema_name`.
    fn channel(&mut self, id: u16, topic: &str, schema_name: &str, schema: &str);
    /// A message on channel `id` at `log_time_ns`.
    fn message(&mut self, id: u16, log_time_ns: u64, data: &[u8]);
}

/// The channels a log has added, for a tee that comes later ([`McapLogger::set_tee`]).
#[derive(Debug, Default)]
struct Registry(Vec<(u16, String, String, String)>);

/// One channel of a log as a viewer sees it: topic, schema name and JSON Schema (the
/// `jsonschema` text of its schema record); every message JSON
/// ([`McapLogger::channels`], [`crate::log::live::LiveServer::start`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSpec {
    /// The topic, e.g. `/joint_state`.
    pub topic: String,
    /// The schema's name, e.g. `ecc.JointState`.
    pub schema_name: String,
    /// The JSON Schema, as written in the log.
    pub schema: String,
}

/// Writes an ecc log incrementally to any `Write + Seek` (a file, a `Cursor<Vec<u8>>`).
///
/// Channels (see [`Topic`]): `/joint_state`, `/torque`, `/energy`, `/contact` on every
/// [`log_sample`](Self::log_sample); `/walker` (`foxglove.SceneUpdate`) and `/tf`
/// (`foxglove.FrameTransform`) every [`LogOptions::scene_every`]-th sample when a model is given;
/// `/events`, `/steps`, `/outcome` on their calls; any other topic through
/// [`log_json`](Self::log_json). Timestamps: `start_time_ns + round(t * 1e9)`; a non-finite or
/// negative `t` reuses the previous timestamp (the JSON still carries the raw value, as `null`
/// when non-finite).
///
/// **Not real-time safe**: it serializes JSON and, whenever a 1 MiB chunk fills, compresses and
/// writes it. A 1 ms loop should hand its [`SampleRecord`]s (which are `Copy`) to a logging
/// thread. The steady state does not allocate (one reused message buffer) except in
/// [`log_json`](Self::log_json) and [`log_outcome`](Self::log_outcome).
///
/// Dropping the logger without [`finish`](Self::finish) still writes the summary (mcap's `Drop`),
/// but ignores errors.
pub struct McapLogger<W: Write + Seek> {
    w: mcap::Writer<W>,
    opts: LogOptions,
    model: Option<CompassModel>,
    chans: [Option<Chan>; Topic::ALL.len()],
    extra: HashMap<String, Chan>,
    buf: Vec<u8>,
    samples: u64,
    /// Samples until the next stick figure (0: draw on this one).
    scene_countdown: u32,
    last_ns: u64,
    stream: Stream,
    registry: Registry,
    tee: Option<Box<dyn Tee>>,
}

/// What [`McapLogger::stream_sample`] and friends hold back to write a run in
/// [`McapLogger::log_result`]'s order while it runs: the latest sample (the last one of a run
/// always gets a stick figure, and only the end says which is last) and the events and steps
/// not yet due (each waits for the first sample not earlier than it; a handful at most).
#[derive(Debug, Default)]
struct Stream {
    pending: Option<SampleRecord>,
    held: TimeOrder<StepEvent, StepSummary>,
    heel_strikes: u64,
}

impl McapLogger<crate::output::OutputFile> {
    /// On an output file ([`crate::output::OutputPath::create`]); seeks only when the file can
    /// (not on a device or FIFO).
    ///
    /// # Errors
    /// As [`McapLogger::with_options`].
    pub fn on_output(
        w: crate::output::OutputFile,
        meta: &LogMeta,
        model: Option<&CompassModel>,
        opts: LogOptions,
    ) -> Result<Self, LogError> {
        let seekable = w.is_seekable();
        Self::build(w, meta, model, opts, seekable)
    }
}

impl<W: Write + Seek> McapLogger<W> {
    /// With [`LogOptions::default`]. Without a model there is no stick figure.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the header, metadata or channel records cannot be written.
    pub fn new(w: W, meta: &LogMeta, model: Option<&CompassModel>) -> Result<Self, LogError> {
        Self::with_options(w, meta, model, LogOptions::default())
    }

    /// Writes the header, the metadata records, and the schemas and channels.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when a record cannot be written.
    pub fn with_options(
        w: W,
        meta: &LogMeta,
        model: Option<&CompassModel>,
        opts: LogOptions,
    ) -> Result<Self, LogError> {
        Self::build(w, meta, model, opts, true)
    }

    fn build(
        w: W,
        meta: &LogMeta,
        model: Option<&CompassModel>,
        opts: LogOptions,
        seekable: bool,
    ) -> Result<Self, LogError> {
        let library = concat!("ecc-sim ", env!("CARGO_PKG_VERSION"));
        // A device or FIFO cannot seek back to a chunk's header: each chunk is then assembled
        // in memory (at most the 1 MiB chunk size) and written whole.
        let mut w = mcap::WriteOptions::new()
            .compression(opts.compress.then_some(mcap::Compression::Zstd))
            .compression_threads(0)
            .library(library)
            .disable_seeking(!seekable)
            .create(w)?;

        let mut run = BTreeMap::new();
        run.insert("scenario".to_owned(), meta.scenario.clone());
        run.insert("controller".to_owned(), meta.controller.clone());
        run.insert("library".to_owned(), library.to_owned());
        run.insert("start_time_ns".to_owned(), opts.start_time_ns.to_string());
        run.insert("scene_every".to_owned(), opts.scene_every.to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "ecc.run".to_owned(),
            metadata: run,
        })?;
        w.write_metadata(&mcap::records::Metadata {
            name: "ecc.params".to_owned(),
            metadata: meta.params.iter().cloned().collect(),
        })?;
        if let Some(m) = model {
            w.write_metadata(&mcap::records::Metadata {
                name: "ecc.model".to_owned(),
                metadata: model_metadata(m.params()),
            })?;
        }

        let scene = model.is_some() && opts.scene_every > 0;
        let mut registry = Registry::default();
        let mut chans = [None; Topic::ALL.len()];
        for t in Topic::ALL {
            let wanted = match t {
                Topic::Walker => scene,
                Topic::Tf => scene && opts.transforms,
                _ => true,
            };
            if wanted {
                let schema = t.schema().to_string();
                let sid = w.add_schema(t.schema_name(), SCHEMA_ENCODING, schema.as_bytes())?;
                let id = w.add_channel(sid, t.name(), MESSAGE_ENCODING, &BTreeMap::new())?;
                chans[t.index()] = Some(Chan { id, seq: 0 });
                registry
                    .0
                    .push((id, t.name().to_owned(), t.schema_name().to_owned(), schema));
            }
        }
        Ok(Self {
            w,
            opts,
            model: model.copied(),
            chans,
            extra: HashMap::new(),
            buf: Vec::with_capacity(4096),
            samples: 0,
            scene_countdown: 0,
            last_ns: opts.start_time_ns,
            stream: Stream::default(),
            registry,
            tee: None,
        })
    }

    /// Sends every message from now on to `tee` as well (told first of the channels added so
    /// far): the live view of a run that is also logged.
    pub fn set_tee(&mut self, mut tee: Box<dyn Tee>) {
        for (id, topic, name, schema) in &self.registry.0 {
            tee.channel(*id, topic, name, schema);
        }
        self.tee = Some(tee);
    }

    /// The channels added so far, in the order they were added.
    pub fn channels(&self) -> Vec<ChannelSpec> {
        self.registry
            .0
            .iter()
            .map(|(_, topic, schema_name, schema)| ChannelSpec {
                topic: topic.clone(),
                schema_name: schema_name.clone(),
                schema: schema.clone(),
            })
            .collect()
    }

    /// The options in use.
    pub fn options(&self) -> &LogOptions {
        &self.opts
    }

    /// Writes one more metadata record (MCAP allows them anywhere in the data section): a
    /// streamed run writes what is known only at its end, e.g. `ecc.result` with the outcome.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn write_metadata(&mut self, name: &str, pairs: &[(String, String)]) -> Result<(), LogError> {
        self.w.write_metadata(&mcap::records::Metadata {
            name: name.to_owned(),
            metadata: pairs.iter().cloned().collect(),
        })?;
        Ok(())
    }

    /// Flushes the writer (the current chunk stays open until it fills or the log finishes).
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the underlying writer fails.
    pub fn flush(&mut self) -> Result<(), LogError> {
        self.w.flush()?;
        Ok(())
    }

    /// Samples logged so far.
    pub fn samples_logged(&self) -> u64 {
        self.samples
    }

    /// The log time of `t`, ns.
    fn stamp(&mut self, t: f64) -> u64 {
        if t.is_finite() && t >= 0.0 {
            // `as` saturates for values beyond u64.
            self.last_ns = self.opts.start_time_ns.saturating_add((t * 1e9).round() as u64);
        }
        self.last_ns
    }

    /// Writes the bytes in `self.buf` on `chan` (and hands them to the tee).
    fn write_buf(
        w: &mut mcap::Writer<W>,
        tee: &mut Option<Box<dyn Tee>>,
        chan: &mut Chan,
        ns: u64,
        buf: &[u8],
    ) -> Result<(), LogError> {
        let header = mcap::records::MessageHeader {
            channel_id: chan.id,
            sequence: chan.seq,
            log_time: ns,
            publish_time: ns,
        };
        chan.seq = chan.seq.wrapping_add(1);
        w.write_to_known_channel(&header, buf)?;
        if let Some(t) = tee {
            t.message(chan.id, ns, buf);
        }
        Ok(())
    }

    fn emit<T: Serialize + ?Sized>(&mut self, topic: Topic, ns: u64, msg: &T) -> Result<(), LogError> {
        let Some(chan) = self.chans[topic.index()].as_mut() else {
            return Ok(());
        };
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg).map_err(|source| LogError::Json {
            topic: topic.name().to_owned(),
            source,
        })?;
        Self::write_buf(&mut self.w, &mut self.tee, chan, ns, &self.buf)
    }

    /// Logs one sample on `/joint_state`, `/torque`, `/energy` and `/contact`, and the stick
    /// figure (`/walker`, `/tf`) on every [`LogOptions::scene_every`]-th sample.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails; later calls then fail too.
    pub fn log_sample(&mut self, s: &SampleRecord) -> Result<(), LogError> {
        self.log_sample_inner(s, false)
    }

    fn log_sample_inner(&mut self, s: &SampleRecord, force_scene: bool) -> Result<(), LogError> {
        let ns = self.stamp(s.t);
        let t = s.t;
        self.emit(
            Topic::JointState,
            ns,
            &JointStateMsg {
                t,
                theta: s.theta,
                dtheta: s.dtheta,
                step: s.step,
                mode: s.mode,
            },
        )?;
        self.emit(
            Topic::Torque,
            ns,
            &TorqueMsg {
                t,
                u: s.u,
                status: s.status,
                status_text: StatusText(s.status),
            },
        )?;
        self.emit(
            Topic::Energy,
            ns,
            &EnergyMsg {
                t,
                e: s.energy,
                e_phi: s.virtual_energy,
            },
        )?;
        self.emit(
            Topic::Contact,
            ns,
            &ContactMsg {
                t,
                zmp: s.zmp,
                r_n: s.r_n,
                r_t: s.r_t,
                stance_foot: s.stance_foot,
            },
        )?;
        if force_scene || self.scene_countdown == 0 {
            self.draw(s, ns)?;
            self.scene_countdown = self.opts.scene_every.max(1);
        }
        self.scene_countdown -= 1;
        self.samples += 1;
        Ok(())
    }

    /// The stick figure and transforms of `s` at `ns`, when those channels exist.
    fn draw(&mut self, s: &SampleRecord, ns: u64) -> Result<(), LogError> {
        let Some(model) = self.model else {
            return Ok(());
        };
        let stamp = FgTime::from_nanos(ns);
        if let Some(chan) = self.chans[Topic::Walker.index()].as_mut() {
            self.buf.clear();
            figure::write_scene(&mut self.buf, &model, s, stamp).map_err(|source| LogError::Json {
                topic: Topic::Walker.name().to_owned(),
                source,
            })?;
            Self::write_buf(&mut self.w, &mut self.tee, chan, ns, &self.buf)?;
        }
        if self.chans[Topic::Tf.index()].is_some() {
            for tf in figure::transforms(&model, s, stamp) {
                self.emit(Topic::Tf, ns, &tf)?;
            }
        }
        Ok(())
    }

    /// Draws `s` once more on `/walker` as the single entity `id` (no ground, no `/tf`) in
    /// `style`'s colours, stamped at `s.t`: a second figure beside the walker's, e.g. a robot's
    /// ground truth (`robot_truth`). Not counted as a sample; nothing without a model.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn log_figure(
        &mut self,
        s: &SampleRecord,
        id: &str,
        style: figure::FigureStyle,
    ) -> Result<(), LogError> {
        let Some(model) = self.model else {
            return Ok(());
        };
        let ns = self.stamp(s.t);
        if let Some(chan) = self.chans[Topic::Walker.index()].as_mut() {
            self.buf.clear();
            figure::write_figure(&mut self.buf, &model, s, FgTime::from_nanos(ns), id, style).map_err(
                |source| LogError::Json {
                    topic: Topic::Walker.name().to_owned(),
                    source,
                },
            )?;
            Self::write_buf(&mut self.w, &mut self.tee, chan, ns, &self.buf)?;
        }
        Ok(())
    }

    /// Logs an event on `/events`, stamped at the event time.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn log_event(&mut self, e: &StepEvent) -> Result<(), LogError> {
        let ns = self.stamp(e.t);
        let surface = match e.kind {
            EventKind::HeelStrike => None,
            EventKind::ControllerSwitch(i) => Some(i),
        };
        self.emit(
            Topic::Events,
            ns,
            &EventMsg {
                t: e.t,
                kind: e.kind.name(),
                surface,
                step: e.step,
                pre: state_msg(&e.pre),
                post: state_msg(&e.post),
                energy_change: e.energy_change,
                impulse: e.impulse,
            },
        )
    }

    /// Logs a step summary on `/steps`, stamped at the step's end `t_start + period`.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn log_step(&mut self, s: &StepSummary) -> Result<(), LogError> {
        let t = s.t_start + s.period;
        let ns = self.stamp(t);
        self.emit(Topic::Steps, ns, &StepMsg::of(s, state_msg(&s.post_impact)))
    }

    /// Logs the outcome on `/outcome`, stamped at `t` (the final time).
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn log_outcome(&mut self, t: f64, outcome: &Outcome) -> Result<(), LogError> {
        let msg = outcome_msg(t, outcome);
        let ns = self.stamp(t);
        self.emit(Topic::Outcome, ns, &msg)
    }

    /// Registers `topic` with an explicit JSON Schema (named `schema_name`) before its first
    /// [`log_json`](Self::log_json). Registering a topic twice keeps the first schema.
    ///
    /// # Errors
    /// [`LogError::ReservedTopic`] for a fixed topic; [`LogError::Mcap`] when the writer fails.
    pub fn register_json(&mut self, topic: &str, schema_name: &str, schema: &Value) -> Result<(), LogError> {
        if Topic::from_name(topic).is_some() {
            return Err(LogError::ReservedTopic(topic.to_owned()));
        }
        if self.extra.contains_key(topic) {
            return Ok(());
        }
        let schema = schema.to_string();
        let sid = self
            .w
            .add_schema(schema_name, SCHEMA_ENCODING, schema.as_bytes())?;
        let id = self
            .w
            .add_channel(sid, topic, MESSAGE_ENCODING, &BTreeMap::new())?;
        self.extra.insert(topic.to_owned(), Chan { id, seq: 0 });
        if let Some(t) = &mut self.tee {
            t.channel(id, topic, schema_name, &schema);
        }
        self.registry
            .0
            .push((id, topic.to_owned(), schema_name.to_owned(), schema));
        Ok(())
    }

    /// Logs `value` on an extra `topic` (loop timing, diagnostics…) at time `t`. The first
    /// message on a topic registers it with a schema inferred from that value
    /// ([`infer_schema`]; named `ecc.` + the topic without its leading `/`, slashes as dots)
    /// unless [`register_json`](Self::register_json) came first. A non-object value is
    /// written as `{"value": value}`.
    ///
    /// # Errors
    /// [`LogError::ReservedTopic`] for a fixed topic; [`LogError::Mcap`] when the writer fails.
    pub fn log_json(&mut self, topic: &str, t: f64, value: &Value) -> Result<(), LogError> {
        let value = wrap_non_object(value);
        if !self.extra.contains_key(topic) {
            let name = format!("ecc.{}", topic.trim_start_matches('/').replace('/', "."));
            let schema = infer_schema(&name, &value);
            self.register_json(topic, &name, &schema)?;
        }
        let ns = self.stamp(t);
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, value.as_ref()).map_err(|source| LogError::Json {
            topic: topic.to_owned(),
            source,
        })?;
        let Some(chan) = self.extra.get_mut(topic) else {
            return Err(LogError::InvalidInput("extra topic was not registered"));
        };
        Self::write_buf(&mut self.w, &mut self.tee, chan, ns, &self.buf)
    }

    /// Logs a whole run in time order: every sample (the stick figure decimated, and always on
    /// the last sample), each event before the sample at its time, each step summary at its end,
    /// then the outcome with the final state and the number of integration steps. The same
    /// bytes as streaming the run ([`stream_sample`](Self::stream_sample), …).
    ///
    /// # Errors
    /// [`LogError::InvalidInput`] when the time-series columns differ in length (nothing is
    /// written then); [`LogError::Mcap`] when the writer fails.
    pub fn log_result(&mut self, r: &SimResult) -> Result<(), LogError> {
        let ts = &r.series;
        if !series_is_consistent(ts) {
            return Err(LogError::InvalidInput("time-series columns differ in length"));
        }
        for e in &r.events {
            self.stream_event(e);
        }
        for s in &r.steps {
            self.stream_step(s);
        }
        for i in 0..ts.len() {
            let s = SampleRecord::from_series(ts, i)
                .ok_or(LogError::InvalidInput("time-series columns differ in length"))?;
            self.stream_sample(&s)?;
        }
        self.stream_end(r.t_final, &r.outcome, &r.x_final, r.rk4_steps)
    }

    /// Streams one event of a run being written as it runs (see
    /// [`stream_sample`](Self::stream_sample)): it is written before the first sample not
    /// earlier than it.
    pub fn stream_event(&mut self, e: &StepEvent) {
        if e.kind == EventKind::HeelStrike {
            self.stream.heel_strikes += 1;
        }
        self.stream.held.push_event(*e);
    }

    /// Streams one step summary: written, stamped at its end, before the first sample not
    /// earlier than its end.
    pub fn stream_step(&mut self, s: &StepSummary) {
        self.stream.held.push_step(*s);
    }

    /// Streams one sample of a run being written as it runs, in the order of
    /// [`log_result`](Self::log_result) (the samples, events and steps of a run may come
    /// interleaved in any order that keeps each kind in time order, as
    /// [`crate::run::RunObserver`] calls come). The sample is held until the next one (or
    /// [`stream_end`](Self::stream_end)), so that the run's last sample gets a stick figure.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn stream_sample(&mut self, s: &SampleRecord) -> Result<(), LogError> {
        if let Some(p) = self.stream.pending.replace(*s) {
            self.flush_due(p.t)?;
            self.log_sample_inner(&p, false)?;
        }
        Ok(())
    }

    /// Ends a streamed run: the held sample (with a stick figure), the events and steps still
    /// held, and the outcome with the final state and the number of integration steps.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn stream_end(
        &mut self,
        t_final: f64,
        outcome: &Outcome,
        x_final: &CompassState,
        rk4_steps: u64,
    ) -> Result<(), LogError> {
        let msg = outcome_msg(t_final, outcome);
        self.stream_end_with(t_final, msg, x_final, rk4_steps)
    }

    /// [`stream_end`](Self::stream_end) for a run stopped by an interrupt before its end: the
    /// outcome's `kind` is `"interrupted"`, `walking` false, `reason` and `description` as given
    /// (`"sigint"`, `"interrupted by Ctrl-C (SIGINT) at t = 12.3 s"`).
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the writer fails.
    pub fn stream_interrupted(
        &mut self,
        t_final: f64,
        reason: &'static str,
        description: &str,
        x_final: &CompassState,
        rk4_steps: u64,
    ) -> Result<(), LogError> {
        let mut msg = outcome_msg(t_final, &Outcome::Walking { steps: 0 });
        msg.kind = "interrupted";
        msg.walking = false;
        msg.steps = None;
        msg.reason = Some(reason);
        msg.description = description.to_owned();
        self.stream_end_with(t_final, msg, x_final, rk4_steps)
    }

    fn stream_end_with(
        &mut self,
        t_final: f64,
        mut msg: OutcomeMsg,
        x_final: &CompassState,
        rk4_steps: u64,
    ) -> Result<(), LogError> {
        if let Some(p) = self.stream.pending.take() {
            self.flush_due(p.t)?;
            self.log_sample_inner(&p, true)?;
        }
        while let Some(d) = self.stream.held.pop_any() {
            self.log_due(d)?;
        }
        msg.steps = msg.steps.or(u32::try_from(self.stream.heel_strikes).ok());
        msg.x_final = Some(state_msg(x_final));
        msg.rk4_steps = Some(rk4_steps);
        let ns = self.stamp(t_final);
        self.emit(Topic::Outcome, ns, &msg)
    }

    /// Writes the held events and steps not later than `t`. A NaN time compares as "not
    /// later", so it is written now rather than never.
    fn flush_due(&mut self, t: f64) -> Result<(), LogError> {
        while let Some(d) = self.stream.held.pop_due(t) {
            self.log_due(d)?;
        }
        Ok(())
    }

    fn log_due(&mut self, d: Due<StepEvent, StepSummary>) -> Result<(), LogError> {
        match d {
            Due::Event(e) => self.log_event(&e),
            Due::Step(s) => self.log_step(&s),
        }
    }
    /// Writes the summary section and returns the underlying writer.
    ///
    /// # Errors
    /// [`LogError::Mcap`] when the last chunk or the summary cannot be written.
    pub fn finish(self) -> Result<W, LogError> {
        let McapLogger { mut w, .. } = self;
        w.finish()?;
        Ok(w.into_inner())
    }
}

fn state_msg(x: &CompassState) -> StateMsg {
    StateMsg {
        theta: [x.theta[0], x.theta[1]],
        dtheta: [x.dtheta[0], x.dtheta[1]],
    }
}

fn outcome_msg(t: f64, o: &Outcome) -> OutcomeMsg {
    let (kind, steps, reason) = match o {
        Outcome::Walking { steps } => ("walking", Some(*steps), None),
        Outcome::Fell { reason, .. } => ("fell", None, Some(fall_reason_code(*reason))),
        Outcome::Error { reason, .. } => ("error", None, Some(error_code(*reason))),
    };
    OutcomeMsg {
        t,
        kind,
        walking: o.is_walking(),
        steps,
        reason,
        description: o.to_string(),
        x_final: None,
        rk4_steps: None,
    }
}

fn fall_reason_code(r: FallReason) -> &'static str {
    match r {
        FallReason::HipTooLow => "hip_too_low",
        FallReason::Backward => "backward",
        FallReason::StanceFootLiftOff => "stance_foot_lift_off",
        FallReason::Slip => "slip",
        FallReason::NoLiftOffAtImpact => "no_lift_off_at_impact",
        FallReason::FootTipped => "foot_tipped",
        FallReason::StrikeWhileRolling => "strike_while_rolling",
    }
}

fn error_code(r: SimErrorKind) -> &'static str {
    match r {
        SimErrorKind::TooManyEvents => "too_many_events",
        SimErrorKind::NonFiniteState => "non_finite_state",
    }
}

fn model_metadata(p: &CompassParams) -> BTreeMap<String, String> {
    // In the order of `CompassParams::SPECS`.
    let values = [p.m_h, p.m, p.a, p.b, p.l, p.g, p.phi];
    CompassParams::SPECS
        .iter()
        .zip(values)
        .map(|(spec, v)| (spec.name.to_owned(), v.to_string()))
        .collect()
}
