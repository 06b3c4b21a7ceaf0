#!/usr/bin/env python3
"""Reproduce the figures of Asano et al. (2007) through the Python bindings (``import ecc``).

Every number comes from the Rust core: the runs are ``ecc.simulate`` of the named scenarios,
Fig. 3's equivalent torques are ``CompassModel.horizontal_gravity_torques`` (the virtual-gravity
view of Fig. 2), Fig. 9 is ``ecc.sweep`` of the energy-feedback gain. One PNG per figure:

* ``fig3.png``  passive dynamic walking on a slope (phi = 0.01 rad): angles, rates, the
  equivalent torques u1, u2 and the virtual energy E_phi (rising in swing, dropping at impact);
* ``fig5.png``  ECC with ZMP manipulation: angles, torques, ZMP, controller mode;
* ``fig6.png``, ``fig7.png``  energy tracking (Goswami) and ECC with a constant torque ratio:
  angles, rates, torques, total energy E;
* ``fig9.png``  energy feedback: the largest singular value of the Poincare map's Jacobian and
  its spectral radius against zeta;
* ``limit_cycle.png``  the fig7 gait's phase portrait over the last steps, with the fixed point.

Usage::

    python crates/ecc-py/examples/figures.py [--out figures/] [--sweep-steps 21] [--duration S]

Needs the installed ``ecc`` package, numpy and matplotlib; draws with the headless Agg backend.
Each PNG is written by ``ecc.write_file``, the package's output rule: atomically for a new name
or a regular file, through for a device or FIFO, never replacing either. A directory where a PNG
should go, or an ``--out`` that is not a directory, is refused before anything runs (exit 2).
"""

from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ecc  # noqa: E402

ALL_FIGS = ("fig3", "fig5", "fig6", "fig7", "fig9", "limit_cycle")


def impact_lines(ax: Any, r: ecc.SimResult) -> None:
    """Thin vertical lines at the heel strikes."""
    for ev in r.events:
        if ev.kind == "heel_strike":
            ax.axvline(ev.t, color="0.85", lw=0.6, zorder=0)


def panel(ax: Any, r: ecc.SimResult, ys: Sequence[np.ndarray], labels: Sequence[str], ylabel: str, title: str) -> None:
    impact_lines(ax, r)
    for y, lab in zip(ys, labels):
        ax.plot(r.t, y, lw=1.1, label=lab)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10, loc="left")
    ax.grid(alpha=0.3)
    if len(ys) > 1:
        ax.legend(loc="upper right", fontsize=8, ncol=len(ys))


def angles(ax: Any, r: ecc.SimResult) -> None:
    panel(ax, r, [r.theta[:, 0], r.theta[:, 1]], [r"$\theta_1$", r"$\theta_2$"], "angle [rad]", "(a) angles")


def rates(ax: Any, r: ecc.SimResult) -> None:
    panel(ax, r, [r.dtheta[:, 0], r.dtheta[:, 1]], [r"$\dot\theta_1$", r"$\dot\theta_2$"], "[rad/s]",
          "(b) angular velocities")


def torques(ax: Any, r: ecc.SimResult, title: str) -> None:
    panel(ax, r, [r.u[:, 0], r.u[:, 1]], [r"$u_1$ (ankle)", r"$u_2$ (hip)"], "torque [N m]", title)


def save(fig: Any, path: Path) -> None:
    """Renders `fig` as PNG in memory and writes it by the package's output rule."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=130)
    plt.close(fig)
    ecc.write_file(path, buf.getvalue())
    print(f"wrote {path}")


def finish(fig: Any, axes: Sequence[Any], title: str, path: Path) -> None:
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    save(fig, path)


def fig3(out: Path, duration: float | None) -> None:
    """Passive walking on the slope, seen as virtual gravity on level ground (Fig. 2): in
    slope-normal angles q = theta - phi, the equivalent torques of the component g sin(phi)."""
    sc = ecc.Scenario.named("fig3")
    r = ecc.simulate(sc, duration=duration)
    phi, g = sc.params.phi, sc.params.g
    u_eq = sc.model.horizontal_gravity_torques(r.theta - phi, g * np.sin(phi))
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    angles(ax[0], r)
    rates(ax[1], r)
    panel(ax[2], r, [u_eq[:, 0], u_eq[:, 1]], [r"$u_1$", r"$u_2$"], "torque [N m]",
          "(c) equivalent torques (virtual gravity)")
    panel(ax[3], r, [r.E_phi], [r"$E_\phi$"], "energy [J]", r"(d) virtual energy $E_\phi$")
    finish(fig, ax, rf"Fig. 3: passive dynamic walking, $\phi$ = {phi} rad ({r.outcome})", out / "fig3.png")


def fig5(out: Path, duration: float | None) -> None:
    r = ecc.simulate("fig5", duration=duration)
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    angles(ax[0], r)
    torques(ax[1], r, "(b) torques")
    panel(ax[2], r, [r.zmp], ["ZMP"], "ZMP [m]", "(c) ZMP from the ankle (+: ahead)")
    ax[2].axhline(0.0, color="k", lw=0.6)
    panel(ax[3], r, [r.mode.astype(float)], ["mode"], "mode", r"(d) controller mode (0: $u^-$, 1: $u^+$, 2: hip)")
    finish(fig, ax, rf"Fig. 5: ECC with ZMP manipulation ($\lambda$ = 0.07 J/s; {r.outcome})", out / "fig5.png")


def energy_case(name: str, title: str, out: Path, duration: float | None) -> None:
    r = ecc.simulate(name, duration=duration)
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    angles(ax[0], r)
    rates(ax[1], r)
    torques(ax[2], r, f"(c) torques (max |u1| = {np.max(np.abs(r.u[:, 0])):.3f} N m)")
    panel(ax[3], r, [r.E], ["E"], "energy [J]", "(d) total mechanical energy E")
    finish(fig, ax, title, out / f"{name}.png")


def fig9(out: Path, steps: int) -> None:
    zeta = np.linspace(0.0, 10.0, steps)
    s = ecc.sweep("fig9", "zeta", zeta)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ok = s.ok
    ax.plot(s.values[ok], s.max_singular_value[ok], "o-", label=r"max singular value of $\nabla F$")
    ax.plot(s.values[ok], s.spectral_radius[ok], "s--", ms=4, label="spectral radius")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel(r"$\zeta$ [1/s]")
    ax.set_ylabel("[-]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(r"Fig. 9: energy feedback, $E_0$ = 21.8575 J", fontsize=11)
    fig.tight_layout()
    save(fig, out / "fig9.png")


def limit_cycle(out: Path) -> None:
    """The fig7 gait converging to its limit cycle, with the fixed point of the return map."""
    fp = ecc.fixed_point("fig7")
    r = ecc.simulate("fig7", duration=12.0)
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.5))
    n_steps = int(r.step[-1])
    for k, (lab, colour) in enumerate(((r"$\theta_1$", "C0"), (r"$\theta_2$", "C1"))):
        for s in range(n_steps + 1):  # one line per step: the heel strike's jump is not drawn
            on = r.step == s
            late = s >= n_steps - 3
            ax[0].plot(r.theta[on, k], r.dtheta[on, k], lw=1.2 if late else 0.5, color=colour if late else "0.75",
                       label=lab if s == n_steps else None)
    ax[0].plot(fp.theta, fp.dtheta, "k*", ms=10, label="fixed point (post-impact)")
    ax[0].set_xlabel("angle [rad]")
    ax[0].set_ylabel("rate [rad/s]")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    ax[0].set_title("phase portrait (last steps in colour)", fontsize=10, loc="left")
    table = r.step_table()
    ax[1].plot(table["index"] + 1, table["E_post"], "o-", label="E just after impact")
    ax[1].axhline(fp.energy, color="k", lw=0.8, label=f"limit cycle: {fp.energy:.5f} J")
    ax[1].set_xlabel("step")
    ax[1].set_ylabel("energy [J]")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    ev = ", ".join(f"{abs(e):.3f}" for e in fp.eigenvalues)
    ax[1].set_title(f"energy after impact; |multipliers| = {ev}", fontsize=10, loc="left")
    fig.suptitle(r"Fig. 7 gait: ECC ($\lambda$ = 0.34 J/s, $\mu$ = 10) — the limit cycle", fontsize=11)
    fig.tight_layout()
    save(fig, out / "limit_cycle.png")


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--out", default="figures", help="output directory (default: figures/)")
    ap.add_argument("--duration", type=float, help="simulated time of fig3-fig7 in s (default: the scenario's)")
    ap.add_argument("--sweep-steps", type=int, default=21, help="values of zeta in [0, 10] for fig9 (default 21)")
    ap.add_argument("--only", help=f"comma-separated subset of {','.join(ALL_FIGS)}")
    a = ap.parse_args(argv)
    figs = ALL_FIGS if not a.only else tuple(f.strip() for f in a.only.split(",") if f.strip())
    unknown = [f for f in figs if f not in ALL_FIGS]
    if unknown:
        sys.exit(f"error: unknown figure(s) {', '.join(unknown)}: choose from {', '.join(ALL_FIGS)}")
    if a.sweep_steps < 1:
        sys.exit("error: --sweep-steps must be at least 1")
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        print(f"error: --out `{out}` exists and is not a directory", file=sys.stderr)
        sys.exit(2)
    for f in figs:
        if (out / f"{f}.png").is_dir():
            print(f"error: output `{out / f'{f}.png'}` is a directory", file=sys.stderr)
            sys.exit(2)
    out.mkdir(parents=True, exist_ok=True)
    for f in figs:
        if f == "fig3":
            fig3(out, a.duration)
        elif f == "fig5":
            fig5(out, a.duration)
        elif f == "fig6":
            energy_case("fig6", r"Fig. 6: energy tracking control (Goswami), $E^*$ = 22.0 J", out, a.duration)
        elif f == "fig7":
            energy_case("fig7", r"Fig. 7: ECC with constant torque ratio ($\lambda$ = 0.34 J/s, $\mu$ = 10)",
                        out, a.duration)
        elif f == "fig9":
            fig9(out, a.sweep_steps)
        else:
            limit_cycle(out)


if __name__ == "__main__":
    main()
