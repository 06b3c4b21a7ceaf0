#!/usr/bin/env python3
"""Reproduce the figures of Asano et al. (2007) from the `ecc-sim` command line tool.

Runs ``ecc-sim run <fig> --csv ... --no-log`` for fig3, fig5, fig6 and fig7 and
``ecc-sim sweep fig9 --param zeta ... --csv ...`` for fig9, and writes one PNG per figure:

* ``fig3.png``  passive dynamic walking on a slope (phi = 0.01 rad): angles, angular
  velocities, the equivalent torques u1, u2 of the virtual-gravity view (Fig. 2) and the
  virtual energy E_phi;
* ``fig5.png``  ECC with ZMP manipulation: angles, torques, ZMP;
* ``fig6.png``, ``fig7.png``  energy tracking (Goswami) and ECC with a constant torque ratio:
  angles, angular velocities, torques, total energy E;
* ``fig9.png``  energy feedback: the largest singular value of the Poincare map's Jacobian
  (and its spectral radius) against zeta;
* ``fig12.png`` the kneed biped (Table 2) under ECC with the active knee lock: angles, angular
  velocities, energy by phase of Fig. 11, knee angle; ``fig13.png`` its stick diagram of one
  step on the cycle.

Usage::

    python examples/plot_figures.py [--out figures/] [--bin target/release/ecc-sim]

Needs numpy and matplotlib (``pip install matplotlib``); draws with the headless Agg backend.
Every PNG follows the project's output rule (as ``ecc-sim`` does for its files; ``_figures_io.py``
next to this script): a new name or a regular file is written atomically (a temporary file in the
same directory, renamed over it, so an interrupted run leaves the old figure or none, never half of
one); a device or FIFO is written through; a directory where a PNG should go, or an ``--out`` that
is not a directory, is refused before anything runs (exit status 2).
Without ``--bin`` the script uses ``target/release/ecc-sim`` or ``target/debug/ecc-sim`` (under
``$CARGO_TARGET_DIR`` when set), else ``cargo run -q -p ecc-sim --release --``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from _figures_io import check_out, make_out, save  # noqa: E402  (examples/, next to this script)

REPO = Path(__file__).resolve().parent.parent

# Table 1 of the paper (the machine of every named scenario).
M_H, M, L, A, B, G = 3.0, 0.4, 0.680, 0.215, 0.465, 9.81
K = M_H * L + M * A + M * L
FIG3_PHI = 0.01  # rad, the slope of scenario fig3

RUN_FIGS = ("fig3", "fig5", "fig6", "fig7")
ALL_FIGS = RUN_FIGS + ("fig9", "fig12")

# Table 2 (the kneed biped): stance leg, thigh and shank lengths.
KNEED_L1, KNEED_L2, KNEED_L3 = 1.0, 0.5, 0.5
# Fig. 11's phases by their number in the figure, as the CSV writes them (ecc_sim::kneed::Phase).
KNEED_PHASES = {2: "3-link I", 4: "virtual compass", 6: "3-link II", 8: "compass"}


def find_binary(explicit: str | None) -> list[str]:
    """The command that runs ecc-sim, as a list of arguments."""
    if explicit:
        p = Path(explicit)
        if not p.is_file():
            sys.exit(f"error: --bin `{explicit}` is not a file")
        return [str(p)]
    roots = []
    if os.environ.get("CARGO_TARGET_DIR"):
        roots.append(Path(os.environ["CARGO_TARGET_DIR"]))
    roots.append(REPO / "target")
    exe = "ecc-sim.exe" if os.name == "nt" else "ecc-sim"
    for root in roots:
        for profile in ("release", "debug"):
            p = root / profile / exe
            if p.is_file():
                return [str(p)]
    if shutil.which("cargo") is None:
        sys.exit("error: no ecc-sim binary found and no cargo to build one; pass --bin PATH")
    return ["cargo", "run", "-q", "-p", "ecc-sim", "--release", "--manifest-path", str(REPO / "Cargo.toml"), "--"]


def ecc_sim(cmd: list[str], args: list[str], cwd: Path) -> None:
    """Runs ecc-sim; exits with its error line if it fails."""
    proc = subprocess.run(cmd + args, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if proc.returncode != 0:
        msg = proc.stderr.strip() or f"exit status {proc.returncode}"
        sys.exit(f"ecc-sim {' '.join(args)} failed: {msg}")


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV with a header row as a dict of float columns (NaN spelled `NaN`)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    data = np.array([[float(v) for v in r] for r in body], dtype=float).reshape(len(body), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def impact_lines(ax, d: dict[str, np.ndarray]) -> None:
    """Thin vertical lines at the heel strikes (where the step counter increases)."""
    step = d["step"]
    for i in np.nonzero(np.diff(step) > 0)[0]:
        ax.axvline(d["t"][i + 1], color="0.85", lw=0.6, zorder=0)


def panel(ax, d, ys, labels, ylabel, title):
    impact_lines(ax, d)
    for y, lab in zip(ys, labels):
        ax.plot(d["t"], y, lw=1.1, label=lab)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10, loc="left")
    ax.grid(alpha=0.3)
    if len(ys) > 1:
        ax.legend(loc="upper right", fontsize=8, ncol=len(ys))


def angles(ax, d, title="(a) angles"):
    panel(ax, d, [d["theta1"], d["theta2"]], [r"$\theta_1$", r"$\theta_2$"], "angle [rad]", title)


def velocities(ax, d, title="(b) angular velocities"):
    panel(ax, d, [d["dtheta1"], d["dtheta2"]], [r"$\dot\theta_1$", r"$\dot\theta_2$"], "[rad/s]", title)


def torques(ax, d, title):
    panel(ax, d, [d["u1"], d["u2"]], [r"$u_1$ (ankle)", r"$u_2$ (hip)"], "torque [N m]", title)


def finish(fig, axes, title: str, path: Path) -> None:
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    save(fig, path)


def plot_fig3(d, path: Path) -> None:
    """Passive walking on the slope: the equivalent torques of the virtual-gravity view.

    The scenario's torques are zero; on level ground the same motion needs, in slope-normal
    angles q = theta - phi, u2 = g sin(phi) m b cos(q2), u1 = g sin(phi) (K cos(q1) - m b cos(q2)).
    """
    q1, q2 = d["theta1"] - FIG3_PHI, d["theta2"] - FIG3_PHI
    gs = G * math.sin(FIG3_PHI)
    u2 = gs * M * B * np.cos(q2)
    u1 = gs * (K * np.cos(q1) - M * B * np.cos(q2))
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    angles(ax[0], d)
    velocities(ax[1], d)
    panel(ax[2], d, [u1, u2], [r"$u_1$", r"$u_2$"], "torque [N m]", "(c) equivalent torques (virtual gravity)")
    panel(ax[3], d, [d["E_phi"]], [r"$E_\phi$"], "energy [J]", r"(d) virtual energy $E_\phi$")
    finish(fig, ax, rf"Fig. 3: passive dynamic walking, $\phi$ = {FIG3_PHI} rad", path)


def plot_fig5(d, path: Path) -> None:
    fig, ax = plt.subplots(3, 1, figsize=(7.5, 7.5), sharex=True)
    angles(ax[0], d)
    torques(ax[1], d, "(b) torques")
    panel(ax[2], d, [d["zmp"]], ["ZMP"], "ZMP [m]", "(c) ZMP from the ankle (+: ahead)")
    ax[2].axhline(0.0, color="k", lw=0.6)
    finish(fig, ax, r"Fig. 5: ECC with ZMP manipulation ($\lambda$ = 0.07 J/s)", path)


def plot_energy_case(d, path: Path, title: str) -> None:
    fig, ax = plt.subplots(4, 1, figsize=(7.5, 9.5), sharex=True)
    angles(ax[0], d)
    velocities(ax[1], d)
    torques(ax[2], d, f"(c) torques (max |u1| = {np.nanmax(np.abs(d['u1'])):.3f} N m)")
    panel(ax[3], d, [d["E"]], ["E"], "energy [J]", "(d) total mechanical energy E")
    finish(fig, ax, title, path)


def plot_fig9(d, param: str, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ok = np.isfinite(d["max_singular_value"])
    ax.plot(d[param][ok], d["max_singular_value"][ok], "o-", label=r"max singular value of $\nabla F$")
    ax.plot(d[param][ok], d["spectral_radius"][ok], "s--", ms=4, label="spectral radius")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.set_xlabel(r"$\zeta$ [1/s]")
    ax.set_ylabel("[-]")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(r"Fig. 9: energy feedback, $E_0$ = 21.8575 J", fontsize=11)
    fig.tight_layout()
    save(fig, path)


def plot_fig12(d, path: Path, stick_path: Path) -> None:
    """Fig. 12 (angles, velocities, energy by phase, knee angle) and Figs. 13/16 (one step)."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    panel(axes[0], d, [d["theta1"], d["theta2"], d["theta3"]],
          [r"$\theta_1$", r"$\theta_2$ (thigh)", r"$\theta_3$ (shank)"], "angle [rad]", "(a) angles")
    panel(axes[1], d, [d["dtheta1"], d["dtheta2"], d["dtheta3"]],
          [r"$\dot\theta_1$", r"$\dot\theta_2$", r"$\dot\theta_3$"], "[rad/s]", "(b) angular velocities")
    ax = axes[2]
    impact_lines(ax, d)
    phase = d["phase"].astype(int)
    for k in sorted(set(phase.tolist())):
        m = np.where(phase == k, d["E"], np.nan)
        ax.plot(d["t"], m, lw=1.4, label=KNEED_PHASES.get(k, f"phase {k}"))
    ax.set_ylabel("E [J]")
    ax.set_title("(c) total energy by phase (lock without loss, knee strike, heel strike)", fontsize=10, loc="left")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, ncol=4)
    panel(axes[3], d, [d["theta3"] - d["theta2"]], [r"$\theta_3 - \theta_2$"], "knee [rad]", "(d) knee angle")
    finish(fig, axes, r"Fig. 12: kneed biped, ECC ($\lambda$ = 5.0 J/s, $\mu$ = 4.0) with active knee lock", path)

    # One step on the cycle: the last complete one.
    step = d["step"].astype(int)
    k = int(step.max()) - 1
    rows = np.nonzero(step == k)[0]
    if len(rows) < 2:
        rows = np.arange(len(step))
    fig, ax = plt.subplots(figsize=(8, 4.2))
    every = max(1, len(rows) // 20)
    for j, i in enumerate(rows[::every]):
        fx, fy = d["foot_x"][i], d["foot_y"][i]
        t1, t2, t3 = d["theta1"][i], d["theta2"][i], d["theta3"][i]
        hip = (fx + KNEED_L1 * math.sin(t1), fy + KNEED_L1 * math.cos(t1))
        knee = (hip[0] - KNEED_L2 * math.sin(t2), hip[1] - KNEED_L2 * math.cos(t2))
        foot = (knee[0] - KNEED_L3 * math.sin(t3), knee[1] - KNEED_L3 * math.cos(t3))
        c = plt.cm.viridis(j / max(1, len(rows[::every]) - 1))
        ax.plot([fx, hip[0]], [fy, hip[1]], color=c, lw=1.2)
        ax.plot([hip[0], knee[0], foot[0]], [hip[1], knee[1], foot[1]], color=c, lw=1.2, ls="--")
        ax.plot(*hip, "o", color=c, ms=3)
    x0, x1 = ax.get_xlim()
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xlim(x0, x1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Figs. 13/16: stick diagram of step {k} (stance solid, swing leg dashed)", fontsize=10)
    fig.tight_layout()
    save(fig, stick_path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="figures", help="output directory (default: figures/)")
    ap.add_argument("--bin", help="path to the ecc-sim binary")
    ap.add_argument("--duration", type=float, help="simulated time of fig3-fig7 in s (default: the scenario's)")
    ap.add_argument("--sweep-steps", type=int, default=21, help="values of zeta in [0, 10] for fig9 (default 21)")
    ap.add_argument("--only", help=f"comma-separated subset of {','.join(ALL_FIGS)}")
    ap.add_argument("--keep-csv", action="store_true", help="also keep the CSV files in --out")
    a = ap.parse_args()

    figs = ALL_FIGS if not a.only else tuple(f.strip() for f in a.only.split(",") if f.strip())
    unknown = [f for f in figs if f not in ALL_FIGS]
    if unknown:
        sys.exit(f"error: unknown figure(s) {', '.join(unknown)}: choose from {', '.join(ALL_FIGS)}")
    out = Path(a.out)
    check_out(out, [out / f"{f}.png" for f in figs] + ([out / "fig13.png"] if "fig12" in figs else []))
    make_out(out)
    cmd = find_binary(a.bin)

    with tempfile.TemporaryDirectory(prefix="ecc-figures-") as tmp:
        work = Path(a.out).resolve() if a.keep_csv else Path(tmp)
        for fig in figs:
            csv_path = work / f"{fig}.csv"
            if fig == "fig9":
                ecc_sim(cmd, ["sweep", "fig9", "--param", "zeta", "--from", "0", "--to", "10",
                              "--steps", str(a.sweep_steps), "--csv", str(csv_path), "--quiet"], work)
                plot_fig9(read_csv(csv_path), "zeta", out / "fig9.png")
                continue
            if fig == "fig12":
                args = ["run", "fig12", "--csv", str(csv_path), "--no-log", "--quiet"]
                if a.duration is not None:
                    args += ["--duration", str(a.duration)]
                ecc_sim(cmd, args, work)
                plot_fig12(read_csv(csv_path), out / "fig12.png", out / "fig13.png")
                continue
            args = ["run", fig, "--csv", str(csv_path), "--no-log", "--quiet"]
            if a.duration is not None:
                args += ["--duration", str(a.duration)]
            ecc_sim(cmd, args, work)
            d = read_csv(csv_path)
            png = out / f"{fig}.png"
            if fig == "fig3":
                plot_fig3(d, png)
            elif fig == "fig5":
                plot_fig5(d, png)
            elif fig == "fig6":
                plot_energy_case(d, png, r"Fig. 6: energy tracking control (Goswami), $E^*$ = 22.0 J")
            else:
                plot_energy_case(d, png, r"Fig. 7: ECC with constant torque ratio ($\lambda$ = 0.34 J/s, $\mu$ = 10)")


if __name__ == "__main__":
    main()
