//! The summary printed at the end of a run.

use super::Outcome;

/// The summary, as printed at the end of a run.
pub fn summary(out: &Outcome) -> String {
    let r = &out.report;
    let mut s = String::new();
    let mut line = |k: &str, v: String| s.push_str(&format!("{k:<14}{v}\n"));
    line("stopped", r.stop_message());
    line(
        "walked",
        format!(
            "{} steps, {:.3} m in {:.2} s ({:.3} m/s)",
            r.steps,
            r.distance,
            r.elapsed,
            r.speed()
        ),
    );
    let g = &r.ranges;
    if g.energy[0].is_finite() {
        line(
            "energy",
            format!(
                "{:.4} … {:.4} J (nominal model, measured state)",
                g.energy[0], g.energy[1]
            ),
        );
    }
    if g.zmp[0].is_finite() {
        line(
            "ZMP",
            format!(
                "{:+.1} … {:+.1} mm from the stance ankle{}; {} ticks at the sole bound",
                g.zmp[0] * 1e3,
                g.zmp[1] * 1e3,
                if g.zmp_margin.is_finite() {
                    format!(
                        ", at least {:.1} mm inside the sole after the first step",
                        g.zmp_margin * 1e3
                    )
                } else {
                    String::new()
                },
                g.sole_limited
            ),
        );
    }
    line(
        "max torque",
        format!(
            "hip {:.3}, ankle A {:.3}, ankle B {:.3} N·m{}",
            g.max_torque[0],
            g.max_torque[1],
            g.max_torque[2],
            if g.stance_torque_p99.is_finite() {
                format!("; stance ankle |u| p99 {:.3} N·m", g.stance_torque_p99)
            } else {
                String::new()
            }
        ),
    );
    line("period", r.period.to_string());
    line("wake-up", format!("{} (actual wake-up − deadline)", r.wake));
    line("compute", r.compute.to_string());
    line(
        "loop",
        format!(
            "{} ticks, {} overruns ({} deadlines skipped), {} ticks with a stale joint, {} bus errors, {} clamped",
            r.ticks, r.overruns, r.skipped, r.stale_ticks, r.bus_errors, r.clamped_ticks
        ),
    );
    if let Some(s) = r.switches {
        line(
            "switches",
            format!(
                "{} voluntary (a tick's sleep is one), {} involuntary (preempted)",
                s.voluntary, s.involuntary
            ),
        );
    }
    let rt = &r.rt;
    line(
        "realtime",
        if rt.requested {
            format!(
                "SCHED_FIFO {}, mlockall {}, cpu {}, idle latency {}",
                rt.fifo_priority.map_or("refused".into(), |p| p.to_string()),
                if rt.mlocked { "yes" } else { "refused" },
                rt.cpu.map_or("any".into(), |c| c.to_string()),
                rt.cpu_dma_latency_us
                    .map_or("not held".into(), |us| format!("held at {us} µs")),
            )
        } else {
            "off (--no-rt): SCHED_OTHER, memory not locked".into()
        },
    );
    for w in &rt.warnings {
        line("", w.clone());
    }
    if let Some(w) = &out.robot_rt_warning {
        line("robot rt", w.clone());
    }
    if let Some(e) = &r.disable_error {
        line(
            "WARNING",
            format!("disabling the motors failed: {e} — check the robot"),
        );
    }
    match &out.log {
        Some(Ok(l)) => line(
            "log",
            format!(
                "{} ({} ticks, {} dropped)",
                l.path.display(),
                l.samples,
                l.dropped
            ),
        ),
        Some(Err(e)) => line("log", format!("FAILED: {e}")),
        None => line("log", "off".into()),
    }
    if let Some(t) = &out.truth {
        line("robot truth", t.to_string());
    }
    s
}
