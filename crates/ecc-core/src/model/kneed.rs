//! The planar kneed biped of §6 (Fig. 10, Table 2; Eq. 39) in its 3-link mode.
//!
//! Inputs: `u = [u1 (ankle, ground → stance leg), u2 (hip)]`, generalized torque `tau = S u` with
//! `S = [[1, 1], [0, -1], [0, 0]]` (Eq. 39): the knee is passive. Continuous state: [`KneedState`].
//! Outputs: the energies, kinematics (hip, knees, feet, CoM and its `X_g`), momenta and the ground
//! reaction below.
//!
//! Conventions (docs/conventions.md, "Kneed biped"): absolute angles from the true vertical, positive toward
//! +x (the walking direction); `theta1` is the stance leg (rigid, its knee locked), `theta2` the
//! swing thigh (knee → hip direction), `theta3` the swing shank (foot → knee direction). Stance foot
//! at the origin, `y` up, `e(q) = (sin q, cos q)`:
//! - hip `l1 e1`; stance shank mass `a3 e1`, stance knee `l3 e1`, stance thigh mass `(l3 + a2) e1`;
//! - swing thigh mass `hip - b2 e2`, swing knee `hip - l2 e2`;
//! - swing shank mass `knee - b3 e3`, swing foot `knee - l3 e3`.
//!
//! **Knee flexion is `theta3 > theta2`** (the shank trails the thigh, the foot swings back and up);
//! a mechanical stop prevents hyper-extension, `theta3 < theta2`. The knee angle is
//! [`KneedState::knee_angle`] `= theta3 - theta2 >= 0`.
//!
//! The stance leg is the two point masses `m2`, `m3` on one rigid link: the same as the paper's
//! Table 2 rigid leg of mass `m1 = m2 + m3`, CoM `a1` above the foot and inertia `I` about its CoM
//! (see [`KneedModel::a1`], [`KneedModel::inertia`]). Potential energy is zero at the stance-foot
//! height, as for the compass. On a slope `phi` only the heel-strike surface moves.
//!
//! The locked-knee (2-DoF) mode is [`crate::kneed::VirtualCompass`]; impacts are in
//! [`crate::kneed::impact`].

use crate::contact::GroundReaction;
use crate::error::{check_positive, check_range, ParamError, StateError};
use crate::math::{cos, sin, sin_cos};
use crate::params::{ParamSpec, MAX_SLOPE};
use nalgebra::{Matrix3, Matrix3x2, SVector, Vector2, Vector3};

/// The input matrix `S` of Eq. 39: `tau = S u`, the knee is passive.
pub const S: Matrix3x2<f64> = Matrix3x2::new(1.0, 1.0, 0.0, -1.0, 0.0, 0.0);

/// The knee constraint row `J_I = [0, 1, -1]` of Eq. 41 (a row vector: docs/errata.md):
/// `J_I dtheta = dtheta2 - dtheta3 = -(knee flexion rate)`.
pub const J_I: [f64; 3] = [0.0, 1.0, -1.0];

/// The kneed biped's parameters (Fig. 10, Table 2): the point masses and their distances. Every
/// other quantity of Table 2 (`m1`, `a1`, `b1`, `l1`, `l2`, `l3`, `I`) is derived from these by
/// [`KneedModel`], so they can never disagree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedParams {
    /// Hip mass `mH`, kg.
    pub m_h: f64,
    /// Thigh mass `m2`, kg.
    pub m2: f64,
    /// Shank mass `m3`, kg.
    pub m3: f64,
    /// Knee → thigh mass distance `a2`, m.
    pub a2: f64,
    /// Thigh mass → hip distance `b2`, m.
    pub b2: f64,
    /// Foot → shank mass distance `a3`, m.
    pub a3: f64,
    /// Shank mass → knee distance `b3`, m.
    pub b3: f64,
    /// Gravity, m/s².
    pub g: f64,
    /// Slope angle, rad (`> 0`: downhill toward +x).
    pub phi: f64,
}

impl KneedParams {
    /// The specification of every field, in declaration order (defaults: Table 2 on level ground).
    pub const SPECS: [ParamSpec; 9] = [
        ParamSpec {
            name: "m_h",
            unit: "kg",
            default: 10.0,
            min: 0.0,
            max: 1e4,
            doc: "hip mass",
        },
        ParamSpec {
            name: "m2",
            unit: "kg",
            default: 3.0,
            min: 0.0,
            max: 1e4,
            doc: "thigh mass",
        },
        ParamSpec {
            name: "m3",
            unit: "kg",
            default: 2.0,
            min: 0.0,
            max: 1e4,
            doc: "shank mass",
        },
        ParamSpec {
            name: "a2",
            unit: "m",
            default: 0.20,
            min: 0.0,
            max: 100.0,
            doc: "knee to thigh mass",
        },
        ParamSpec {
            name: "b2",
            unit: "m",
            default: 0.30,
            min: 0.0,
            max: 100.0,
            doc: "thigh mass to hip",
        },
        ParamSpec {
            name: "a3",
            unit: "m",
            default: 0.25,
            min: 0.0,
            max: 100.0,
            doc: "foot to shank mass",
        },
        ParamSpec {
            name: "b3",
            unit: "m",
            default: 0.25,
            min: 0.0,
            max: 100.0,
            doc: "shank mass to knee",
        },
        ParamSpec {
            name: "g",
            unit: "m/s^2",
            default: 9.81,
            min: 0.0,
            max: 100.0,
            doc: "gravity",
        },
        ParamSpec {
            name: "phi",
            unit: "rad",
            default: 0.0,
            min: -MAX_SLOPE,
            max: MAX_SLOPE,
            doc: "slope, > 0 downhill",
        },
    ];

    /// The paper's Table 2 machine on level ground: `mH = 10`, `m2 = 3`, `m3 = 2` kg; `a2 = 0.20`,
    /// `b2 = 0.30`, `a3 = b3 = 0.25` m; `g = 9.81`. Derived: `m1 = 5.0`, `l1 = 1.0`, `a1 = 0.52`,
    /// `b1 = 0.48` m, `I = 0.243` kg·m².
    pub const fn table2() -> Self {
        Self {
            m_h: 10.0,
            m2: 3.0,
            m3: 2.0,
            a2: 0.20,
            b2: 0.30,
            a3: 0.25,
            b3: 0.25,
            g: 9.81,
            phi: 0.0,
        }
    }

    /// The same machine on a slope `phi` (rad).
    pub const fn with_slope(mut self, phi: f64) -> Self {
        self.phi = phi;
        self
    }

    /// Reads a field by its [`ParamSpec`] name.
    pub fn get(&self, name: &str) -> Option<f64> {
        Some(match name {
            "m_h" => self.m_h,
            "m2" => self.m2,
            "m3" => self.m3,
            "a2" => self.a2,
            "b2" => self.b2,
            "a3" => self.a3,
            "b3" => self.b3,
            "g" => self.g,
            "phi" => self.phi,
            _ => return None,
        })
    }

    /// Sets a field by its [`ParamSpec`] name; `false` if there is no such field.
    pub fn set(&mut self, name: &str, value: f64) -> bool {
        let slot = match name {
            "m_h" => &mut self.m_h,
            "m2" => &mut self.m2,
            "m3" => &mut self.m3,
            "a2" => &mut self.a2,
            "b2" => &mut self.b2,
            "a3" => &mut self.a3,
            "b3" => &mut self.b3,
            "g" => &mut self.g,
            "phi" => &mut self.phi,
            _ => return false,
        };
        *slot = value;
        true
    }

    /// Checks every field against its [`ParamSpec`]. Every mass and distance must be strictly
    /// positive: that keeps `M` positive definite (each mass moves with its own coordinate).
    ///
    /// # Errors
    /// The first offending field, with what is wrong with it.
    pub fn validate(&self) -> Result<(), ParamError> {
        for spec in Self::SPECS.iter() {
            let v = self.get(spec.name).unwrap_or(f64::NAN);
            if spec.min == 0.0 {
                check_positive(spec.name, v, spec.unit)?;
                check_range(spec.name, v, 0.0, spec.max, spec.unit)?;
            } else {
                check_range(spec.name, v, spec.min, spec.max, spec.unit)?;
            }
        }
        Ok(())
    }
}

impl Default for KneedParams {
    fn default() -> Self {
        Self::table2()
    }
}

/// Continuous state of the kneed biped in its 3-link mode: `theta = [theta1 (stance), theta2
/// (swing thigh), theta3 (swing shank)]` (rad, from the true vertical, positive toward +x) and
/// `dtheta` (rad/s). Which leg is the stance leg, the stance foot's position and whether the knee
/// is locked are bookkeeping kept by the caller (the simulator's phase machine).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KneedState {
    /// `[theta1, theta2, theta3]`, rad.
    pub theta: Vector3<f64>,
    /// `[dtheta1, dtheta2, dtheta3]`, rad/s.
    pub dtheta: Vector3<f64>,
}

impl KneedState {
    /// From plain arrays.
    pub fn new(theta: [f64; 3], dtheta: [f64; 3]) -> Self {
        Self {
            theta: Vector3::new(theta[0], theta[1], theta[2]),
            dtheta: Vector3::new(dtheta[0], dtheta[1], dtheta[2]),
        }
    }

    /// A state with the swing knee straight and rigid (`theta3 = theta2`, `dtheta3 = dtheta2`):
    /// the post-heel-strike state of a compass-like `[theta1, theta2]`, `[dtheta1, dtheta2]`.
    pub fn straight(theta: [f64; 2], dtheta: [f64; 2]) -> Self {
        Self::new([theta[0], theta[1], theta[1]], [dtheta[0], dtheta[1], dtheta[1]])
    }

    /// `[theta1, theta2, theta3, dtheta1, dtheta2, dtheta3]`.
    pub fn to_vector(&self) -> SVector<f64, 6> {
        SVector::<f64, 6>::new(
            self.theta[0],
            self.theta[1],
            self.theta[2],
            self.dtheta[0],
            self.dtheta[1],
            self.dtheta[2],
        )
    }

    /// Inverse of [`to_vector`](Self::to_vector).
    pub fn from_vector(v: &SVector<f64, 6>) -> Self {
        Self::new([v[0], v[1], v[2]], [v[3], v[4], v[5]])
    }

    /// Knee angle `theta3 - theta2` (rad): `> 0` flexed, `0` straight (at the stop).
    pub fn knee_angle(&self) -> f64 {
        self.theta[2] - self.theta[1]
    }

    /// Knee flexion rate `dtheta3 - dtheta2 = -J_I dtheta` (rad/s): `> 0` flexing.
    pub fn knee_rate(&self) -> f64 {
        self.dtheta[2] - self.dtheta[1]
    }

    /// Half angle between the stance leg and the swing thigh, `(theta1 - theta2)/2` (Eq. 6's
    /// `alpha` once the knee is straight).
    pub fn alpha(&self) -> f64 {
        0.5 * (self.theta[0] - self.theta[1])
    }

    /// `Ok` when every entry is finite.
    ///
    /// # Errors
    /// The first non-finite entry.
    pub fn check_finite(&self) -> Result<(), StateError> {
        const NAMES: [&str; 6] = ["theta1", "theta2", "theta3", "dtheta1", "dtheta2", "dtheta3"];
        StateError::check(&NAMES, self.to_vector().as_slice())
    }

    /// Whether every entry is finite.
    pub fn is_finite(&self) -> bool {
        self.check_finite().is_ok()
    }
}

/// Positions (m) of the kneed biped's points, stance foot at the origin, `y` up. The same struct
/// carries velocities and accelerations (see [`KneedModel::velocities`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedKinematics {
    /// Hip (mass `mH`).
    pub hip: Vector2<f64>,
    /// Stance shank mass `m3`.
    pub stance_shank_mass: Vector2<f64>,
    /// Stance knee (locked).
    pub stance_knee: Vector2<f64>,
    /// Stance thigh mass `m2`.
    pub stance_thigh_mass: Vector2<f64>,
    /// Swing thigh mass `m2`.
    pub swing_thigh_mass: Vector2<f64>,
    /// Swing knee.
    pub swing_knee: Vector2<f64>,
    /// Swing shank mass `m3`.
    pub swing_shank_mass: Vector2<f64>,
    /// Swing foot.
    pub swing_foot: Vector2<f64>,
    /// Centre of mass; its `x` is the paper's `X_g` (the lock-off trigger).
    pub com: Vector2<f64>,
}

/// Unit vector of a link at angle `q`: `e(q) = (sin q, cos q)`.
#[inline(always)]
pub(crate) fn e(q: f64) -> Vector2<f64> {
    let (s, c) = sin_cos(q);
    Vector2::new(s, c)
}
/// `de/dq = (cos q, -sin q)`.
#[inline(always)]
pub(crate) fn n(q: f64) -> Vector2<f64> {
    let (s, c) = sin_cos(q);
    Vector2::new(c, -s)
}

/// Solves `M x = b` for a symmetric positive definite 3×3 `M` by `L D Lᵀ` (no pivoting needed for
/// SPD; allocation-free).
#[inline]
pub(crate) fn solve_spd3(m: &Matrix3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let d0 = m[(0, 0)];
    let l10 = m[(1, 0)] / d0;
    let l20 = m[(2, 0)] / d0;
    let d1 = m[(1, 1)] - l10 * l10 * d0;
    let l21 = (m[(2, 1)] - l20 * l10 * d0) / d1;
    let d2 = m[(2, 2)] - l20 * l20 * d0 - l21 * l21 * d1;
    let y0 = b[0];
    let y1 = b[1] - l10 * y0;
    let y2 = b[2] - l20 * y0 - l21 * y1;
    let x2 = y2 / d2;
    let x1 = y1 / d1 - l21 * x2;
    let x0 = y0 / d0 - l10 * x1 - l20 * x2;
    Vector3::new(x0, x1, x2)
}

/// A validated kneed-biped model (3-link mode) with its derived constants. Cheap to copy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KneedModel {
    p: KneedParams,
    /// `m1 = m2 + m3` (kg): one leg.
    m1: f64,
    /// `l1 = l2 + l3` (m): the straight leg.
    l1: f64,
    /// `l2 = a2 + b2` (m): the thigh.
    l2: f64,
    /// `l3 = a3 + b3` (m): the shank.
    l3: f64,
    /// `a1 = (m2 (l3 + a2) + m3 a3) / m1` (m): the straight leg's CoM above its foot.
    a1: f64,
    /// `I = m2 m3 (a2 + b3)² / m1` (kg·m²): the straight leg's inertia about its CoM.
    inertia: f64,
    /// `K = m1 a1 + (mH + m1) l1` (kg·m): coefficient of `cos theta1` in the potential.
    k: f64,
    /// `p2 = m2 b2 + m3 l2` (kg·m): first moment of the swing leg's masses carried by the thigh.
    p2: f64,
    /// `p3 = m3 b3` (kg·m): first moment of the swing shank about the knee.
    p3: f64,
    /// `M11 = I + m1 a1² + (mH + m1) l1²` (kg·m²).
    m11: f64,
    /// `M22 = m2 b2² + m3 l2²` (kg·m²).
    m22: f64,
    /// `M33 = m3 b3²` (kg·m²).
    m33: f64,
    /// `k12 = p2 l1`: `M12 = -k12 cos(theta1 - theta2)`.
    k12: f64,
    /// `k13 = p3 l1`: `M13 = -k13 cos(theta1 - theta3)`.
    k13: f64,
    /// `k23 = m3 l2 b3`: `M23 = k23 cos(theta2 - theta3)`.
    k23: f64,
    /// How far the next foothold lies below the stance foot's surface, vertically, m
    /// ([`Self::with_ground_drop`]).
    drop: f64,
}

/// `sin` and `cos` of the three angle differences, shared by `M`, `C` and the bias.
#[derive(Clone, Copy)]
struct Diffs {
    s12: f64,
    c12: f64,
    s13: f64,
    c13: f64,
    s23: f64,
    c23: f64,
}

impl Diffs {
    #[inline(always)]
    fn of(th: &Vector3<f64>) -> Self {
        let (s12, c12) = sin_cos(th[0] - th[1]);
        let (s13, c13) = sin_cos(th[0] - th[2]);
        let (s23, c23) = sin_cos(th[1] - th[2]);
        Self {
            s12,
            c12,
            s13,
            c13,
            s23,
            c23,
        }
    }
}

impl KneedModel {
    /// Validates the parameters and precomputes the model's constants.
    ///
    /// # Errors
    /// [`ParamError`] naming the first invalid field.
    pub fn new(p: KneedParams) -> Result<Self, ParamError> {
        p.validate()?;
        Ok(Self::new_unchecked(p))
    }

    fn new_unchecked(p: KneedParams) -> Self {
        let KneedParams {
            m_h,
            m2,
            m3,
            a2,
            b2,
            a3,
            b3,
            ..
        } = p;
        let m1 = m2 + m3;
        let (l2, l3) = (a2 + b2, a3 + b3);
        let l1 = l2 + l3;
        let a1 = (m2 * (l3 + a2) + m3 * a3) / m1;
        let inertia = m2 * m3 * (a2 + b3) * (a2 + b3) / m1;
        let (p2, p3) = (m2 * b2 + m3 * l2, m3 * b3);
        Self {
            p,
            m1,
            l1,
            l2,
            l3,
            a1,
            inertia,
            k: m1 * a1 + (m_h + m1) * l1,
            p2,
            p3,
            m11: inertia + m1 * a1 * a1 + (m_h + m1) * l1 * l1,
            m22: m2 * b2 * b2 + m3 * l2 * l2,
            m33: m3 * b3 * b3,
            k12: p2 * l1,
            k13: p3 * l1,
            k23: m3 * l2 * b3,
            drop: 0.0,
        }
    }

    /// The same walker with the next foothold `drop` m below the stance foot's surface
    /// (vertically; negative: a step up), as [`crate::model::compass::CompassModel::with_ground_drop`]:
    /// only the heel-strike guard ([`Self::heel_strike_depth`]) changes.
    ///
    /// # Errors
    /// [`ParamError`] for a drop that is not finite or larger than half the leg in size.
    pub fn with_ground_drop(self, drop: f64) -> Result<Self, ParamError> {
        let half = 0.5 * self.l1;
        let drop = crate::error::check_range("drop", drop, -half, half, "m")?;
        Ok(Self { drop, ..self })
    }

    /// The next foothold's drop below the stance foot's surface, m.
    pub fn ground_drop(&self) -> f64 {
        self.drop
    }

    /// The swing foot's depth below the next foothold's ground (m, `> 0` below), from its
    /// clearance above the stance foot's surface: `-(clearance + drop cos phi)`.
    #[inline]
    pub fn heel_strike_depth(&self, clearance: f64) -> f64 {
        if self.drop == 0.0 {
            -clearance
        } else {
            -(clearance + self.drop * cos(self.p.phi))
        }
    }

    /// The parameters.
    pub fn params(&self) -> &KneedParams {
        &self.p
    }
    /// One leg's mass `m1 = m2 + m3`, kg.
    pub fn m1(&self) -> f64 {
        self.m1
    }
    /// Straight-leg length `l1 = l2 + l3`, m.
    pub fn l1(&self) -> f64 {
        self.l1
    }
    /// Thigh length `l2 = a2 + b2`, m.
    pub fn l2(&self) -> f64 {
        self.l2
    }
    /// Shank length `l3 = a3 + b3`, m.
    pub fn l3(&self) -> f64 {
        self.l3
    }
    /// The straight leg's CoM above its foot, `a1 = (m2 (l3 + a2) + m3 a3) / m1`, m (Table 2).
    pub fn a1(&self) -> f64 {
        self.a1
    }
    /// The straight leg's CoM below the hip, `b1 = l1 - a1`, m (Table 2).
    pub fn b1(&self) -> f64 {
        self.l1 - self.a1
    }
    /// The straight leg's inertia about its CoM, `I = m2 m3 (a2 + b3)² / m1`, kg·m² (Table 2): the
    /// two point masses' inertia, what a locked leg carries as one rigid body.
    pub fn inertia(&self) -> f64 {
        self.inertia
    }
    /// `K = m1 a1 + (mH + m1) l1`, kg·m: coefficient of `cos theta1` in the potential.
    pub fn k(&self) -> f64 {
        self.k
    }
    /// `p2 = m2 b2 + m3 l2`, kg·m: coefficient of `-cos theta2` in the potential.
    pub fn p2(&self) -> f64 {
        self.p2
    }
    /// `p3 = m3 b3`, kg·m: coefficient of `-cos theta3` in the potential.
    pub fn p3(&self) -> f64 {
        self.p3
    }
    /// Total mass `mH + 2 m1`, kg.
    pub fn total_mass(&self) -> f64 {
        self.p.m_h + 2.0 * self.m1
    }

    /// Inertia matrix `M(theta)` of Eq. 39, kg·m². Symmetric positive definite:
    /// `M11 = I + m1 a1² + (mH + m1) l1²`, `M12 = -(m2 b2 + m3 l2) l1 cos(theta1 - theta2)`,
    /// `M13 = -m3 b3 l1 cos(theta1 - theta3)`, `M22 = m2 b2² + m3 l2²`,
    /// `M23 = m3 l2 b3 cos(theta2 - theta3)`, `M33 = m3 b3²` (from `½ Σ m |v|²` with the point
    /// positions of the module docs; the paper does not print them).
    pub fn mass_matrix(&self, theta: &Vector3<f64>) -> Matrix3<f64> {
        self.mass_matrix_of(&Diffs::of(theta))
    }

    #[inline(always)]
    fn mass_matrix_of(&self, d: &Diffs) -> Matrix3<f64> {
        let m12 = -self.k12 * d.c12;
        let m13 = -self.k13 * d.c13;
        let m23 = self.k23 * d.c23;
        Matrix3::new(
            self.m11, m12, m13, //
            m12, self.m22, m23, //
            m13, m23, self.m33,
        )
    }

    /// Coriolis/centrifugal matrix `C(theta, dtheta)` of Eq. 39, from the Christoffel symbols.
    /// Every off-diagonal `M_ij` depends on `theta_i - theta_j` only and the diagonal is constant,
    /// so `C_ij = (∂M_ij/∂theta_j) dtheta_j` and `C_ii = 0`; `dM/dt - 2C` is skew-symmetric.
    pub fn coriolis(&self, theta: &Vector3<f64>, dtheta: &Vector3<f64>) -> Matrix3<f64> {
        let d = Diffs::of(theta);
        let (s12, s13, s23) = (self.k12 * d.s12, self.k13 * d.s13, self.k23 * d.s23);
        Matrix3::new(
            0.0,
            -s12 * dtheta[1],
            -s13 * dtheta[2],
            s12 * dtheta[0],
            0.0,
            s23 * dtheta[2],
            s13 * dtheta[0],
            -s23 * dtheta[1],
            0.0,
        )
    }

    /// Gravity vector `g(theta) = dP/dtheta`, N·m.
    pub fn gravity(&self, theta: &Vector3<f64>) -> Vector3<f64> {
        let g = self.p.g;
        Vector3::new(
            -self.k * g * sin(theta[0]),
            self.p2 * g * sin(theta[1]),
            self.p3 * g * sin(theta[2]),
        )
    }

    #[inline(always)]
    fn bias_of(&self, d: &Diffs, x: &KneedState) -> Vector3<f64> {
        let w = &x.dtheta;
        let (w1, w2, w3) = (w[0] * w[0], w[1] * w[1], w[2] * w[2]);
        let (s12, s13, s23) = (self.k12 * d.s12, self.k13 * d.s13, self.k23 * d.s23);
        let cw = Vector3::new(-s12 * w2 - s13 * w3, s12 * w1 + s23 * w3, s13 * w1 - s23 * w2);
        cw + self.gravity(&x.theta)
    }

    /// Bias term `h = C(theta, dtheta) dtheta + g(theta)`, N·m.
    pub fn bias(&self, x: &KneedState) -> Vector3<f64> {
        self.bias_of(&Diffs::of(&x.theta), x)
    }

    /// Generalized torque of the inputs, `S u = [u1 + u2, -u2, 0]` (Eq. 39).
    pub fn torque_of_inputs(u: &Vector2<f64>) -> Vector3<f64> {
        Vector3::new(u[0] + u[1], -u[1], 0.0)
    }

    /// Forward dynamics (Eq. 39): `ddtheta = M⁻¹ (S u - C dtheta - g)`, rad/s², with the knee free.
    /// `M` is solved by `L D Lᵀ`; it is positive definite for any valid model, so this never
    /// divides by zero. Real-time safe.
    pub fn forward_dynamics(&self, x: &KneedState, u: &Vector2<f64>) -> Vector3<f64> {
        let d = Diffs::of(&x.theta);
        let m = self.mass_matrix_of(&d);
        let rhs = Self::torque_of_inputs(u) - self.bias_of(&d, x);
        solve_spd3(&m, &rhs)
    }

    /// Inverse dynamics: the generalized torque `tau = M ddtheta + C dtheta + g` (Eq. 39). Its third
    /// entry is the knee torque the motion needs (zero along the free-knee dynamics).
    pub fn inverse_dynamics(&self, x: &KneedState, ddtheta: &Vector3<f64>) -> Vector3<f64> {
        self.mass_matrix(&x.theta) * ddtheta + self.bias(x)
    }

    /// Kinetic energy `½ dthetaᵀ M dtheta`, J.
    pub fn kinetic_energy(&self, x: &KneedState) -> f64 {
        0.5 * x.dtheta.dot(&(self.mass_matrix(&x.theta) * x.dtheta))
    }

    /// Potential energy, zero at the stance-foot height:
    /// `P = g (K cos theta1 - p2 cos theta2 - p3 cos theta3)`, J.
    pub fn potential_energy(&self, theta: &Vector3<f64>) -> f64 {
        self.p.g * (self.k * cos(theta[0]) - self.p2 * cos(theta[1]) - self.p3 * cos(theta[2]))
    }

    /// Total mechanical energy `E = ½ dthetaᵀ M dtheta + P`, J.
    pub fn energy(&self, x: &KneedState) -> f64 {
        self.kinetic_energy(x) + self.potential_energy(&x.theta)
    }

    /// Power input `dE/dt = dthetaᵀ S u = dtheta1 u1 + (dtheta1 - dtheta2) u2` (Eq. 40), W.
    pub fn power(&self, x: &KneedState, u: &Vector2<f64>) -> f64 {
        x.dtheta[0] * u[0] + (x.dtheta[0] - x.dtheta[1]) * u[1]
    }

    /// Every point is linear in the three links' unit vectors (positions) or in their time
    /// derivatives (velocities, accelerations).
    fn points(&self, w1: Vector2<f64>, w2: Vector2<f64>, w3: Vector2<f64>) -> KneedKinematics {
        let KneedParams {
            m_h,
            m2,
            m3,
            a2,
            b2,
            a3,
            b3,
            ..
        } = self.p;
        let hip = w1 * self.l1;
        let stance_shank_mass = w1 * a3;
        let stance_knee = w1 * self.l3;
        let stance_thigh_mass = w1 * (self.l3 + a2);
        let swing_thigh_mass = hip - w2 * b2;
        let swing_knee = hip - w2 * self.l2;
        let swing_shank_mass = swing_knee - w3 * b3;
        let swing_foot = swing_knee - w3 * self.l3;
        let com = (hip * m_h
            + (stance_thigh_mass + swing_thigh_mass) * m2
            + (stance_shank_mass + swing_shank_mass) * m3)
            / self.total_mass();
        KneedKinematics {
            hip,
            stance_shank_mass,
            stance_knee,
            stance_thigh_mass,
            swing_thigh_mass,
            swing_knee,
            swing_shank_mass,
            swing_foot,
            com,
        }
    }

    /// Positions of every point, stance foot at the origin.
    pub fn kinematics(&self, theta: &Vector3<f64>) -> KneedKinematics {
        self.points(e(theta[0]), e(theta[1]), e(theta[2]))
    }

    /// Velocities of every point (same fields as [`kinematics`](Self::kinematics)), m/s.
    pub fn velocities(&self, x: &KneedState) -> KneedKinematics {
        let (th, w) = (&x.theta, &x.dtheta);
        self.points(n(th[0]) * w[0], n(th[1]) * w[1], n(th[2]) * w[2])
    }

    /// Accelerations of every point given `ddtheta` (same fields), m/s².
    pub fn accelerations(&self, x: &KneedState, ddtheta: &Vector3<f64>) -> KneedKinematics {
        // d²/dt² e(q) = n(q) ddq - e(q) dq².
        let acc = |i: usize| n(x.theta[i]) * ddtheta[i] - e(x.theta[i]) * (x.dtheta[i] * x.dtheta[i]);
        self.points(acc(0), acc(1), acc(2))
    }

    /// The CoM's horizontal position from the stance foot, `X_g` (m): the lock-off trigger of §6.
    pub fn x_g(&self, theta: &Vector3<f64>) -> f64 {
        self.kinematics(theta).com[0]
    }

    /// Linear momentum `Σ m_i v_i`, kg·m/s.
    pub fn linear_momentum(&self, x: &KneedState) -> Vector2<f64> {
        self.velocities(x).com * self.total_mass()
    }

    /// Angular momentum about the point `p` (stance-foot frame), kg·m²/s, counter-clockwise
    /// positive (`z = x × y`), summed over the point masses.
    pub fn angular_momentum_about(&self, x: &KneedState, p: &Vector2<f64>) -> f64 {
        let KneedParams { m_h, m2, m3, .. } = self.p;
        let k = self.kinematics(&x.theta);
        let v = self.velocities(x);
        let cross = |r: Vector2<f64>, v: Vector2<f64>| (r - p).perp(&v);
        m_h * cross(k.hip, v.hip)
            + m2 * (cross(k.stance_thigh_mass, v.stance_thigh_mass)
                + cross(k.swing_thigh_mass, v.swing_thigh_mass))
            + m3 * (cross(k.stance_shank_mass, v.stance_shank_mass)
                + cross(k.swing_shank_mass, v.swing_shank_mass))
    }

    /// Ground reaction on the stance foot for a known `ddtheta` (massless flat foot: the rate of
    /// change of linear momentum plus the weight), resolved along and normal to the surface.
    pub fn ground_reaction(&self, x: &KneedState, ddtheta: &Vector3<f64>) -> GroundReaction {
        let mt = self.total_mass();
        let world = self.accelerations(x, ddtheta).com * mt + Vector2::new(0.0, mt * self.p.g);
        let (s, c) = sin_cos(self.p.phi);
        GroundReaction {
            world,
            r_t: world[0] * c - world[1] * s,
            r_n: world[0] * s + world[1] * c,
        }
    }

    /// Signed height of the swing foot above the walking surface (m, `> 0` above).
    pub fn swing_foot_clearance(&self, theta: &Vector3<f64>) -> f64 {
        let f = self.kinematics(theta).swing_foot;
        let (s, c) = sin_cos(self.p.phi);
        f[0] * s + f[1] * c
    }

    /// Position of the swing foot along the surface from the stance foot (m, `> 0` ahead).
    pub fn swing_foot_ahead(&self, theta: &Vector3<f64>) -> f64 {
        let f = self.kinematics(theta).swing_foot;
        let (s, c) = sin_cos(self.p.phi);
        f[0] * c - f[1] * s
    }

    /// Height of the hip above the walking surface, m.
    pub fn hip_height(&self, theta: &Vector3<f64>) -> f64 {
        let h = e(theta[0]) * self.l1;
        let (s, c) = sin_cos(self.p.phi);
        h[0] * s + h[1] * c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> KneedModel {
        KneedModel::new(KneedParams::table2()).unwrap()
    }

    #[test]
    fn table2_derived_values() {
        // Table 2 prints m1 = 5.0, I = 0.243, a1 = 0.52, b1 = 0.48, l1 = 1.00, l2 = l3 = 0.50.
        let m = model();
        assert!((m.m1() - 5.0).abs() < 1e-15);
        assert!((m.inertia() - 0.243).abs() < 1e-15);
        assert!((m.a1() - 0.52).abs() < 1e-15);
        assert!((m.b1() - 0.48).abs() < 1e-15);
        assert!((m.l1() - 1.0).abs() < 1e-15);
        assert!((m.l2() - 0.5).abs() < 1e-15 && (m.l3() - 0.5).abs() < 1e-15);
    }

    #[test]
    fn specs_match_table2() {
        let p = KneedParams::table2();
        for s in KneedParams::SPECS.iter() {
            assert_eq!(p.get(s.name), Some(s.default), "{}", s.name);
        }
        assert!(p.validate().is_ok());
    }

    #[test]
    fn ldl_solve() {
        let m = model();
        let th = Vector3::new(0.2, -0.3, 0.4);
        let mm = m.mass_matrix(&th);
        let b = Vector3::new(1.0, -2.0, 0.5);
        let x = solve_spd3(&mm, &b);
        assert!((mm * x - b).amax() < 1e-13);
    }
}
