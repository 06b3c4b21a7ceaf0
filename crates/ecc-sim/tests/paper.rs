//! The paper's claims (docs/scenarios.md), reproduced by the named scenarios. These are the acceptance tests
//! of the physics: each number here is the paper's or follows from its text.

use ecc_core::prelude::*;
use ecc_sim::poincare::{fixed_point, section_of, state_from_section, FixedPoint, PoincareConfig};
use ecc_sim::scenario::{Scenario, E0_FIG9};
use ecc_sim::{simulate, EventKind, SimResult};

fn run(name: &str, duration: f64) -> (Scenario, SimResult) {
    let s = Scenario::named(name).unwrap();
    let cfg = ecc_sim::SimConfig { duration, ..s.sim };
    let r = simulate(&s.model, &cfg, s.controller, &s.x0).unwrap();
    assert!(r.outcome.is_walking(), "{name}: {}", r.outcome);
    (s, r)
}

fn fixed(s: &Scenario, r: &SimResult) -> FixedPoint {
    let guess = section_of(&r.steps.last().unwrap().post_impact);
    fixed_point(&s.model, &s.controller, &PoincareConfig::default(), &guess).unwrap()
}

/// Sample indices of the last complete step (between its two heel strikes), excluding the event
/// samples themselves.
fn last_step_range(r: &SimResult) -> std::ops::Range<usize> {
    let ts = &r.series;
    let n = *ts.step.last().unwrap();
    let first = ts.step.iter().position(|&k| k == n - 1).unwrap();
    let last = ts.step.iter().rposition(|&k| k == n - 1).unwrap();
    first + 1..last
}

#[test]
fn fig3_passive_walking_on_a_slope() {
    let (s, r) = run("fig3", 20.0);
    let m = &s.model;
    let phi = m.params().phi;
    // CH2: dtheta1 > 0 throughout.
    assert!(r.series.dtheta.iter().all(|d| d[0] > 0.0));
    // CH1/E2: E_phi increases monotonically during each swing, drops at each impact.
    let range = last_step_range(&r);
    let e = &r.series.virtual_energy[range.clone()];
    assert!(e.windows(2).all(|w| w[1] > w[0]), "E_phi not monotonic in swing");
    for ev in r.events.iter().filter(|e| e.kind == EventKind::HeelStrike) {
        assert!(m.virtual_energy(&ev.post) < m.virtual_energy(&ev.pre));
    }
    // Total energy is conserved in the passive swing (the slope potential is right).
    let en = &r.series.energy[range.clone()];
    let drift = en.iter().map(|v| (v - en[0]).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-9, "passive swing energy drift {drift:e} J");
    // Equivalent torques of Fig. 3(c), in slope-normal angles: nearly constant over a step.
    let vg = m.with_gravity(m.params().g * phi.cos()).unwrap();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for th in &r.series.theta[range] {
        let q = Vector2::new(th[0] - phi, th[1] - phi);
        let u = vg.horizontal_gravity_torques(&q, m.params().g * phi.sin());
        for i in 0..2 {
            lo[i] = lo[i].min(u[i]);
            hi[i] = hi[i].max(u[i]);
        }
    }
    for i in 0..2 {
        let rel = (hi[i] - lo[i]) / hi[i].abs();
        assert!(rel < 0.1, "u{} varies by {:.1}% over a step", i + 1, 100.0 * rel);
    }
    // E1: converges to a stable limit cycle.
    let fp = fixed(&s, &r);
    assert!(fp.is_stable(), "{:?}", fp.eigenvalues);
    let last = section_of(&r.steps.last().unwrap().post_impact);
    assert!(
        (last - fp.x).norm() < 1e-8,
        "the run did not converge to the fixed point"
    );
}

#[test]
fn fig5_ecc_with_zmp_manipulation() {
    let (s, r) = run("fig5", 15.0);
    let range = last_step_range(&r);
    let zmp = &r.series.zmp[range.clone()];
    let mode = &r.series.mode[range.clone()];
    // Just after impact (u1 = u⁻) the ZMP is ahead of the ankle; later (u1 = u⁺, hip mode) behind.
    assert!(mode[0] == EccZmpMode::AnkleNegative as u8);
    assert!(zmp[0] > 0.0, "ZMP just after impact: {}", zmp[0]);
    let n = zmp.len();
    assert!(
        zmp[n / 2..].iter().all(|z| *z < 0.0),
        "ZMP not behind the ankle later in the step"
    );
    // The hip torque is large while the ZMP is shifted forward.
    let u = &r.series.u[range];
    let fwd = u
        .iter()
        .zip(zmp)
        .filter(|(_, z)| **z > 0.0)
        .map(|(u, _)| u[1].abs())
        .fold(0.0, f64::max);
    let back = u
        .iter()
        .zip(zmp)
        .filter(|(_, z)| **z < 0.0)
        .map(|(u, _)| u[1].abs())
        .fold(0.0, f64::max);
    assert!(
        fwd > 3.0 * back,
        "max |u2| with the ZMP forward {fwd} vs behind {back}"
    );
    // All three modes occur in every step, in order.
    assert!(mode.windows(2).all(|w| w[1] >= w[0]));
    assert_eq!(*mode.last().unwrap(), EccZmpMode::Hip as u8);
    // The energy constraint holds: dE/dt = lambda between impacts.
    let ts = &r.series;
    let range = last_step_range(&r);
    let (i, j) = (range.start, range.end - 1);
    let rate = (ts.energy[j] - ts.energy[i]) / (ts.t[j] - ts.t[i]);
    // RK4 error of the stiff post-impact stretch (see integrator.rs) bounds this at ~1e-8.
    assert!((rate - 0.07).abs() < 1e-7, "dE/dt = {rate}");
    let fp = fixed(&s, &r);
    assert!(fp.is_stable(), "{:?}", fp.eigenvalues);
}

#[test]
fn fig6_fig7_equal_speed_and_three_times_smaller_ankle_torque() {
    let (s6, r6) = run("fig6", 15.0);
    let (s7, r7) = run("fig7", 15.0);
    let (f6, f7) = (fixed(&s6, &r6), fixed(&s7, &r7));
    assert!(f6.is_stable() && f7.is_stable());
    let rel = (f6.speed - f7.speed).abs() / f7.speed;
    assert!(rel < 0.005, "speeds {} vs {}", f6.speed, f7.speed);
    let (u6, u7) = (
        r6.steps.last().unwrap().max_abs_u1,
        r7.steps.last().unwrap().max_abs_u1,
    );
    let ratio = u6 / u7;
    assert!(
        (2.5..3.5).contains(&ratio),
        "max |u1| ETC {u6} / ECC {u7} = {ratio}"
    );
}

#[test]
fn fig7_energy_after_impact_is_e0() {
    let (s, r) = run("fig7", 15.0);
    let fp = fixed(&s, &r);
    let e = s.model.energy(&state_from_section(&s.model, &fp.x));
    assert!(
        (e - E0_FIG9).abs() < 1e-3,
        "E just after impact {e} vs the paper's {E0_FIG9}"
    );
    // The ECC constraint: energy rises at exactly lambda between impacts.
    let range = last_step_range(&r);
    let ts = &r.series;
    for k in range.clone().step_by(50) {
        let rate = (ts.energy[k] - ts.energy[range.start]) / (ts.t[k] - ts.t[range.start]).max(1e-12);
        if k > range.start {
            assert!((rate - 0.34).abs() < 1e-9, "dE/dt = {rate}");
        }
    }
}

#[test]
fn fig9_energy_feedback_shrinks_the_max_singular_value() {
    let s = Scenario::named("fig9").unwrap();
    let cfg = PoincareConfig::default();
    let mut guess = None;
    let mut prev = f64::INFINITY;
    for k in 0..=10 {
        let zeta = k as f64;
        let sk = s.with_param("zeta", zeta).unwrap();
        let g = match guess {
            Some(g) => g,
            None => {
                let r = simulate(
                    &sk.model,
                    &ecc_sim::SimConfig {
                        duration: 15.0,
                        record_every: 0,
                        ..sk.sim
                    },
                    sk.controller,
                    &sk.x0,
                )
                .unwrap();
                section_of(&r.steps.last().unwrap().post_impact)
            }
        };
        let fp = fixed_point(&sk.model, &sk.controller, &cfg, &g).unwrap();
        assert!(fp.is_stable(), "zeta = {zeta}: {:?}", fp.eigenvalues);
        let sv = fp.max_singular_value();
        assert!(
            sv < prev,
            "max singular value not decreasing at zeta = {zeta}: {sv} >= {prev}"
        );
        prev = sv;
        guess = Some(fp.x);
    }
}
