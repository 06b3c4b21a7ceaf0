"""The repository's `examples/plot_fig8.py` draws the paper's Fig. 8 from a real log of the
release `ecc-controller` (the virtual robot on its pseudo-terminal, SLCAN): the PNGs exist and
are not trivial, the numbers it prints agree with the log read independently by the official
`mcap` reader, and what is not a complete ecc-controller log, or a bad output path, is refused
with one `error:` line and exit status 2 before anything is drawn."""

from __future__ import annotations

import json
import os
import re
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

import ecc

SCRIPT = Path(__file__).resolve().parents[3] / "examples" / "plot_fig8.py"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# Long enough for a few heel strikes (a step takes about 0.7 s), short for the suite's time.
WALK_S = 4.0


def plot(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(SCRIPT), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )


def assert_refused(p: subprocess.CompletedProcess[str], *words: str) -> None:
    """Exit status 2 and exactly one line, an `error:` naming the problem; no traceback."""
    assert p.returncode == 2, (p.returncode, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])


def assert_png(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert len(data) > 20_000, f"{path.name} is only {len(data)} bytes"


@pytest.fixture(scope="module")
def controller_log(ecc_controller_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A log of the release controller walking the virtual robot on its defaults."""
    d = tmp_path_factory.mktemp("fig8-log")
    log = d / "ecc-controller.mcap"
    proc = subprocess.run(
        [str(ecc_controller_bin), "--duration", str(WALK_S), "--log", str(log)],
        cwd=d, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, f"ecc-controller failed: {proc.stderr}"
    assert log.is_file()
    return log


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_independently(log: Path) -> dict[str, np.ndarray]:
    """What the figure shows, read with the official reader alone: the ticks' times, the ZMP,
    the heel strikes' times."""
    t: list[tuple[int, float]] = []
    zmp: list[tuple[int, float]] = []
    strikes: list[int] = []
    with open(log, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _, ch, m in reader.iter_messages(topics=["/joint_state", "/contact", "/hw_events"]):
            msg = json.loads(m.data)
            if ch.topic == "/joint_state":
                t.append((m.log_time, msg["t"]))
            elif ch.topic == "/contact":
                zmp.append((m.log_time, np.nan if msg["zmp"] is None else msg["zmp"]))
            elif msg["kind"] == "heel_strike":
                strikes.append(m.log_time)
    lt0, t0 = t[0]
    return {
        "t": np.array([x for _, x in t]),
        "zmp": np.array([z for _, z in zmp]),
        "zmp_t": np.array([t0 + (lt - lt0) * 1e-9 for lt, _ in zmp]),
        "strikes": np.array([t0 + (lt - lt0) * 1e-9 for lt in strikes]),
    }


def printed(stdout: str) -> dict[str, float]:
    """The numbers plot_fig8.py prints: span, heel strikes, ZMP range in mm, samples outside."""
    m = re.search(r"fig8: (\S+) … (\S+) s, (\d+) heel strikes", stdout)
    z = re.search(r"ZMP (\S+) … (\S+) mm from the stance ankle; "
                  r"outside the sole \[-(\d+), \+(\d+)\] mm .*? in (\d+) samples", stdout)
    assert m and z, stdout
    return {"t0": float(m[1]), "t1": float(m[2]), "strikes": int(m[3]), "zmp_min": float(z[1]),
            "zmp_max": float(z[2]), "heel": float(z[3]), "toe": float(z[4]), "outside": int(z[5])}


def test_fig8_from_a_controller_log(controller_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "figures"
    p = plot(controller_log, "--out", out)
    assert p.returncode == 0, p.stderr
    assert sorted(f.name for f in out.iterdir()) == ["fig8.png", "fig8_zmp.png"], "no temporary file left"
    for name in ("fig8.png", "fig8_zmp.png"):
        assert_png(out / name)
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o666 & ~umask(), "a new figure's mode is open()'s"
    # The oracle: the same log through the official reader alone.
    ref = read_independently(controller_log)
    got = printed(p.stdout)
    assert ref["strikes"].size >= 3, "the walk took steps"
    assert got["strikes"] == ref["strikes"].size
    assert got["t0"] == pytest.approx(ref["t"][0], abs=1e-3) and got["t1"] == pytest.approx(ref["t"][-1], abs=1e-3)
    assert got["zmp_min"] == pytest.approx(np.nanmin(ref["zmp"]) * 1e3, abs=0.051)
    assert got["zmp_max"] == pytest.approx(np.nanmax(ref["zmp"]) * 1e3, abs=0.051)
    # The controller's log carries the virtual robot's sole (its defaults) and the torque limits.
    assert (got["heel"], got["toe"]) == (30, 60) and "(log)" in p.stdout and "not in the log" not in p.stdout
    assert "torque limits from the log" in p.stdout
    z = ref["zmp"]
    assert got["outside"] == int(np.count_nonzero(~((z >= -0.03) & (z <= 0.06))))

    # A window draws only its span: its heel strikes, its ZMP. (fig8.png a symbolic link this
    # time: the figure it points to is replaced, the link stays.)
    elsewhere = tmp_path / "elsewhere.png"
    elsewhere.write_bytes(b"old")
    (out / "fig8.png").unlink()
    (out / "fig8.png").symlink_to(elsewhere)
    p = plot(controller_log, "--out", out, "--window", "1,3")
    assert p.returncode == 0, p.stderr
    assert (out / "fig8.png").is_symlink() and elsewhere.read_bytes()[:8] == PNG_MAGIC
    got = printed(p.stdout)
    in_window = (ref["strikes"] >= 1.0) & (ref["strikes"] <= 3.0)
    assert got["strikes"] == int(np.count_nonzero(in_window))
    assert 1.0 <= got["t0"] < got["t1"] <= 3.0
    zw = z[(ref["zmp_t"] >= 1.0) & (ref["zmp_t"] <= 3.0)]
    assert got["zmp_max"] == pytest.approx(np.nanmax(zw) * 1e3, abs=0.051)
    for name in ("fig8.png", "fig8_zmp.png"):
        assert_png(out / name)


@pytest.mark.parametrize("keep", [0.5, 0.999, -1])
def test_a_truncated_log_is_refused(controller_log: Path, tmp_path: Path, keep: float) -> None:
    data = controller_log.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * keep)] if keep > 0 else data[: int(keep)])
    out = tmp_path / "figures"
    assert_refused(plot(cut, "--out", out), "cut.mcap", "truncated")
    assert not out.exists(), "nothing is made for a log that is refused"


def test_a_corrupted_chunk_is_refused_by_its_crc(controller_log: Path, tmp_path: Path) -> None:
    with open(controller_log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.chunk_indexes
    # A byte in the middle of the middle chunk's compressed records (not of an index record, which
    # no CRC covers and the summary makes unnecessary to read).
    chunk = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    data = bytearray(controller_log.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    assert_refused(plot(bad, "--out", tmp_path / "figures"), "bad.mcap")
    assert not (tmp_path / "figures").exists()


@pytest.mark.parametrize("content", [b"", b"hello\n", PNG_MAGIC + bytes(100), b"\x89MCAP0\r\n"])
def test_a_file_that_is_not_mcap_is_refused(tmp_path: Path, content: bytes) -> None:
    f = tmp_path / "log.mcap"
    f.write_bytes(content)
    p = plot(f, "--out", tmp_path / "figures")
    assert_refused(p, "log.mcap")
    assert "MCAP" in p.stderr
    assert_refused(plot(tmp_path / "missing.mcap", "--out", tmp_path / "figures"), "missing.mcap", "does not exist")
    assert_refused(plot(tmp_path, "--out", tmp_path / "figures"), "is a directory")
    assert not (tmp_path / "figures").exists()


def test_a_simulator_log_is_refused_naming_the_missing_topics(tmp_path: Path) -> None:
    """An ecc-sim log is MCAP with /joint_state and /contact, but none of the controller's
    channels."""
    log = tmp_path / "fig5.mcap"
    ecc.simulate("fig5", duration=1.0).write_mcap(log)
    p = plot(log, "--out", tmp_path / "figures")
    assert_refused(p, "not an ecc-controller log", "/reference", "/motors", "fig5")


def test_bad_outputs_are_refused_before_drawing(controller_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "figures"
    (out / "fig8.png").mkdir(parents=True)
    assert_refused(plot(controller_log, "--out", out), "fig8.png", "directory")
    assert sorted(f.name for f in out.iterdir()) == ["fig8.png"], "nothing drawn before the refusal"
    assert (out / "fig8.png").is_dir()
    not_dir = tmp_path / "file"
    not_dir.write_text("keep")
    assert_refused(plot(controller_log, "--out", not_dir), "not a directory")
    assert not_dir.read_text() == "keep"
    for bad in ("1", "3,1", "a,b", "nan,2"):
        assert_refused(plot(controller_log, "--out", tmp_path / "w", "--window", bad), "--window")
    assert_refused(plot(controller_log, "--out", tmp_path / "w", "--window", "100,200"), "holds no sample")
    assert not (tmp_path / "w").exists()


def test_a_fifo_is_written_through_and_ctrl_c_leaves_no_half_figure(controller_log: Path, tmp_path: Path) -> None:
    """fig8_zmp.png a FIFO: a reader gets the whole PNG and the FIFO stays one. With no reader
    the script waits in open(); Ctrl-C there ends it with status 130 and one line, fig8.png
    whole and no temporary file."""
    out = tmp_path / "figures"
    out.mkdir()
    fifo = out / "fig8_zmp.png"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    p = plot(controller_log, "--out", out)
    reader.join(60)
    assert p.returncode == 0, p.stderr
    assert got and got[0][:8] == PNG_MAGIC and len(got[0]) > 20_000
    assert stat.S_ISFIFO(fifo.lstat().st_mode), "the FIFO was replaced"

    (out / "fig8.png").unlink()
    proc = subprocess.Popen(
        [sys.executable, "-u", str(SCRIPT), str(controller_log), "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "MPLBACKEND": "Agg"},
    )
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()  # "wrote .../fig8.png": next it opens the FIFO and waits
        assert line.startswith("wrote ") and line.strip().endswith("fig8.png"), line
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("interrupted"), err
    assert_png(out / "fig8.png")
    assert sorted(f.name for f in out.iterdir()) == ["fig8.png", "fig8_zmp.png"], "no temporary file left"
    assert stat.S_ISFIFO(fifo.lstat().st_mode)
