#!/usr/bin/env python3
"""Draw the paper's Fig. 8 (the experiment of §5) from an ``ecc-controller`` MCAP log.

Fig. 8 of Asano et al. (2007) shows the machine walking by ECC through model following of a
virtual internal model (VIM, Eqs. 29-30): (a) the angular positions and (b) the angular velocities
of the machine, the velocities differentiated through the filter 70/(s + 70). This script draws
the same from the log ``ecc-controller --log LOG`` writes, and what §4 is about besides:

* ``fig8.png``  (a) theta1 (stance), theta2 (swing) of the machine (``/joint_state``, the
  encoder angles) with the VIM's theta_d dashed (``/reference``); (b) the filtered angular
  velocities with dtheta_d dashed. Heel strikes (``/hw_events``, else the step counter) are thin
  vertical lines.
* ``fig8_zmp.png``  (a) the ZMP from the stance ankle (``/contact``: Eq. 14 on the nominal model
  with the measured state and the commanded torques) against the sole's extent [-heel, toe], the
  samples outside it (or with R_n <= 0) marked and counted, runs of them counted as excursions;
  (b) the ankle motors' torques (``/motors``; which ankle stands is its ``stance`` label) with the
  principal ankle torques u+ and u- of the log's metadata and the ankles' torque limit when the
  metadata has it; (c) the hip torque as the compass model's u2.

The sole and the torque limits are read from the log's metadata when it has them (keys ``heel``
and ``toe`` in m — ``ecc-controller`` writes the virtual robot's feet as ``feet.heel``,
``feet.toe`` and the walker's sole as ``sole.heel``, ``sole.toe``; the robot's feet win —
``torque_max`` as ``[hip, ankle_a, ankle_b]`` in N m, in any metadata record).
Without them the sole is the virtual robot's default (30 mm behind, 60 mm ahead of the ankle; the
figure says so) unless ``--sole HEEL,TOE`` gives it, and no torque limit is drawn.

Usage::

    python examples/plot_fig8.py ecc-controller.mcap [--out figures/] [--window T0,T1] [--sole 0.03,0.06]

The log is read with the official ``mcap`` reader (``pip install mcap``), chunk CRCs checked.
A file that is not MCAP, is cut short, fails a CRC or lacks a topic of ``ecc-controller``'s log
is refused with one ``error:`` line naming what is wrong, exit status 2, before anything is drawn.
The PNGs follow the project's output rule (``_figures_io.py``): written atomically, a device or
FIFO written through, a directory where a PNG should go refused before the log is read.
Peak memory is about 100 MB and 2 kB per 1 ms tick read (215 MB for a 60 s log, measured);
``--window`` reads only its own span. Ctrl-C ends it with status 130 and one line.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from pathlib import Path

try:
    import numpy as np
    from _figures_io import check_out, make_out, pyplot, refuse, save  # examples/, next to this script
except KeyboardInterrupt:  # Ctrl-C while the libraries load: nothing done yet, no traceback
    sys.exit(130)

MCAP_MAGIC = b"\x89MCAP0\r\n"

# The virtual robot's sole when the log does not carry one (ecc_hw::virtual_robot::FeetConfig's
# default): ankle to heel and ankle to toe, m.
DEFAULT_HEEL, DEFAULT_TOE = 0.03, 0.06

# Motor indices of ecc_hw::robot: the hip, then the ankles of legs A and B.
HIP, ANKLE_A, ANKLE_B = 0, 1, 2

# Per-tick topics and the columns taken from each: (JSON key, width); width 1 is a scalar.
TICK_TOPICS: dict[str, tuple[tuple[str, int], ...]] = {
    "/joint_state": (("t", 1), ("theta", 2), ("dtheta", 2), ("step", 1)),
    "/reference": (("theta_d", 2), ("dtheta_d", 2)),
    "/motors": (("tau", 3), ("stance", 1), ("clamped", 1)),
    "/contact": (("zmp", 1), ("r_n", 1)),
    "/torque": (("status", 1),),
}
OTHER_TOPICS = ("/hw_events", "/loop_report")
# The per-tick series read_log returns (what --window cuts).
TICK_KEYS = ("t", "theta", "dtheta", "step", "theta_d", "dtheta_d", "tau", "stance", "clamped", "zmp", "r_n", "status")


class Columns:
    """A growing float array of fixed-width rows (doubling storage: bounded by the log's size,
    8 bytes a number, not a Python object per value)."""

    def __init__(self, width: int) -> None:
        self.data = np.empty((1024, width))
        self.log_time = np.empty(1024, dtype=np.int64)
        self.n = 0

    def append(self, log_time: int, row: list[float]) -> None:
        if self.n == len(self.log_time):
            self.data = np.concatenate([self.data, np.empty_like(self.data)])
            self.log_time = np.concatenate([self.log_time, np.empty_like(self.log_time)])
        self.data[self.n] = row
        self.log_time[self.n] = log_time
        self.n += 1

    def sorted(self) -> tuple[np.ndarray, np.ndarray]:
        """(log_time, rows) in log-time order."""
        lt, d = self.log_time[: self.n], self.data[: self.n]
        order = np.argsort(lt, kind="stable")
        return lt[order], d[order]


def number(v: object) -> float:
    """A JSON value as a float: null (the ZMP when R_n <= 0) is NaN, a bool 0/1, a leg A/B 0/1."""
    if v is None:
        return math.nan
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        try:
            return float(v)
        except OverflowError:
            raise ValueError(f"{v} is beyond the float range") from None
    if v in ("A", "B"):
        return 0.0 if v == "A" else 1.0
    raise ValueError(f"{v!r} is not a number")


def row_of(msg: dict, fields: tuple[tuple[str, int], ...]) -> list[float]:
    row: list[float] = []
    for key, width in fields:
        if key not in msg:
            raise KeyError(key)
        v = msg[key]
        if width == 1:
            row.append(number(v))
        else:
            if not isinstance(v, list) or len(v) != width:
                raise ValueError(f"`{key}` is not an array of {width}")
            row.extend(number(x) for x in v)
    return row


def parse_pair(text: str, what: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        refuse(f"{what} `{text}` is not two numbers A,B")
    if not (math.isfinite(a) and math.isfinite(b)):
        refuse(f"{what} `{text}` is not finite")
    return a, b


def check_magic(path: Path) -> None:
    """An MCAP file starts and ends with its magic; a log cut short (a crash, a copy of a file
    still being written) has no magic at its end."""
    try:
        with open(path, "rb") as f:
            head = f.read(len(MCAP_MAGIC))
            size = f.seek(0, 2)
            f.seek(max(0, size - len(MCAP_MAGIC)))
            tail = f.read(len(MCAP_MAGIC))
    except OSError as e:
        refuse(f"cannot read log `{path}`: {e.strerror or e}")
    if head != MCAP_MAGIC:
        refuse(f"log `{path}` is not an MCAP file (it does not start with the MCAP magic)")
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        refuse(f"log `{path}` is truncated: no MCAP magic at its end (cut short, or still being written)")


def metadata_values(records: dict[str, dict[str, str]], *keys: str) -> str | None:
    """The first value of any of `keys` in any metadata record."""
    for key in keys:
        for rec in records.values():
            if key in rec:
                return rec[key]
    return None


def meta_float(text: object, nonnegative: bool = True) -> float | None:
    """A metadata value (a string) as a finite float, or None when absent or not one."""
    try:
        v = float(str(text)) if text is not None else math.nan
    except ValueError:
        return None
    return v if math.isfinite(v) and (v >= 0 or not nonnegative) else None


def read_log(path: Path, window: tuple[float, float] | None) -> dict:
    """The log's per-tick series (aligned on /joint_state's ticks), heel strikes, metadata and
    report. Refuses (exit 2) a file that is not a complete ecc-controller MCAP log."""
    try:
        from mcap.reader import make_reader
    except ImportError:
        refuse("the official MCAP reader is needed to read the log: pip install mcap")

    if not path.exists():
        refuse(f"log `{path}` does not exist")
    if path.is_dir():
        refuse(f"log `{path}` is a directory")
    check_magic(path)
    cols = {topic: Columns(sum(w for _, w in fields)) for topic, fields in TICK_TOPICS.items()}
    events: list[tuple[int, dict]] = []
    report: dict = {}
    try:
        with open(path, "rb") as f:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            if summary is None:
                refuse(f"log `{path}` has no MCAP summary section (not closed by its writer)")
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            topics = {c.topic: c for c in summary.channels.values()}
            missing = [t for t in TICK_TOPICS if t not in topics]
            if missing:
                scenario = meta.get("ecc.run", {}).get("scenario")
                whose = f" (its metadata names scenario `{scenario}`)" if scenario and scenario != "fig8" else ""
                refuse(f"log `{path}` is not an ecc-controller log{whose}: it lacks the channel"
                       f"{'s' if len(missing) > 1 else ''} {', '.join(missing)}")
            for topic in [*TICK_TOPICS, *OTHER_TOPICS]:
                if topic in topics and topics[topic].message_encoding != "json":
                    refuse(f"log `{path}`: {topic} is encoded as `{topics[topic].message_encoding}`, not json")
            counts = summary.statistics.channel_message_counts if summary.statistics else {}
            if counts and counts.get(topics["/joint_state"].id, 0) == 0:
                refuse(f"log `{path}` has no /joint_state message: the controller logged no tick")
            span: dict = {}
            covers: tuple[float, float] | None = None
            if window is not None and summary.statistics is not None:
                # log_time is the start time plus t (hwlog stamps every record with its tick's t),
                # so the window is read alone; 1 s of margin for the stamps' rounding.
                t0_ns = summary.statistics.message_start_time
                first_t = None
                for _, _, m in reader.iter_messages(topics=["/joint_state"], log_time_order=False):
                    first_t = json.loads(m.data).get("t")
                    t0_ns = m.log_time
                    break
                if isinstance(first_t, (int, float)):
                    covers = (first_t, first_t + (summary.statistics.message_end_time - t0_ns) * 1e-9)
                    base = t0_ns - int(first_t * 1e9)
                    span = {"starting_at": max(0, base + int((window[0] - 1.0) * 1e9)),
                            "ending_at": base + int((window[1] + 1.0) * 1e9)}
            # With a window, the run's report (once, at the end) is read on its own.
            report_pass = reader.iter_messages(topics=["/loop_report"], log_time_order=False) if span else iter(())
            main_topics = [*TICK_TOPICS, "/hw_events"] + ([] if span else ["/loop_report"])
            for _, channel, m in itertools.chain(
                report_pass, reader.iter_messages(topics=main_topics, log_time_order=False, **span)
            ):
                topic = channel.topic
                try:
                    msg = json.loads(m.data)
                    if not isinstance(msg, dict):
                        raise ValueError("not a JSON object")
                    if topic in cols:
                        cols[topic].append(m.log_time, row_of(msg, TICK_TOPICS[topic]))
                    elif topic == "/hw_events":
                        events.append((m.log_time, msg))
                    else:
                        report = msg
                except KeyError as e:
                    refuse(f"log `{path}`: a {topic} message has no `{e.args[0]}`")
                except ValueError as e:
                    refuse(f"log `{path}`: a {topic} message is malformed: {e}")
    except SystemExit:
        raise
    except Exception as e:  # the reader's errors (CRC, record limits, zstd, short reads): one line
        refuse(f"log `{path}` is not a readable MCAP file: {type(e).__name__}: {e}")

    lt, js = cols["/joint_state"].sorted()
    if len(lt) == 0:
        if window is not None and covers is not None:
            refuse(f"--window `{window[0]:g},{window[1]:g}` holds no sample: the log covers "
                   f"{covers[0]:.3f} … {covers[1]:.3f} s")
        refuse(f"log `{path}` has no /joint_state message")
    d: dict = {"t": js[:, 0], "theta": js[:, 1:3], "dtheta": js[:, 3:5], "step": js[:, 5]}
    # The other tick topics are stamped with the same tick's time: matched exactly, NaN if absent.
    for topic, names in (("/reference", ("ref",)), ("/motors", ("motors",)), ("/contact", ("contact",)),
                         ("/torque", ("torque",))):
        olt, rows = cols[topic].sorted()
        full = np.full((len(lt), rows.shape[1]), np.nan)
        if len(olt):
            i = np.minimum(np.searchsorted(olt, lt), len(olt) - 1)
            ok = olt[i] == lt
            full[ok] = rows[i[ok]]
        d[names[0]] = full
    d["theta_d"], d["dtheta_d"] = d["ref"][:, 0:2], d["ref"][:, 2:4]
    d["tau"], d["stance"], d["clamped"] = d["motors"][:, 0:3], d["motors"][:, 3], d["motors"][:, 4]
    d["zmp"], d["r_n"] = d["contact"][:, 0], d["contact"][:, 1]
    d["status"] = d["torque"][:, 0]

    def t_of(log_time: int) -> float:
        return float(d["t"][0] + (log_time - lt[0]) * 1e-9)

    strikes = sorted(t_of(t) for t, e in events if e.get("kind") == "heel_strike")
    if "/hw_events" in topics:
        d["strikes_from"] = "/hw_events"
    if not strikes:
        strikes = [float(x) for x in d["t"][1:][np.diff(d["step"]) > 0]]
        d["strikes_from"] = "the step counter"
    d["strikes"] = np.array(strikes)
    stops = [(t, e) for t, e in events if e.get("kind") == "stop"]
    d["stop"] = str(stops[-1][1].get("description", "")) if stops else report.get("stop")
    # A stop that is not the duration's end (a fall, a fault, Ctrl-C) is marked where it happened.
    abnormal = report.get("normal_stop") is False
    d["stop_t"] = t_of(stops[-1][0]) if stops and abnormal else None
    d["meta"], d["report"] = meta, report
    return d


def sole_of(d: dict, given: tuple[float, float] | None) -> tuple[float, float, str]:
    """(heel, toe, where they come from)."""
    # The machine's own feet first (the virtual robot's), else the sole the walker assumes.
    meta_heel = meta_float(metadata_values(d["meta"], "heel", "feet.heel", "sole.heel"))
    meta_toe = meta_float(metadata_values(d["meta"], "toe", "feet.toe", "sole.toe"))
    if given is not None:
        if meta_heel is not None and meta_toe is not None and (meta_heel, meta_toe) != given:
            print(f"note: --sole {given[0]},{given[1]} overrides the log's sole {meta_heel},{meta_toe}")
        return given[0], given[1], "--sole"
    if meta_heel is not None and meta_toe is not None:
        return meta_heel, meta_toe, "log"
    return DEFAULT_HEEL, DEFAULT_TOE, "virtual robot's default, not in the log"


def torque_limits(d: dict) -> list[float] | None:
    text = metadata_values(d["meta"], "torque_max")
    vals: list[object] = []
    if text is not None:
        try:
            vals = json.loads(text)
        except ValueError:
            vals = []
    else:
        vals = [metadata_values(d["meta"], f"torque_max[{i}]") for i in range(3)]
    if not isinstance(vals, list) or len(vals) != 3:
        return None
    lim = [meta_float(v) for v in vals]
    return [float(x) for x in lim if x is not None] if all(x is not None for x in lim) else None


def envelope(t: np.ndarray, y: np.ndarray, buckets: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """`y(t)` cut to the smallest and the largest sample of each of `buckets` runs of samples, in
    time order: a long log draws as fast as a short one (Agg renders in C, deaf to Ctrl-C), and no
    peak, jump or excursion is lost at the figure's resolution."""
    n = len(t)
    k = -(-n // buckets)
    if k <= 2:
        return t, y
    pad = -n % k
    yy = np.concatenate([y, np.full(pad, np.nan)]).reshape(-1, k)
    base = np.arange(yy.shape[0]) * k
    lo = base + np.where(np.isnan(yy), np.inf, yy).argmin(axis=1)
    hi = base + np.where(np.isnan(yy), -np.inf, yy).argmax(axis=1)
    idx = np.unique(np.minimum(np.concatenate([lo, hi]), n - 1))
    return t[idx], y[idx]


def line(ax, t: np.ndarray, y: np.ndarray, **kw) -> None:
    ax.plot(*envelope(t, y), **kw)


def strike_lines(ax, d: dict) -> None:
    """Thin vertical lines at the heel strikes, as in the other figures; a red one where the walk
    stopped early."""
    for t in d["strikes"]:
        ax.axvline(t, color="0.85", lw=0.6, zorder=0)
    if d["stop_t"] is not None:
        ax.axvline(d["stop_t"], color="C3", lw=1.0, ls="--", label="stop")


def style(ax, ylabel: str, title: str, legend_cols: int) -> None:
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9, loc="left")
    ax.grid(alpha=0.3)
    # Headroom above the data for the legend, so it hides none of it.
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.3 * (hi - lo))
    ax.legend(loc="upper right", fontsize=8, ncol=legend_cols)


def runs(mask: np.ndarray) -> int:
    """Number of runs of True (entries into the set)."""
    m = mask.astype(np.int8)
    return int(m[0] + np.count_nonzero(np.diff(m) == 1)) if len(m) else 0


def header(d: dict) -> str:
    """A line on the run: bus, duration, steps, distance, how it ended."""
    params = d["meta"].get("ecc.params", {})
    r = d["report"]
    parts = [params.get("bus", "")]
    if "elapsed" in r and "steps" in r and "distance" in r:
        speed = r["distance"] / r["elapsed"] if r["elapsed"] else 0.0
        parts.append(f"{r['elapsed']:.1f} s, {r['steps']} steps, {r['distance']:.2f} m ({speed:.3f} m/s)")
    if d["stop"]:
        parts.append(f"stop: {d['stop']}")
    return "; ".join(p for p in parts if p)


def plot_fig8(d: dict, path: Path) -> None:
    t = d["t"]
    params = d["meta"].get("ecc.params", {})
    gains = [f"{sym} = {params[k]}{unit}" for k, sym, unit in
             (("lambda", r"$\lambda$", " J/s"), ("u_plus", r"$u^+$", ""), ("u_minus", r"$u^-$", " N m"),
              ("psi", r"$\psi$", " rad")) if k in params]
    fig, ax = pyplot().subplots(2, 1, figsize=(8, 6.8), sharex=True)
    for k, (x, xd, sym, unit, name) in enumerate((
        (d["theta"], d["theta_d"], r"\theta", "angle [rad]", "(a) angular positions"),
        (d["dtheta"], d["dtheta_d"], r"\dot\theta", "angular velocity [rad/s]",
         "(b) angular velocities, filtered 70/(s + 70)"),
    )):
        strike_lines(ax[k], d)
        for i in range(2):
            line(ax[k], t, x[:, i], lw=1.1, color=f"C{i}", label=rf"${sym}_{i + 1}$")
        for i in range(2):
            line(ax[k], t, xd[:, i], lw=0.9, ls="--", color=f"C{i}", alpha=0.8, label=rf"${sym}_{{{i + 1}d}}$ (VIM)")
        e = np.abs(x - xd)
        e = e[np.isfinite(e)]
        what, u = (r"\theta", "rad") if k == 0 else (r"\dot\theta", "rad/s")
        err = f"; ${what} - {what}_d$: RMS {np.sqrt(np.mean(e ** 2)):.4f}, max {e.max():.3f} {u}" if e.size else ""
        style(ax[k], unit, name + err, 4)
    ax[-1].set_xlabel("time [s]")
    fig.suptitle("Fig. 8: ECC via model following of the VIM" + (f" ({', '.join(gains)})" if gains else "")
                 + f"\n{header(d)}", fontsize=10)
    fig.tight_layout()
    save(fig, path)


def zmp_stats(d: dict, heel: float, toe: float) -> dict:
    z = d["zmp"]
    known = np.isfinite(d["zmp"]) | np.isfinite(d["r_n"])  # a row /contact had at all
    inside = (z >= -heel) & (z <= toe)  # NaN (R_n <= 0) is outside: the ground cannot pull
    out = known & ~inside
    margin = np.where(np.isfinite(z), np.minimum(z + heel, toe - z), -math.inf)
    after = known & (d["t"] >= d["strikes"][0]) if len(d["strikes"]) else known & False
    # Steps (between heel strikes, the first and last partial ones included) with an excursion.
    step_of = np.searchsorted(d["strikes"], d["t"][out], side="right")
    return {
        "steps": len(d["strikes"]) + 1,
        "steps_out": int(np.unique(step_of).size),
        "out": out,
        "samples": int(np.count_nonzero(out)),
        "excursions": runs(out),
        "no_contact": int(np.count_nonzero(known & ~np.isfinite(z))),
        "min": float(np.nanmin(z)) if np.isfinite(z).any() else math.nan,
        "max": float(np.nanmax(z)) if np.isfinite(z).any() else math.nan,
        "margin_after": float(np.min(margin[after])) if after.any() else math.nan,
    }


def plot_zmp(d: dict, path: Path, heel: float, toe: float, sole_from: str, limits: list[float] | None) -> dict:
    t = d["t"]
    z = d["zmp"] * 1e3
    s = zmp_stats(d, heel, toe)
    fig, ax = pyplot().subplots(3, 1, figsize=(8, 9.2), sharex=True)

    a = ax[0]
    strike_lines(a, d)
    a.axhspan(-heel * 1e3, toe * 1e3, color="C2", alpha=0.15, lw=0,
              label=f"sole [-heel, toe] = [{-heel * 1e3:.0f}, {toe * 1e3:+.0f}] mm ({sole_from})")
    line(a, t, z, lw=0.9, color="C0", label="ZMP")
    o = s["out"] & np.isfinite(z)
    a.plot(t[o], z[o], ".", ms=2.5, color="C3", label=f"outside ({s['samples']} samples)")
    nc = s["out"] & ~np.isfinite(z)
    if nc.any():
        a.plot(t[nc], np.full(nc.sum(), -heel * 1e3), "x", ms=3, color="C3", label=r"$R_n \leq 0$")
    a.axhline(0.0, color="k", lw=0.5)
    margin = ""
    if math.isfinite(s["margin_after"]):
        margin = f"; least margin after the first heel strike {s['margin_after'] * 1e3:+.1f} mm"
    style(a, "ZMP [mm]", f"(a) ZMP from the stance ankle (nominal model, measured state, commanded u): "
          f"{s['min'] * 1e3:+.1f} … {s['max'] * 1e3:+.1f} mm;\noutside the sole in {s['samples']} samples "
          f"({s['excursions']} excursions, in {s['steps_out']} of {s['steps']} steps){margin}", 2)

    stance = d["stance"]
    tau = d["tau"]
    rows = np.arange(len(t))
    ok = np.isfinite(stance)
    st = np.where(stance == 1.0, ANKLE_B, ANKLE_A)
    sw = np.where(stance == 1.0, ANKLE_A, ANKLE_B)
    u_stance = np.where(ok, tau[rows, st], np.nan)
    u_swing = np.where(ok, tau[rows, sw], np.nan)
    # The hip motor acts +tau_hip on leg B (ecc_hw::robot): u2 = -tau_hip with A standing.
    u2 = np.where(ok, np.where(stance == 1.0, 1.0, -1.0) * tau[:, HIP], np.nan)
    params = d["meta"].get("ecc.params", {})
    p99 = float(np.nanpercentile(np.abs(u_stance), 99)) if np.isfinite(u_stance).any() else math.nan
    clamped = int(np.nansum(d["clamped"]))
    # Status bit 2 of /torque: the controller's output was saturated at its torque limits.
    status = d["status"]
    limited = int(np.count_nonzero((np.nan_to_num(status).astype(np.int64) & 2) != 0))

    a = ax[1]
    strike_lines(a, d)
    line(a, t, u_stance, lw=0.9, color="C0", label="stance ankle ($u_1$)")
    line(a, t, u_swing, lw=0.9, color="C1", label="swing ankle")
    for key, sym, ls in (("u_plus", "u^+", "--"), ("u_minus", "u^-", ":")):
        v = meta_float(params.get(key), nonnegative=False)
        if v is not None:
            a.axhline(v, color="k", lw=0.9, ls=ls, label=f"${sym}$ = {v:g} N m")
    if limits is not None:
        lim = min(limits[ANKLE_A], limits[ANKLE_B])
        for sign in (1, -1):
            a.axhline(sign * lim, color="C3", lw=0.8, ls="-.", label="torque limit" if sign == 1 else None)
    style(a, "torque [N m]", f"(b) ankle motors (which stands: the log's stance label): stance |u| p99 = "
          f"{p99:.3f} N m;\ncontroller torque-limited in {limited} ticks, safety-clamped in {clamped}", 3)

    a = ax[2]
    strike_lines(a, d)
    line(a, t, u2, lw=0.9, color="C4", label="hip ($u_2$)")
    if limits is not None:
        for sign in (1, -1):
            a.axhline(sign * limits[HIP], color="C3", lw=0.8, ls="-.", label="torque limit" if sign == 1 else None)
    style(a, "torque [N m]", "(c) hip torque $u_2$ (hip motor, signed for the stance leg)", 2)
    ax[-1].set_xlabel("time [s]")
    fig.suptitle(f"Fig. 8 (continued): ZMP and torques\n{header(d)}", fontsize=10)
    fig.tight_layout()
    save(fig, path)
    return {**s, "p99": p99, "clamped": clamped, "limited": limited}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("log", help="an ecc-controller MCAP log")
    ap.add_argument("--out", default="figures", help="output directory (default: figures/)")
    ap.add_argument("--window", metavar="T0,T1", help="the span of the log to draw, s (default: all of it)")
    ap.add_argument("--sole", metavar="HEEL,TOE",
                    help="the sole behind and ahead of the ankle, m, when the log does not carry it")
    a = ap.parse_args()

    window = parse_pair(a.window, "--window") if a.window else None
    if window is not None and not window[0] < window[1]:
        refuse(f"--window `{a.window}`: T0 must be below T1")
    sole = parse_pair(a.sole, "--sole") if a.sole else None
    if sole is not None and not (sole[0] >= 0 and sole[1] >= 0 and sole[0] + sole[1] > 0):
        refuse(f"--sole `{a.sole}`: heel and toe must be >= 0 with a positive sum")
    out = Path(a.out)
    pngs = (out / "fig8.png", out / "fig8_zmp.png")
    check_out(out, pngs)

    d = read_log(Path(a.log), window)
    t = d["t"]
    if window is not None:
        keep = (t >= window[0]) & (t <= window[1])
        if not keep.any():
            refuse(f"--window `{a.window}` holds no sample: the log covers {t[0]:.3f} … {t[-1]:.3f} s")
        stop_t = d["stop_t"]
        if stop_t is not None and not window[0] <= stop_t <= window[1]:
            d["stop_t"] = None
        for k in TICK_KEYS:
            d[k] = d[k][keep]
        strikes = d["strikes"]
        d["strikes"] = strikes[(strikes >= window[0]) & (strikes <= window[1])]
    heel, toe, sole_from = sole_of(d, sole)
    limits = torque_limits(d)

    make_out(out)
    plot_fig8(d, pngs[0])
    s = plot_zmp(d, pngs[1], heel, toe, sole_from, limits)
    print(f"fig8: {d['t'][0]:.3f} … {d['t'][-1]:.3f} s, {len(d['strikes'])} heel strikes (from {d['strikes_from']})")
    print(f"  ZMP {s['min'] * 1e3:+.1f} … {s['max'] * 1e3:+.1f} mm from the stance ankle; outside the sole "
          f"[-{heel * 1e3:.0f}, +{toe * 1e3:.0f}] mm ({sole_from}) in {s['samples']} samples ({s['excursions']} "
          f"excursions, in {s['steps_out']} of {s['steps']} steps; {s['no_contact']} with R_n <= 0); "
          f"least margin after the first heel strike {s['margin_after'] * 1e3:+.1f} mm")
    print(f"  stance ankle |u| p99 {s['p99']:.3f} N m; torque-limited in {s['limited']} ticks, safety-clamped in "
          f"{s['clamped']}; torque limits {'from the log' if limits else 'not in the log'}")


if __name__ == "__main__":
    try:
        main()
    except KeyboardInterrupt:
        # save() has removed its temporary file; a figure already written stays whole. Every file
        # is closed, so the interpreter's teardown (tens of ms with numpy and matplotlib) is skipped.
        print("interrupted: no figure was left half-written", file=sys.stderr)
        sys.stderr.flush()
        try:
            sys.stdout.flush()
        finally:
            os._exit(130)
