//! The walker closed around a simulated machine, faster than real time: the same `Walker` the
//! 1 ms loop runs, against an ecc-sim plant whose masses and lengths differ from the VIM's.
//!
//! This plant is a minimal stand-in written here (compass + a swing foot of inertia `I_F` on
//! the ankle axis); the virtual robot's plant is tested on its own in `virtual_robot.rs`.

mod support;

use ecc_core::state::CompassState;
use ecc_hw::motor::Fresh;
use ecc_hw::walker::{Walker, WalkerConfig};
use support::{mismatched, Machine};

/// Runs the loop; returns the walker, the machine, max |theta - theta_d|, max |tau| per motor,
/// the ZMP range (nominal model) and the largest swing-foot angle.
fn walk(mismatch: f64, seconds: f64, stall_every: usize) -> (Walker, Machine, f64, [f64; 3], [f64; 2], f64) {
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let mut walker = Walker::new(cfg).unwrap();
    let mut m = Machine::new(mismatched(mismatch), x0);
    let mut t = 0.0;
    let mut max_err: f64 = 0.0;
    let mut tau_prev = [0.0; 3];
    let mut max_psi: f64 = 0.0;
    let mut max_tau = [0.0f64; 3];
    let mut zmp = [f64::INFINITY, f64::NEG_INFINITY];
    for k in 1.. {
        if t >= seconds {
            break;
        }
        // A loaded machine: every `stall_every`-th period lasts 8 ms.
        let dt = if stall_every > 0 && k % stall_every == 0 {
            8e-3
        } else {
            1e-3
        };
        t += dt;
        // As over the bus: the replies read at a tick describe the machine when the previous
        // tick's commands arrived; the period (a stall, say) passes with those torques held.
        let sample = m.readings();
        if !m.run(&tau_prev, dt) {
            break;
        }
        let out = walker.tick(&sample, Fresh(0b111), dt, dt);
        if out.fault.is_some() {
            break;
        }
        let e = (out.sample.x.theta - out.sample.reference.theta).abs().max();
        max_err = max_err.max(e);
        let tau = out.torques.map(|t| t.get());
        for i in 0..3 {
            max_tau[i] = max_tau[i].max(tau[i].abs());
        }
        max_psi = max_psi.max(out.sample.swing_foot.abs());
        if let Some(z) = ecc_core::contact::contact(walker.model(), &out.sample.x, &out.sample.u).zmp {
            zmp = [zmp[0].min(z), zmp[1].max(z)];
        }
        tau_prev = tau;
    }
    (walker, m, max_err, max_tau, zmp, max_psi)
}

#[test]
fn walks_ten_steps_with_ten_percent_mismatch_and_stalls() {
    // Mismatch ±10 %, and a loaded machine: no stall, an 8 ms period every 100 or every 20 ticks.
    for (p, stall) in [0.0, 0.10, -0.10]
        .into_iter()
        .flat_map(|p| [0, 100, 20].map(|s| (p, s)))
    {
        let (w, m, err, max_tau, zmp, max_psi) = walk(p, 12.0, stall);
        eprintln!(
            "mismatch {p:+.2}, stall every {stall}: walker {} steps, plant {} steps, fault {:?}, outcome {:?}, max |theta - theta_d| {err:.4}",
            w.steps(),
            m.sim.steps(),
            w.fault(),
            m.sim.ended()
        );
        eprintln!(
            "  max |tau| {max_tau:.3?} N·m, ZMP {:.1} … {:.1} mm, max |psi_swing| {max_psi:.4} rad",
            zmp[0] * 1e3,
            zmp[1] * 1e3
        );
        assert!(w.fault().is_none(), "{:?}", w.fault());
        assert!(m.sim.ended().is_none(), "{:?}", m.sim.ended());
        assert!(m.sim.steps() >= 10 && w.steps() == m.sim.steps());
        // Model following holds the machine near its VIM, and the ZMP stays inside a foot of
        // heel 30 mm / toe 60 mm (the virtual robot's default).
        assert!(err < 0.05, "max tracking error {err}");
        assert!(zmp[0] > -0.03 && zmp[1] < 0.06, "ZMP {zmp:?}");
    }
}

/// DYNAMIXEL X-series encoders (4096 counts per turn, 1.5 mrad) and a bus that delivers the
/// torques 0–3 ticks late, at ±10 % mismatch, for 30 s each. The filtered difference of such
/// counts ripples by ~0.1 rad/s; the VIM's heel-strike reset takes the machine's angles only (§5),
/// so the ripple never enters the reference. (With the measured velocities in the reset, 5 of
/// these 12 runs fell within 30 s; at 16384 counts all walked.)
#[test]
fn walks_thirty_seconds_on_4096_count_encoders_with_bus_delay() {
    let lsb = core::f64::consts::TAU / 4096.0;
    for p in [-0.10, 0.0, 0.10] {
        for delay in 0..4 {
            let cfg = WalkerConfig::default();
            let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
            let mut walker = Walker::new(cfg).unwrap();
            let mut m = Machine::new(mismatched(p), x0);
            // Torques commanded at tick k act from tick k + 1 + delay.
            let mut queue = std::collections::VecDeque::from(vec![[0.0; 3]; delay + 1]);
            let mut t = 0.0;
            while t < 30.0 {
                t += 1e-3;
                let sample = m.readings_with_lsb(lsb);
                let held = queue.pop_front().unwrap();
                assert!(
                    m.run(&held, 1e-3),
                    "mismatch {p}, delay {delay}: {:?} at {t:.3} s",
                    m.sim.ended()
                );
                let out = walker.tick(&sample, Fresh(0b111), 1e-3, 1e-3);
                assert!(
                    out.fault.is_none(),
                    "mismatch {p}, delay {delay}: {:?} at {t:.3} s",
                    out.fault
                );
                queue.push_back(out.torques.map(|t| t.get()));
            }
            assert!(
                m.sim.steps() >= 35,
                "mismatch {p}, delay {delay}: {} steps",
                m.sim.steps()
            );
            assert!(walker.steps().abs_diff(m.sim.steps()) <= 1);
        }
    }
}

/// Where a stall of the loop thread falls in a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stall {
    /// The thread wakes late: the replies read then are the whole stall old.
    Wake,
    /// The thread is preempted between its read and its write: the commands leave late, the
    /// replies to them are fresh at the next wake-up although the period was the whole stall.
    Compute,
}

/// What a run with one stall did to the swing foot after it.
struct StallRun {
    /// Why the run ended early, if it did.
    end: Option<String>,
    /// Largest `|psi_swing|` and `|dpsi_swing|` of the plant's swing foot from the stall on.
    max_psi: f64,
    max_dpsi: f64,
    steps: u32,
}

/// The 1 ms loop's timeline over the stand-in plant, as `runner::run_with_link` lives it: wake on
/// the 1 ms grid, read the replies to the previous write, tick with the measured period and
/// `runner::reply_age`, write; the plant holds each write's torques until the next write, and
/// answers each write with its state then. One stall of `stall_ms` starts at the first tick at
/// or after `at` s. The motors drop a command older than `timeout` s (infinite: never).
fn walk_with_stall(
    mismatch: f64,
    stall: Stall,
    stall_ms: u64,
    at: f64,
    seconds: f64,
    timeout: f64,
) -> StallRun {
    const MS: u64 = 1_000_000;
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let mut walker = Walker::new(cfg).unwrap();
    let mut m = Machine::new(mismatched(mismatch), x0);
    m.command_timeout = timeout;
    let (mut wake_prev, mut written) = (0u64, 0u64);
    let mut deadline = MS;
    let mut reply = m.readings();
    let mut tau_held = [0.0; 3];
    let mut stalled = false;
    let mut run = StallRun {
        end: None,
        max_psi: 0.0,
        max_dpsi: 0.0,
        steps: 0,
    };
    while (deadline as f64) * 1e-9 < seconds {
        let mut wake = deadline;
        let mut compute = 0;
        if !stalled && wake as f64 * 1e-9 >= at {
            stalled = true;
            match stall {
                Stall::Wake => wake += stall_ms * MS,
                Stall::Compute => compute = stall_ms * MS,
            }
        }
        let dt = (wake - wake_prev) as f64 * 1e-9;
        let age = ecc_hw::runner::reply_age(wake, written, dt);
        // As the runner says it: the period, and this deadline's distance from the previous
        // tick's on the 1 ms grid (a late wake-up is late for its own deadline).
        walker.set_loop_timing(
            1e-3,
            ((wake - wake_prev) as f64 / MS as f64).round().max(1.0) * 1e-3,
        );
        let out = walker.tick(&reply, Fresh(0b111), dt, age);
        if let Some(f) = out.fault {
            run.end = Some(format!("{f} at {:.3} s", wake as f64 * 1e-9));
            break;
        }
        let write = wake + compute;
        if !m.run(&tau_held, (write - written) as f64 * 1e-9) {
            run.end = Some(format!("{:?}", m.sim.ended()));
            break;
        }
        reply = m.readings();
        tau_held = out.torques.map(|t| t.get());
        if stalled {
            run.max_psi = run.max_psi.max(m.psi_swing.abs());
            run.max_dpsi = run.max_dpsi.max(m.dpsi_swing.abs());
        }
        (wake_prev, written) = (wake, write);
        // The next deadline on the 1 ms grid after the write (missed ones are skipped).
        deadline = (write / MS + 1) * MS;
    }
    run.steps = walker.steps();
    run
}

/// The times of the first 8 heel strikes of a walk without stalls at mismatch `p`, on the 1 ms
/// grid (the loop without a fault throughout).
fn heel_strikes(p: f64) -> Vec<f64> {
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let mut walker = Walker::new(cfg).unwrap();
    let mut m = Machine::new(mismatched(p), x0);
    let (mut strikes, mut tau, mut t) = (Vec::new(), [0.0; 3], 0.0);
    while strikes.len() < 8 && t < 10.0 {
        t += 1e-3;
        let r = m.readings();
        assert!(m.run(&tau, 1e-3));
        let out = walker.tick(&r, Fresh(0b111), 1e-3, 1e-3);
        assert!(out.fault.is_none());
        if out.sample.heel_strike {
            strikes.push(t);
        }
        tau = out.torques.map(|t| t.get());
    }
    strikes
}

/// Item 7 of issue 13: after a stall of tens of ms mid-step, wherever it falls in the tick, the
/// swing-ankle hold keeps the swing foot. The 60 s soak once lost it after a 27 ms stall inside a
/// tick (foot at +49 rad/s, stopped by the encoder-jump check): the loop told the walker the
/// fresh replies were a whole period old, and the walker carried the foot's angle forward over
/// the stall. With the replies' real age (`runner::reply_age`) no stall here moves the foot more
/// than a walk without stalls does (max |psi| 0.026 rad, 1.3 rad/s); with the old rule the same
/// runs reached 0.69 rad and 44 rad/s, and 7 of 60 did not finish. The same holds whether the
/// motors keep the last command through the stall or drop it after their command timeout (20 or
/// 5 ms: the DYNAMIXEL Bus Watchdog's shortest, and an MIT firmware's `CAN_TIMEOUT`).
#[test]
fn a_stall_of_thirty_or_sixty_ms_mid_step_does_not_lose_the_swing_foot() {
    for p in [-0.10, 0.0, 0.10] {
        // The heel strikes of the walk without a stall; each stall starts mid-step.
        let strikes = heel_strikes(p);
        for w in [2usize, 4, 6] {
            let at = 0.5 * (strikes[w] + strikes[w + 1]);
            for stall in [Stall::Wake, Stall::Compute] {
                for ms in [30, 60] {
                    for timeout in [f64::INFINITY, 20e-3, 5e-3] {
                        let r = walk_with_stall(p, stall, ms, at, 8.0, timeout);
                        let what = format!("mismatch {p:+.2}, {stall:?} stall of {ms} ms at {at:.3} s, motor timeout {:.0} ms", timeout * 1e3);
                        eprintln!(
                            "{what}: {} steps, max |psi_swing| {:.4} rad, max |dpsi_swing| {:.2} rad/s",
                            r.steps, r.max_psi, r.max_dpsi
                        );
                        assert!(r.end.is_none(), "{what}: {}", r.end.unwrap());
                        assert!(
                            r.max_psi < 0.05 && r.max_dpsi < 3.0,
                            "{what}: the swing foot was lost"
                        );
                        assert!(r.steps >= 9, "{what}: {} steps", r.steps);
                    }
                }
            }
        }
    }
}

/// Issue 13, item 3: the watchdog counts the periods in which the loop asked a joint and got no
/// answer (`SafetyLimits::watchdog_ms`, on the loop's deadline grid). A loop that was itself
/// late 30 ms sends no requests meanwhile and does not make a joint silent; 26 on-time periods
/// without a reading stop the walk with the joint named as silent; and when the loop was late
/// too the stop says so, with the real time.
#[test]
fn the_watchdog_counts_unanswered_periods_and_names_a_late_loop() {
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let m = Machine::new(mismatched(0.0), x0);
    let r = m.readings();
    let fresh_ticks = |w: &mut Walker, n: usize| {
        for _ in 0..n {
            w.set_loop_timing(1e-3, 1e-3);
            assert!(w.tick(&r, Fresh(0b111), 1e-3, 1e-3).fault.is_none());
        }
    };
    // The hip unanswered across a 30 ms stall of the loop and 25 on-time periods: each tick is
    // one request, so the 26th unanswered one stops, after 56 ms of real time.
    let mut w = Walker::new(WalkerConfig::default()).unwrap();
    fresh_ticks(&mut w, 5);
    w.set_loop_timing(1e-3, 31e-3);
    assert!(
        w.tick(&r, Fresh(0b110), 31e-3, 1e-3).fault.is_none(),
        "one late period is one request"
    );
    for k in 0..24 {
        w.set_loop_timing(1e-3, 1e-3);
        let out = w.tick(&r, Fresh(0b110), 1e-3, 1e-3);
        assert!(out.fault.is_none(), "stopped after {} unanswered periods", k + 2);
    }
    w.set_loop_timing(1e-3, 1e-3);
    let f = w
        .tick(&r, Fresh(0b110), 1e-3, 1e-3)
        .fault
        .expect("the 26th unanswered period stops");
    let ecc_hw::walker::Fault::Watchdog {
        joint: 0,
        ticks: 26,
        silent_ms,
        longest_period_ms,
    } = f
    else {
        panic!("{f}")
    };
    assert!(
        (silent_ms - 56.0).abs() < 1e-9 && (longest_period_ms - 31.0).abs() < 1e-9,
        "{f}"
    );
    assert!(f.to_string().contains("the loop itself was late too"), "{f}");

    // On time throughout: 25 unanswered periods pass, the 26th stops, and blames the joint.
    let mut w = Walker::new(WalkerConfig::default()).unwrap();
    fresh_ticks(&mut w, 5);
    for _ in 0..25 {
        w.set_loop_timing(1e-3, 1e-3);
        assert!(w.tick(&r, Fresh(0b110), 1e-3, 1e-3).fault.is_none());
    }
    w.set_loop_timing(1e-3, 1e-3);
    let f = w.tick(&r, Fresh(0b110), 1e-3, 1e-3).fault.unwrap();
    assert!(
        matches!(
            f,
            ecc_hw::walker::Fault::Watchdog {
                joint: 0,
                ticks: 26,
                ..
            }
        ),
        "{f}"
    );
    assert!(
        f.to_string().contains("the loop was on time") && f.to_string().contains("26.0 ms"),
        "{f}"
    );

    // A stall of the loop alone — 30 ms, after which the replies are there — is no silence.
    let mut w = Walker::new(WalkerConfig::default()).unwrap();
    fresh_ticks(&mut w, 5);
    w.set_loop_timing(1e-3, 31e-3);
    assert!(w.tick(&r, Fresh(0b111), 31e-3, 1e-3).fault.is_none());
    fresh_ticks(&mut w, 5);
}

/// A measurement, not a check (run with `--ignored --nocapture`; BENCHMARKS.md has its table):
/// one stall of 30 or 60 ms, of either kind, starting at 25 evenly spaced times in the stall's
/// length before two heel strikes, so that the strike falls inside it; per motor command timeout
/// (none, 20, 10, 5, 3 ms) and mismatch, how many runs ended early (a safety stop or a fall
/// within 6 s) and how many lost the swing foot (|psi| > 0.1 rad or |dpsi| > 5 rad/s). Across a
/// heel strike the held torques act on legs that have swapped roles, which no controller-side
/// rule can undo; the motors' timeout shortens that, and the rest is the walker's recovery.
#[test]
#[ignore = "a measurement; prints its table"]
fn measure_a_stall_across_heel_strike() {
    for timeout in [f64::INFINITY, 20e-3, 10e-3, 5e-3, 3e-3] {
        for p in [-0.10, 0.0, 0.10] {
            let strikes = heel_strikes(p);
            let (mut lost, mut ended, mut n) = (0, 0, 0);
            let (mut worst_psi, mut worst_dpsi) = (0.0f64, 0.0f64);
            for w in [3usize, 5] {
                for ms in [30u64, 60] {
                    for stall in [Stall::Wake, Stall::Compute] {
                        for k in 0..25 {
                            let at = strikes[w] - (ms as f64) * 1e-3
                                + (k as f64 + 0.5) * (ms as f64) * 1e-3 / 25.0;
                            let r = walk_with_stall(p, stall, ms, at, 6.0, timeout);
                            n += 1;
                            if r.end.is_some() || r.steps < 7 {
                                ended += 1;
                            }
                            if r.max_psi > 0.1 || r.max_dpsi > 5.0 {
                                lost += 1;
                            }
                            worst_psi = worst_psi.max(r.max_psi);
                            worst_dpsi = worst_dpsi.max(r.max_dpsi);
                        }
                    }
                }
            }
            eprintln!("timeout {:.0} ms, p {p:+.2}: {n} runs, {ended} ended early, {lost} lost foot (psi>0.1 or dpsi>5), worst psi {worst_psi:.3} dpsi {worst_dpsi:.2}", timeout*1e3);
        }
    }
}

/// The encoder-jump check spans the widest interval two readings can describe: from the last
/// reading's stamp to the tick that read the new one. The main job once stopped on a host
/// whose serial path stalled: after a 13 ms period the swing ankle's reply was 0.185 rad on
/// from the last one (the foot turning at 15 rad/s), stamped 3 ms after it (its command had
/// left 13 ms before) but read 16 ms after it — motion, not a jump. The same step read 1 ms
/// after the last reading is a jump, and is still caught.
#[test]
fn a_reply_newer_than_its_stamp_is_motion_and_a_jump_is_still_caught() {
    use ecc_hw::walker::Fault;
    let cfg = WalkerConfig::default();
    let x0 = CompassState::new(cfg.theta0, cfg.dtheta0);
    let m = Machine::new(mismatched(0.0), x0);
    let mut r = m.readings();
    let tick = |w: &mut Walker, r: &[ecc_hw::motor::JointReading; 3], fresh: u32, dt: f64, age: f64| {
        w.set_loop_timing(1e-3, dt);
        w.tick(r, Fresh(fresh), dt, age).fault
    };
    let mut w = Walker::new(WalkerConfig::default()).unwrap();
    for _ in 0..5 {
        assert!(tick(&mut w, &r, 0b111, 1e-3, 1e-3).is_none());
    }
    // The swing ankle (B, with A standing) unanswered for 2 ms, then a 13 ms period whose
    // reply answers the command written 13 ms ago, and shows the foot 0.185 rad on.
    assert!(tick(&mut w, &r, 0b011, 2e-3, 1e-3).is_none());
    r[2].position += 0.185;
    let f = tick(&mut w, &r, 0b111, 13e-3, 13e-3);
    assert!(f.is_none(), "a reply read 16 ms after the last one: {f:?}");
    for _ in 0..3 {
        assert!(tick(&mut w, &r, 0b111, 1e-3, 1e-3).is_none());
    }
    // 0.185 rad between two replies 1 ms apart: faster than any joint turns (30 rad/s).
    r[2].position += 0.185;
    match tick(&mut w, &r, 0b111, 1e-3, 1e-3) {
        Some(Fault::EncoderJump { joint: 2, delta }) => assert!((delta - 0.185).abs() < 1e-9),
        other => panic!("expected the ankle_b jump, got {other:?}"),
    }
}
