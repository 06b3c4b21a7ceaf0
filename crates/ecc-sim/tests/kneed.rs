//! The kneed biped's phase machine (Fig. 11) and the paper's claims for Fig. 12 (docs/scenarios.md): the knee
//! locks without loss, unlocks at `X_g = 0`, strikes, the compass phase ends in a heel strike, and
//! the gait converges to a stable cycle. Plus the automaton's guarantees: events isolated inside the
//! step, energy bookkeeping across every transition, and a clear outcome (never a hang) when the
//! walk leaves the sequence.

use ecc_core::control::Passive;
use ecc_core::kneed::{knee_strike_energy_change, KneedController};
use ecc_core::model::kneed::KneedState;
use ecc_sim::kneed::*;
use ecc_sim::poincare::{FixedPoint, SectionPoint};
use ecc_sim::{FallReason, SimConfig};
use std::sync::OnceLock;

/// The fig12 scenario run for 20 s (25 steps) and its fixed point, computed once for all the tests.
fn fig12_run() -> &'static (KneedScenario, KneedSimResult, FixedPoint) {
    static RUN: OnceLock<(KneedScenario, KneedSimResult, FixedPoint)> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut sc = fig12();
        sc.sim.duration = 20.0;
        let r = sc.simulate().unwrap();
        let guess = section_of(&r.steps.last().unwrap().post_impact);
        let fp = fixed_point(&sc.model, &sc.controller, &poincare_config(&sc), &guess).unwrap();
        (sc, r, fp)
    })
}

fn run_from(x0: &KneedState, duration: f64) -> KneedSimResult {
    let sc = fig12();
    let cfg = SimConfig { duration, ..sc.sim };
    simulate(&sc.model, &cfg, sc.controller, x0).unwrap()
}

fn section(a: f64, w1: f64, w2: f64) -> KneedState {
    state_from_section(&fig12().model, &SectionPoint::new(a, w1, w2))
}

#[test]
fn fig12_walks_through_figure_11_every_step() {
    let (_, r, _) = fig12_run();
    assert!(r.outcome.is_walking(), "{}", r.outcome);
    assert!(r.steps.len() >= 24, "{} steps in 20 s", r.steps.len());
    // Every step: 2 → (3) → 4 → (5) → 6 → (7) → 8 → (9) → 2, nothing else.
    let cycle = [
        (Transition::LockOn, Phase::ThreeLinkI, Phase::VirtualCompass),
        (Transition::LockOff, Phase::VirtualCompass, Phase::ThreeLinkII),
        (Transition::KneeStrike, Phase::ThreeLinkII, Phase::Compass),
        (Transition::HeelStrike, Phase::Compass, Phase::ThreeLinkI),
    ];
    let full = r.steps.len() * 4;
    for (i, ev) in r.events.iter().enumerate() {
        let (tr, before, after) = cycle[i % 4];
        assert_eq!(
            (ev.transition, ev.phase_before, ev.phase_after),
            (tr, before, after),
            "event {i}"
        );
        assert_eq!(
            ev.step as usize,
            i / 4 + usize::from(tr == Transition::HeelStrike)
        );
    }
    assert!(r.events.len() >= full && r.events.len() < full + 4);
    // Strictly ordered in time, and every phase lasts (the sampled lock-off is not needed here).
    assert!(r.events.windows(2).all(|w| w[1].t > w[0].t + 1e-3));
    assert!(r.series.phase.iter().all(|p| [2, 4, 6, 8].contains(p)));
}

#[test]
fn fig12_knee_locks_without_loss_then_unlocks_at_xg_zero_and_strikes() {
    let (sc, r, _) = fig12_run();
    let m = &sc.model;
    for ev in &r.events {
        let (pre, post) = (&ev.pre, &ev.post);
        match ev.transition {
            Transition::LockOn => {
                // dtheta2 = dtheta3 at the lock, and no energy lost (Eq. 43).
                assert!(
                    (pre.dtheta[1] - pre.dtheta[2]).abs() < 1e-10,
                    "{:e}",
                    pre.knee_rate()
                );
                assert!(
                    ev.energy_change.abs() <= 1e-9,
                    "lock dE = {:e} J",
                    ev.energy_change
                );
                assert!((m.energy(post) - m.energy(pre)).abs() <= 1e-9);
                assert!(knee_strike_energy_change(m, pre).abs() <= 1e-18);
                // The knee is well bent when it locks, and stays at that angle.
                assert!(pre.knee_angle() > 0.3, "knee angle at lock {}", pre.knee_angle());
                assert!((post.theta - pre.theta).amax() <= 1e-15);
            }
            Transition::LockOff => {
                assert!(
                    m.x_g(&pre.theta).abs() < 1e-10,
                    "X_g at lock-off {:e}",
                    m.x_g(&pre.theta)
                );
                assert!(
                    ev.energy_change.abs() <= 1e-12,
                    "lock-off dE = {:e}",
                    ev.energy_change
                );
                assert_eq!(post, pre);
            }
            Transition::KneeStrike => {
                assert!(pre.knee_angle().abs() < 1e-10);
                assert!(pre.knee_rate() < -0.1, "the knee extends into the stop");
                let eq43 = knee_strike_energy_change(m, pre);
                assert!(ev.energy_change < -0.1, "knee strike dE = {}", ev.energy_change);
                assert!((ev.energy_change - eq43).abs() < 1e-12 * m.energy(pre), "Eq. 43");
                assert!(ev.knee_impulse > 0.0);
                assert_eq!(post.dtheta[1], post.dtheta[2]);
            }
            Transition::HeelStrike => {
                assert!(ev.energy_change < -1.0, "heel strike dE = {}", ev.energy_change);
                assert!(ev.impulse[1] > 0.0, "the ground pushes");
                assert_eq!(
                    (post.knee_angle(), post.knee_rate()),
                    (0.0, 0.0),
                    "released straight"
                );
            }
        }
    }
}

#[test]
fn fig12_energy_rises_at_lambda_between_transitions() {
    // dE/dt = lambda (Eq. 40) in every mode, and each jump is the event's energy change.
    let (sc, r, _) = fig12_run();
    let m = &sc.model;
    let lambda = sc.controller.lambda();
    assert!(r.series.status.iter().all(|s| *s == 0), "no saturation on fig12");
    for w in r.events.windows(2) {
        let gain = m.energy(&w[1].pre) - m.energy(&w[0].post);
        let want = lambda * (w[1].t - w[0].t);
        assert!((gain - want).abs() < 1e-8, "dE {gain} vs lambda dt {want}");
    }
    for ev in &r.events {
        let jump = m.energy(&ev.post) - m.energy(&ev.pre);
        assert!((jump - ev.energy_change).abs() < 1e-12 * m.energy(&ev.pre));
    }
    // Per step: the input is lambda T, and on the cycle it pays for the knee and heel strikes.
    let last = r.steps.last().unwrap();
    assert!((last.energy_input - lambda * last.period).abs() < 1e-9);
    let losses = last.detail.energy_change[2] + last.detail.energy_change[3];
    assert!(
        (last.energy_input + losses).abs() < 1e-6,
        "{} vs {losses}",
        last.energy_input
    );
}

#[test]
fn fig12_events_are_isolated_inside_the_step() {
    // Guard value over its rate at the event: the event time's distance to the crossing.
    let (sc, r, _) = fig12_run();
    let (m, c) = (&sc.model, &sc.controller);
    for ev in &r.events {
        let x = &ev.pre;
        let dd = m.forward_dynamics(x, &c.compute(m, ev.t, x).u);
        let (g, rate) = match ev.transition {
            Transition::LockOn => (x.dtheta[1] - x.dtheta[2], dd[1] - dd[2]),
            Transition::LockOff => (m.x_g(&x.theta), m.velocities(x).com[0]),
            Transition::KneeStrike => (x.theta[1] - x.theta[2], x.dtheta[1] - x.dtheta[2]),
            Transition::HeelStrike => (x.theta[0] + x.theta[1], x.dtheta[0] + x.dtheta[1]),
        };
        assert!(
            g >= 0.0,
            "{:?}: the event is placed past the surface",
            ev.transition
        );
        assert!(rate > 0.0, "{:?}: a rising crossing", ev.transition);
        assert!(
            g / rate <= 1e-12,
            "{:?} located to {:e} s",
            ev.transition,
            g / rate
        );
    }
}

#[test]
fn fig12_converges_to_a_stable_cycle() {
    let (sc, r, fp) = fig12_run();
    assert!(fp.residual < 1e-10);
    assert!(fp.is_stable(), "multipliers {:?}", fp.eigenvalues);
    assert!(
        fp.eigenvalues.iter().all(|e| e.norm() < 0.5),
        "{:?}",
        fp.eigenvalues
    );
    // The run ends on the cycle.
    let last = section_of(&r.steps.last().unwrap().post_impact);
    assert!((last - fp.x).norm() < 1e-8, "{last} vs {}", fp.x);
    // The cycle itself: a forward gait, and the map returns to x*.
    assert!(fp.period > 0.5 && fp.period < 1.2 && fp.speed > 0.3);
    let ret = return_map(&sc.model, &sc.controller, &poincare_config(sc).sim, &fp.x).unwrap();
    assert!((ret.x_next - fp.x).norm() < 1e-10);
    // The section coordinates round-trip through the post-impact state.
    let x = state_from_section(&sc.model, &fp.x);
    assert_eq!(section_of(&x), fp.x);
    assert_eq!((x.knee_angle(), x.knee_rate()), (0.0, 0.0));
}

#[test]
fn fig12_swing_foot_clears_the_ground() {
    let (_, r, _) = fig12_run();
    for s in &r.steps[1..] {
        assert!(
            s.detail.min_swing_clearance > 0.02,
            "clearance {}",
            s.detail.min_swing_clearance
        );
        assert!(s.detail.lock_knee_angle > 0.3);
    }
    // Over the last step, the swing foot is above the ground between the two heel strikes.
    let ts = &r.series;
    let n = *ts.step.last().unwrap();
    let idx: Vec<usize> = (0..ts.len()).filter(|&i| ts.step[i] == n - 1).collect();
    for &i in &idx[3..idx.len() - 3] {
        assert!(
            ts.clearance[i] > 0.0,
            "t = {}: clearance {}",
            ts.t[i],
            ts.clearance[i]
        );
        assert!(ts.r_n[i] > 0.0);
    }
}

#[test]
fn unactuated_three_link_swing_conserves_energy_in_the_simulator() {
    let sc = fig12();
    let x0 = section(0.5, 1.0, 0.5);
    let cfg = SimConfig {
        duration: 0.2,
        falls: ecc_sim::FallConfig {
            backward: false,
            lift_off: false,
            ..Default::default()
        },
        ..sc.sim
    };
    let r = simulate(&sc.model, &cfg, Passive, &x0).unwrap();
    let e0 = sc.model.energy(&x0);
    // Up to the first transition (the lock), the knee is free: phase 2 only.
    let end = r.events.first().map_or(r.series.len(), |ev| {
        r.series.t.iter().position(|t| *t >= ev.t).unwrap()
    });
    assert!(end > 100, "{end} samples in phase I");
    let drift = r.series.energy[..end]
        .iter()
        .map(|e| (e - e0).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-9, "passive 3-link swing drift {drift:e} J");
    // And across the whole run the only energy changes are the events'.
    let jumps: f64 = r.events.iter().map(|e| e.energy_change).sum();
    let e_end = *r.series.energy.last().unwrap();
    assert!((e_end - e0 - jumps).abs() < 1e-8, "{e_end} - {e0} vs {jumps}");
}

#[test]
fn sequence_violations_end_the_run_with_a_clear_outcome() {
    // Knee straight but already hyper-extending when released: no 3-link phase I.
    let x = KneedState::new([-0.25, 0.25, 0.25], [1.0, 0.5, 0.4]);
    let r = run_from(&x, 5.0);
    assert!(
        matches!(
            r.outcome,
            KneedOutcome::OutOfSequence {
                violation: SequenceViolation::KneeDoesNotFlex,
                phase: Phase::ThreeLinkI,
                ..
            }
        ),
        "{}",
        r.outcome
    );
    assert_eq!(r.t_final, 0.0);

    // Knee bent and already extending: it never reaches the lock condition and strikes in phase I.
    let x = KneedState::new([-0.25, 0.25, 0.30], [1.0, 0.5, -2.5]);
    let r = run_from(&x, 5.0);
    assert!(
        matches!(
            r.outcome,
            KneedOutcome::OutOfSequence {
                violation: SequenceViolation::KneeStrikeBeforeLock,
                ..
            }
        ),
        "{}",
        r.outcome
    );
    assert!(r.t_final < 0.2 && r.events.is_empty());

    // A short step: the swing foot lands before the knee has straightened.
    let r = run_from(&section(0.2, 1.0, 0.0), 5.0);
    match r.outcome {
        KneedOutcome::OutOfSequence {
            violation: SequenceViolation::HeelStrikeOutOfPhase,
            phase,
            t,
        } => {
            assert!(!matches!(phase, Phase::Compass));
            assert!(t < 1.0);
            let ts = &r.series;
            assert!(
                ts.clearance.last().unwrap().abs() < 1e-9,
                "ends with the foot on the ground"
            );
        }
        o => panic!("{o}"),
    }
    assert!(r.outcome.to_string().contains("before the knee strike"));

    // A step that would last too long ends at the step time limit, not at the run's duration.
    let sc = fig12();
    let cfg = SimConfig {
        duration: 1e4,
        ..sc.sim
    };
    let mut sim = KneedHybrid::new(sc.model, cfg, sc.controller, 0.0, sc.x0).unwrap();
    sim.set_max_step_time(0.3).unwrap();
    let outcome = loop {
        if let KneedAdvance::Ended(o) = sim.advance() {
            break o;
        }
    };
    assert!(
        matches!(
            outcome,
            KneedOutcome::OutOfSequence {
                violation: SequenceViolation::StepTimeout,
                ..
            }
        ),
        "{outcome}"
    );
    assert!(sim.t() < 0.31);

    // Too slow: the walker falls back.
    let r = run_from(&section(0.4, 0.4, 0.0), 5.0);
    assert!(
        matches!(
            r.outcome,
            KneedOutcome::Fell {
                reason: FallReason::Backward,
                ..
            }
        ),
        "{}",
        r.outcome
    );
}

#[test]
fn the_lock_off_fires_at_once_when_the_knee_locks_past_xg_zero() {
    // Fast stance leg: the CoM passes the stance foot before the knee turns (sampled rule).
    let r = run_from(&section(0.2, 0.8, 0.0), 1.0);
    let m = fig12().model;
    let pair = r
        .events
        .windows(2)
        .find(|w| w[0].transition == Transition::LockOn)
        .expect("a lock");
    assert_eq!(pair[1].transition, Transition::LockOff);
    assert!(m.x_g(&pair[0].pre.theta) > 0.0);
    assert_eq!(pair[1].t, pair[0].t, "virtual compass phase of zero length");
    assert_eq!(pair[1].pre, pair[0].post);
}

#[test]
fn invalid_initial_states_are_rejected() {
    let sc = fig12();
    let hyper = KneedState::new([-0.25, 0.25, 0.2], [1.0, 0.5, 0.5]);
    let e = KneedHybrid::new(sc.model, sc.sim, sc.controller, 0.0, hyper).unwrap_err();
    assert_eq!(e.field, "theta3");
    let nan = KneedState::new([-0.25, f64::NAN, 0.25], [1.0, 0.5, 0.5]);
    let e = KneedHybrid::new(sc.model, sc.sim, sc.controller, 0.0, nan).unwrap_err();
    assert_eq!(e.field, "theta2");
    let bad = SimConfig { h: 0.0, ..sc.sim };
    assert_eq!(
        simulate(&sc.model, &bad, sc.controller, &sc.x0)
            .unwrap_err()
            .field,
        "h"
    );
}

#[test]
fn fig12_scenario_and_reports() {
    let sc = KneedScenario::named("fig12").unwrap();
    assert_eq!(sc, fig12());
    assert!(KneedScenario::named("fig7").is_none());
    assert_eq!(NAMED, ["fig12"]);
    assert_eq!((sc.controller.lambda(), sc.controller.mu()), (5.0, 4.0));
    assert_eq!(sc.x0, KneedState::new([-0.25, 0.25, 0.25], [1.0, 0.5, 0.5]));
    assert_eq!(sc.sim.h, 1e-3);
    let (sc, r, fp) = fig12_run();
    let mut out = Vec::new();
    write_run_report(&mut out, sc, r).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("outcome: walking"), "{text}");
    assert!(text.lines().count() > r.steps.len() + 5);
    let mut out = Vec::new();
    write_fixed_point_report(&mut out, sc, fp).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("verdict: stable"), "{text}");
    let mut csv = Vec::new();
    write_csv(&mut csv, &r.series).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), r.series.len() + 1);
    assert_eq!(lines[0], CSV_HEADER);
    assert!(lines.iter().all(|l| l.split(',').count() == 19));
}

#[test]
fn the_phase_machine_works_with_any_kneed_controller() {
    // Generic over the controller: a by-reference controller drives the same run.
    let sc = fig12();
    let mut c = sc.controller;
    let cfg = SimConfig {
        duration: 2.0,
        ..sc.sim
    };
    let a = simulate(&sc.model, &cfg, &mut c, &sc.x0).unwrap();
    let b = simulate(&sc.model, &cfg, sc.controller, &sc.x0).unwrap();
    assert_eq!(a.events, b.events);
    assert_eq!(c.mode_index(), 0);
}

#[test]
fn mcap_log_has_the_kneed_stick_figure_and_every_transition() {
    let sc = fig12();
    let cfg = SimConfig {
        duration: 2.0,
        ..sc.sim
    };
    let r = simulate(&sc.model, &cfg, sc.controller, &sc.x0).unwrap();
    let path = std::env::temp_dir().join(format!("ecc-kneed-{}.mcap", std::process::id()));
    write_mcap(&path, &sc, &r).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let mut counts = std::collections::BTreeMap::<String, usize>::new();
    let mut last_scene = None;
    let mut steps = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
        if m.channel.topic == "/kneed/steps" {
            steps.push(serde_json::from_slice::<serde_json::Value>(&m.data).unwrap());
        }
        if m.channel.topic == WALKER_TOPIC {
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.name, "foxglove.SceneUpdate");
            last_scene = Some(serde_json::from_slice::<serde_json::Value>(&m.data).unwrap());
        }
    }
    let n = r.series.len();
    assert_eq!(counts["/kneed/joint_state"], n);
    assert_eq!(counts["/kneed/energy"], n);
    assert_eq!(counts["/kneed/events"], r.events.len());
    assert_eq!(counts["/kneed/steps"], r.steps.len());
    assert_eq!(counts["/kneed/outcome"], 1);
    assert!(counts[WALKER_TOPIC] >= n / 10);
    // The step messages are the compass's `/steps` fields (stamped at the step's end, the ZMP
    // range, the post-impact state) with the knee's cycle beside them.
    for (m, s) in steps.iter().zip(&r.steps) {
        assert_eq!(m["t"], s.t_start + s.period);
        assert_eq!(m["period"], s.period);
        assert_eq!(m["zmp_range"][0], s.zmp_range[0]);
        assert_eq!(m["zmp_range"][1], s.zmp_range[1]);
        assert_eq!(m["cost_of_transport"], s.cost_of_transport);
        assert_eq!(m["t_knee_strike"], s.detail.t_transitions[2]);
        assert_eq!(m["energy_change"][3], s.detail.energy_change[3]);
        assert_eq!(m["post_impact"]["theta"][2], s.post_impact.theta[2]);
    }
    // The last frame: both legs drawn through their knees (3 points each), six masses, the ground.
    let scene = last_scene.unwrap();
    let walker = &scene["entities"][0];
    assert_eq!(walker["id"], "walker");
    assert_eq!(walker["lines"].as_array().unwrap().len(), 2);
    assert_eq!(walker["lines"][1]["points"].as_array().unwrap().len(), 3);
    assert_eq!(walker["spheres"].as_array().unwrap().len(), 6);
    assert_eq!(scene["entities"][1]["id"], "ground");
}

/// The interruptible variants are the plain ones when nothing interrupts (bit for bit), and stop
/// with `Interrupted` / `None` whenever the poll says so, wherever in the work that falls.
#[test]
fn interruptible_runs_and_fixed_points_stop_when_asked_and_agree_otherwise() {
    let (sc, r, fp) = fig12_run();
    let mut never = || false;
    let same = simulate_interruptible(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut never)
        .unwrap()
        .expect("not interrupted");
    assert_eq!(&same, r);
    // The poll comes at bounded intervals of work: at least once per PROGRESS_EVERY grid steps.
    let mut polls = 0u64;
    let mut count = || {
        polls += 1;
        false
    };
    simulate_interruptible(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut count).unwrap();
    let grid = (sc.sim.duration / sc.sim.h) as u64;
    assert!(
        polls >= grid / ecc_sim::run::PROGRESS_EVERY,
        "{polls} polls over {grid} grid steps"
    );
    let mut yes = || true;
    assert!(
        simulate_interruptible(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut yes)
            .unwrap()
            .is_none()
    );

    let pc = poincare_config(sc);
    let guess = section_of(&r.steps.last().unwrap().post_impact);
    let again = fixed_point_interruptible(&sc.model, &sc.controller, &pc, &guess, &mut || false).unwrap();
    assert_eq!(&again, fp);
    // Far from the cycle, so that Newton iterates: stopped after k polls, for every k up to the
    // number the whole computation makes, it says Interrupted (never a wrong answer).
    let far = section_of(&sc.x0);
    let mut total = 0u32;
    let whole = fixed_point_interruptible(&sc.model, &sc.controller, &pc, &far, &mut || {
        total += 1;
        false
    })
    .unwrap();
    assert!(
        whole.iterations >= 1 && total > 10,
        "{} iterations, {total} polls",
        whole.iterations
    );
    for k in [0, 1, 2, total / 3, total / 2, total - 1] {
        let mut calls = 0u32;
        let got = fixed_point_interruptible(&sc.model, &sc.controller, &pc, &far, &mut || {
            calls += 1;
            calls > k
        });
        assert_eq!(got, Err(KneedMapError::Interrupted), "stopped after {k} polls");
    }
    assert_eq!(
        return_map_interruptible(&sc.model, &sc.controller, &pc.sim, &fp.x, &mut || true),
        Err(KneedMapError::Interrupted)
    );
    assert_eq!(
        jacobian_interruptible(&sc.model, &sc.controller, &pc.sim, &fp.x, 1e-6, &mut || false).unwrap(),
        fp.jacobian
    );
}

/// The one run driver hands out exactly what the in-memory result holds: every sample, transition
/// and step in order, and an end that is the result's.
#[test]
fn the_run_driver_feeds_observers_what_the_recorder_keeps() {
    let (sc, r, _) = fig12_run();
    let mut rec = KneedRecorder::default();
    let end = run_observed(&sc.model, &sc.sim, sc.controller, &sc.x0, &mut rec).unwrap();
    assert_eq!(end, r.run_end());
    assert!(!end.stopped);
    assert_eq!(end.heel_strikes as usize, r.steps.len());
    assert_eq!(&rec.into_result(end), r);
    // Rows of the columns round-trip.
    let s = r.series.get(17).unwrap();
    assert_eq!(
        (s.t, s.theta, s.phase),
        (r.series.t[17], r.series.theta[17], r.series.phase[17])
    );
    assert!(r.series.get(r.series.len()).is_none());
}

/// The kneed step summary is the compass's: its ZMP range brackets `-u1 / R_n` (Eq. 14) at every
/// recorded sample of the step (recording every grid point and both sides of each event, the
/// samples are the points the accumulator saw), and is reached by one of them.
#[test]
fn kneed_steps_carry_the_zmp_range_of_their_samples() {
    let (_, r, _) = fig12_run();
    let ts = &r.series;
    for s in &r.steps {
        let t_end = s.t_start + s.period;
        let zmps: Vec<f64> = (0..ts.len())
            .filter(|&i| ts.t[i] >= s.t_start && ts.t[i] <= t_end && ts.r_n[i] > 0.0)
            // The samples at the step's end include the next step's first point (after the
            // strike, a new stance foot); the step's own points are those counted for it.
            .filter(|&i| ts.step[i] == s.index)
            .map(|i| -ts.u[i][0] / ts.r_n[i])
            .collect();
        assert!(zmps.len() > 100, "step {}: {} samples", s.index, zmps.len());
        let (lo, hi) = zmps
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &z| {
                (a.min(z), b.max(z))
            });
        assert_eq!(s.zmp_range, [lo, hi], "step {}", s.index);
        assert!(lo < hi, "a torque that changes over the step moves the ZMP");
    }
}

/// One fixed-point method for both walkers: the kneed fixed point by the quasi-Newton iteration
/// agrees with full Newton (a fresh central Jacobian per step, what the kneed biped used before)
/// to the iteration's tolerance, from the same warm-up guess.
#[test]
fn the_quasi_newton_kneed_fixed_point_is_newtons() {
    let (sc, r, fp) = fig12_run();
    let pc = poincare_config(sc);
    let mut x = section_of(&r.steps[3].post_impact);
    for _ in 0..20 {
        let f = return_map(&sc.model, &sc.controller, &pc.sim, &x).unwrap().x_next;
        if (f - x).norm() < pc.tol {
            break;
        }
        let j = jacobian(&sc.model, &sc.controller, &pc.sim, &x, pc.fd_step).unwrap();
        x += (j - nalgebra::Matrix3::identity()).lu().solve(&(x - f)).unwrap();
    }
    assert!((x - fp.x).norm() < 1e-10, "Newton {x} vs quasi-Newton {}", fp.x);
}
