//! The wire format of ecc's MCAP logs: topics, schema names, JSON Schemas and the message structs.
//!
//! Every channel is `message_encoding = "json"` with a `jsonschema` schema. The schemas are
//! written to satisfy Foxglove's JSON-Schema reader (`parseJsonSchema` in Foxglove's
//! `mcap-support`): every object has `properties`, every array has typed `items`, no type unions
//! and no `$ref`. A non-finite number is written as JSON `null` (serde_json's rule), so a field
//! declared `number` may hold `null`; its description says when that is expected.
//!
//! The Foxglove types (`foxglove.SceneUpdate`, `foxglove.FrameTransform`) use Foxglove's field
//! names exactly — that is what makes the 3D panel draw them. Their schemas are Foxglove's,
//! without descriptions and without the optional `message_id`/`lineage` fields.
//!
//! Coordinates: the walker is planar in the simulator's `(x forward, y up)`; in the 3D scene that
//! plane is Foxglove's `x`–`z` plane (`z` up, `y = 0`), frame `world`.

use core::fmt;
use serde::Serialize;
use serde_json::{json, Value};

/// MCAP message encoding of every channel.
pub const MESSAGE_ENCODING: &str = "json";
/// MCAP schema encoding of every schema.
pub const SCHEMA_ENCODING: &str = "jsonschema";

/// The fixed channels of an ecc log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// `/joint_state`: [`JointStateMsg`], every sample.
    JointState,
    /// `/torque`: [`TorqueMsg`], every sample.
    Torque,
    /// `/energy`: [`EnergyMsg`], every sample.
    Energy,
    /// `/contact`: [`ContactMsg`], every sample.
    Contact,
    /// `/events`: [`EventMsg`], one per event.
    Events,
    /// `/steps`: [`StepMsg`], one per completed step, stamped at the step's end.
    Steps,
    /// `/outcome`: [`OutcomeMsg`], one at the end of the run.
    Outcome,
    /// `/walker`: `foxglove.SceneUpdate`, the stick figure, every `scene_every`-th sample.
    Walker,
    /// `/tf`: `foxglove.FrameTransform`, `world → stance_foot` and `stance_foot → hip`, with the
    /// stick figure.
    Tf,
}

impl Topic {
    /// Every topic, in channel-id order.
    pub const ALL: [Topic; 9] = [
        Topic::JointState,
        Topic::Torque,
        Topic::Energy,
        Topic::Contact,
        Topic::Events,
        Topic::Steps,
        Topic::Outcome,
        Topic::Walker,
        Topic::Tf,
    ];

    /// Index into [`Topic::ALL`].
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The MCAP topic name.
    pub const fn name(self) -> &'static str {
        match self {
            Topic::JointState => "/joint_state",
            Topic::Torque => "/torque",
            Topic::Energy => "/energy",
            Topic::Contact => "/contact",
            Topic::Events => "/events",
            Topic::Steps => "/steps",
            Topic::Outcome => "/outcome",
            Topic::Walker => "/walker",
            Topic::Tf => "/tf",
        }
    }

    /// The schema name (Foxglove keys its built-in panels on `foxglove.*` names).
    pub const fn schema_name(self) -> &'static str {
        match self {
            Topic::JointState => "ecc.JointState",
            Topic::Torque => "ecc.Torque",
            Topic::Energy => "ecc.Energy",
            Topic::Contact => "ecc.Contact",
            Topic::Events => "ecc.StepEvent",
            Topic::Steps => "ecc.StepSummary",
            Topic::Outcome => "ecc.Outcome",
            Topic::Walker => "foxglove.SceneUpdate",
            Topic::Tf => "foxglove.FrameTransform",
        }
    }

    /// The JSON Schema of the topic's messages.
    pub fn schema(self) -> Value {
        match self {
            Topic::JointState => joint_state_schema(),
            Topic::Torque => torque_schema(),
            Topic::Energy => energy_schema(),
            Topic::Contact => contact_schema(),
            Topic::Events => event_schema(),
            Topic::Steps => step_schema(),
            Topic::Outcome => outcome_schema(),
            Topic::Walker => scene_update_schema(),
            Topic::Tf => frame_transform_schema(),
        }
    }

    /// The topic with this name, if it is one of the fixed channels.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }
}

// ---------------------------------------------------------------------------------------------
// ecc messages
// ---------------------------------------------------------------------------------------------

/// `/joint_state`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct JointStateMsg {
    /// Time, s.
    pub t: f64,
    /// `[theta1 (stance), theta2 (swing)]`, rad, from the true vertical.
    pub theta: [f64; 2],
    /// `[dtheta1, dtheta2]`, rad/s.
    pub dtheta: [f64; 2],
    /// Heel strikes before this sample.
    pub step: u32,
    /// Controller mode index.
    pub mode: u8,
}

/// `/torque`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TorqueMsg {
    /// Time, s.
    pub t: f64,
    /// `[u1 (ankle), u2 (hip)]`, N·m.
    pub u: [f64; 2],
    /// Controller status bits ([`ecc_core::control::Status::bits`]).
    pub status: u8,
    /// The status in words (`"ok"`, `"torque limited"`, …).
    pub status_text: StatusText,
}

/// `/energy`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnergyMsg {
    /// Time, s.
    pub t: f64,
    /// Total mechanical energy `E` (Eq. 9), J.
    #[serde(rename = "E")]
    pub e: f64,
    /// Virtual energy `E_phi` (Eq. 7), J.
    #[serde(rename = "E_phi")]
    pub e_phi: f64,
}

/// `/contact`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ContactMsg {
    /// Time, s.
    pub t: f64,
    /// ZMP from the ankle along the ground (Eq. 14), m; `null` when undefined (`R_n <= 0`).
    pub zmp: Option<f64>,
    /// Normal ground reaction `R_n`, N.
    pub r_n: f64,
    /// Tangential ground reaction `R_t`, N.
    pub r_t: f64,
    /// World position of the stance foot `[x, y]`, m.
    pub stance_foot: [f64; 2],
}

/// A state inside an event or a summary: `A` the angles' array (`[f64; 2]` for the compass,
/// `[f64; 3]` for the kneed biped).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StateMsg<A = [f64; 2]> {
    /// Angles, rad.
    pub theta: A,
    /// Rates, rad/s.
    pub dtheta: A,
}

/// `/events`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventMsg {
    /// Event time, s.
    pub t: f64,
    /// `"heel_strike"` or `"controller_switch"`.
    pub kind: &'static str,
    /// The switching surface's index for a controller switch, `null` for a heel strike.
    pub surface: Option<u8>,
    /// Heel strikes before this event.
    pub step: u32,
    /// State just before.
    pub pre: StateMsg,
    /// State just after (relabelled after a heel strike).
    pub post: StateMsg,
    /// Mechanical-energy change at the event, J.
    pub energy_change: f64,
    /// Ground impulse at the new stance foot `[x, y]`, N·s.
    pub impulse: [f64; 2],
}

/// `/steps` (and the common part of the kneed biped's `/kneed/steps`): a
/// [`crate::record::StepSummary`] as logged, `P` its post-impact state's message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepMsg<P = StateMsg> {
    /// End of the step (its heel strike), s — the message's time.
    pub t: f64,
    /// Step number, 0-based.
    pub index: u32,
    /// Start time, s.
    pub t_start: f64,
    /// Duration, s.
    pub period: f64,
    /// Step length along the ground, m.
    pub length: f64,
    /// `length / period`, m/s.
    pub speed: f64,
    /// Mechanical work put in, J.
    pub energy_input: f64,
    /// Positive-and-negative actuator work, J.
    pub actuator_work: f64,
    /// Cost of transport.
    pub cost_of_transport: f64,
    /// Largest `|u1|`, N·m.
    pub max_abs_u1: f64,
    /// Largest `|u2|`, N·m.
    pub max_abs_u2: f64,
    /// ZMP range `[min, max]`, m (`null` entries when the ZMP was never defined).
    pub zmp_range: [f64; 2],
    /// Post-impact state at the step's end.
    pub post_impact: P,
}

impl<P> StepMsg<P> {
    /// The message of a step summary of any walker, stamped at its end, with its post-impact
    /// state's message.
    pub fn of<S, D>(s: &crate::record::StepSummary<S, D>, post_impact: P) -> Self {
        StepMsg {
            t: s.t_start + s.period,
            index: s.index,
            t_start: s.t_start,
            period: s.period,
            length: s.length,
            speed: s.speed,
            energy_input: s.energy_input,
            actuator_work: s.actuator_work,
            cost_of_transport: s.cost_of_transport,
            max_abs_u1: s.max_abs_u1,
            max_abs_u2: s.max_abs_u2,
            zmp_range: s.zmp_range,
            post_impact,
        }
    }
}

/// `/outcome`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutcomeMsg {
    /// Final time, s.
    pub t: f64,
    /// `"walking"`, `"fell"`, `"error"`, or `"interrupted"` for a streamed run stopped by a signal.
    pub kind: &'static str,
    /// Whether the walker was still walking.
    pub walking: bool,
    /// Heel strikes (for `"walking"`; `null` otherwise unless known).
    pub steps: Option<u32>,
    /// Machine-readable reason (`"hip_too_low"`, `"too_many_events"`, …), `null` when walking.
    pub reason: Option<&'static str>,
    /// The outcome in words.
    pub description: String,
    /// Final state (written by [`crate::log::write_result`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub x_final: Option<StateMsg>,
    /// Integration steps taken (written by [`crate::log::write_result`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rk4_steps: Option<u64>,
}

/// A controller status serialized as its readable text, without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StatusText(pub u8);

impl fmt::Display for StatusText {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use ecc_core::control::Status;
        let known = [
            Status::DENOMINATOR_SATURATED,
            Status::TORQUE_LIMITED,
            Status::NON_FINITE_STATE,
            Status::NON_FINITE_OUTPUT,
        ];
        let mut s = Status::OK;
        let mut known_bits = 0u8;
        for flag in known {
            known_bits |= flag.bits();
            if self.0 & flag.bits() != 0 {
                s |= flag;
            }
        }
        let unknown = self.0 & !known_bits;
        if unknown == 0 {
            write!(f, "{s}")
        } else if s.is_ok() {
            write!(f, "unknown bits {unknown:#04x}")
        } else {
            write!(f, "{s}, unknown bits {unknown:#04x}")
        }
    }
}

impl Serialize for StatusText {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

// ---------------------------------------------------------------------------------------------
// Foxglove messages (field names exactly as in Foxglove's schemas)
// ---------------------------------------------------------------------------------------------

/// `time` / `duration`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FgTime {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

impl FgTime {
    /// From nanoseconds.
    pub const fn from_nanos(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }
    /// Zero (a `lifetime` of zero means "until replaced").
    pub const ZERO: FgTime = FgTime { sec: 0, nsec: 0 };
}

/// `foxglove.Vector3` / `foxglove.Point3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgVec3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

impl FgVec3 {
    /// A point of the walker's plane, `(x, y_up)` → `(x, 0, y_up)`.
    pub const fn planar(x: f64, y_up: f64) -> Self {
        Self { x, y: 0.0, z: y_up }
    }
    /// Equal sizes on every axis.
    pub const fn splat(v: f64) -> Self {
        Self { x: v, y: v, z: v }
    }
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgQuat {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl FgQuat {
    /// No rotation.
    pub const IDENTITY: FgQuat = FgQuat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };
    /// Rotation by the walker's angle `q` (from the vertical toward +x): about Foxglove's `+y`,
    /// which turns `+z` toward `+x`.
    pub fn walker_angle(q: f64) -> Self {
        let (s, c) = (0.5 * q).sin_cos();
        Self {
            x: 0.0,
            y: s,
            z: 0.0,
            w: c,
        }
    }
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgPose {
    /// Position.
    pub position: FgVec3,
    /// Orientation.
    pub orientation: FgQuat,
}

impl FgPose {
    /// The identity pose.
    pub const IDENTITY: FgPose = FgPose {
        position: FgVec3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        },
        orientation: FgQuat::IDENTITY,
    };
    /// At `p`, not rotated.
    pub const fn at(p: FgVec3) -> Self {
        Self {
            position: p,
            orientation: FgQuat::IDENTITY,
        }
    }
}

/// `foxglove.Color`, components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgColor {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha.
    pub a: f64,
}

impl FgColor {
    /// Opaque colour.
    pub const fn rgb(r: f64, g: f64, b: f64) -> Self {
        Self { r, g, b, a: 1.0 }
    }
}

/// `foxglove.LineType`.
pub mod line_type {
    /// Connected segments 0-1, 1-2, …
    pub const LINE_STRIP: u32 = 0;
    /// Closed polygon.
    pub const LINE_LOOP: u32 = 1;
    /// Separate segments 0-1, 2-3, …
    pub const LINE_LIST: u32 = 2;
}

/// An empty list in a Foxglove message (serializes as `[]`).
pub type Empty = [u8; 0];

/// `foxglove.LinePrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgLine<'a> {
    /// [`line_type`].
    #[serde(rename = "type")]
    pub kind: u32,
    /// Origin of the points.
    pub pose: FgPose,
    /// Thickness (world units unless `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in screen pixels.
    pub scale_invariant: bool,
    /// Points.
    pub points: &'a [FgVec3],
    /// Colour of the whole line.
    pub color: FgColor,
    /// Per-point colours (empty: use `color`).
    pub colors: Empty,
    /// Indices (empty: no indexing).
    pub indices: Empty,
}

/// `foxglove.SpherePrimitive`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgSphere {
    /// Centre.
    pub pose: FgPose,
    /// Diameters along each axis.
    pub size: FgVec3,
    /// Colour.
    pub color: FgColor,
}

/// `foxglove.SceneEntity` with lines and spheres (the other primitive lists are empty).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgEntity<'a> {
    /// Timestamp.
    pub timestamp: FgTime,
    /// Frame of reference.
    pub frame_id: &'a str,
    /// Identifier: an entity replaces an earlier one with the same id on the same topic.
    pub id: &'a str,
    /// Zero: visible until replaced.
    pub lifetime: FgTime,
    /// Whether the entity follows `frame_id` when that frame moves.
    pub frame_locked: bool,
    /// Key/value metadata (none).
    pub metadata: Empty,
    /// Arrows (none).
    pub arrows: Empty,
    /// Cubes (none).
    pub cubes: Empty,
    /// Spheres.
    pub spheres: &'a [FgSphere],
    /// Cylinders (none).
    pub cylinders: Empty,
    /// Lines.
    pub lines: &'a [FgLine<'a>],
    /// Triangles (none).
    pub triangles: Empty,
    /// Texts (none).
    pub texts: Empty,
    /// Models (none).
    pub models: Empty,
}

/// `foxglove.SceneUpdate` without deletions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgSceneUpdate<'a> {
    /// Deletions (none).
    pub deletions: Empty,
    /// Entities to add or replace.
    pub entities: &'a [FgEntity<'a>],
}

/// `foxglove.FrameTransform`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FgFrameTransform<'a> {
    /// Timestamp.
    pub timestamp: FgTime,
    /// Parent frame.
    pub parent_frame_id: &'a str,
    /// Child frame.
    pub child_frame_id: &'a str,
    /// Position of the child's origin in the parent.
    pub translation: FgVec3,
    /// Orientation of the child in the parent.
    pub rotation: FgQuat,
}

// ---------------------------------------------------------------------------------------------
// JSON Schemas
// ---------------------------------------------------------------------------------------------

fn typed(ty: &str, description: &str) -> Value {
    if description.is_empty() {
        json!({ "type": ty })
    } else {
        json!({ "type": ty, "description": description })
    }
}
// Builders of the schemas in this module's convention (module docs), for the channels of other
// crates too (the hardware log's); `d` is the description, omitted when empty.

/// `{"type": "number"}`.
pub fn number(d: &str) -> Value {
    typed("number", d)
}
/// A non-negative integer.
pub fn integer(d: &str) -> Value {
    json!({ "type": "integer", "minimum": 0, "description": d })
}
/// `{"type": "string"}`.
pub fn string(d: &str) -> Value {
    typed("string", d)
}
/// `{"type": "boolean"}`.
pub fn boolean(d: &str) -> Value {
    typed("boolean", d)
}
/// An array of exactly `n` numbers.
pub fn numbers(n: usize, d: &str) -> Value {
    json!({
        "type": "array", "items": { "type": "number" },
        "minItems": n, "maxItems": n, "description": d,
    })
}
/// An array of exactly `n` non-negative integers.
pub fn integers(n: usize, d: &str) -> Value {
    json!({
        "type": "array", "items": { "type": "integer", "minimum": 0 },
        "minItems": n, "maxItems": n, "description": d,
    })
}
/// An array of `items`.
pub fn array_of(items: Value, d: &str) -> Value {
    json!({ "type": "array", "items": items, "description": d })
}

/// An object (titled `title` unless empty) whose properties are all required except
/// `optional`.
pub fn object(title: &str, description: &str, props: Vec<(&str, Value)>, optional: &[&str]) -> Value {
    let required: Vec<&str> = props
        .iter()
        .map(|(k, _)| *k)
        .filter(|k| !optional.contains(k))
        .collect();
    let mut o = serde_json::Map::new();
    if !title.is_empty() {
        o.insert("title".into(), title.into());
    }
    if !description.is_empty() {
        o.insert("description".into(), description.into());
    }
    o.insert("type".into(), "object".into());
    o.insert(
        "properties".into(),
        Value::Object(props.into_iter().map(|(k, v)| (k.to_owned(), v)).collect()),
    );
    o.insert("required".into(), json!(required));
    Value::Object(o)
}

fn state_schema(d: &str) -> Value {
    object(
        "",
        d,
        vec![
            ("theta", numbers(2, "[theta1, theta2], rad")),
            ("dtheta", numbers(2, "[dtheta1, dtheta2], rad/s")),
        ],
        &[],
    )
}

fn joint_state_schema() -> Value {
    object(
        "ecc.JointState",
        "Compass-biped joint state (angles from the true vertical, positive toward +x)",
        vec![
            ("t", number("time, s")),
            ("theta", numbers(2, "[theta1 (stance), theta2 (swing)], rad")),
            ("dtheta", numbers(2, "[dtheta1, dtheta2], rad/s")),
            ("step", integer("heel strikes before this sample")),
            ("mode", integer("controller mode index")),
        ],
        &[],
    )
}

fn torque_schema() -> Value {
    object(
        "ecc.Torque",
        "Commanded torques and the controller's status",
        vec![
            ("t", number("time, s")),
            ("u", numbers(2, "[u1 (ankle), u2 (hip)], N m")),
            (
                "status",
                integer("status bits: 1 denominator saturated, 2 torque limited, 4 non-finite state, 8 non-finite output"),
            ),
            ("status_text", string("status in words (\"ok\" when exact)")),
        ],
        &[],
    )
}

fn energy_schema() -> Value {
    object(
        "ecc.Energy",
        "Mechanical energies",
        vec![
            ("t", number("time, s")),
            (
                "E",
                number("total energy E (Eq. 9), J, zero potential at the stance foot"),
            ),
            ("E_phi", number("virtual energy E_phi (Eq. 7), J")),
        ],
        &[],
    )
}

fn contact_schema() -> Value {
    object(
        "ecc.Contact",
        "Ground contact of the stance foot",
        vec![
            ("t", number("time, s")),
            (
                "zmp",
                number("ZMP from the ankle along the ground (Eq. 14), m; null when R_n <= 0"),
            ),
            ("r_n", number("normal ground reaction R_n, N")),
            ("r_t", number("tangential ground reaction R_t, N")),
            (
                "stance_foot",
                numbers(2, "world position of the stance foot [x, y], m"),
            ),
        ],
        &[],
    )
}

fn event_schema() -> Value {
    object(
        "ecc.StepEvent",
        "An event located inside its integration step",
        vec![
            ("t", number("event time, s")),
            ("kind", string("heel_strike or controller_switch")),
            (
                "surface",
                integer("switching surface index (controller_switch); null for heel_strike"),
            ),
            ("step", integer("heel strikes before this event")),
            ("pre", state_schema("state just before")),
            (
                "post",
                state_schema("state just after (relabelled after a heel strike)"),
            ),
            (
                "energy_change",
                number("mechanical-energy change at the event, J"),
            ),
            (
                "impulse",
                numbers(2, "ground impulse at the new stance foot [x, y], N s"),
            ),
        ],
        &[],
    )
}

fn step_schema() -> Value {
    object(
        "ecc.StepSummary",
        "Summary of one walking step, stamped at its end",
        step_properties(state_schema("post-impact state at the step's end")),
        &[],
    )
}

/// The properties of a [`StepMsg`] of any walker, `post_impact` its post-impact state's schema:
/// `/steps`, and the common part of the kneed biped's `/kneed/steps`.
pub(crate) fn step_properties(post_impact: Value) -> Vec<(&'static str, Value)> {
    vec![
        ("t", number("end of the step, s")),
        ("index", integer("step number, 0-based")),
        ("t_start", number("start time, s")),
        ("period", number("duration, s")),
        ("length", number("step length along the ground, m")),
        ("speed", number("length / period, m/s")),
        ("energy_input", number("mechanical work put in, J")),
        ("actuator_work", number("positive-and-negative actuator work, J")),
        ("cost_of_transport", number("actuator_work / (m_total g length)")),
        ("max_abs_u1", number("largest |u1|, N m")),
        ("max_abs_u2", number("largest |u2|, N m")),
        (
            "zmp_range",
            numbers(2, "ZMP [min, max], m; null when never defined"),
        ),
        ("post_impact", post_impact),
    ]
}

fn outcome_schema() -> Value {
    object(
        "ecc.Outcome",
        "Why the run ended",
        vec![
            ("t", number("final time, s")),
            ("kind", string("walking, fell or error")),
            ("walking", boolean("still walking at the end")),
            ("steps", integer("heel strikes (null unless known)")),
            ("reason", string("machine-readable reason; null when walking")),
            ("description", string("the outcome in words")),
            ("x_final", state_schema("final state")),
            ("rk4_steps", integer("integration steps taken")),
        ],
        &["x_final", "rk4_steps"],
    )
}

// --- Foxglove ---

fn fg_time(title: &str) -> Value {
    let sec = if title == "time" {
        json!({ "type": "integer", "minimum": 0 })
    } else {
        json!({ "type": "integer" })
    };
    json!({
        "type": "object", "title": title,
        "properties": {
            "sec": sec,
            "nsec": { "type": "integer", "minimum": 0, "maximum": 999_999_999 },
        },
    })
}
fn fg_xyz(title: &str) -> Value {
    let p = || vec![("x", number("")), ("y", number("")), ("z", number(""))];
    object(title, "", p(), &[])
}
fn fg_vector3() -> Value {
    fg_xyz("foxglove.Vector3")
}
fn fg_point3() -> Value {
    fg_xyz("foxglove.Point3")
}
fn fg_quaternion() -> Value {
    let p = vec![
        ("x", number("")),
        ("y", number("")),
        ("z", number("")),
        ("w", number("")),
    ];
    object("foxglove.Quaternion", "", p, &[])
}
fn fg_pose() -> Value {
    object(
        "foxglove.Pose",
        "",
        vec![("position", fg_vector3()), ("orientation", fg_quaternion())],
        &[],
    )
}
fn fg_color() -> Value {
    let p = vec![
        ("r", number("")),
        ("g", number("")),
        ("b", number("")),
        ("a", number("")),
    ];
    object("foxglove.Color", "", p, &[])
}
fn fg_indices() -> Value {
    array_of(json!({ "type": "integer", "minimum": 0 }), "")
}

fn fg_primitives() -> Vec<(&'static str, Value)> {
    let arrow = object(
        "foxglove.ArrowPrimitive",
        "",
        vec![
            ("pose", fg_pose()),
            ("shaft_length", number("")),
            ("shaft_diameter", number("")),
            ("head_length", number("")),
            ("head_diameter", number("")),
            ("color", fg_color()),
        ],
        &[],
    );
    let cube = object(
        "foxglove.CubePrimitive",
        "",
        vec![("pose", fg_pose()), ("size", fg_vector3()), ("color", fg_color())],
        &[],
    );
    let sphere = object(
        "foxglove.SpherePrimitive",
        "",
        vec![("pose", fg_pose()), ("size", fg_vector3()), ("color", fg_color())],
        &[],
    );
    let cylinder = object(
        "foxglove.CylinderPrimitive",
        "",
        vec![
            ("pose", fg_pose()),
            ("size", fg_vector3()),
            ("bottom_scale", number("")),
            ("top_scale", number("")),
            ("color", fg_color()),
        ],
        &[],
    );
    let line_type = json!({
        "title": "foxglove.LineType",
        "oneOf": [
            { "title": "LINE_STRIP", "const": line_type::LINE_STRIP },
            { "title": "LINE_LOOP", "const": line_type::LINE_LOOP },
            { "title": "LINE_LIST", "const": line_type::LINE_LIST },
        ],
    });
    let line = object(
        "foxglove.LinePrimitive",
        "",
        vec![
            ("type", line_type),
            ("pose", fg_pose()),
            ("thickness", number("")),
            ("scale_invariant", boolean("")),
            ("points", array_of(fg_point3(), "")),
            ("color", fg_color()),
            ("colors", array_of(fg_color(), "")),
            ("indices", fg_indices()),
        ],
        &[],
    );
    let triangles = object(
        "foxglove.TriangleListPrimitive",
        "",
        vec![
            ("pose", fg_pose()),
            ("points", array_of(fg_point3(), "")),
            ("color", fg_color()),
            ("colors", array_of(fg_color(), "")),
            ("indices", fg_indices()),
        ],
        &[],
    );
    let text = object(
        "foxglove.TextPrimitive",
        "",
        vec![
            ("pose", fg_pose()),
            ("billboard", boolean("")),
            ("font_size", number("")),
            ("scale_invariant", boolean("")),
            ("color", fg_color()),
            ("text", string("")),
        ],
        &[],
    );
    let model = object(
        "foxglove.ModelPrimitive",
        "",
        vec![
            ("pose", fg_pose()),
            ("scale", fg_vector3()),
            ("color", fg_color()),
            ("override_color", boolean("")),
            ("url", string("")),
            ("media_type", string("")),
            ("data", json!({ "type": "string", "contentEncoding": "base64" })),
        ],
        &[],
    );
    vec![
        ("arrows", array_of(arrow, "")),
        ("cubes", array_of(cube, "")),
        ("spheres", array_of(sphere, "")),
        ("cylinders", array_of(cylinder, "")),
        ("lines", array_of(line, "")),
        ("triangles", array_of(triangles, "")),
        ("texts", array_of(text, "")),
        ("models", array_of(model, "")),
    ]
}

fn scene_update_schema() -> Value {
    let kv = object(
        "foxglove.KeyValuePair",
        "",
        vec![("key", string("")), ("value", string(""))],
        &[],
    );
    let mut entity_props = vec![
        ("timestamp", fg_time("time")),
        ("frame_id", string("")),
        ("id", string("")),
        ("lifetime", fg_time("duration")),
        ("frame_locked", boolean("")),
        ("metadata", array_of(kv, "")),
    ];
    entity_props.extend(fg_primitives());
    let entity = object("foxglove.SceneEntity", "", entity_props, &[]);
    let deletion_type = json!({
        "title": "foxglove.SceneEntityDeletionType",
        "oneOf": [
            { "title": "MATCHING_ID", "const": 0 },
            { "title": "ALL", "const": 1 },
        ],
    });
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        "",
        vec![
            ("timestamp", fg_time("time")),
            ("type", deletion_type),
            ("id", string("")),
        ],
        &[],
    );
    object(
        "foxglove.SceneUpdate",
        "An update to the entities displayed in a 3D scene",
        vec![
            ("deletions", array_of(deletion, "Scene entities to delete")),
            ("entities", array_of(entity, "Scene entities to add or replace")),
        ],
        &[],
    )
}

fn frame_transform_schema() -> Value {
    object(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        vec![
            ("timestamp", fg_time("time")),
            ("parent_frame_id", string("")),
            ("child_frame_id", string("")),
            ("translation", fg_vector3()),
            ("rotation", fg_quaternion()),
        ],
        &[],
    )
}

/// A JSON Schema that Foxglove's reader accepts, inferred from one value: numbers, integers,
/// strings, booleans, objects, and arrays of those (typed by their first element). `null`s,
/// nested arrays and empty arrays are left out of the schema (the values are still logged).
/// A non-object value gets a schema for `{"value": ...}` — see [`wrap_non_object`].
pub fn infer_schema(title: &str, value: &Value) -> Value {
    fn item(v: &Value) -> Option<Value> {
        Some(match v {
            Value::Bool(_) => json!({ "type": "boolean" }),
            Value::Number(n) if n.is_u64() => json!({ "type": "integer" }),
            Value::Number(_) => json!({ "type": "number" }),
            Value::String(_) => json!({ "type": "string" }),
            Value::Object(m) => obj(m),
            Value::Array(a) => match a.first() {
                Some(Value::Array(_)) | Some(Value::Null) | None => return None,
                Some(first) => json!({ "type": "array", "items": item(first)? }),
            },
            Value::Null => return None,
        })
    }
    fn obj(m: &serde_json::Map<String, Value>) -> Value {
        let props: serde_json::Map<String, Value> = m
            .iter()
            .filter_map(|(k, v)| Some((k.clone(), item(v)?)))
            .collect();
        json!({ "type": "object", "properties": props })
    }
    let mut s = match value {
        Value::Object(m) => obj(m),
        other => {
            let mut m = serde_json::Map::new();
            m.insert("value".into(), other.clone());
            obj(&m)
        }
    };
    if let Value::Object(o) = &mut s {
        o.insert("title".into(), title.into());
    }
    s
}

/// `value` itself when it is a JSON object, else `{"value": value}` (Foxglove needs objects).
pub fn wrap_non_object(value: &Value) -> std::borrow::Cow<'_, Value> {
    match value {
        Value::Object(_) => std::borrow::Cow::Borrowed(value),
        other => std::borrow::Cow::Owned(json!({ "value": other })),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rules of Foxglove's `parseJsonSchema` (mcap-support): a root `object` with
    /// `properties`; each property a `oneOf` of numeric consts, or a scalar type, an object
    /// (recursively), or an array whose `items` is a scalar type or an object.
    fn check_foxglove(schema: &Value, path: &str) {
        assert_eq!(schema["type"], "object", "{path}: not an object");
        let props = schema["properties"]
            .as_object()
            .unwrap_or_else(|| panic!("{path}: no properties"));
        for (name, p) in props {
            let here = format!("{path}.{name}");
            if let Some(alts) = p.get("oneOf") {
                let alts = alts.as_array().unwrap();
                assert!(alts.iter().all(|a| a["const"].is_number()), "{here}: oneOf");
                continue;
            }
            match p["type"].as_str() {
                Some("boolean" | "number" | "integer") => {}
                Some("string") => assert!(
                    p.get("contentEncoding").is_none() || p["contentEncoding"] == "base64",
                    "{here}"
                ),
                Some("object") => check_foxglove(p, &here),
                Some("array") => match p["items"]["type"].as_str() {
                    Some("boolean" | "number" | "integer" | "string") => {}
                    Some("object") => check_foxglove(&p["items"], &here),
                    other => panic!("{here}: array items of type {other:?}"),
                },
                other => panic!("{here}: type {other:?}"),
            }
        }
    }

    #[test]
    fn schemas_are_foxglove_readable() {
        for t in Topic::ALL {
            let s = t.schema();
            assert_eq!(s["title"], t.schema_name());
            check_foxglove(&s, t.name());
        }
    }

    #[test]
    fn topic_names_round_trip() {
        for (i, t) in Topic::ALL.into_iter().enumerate() {
            assert_eq!(t.index(), i);
            assert_eq!(Topic::from_name(t.name()), Some(t));
        }
        assert_eq!(Topic::from_name("/loop_timing"), None);
    }

    #[test]
    fn inferred_schema_is_foxglove_readable() {
        let v = json!({
            "dt": 0.001, "overruns": 3, "name": "rt", "ok": true, "nested": { "a": [1.0, 2.0] },
            "skip_null": null, "skip_empty": [], "skip_nested": [[1]], "objs": [{ "k": -1 }],
        });
        let s = infer_schema("x", &v);
        check_foxglove(&s, "x");
        let props = s["properties"].as_object().unwrap();
        assert!(!props.contains_key("skip_null") && !props.contains_key("skip_nested"));
        assert_eq!(props["overruns"]["type"], "integer");
        assert_eq!(props["objs"]["items"]["properties"]["k"]["type"], "number");
        check_foxglove(&infer_schema("y", &json!(3.5)), "y");
    }

    #[test]
    fn non_finite_numbers_become_null() {
        let m = EnergyMsg {
            t: f64::NAN,
            e: f64::INFINITY,
            e_phi: -f64::INFINITY,
        };
        assert_eq!(
            serde_json::to_string(&m).unwrap(),
            r#"{"t":null,"E":null,"E_phi":null}"#
        );
    }

    #[test]
    fn status_text_reads_the_bits() {
        assert_eq!(StatusText(0).to_string(), "ok");
        assert_eq!(StatusText(3).to_string(), "denominator saturated, torque limited");
        assert_eq!(StatusText(0x12).to_string(), "torque limited, unknown bits 0x10");
        assert_eq!(StatusText(0x80).to_string(), "unknown bits 0x80");
    }

    #[test]
    fn time_splits_nanoseconds() {
        assert_eq!(FgTime::from_nanos(3_000_000_007), FgTime { sec: 3, nsec: 7 });
    }
}
