//! Model following of a virtual internal model (VIM), the paper's experiment (§5, Eqs. 29–30).
//!
//! The energy-constraint controllers are model-matching laws: on a real machine whose masses and
//! lengths differ from the model they no longer keep `dE/dt = lambda`. The paper therefore runs
//! the controller on a *virtual internal model* — the nominal compass model `M̂, Ĉ, ĝ`, integrated
//! in the loop (Eq. 29):
//!
//! `M̂(theta_d) ddtheta_d + Ĉ(theta_d, dtheta_d) dtheta_d + ĝ(theta_d) = tau_d = S u_c`,
//!
//! and makes the machine follow it with the computed-torque PID law of Eq. 30:
//!
//! `tau = M̂(theta_d) v + Ĉ(theta_d, dtheta_d) dtheta_d + ĝ(theta_d)`,
//! `v = ddtheta_d + K_D (dtheta_d - dtheta) + K_P (theta_d - theta) + K_I ∫(theta_d - theta) dt`.
//!
//! Since `M̂ ddtheta_d + Ĉ dtheta_d + ĝ = tau_d`, this is `tau = S u_c + M̂(theta_d) (v - ddtheta_d)`:
//! the VIM's own input plus a feedback term shaped by the model's inertia. The machine's inputs
//! are `u = S⁻¹ tau`.
//!
//! The VIM is integrated with the simulator's RK4 ([`crate::rk4`]) with the controller evaluated
//! in every stage, exactly as `ecc-sim` integrates its plant; the controller's switching surfaces
//! are polled once per sample ([`Controller::poll_switches`]). At each of the machine's heel
//! strikes the VIM is reset to the machine as §5 does it: "at every transition instant, the
//! angular positions of VIM were reset to that of the actual machine". Its state becomes the
//! impact map (Eqs. 4–6) of the machine's measured pre-impact *angles* with the VIM's own
//! pre-impact *velocities*. Measured velocities are kept out of the reset on purpose: at the
//! instant of impact they are the least trustworthy quantity of the loop (the `70/(s+70)`
//! filter's lagged memory of the swing, plus the ripple of differentiated encoder counts, about
//! ±0.1 rad/s at 4096 counts per turn), while the machine has been driven onto the VIM's
//! velocities all step. Through the map that ripple becomes a random energy kick at every step,
//! which ECC (it sets the energy's rate, not its level) leaves to the gait's own slow
//! convergence to absorb: with measured velocities in
//! the reset, 5 of 12 simulated 30 s walks on 4096-count encoders fell (ecc-hw's
//! `walker_loop.rs`), with this reset none does. The controller then starts a new step on that
//! state, and a caller with such a filter resets it to the same velocities
//! ([`ModelFollowing::reference`]).

use nalgebra::{Vector2, Vector4};

use super::pid::{Pid, PidGains};
use super::{ControlOutput, Controller, Limits, Status};
use crate::error::ParamError;
use crate::impact::heel_strike;
use crate::model::compass::{CompassModel, S};
use crate::rk4::rk4_step;
use crate::state::CompassState;

/// One sample of the model-following law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowOutput {
    /// The machine's inputs `u = S⁻¹ tau` (ankle, hip), N·m, after the limits.
    pub u: Vector2<f64>,
    /// The generalized torque `tau` of Eq. 30 before the limits, N·m.
    pub tau: Vector2<f64>,
    /// The VIM's state at this sample (the reference).
    pub reference: CompassState,
    /// The VIM controller's output `u_c` at this sample.
    pub vim_output: ControlOutput,
    /// Flags of the VIM controller and of the final limits.
    pub status: Status,
}

/// Eqs. 29–30: a controller `C` driving a virtual internal model, followed by PID.
#[derive(Debug, Clone)]
pub struct ModelFollowing<C: Controller> {
    model: CompassModel,
    ctrl: C,
    vim: CompassState,
    t: f64,
    pid: [Pid; 2],
    limits: Limits,
}

impl<C: Controller> ModelFollowing<C> {
    /// The VIM `model` starting at `(t0, x0)` driven by `ctrl`, PID gains per coordinate
    /// (`theta1`, `theta2`; in units of acceleration: `K_P` 1/s², `K_D` 1/s, `K_I` 1/s³), and the
    /// limits on the machine's inputs.
    ///
    /// # Errors
    /// [`ParamError`] for a non-finite initial state (field `theta1` … `dtheta2`) or time.
    pub fn new(
        model: CompassModel,
        mut ctrl: C,
        gains: [PidGains; 2],
        t0: f64,
        x0: CompassState,
        limits: Limits,
    ) -> Result<Self, ParamError> {
        crate::error::check_finite("t0", t0, "s")?;
        if let Err(e) = x0.check_finite() {
            return Err(ParamError {
                field: e.field,
                kind: crate::error::ParamErrorKind::NonFinite,
                value: f64::NAN,
                range: (f64::NEG_INFINITY, f64::INFINITY),
                unit: "",
            });
        }
        ctrl.begin_step(&model, t0, &x0);
        ctrl.poll_switches(&model, t0, &x0);
        Ok(Self {
            model,
            ctrl,
            vim: x0,
            t: t0,
            pid: [Pid::new(gains[0]), Pid::new(gains[1])],
            limits,
        })
    }

    /// The VIM's state (the reference `theta_d`, `dtheta_d`).
    pub fn reference(&self) -> &CompassState {
        &self.vim
    }
    /// The VIM's time, s.
    pub fn t(&self) -> f64 {
        self.t
    }
    /// The controller driving the VIM, with its discrete state.
    pub fn controller(&self) -> &C {
        &self.ctrl
    }
    /// The nominal model.
    pub fn model(&self) -> &CompassModel {
        &self.model
    }

    /// One sample: the law of Eq. 30 for the machine's measured state `x` (angles from the
    /// encoders, filtered velocities), then the VIM advanced by `dt` (Eq. 29, RK4) and its
    /// switching surfaces polled. `dt` is the period until the next sample.
    ///
    /// A non-finite `x` or `dt` gives zero inputs flagged [`Status::NON_FINITE_STATE`] and leaves
    /// the VIM and the integrals where they were.
    pub fn update(&mut self, x: &CompassState, dt: f64) -> FollowOutput {
        if !(x.is_finite() && dt.is_finite() && dt > 0.0) {
            return FollowOutput {
                u: Vector2::zeros(),
                tau: Vector2::zeros(),
                reference: self.vim,
                vim_output: ControlOutput::zero(Status::NON_FINITE_STATE),
                status: Status::NON_FINITE_STATE,
            };
        }
        let (model, vim, t) = (&self.model, self.vim, self.t);
        let uc = self.ctrl.compute(model, t, &vim);
        // Eq. 30 as tau = S u_c + M̂(theta_d) (v - ddtheta_d).
        let e = vim.theta - x.theta;
        let de = vim.dtheta - x.dtheta;
        let fb = Vector2::new(
            self.pid[0].update(e[0], de[0], dt),
            self.pid[1].update(e[1], de[1], dt),
        );
        let tau = S * uc.u + model.mass_matrix(&vim.theta) * fb;
        let out = self
            .limits
            .finish(CompassModel::inputs_for_torque(&tau), uc.status);

        // Eq. 29: the VIM, integrated as the simulator integrates its plant.
        let ctrl = &self.ctrl;
        let mut f = |t: f64, y: &Vector4<f64>| {
            let s = CompassState::from_vector(y);
            let u = ctrl.compute(model, t, &s).u;
            let dd = model.forward_dynamics(&s, &u);
            Vector4::new(y[2], y[3], dd[0], dd[1])
        };
        let y = rk4_step(&mut f, t, &vim.to_vector(), dt);
        let next = CompassState::from_vector(&y);
        if next.is_finite() {
            self.vim = next;
            self.t = t + dt;
            self.ctrl.poll_switches(&self.model, self.t, &self.vim);
        }
        FollowOutput {
            u: out.u,
            tau,
            reference: vim,
            vim_output: uc,
            status: out.status,
        }
    }

    /// The machine's heel strike: `machine_theta` are its measured angles just before the impact
    /// (stance and swing as they were). Resets the VIM to the impact map of those angles with the
    /// VIM's own velocities (§5, module docs), clears the PID integrals and starts the
    /// controller's new step. Non-finite angles change nothing.
    pub fn on_heel_strike(&mut self, machine_theta: &Vector2<f64>) {
        if !(machine_theta[0].is_finite() && machine_theta[1].is_finite()) {
            return;
        }
        let pre = CompassState {
            theta: *machine_theta,
            dtheta: self.vim.dtheta,
        };
        self.vim = heel_strike(&self.model, &pre).post;
        for p in &mut self.pid {
            p.reset();
        }
        self.ctrl.begin_step(&self.model, self.t, &self.vim);
        self.ctrl.poll_switches(&self.model, self.t, &self.vim);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::EccRatio;
    use crate::params::CompassParams;

    fn follower() -> ModelFollowing<EccRatio> {
        let model = CompassModel::new(CompassParams::table1()).unwrap();
        let g = PidGains::new(100.0, 10.0, 0.0, 1.0).unwrap();
        let x0 = CompassState::new([-0.2, 0.2], [0.9, 0.8]);
        ModelFollowing::new(
            model,
            EccRatio::new(0.34, 10.0).unwrap(),
            [g, g],
            0.0,
            x0,
            Limits::default(),
        )
        .unwrap()
    }

    /// The reset is the impact map of the machine's angles with the VIM's own velocities (§5),
    /// whatever the machine's velocity estimate says; non-finite angles leave the VIM alone.
    #[test]
    fn heel_strike_resets_the_vim_angles_to_the_machine() {
        let mut f = follower();
        let machine = CompassState::new([0.19, -0.19], [0.0, 0.0]);
        for _ in 0..300 {
            f.update(&machine, 1e-3);
        }
        let vim_pre = *f.reference();
        let expect = heel_strike(
            f.model(),
            &CompassState {
                theta: machine.theta,
                dtheta: vim_pre.dtheta,
            },
        )
        .post;
        let mut g = f.clone();
        f.on_heel_strike(&machine.theta);
        assert_eq!(*f.reference(), expect);
        assert!(expect.theta[0] == machine.theta[1] && expect.theta[1] == machine.theta[0]);

        g.on_heel_strike(&Vector2::new(f64::NAN, 0.1));
        assert_eq!(*g.reference(), vim_pre);
    }
}
