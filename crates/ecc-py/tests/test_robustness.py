"""Ctrl-C, output paths, streaming logs and hostile arguments through the installed wheel.

Every long call answers SIGINT within milliseconds with ``KeyboardInterrupt`` (tested in a real
subprocess, the signal sent by the parent); no panic ever reaches Python as
``pyo3_runtime.PanicException``; writers never replace a device, a FIFO or a directory and
leave no temporary file; bad integers and scenario arrays are errors naming the argument.
"""

from __future__ import annotations

import math
import os
import random
import signal
import stat
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pytest
from mcap.reader import make_reader

import ecc

REPO = Path(__file__).resolve().parents[3]

# ---------------------------------------------------------------------------------------------
# Ctrl-C


CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import ecc
    call = sys.argv[1]
    out = sys.argv[2]
    g = sys.argv[3]
    grid = np.linspace(0.3, 0.8, 400), np.linspace(0.6, 1.6, 400)
    calls = {
        "basin": lambda: ecc.basin(g, *grid),
        "bifurcation": lambda: ecc.bifurcation(g, "phi", np.linspace(0.04, 0.09, 4000)),
        "mfpt": lambda: ecc.mfpt(g, [0.0, 0.001], rollouts=100000, cap=10000),
        "markov_mfpt": lambda: ecc.markov_mfpt(g, 0.004, nodes=(36, 24, 14, 4)),
        # The plan takes a fraction of a second, the rows (48 384 of them) tens of seconds.
        "markov_rows": lambda: (lambda p: ecc.markov_rows(g, p["plan"], p["start"]))(
            ecc.markov_plan(g, 0.004, nodes=(36, 24, 14, 4))
        ),
        "design_map": lambda: ecc.design_map("fig7", "lambda", np.linspace(0.2, 0.5, 100), "mu", np.linspace(5, 15, 100)),
        "simulate": lambda: ecc.simulate("fig7", duration=1e5, record_every=0),
        "simulate_recorded": lambda: ecc.simulate("fig7", duration=2e4),
        "fixed_point": lambda: ecc.fixed_point("fig7", warmup=100000),
        "sweep": lambda: ecc.sweep("fig9", "zeta", np.linspace(0.0, 10.0, 10000)),
        "simulate_to_file": lambda: ecc.simulate_to_file("fig7", out, duration=1e5),
    }
    print("started", flush=True)
    t0 = time.perf_counter()
    try:
        calls[call]()
    except KeyboardInterrupt as e:
        partial = getattr(e, "partial", None)
        if partial is not None:
            print(f"partial complete={partial['complete']}", flush=True)
        print(f"KeyboardInterrupt after {time.perf_counter() - t0:.3f} s at {time.time():.6f}", flush=True)
        sys.exit(0)
    print(f"completed after {time.perf_counter() - t0:.3f} s", flush=True)
    sys.exit(3)
    """
)


SCALE = ["basin", "bifurcation", "mfpt", "markov_mfpt", "markov_rows", "design_map"]


@pytest.mark.parametrize("call", ["simulate", "simulate_recorded", "fixed_point", "sweep", "simulate_to_file", *SCALE])
def test_ctrl_c_interrupts_long_calls_promptly(call: str, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    out.write_bytes(b"previous")
    p = subprocess.Popen(
        [sys.executable, "-c", CHILD, call, str(out), str(REPO / "scenarios" / "goswami.toml")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "started"
    time.sleep(0.5)  # well inside the call (each takes tens of seconds uninterrupted)
    t0 = time.perf_counter()
    sent = time.time()
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    gone = time.perf_counter() - t0
    caught = float(stdout.split()[-1]) if "KeyboardInterrupt" in stdout else math.nan
    print(
        f"{call}: KeyboardInterrupt raised {(caught - sent) * 1e3:.1f} ms after SIGINT, "
        f"process gone after {gone * 1e3:.1f} ms"
    )
    assert "PanicException" not in stderr, stderr
    assert p.returncode == 0, f"{stdout}\n{stderr}"
    last = stdout.strip().splitlines()[-1]
    assert last.startswith("KeyboardInterrupt after"), stdout
    # Not completed: the call would have taken far longer than the time it ran.
    assert float(last.split()[2]) < 10.0, stdout
    if call in SCALE:
        # The analyses at scale hand the table computed so far to the exception.
        assert stdout.startswith("partial complete=False"), stdout
    if call == "simulate_to_file":
        assert sorted(f.name for f in tmp_path.iterdir()) == ["run.mcap"], "no temporary file"
        assert out.read_bytes() == b"previous", "the existing file is left as it was"


def test_no_panic_crosses_into_python_under_a_storm_of_interrupts() -> None:
    """SIGALRM every millisecond raising KeyboardInterrupt while results are converted to
    numpy: only KeyboardInterrupt (or success) ever comes out, never PanicException.

    The handler raises only while armed, inside the `try`, and disarms itself when it raises: a
    Python handler runs at any bytecode boundary, and one that raised on the boundary where the
    `try` block is left, or inside the `except` clause, would escape the script's own bookkeeping
    (the process then dies of the next SIGALRM, returncode -14) — a race of the script, not of
    the bindings, seen once in CI."""
    script = textwrap.dedent(
        """
        import signal, sys
        import ecc
        armed = False
        def handler(signum, frame):
            global armed
            if armed:
                armed = False
                raise KeyboardInterrupt
        signal.signal(signal.SIGALRM, handler)
        kinds = {}
        signal.setitimer(signal.ITIMER_REAL, 0.001, 0.001)
        for i in range(300):
            try:
                armed = True
                r = ecc.simulate("fig7", duration=0.05)
                r.theta.sum()
                armed = False
                kinds["ok"] = kinds.get("ok", 0) + 1
            except BaseException as e:
                armed = False
                name = type(e).__name__
                kinds[name] = kinds.get(name, 0) + 1
        signal.setitimer(signal.ITIMER_REAL, 0, 0)
        print(kinds)
        sys.exit(0 if set(kinds) <= {"ok", "KeyboardInterrupt"} else 4)
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    print(r.stdout)
    assert "PanicException" not in r.stdout + r.stderr, r.stdout + r.stderr
    assert r.returncode == 0, r.stdout + r.stderr
    # The storm did land inside the calls (one in 25 or so: a 50 ms walk takes about 1 ms).
    assert "'KeyboardInterrupt'" in r.stdout, r.stdout


# ---------------------------------------------------------------------------------------------
# Output paths


def _messages(path: Path) -> list[tuple[str, int, bytes]]:
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data) for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


def test_simulate_to_file_streams_the_log_of_the_run(tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    streamed = tmp_path / "streamed.mcap"
    ecc.write_mcap(whole, ecc.simulate("fig5", duration=3.0))
    outcome = ecc.simulate_to_file("fig5", streamed, duration=3.0)
    assert isinstance(outcome, ecc.Outcome) and outcome.is_walking
    a, b = _messages(whole), _messages(streamed)
    assert len(a) > 1000
    assert a == b
    assert sorted(f.name for f in tmp_path.iterdir()) == ["streamed.mcap", "whole.mcap"]


def _null_device(tmp_path: Path) -> Path | None:
    p = tmp_path / "null"
    try:
        os.mknod(p, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except (PermissionError, OSError) as e:
        print(f"skipped: cannot make a character device ({e})")
        return None
    return p


@pytest.mark.parametrize("writer", ["write_mcap", "simulate_to_file"])
def test_writers_write_through_a_character_device(writer: str, tmp_path: Path) -> None:
    dev = _null_device(tmp_path)
    if dev is None:
        pytest.skip("mknod needs root")
    if writer == "write_mcap":
        ecc.write_mcap(dev, ecc.simulate("fig7", duration=1.0))
    else:
        ecc.simulate_to_file("fig7", dev, duration=1.0)
    assert stat.S_ISCHR(dev.lstat().st_mode), "the device was replaced"
    assert [f.name for f in tmp_path.iterdir()] == ["null"]


@pytest.mark.parametrize("writer", ["write_mcap", "simulate_to_file"])
def test_writers_write_through_a_fifo(writer: str, tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    t = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    t.start()
    if writer == "write_mcap":
        ecc.write_mcap(fifo, ecc.simulate("fig7", duration=1.0))
    else:
        ecc.simulate_to_file("fig7", fifo, duration=1.0)
    t.join(30)
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(got[0])
    assert len(_messages(copy)) > 500


@pytest.mark.parametrize("writer", ["write_mcap", "simulate_to_file"])
def test_writers_refuse_directories_and_missing_directories_first(writer: str, tmp_path: Path) -> None:
    (tmp_path / "d").mkdir()
    r = ecc.simulate("fig7", duration=0.5)

    def write(p: Path) -> None:
        if writer == "write_mcap":
            ecc.write_mcap(p, r)
        else:
            # A run of hours: refusing the path first means it never starts.
            ecc.simulate_to_file("fig7", p, duration=1e5)

    with pytest.raises(IsADirectoryError, match="d"):
        write(tmp_path / "d")
    with pytest.raises(FileNotFoundError, match="nope"):
        write(tmp_path / "nope" / "x.mcap")
    assert [f.name for f in tmp_path.iterdir()] == ["d"]


def test_write_file_follows_the_output_rule(tmp_path: Path) -> None:
    """`ecc.write_file`, what the figure scripts write their PNGs with: atomic for a regular
    file, through for a device or FIFO, refused for a directory, nothing left behind."""
    data = bytes(range(256)) * 1000
    new = tmp_path / "new.bin"
    ecc.write_file(new, data)
    assert new.read_bytes() == data
    # A regular file is replaced by a new inode (renamed over), whole.
    old_ino = new.stat().st_ino
    ecc.write_file(str(new), b"second")
    assert new.read_bytes() == b"second" and new.stat().st_ino != old_ino
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    t = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    t.start()
    ecc.write_file(fifo, data)
    t.join(30)
    assert got == [data] and stat.S_ISFIFO(fifo.lstat().st_mode)
    dev = _null_device(tmp_path)
    if dev is not None:
        ecc.write_file(dev, data)
        assert stat.S_ISCHR(dev.lstat().st_mode), "the device was replaced"
    (tmp_path / "d").mkdir()
    with pytest.raises(IsADirectoryError, match="d"):
        ecc.write_file(tmp_path / "d", data)
    with pytest.raises(FileNotFoundError, match="nope"):
        ecc.write_file(tmp_path / "nope" / "x.png", data)
    with pytest.raises(TypeError):
        ecc.write_file(tmp_path / "x.png", "not bytes")  # type: ignore[arg-type]
    leftovers = sorted(f.name for f in tmp_path.iterdir())
    assert leftovers == sorted(["new.bin", "pipe", "d"] + (["null"] if dev is not None else [])), leftovers


@pytest.mark.parametrize("script", ["bindings", "cli"])
def test_figure_scripts_refuse_bad_outputs_before_drawing(script: str, tmp_path: Path, request: pytest.FixtureRequest) -> None:
    """Both figure scripts (through the bindings, and the repository's one through `ecc-sim`)
    check `--out` and every PNG path first (exit 2, one `error:` line) and leave no temporary
    file."""
    here = Path(__file__).resolve()
    if script == "bindings":
        cmd = [sys.executable, str(here.parents[1] / "examples" / "figures.py")]
    else:
        bin_path = request.getfixturevalue("ecc_sim_bin")
        cmd = [sys.executable, str(here.parents[3] / "examples" / "plot_figures.py"), "--bin", str(bin_path)]
    env = {**os.environ, "MPLBACKEND": "Agg"}

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=300, env=env)

    not_dir = tmp_path / "file"
    not_dir.write_text("keep")
    p = run("--out", str(not_dir), "--only", "fig3")
    assert p.returncode == 2 and p.stderr.startswith("error:") and "not a directory" in p.stderr, p.stderr
    assert not_dir.read_text() == "keep"
    out = tmp_path / "figs"
    (out / "fig3.png").mkdir(parents=True)
    p = run("--out", str(out), "--only", "fig5,fig3", "--duration", "0.5")
    assert p.returncode == 2 and "fig3.png" in p.stderr and "directory" in p.stderr, p.stderr
    assert sorted(f.name for f in out.iterdir()) == ["fig3.png"], "nothing drawn before the refusal"
    (out / "fig3.png").rmdir()
    p = run("--out", str(out), "--only", "fig3", "--duration", "0.5")
    assert p.returncode == 0, p.stderr
    png = (out / "fig3.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(f.name for f in out.iterdir()) == ["fig3.png"], "no temporary file left"


# ---------------------------------------------------------------------------------------------
# Messages


@pytest.mark.parametrize("value", [-1, 2**32, 10**30, -(10**400)])
@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("max_steps", lambda v: ecc.simulate("fig7", duration=0.1, max_steps=v)),
        ("record_every", lambda v: ecc.simulate("fig7", duration=0.1, record_every=v)),
        ("warmup", lambda v: ecc.fixed_point("fig7", warmup=v)),
        ("warmup", lambda v: ecc.sweep("fig9", "zeta", [1.0], warmup=v)),
        ("max_iter", lambda v: ecc.PoincareConfig(max_iter=v)),
        ("record_every", lambda v: ecc.SimConfig(record_every=v)),
        ("max_events_per_step", lambda v: ecc.SimConfig().replace(max_events_per_step=v)),
        ("scene_every", lambda v: ecc.simulate_to_file("fig7", "/nonexistent/x.mcap", scene_every=v)),
    ],
)
def test_out_of_range_integers_name_the_argument(name: str, call: Callable[[int], Any], value: int) -> None:
    with pytest.raises(ValueError) as e:
        call(value)
    msg = str(e.value)
    assert f"`{name}`" in msg, msg
    assert len(msg) < 200, "a huge int is not echoed digit by digit"


@pytest.mark.parametrize("value", [10**400, -(10**400)])
@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("duration", lambda v: ecc.simulate("fig7", duration=v)),
        ("h", lambda v: ecc.simulate("fig7", h=v)),
        ("duration", lambda v: ecc.Scenario.named("fig7").simulate(duration=v)),
        ("duration", lambda v: ecc.simulate_to_file("fig7", "/nonexistent/x.mcap", duration=v)),
        ("duration", lambda v: ecc.SimConfig(duration=v)),
        ("event_tol", lambda v: ecc.SimConfig().replace(event_tol=v)),
        ("m_h", lambda v: ecc.CompassParams(m_h=v)),
        ("phi", lambda v: ecc.CompassParams.table1().with_slope(v)),
        ("a", lambda v: ecc.CompassParams.table1().replace(a=v)),
        ("lambda", lambda v: ecc.EccRatio(v, 4.0)),
        ("zeta", lambda v: ecc.Scenario.named("fig9").with_param("zeta", v)),
        ("tol", lambda v: ecc.PoincareConfig(tol=v)),
    ],
)
def test_huge_ints_for_float_arguments_name_the_argument(name: str, call: Callable[[int], Any], value: int) -> None:
    """An int beyond the float range is refused by the argument's own check, as inf is, by name
    (not with a bare `OverflowError: int too large to convert to float`)."""
    with pytest.raises(ValueError) as e:
        call(value)
    msg = str(e.value)
    assert name in msg, msg
    assert len(msg) < 300, msg


def test_too_long_a_warmup_blames_warmup_not_duration() -> None:
    for call in (lambda: ecc.fixed_point("fig7", warmup=4_000_000_000), lambda: ecc.sweep("fig9", "zeta", [1.0], warmup=4_000_000_000)):
        with pytest.raises(ValueError) as e:
            call()
        assert "`warmup`" in str(e.value) and "duration" not in str(e.value), str(e.value)


def test_floats_in_messages_are_not_hundreds_of_digits() -> None:
    with pytest.raises(ecc.ParamError) as e:
        ecc.simulate("fig7", duration=1e308)
    assert "1e308" in str(e.value) and len(str(e.value)) < 120, str(e.value)


@pytest.mark.parametrize(
    ("theta", "words"),
    [
        ('[-0.2, 0.2, "x", {a=1}]', "not 4 items"),
        ("[-0.2, 0.2, 0.3]", "not 3 items"),
        ("[-0.2]", "not 1 item"),
        ('[-0.2, "x"]', "item 1 must be a number"),
    ],
)
def test_scenario_arrays_of_the_wrong_length_name_the_field(theta: str, words: str) -> None:
    text = f"""
[controller]
law = "ecc_ratio"
lambda = 0.34
mu = 10.0
[initial]
theta = {theta}
dtheta = [0.9, 0.8]
"""
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.Scenario.from_toml(text, "t")
    assert e.value.field == "initial.theta", str(e.value)
    assert words in str(e.value)


def test_a_degenerate_fixed_point_is_not_called_walking() -> None:
    fp = ecc.fixed_point("fig7")
    assert fp.walking and fp.walking_reason is None
    flat = ecc.Scenario.from_toml(
        """
[model]
phi = 0.0
[controller]
law = "passive"
[initial]
theta = [-0.2, 0.2]
dtheta = [0.9, 0.8]
""",
        "flat",
    )
    fp = ecc.fixed_point(flat)
    assert fp.is_stable and fp.length < 1e-3
    assert not fp.walking
    assert fp.walking_reason is not None and "step length" in fp.walking_reason
    assert fp.walking_verdict(min_step_length=0.0, min_speed=0.0) == (True, None)
    assert "not walking" in repr(fp)
    with pytest.raises(ValueError, match="min_speed"):
        fp.walking_verdict(min_speed=math.nan)


# ---------------------------------------------------------------------------------------------
# Fuzz: random argument values and random scenario documents

ERRORS = (ValueError, TypeError, OSError, MemoryError, ecc.PoincareError)


def _random_toml(g: random.Random) -> str:
    num = ["0.34", "-1", "0", "1e308", "nan", "inf", "10", '"x"', "[1, 2]", "{a = 1}", "true", "1e-300"]
    arr = ["[-0.2, 0.2]", "[0.9, 0.8]", '[-0.2, 0.2, "x", {a=1}]', "[]", "[1]", '["a", "b"]', "[0.1, nan]", "0.5"]
    names = ['"f"', "1", '""']
    presets = ['"table1"', '"x"', "3"]
    laws = ['"ecc_ratio"', '"passive"', '"ecc_zmp"', '"nope"', "1"]
    durations = ["0.3", "-1", "nan", "1e308", '"1"']
    s = f"name = {g.choice(names)}\n" if g.random() < 0.7 else ""
    if g.random() < 0.5:
        s += f"[model]\npreset = {g.choice(presets)}\n"
        for k in ["m_h", "m", "a", "b", "l", "g", "phi"]:
            if g.random() < 0.25:
                s += f"{k} = {g.choice(num)}\n"
    s += f"[controller]\nlaw = {g.choice(laws)}\n"
    for k in ["lambda", "mu", "zeta", "u_plus", "psi", "bogus"]:
        if g.random() < 0.35:
            s += f"{k} = {g.choice(num)}\n"
    if g.random() < 0.9:
        s += f"[initial]\ntheta = {g.choice(arr)}\ndtheta = {g.choice(arr)}\n"
    if g.random() < 0.5:
        s += f"[sim]\nduration = {g.choice(durations)}\n"
    return s


def test_random_arguments_raise_documented_exceptions_only(tmp_path: Path) -> None:
    g = random.Random(12)

    def pick(valid: list[Any], hostile: list[Any]) -> Any:
        """A valid value two times in three, so that calls do work as well as fail."""
        return g.choice(valid) if g.random() < 0.67 else g.choice(hostile)

    ints_bad: list[Any] = [-1, 2**31, 2**64, 10**30, 1.5, "3", True]
    floats_bad: list[Any] = [-1.0, math.nan, math.inf, 1e308, 1e-300, "x", 10**400, -(10**400)]
    paths_bad: list[Any] = [tmp_path, tmp_path / "nope" / "x", "", 3]
    counts: dict[str, int] = {}
    for i in range(150):
        kind = i % 6
        try:
            if kind == 0:
                ecc.simulate("fig7", duration=pick([0.3, 0.5, None], floats_bad), h=pick([1e-3, 2e-3, None], floats_bad),
                             max_steps=pick([None, 1, 3], ints_bad), record_every=pick([1, 2, 0], ints_bad))
            elif kind == 1:
                ecc.Scenario.from_toml(_random_toml(g), "fuzz").simulate(duration=0.3)
            elif kind == 2:
                ecc.fixed_point(pick(["fig7", "fig9"], ["nope", 3]), warmup=pick([0, 2, 5], ints_bad),
                                config=ecc.PoincareConfig(max_iter=pick([3, 5], [0, -1]),
                                                          tol=pick([1e-9], [0.0, math.nan])))
            elif kind == 3:
                # An array-like is numpy's to convert: its OverflowError for 10**400 is numpy's.
                ecc.sweep("fig9", pick(["zeta", "mu"], ["nope", ""]), [pick([0.5, 2.0], floats_bad[:6])],
                          warmup=pick([0, 2], ints_bad))
            elif kind == 4:
                ecc.simulate_to_file("fig7", pick([tmp_path / "o.mcap"], paths_bad), duration=pick([0.2], [-1.0, math.nan]),
                                     scene_every=pick([10, 1, 0], ints_bad))
            else:
                ecc.write_mcap(pick([tmp_path / "w.mcap"], paths_bad), ecc.simulate("fig7", duration=0.2),
                               scene_every=pick([10, 3], ints_bad))
            counts["ok"] = counts.get("ok", 0) + 1
        except ERRORS as e:
            counts[type(e).__name__] = counts.get(type(e).__name__, 0) + 1
            assert str(e), f"an empty message from {type(e).__name__}"
        leftovers = [f.name for f in tmp_path.iterdir() if f.name.startswith(".")]
        assert not leftovers, leftovers
    print(counts)
    assert counts.get("ok", 0) >= 20, counts
