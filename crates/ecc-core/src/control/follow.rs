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
//!
//! A loop that was late (a stall of tens of ms) first runs the VIM alone through the stall
//! ([`ModelFollowing::catch_up`]). A strike of the machine the stall hid is then met by a VIM
//! waiting on its own heel-strike surface: the impact map sees the VIM's state there, not that
//! of a VIM tens of ms past it, and the time since is run after the impact. The angles are the
//! machine's again, as at every strike.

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
    /// Set while the VIM waits at its own heel-strike surface, which a catch-up reached
    /// ([`Self::catch_up`]): the time it owes (s) and the step to run it in.
    waiting: Option<(f64, f64)>,
}

/// The longest the VIM waits at its heel-strike surface for the machine's, s. A machine that has
/// not struck by then is not about to (it stopped or fell back), and the VIM goes on as it does
/// without a stall.
const MAX_WAIT: f64 = 0.1;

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
            waiting: None,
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

        match &mut self.waiting {
            // Waiting at the surface for the machine's strike: the time is owed, not run.
            Some((owed, _)) if *owed + dt <= MAX_WAIT => *owed += dt,
            _ => {
                self.waiting = None;
                self.advance(dt);
            }
        }
        FollowOutput {
            u: out.u,
            tau,
            reference: vim,
            vim_output: uc,
            status: out.status,
        }
    }

    /// Advances the VIM alone by `dt` (Eq. 29 with the controller, RK4 steps of at most `h`, the
    /// switching surfaces polled after each), without the law of Eq. 30 and without touching
    /// the PID integrals. For a loop that was late: after a stall of tens of ms the reference
    /// [`Self::update`] compares with the machine would otherwise be the VIM of before the
    /// stall, a tracking error of the whole stall in one sample.
    ///
    /// The VIM stops where it reaches its own heel-strike surface (`theta1 + theta2 = 2 phi`
    /// with the legs crossed by more than `alpha_min`, located within 1 ns) and waits there for
    /// the machine's strike, owing the rest of `dt` and every later sample's period (at most
    /// 0.1 s): a stall that hid the machine's strike hides the VIM's too, and the VIM past its
    /// surface would carry velocities no impact map should see. [`Self::on_heel_strike`] then
    /// runs the impact at the surface and pays the time owed after it.
    ///
    /// A non-finite or non-positive `dt` or `h` changes nothing; so does a step whose result
    /// is not finite (the VIM stays where it was, as in [`Self::update`]).
    pub fn catch_up(&mut self, dt: f64, h: f64, alpha_min: f64) {
        if !(dt.is_finite() && dt > 0.0 && h.is_finite() && h > 0.0) {
            return;
        }
        if let Some((owed, _)) = &mut self.waiting {
            *owed += dt;
            return;
        }
        // The number of steps is bounded by the caller's stall, but a caller's garbage must not
        // turn into an endless loop: at most 10 000 steps. (`dt / h` a hair over a whole number
        // from rounding is that whole number.)
        let n = libm::ceil(dt / h - 1e-9).clamp(1.0, 10_000.0) as u32;
        let h = dt / f64::from(n);
        let phi = self.model.params().phi;
        let guard = |s: &CompassState| s.theta[0] + s.theta[1] - 2.0 * phi;
        let crossed = |s: &CompassState| 0.5 * (s.theta[0] - s.theta[1]) > alpha_min;
        for k in 0..n {
            let Some(next) = self.rk4(h) else {
                return;
            };
            if guard(&self.vim) < 0.0 && guard(&next) >= 0.0 && crossed(&next) {
                // Bisection on the step (the guard is monotonic over one step), on trial states
                // only: the controller's switching surfaces are polled at the located state,
                // never past it.
                let (mut lo, mut hi) = (0.0, h);
                while hi - lo > 1e-9 {
                    let mid = 0.5 * (lo + hi);
                    match self.rk4(mid) {
                        Some(x) if guard(&x) >= 0.0 => hi = mid,
                        _ => lo = mid,
                    }
                }
                if !self.advance(hi) {
                    return;
                }
                let owed = dt - f64::from(k) * h - hi;
                self.waiting = Some((owed.max(0.0), h));
                return;
            }
            self.commit(next, h);
        }
    }

    /// Eq. 29: one RK4 step of `h` of the VIM, integrated as the simulator integrates its
    /// plant, then the switching surfaces polled. A non-finite result leaves the VIM where it
    /// was and returns false.
    fn advance(&mut self, h: f64) -> bool {
        match self.rk4(h) {
            Some(next) => {
                self.commit(next, h);
                true
            }
            None => false,
        }
    }

    /// The VIM's state one RK4 step of `h` on (Eq. 29), if finite; nothing changes.
    fn rk4(&self, h: f64) -> Option<CompassState> {
        let (model, ctrl) = (&self.model, &self.ctrl);
        let mut f = |t: f64, y: &Vector4<f64>| {
            let s = CompassState::from_vector(y);
            let u = ctrl.compute(model, t, &s).u;
            let dd = model.forward_dynamics(&s, &u);
            Vector4::new(y[2], y[3], dd[0], dd[1])
        };
        let next = CompassState::from_vector(&rk4_step(&mut f, self.t, &self.vim.to_vector(), h));
        next.is_finite().then_some(next)
    }

    /// `next`, `h` after the VIM's time, becomes its state; the switching surfaces are polled.
    fn commit(&mut self, next: CompassState, h: f64) {
        self.vim = next;
        self.t += h;
        self.ctrl.poll_switches(&self.model, self.t, &self.vim);
    }

    /// The machine's heel strike: `machine_theta` are its measured angles just before the impact
    /// (stance and swing as they were). Resets the VIM to the impact map of those angles with the
    /// VIM's own velocities (§5, module docs), clears the PID integrals and starts the
    /// controller's new step. Non-finite angles change nothing.
    pub fn on_heel_strike(&mut self, machine_theta: &Vector2<f64>) {
        if !(machine_theta[0].is_finite() && machine_theta[1].is_finite()) {
            return;
        }
        if let Some((owed, h)) = self.waiting.take() {
            // After a stall (Self::catch_up): the impact of the VIM's own state on its surface,
            // the time owed run after it, then the angles of the machine now — the machine's
            // angles were measured after the stall, its velocities cannot be (module docs).
            self.vim = heel_strike(&self.model, &self.vim).post;
            self.begin_step();
            let n = libm::ceil(owed / h - 1e-9).clamp(0.0, 10_000.0) as u32;
            for _ in 0..n {
                if !self.advance(owed / f64::from(n)) {
                    break;
                }
            }
            self.vim.theta = Vector2::new(machine_theta[1], machine_theta[0]);
            return;
        }
        let pre = CompassState {
            theta: *machine_theta,
            dtheta: self.vim.dtheta,
        };
        self.vim = heel_strike(&self.model, &pre).post;
        self.begin_step();
    }

    /// The PID integrals cleared and the controller's new step begun on the VIM's state.
    fn begin_step(&mut self) {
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

    /// The VIM does not depend on the machine, so catching it up by 30 steps of 1 ms is 30
    /// samples of the law, bit for bit; the law's integrals are left alone (a machine on the
    /// reference gets the VIM's own input, no feedback); garbage changes nothing.
    #[test]
    fn catch_up_advances_the_vim_alone() {
        let machine = CompassState::new([0.1, -0.1], [0.5, -0.5]);
        let mut a = follower();
        let mut b = follower();
        for _ in 0..30 {
            a.update(&machine, 1e-3);
        }
        b.catch_up(30e-3, 1e-3, 0.05);
        assert_eq!(a.reference(), b.reference());
        assert_eq!(a.t(), b.t());

        // 25 ms in steps of at most 1 ms: 25 of them, the same as 25 samples.
        let mut c = follower();
        let mut d = follower();
        c.catch_up(25e-3, 1.0e-3, 0.05);
        for _ in 0..25 {
            d.update(&machine, 1e-3);
        }
        assert!((c.t() - d.t()).abs() < 1e-15);
        assert!((c.reference().to_vector() - d.reference().to_vector()).norm() < 1e-12);

        let on_ref = *b.reference();
        let out = b.update(&on_ref, 1e-3);
        let vim_tau = S * out.vim_output.u;
        assert!(
            (out.tau - vim_tau).norm() < 1e-12,
            "{:?} vs {:?}",
            out.tau,
            vim_tau
        );

        let before = (*b.reference(), b.t());
        for (dt, h) in [(f64::NAN, 1e-3), (-1.0, 1e-3), (0.01, 0.0), (0.01, f64::INFINITY)] {
            b.catch_up(dt, h, 0.05);
            assert_eq!((*b.reference(), b.t()), before);
        }
    }

    /// A catch-up that reaches the VIM's heel-strike surface stops on it and waits there; the
    /// machine's strike then runs the impact map at the surface, pays the time owed after it
    /// (the same as a VIM started on the post-impact state at the surface's time and caught
    /// up by the time owed) and takes the machine's angles. A VIM that waits too long goes on.
    #[test]
    fn a_catch_up_waits_at_the_heel_strike_surface() {
        let model = CompassModel::new(CompassParams::table1()).unwrap();
        let phi = model.params().phi;
        let g = PidGains::new(100.0, 10.0, 0.0, 1.0).unwrap();
        let x0 = CompassState::new([0.15 + phi, -0.17 + phi], [0.7, 0.85]);
        let make = |t0: f64, x: CompassState| {
            ModelFollowing::new(
                model,
                EccRatio::new(0.34, 10.0).unwrap(),
                [g, g],
                t0,
                x,
                Limits::default(),
            )
            .unwrap()
        };
        let guard = |s: &CompassState| s.theta[0] + s.theta[1] - 2.0 * phi;
        let mut f = make(0.0, x0);
        f.catch_up(30e-3, 1e-3, 0.05);
        let at = *f.reference();
        let t_strike = f.t();
        assert!(guard(&at).abs() < 1e-8, "guard {}", guard(&at));
        assert!(t_strike > 1e-3 && t_strike < 29e-3, "{t_strike}");

        // Waiting: two samples owe their periods and do not move the VIM.
        f.update(&at, 1e-3);
        f.update(&at, 1e-3);
        assert_eq!((*f.reference(), f.t()), (at, t_strike));
        let owed = 32e-3 - t_strike;

        let machine = Vector2::new(-0.14, 0.16);
        f.on_heel_strike(&Vector2::new(machine[1], machine[0]));
        assert!((f.t() - 32e-3).abs() < 1e-12, "{}", f.t());
        assert_eq!(f.reference().theta, machine);
        let mut oracle = make(t_strike, heel_strike(&model, &at).post);
        oracle.catch_up(owed, 1e-3, 0.05);
        assert!((f.reference().dtheta - oracle.reference().dtheta).norm() < 1e-12);

        // A VIM that waits more than 0.1 s goes on without a strike.
        let mut f = make(0.0, x0);
        f.catch_up(30e-3, 1e-3, 0.05);
        for _ in 0..120 {
            f.update(&at, 1e-3);
        }
        assert!(f.t() > t_strike + 1e-3 && guard(f.reference()) > 0.0);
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
