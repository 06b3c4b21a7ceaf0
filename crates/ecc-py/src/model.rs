//! `CompassModel`: dynamics, energies, kinematics, heel strike, ground reaction and ZMP, numpy in
//! and numpy out. Every method is the ecc-core function of the same name evaluated row by row.

use crate::convert::{
    arr2, broadcast, float, mat2, out_bool, out_mats, out_rows, out_scalar, rows, state, ArrayIn, Rows,
    DDTHETA, DTHETA, THETA, U,
};
use crate::errors::{Error, Result};
use crate::params::PyCompassParams;
use ecc_core::contact::{self, GroundReaction};
use ecc_core::impact::{self, HeelStrike};
use ecc_core::model::compass::{CompassKinematics, CompassModel};
use ecc_core::state::CompassState;
use nalgebra::Vector2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A validated compass-like biped (Fig. 1 right; Eqs. 1–3, 7–9), built once from its
/// parameters. Immutable; share it between threads freely.
///
/// Inputs: `u = [u1 (ankle), u2 (hip)]` with `tau = S u`, `S = [[1, 1], [0, -1]]` (Eq. 3).
/// States are given as `theta = [theta1 (stance), theta2 (swing)]` (rad, from the true vertical,
/// positive toward +x) and `dtheta` (rad/s): arrays of shape `(2,)` for one state or `(n, 2)` for
/// a batch (a single row broadcasts). A NaN or infinite entry raises `StateError`.
#[pyclass(name = "CompassModel", module = "ecc", frozen, eq, from_py_object)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PyCompassModel {
    /// The wrapped Rust value.
    pub inner: CompassModel,
}

type Th<'a> = &'a ArrayIn<'a>;

fn th(theta: Th<'_>) -> Result<Rows<2>> {
    rows("theta", theta, Some(&THETA))
}
fn dth(dtheta: Th<'_>) -> Result<Rows<2>> {
    rows("dtheta", dtheta, Some(&DTHETA))
}

/// `f` over the rows of `theta`.
fn over_theta<T>(theta: Th<'_>, f: impl Fn(&Vector2<f64>) -> T) -> Result<(Vec<T>, bool)> {
    let t = th(theta)?;
    Ok((
        t.rows.iter().map(|r| f(&Vector2::new(r[0], r[1]))).collect(),
        t.batch,
    ))
}

/// `f` over the states `(theta, dtheta)`.
fn over_state<T>(theta: Th<'_>, dtheta: Th<'_>, f: impl Fn(&CompassState) -> T) -> Result<(Vec<T>, bool)> {
    let (t, d) = (th(theta)?, dth(dtheta)?);
    let (n, batch) = broadcast(&[("theta", t.len(), t.batch), ("dtheta", d.len(), d.batch)])?;
    Ok(((0..n).map(|i| f(&state(t.at(i), d.at(i)))).collect(), batch))
}

/// `f` over the states and a third row-wise input `v` (inputs or accelerations).
fn over_state_v<T>(
    theta: Th<'_>,
    dtheta: Th<'_>,
    v: Th<'_>,
    v_name: &str,
    v_names: &[&str; 2],
    f: impl Fn(&CompassState, &Vector2<f64>) -> T,
) -> Result<(Vec<T>, bool)> {
    let (t, d, w) = (th(theta)?, dth(dtheta)?, rows(v_name, v, Some(v_names))?);
    let (n, batch) = broadcast(&[
        ("theta", t.len(), t.batch),
        ("dtheta", d.len(), d.batch),
        (v_name, w.len(), w.batch),
    ])?;
    Ok((
        (0..n)
            .map(|i| {
                let wi = w.at(i);
                f(&state(t.at(i), d.at(i)), &Vector2::new(wi[0], wi[1]))
            })
            .collect(),
        batch,
    ))
}

fn finite_scalar(name: &'static str, v: f64) -> Result<f64> {
    ecc_core::error::check_finite(name, v, "").map_err(Error::from)
}

fn kinematics_dict(py: Python<'_>, k: Vec<CompassKinematics>, batch: bool) -> Result<Py<PyAny>> {
    let d = PyDict::new(py);
    let pick = |f: fn(&CompassKinematics) -> Vector2<f64>| k.iter().map(|x| arr2(&f(x))).collect::<Vec<_>>();
    d.set_item("hip", out_rows(py, pick(|x| x.hip), batch)?)?;
    d.set_item("stance_mass", out_rows(py, pick(|x| x.stance_mass), batch)?)?;
    d.set_item("swing_mass", out_rows(py, pick(|x| x.swing_mass), batch)?)?;
    d.set_item("swing_foot", out_rows(py, pick(|x| x.swing_foot), batch)?)?;
    d.set_item("com", out_rows(py, pick(|x| x.com), batch)?)?;
    Ok(d.into_any().unbind())
}

#[pymethods]
impl PyCompassModel {
    /// Validates the parameters (default: Table 1) and precomputes the model's constants.
    #[new]
    #[pyo3(signature = (params = None))]
    fn new(params: Option<PyCompassParams>) -> Result<Self> {
        let p = params.map(|p| p.inner).unwrap_or_default();
        Ok(Self {
            inner: CompassModel::new(p)?,
        })
    }

    /// The Table 1 machine on level ground.
    #[staticmethod]
    fn table1() -> Result<Self> {
        Ok(Self {
            inner: CompassModel::new(ecc_core::params::CompassParams::table1())?,
        })
    }

    /// Goswami et al.'s compass gait on level ground.
    #[staticmethod]
    fn goswami() -> Result<Self> {
        Ok(Self {
            inner: CompassModel::new(ecc_core::params::CompassParams::goswami())?,
        })
    }

    /// The parameters.
    #[getter]
    fn params(&self) -> PyCompassParams {
        PyCompassParams {
            inner: *self.inner.params(),
        }
    }

    /// `K = m_h l + m a + m l`, kg·m: the coefficient of `cos(theta1)` in the potential.
    #[getter]
    fn k(&self) -> f64 {
        self.inner.k()
    }

    /// Total mass `m_h + 2 m`, kg.
    #[getter]
    fn total_mass(&self) -> f64 {
        self.inner.total_mass()
    }

    /// The same machine with gravity `g` replaced (must be positive and finite).
    fn with_gravity(&self, #[pyo3(from_py_with = float)] g: f64) -> Result<Self> {
        Ok(Self {
            inner: self.inner.with_gravity(g)?,
        })
    }

    /// Inertia matrix `M(theta)` (Eq. 2), kg·m²: shape `(2, 2)` or `(n, 2, 2)`.
    fn mass_matrix(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| mat2(&self.inner.mass_matrix(t)))?;
        Ok(out_mats(py, v, b)?)
    }

    /// Coriolis/centrifugal matrix `C(theta, dtheta)` (Eq. 2 with the corrected
    /// `C21 = m b l sin(theta1 - theta2) dtheta1`): shape `(2, 2)` or `(n, 2, 2)`.
    fn coriolis(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| {
            mat2(&self.inner.coriolis(&x.theta, &x.dtheta))
        })?;
        Ok(out_mats(py, v, b)?)
    }

    /// Gravity vector `g(theta) = dP/dtheta` (Eq. 2), N·m.
    fn gravity(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| arr2(&self.inner.gravity(t)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Bias term `h = C(theta, dtheta) dtheta + g(theta)`, N·m.
    fn bias(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| arr2(&self.inner.bias(x)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Forward dynamics (Eq. 1): `ddtheta = M⁻¹ (S u - C dtheta - g)`, rad/s².
    fn forward_dynamics(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        u: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &u, "u", &U, |x, u| {
            arr2(&self.inner.forward_dynamics(x, u))
        })?;
        Ok(out_rows(py, v, b)?)
    }

    /// Inverse dynamics: the generalized torque `tau = M ddtheta + C dtheta + g` (Eq. 1), N·m.
    fn inverse_dynamics(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA, |x, a| {
            arr2(&self.inner.inverse_dynamics(x, a))
        })?;
        Ok(out_rows(py, v, b)?)
    }

    /// Inputs `u = S⁻¹ tau` that produce the generalized torque `tau` (`u1 = tau1 + tau2`,
    /// `u2 = -tau2`).
    #[staticmethod]
    fn inputs_for_torque(py: Python<'_>, tau: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let t = rows("tau", &tau, Some(&["tau1", "tau2"]))?;
        let v = t
            .rows
            .iter()
            .map(|r| arr2(&CompassModel::inputs_for_torque(&Vector2::new(r[0], r[1]))))
            .collect();
        Ok(out_rows(py, v, t.batch)?)
    }

    /// Kinetic energy `½ dthetaᵀ M dtheta`, J.
    fn kinetic_energy(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.kinetic_energy(x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Potential energy `P = g (K cos theta1 - m b cos theta2)`, J, zero at the stance foot.
    fn potential_energy(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.potential_energy(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Total mechanical energy `E` (Eq. 9), J.
    fn energy(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.energy(x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Virtual potential energy of Eq. 8, J (slope-normal angles, gravity `g cos(phi)`).
    fn virtual_potential_energy(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.virtual_potential_energy(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Virtual total energy `E_phi` of Eq. 7, J.
    fn virtual_energy(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.virtual_energy(x))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Power input `dE/dt = dtheta1 u1 + (dtheta1 - dtheta2) u2` (Eqs. 10, 13), W.
    fn power(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        u: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &u, "u", &U, |x, u| self.inner.power(x, u))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Equivalent torques `[u1, u2]` of a horizontal gravity component `g_x` (m/s², toward +x).
    fn horizontal_gravity_torques(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        #[pyo3(from_py_with = float)] g_x: f64,
    ) -> Result<Py<PyAny>> {
        let g_x = finite_scalar("g_x", g_x)?;
        let (v, b) = over_theta(&theta, |t| arr2(&self.inner.horizontal_gravity_torques(t, g_x)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// The virtual-gravity equivalent torques of a slope `phi` (Fig. 2), N·m.
    fn virtual_gravity_torques(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        #[pyo3(from_py_with = float)] phi: f64,
    ) -> Result<Py<PyAny>> {
        let phi = finite_scalar("phi", phi)?;
        let (v, b) = over_theta(&theta, |t| arr2(&self.inner.virtual_gravity_torques(t, phi)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Positions (m) of `hip`, `stance_mass`, `swing_mass`, `swing_foot` and `com`, stance foot
    /// at the origin, `y` up: a dict of arrays of shape `(2,)` or `(n, 2)`.
    fn kinematics(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.kinematics(t))?;
        kinematics_dict(py, v, b)
    }

    /// Velocities (m/s) of the same points as `kinematics`.
    fn velocities(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.velocities(x))?;
        kinematics_dict(py, v, b)
    }

    /// Accelerations (m/s²) of the same points given `ddtheta`.
    fn accelerations(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA, |x, a| {
            self.inner.accelerations(x, a)
        })?;
        kinematics_dict(py, v, b)
    }

    /// Linear momentum `Σ m_i v_i`, kg·m/s.
    fn linear_momentum(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| arr2(&self.inner.linear_momentum(x)))?;
        Ok(out_rows(py, v, b)?)
    }

    /// Angular momentum about the point `p` (stance-foot frame, default the stance foot),
    /// kg·m²/s, counter-clockwise positive.
    #[pyo3(signature = (theta, dtheta, p = None))]
    fn angular_momentum_about(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        p: Option<ArrayIn<'_>>,
    ) -> Result<Py<PyAny>> {
        let (v, b) = match &p {
            Some(p) => over_state_v(&theta, &dtheta, p, "p", &["p_x", "p_y"], |x, p| {
                self.inner.angular_momentum_about(x, p)
            })?,
            None => over_state(&theta, &dtheta, |x| {
                self.inner.angular_momentum_about(x, &Vector2::zeros())
            })?,
        };
        Ok(out_scalar(py, v, b)?)
    }

    /// Signed height of the swing foot above the walking surface, m.
    fn swing_foot_clearance(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.swing_foot_clearance(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// The heel-strike guard `theta1 + theta2 - 2 phi`, rad (a heel strike is its rising zero
    /// crossing after the legs have crossed).
    fn heel_strike_guard(&self, py: Python<'_>, theta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_theta(&theta, |t| self.inner.heel_strike_guard(t))?;
        Ok(out_scalar(py, v, b)?)
    }

    /// Whether a state on the guard surface is a heel strike: legs crossed
    /// (`theta1 - theta2 > 0`) and the guard rising (`dtheta1 + dtheta2 > 0`).
    fn is_heel_strike(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<Py<PyAny>> {
        let (v, b) = over_state(&theta, &dtheta, |x| self.inner.is_heel_strike(x))?;
        Ok(out_bool(py, v, b)?)
    }

    /// Heel-strike reset map by the paper's Eqs. 4–6, with the relabelling
    /// `theta⁺ = [theta2⁻, theta1⁻]`: a `HeelStrike` (arrays with a leading `n` for a batch).
    fn heel_strike(&self, py: Python<'_>, theta: ArrayIn<'_>, dtheta: ArrayIn<'_>) -> Result<PyHeelStrike> {
        let (v, b) = over_state(&theta, &dtheta, |x| impact::heel_strike(&self.inner, x))?;
        PyHeelStrike::build(py, &v, b)
    }

    /// Heel-strike reset map by a floating-base impulse balance (the oracle for `heel_strike`).
    fn heel_strike_impulse(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
    ) -> Result<PyHeelStrike> {
        let (v, b) = over_state(&theta, &dtheta, |x| impact::heel_strike_impulse(&self.inner, x))?;
        let v: Option<Vec<HeelStrike>> = v.into_iter().collect();
        let v = v.ok_or_else(|| Error::Value("the impulse balance is singular".into()))?;
        PyHeelStrike::build(py, &v, b)
    }

    /// Ground reaction on the stance foot for known accelerations `ddtheta` (Eq. 14's `R_n`):
    /// a `GroundReaction`.
    fn ground_reaction(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        ddtheta: ArrayIn<'_>,
    ) -> Result<PyGroundReaction> {
        let (v, b) = over_state_v(&theta, &dtheta, &ddtheta, "ddtheta", &DDTHETA, |x, a| {
            contact::ground_reaction(&self.inner, x, a)
        })?;
        PyGroundReaction::build(py, &v, None, None, b)
    }

    /// Forward dynamics, ground reaction and ZMP (Eq. 14) under inputs `u` in one call: a
    /// `GroundReaction` with `ddtheta` and `zmp` (NaN where `R_n <= 0`).
    fn contact(
        &self,
        py: Python<'_>,
        theta: ArrayIn<'_>,
        dtheta: ArrayIn<'_>,
        u: ArrayIn<'_>,
    ) -> Result<PyGroundReaction> {
        let (v, b) = over_state_v(&theta, &dtheta, &u, "u", &U, |x, u| {
            contact::contact(&self.inner, x, u)
        })?;
        let r: Vec<GroundReaction> = v.iter().map(|c| c.reaction).collect();
        let dd: Vec<[f64; 2]> = v.iter().map(|c| arr2(&c.ddtheta)).collect();
        let z: Vec<f64> = v.iter().map(|c| c.zmp.unwrap_or(f64::NAN)).collect();
        PyGroundReaction::build(py, &r, Some(dd), Some(z), b)
    }

    fn __repr__(&self) -> String {
        let p = self.inner.params();
        format!(
            "CompassModel(CompassParams(m_h={:?}, m={:?}, a={:?}, b={:?}, l={:?}, g={:?}, phi={:?}))",
            p.m_h, p.m, p.a, p.b, p.l, p.g, p.phi
        )
    }
}

/// ZMP of Eqs. 14–15: `-(u1 + u_rm) / R_n`, m from the ankle along the surface; NaN where
/// `R_n <= 0` (undefined). Scalars or arrays (broadcast by numpy's rules for equal shapes).
#[pyfunction]
#[pyo3(signature = (u1, r_n, u_rm = None))]
pub fn zmp(
    py: Python<'_>,
    u1: ArrayIn<'_>,
    r_n: ArrayIn<'_>,
    u_rm: Option<ArrayIn<'_>>,
) -> Result<Py<PyAny>> {
    let a = u1.as_array();
    let r = r_n.as_array();
    let shape = if a.ndim() >= r.ndim() {
        a.shape().to_vec()
    } else {
        r.shape().to_vec()
    };
    let collect = |name: &str, v: numpy::ndarray::ArrayViewD<'_, f64>| -> Result<Vec<f64>> {
        let out: Vec<f64> = v.iter().copied().collect();
        match out.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(Error::State {
                field: name.to_string(),
                index: (out.len() > 1).then_some(i),
            }),
            None => Ok(out),
        }
    };
    let av = collect("u1", a)?;
    let rv = collect("r_n", r)?;
    let mv = match &u_rm {
        Some(m) => collect("u_rm", m.as_array())?,
        None => vec![0.0],
    };
    let n = av.len().max(rv.len()).max(mv.len());
    for (name, len) in [("u1", av.len()), ("r_n", rv.len()), ("u_rm", mv.len())] {
        if len != n && len != 1 {
            return Err(Error::Value(format!(
                "`{name}` has {len} entries, the others {n}: give arrays of one shape or scalars"
            )));
        }
    }
    let at = |v: &[f64], i: usize| {
        let j = if v.len() == 1 { 0 } else { i };
        v.get(j).copied().unwrap_or(f64::NAN)
    };
    let out: Vec<f64> = (0..n)
        .map(|i| contact::zmp_with_reaction_moment(at(&av, i), at(&mv, i), at(&rv, i)).unwrap_or(f64::NAN))
        .collect();
    if shape.is_empty() && n == 1 {
        return out_scalar(py, out, false).map_err(Error::from);
    }
    let arr = numpy::ndarray::ArrayD::from_shape_vec(numpy::ndarray::IxDyn(&shape), out)
        .map_err(|e| Error::Value(format!("`u1` and `r_n` must have one shape: {e}")))?;
    Ok(numpy::IntoPyArray::into_pyarray(arr, py).into_any().unbind())
}

/// Result of a heel strike (`CompassModel.heel_strike`). Every field is an array with a leading
/// dimension `n` for a batch.
#[pyclass(name = "HeelStrike", module = "ecc", frozen, get_all)]
pub struct PyHeelStrike {
    /// Angles just after impact, legs relabelled: `theta⁺ = [theta2⁻, theta1⁻]`, rad.
    pub theta: Py<PyAny>,
    /// Rates just after impact, rad/s.
    pub dtheta: Py<PyAny>,
    /// Impulse of the ground at the new stance foot, world frame `(x, y)`, N·s.
    pub impulse: Py<PyAny>,
    /// Kinetic-energy change `K⁺ - K⁻`, J (`<= 0`).
    pub energy_change: Py<PyAny>,
    /// Velocity of the trailing (old stance) foot just after impact, m/s.
    pub trailing_foot_velocity: Py<PyAny>,
    /// Whether the trailing foot leaves the ground (single-impact model holds).
    pub trailing_foot_lifts_off: Py<PyAny>,
}

impl PyHeelStrike {
    fn build(py: Python<'_>, v: &[HeelStrike], b: bool) -> Result<Self> {
        Ok(Self {
            theta: out_rows(py, v.iter().map(|h| arr2(&h.post.theta)).collect(), b)?,
            dtheta: out_rows(py, v.iter().map(|h| arr2(&h.post.dtheta)).collect(), b)?,
            impulse: out_rows(py, v.iter().map(|h| arr2(&h.impulse)).collect(), b)?,
            energy_change: out_scalar(py, v.iter().map(|h| h.energy_change).collect(), b)?,
            trailing_foot_velocity: out_rows(
                py,
                v.iter().map(|h| arr2(&h.trailing_foot_velocity)).collect(),
                b,
            )?,
            trailing_foot_lifts_off: out_bool(
                py,
                v.iter().map(|h| h.trailing_foot_lifts_off()).collect(),
                b,
            )?,
        })
    }
}

#[pymethods]
impl PyHeelStrike {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "HeelStrike(theta={}, dtheta={}, energy_change={})",
            self.theta.bind(py),
            self.dtheta.bind(py),
            self.energy_change.bind(py)
        )
    }
}

/// Ground reaction on the stance foot (`CompassModel.ground_reaction` / `.contact`), N. Arrays
/// with a leading dimension `n` for a batch.
#[pyclass(name = "GroundReaction", module = "ecc", frozen, get_all)]
pub struct PyGroundReaction {
    /// World frame `(x, y)`, N.
    pub world: Py<PyAny>,
    /// Along the surface, positive toward +x (`R_t`), N.
    pub r_t: Py<PyAny>,
    /// Normal to the surface, positive pushing up (`R_n`), N.
    pub r_n: Py<PyAny>,
    /// Accelerations the inputs produce, rad/s² (`contact` only, else `None`).
    pub ddtheta: Py<PyAny>,
    /// ZMP from the ankle along the surface, m, NaN where `R_n <= 0` (`contact` only, else `None`).
    pub zmp: Py<PyAny>,
}

impl PyGroundReaction {
    fn build(
        py: Python<'_>,
        r: &[GroundReaction],
        ddtheta: Option<Vec<[f64; 2]>>,
        zmp: Option<Vec<f64>>,
        b: bool,
    ) -> Result<Self> {
        Ok(Self {
            world: out_rows(py, r.iter().map(|g| arr2(&g.world)).collect(), b)?,
            r_t: out_scalar(py, r.iter().map(|g| g.r_t).collect(), b)?,
            r_n: out_scalar(py, r.iter().map(|g| g.r_n).collect(), b)?,
            ddtheta: match ddtheta {
                Some(d) => out_rows(py, d, b)?,
                None => py.None(),
            },
            zmp: match zmp {
                Some(z) => out_scalar(py, z, b)?,
                None => py.None(),
            },
        })
    }
}

#[pymethods]
impl PyGroundReaction {
    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "GroundReaction(world={}, r_t={}, r_n={}, zmp={})",
            self.world.bind(py),
            self.r_t.bind(py),
            self.r_n.bind(py),
            self.zmp.bind(py)
        )
    }
}
