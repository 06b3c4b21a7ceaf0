//! The stick figure: a sample drawn as a `foxglove.SceneUpdate` and as frame transforms.
//!
//! Entity `walker` (frame `world`): the stance leg (blue) and swing leg (orange) as lines from
//! each foot to the hip, spheres for the hip and the two leg masses, and a red sphere at the ZMP
//! when it is defined; with [`SampleRecord::feet`] also the stance and swing feet as lines from
//! heel to toe through each ankle, rotated by each foot's absolute angle `psi` (toward the toe
//! along `(cos psi, -sin psi)`), and a thin line for the stance sole's extent on the ground (from
//! the pivot edge while the stance foot rolls). [`write_figure`] draws the same figure alone
//! under another id and in muted colours (the virtual robot's truth, `robot_truth`). Entity `ground`: the walking surface through the stance foot, tilted by the
//! slope `phi` (downhill toward +x). Sizes scale with the leg length `l`.

use super::logger::SampleRecord;
use super::schema::{
    line_type, FgColor, FgEntity, FgFrameTransform, FgLine, FgPose, FgQuat, FgSceneUpdate, FgSphere, FgTime,
    FgVec3,
};
use ecc_core::model::compass::CompassModel;
use nalgebra::Vector2;

const STANCE: FgColor = FgColor::rgb(0.12, 0.47, 0.71);
const SWING: FgColor = FgColor::rgb(1.0, 0.50, 0.05);
const HIP: FgColor = FgColor::rgb(0.20, 0.20, 0.20);
const ZMP: FgColor = FgColor::rgb(0.84, 0.15, 0.16);
const GROUND: FgColor = FgColor::rgb(0.55, 0.55, 0.55);

/// The world frame.
pub const WORLD_FRAME: &str = "world";
/// The frame at the stance foot (translated, not rotated).
pub const STANCE_FOOT_FRAME: &str = "stance_foot";
/// The frame at the hip, its `z` axis along the stance leg.
pub const HIP_FRAME: &str = "hip";

/// A line strip through `points` in the world frame.
fn strip(points: &[FgVec3], thickness: f64, color: FgColor) -> FgLine<'_> {
    FgLine {
        kind: line_type::LINE_STRIP,
        pose: FgPose::IDENTITY,
        thickness,
        scale_invariant: false,
        points,
        color,
        colors: [],
        indices: [],
    }
}

/// An entity in the world frame that stays until replaced.
fn entity<'a>(stamp: FgTime, id: &'a str, spheres: &'a [FgSphere], lines: &'a [FgLine<'a>]) -> FgEntity<'a> {
    FgEntity {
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
    }
}

/// The colours of one figure.
#[derive(Debug, Clone, Copy)]
struct Palette {
    stance: FgColor,
    swing: FgColor,
    hip: FgColor,
    zmp: FgColor,
    sole: FgColor,
}

const WALKER: Palette = Palette {
    stance: STANCE,
    swing: SWING,
    hip: HIP,
    zmp: ZMP,
    sole: GROUND,
};

/// The muted figure drawn beside the walker (the virtual robot's ground truth).
const MUTED: Palette = Palette {
    stance: FgColor::rgb(0.45, 0.58, 0.68),
    swing: FgColor::rgb(0.78, 0.64, 0.50),
    hip: FgColor::rgb(0.55, 0.55, 0.55),
    zmp: FgColor::rgb(0.72, 0.48, 0.48),
    sole: FgColor::rgb(0.70, 0.70, 0.70),
};

/// How [`super::McapLogger::log_figure`] draws a figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum FigureStyle {
    /// The walker's colours (blue stance leg, orange swing leg).
    #[default]
    Normal,
    /// Muted colours, for a second figure beside the walker (e.g. a robot's ground truth).
    Muted,
}

impl FigureStyle {
    fn palette(self) -> Palette {
        match self {
            Self::Normal => WALKER,
            Self::Muted => MUTED,
        }
    }
}

/// The direction along a foot rotated to the absolute angle `psi`, toward its toe:
/// `(cos psi, -sin psi)` (flat on the slope at `psi = phi`: downhill along the ground).
pub fn foot_direction(psi: f64) -> [f64; 2] {
    let (s, c) = psi.sin_cos();
    [c, -s]
}

/// The points of one figure: its lines and spheres, in the world frame.
struct Figure {
    /// Stance leg, swing leg, then (with feet) stance foot, swing foot, stance sole on the ground.
    pts: [[FgVec3; 2]; 5],
    n_lines: usize,
    spheres: [FgSphere; 4],
    n_spheres: usize,
    /// Along the surface from the stance foot.
    ground: [FgVec3; 2],
}

fn figure(model: &CompassModel, s: &SampleRecord, pal: Palette) -> Figure {
    let p = model.params();
    let l = p.l;
    let [fx, fy] = s.stance_foot;
    let k = model.kinematics(&Vector2::new(s.theta[0], s.theta[1]));
    let at = |v: Vector2<f64>| FgVec3::planar(fx + v[0], fy + v[1]);
    let foot = FgVec3::planar(fx, fy);
    let hip = at(k.hip);
    // Along the surface, downhill toward +x.
    let (sp, cp) = p.phi.sin_cos();
    let along = |d: f64| FgVec3::planar(fx + d * cp, fy - d * sp);

    let swing_foot = at(k.swing_foot);
    let mut pts = [[foot, hip], [swing_foot, hip], [foot; 2], [foot; 2], [foot; 2]];
    let mut n_lines = 2;
    if let Some(f) = &s.feet {
        // A foot from heel to toe through its ankle, rotated by its absolute angle.
        let sole = |ankle: FgVec3, psi: f64| {
            let [dx, dz] = foot_direction(psi);
            [
                FgVec3::planar(ankle.x - f.heel * dx, ankle.z - f.heel * dz),
                FgVec3::planar(ankle.x + f.toe * dx, ankle.z + f.toe * dz),
            ]
        };
        pts[2] = sole(foot, f.psi[0]);
        pts[3] = sole(swing_foot, f.psi[1]);
        // The sole's extent on the ground: under the flat foot, or where the rolling foot's
        // pivot edge touches it.
        pts[4] = match f.pivot {
            Some(e) if e.is_finite() => {
                let [dx, dz] = foot_direction(f.psi[0]);
                let (px, pz) = (fx + e * dx, fy + e * dz);
                let g = |d: f64| FgVec3::planar(px + (d - e) * cp, pz - (d - e) * sp);
                [g(-f.heel), g(f.toe)]
            }
            _ => [along(-f.heel), along(f.toe)],
        };
        n_lines = 5;
    }
    let sphere = |c: FgVec3, d: f64, color: FgColor| FgSphere {
        pose: FgPose::at(c),
        size: FgVec3::splat(d),
        color,
    };
    let mut spheres = [
        sphere(hip, 0.12 * l, pal.hip),
        sphere(at(k.stance_mass), 0.08 * l, pal.stance),
        sphere(at(k.swing_mass), 0.08 * l, pal.swing),
        sphere(foot, 0.05 * l, pal.zmp),
    ];
    let n_spheres = match s.zmp {
        Some(z) if z.is_finite() => {
            spheres[3].pose = FgPose::at(along(z));
            4
        }
        _ => 3,
    };
    Figure {
        pts,
        n_lines,
        spheres,
        n_spheres,
        ground: [along(-4.0 * l), along(4.0 * l)],
    }
}

/// The lines of a figure.
fn lines<'a>(f: &'a Figure, l: f64, pal: Palette) -> [FgLine<'a>; 5] {
    [
        strip(&f.pts[0], 0.03 * l, pal.stance),
        strip(&f.pts[1], 0.03 * l, pal.swing),
        strip(&f.pts[2], 0.02 * l, pal.stance),
        strip(&f.pts[3], 0.02 * l, pal.swing),
        strip(&f.pts[4], 0.006 * l, pal.sole),
    ]
}

/// Serializes the scene of sample `s` into `buf` (appending): entities `walker` and `ground`.
/// With [`SampleRecord::feet`], the walker's lines go on with the stance foot, the swing foot
/// and the stance sole's extent on the ground (in that order, after the two legs); without, the
/// scene is what it was before feet were drawn, byte for byte.
pub(crate) fn write_scene(
    buf: &mut Vec<u8>,
    model: &CompassModel,
    s: &SampleRecord,
    stamp: FgTime,
) -> serde_json::Result<()> {
    let l = model.params().l;
    let f = figure(model, s, WALKER);
    let lines = lines(&f, l, WALKER);
    let ground = [strip(&f.ground, 0.015 * l, GROUND)];
    let entities = [
        entity(stamp, "walker", &f.spheres[..f.n_spheres], &lines[..f.n_lines]),
        entity(stamp, "ground", &[], &ground),
    ];
    serde_json::to_writer(
        buf,
        &FgSceneUpdate {
            deletions: [],
            entities: &entities,
        },
    )
}

/// Serializes one figure of sample `s` as a scene update with the single entity `id` (no
/// ground), in `style`'s colours, into `buf` (appending).
pub(crate) fn write_figure(
    buf: &mut Vec<u8>,
    model: &CompassModel,
    s: &SampleRecord,
    stamp: FgTime,
    id: &str,
    style: FigureStyle,
) -> serde_json::Result<()> {
    let l = model.params().l;
    let pal = style.palette();
    let f = figure(model, s, pal);
    let lines = lines(&f, l, pal);
    let entities = [entity(stamp, id, &f.spheres[..f.n_spheres], &lines[..f.n_lines])];
    serde_json::to_writer(
        buf,
        &FgSceneUpdate {
            deletions: [],
            entities: &entities,
        },
    )
}

/// `world → stance_foot` and `stance_foot → hip` for sample `s`.
pub(crate) fn transforms(
    model: &CompassModel,
    s: &SampleRecord,
    stamp: FgTime,
) -> [FgFrameTransform<'static>; 2] {
    let l = model.params().l;
    let (s1, c1) = s.theta[0].sin_cos();
    [
        FgFrameTransform {
            timestamp: stamp,
            parent_frame_id: WORLD_FRAME,
            child_frame_id: STANCE_FOOT_FRAME,
            translation: FgVec3::planar(s.stance_foot[0], s.stance_foot[1]),
            rotation: FgQuat::IDENTITY,
        },
        FgFrameTransform {
            timestamp: stamp,
            parent_frame_id: STANCE_FOOT_FRAME,
            child_frame_id: HIP_FRAME,
            translation: FgVec3::planar(l * s1, l * c1),
            rotation: FgQuat::walker_angle(s.theta[0]),
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::Feet;
    use ecc_core::params::CompassParams;

    fn model() -> CompassModel {
        CompassModel::new(CompassParams {
            phi: 0.05,
            ..CompassParams::table1()
        })
        .unwrap()
    }

    fn sample() -> SampleRecord {
        SampleRecord {
            t: 0.25,
            theta: [-0.1, 0.2],
            stance_foot: [1.0, -0.05],
            zmp: Some(0.02),
            ..SampleRecord::default()
        }
    }

    /// What `write_scene` wrote for [`sample`] before feet were drawn.
    const OLD_SCENE: &str = r#"{"deletions":[],"entities":[{"timestamp":{"sec":0,"nsec":250000000},"frame_id":"world","id":"walker","lifetime":{"sec":0,"nsec":0},"frame_locked":false,"metadata":[],"arrows":[],"cubes":[],"spheres":[{"pose":{"position":{"x":0.9321132766801569,"y":0.0,"z":0.6266028323890576},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"size":{"x":0.0816,"y":0.0816,"z":0.0816},"color":{"r":0.2,"g":0.2,"b":0.2,"a":1.0}},{"pose":{"position":{"x":0.9785358154209319,"y":0.0,"z":0.16392589553477555},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"size":{"x":0.054400000000000004,"y":0.054400000000000004,"z":0.054400000000000004},"color":{"r":0.12,"g":0.47,"b":0.71,"a":1.0}},{"pose":{"position":{"x":0.8397320378604534,"y":0.0,"z":0.17087187369288026},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"size":{"x":0.054400000000000004,"y":0.054400000000000004,"z":0.054400000000000004},"color":{"r":1.0,"g":0.5,"b":0.05,"a":1.0}},{"pose":{"position":{"x":1.0199750052078993,"y":0.0,"z":-0.05099958338541357},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"size":{"x":0.034,"y":0.034,"z":0.034},"color":{"r":0.84,"g":0.15,"b":0.16,"a":1.0}}],"cylinders":[],"lines":[{"type":0,"pose":{"position":{"x":0.0,"y":0.0,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"thickness":0.0204,"scale_invariant":false,"points":[{"x":1.0,"y":0.0,"z":-0.05},{"x":0.9321132766801569,"y":0.0,"z":0.6266028323890576}],"color":{"r":0.12,"g":0.47,"b":0.71,"a":1.0},"colors":[],"indices":[]},{"type":0,"pose":{"position":{"x":0.0,"y":0.0,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"thickness":0.0204,"scale_invariant":false,"points":[{"x":0.7970181317395152,"y":0.0,"z":-0.03984244054298676},{"x":0.9321132766801569,"y":0.0,"z":0.6266028323890576}],"color":{"r":1.0,"g":0.5,"b":0.05,"a":1.0},"colors":[],"indices":[]}],"triangles":[],"texts":[],"models":[]},{"timestamp":{"sec":0,"nsec":250000000},"frame_id":"world","id":"ground","lifetime":{"sec":0,"nsec":0},"frame_locked":false,"metadata":[],"arrows":[],"cubes":[],"spheres":[],"cylinders":[],"lines":[{"type":0,"pose":{"position":{"x":0.0,"y":0.0,"z":0.0},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}},"thickness":0.0102,"scale_invariant":false,"points":[{"x":-1.7166007082743087,"y":0.0,"z":0.08594334041624506},{"x":3.7166007082743087,"y":0.0,"z":-0.18594334041624505}],"color":{"r":0.55,"g":0.55,"b":0.55,"a":1.0},"colors":[],"indices":[]}],"triangles":[],"texts":[],"models":[]}]}"#;

    #[test]
    fn a_scene_without_feet_is_unchanged() {
        let mut buf = Vec::new();
        write_scene(&mut buf, &model(), &sample(), FgTime::from_nanos(250_000_000)).unwrap();
        assert_eq!(String::from_utf8(buf).unwrap(), OLD_SCENE);
    }

    fn points(v: &serde_json::Value) -> [[f64; 2]; 2] {
        let p = |i: usize| [v[i]["x"].as_f64().unwrap(), v[i]["z"].as_f64().unwrap()];
        assert_eq!(v[0]["y"].as_f64(), Some(0.0));
        [p(0), p(1)]
    }

    fn close(a: [f64; 2], b: [f64; 2]) {
        assert!(
            (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
            "{a:?} != {b:?}"
        );
    }

    #[test]
    fn feet_are_drawn_rotated_by_their_angles() {
        let m = model();
        let (heel, toe) = (0.03, 0.06);
        // The stance foot rolled 0.3 rad past flat onto its toe, the swing foot at -0.2 rad.
        let (psi_st, psi_sw) = (0.05 + 0.3, -0.2);
        for pivot in [None, Some(toe)] {
            let s = SampleRecord {
                feet: Some(Feet {
                    psi: [psi_st, psi_sw],
                    heel,
                    toe,
                    pivot,
                }),
                ..sample()
            };
            let mut buf = Vec::new();
            write_scene(&mut buf, &m, &s, FgTime::from_nanos(1)).unwrap();
            let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
            let w = &v["entities"][0];
            assert_eq!(w["id"], "walker");
            let lines = w["lines"].as_array().unwrap();
            assert_eq!(lines.len(), 5);
            // The stance ankle at (1, -0.05): heel 30 mm behind, toe 60 mm ahead along
            // (cos psi, -sin psi).
            let (c, sn) = (psi_st.cos(), psi_st.sin());
            let [h, t] = points(&lines[2]["points"]);
            close(h, [1.0 - heel * c, -0.05 + heel * sn]);
            close(t, [1.0 + toe * c, -0.05 - toe * sn]);
            // The swing foot through the swing ankle (the swing leg's lower end).
            let ankle = points(&lines[1]["points"])[0];
            let [h, t] = points(&lines[3]["points"]);
            close(
                h,
                [ankle[0] - heel * psi_sw.cos(), ankle[1] + heel * psi_sw.sin()],
            );
            close(t, [ankle[0] + toe * psi_sw.cos(), ankle[1] - toe * psi_sw.sin()]);
            // The sole's extent on the ground (slope 0.05): under the ankle when flat, ending at
            // the toe edge it pivots about when rolling.
            let (cp, sp) = (0.05f64.cos(), 0.05f64.sin());
            let [g0, g1] = points(&lines[4]["points"]);
            match pivot {
                None => {
                    close(g0, [1.0 - heel * cp, -0.05 + heel * sp]);
                    close(g1, [1.0 + toe * cp, -0.05 - toe * sp]);
                }
                Some(_) => {
                    close(g1, t_of(&lines[2]));
                    close(g0, [g1[0] - (heel + toe) * cp, g1[1] + (heel + toe) * sp]);
                }
            }
            // The legs are as without feet.
            let mut old = Vec::new();
            write_scene(&mut old, &m, &sample(), FgTime::from_nanos(1)).unwrap();
            let old: serde_json::Value = serde_json::from_slice(&old).unwrap();
            assert_eq!(lines[..2], old["entities"][0]["lines"].as_array().unwrap()[..]);
        }
    }

    fn t_of(line: &serde_json::Value) -> [f64; 2] {
        points(&line["points"])[1]
    }

    #[test]
    fn a_second_figure_is_one_muted_entity() {
        let s = SampleRecord {
            feet: Some(Feet {
                psi: [0.05, 0.05],
                heel: 0.03,
                toe: 0.06,
                pivot: None,
            }),
            ..sample()
        };
        let mut buf = Vec::new();
        write_figure(
            &mut buf,
            &model(),
            &s,
            FgTime::from_nanos(1),
            "robot_truth",
            FigureStyle::Muted,
        )
        .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
        let e = v["entities"].as_array().unwrap();
        assert_eq!(e.len(), 1);
        assert_eq!(e[0]["id"], "robot_truth");
        assert_eq!(e[0]["lines"].as_array().unwrap().len(), 5);
        assert_ne!(e[0]["lines"][0]["color"]["b"].as_f64(), Some(STANCE.b));
    }
}
