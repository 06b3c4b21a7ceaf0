"""Shared fixtures. The tests exercise the *installed* wheel, as a user would import it."""

from __future__ import annotations

import csv
import os
import subprocess
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import ecc

REPO = Path(__file__).resolve().parents[3]


def pytest_report_header(config: pytest.Config) -> list[str]:
    return [f"ecc {ecc.__version__} from {Path(ecc.__file__).parent}"]


@pytest.fixture(scope="session", autouse=True)
def installed_wheel() -> None:
    """`ecc` must come from site-packages (the installed wheel), not from the source tree."""
    here = Path(ecc.__file__).resolve()
    assert "site-packages" in here.parts, f"ecc imported from {here}, not from an installed wheel"
    assert Path(ecc._ecc.__file__).suffix in (".so", ".pyd"), ecc._ecc.__file__


def _find_binary(env_var: str, name: str, profiles: tuple[str, ...]) -> Path | None:
    """A binary of the workspace: `$env_var` if set (it must exist), else the first of
    `target/<profile>/<name>` (under `$CARGO_TARGET_DIR` first when set)."""
    env = os.environ.get(env_var)
    if env:
        p = Path(env)
        if not p.is_file():
            pytest.fail(f"{env_var}={env} is not a file")
        return p
    roots = [Path(os.environ["CARGO_TARGET_DIR"])] if os.environ.get("CARGO_TARGET_DIR") else []
    roots.append(REPO / "target")
    for root in roots:
        for profile in profiles:
            p = root / profile / name
            if p.is_file():
                return p
    return None


def _find_ecc_sim() -> Path | None:
    return _find_binary("ECC_SIM_BIN", "ecc-sim", ("release", "debug"))


@pytest.fixture(scope="session")
def ecc_sim_bin() -> Path:
    """The `ecc-sim` binary (set ECC_SIM_BIN; `make test-python` builds and passes it)."""
    p = _find_ecc_sim()
    if p is None:
        pytest.skip("no ecc-sim binary: build it (cargo build --release -p ecc-sim) or set ECC_SIM_BIN")
    return p


def _find_ecc_controller() -> Path | None:
    return _find_binary("ECC_CONTROLLER_BIN", "ecc-controller", ("release",))


@pytest.fixture(scope="session")
def ecc_controller_bin() -> Path:
    """The release `ecc-controller` binary (set ECC_CONTROLLER_BIN; `make test-python` builds and
    passes it). Only the release build: a debug build cannot keep the 1 ms loop."""
    p = _find_ecc_controller()
    if p is None:
        pytest.skip("no release ecc-controller binary: build it (cargo build --release --bin ecc-controller) "
                    "or set ECC_CONTROLLER_BIN")
    return p


@pytest.fixture(scope="session")
def run_cli(ecc_sim_bin: Path, tmp_path_factory: pytest.TempPathFactory) -> Callable[..., Path]:
    """Runs `ecc-sim ARGS...` in a fresh directory; returns that directory."""

    def run(*args: str) -> Path:
        d = tmp_path_factory.mktemp("cli")
        proc = subprocess.run([str(ecc_sim_bin), *args], cwd=d, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, f"ecc-sim {' '.join(args)} failed: {proc.stderr}"
        (d / "stdout.txt").write_text(proc.stdout)
        return d

    return run


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A CSV with a header row as float columns (`NaN`, `inf` as written by ecc-sim)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    data = np.array([[float(v) for v in r] for r in body], dtype=float).reshape(len(body), len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


@pytest.fixture
def model() -> ecc.CompassModel:
    return ecc.CompassModel(ecc.CompassParams.table1())
