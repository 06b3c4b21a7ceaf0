//! The walker on the virtual robot's plant, in process: the honest stance foot (it rolls or tips
//! when the ZMP leaves the sole) and the walker's sole bound, over the mismatch matrix.
//!
//! The loop is the hardware loop's without the bus: encoders quantized as the motors report them,
//! the torques of one tick held over the next period, the replies one period old. The pty tests
//! (tests/controller.rs) run the same on the real protocols.

use ecc_hw::motor::{Fresh, JointReading};
use ecc_hw::robot::JOINTS;
use ecc_hw::virtual_robot::config::VirtualRobotConfig;
use ecc_hw::virtual_robot::plant::{FootContact, Plant};
use ecc_hw::walker::{Walker, WalkerConfig};
use ecc_sim::Outcome;

/// What one walk did.
#[derive(Debug, Clone)]
struct Walk {
    /// Loop time reached, s.
    t: f64,
    steps: u32,
    outcome: Option<Outcome>,
    fault: Option<String>,
    /// Smallest distance of the plant's ZMP from the sole's edges after the first heel strike, m
    /// (negative: outside).
    margin: f64,
    /// |stance-ankle torque| at the 99th percentile of the walking ticks, N·m.
    u_st_p99: f64,
    /// Fraction of walking ticks whose stance-ankle torque is within 0.05 N·m of the VIM's own
    /// principal torque u⁺/u⁻.
    principal: f64,
    /// Ticks the sole bound clamped.
    sole_limited: u32,
    /// The plant's stance foot: departures from flat, time rolled (s), slaps.
    departures: u32,
    roll_time: f64,
    slaps: u32,
}

fn robot(mismatch: f64, seed: Option<u64>) -> VirtualRobotConfig {
    let mut vr = VirtualRobotConfig {
        mismatch,
        mismatch_seed: seed,
        ..VirtualRobotConfig::default()
    };
    // The measurement may compare the contact models; the tests run the default.
    if let Ok(c) = std::env::var("FEET_CONTACT") {
        vr.feet.contact = match c.as_str() {
            "count" => FootContact::Count,
            "tip" => FootContact::Tip,
            _ => FootContact::Rolling,
        };
    }
    vr
}

/// The walker against the plant of `vr` for `seconds`, encoders of `counts` per turn.
fn walk(vr: &VirtualRobotConfig, wcfg: WalkerConfig, seconds: f64, counts: f64) -> Walk {
    let mut plant = Plant::new(&vr.plant_config()).unwrap();
    let mut walker = Walker::new(wcfg).unwrap();
    plant.release();
    let lsb = core::f64::consts::TAU / counts;
    let dt = 1e-3;
    let (heel, toe) = (plant.feet().heel, plant.feet().toe);
    let mut margin = f64::INFINITY;
    let mut tau_prev = [0.0; JOINTS];
    let mut u_st = Vec::new();
    let mut principal = 0usize;
    let mut limited = 0;
    let mut fault = None;
    let mut t = 0.0;
    while t < seconds - 1e-9 {
        let q = plant.joints();
        let mut readings = [JointReading::default(); JOINTS];
        for i in 0..JOINTS {
            readings[i].position = (q[i] / lsb).round() * lsb;
        }
        // The torques of the previous tick act over this period.
        plant.set_torques(tau_prev);
        let target = plant.t() + dt;
        while plant.outcome().is_none() && plant.t() < target - 1e-9 * plant.h() {
            plant.substep();
            if plant.steps() > 0 {
                if let Some(z) = plant.zmp() {
                    margin = margin.min(toe - z).min(z + heel);
                } else {
                    margin = margin.min(-1.0);
                }
            }
        }
        t += dt;
        if plant.outcome().is_some() {
            break;
        }
        let out = walker.tick(&readings, Fresh(0b111), dt, dt);
        if let Some(f) = out.fault {
            fault = Some(f.to_string());
            break;
        }
        let s = &out.sample;
        if s.steps > 0 {
            u_st.push(s.u[0].abs());
            if (s.u[0] - s.u_vim[0]).abs() < 0.05 {
                principal += 1;
            }
            if s.status & ecc_core::control::Status::SOLE_LIMITED.bits() != 0 {
                limited += 1;
            }
        }
        tau_prev = out.torques.map(|t| t.get());
    }
    u_st.sort_by(f64::total_cmp);
    let p99 = u_st
        .get((u_st.len() as f64 * 0.99) as usize)
        .copied()
        .unwrap_or(f64::NAN);
    Walk {
        t,
        steps: plant.steps(),
        outcome: plant.outcome(),
        fault,
        margin,
        u_st_p99: p99,
        principal: principal as f64 / u_st.len().max(1) as f64,
        sole_limited: limited,
        departures: plant.stats().departures,
        roll_time: plant.stats().roll_time,
        slaps: plant.stats().slaps,
    }
}

/// The plants of the matrix: the fixed pattern at ±10 % and ten seeded random 10 % mismatches.
fn matrix() -> Vec<(String, VirtualRobotConfig)> {
    let mut v = vec![
        ("fixed +10 %".to_string(), robot(0.1, None)),
        ("fixed -10 %".to_string(), robot(-0.1, None)),
    ];
    for s in 1..=10 {
        v.push((format!("seed {s}"), robot(0.1, Some(s))));
    }
    v
}

/// Issue 14: on the honest plant (the stance foot rolls when the ZMP leaves its sole), every plant
/// of the matrix walks 12 s on the defaults with the plant's own ZMP at least 5 mm inside the
/// sole after the first step, on both encoder resolutions (MIT 16384, DYNAMIXEL 4096 counts).
#[test]
fn every_plant_of_the_matrix_walks_with_the_foot_flat() {
    for counts in [16384.0, 4096.0] {
        for (name, vr) in matrix() {
            let w = walk(&vr, WalkerConfig::default(), 12.0, counts);
            assert!(
                w.t >= 12.0 - 1e-6 && w.outcome.is_none() && w.fault.is_none(),
                "{name}, {counts} counts: {w:?}"
            );
            assert!(w.steps >= 14, "{name}, {counts} counts: {w:?}");
            assert!(
                w.margin >= 0.005,
                "{name}, {counts} counts: margin {} mm",
                w.margin * 1e3
            );
            assert_eq!(
                (w.departures, w.roll_time),
                (0, 0.0),
                "{name}, {counts} counts: the foot left flat"
            );
        }
    }
}

/// The same walk without the sole bound (a sole as long as the leg) and with the gains of
/// before (K_P1 100, K_D1 10): the ankle commands what the sole cannot carry. The rolling foot
/// (the default) rolls and slaps back hundreds of times, the tipping one ends the walk within a
/// few steps, and only the old `count` plant, which holds the foot flat whatever the torque,
/// sees none of it.
#[test]
fn without_the_sole_bound_the_foot_rolls_or_tips() {
    let mut cfg = WalkerConfig::default();
    cfg.follow_theta1.kp = 100.0;
    cfg.follow_theta1.kd = 10.0;
    cfg.sole.heel = 0.8;
    cfg.sole.toe = 0.8;
    let with = |contact| {
        let mut vr = robot(0.1, None);
        vr.feet.contact = contact;
        walk(&vr, cfg.clone(), 12.0, 4096.0)
    };
    let w = with(FootContact::Rolling);
    assert!(w.departures > 10 && w.slaps > 10 && w.roll_time > 0.05, "{w:?}");
    let w = with(FootContact::Tip);
    assert!(
        matches!(
            w.outcome,
            Some(Outcome::Fell {
                reason: ecc_sim::FallReason::FootTipped,
                ..
            })
        ),
        "{w:?}"
    );
    assert!(w.t < 6.0, "{w:?}");
    let w = with(FootContact::Count);
    assert!(w.t >= 12.0 - 1e-6 && w.outcome.is_none(), "{w:?}");
    assert!(
        w.margin < 0.0,
        "the count plant should see the ZMP leave the sole: {w:?}"
    );
    assert_eq!(w.departures, 0);
}

/// Prints the matrix for a few walker settings (a measurement, not a check).
#[test]
#[ignore = "measurement: run with --ignored --nocapture"]
fn measure_feet_matrix() {
    let secs: f64 = std::env::var("FEET_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0);
    let gains: Vec<(f64, f64)> = std::env::var("FEET_GAINS")
        .ok()
        .map(|s| {
            s.split(',')
                .map(|g| {
                    let (p, d) = g.split_once('/').unwrap();
                    (p.parse().unwrap(), d.parse().unwrap())
                })
                .collect()
        })
        .unwrap_or_else(|| vec![(100.0, 10.0)]);
    for counts in [16384.0, 4096.0] {
        for &(kp, kd) in &gains {
            let mut cfg = WalkerConfig::default();
            cfg.follow_theta1.kp = kp;
            cfg.follow_theta1.kd = kd;
            let mut ok = 0;
            let mut worst = f64::INFINITY;
            let mut p99: f64 = 0.0;
            let mut pr = 1.0f64;
            let mut pr_sum = 0.0;
            let mut lim = 0u64;
            for (name, vr) in matrix() {
                let w = walk(&vr, cfg.clone(), secs, counts);
                let reached = w.t >= secs - 1e-6 && w.outcome.is_none() && w.fault.is_none();
                ok += usize::from(reached);
                worst = worst.min(w.margin);
                p99 = p99.max(w.u_st_p99);
                pr = pr.min(w.principal);
                pr_sum += w.principal / 12.0;
                lim += u64::from(w.sole_limited);
                println!(
                    "counts {counts} K_P1 {kp} K_D1 {kd} {name:<12} t {:6.2} steps {:3} margin {:+6.1} mm \
                     |u_st| p99 {:.3} principal {:.2} limited {} departed {} rolled {:.3} s slaps {} {:?} {:?}",
                    w.t,
                    w.steps,
                    w.margin * 1e3,
                    w.u_st_p99,
                    w.principal,
                    w.sole_limited,
                    w.departures,
                    w.roll_time,
                    w.slaps,
                    w.outcome,
                    w.fault
                );
            }
            println!(
                "== counts {counts} K_P1 {kp} K_D1 {kd}: {ok}/12 reached, worst margin {:+.1} mm, max p99 {p99:.3}, \
                 principal min {pr:.2} mean {pr_sum:.2}, {lim} ticks at the bound",
                worst * 1e3
            );
        }
    }
}
