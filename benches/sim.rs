//! Simulator benches: one RK4 step, one walking step, 100 walking steps of fig7, a fixed point
//! with its Jacobian. Numbers go in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use ecc_core::control::Controller;
use ecc_core::model::compass::CompassTrig;
use ecc_sim::hybrid::{HybridLanes, LANES};
use ecc_sim::poincare::{fixed_point, jacobian, section_of, PoincareConfig};
use ecc_sim::rk4::rk4_step;
use ecc_sim::run::simulate_with_progress;
use ecc_sim::scenario::Scenario;
use ecc_sim::{simulate, Advance, Hybrid, SimConfig};
use nalgebra::{Vector2, Vector4};
use std::hint::black_box;

/// A batch of the batch path holding `sims`.
fn into_lanes<C: Controller>(sims: Vec<Hybrid<C>>) -> HybridLanes<C> {
    let mut lanes = HybridLanes::default();
    for s in sims {
        lanes.push(s);
    }
    lanes
}

/// The batch path beside the same walkers advanced one by one, as the group `name`: the walkers
/// `sims` makes (afresh whenever one of them has ended), throughput per walker advance.
fn four_walkers<C: Controller + Clone>(c: &mut Criterion, name: &str, sims: &dyn Fn() -> Vec<Hybrid<C>>) {
    let mut g = c.benchmark_group(name);
    g.throughput(criterion::Throughput::Elements(LANES as u64));
    g.bench_function("one_by_one", |b| {
        let mut one = sims();
        b.iter(|| {
            for s in &mut one {
                black_box(s.advance());
            }
            if one.iter().any(|s| s.ended().is_some()) {
                one = sims();
            }
        })
    });
    g.bench_function("lanes", |b| {
        let mut lanes = into_lanes(sims());
        let mut out = [Advance::Grid; LANES];
        b.iter(|| {
            lanes.advance_all(&mut out);
            black_box(&out);
            if (0..LANES).any(|k| lanes.ended(k).is_some()) {
                lanes = into_lanes(sims());
            }
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let s = Scenario::named("fig7").unwrap();
    let (model, ctrl) = (s.model, s.controller);

    c.bench_function("rk4_step_fig7", |b| {
        let x = s.x0.to_vector();
        let mut f = |t: f64, x: &Vector4<f64>| {
            let st = ecc_core::state::CompassState::from_vector(x);
            let u = ctrl.compute(&model, t, &st).u;
            let dd = model.forward_dynamics(&st, &u);
            Vector4::new(x[2], x[3], dd[0], dd[1])
        };
        b.iter(|| rk4_step(&mut f, 0.0, black_box(&x), 1e-3))
    });

    // The same step with the fused evaluation (one trig per stage shared by M, C and g).
    c.bench_function("rk4_step_fig7_fused", |b| {
        let x = s.x0.to_vector();
        let mut f = |t: f64, x: &Vector4<f64>| {
            let st = ecc_core::state::CompassState::from_vector(x);
            let u = ctrl.compute(&model, t, &st).u;
            let dd = model.dynamics(&st, &u).ddtheta;
            Vector4::new(x[2], x[3], dd[0], dd[1])
        };
        b.iter(|| rk4_step(&mut f, 0.0, black_box(&x), 1e-3))
    });

    c.bench_function("hybrid_advance_fig7", |b| {
        let cfg = SimConfig {
            duration: 1e5,
            record_every: 0,
            ..s.sim
        };
        let mut sim = Hybrid::new(model, cfg, ctrl, 0.0, s.x0).unwrap();
        b.iter(|| {
            if let Advance::Ended(_) = sim.advance() {
                sim = Hybrid::new(model, cfg, ctrl, 0.0, s.x0).unwrap();
            }
        })
    });

    // The batch path: four fig7 walkers (perturbed starts) advanced together, beside the same four
    // advanced one by one; throughput per walker advance.
    let lanes_cfg = SimConfig {
        duration: 1e5,
        record_every: 0,
        ..s.sim
    };
    let lane_sims = || -> Vec<_> {
        (0..LANES)
            .map(|i| {
                let mut x = s.x0;
                x.dtheta[0] *= 1.0 + 0.002 * i as f64;
                Hybrid::new(model, lanes_cfg, ctrl, 0.0, x).unwrap()
            })
            .collect()
    };
    four_walkers(c, "hybrid_advance_fig7_4_walkers", &lane_sims);
    // The same for the passive walker of the analyses (goswami), one slope per walker.
    let gos = Scenario::load(concat!(env!("CARGO_MANIFEST_DIR"), "/scenarios/goswami.toml")).unwrap();
    let gos_sims = || -> Vec<_> {
        (0..LANES)
            .map(|i| {
                let sc = gos.with_param("phi", 0.05 + 0.002 * i as f64).unwrap();
                let cfg = SimConfig {
                    duration: 1e5,
                    record_every: 0,
                    ..sc.sim
                };
                Hybrid::new(sc.model, cfg, sc.controller, 0.0, sc.x0).unwrap()
            })
            .collect()
    };
    four_walkers(c, "hybrid_advance_goswami_4_walkers", &gos_sims);

    // Start on the limit cycle so every step is a typical one.
    let warm = simulate(
        &model,
        &SimConfig {
            duration: 15.0,
            record_every: 0,
            ..s.sim
        },
        ctrl,
        &s.x0,
    )
    .unwrap();
    let x_star = warm.steps.last().unwrap().post_impact;

    c.bench_function("walking_step_fig7", |b| {
        let cfg = SimConfig {
            duration: 5.0,
            max_steps: Some(1),
            record_every: 0,
            ..s.sim
        };
        b.iter(|| simulate(&model, &cfg, ctrl, black_box(&x_star)).unwrap())
    });

    let mut g = c.benchmark_group("fig7_100_steps");
    g.sample_size(20);
    g.bench_function("no_recording", |b| {
        let cfg = SimConfig {
            duration: 1e3,
            max_steps: Some(100),
            record_every: 0,
            ..s.sim
        };
        b.iter(|| {
            let r = simulate(&model, &cfg, ctrl, black_box(&x_star)).unwrap();
            assert_eq!(r.steps.len(), 100);
            r
        })
    });
    // The progress callback (an indirect call every 4096 grid steps) must not show.
    g.bench_function("no_recording_with_progress", |b| {
        let cfg = SimConfig {
            duration: 1e3,
            max_steps: Some(100),
            record_every: 0,
            ..s.sim
        };
        let mut reports = 0u64;
        b.iter(|| {
            simulate_with_progress(&model, &cfg, ctrl, black_box(&x_star), &mut |p| {
                reports += black_box(p.rk4_steps) & 1
            })
            .unwrap()
        })
    });
    // Not a simulator: the arithmetic no RK4 simulation of fig7 at h = 1 ms can skip (see
    // `bare_rk4`). Its time is the floor under `no_recording` on this machine (BENCHMARKS.md).
    let ecc_ratio = match ctrl {
        ecc_core::control::AnyController::EccRatio(c) => c,
        _ => unreachable!("fig7 is EccRatio"),
    };
    g.bench_function("arithmetic_floor", |b| {
        b.iter(|| {
            bare_rk4(
                &model,
                black_box(&x_star),
                |t, x| ecc_ratio.compute(&model, t, x).u,
                100,
            )
        })
    });
    // The same loop with no controller at all (fig3's passive walker on its slope, ~100 steps):
    // what Eq. 1 alone costs in four sequential stages.
    let fig3 = Scenario::named("fig3").unwrap();
    g.bench_function("arithmetic_floor_passive", |b| {
        b.iter(|| bare_rk4(&fig3.model, black_box(&fig3.x0), |_, _| Vector2::zeros(), 100))
    });
    g.bench_function("recording_every_sample", |b| {
        let cfg = SimConfig {
            duration: 1e3,
            max_steps: Some(100),
            record_every: 1,
            ..s.sim
        };
        b.iter(|| simulate(&model, &cfg, ctrl, black_box(&x_star)).unwrap())
    });
    g.finish();

    let pc = PoincareConfig::default();
    let xs = section_of(&x_star);
    c.bench_function("jacobian_fig7", |b| {
        b.iter(|| jacobian(&model, &ctrl, &pc.sim, black_box(&xs), pc.fd_step).unwrap())
    });
    c.bench_function("fixed_point_with_jacobian_fig7", |b| {
        b.iter(|| fixed_point(&model, &ctrl, &pc, black_box(&xs)).unwrap())
    });
}

/// Classical RK4 at h = 1 ms from `x0` until `strikes` heel strikes, and nothing else: every
/// stage takes its trig from an anchor as `Hybrid` does, calls `u` and Eq. 1 (one divide); the
/// heel strike is applied at the first step end past the guard (no isolation, no guards, no work
/// integrals, ground reaction or records). Returns the final state.
fn bare_rk4(
    model: &ecc_core::model::compass::CompassModel,
    x0: &ecc_core::state::CompassState,
    u: impl Fn(f64, &ecc_core::state::CompassState) -> Vector2<f64>,
    strikes: u32,
) -> Vector4<f64> {
    let h = 1e-3;
    let mut x = x0.to_vector();
    let mut anchor = (x0.theta, CompassTrig::new(&x0.theta));
    let (mut t, mut steps) = (0.0, 0);
    let f = |t: f64, x: &Vector4<f64>, a: &(Vector2<f64>, CompassTrig)| {
        let st = ecc_core::state::CompassState::from_vector(x);
        let trig = a.1.near(&a.0, &st.theta);
        let dd = model.forward_dynamics_with(&trig, &st, &u(t, &st));
        Vector4::new(x[2], x[3], dd[0], dd[1])
    };
    while steps < strikes {
        let k1 = f(t, &x, &anchor);
        let k2 = f(t + 0.5 * h, &(x + k1 * (0.5 * h)), &anchor);
        let k3 = f(t + 0.5 * h, &(x + k2 * (0.5 * h)), &anchor);
        let k4 = f(t + h, &(x + k3 * h), &anchor);
        x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
        t += h;
        let theta = Vector2::new(x[0], x[1]);
        if (theta - anchor.0).abs().max() > 0.5 * ecc_core::math::NEAR_MAX {
            anchor = (theta, CompassTrig::new(&theta));
        }
        if x[0] - x[1] > 0.0 && model.heel_strike_guard(&theta) >= 0.0 {
            let post =
                ecc_core::impact::heel_strike(model, &ecc_core::state::CompassState::from_vector(&x)).post;
            x = post.to_vector();
            anchor = (post.theta, CompassTrig::new(&post.theta));
            steps += 1;
        }
    }
    x
}

criterion_group!(sim, benches);
criterion_main!(sim);
