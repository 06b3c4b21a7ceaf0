//! "Nice" axis ticks (1-2-5 steps, log decades) and their compact labels.

/// One tick of an axis.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Tick {
    /// Position in axis units (the value, or its log10 on a log axis).
    pub(crate) at: f64,
    /// Its label; empty for an unlabelled minor tick.
    pub(crate) label: String,
}

/// A tick step m × 10^e with m ∈ {1, 2, 5}, kept as integers so labels know their decimals.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Step {
    m: u8,
    e: i32,
}

impl Step {
    /// The 1-2-5 step nearest to `raw` (a positive normal number) on a log scale, so the tick
    /// count lands near the target from either side.
    fn nearest(raw: f64) -> Step {
        let mut e = raw.log10().floor() as i32;
        // log10 may land one off near exact powers of ten: settle e so that 10^e ≤ raw < 10^(e+1).
        if pow10(e) > raw {
            e -= 1;
        } else if pow10(e + 1) <= raw {
            e += 1;
        }
        let norm = raw / pow10(e);
        match norm {
            // The geometric means of neighbouring steps: √2, √10, √50.
            n if n < 1.414 => Step { m: 1, e },
            n if n < 3.162 => Step { m: 2, e },
            n if n < 7.071 => Step { m: 5, e },
            _ => Step { m: 1, e: e + 1 },
        }
    }

    /// The step value.
    pub(crate) fn value(self) -> f64 {
        f64::from(self.m) * pow10(self.e)
    }

    /// The next larger step of the 1-2-5 sequence.
    fn up(self) -> Step {
        match self.m {
            1 => Step { m: 2, e: self.e },
            2 => Step { m: 5, e: self.e },
            _ => Step { m: 1, e: self.e + 1 },
        }
    }

    /// The next smaller step of the 1-2-5 sequence.
    fn down(self) -> Step {
        match self.m {
            5 => Step { m: 2, e: self.e },
            2 => Step { m: 1, e: self.e },
            _ => Step { m: 5, e: self.e - 1 },
        }
    }
}

/// 10^e, exact for the powers f64 holds exactly (a division by 10^|e| rounds once, where a
/// product with the reciprocal would round twice: labels print what the tick really is).
fn pow10(e: i32) -> f64 {
    if e >= 0 {
        10f64.powi(e)
    } else {
        1.0 / 10f64.powi(-e)
    }
}

/// Ticks at multiples of a 1-2-5 step inside [lo, hi], between 3 and 10 of them, aiming at
/// `target`. `None` when the range is not a finite, non-empty interval whose step is a normal
/// number (a range of subnormals or one overflowing f64).
pub(crate) fn linear(lo: f64, hi: f64, target: usize) -> Option<(Vec<f64>, Step)> {
    let span = hi - lo;
    if !(lo.is_finite() && hi.is_finite() && span.is_finite() && span > 0.0) {
        return None;
    }
    let raw = span / target.clamp(1, 10) as f64;
    if !raw.is_normal() {
        return None;
    }
    let mut step = Step::nearest(raw);
    // Each 1-2-5 step is at most 2.5 times the last, so the count moves from below 3 to at most 8,
    // or from above 10 to at least 4: this settles in a few rounds; the bound is for NaN-proofing.
    for _ in 0..16 {
        let s = step.value();
        if !s.is_normal() {
            return None;
        }
        // The tolerance keeps a tick that lands on an end by rounding (0.1 + 0.2 vs 0.3).
        let (kmin, kmax) = ((lo / s - 1e-9).ceil(), (hi / s + 1e-9).floor());
        let n = kmax - kmin + 1.0;
        if !n.is_finite() {
            return None;
        }
        if n > 10.0 {
            step = step.up();
        } else if n < 3.0 {
            step = step.down();
        } else {
            return Some(((0..n as usize).map(|i| (kmin + i as f64) * s).collect(), step));
        }
    }
    None
}

/// Labelled ticks for a linear axis over [lo, hi] (see [`linear`]); none when it has none.
pub(crate) fn linear_ticks(lo: f64, hi: f64, target: usize) -> Vec<Tick> {
    linear(lo, hi, target)
        .map(|(ts, step)| {
            ts.into_iter()
                .map(|t| Tick {
                    at: t,
                    label: format_tick(t, step),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Ticks for a log axis whose axis units are log10 of the value, over [lo_e, hi_e].
///
/// Three or more decades in range: the decades (every 2nd, 5th, … decade when there are more than
/// ten), with unlabelled minor ticks at 2…9 × 10^k while each decade is shown. Fewer: the 1, 2, 5
/// multiples when at least three are in range, else linear ticks of the value.
pub(crate) fn log_ticks(lo_e: f64, hi_e: f64, target: usize) -> Vec<Tick> {
    if !(lo_e.is_finite() && hi_e.is_finite() && hi_e > lo_e) {
        return Vec::new();
    }
    let (first, last) = (lo_e.ceil(), hi_e.floor());
    let decades = last - first + 1.0;
    let inside = |at: f64| at >= lo_e - 1e-9 && at <= hi_e + 1e-9;
    if decades >= 3.0 {
        // Every decade while that makes at most ten; else the exponents' own nice ticks (every
        // 2nd, 5th, 10th … decade).
        let (exps, every) = match linear(lo_e, hi_e, target) {
            Some((ts, step)) if step.value() > 1.0 => (ts, step.value()),
            _ => ((0..decades as usize).map(|i| first + i as f64).collect(), 1.0),
        };
        let mut ticks: Vec<Tick> = exps
            .into_iter()
            .map(|e| Tick {
                at: e,
                label: format_pow(1, e.round() as i32),
            })
            .collect();
        if every == 1.0 && decades <= 12.0 {
            for e in (first as i32 - 1)..=(last as i32) {
                for m in 2..=9 {
                    let at = f64::from(e) + f64::from(m).log10();
                    if inside(at) {
                        ticks.push(Tick {
                            at,
                            label: String::new(),
                        });
                    }
                }
            }
        }
        return ticks;
    }
    let mut multiples = Vec::new();
    for e in (first as i32 - 2)..=(last as i32 + 1) {
        for m in [1u8, 2, 5] {
            let at = f64::from(e) + f64::from(m).log10();
            if inside(at) {
                multiples.push(Tick {
                    at,
                    label: format_pow(m, e),
                });
            }
        }
    }
    if multiples.len() >= 3 {
        return multiples;
    }
    // Less than a factor of ~5: plain ticks of the value, placed at their logs.
    let (lo, hi) = (pow10_f(lo_e), pow10_f(hi_e));
    linear(lo, hi, target)
        .map(|(ts, step)| {
            ts.into_iter()
                .filter(|&t| t > 0.0)
                .map(|t| Tick {
                    at: t.log10(),
                    label: format_tick(t, step),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// 10^x for a real exponent.
fn pow10_f(x: f64) -> f64 {
    10f64.powf(x)
}

/// `m × 10^e` written compactly: plain for 0.001 … 10000, else `1e-5`, `2e6`.
fn format_pow(m: u8, e: i32) -> String {
    if (-3..=4).contains(&e) {
        let decimals = (-e).max(0) as usize;
        format!("{:.*}", decimals, f64::from(m) * pow10(e))
    } else {
        format!("{m}e{e}")
    }
}

/// A tick value on a grid of `step`: fixed-point with the step's decimals for 0.001 ≤ |v| < 1e5
/// (`0.015`, `250`), else the mantissa digits that tell ticks apart (`1e-6`, `2.5e7`, `3.0e7`).
pub(crate) fn format_tick(v: f64, step: Step) -> String {
    let a = v.abs();
    if a < step.value() * 1e-6 {
        return "0".into();
    }
    if (1e-3..1e5).contains(&a) {
        let decimals = (-step.e).clamp(0, 12) as usize;
        return format!("{v:.decimals$}");
    }
    // Not trimmed: 2.5e5, 3.0e5, 3.5e5 read as one series where 3e5 would stand out.
    let digits = (a.log10().floor() as i32 - step.e).clamp(0, 12) as usize;
    format!("{v:.digits$e}")
}

/// `v` with `sig` significant digits, trailing zeros dropped (`0.01523`, `1.2e5`, `3`): for values
/// that are not on a tick grid, such as a colour bar's ends.
pub(crate) fn format_sig(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    let mag = a.log10().floor() as i32;
    if (1e-3..1e5).contains(&a) {
        let decimals = (sig as i32 - 1 - mag).clamp(0, 12) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            return s.trim_end_matches('0').trim_end_matches('.').to_string();
        }
        return s;
    }
    trim_mantissa(&format!("{v:.*e}", sig.saturating_sub(1)))
}

/// `1.50e-3` → `1.5e-3`, `2.00e6` → `2e6`.
fn trim_mantissa(s: &str) -> String {
    match s.split_once('e') {
        Some((m, e)) if m.contains('.') => format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.')),
        _ => s.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn is_125(step: Step) -> bool {
        matches!(step.m, 1 | 2 | 5)
    }

    #[test]
    fn labels_are_compact() {
        let (ts, step) = linear(0.0101, 0.0199, 5).unwrap();
        let labels: Vec<String> = ts.iter().map(|&t| format_tick(t, step)).collect();
        assert_eq!(labels, ["0.012", "0.014", "0.016", "0.018"]);
        let (ts, step) = linear(-10.0, 1010.0, 5).unwrap();
        let labels: Vec<String> = ts.iter().map(|&t| format_tick(t, step)).collect();
        assert_eq!(labels, ["0", "200", "400", "600", "800", "1000"]);
        assert_eq!(format_tick(0.001, Step { m: 1, e: -3 }), "0.001");
        assert_eq!(format_tick(1e-4, Step { m: 1, e: -4 }), "1e-4");
        assert_eq!(format_tick(2.5e7, Step { m: 5, e: 6 }), "2.5e7");
        assert_eq!(format_tick(3e7, Step { m: 5, e: 6 }), "3.0e7");
        assert_eq!(format_tick(-3e-17, Step { m: 1, e: -1 }), "0");
        assert_eq!(format_sig(0.0152345, 4), "0.01523");
        assert_eq!(format_sig(123456.0, 3), "1.23e5");
        assert_eq!(format_sig(3.0, 4), "3");
        assert_eq!(format_pow(1, -3), "0.001");
        assert_eq!(format_pow(1, 5), "1e5");
        assert_eq!(format_pow(5, 2), "500");
    }

    #[test]
    fn log_axes_get_decades_or_multiples() {
        let t = log_ticks(-3.2, 3.1, 8);
        let major: Vec<&str> = t
            .iter()
            .filter(|t| !t.label.is_empty())
            .map(|t| t.label.as_str())
            .collect();
        assert_eq!(major, ["0.001", "0.01", "0.1", "1", "10", "100", "1000"]);
        assert!(t.iter().any(|t| t.label.is_empty()), "minor ticks");
        let major: Vec<String> = log_ticks(-40.0, 40.0, 8)
            .into_iter()
            .filter(|t| !t.label.is_empty())
            .map(|t| t.label)
            .collect();
        assert!((3..=10).contains(&major.len()), "{major:?}");
        let t: Vec<String> = log_ticks(1.9, 3.1, 8).into_iter().map(|t| t.label).collect();
        assert_eq!(t, ["100", "200", "500", "1000"]);
        let t = log_ticks(2.0, 2.1, 6);
        assert!((3..=10).contains(&t.len()), "{t:?}");
        assert!(t.iter().all(|t| (2.0 - 1e-9..=2.1 + 1e-9).contains(&t.at)));
        assert!(log_ticks(f64::NAN, 1.0, 5).is_empty());
    }

    #[test]
    fn degenerate_ranges_give_none() {
        assert!(linear(1.0, 1.0, 5).is_none());
        assert!(linear(2.0, 1.0, 5).is_none());
        assert!(linear(f64::NAN, 1.0, 5).is_none());
        assert!(linear(-f64::MAX, f64::MAX, 5).is_none());
        assert!(linear(0.0, 1e-320, 5).is_none());
    }

    proptest! {
        /// Nice numbers cover the range: 3–10 ticks on a 1-2-5 step, all inside [lo, hi], with less
        /// than one step left over at either end.
        #[test]
        fn ticks_cover_the_range(
            lo in -1e9f64..1e9,
            span_exp in -6.0f64..9.0,
            target in 3usize..=10,
        ) {
            let hi = lo + 10f64.powf(span_exp);
            prop_assume!(hi > lo && (hi - lo) > lo.abs() * 1e-9);
            let (ts, step) = linear(lo, hi, target).unwrap();
            let s = step.value();
            prop_assert!(is_125(step));
            prop_assert!((3..=10).contains(&ts.len()), "{} ticks", ts.len());
            let tol = s * 1e-6 + lo.abs() * 1e-15;
            prop_assert!(ts[0] >= lo - tol && *ts.last().unwrap() <= hi + tol);
            prop_assert!(ts[0] - lo < s + tol && hi - ts.last().unwrap() < s + tol);
            for w in ts.windows(2) {
                prop_assert!(((w[1] - w[0]) - s).abs() <= tol);
            }
        }

        #[test]
        fn log_ticks_are_few_and_inside(lo in -30.0f64..30.0, span in 0.01f64..60.0, target in 3usize..=8) {
            let ticks = log_ticks(lo, lo + span, target);
            let major = ticks.iter().filter(|t| !t.label.is_empty()).count();
            prop_assert!((3..=10).contains(&major), "{major} labelled ticks over {lo}..{}", lo + span);
            prop_assert!(ticks.iter().all(|t| t.at >= lo - 1e-6 && t.at <= lo + span + 1e-6));
        }
    }
}
