//! The batch path: up to [`LANES`] compass simulations advanced together, their smooth flow in
//! SIMD lanes.
//!
//! Between events a simulation's step is the same arithmetic for every walker: three RK4 stages,
//! the end point's trig, Eq. 1, the ground reaction and the guards. [`HybridLanes`] keeps the
//! state of each of its simulations in lanes ([`ecc_core::math::Lanes`], one `f64` per walker,
//! AVX2 when the CPU has it) and runs that arithmetic once for all of them, with the formulas
//! the scalar path uses ([`ecc_core::model::compass::accelerations`],
//! [`ecc_core::model::compass::reaction`], [`ecc_core::math::sin_cos_add`]), so each lane is
//! bit for bit what [`Hybrid::advance`] gives. A lane whose step crosses a guard, or ends
//! non-finite, is handed back to its own [`Hybrid`] (its point rebuilt from the lanes) for that
//! one step, and the event is located, reset and checked by the scalar code; the lane is
//! reloaded after it. Only the controller is asked per walker (the same `compute`), and not at
//! all in the stages when every walker is passive.

// Lane loops index `0..LANES` on purpose: that form inlines into the AVX2 function and vectorises
// (closures, `array::from_fn` and iterator adaptors stayed out-of-line calls there, 2x slower).
#![allow(clippy::needless_range_loop)]

use super::{state_of, Advance, Hybrid, Point, TrigAnchor, NEAR_MAX, NG, X6};
use ecc_core::control::Controller;
use ecc_core::math::{sin_cos_add, Lanes, Real};
use ecc_core::model::compass::{
    accelerations, difference_trig, reaction, CompassTrig, Eq1Coeffs, ReactionCoeffs,
};
use ecc_core::state::CompassState;
use nalgebra::Vector2;

/// Simulations per [`HybridLanes`]: four `f64` lanes fill an AVX2 register.
pub const LANES: usize = 4;

type L = Lanes<LANES>;

/// Up to [`LANES`] compass simulations advanced together ([`Self::advance_all`]): each exactly as
/// its own [`Hybrid::advance`] would (tested bit for bit), the flow of all of them in lanes.
/// While a simulation is in the batch its lanes are its state; [`Self::remove`] gives it back
/// brought up to date.
#[derive(Debug, Clone)]
pub struct HybridLanes<C: Controller> {
    sims: Vec<Hybrid<C>>,
    /// Whether lane `i`'s state lives in the lanes (loaded, not ended, not walking [`Self::solo`]).
    live: [bool; LANES],
    /// Whether the one simulation held walks alone, on its own [`Hybrid::advance`] (its state in
    /// the simulation, not in the lanes): a round of the lanes costs about two scalar advances
    /// (172 ns for four walkers against 85 ns for one), so a walker with no company runs twice
    /// as fast on its own — the chain of a bifurcation diagram's heads, the last walk of a
    /// basin or a set of rollouts.
    solo: bool,
    s: Soa,
}

/// The lanes' state: lane `i` is simulation `i`; lanes past the last simulation copy lane 0,
/// so that their arithmetic stays finite (its results are never used).
#[derive(Debug, Clone, Copy)]
struct Soa {
    t: L,
    x: [L; 6],
    dx: [L; 6],
    /// `s1, c1, s2, c2, s12, c12` of the current point.
    trig: [L; 6],
    exact: [bool; LANES],
    guards: [[f64; NG]; LANES],
    anchor_theta: [L; 2],
    /// `s1, c1, s2, c2` of the anchor.
    anchor_trig: [L; 4],
    t0: [f64; LANES],
    h: [f64; LANES],
    n_next: [u64; LANES],
    /// Grid steps taken in the lanes since the lane was loaded.
    stepped: [u64; LANES],
    c: Eq1Coeffs<L>,
    rc: ReactionCoeffs<L>,
}

impl<C: Controller> Default for HybridLanes<C> {
    fn default() -> Self {
        let z = L::splat(0.0);
        Self {
            sims: Vec::with_capacity(LANES),
            live: [false; LANES],
            solo: false,
            s: Soa {
                t: z,
                x: [z; 6],
                dx: [z; 6],
                trig: [z; 6],
                exact: [false; LANES],
                guards: [[0.0; NG]; LANES],
                anchor_theta: [z; 2],
                anchor_trig: [z; 4],
                t0: [0.0; LANES],
                h: [0.0; LANES],
                n_next: [0; LANES],
                stepped: [0; LANES],
                c: Eq1Coeffs {
                    m11: z,
                    m22: z,
                    mbl: z,
                    k: z,
                    mb: z,
                    g: z,
                },
                rc: ReactionCoeffs {
                    k: z,
                    mb: z,
                    weight: z,
                    sin_phi: z,
                    cos_phi: z,
                },
            },
        }
    }
}

impl<C: Controller> HybridLanes<C> {
    /// How many simulations it holds.
    pub fn len(&self) -> usize {
        self.sims.len()
    }
    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.sims.is_empty()
    }
    /// Adds a simulation.
    ///
    /// # Panics
    /// When it already holds [`LANES`].
    pub fn push(&mut self, sim: Hybrid<C>) {
        assert!(self.sims.len() < LANES, "at most {LANES} simulations");
        if self.solo {
            // Company: the one that walked alone goes back into its lane.
            self.solo = false;
            self.load(0);
        }
        self.sims.push(sim);
        let i = self.sims.len() - 1;
        self.load(i);
        self.fill_spare();
    }
    /// Simulation `k`, brought up to date, taken out (the last one takes its place).
    pub fn remove(&mut self, k: usize) -> Hybrid<C> {
        self.solo = false;
        self.store(k);
        let last = self.sims.len() - 1;
        if k != last {
            self.copy_lane(last, k);
            self.live[k] = self.live[last];
        }
        self.live[last] = false;
        let sim = self.sims.swap_remove(k);
        self.fill_spare();
        sim
    }
    /// Time of simulation `k`, s.
    pub fn t(&self, k: usize) -> f64 {
        if self.live[k] {
            self.s.t.0[k]
        } else {
            self.sims[k].t()
        }
    }
    /// The outcome of simulation `k`, once it has ended.
    pub fn ended(&self, k: usize) -> Option<crate::record::Outcome> {
        self.sims[k].ended()
    }

    /// Lane `i` from simulation `i`.
    fn load(&mut self, i: usize) {
        let sim = &self.sims[i];
        let (p, s) = (&sim.point, &mut self.s);
        s.t.0[i] = p.t;
        for j in 0..6 {
            s.x[j].0[i] = p.x[j];
            s.dx[j].0[i] = p.dx[j];
        }
        let tr = &p.trig;
        for (l, v) in s
            .trig
            .iter_mut()
            .zip([tr.s1, tr.c1, tr.s2, tr.c2, tr.s12, tr.c12])
        {
            l.0[i] = v;
        }
        s.exact[i] = p.exact_trig;
        s.guards[i] = p.guards;
        let a = &sim.anchor;
        (s.anchor_theta[0].0[i], s.anchor_theta[1].0[i]) = (a.theta[0], a.theta[1]);
        for (l, v) in s
            .anchor_trig
            .iter_mut()
            .zip([a.trig.s1, a.trig.c1, a.trig.s2, a.trig.c2])
        {
            l.0[i] = v;
        }
        (s.t0[i], s.h[i], s.n_next[i], s.stepped[i]) = (sim.t0, sim.cfg.h, sim.n_next, 0);
        let e = sim.model.eq1_coeffs();
        (s.c.m11.0[i], s.c.m22.0[i], s.c.mbl.0[i]) = (e.m11, e.m22, e.mbl);
        (s.c.k.0[i], s.c.mb.0[i], s.c.g.0[i]) = (e.k, e.mb, e.g);
        let r = sim.model.reaction_coeffs();
        (s.rc.k.0[i], s.rc.mb.0[i], s.rc.weight.0[i]) = (r.k, r.mb, r.weight);
        (s.rc.sin_phi.0[i], s.rc.cos_phi.0[i]) = (r.sin_phi, r.cos_phi);
        self.live[i] = sim.ended.is_none();
    }

    /// Simulation `i` from lane `i`: its point rebuilt as its own evaluation would give it (the
    /// controller's output and the ground reaction are pure functions of the point), its anchor,
    /// grid index and step count.
    fn store(&mut self, i: usize) {
        if !self.live[i] {
            return;
        }
        let s = &mut self.s;
        let lane = |v: &[L; 6]| X6::new(v[0].0[i], v[1].0[i], v[2].0[i], v[3].0[i], v[4].0[i], v[5].0[i]);
        let (t, x, dx) = (s.t.0[i], lane(&s.x), lane(&s.dx));
        let trig = CompassTrig {
            s1: s.trig[0].0[i],
            c1: s.trig[1].0[i],
            s2: s.trig[2].0[i],
            c2: s.trig[3].0[i],
            s12: s.trig[4].0[i],
            c12: s.trig[5].0[i],
        };
        let sim = &mut self.sims[i];
        let st = state_of(&x);
        let out = sim.ctrl.compute(&sim.model, t, &st);
        let reaction = sim
            .model
            .ground_reaction_with(&trig, &st, &Vector2::new(dx[2], dx[3]));
        sim.point = Point {
            t,
            x,
            dx,
            out,
            reaction,
            guards: s.guards[i],
            trig,
            exact_trig: s.exact[i],
        };
        sim.anchor = TrigAnchor {
            theta: Vector2::new(s.anchor_theta[0].0[i], s.anchor_theta[1].0[i]),
            trig: CompassTrig::from_legs(
                s.anchor_trig[0].0[i],
                s.anchor_trig[1].0[i],
                s.anchor_trig[2].0[i],
                s.anchor_trig[3].0[i],
            ),
        };
        sim.n_next = s.n_next[i];
        sim.rk4_steps += s.stepped[i];
        if s.stepped[i] > 0 {
            sim.events_this_step = 0; // as every grid step leaves it
        }
        s.stepped[i] = 0;
    }

    /// Lane `to` := lane `from`.
    fn copy_lane(&mut self, from: usize, to: usize) {
        let s = &mut self.s;
        let mv = |l: &mut L| l.0[to] = l.0[from];
        mv(&mut s.t);
        s.x.iter_mut().chain(&mut s.dx).chain(&mut s.trig).for_each(mv);
        s.anchor_theta.iter_mut().chain(&mut s.anchor_trig).for_each(mv);
        for l in [
            &mut s.c.m11,
            &mut s.c.m22,
            &mut s.c.mbl,
            &mut s.c.k,
            &mut s.c.mb,
            &mut s.c.g,
        ] {
            mv(l);
        }
        for l in [
            &mut s.rc.k,
            &mut s.rc.mb,
            &mut s.rc.weight,
            &mut s.rc.sin_phi,
            &mut s.rc.cos_phi,
        ] {
            mv(l);
        }
        s.exact[to] = s.exact[from];
        s.guards[to] = s.guards[from];
        (s.t0[to], s.h[to], s.n_next[to], s.stepped[to]) =
            (s.t0[from], s.h[from], s.n_next[from], s.stepped[from]);
    }

    /// The lanes past the last simulation copy lane 0.
    fn fill_spare(&mut self) {
        for i in self.sims.len().max(1)..LANES {
            self.copy_lane(0, i);
        }
    }

    /// Advances every simulation once, each exactly as its own [`Hybrid::advance`] would, writing
    /// what each did into `out` (at least [`Self::len`] long).
    pub fn advance_all(&mut self, out: &mut [Advance]) {
        let n = self.sims.len();
        if n == 0 {
            return;
        }
        if n == 1 {
            if !self.solo {
                self.store(0);
                (self.live[0], self.solo) = (false, true);
            }
            out[0] = self.sims[0].advance();
            return;
        }
        let end = flow(&self.sims, &self.s);
        let mut commit = [false; LANES];
        for i in 0..n {
            if !self.live[i] {
                out[i] = self.sims[i].advance(); // ended: says so
                continue;
            }
            let e = &end.x;
            let x1 = X6::new(e[0].0[i], e[1].0[i], e[2].0[i], e[3].0[i], e[4].0[i], e[5].0[i]);
            let crossed = super::all_finite(&x1) && {
                let st = state_of(&x1);
                let trig = end.trig(i);
                let g1 = self.sims[i].guards_at(end.t.0[i], &st, &trig, (end.r_t.0[i], end.r_n.0[i]));
                let g0 = &self.s.guards[i];
                // Rising through zero on (t, t + h]: branch-free over the guards, as the scalar
                // path's mask.
                let mut crossed = false;
                for (&a, &b) in g0.iter().zip(&g1) {
                    crossed |= (a < 0.0) & (b >= 0.0);
                }
                if !crossed {
                    self.s.guards[i] = g1;
                }
                crossed
            };
            if !super::all_finite(&x1) || crossed {
                // This step belongs to the scalar code: events, resets, falls.
                self.store(i);
                out[i] = self.sims[i].advance();
                self.load(i);
            } else {
                commit[i] = true;
                out[i] = Advance::Grid;
            }
        }
        // The spare lanes keep their copy: their arithmetic is never used.
        self.commit(&end, &commit);
    }

    /// The lanes of `commit` take the step's end `end` (their guards are already in).
    fn commit(&mut self, end: &End, commit: &[bool; LANES]) {
        let s = &mut self.s;
        s.t = pick(end.t, s.t, commit);
        for j in 0..6 {
            s.x[j] = pick(end.x[j], s.x[j], commit);
            s.dx[j] = pick(end.dx[j], s.dx[j], commit);
            s.trig[j] = pick(end.trig[j], s.trig[j], commit);
        }
        // A point with `libm`'s own trig becomes its lane's anchor (`Hybrid::set_point`).
        let mut anchor = [false; LANES];
        for i in 0..LANES {
            anchor[i] = commit[i] && end.exact[i];
        }
        for j in 0..2 {
            s.anchor_theta[j] = pick(end.x[j], s.anchor_theta[j], &anchor);
        }
        for j in 0..4 {
            s.anchor_trig[j] = pick(end.trig[j], s.anchor_trig[j], &anchor);
        }
        for i in 0..LANES {
            if commit[i] {
                s.exact[i] = end.exact[i];
                s.n_next[i] += 1;
                s.stepped[i] += 1;
            }
        }
    }
}

/// `new` in the lanes of `m`, `old` in the others.
#[inline(always)]
fn pick(new: L, old: L, m: &[bool; LANES]) -> L {
    let mut o = old;
    for i in 0..LANES {
        if m[i] {
            o.0[i] = new.0[i];
        }
    }
    o
}

/// One RK4 step's end in every lane: time, state, derivative, trig (and whether `libm`'s), and
/// the ground reaction's components along and normal to the surface.
struct End {
    t: L,
    x: [L; 6],
    dx: [L; 6],
    trig: [L; 6],
    exact: [bool; LANES],
    r_t: L,
    r_n: L,
}

impl End {
    fn trig(&self, i: usize) -> CompassTrig {
        let t = &self.trig;
        CompassTrig {
            s1: t[0].0[i],
            c1: t[1].0[i],
            s2: t[2].0[i],
            c2: t[3].0[i],
            s12: t[4].0[i],
            c12: t[5].0[i],
        }
    }
}

/// One RK4 step of every lane to its next grid point and the evaluation of its end: what
/// [`Hybrid::integrate_from_point`] does for one simulation. The same source compiled for AVX2
/// and for the baseline target (both give the same bits).
fn flow<C: Controller>(sims: &[Hybrid<C>], s: &Soa) -> End {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked just above; the function needs nothing else.
        return unsafe { flow_avx2(sims, s) };
    }
    flow_any(sims, s)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn flow_avx2<C: Controller>(sims: &[Hybrid<C>], s: &Soa) -> End {
    flow_any(sims, s)
}

/// [`flow`] for any target. Plain loops and `#[inline(always)]` helpers only: a closure or
/// `array::from_fn` here would stay an out-of-line call compiled without AVX2.
#[inline(always)]
fn flow_any<C: Controller>(sims: &[Hybrid<C>], s: &Soa) -> End {
    // Zero inputs in every walker (passive): `compute(..).u` is zero whatever the state, so no
    // stage asks for it.
    let passive = sims.iter().all(|s| s.ctrl.input_is_zero());
    // The step to each lane's next grid point, `t0 + n h - t` (`Hybrid::grid_step`).
    let mut h = L::splat(0.0);
    for i in 0..LANES {
        h.0[i] = (s.t0[i] + s.n_next[i] as f64 * s.h[i]) - s.t.0[i];
    }
    let half = L::splat(0.5) * h;
    let (t, x, k1) = (s.t, &s.x, &s.dx);
    let k2 = stage(sims, passive, s, t + half, &offset(x, k1, half));
    let k3 = stage(sims, passive, s, t + half, &offset(x, &k2, half));
    let k4 = stage(sims, passive, s, t + h, &offset(x, &k3, h));
    let sixth = h / L::splat(6.0);
    let mut x1 = *x;
    for j in 0..6 {
        x1[j] = x[j] + (k1[j] + (k2[j] + k3[j]) * L::splat(2.0) + k4[j]) * sixth;
    }
    let t1 = t + h;

    // The end point (`Hybrid::eval_point_inline`): its trig by `TrigAnchor::point_trig`'s rule.
    let (d1, d2) = (x1[0] - s.anchor_theta[0], x1[1] - s.anchor_theta[1]);
    let [as1, ac1, as2, ac2] = s.anchor_trig;
    let (mut s1, mut c1) = sin_cos_add(as1, ac1, d1);
    let (mut s2, mut c2) = sin_cos_add(as2, ac2, d2);
    let exact = far(d1, d2, 0.5 * NEAR_MAX);
    if exact.iter().any(|&e| e) {
        for i in (0..LANES).filter(|&i| exact[i]) {
            let tr = CompassTrig::new(&Vector2::new(x1[0].0[i], x1[1].0[i]));
            (s1.0[i], c1.0[i], s2.0[i], c2.0[i]) = (tr.s1, tr.c1, tr.s2, tr.c2);
        }
    }
    let (s12, c12) = difference_trig(s1, c1, s2, c2);
    let (u1, u2) = inputs(sims, passive, t1, &x1);
    let dx1 = derivative(&s.c, (s1, s2, s12, c12), &x1, (u1, u2));
    let (_, _, r_t, r_n) = reaction(&s.rc, (s1, c1, s2, c2), (x1[2], x1[3]), (dx1[2], dx1[3]));
    End {
        t: t1,
        x: x1,
        dx: dx1,
        trig: [s1, c1, s2, c2, s12, c12],
        exact,
        r_t,
        r_n,
    }
}

/// The lanes whose angles moved more than `max` from the anchor's (or are not finite: NaN fails
/// the comparison): they take `libm`'s trig. Branch-free, so that it stays in vector registers;
/// the rare lane it finds is fixed up after.
#[inline(always)]
fn far(d1: L, d2: L, max: f64) -> [bool; LANES] {
    let mut far = [false; LANES];
    for i in 0..LANES {
        far[i] = !((d1.0[i].abs() <= max) & (d2.0[i].abs() <= max));
    }
    far
}

/// `x + k by`, lane by lane (a stage's argument).
#[inline(always)]
fn offset(x: &[L; 6], k: &[L; 6], by: L) -> [L; 6] {
    let mut y = *x;
    for j in 0..6 {
        y[j] = x[j] + k[j] * by;
    }
    y
}

/// Each walker's inputs `u` at `(t, x)` (zero without asking when all are `passive`); a lane past
/// the last simulation asks the first.
#[inline(always)]
fn inputs<C: Controller>(sims: &[Hybrid<C>], passive: bool, t: L, x: &[L; 6]) -> (L, L) {
    let (mut u1, mut u2) = (L::splat(0.0), L::splat(0.0));
    if !passive {
        for i in 0..LANES {
            let sim = &sims[if i < sims.len() { i } else { 0 }];
            let st = CompassState {
                theta: Vector2::new(x[0].0[i], x[1].0[i]),
                dtheta: Vector2::new(x[2].0[i], x[3].0[i]),
            };
            let u = sim.ctrl.compute(&sim.model, t.0[i], &st).u;
            (u1.0[i], u2.0[i]) = (u[0], u[1]);
        }
    }
    (u1, u2)
}

/// The augmented derivative (`Hybrid::deriv`): rates, Eq. 1, and the integrands of `W` and
/// `W_abs`.
#[inline(always)]
fn derivative(c: &Eq1Coeffs<L>, trig: (L, L, L, L), x: &[L; 6], (u1, u2): (L, L)) -> [L; 6] {
    let (dd1, dd2) = accelerations(c, trig, (x[2], x[3]), (u1, u2));
    let p1 = u1 * x[2];
    let p2 = u2 * (x[2] - x[3]);
    [x[2], x[3], dd1, dd2, p1 + p2, p1.abs() + p2.abs()]
}

/// One RK4 stage in every lane (`Hybrid::stage`): the anchor's trig by [`sin_cos_add`] (a lane
/// whose angle moved too far, or is not finite, gets `libm`'s, as [`CompassTrig::near`] does),
/// the inputs, the derivative.
#[inline(always)]
fn stage<C: Controller>(sims: &[Hybrid<C>], passive: bool, s: &Soa, t: L, x: &[L; 6]) -> [L; 6] {
    let (d1, d2) = (x[0] - s.anchor_theta[0], x[1] - s.anchor_theta[1]);
    let [as1, ac1, as2, ac2] = s.anchor_trig;
    let (mut s1, mut c1) = sin_cos_add(as1, ac1, d1);
    let (mut s2, mut c2) = sin_cos_add(as2, ac2, d2);
    let far = far(d1, d2, NEAR_MAX);
    if far.iter().any(|&f| f) {
        for i in (0..LANES).filter(|&i| far[i]) {
            let tr = CompassTrig::new(&Vector2::new(x[0].0[i], x[1].0[i]));
            (s1.0[i], c1.0[i], s2.0[i], c2.0[i]) = (tr.s1, tr.c1, tr.s2, tr.c2);
        }
    }
    let (s12, c12) = difference_trig(s1, c1, s2, c2);
    let u = inputs(sims, passive, t, x);
    derivative(&s.c, (s1, s2, s12, c12), x, u)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    /// Runs `sims` to their ends (at most `n` advances) both ways, every simulation on its own and
    /// all of them in lanes (taken out and put back at times, as the analyses do), and requires
    /// the same advances and, taken out, the same simulations, bit for bit.
    fn assert_lanes_match_scalar<C: Controller + Clone + PartialEq + core::fmt::Debug>(
        sims: &[Hybrid<C>],
        n: usize,
    ) -> usize {
        let mut events = 0;
        for group in sims.chunks(LANES) {
            let mut one = group.to_vec();
            let mut lanes = HybridLanes::default();
            for s in group {
                lanes.push(s.clone());
            }
            let mut out = vec![Advance::Grid; LANES];
            for k in 0..n {
                lanes.advance_all(&mut out);
                for (i, (s, o)) in one.iter_mut().zip(&out).enumerate() {
                    let a = s.advance();
                    assert_eq!(&a, o, "sim {i}, call {k}");
                    events += usize::from(matches!(a, Advance::Event(_)));
                }
                if k % 97 == 0 {
                    // Out and back in: everything the lanes held is in the simulation.
                    let i = k % group.len();
                    let back = lanes.remove(i);
                    let j = lanes.len(); // the last index once it is back
                    assert!(back.point() == one[i].point(), "call {k}: points differ");
                    assert_eq!(back.anchor, one[i].anchor, "call {k}");
                    assert_eq!(back.n_next, one[i].n_next, "call {k}");
                    assert_eq!(back.rk4_steps(), one[i].rk4_steps(), "call {k}");
                    assert_eq!(back.events_this_step, one[i].events_this_step, "call {k}");
                    lanes.push(back);
                    // `remove` put the last in `i`'s place, `push` the removed one last.
                    one.swap(i, j);
                }
                if out[..group.len()].iter().all(|o| matches!(o, Advance::Ended(_))) {
                    break;
                }
            }
            for i in (0..group.len()).rev() {
                let s = lanes.remove(i);
                let o = one.remove(i);
                assert!(s.point() == o.point(), "final points differ");
                assert_eq!(s.ctrl, o.ctrl);
            }
        }
        events
    }

    /// The passive walker on five slopes (a full batch and one of one), falls and heel strikes
    /// included, and fig7's ECC controller with its switching surfaces on perturbed starts.
    #[test]
    fn lanes_are_the_scalar_path_bit_for_bit() {
        let text = include_str!("../../../../scenarios/goswami.toml");
        let s = Scenario::from_toml(text, "goswami").unwrap();
        let sims: Vec<_> = [0.03, 0.0525, 0.06, 0.075, 0.2]
            .iter()
            .map(|&phi| {
                let sc = s.with_param("phi", phi).unwrap();
                Hybrid::new(sc.model, sc.sim, sc.controller, 0.0, sc.x0).unwrap()
            })
            .collect();
        let events = assert_lanes_match_scalar(&sims, 4000);
        assert!(events >= 10, "{events} events: the walks should strike heels");

        let s = Scenario::named("fig7").unwrap();
        let sims: Vec<_> = (0..8)
            .map(|i| {
                let mut x = s.x0;
                x.dtheta[0] *= 1.0 + 0.002 * f64::from(i);
                Hybrid::new(s.model, s.sim, s.controller, 0.0, x).unwrap()
            })
            .collect();
        let events = assert_lanes_match_scalar(&sims, 3000);
        assert!(events >= 16, "{events} events");
    }

    /// A walker alone in the batch walks on its own advance, and back in its lane when another
    /// joins: the same advances as the scalar path through every change of company (one, two,
    /// one, four, one), heel strikes included.
    #[test]
    fn a_walker_alone_then_in_company_is_the_scalar_path_bit_for_bit() {
        let text = include_str!("../../../../scenarios/goswami.toml");
        let s = Scenario::from_toml(text, "goswami").unwrap();
        let sim = |phi: f64| {
            let sc = s.with_param("phi", phi).unwrap();
            Hybrid::new(sc.model, sc.sim, sc.controller, 0.0, sc.x0).unwrap()
        };
        let mut one = vec![sim(0.0525)];
        let mut lanes = HybridLanes::default();
        lanes.push(one[0].clone());
        let mut out = vec![Advance::Grid; LANES];
        let mut events = 0;
        // Company at these calls: `n` walkers from then on.
        let plan = [(0, 1), (613, 2), (1400, 1), (2101, 4), (2950, 1)];
        for k in 0..4000 {
            if let Some(&(_, n)) = plan.iter().find(|(at, _)| *at == k) {
                while lanes.len() > n {
                    let i = lanes.len() - 1;
                    let back = lanes.remove(i);
                    let o = one.remove(i);
                    assert!(back.point() == o.point(), "call {k}: points differ");
                    assert_eq!(back.rk4_steps(), o.rk4_steps(), "call {k}");
                }
                while lanes.len() < n {
                    let phi = 0.05 + 0.004 * lanes.len() as f64;
                    one.push(sim(phi));
                    lanes.push(one.last().unwrap().clone());
                }
                assert!(!lanes.solo, "call {k}: a change of company ends walking alone");
            }
            lanes.advance_all(&mut out);
            assert_eq!(lanes.solo, lanes.len() == 1, "call {k}");
            for (i, s) in one.iter_mut().enumerate() {
                let a = s.advance();
                assert_eq!(a, out[i], "walker {i}, call {k}");
                events += usize::from(matches!(a, Advance::Event(_)));
                assert_eq!(lanes.t(i).to_bits(), s.t().to_bits(), "walker {i}, call {k}");
            }
        }
        assert!(events >= 4, "{events} events: the walks should strike heels");
        let back = lanes.remove(0);
        assert!(back.point() == one[0].point());
        assert_eq!(back.anchor, one[0].anchor);
        assert_eq!(back.n_next, one[0].n_next);
    }

    /// The baseline build of the flow equals the AVX2 one (which `advance_all` takes on a CPU
    /// with AVX2).
    #[test]
    fn the_flow_is_the_same_on_every_target() {
        let s = Scenario::named("fig7").unwrap();
        let mut lanes = HybridLanes::default();
        for i in 0..3 {
            let mut x = s.x0;
            x.theta[0] += 0.001 * f64::from(i);
            lanes.push(Hybrid::new(s.model, s.sim, s.controller, 0.0, x).unwrap());
        }
        let mut out = vec![Advance::Grid; LANES];
        for _ in 0..300 {
            let (a, b) = (flow_any(&lanes.sims, &lanes.s), flow(&lanes.sims, &lanes.s));
            let bits = |v: &[L]| v.iter().flat_map(|l| l.0.map(f64::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&a.x), bits(&b.x));
            assert_eq!(bits(&a.dx), bits(&b.dx));
            assert_eq!(bits(&[a.r_t, a.r_n]), bits(&[b.r_t, b.r_n]));
            lanes.advance_all(&mut out);
        }
    }
}
