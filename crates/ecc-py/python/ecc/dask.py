"""The analyses at scale on a Dask cluster (``dask.distributed``).

The grid of a basin or a design map, the rollouts of a rough-terrain estimate, the rows of
the step-to-step Markov chain, or the chunks of a bifurcation diagram are cut into tasks; each
task calls the Rust core on a worker (``ecc.basin(..., cells=...)``, ``ecc.mfpt(...,
rollouts_range=...)``, ``ecc.markov_rows(..., rows=...)``, ``ecc.design_map(..., rows=...)``,
``ecc.bifurcation(..., walk=...)``, the GIL released, every core of the worker used), and the
results stream back into one table as they finish. Every item's result depends on its index
only (a rollout draws from its own random stream), so the table is the same, bit for bit, as
the single-process call, however the work is cut and wherever it runs; a task lost with a
worker that died is run again by the scheduler and its chunk is written once, into its own
place.

>>> from distributed import Client, LocalCluster            # doctest: +SKIP
>>> client = Client(LocalCluster(n_workers=4))              # or Client("tcp://scheduler:8786")
>>> import numpy as np, ecc.dask
>>> b = ecc.dask.basin(client, "scenarios/goswami.toml",
...                    np.linspace(0.3, 0.8, 1000), np.linspace(0.6, 1.6, 1000))

Scenarios travel to the workers by name or path (a built-in name such as ``"fig7"``, or a TOML
file that every worker can read at that path), not as objects. ``frame(table)`` turns a table
into a pandas DataFrame when pandas is installed.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Literal, Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

import ecc

if TYPE_CHECKING:  # pragma: no cover
    from distributed import Client

__all__ = ["basin", "bifurcation", "mfpt", "markov_mfpt", "design_map", "frame"]

_Scenario = Union[str, "os.PathLike[str]"]


def _name(scenario: _Scenario) -> str:
    if isinstance(scenario, (str, os.PathLike)):
        return os.fspath(scenario)
    raise TypeError(
        "ecc.dask takes a scenario by name or path (a built-in name or a TOML file every worker "
        f"can read), not {type(scenario).__name__}"
    )


def _ranges(n: int, chunk: int) -> list[tuple[int, int]]:
    if chunk < 1:
        raise ValueError("`chunk` must be at least 1")
    return [(a, min(a + chunk, n)) for a in range(0, n, chunk)]


def _gather(client: "Client", futures: list[Any]) -> list[Any]:
    """The futures' results in submission order, taken as they complete (a lost task is
    recomputed by the scheduler; each result lands in its own slot once)."""
    from distributed import as_completed

    index = {f.key: i for i, f in enumerate(futures)}
    out: list[Any] = [None] * len(futures)
    for fut in as_completed(futures):
        out[index[fut.key]] = fut.result()
    return out


def _basin_part(scenario: str, xs: np.ndarray, ys: np.ndarray, cells: tuple[int, int], kw: dict[str, Any]) -> dict[str, Any]:
    return dict(ecc.basin(scenario, xs, ys, cells=cells, **kw))


def basin(
    client: "Client",
    scenario: _Scenario,
    xs: ArrayLike,
    ys: ArrayLike,
    *,
    chunk: int = 4096,
    axes: tuple[int, int] = (0, 1),
    fixed: Optional[float] = None,
    max_steps: int = 30,
    conv_tol: float = 1e-3,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """``ecc.basin`` on the cluster: the cycle found once here, the cells in chunks of
    ``chunk`` on the workers. The same table as ``ecc.basin(scenario, xs, ys, ...)``."""
    name = _name(scenario)
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    cycle = ecc.cycle(name)["points"]
    kw: dict[str, Any] = dict(axes=axes, fixed=fixed, max_steps=max_steps, conv_tol=conv_tol, cycle=cycle, threads=threads)
    n = len(xs) * len(ys)
    # The axes travel with every task (16 kB for a 1000 x 1000 grid): data scattered to the
    # workers instead dies with the worker that holds it, and a broadcast scatter waited for
    # ever on a worker killed while it ran (tests/test_scale.py kills one mid-run).
    futures = [client.submit(_basin_part, name, xs, ys, r, kw, pure=False) for r in _ranges(n, chunk)]
    fate = np.empty(n, dtype=np.int8)
    steps = np.empty(n, dtype=np.uint32)
    why: list[Optional[str]] = [None] * n
    complete = True
    for part in _gather(client, futures):
        a, b = part["cells"]
        fate[a:b] = part["fate"]
        steps[a:b] = part["steps"]
        why[a:b] = part["why"]
        complete &= bool(part["complete"])
    return {
        "fate": fate.reshape(len(ys), len(xs)),
        "steps": steps.reshape(len(ys), len(xs)),
        "why": tuple(why),
        "cycle": cycle,
        "fixed": part["fixed"] if futures else (3 - axes[0] - axes[1], float("nan")),
        "cells": (0, n),
        "complete": complete,
    }


def _bifurcation_part(scenario: str, param: str, values: np.ndarray, kw: dict[str, Any]) -> dict[str, Any]:
    return dict(ecc.bifurcation(scenario, param, values, locate=False, **kw))


def bifurcation(
    client: "Client",
    scenario: _Scenario,
    param: str,
    values: ArrayLike,
    *,
    transient: int = 200,
    window: int = 64,
    tol: float = 1e-6,
    locate: bool = True,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """``ecc.bifurcation`` on the cluster: the chunk heads (the first value of each of
    ``ecc.bifurcation_chunks(len(values))``, walked in sequence) as one task, then the rest of
    every chunk as one task each, continued from its head's last state; the doublings located
    here from the merged rows. The same table as ``ecc.bifurcation(scenario, param, values, ...)``."""
    name = _name(scenario)
    values = np.asarray(values, dtype=np.float64)
    kw: dict[str, Any] = dict(transient=transient, window=window, tol=tol, threads=threads)
    firsts = np.cumsum([0] + ecc.bifurcation_chunks(len(values)))
    heads = client.submit(_bifurcation_part, name, param, values[firsts[:-1]], dict(kw, walk="heads"), pure=False).result()
    parts: list[Any] = []
    for i, (a, b) in enumerate(zip(firsts[:-1], firsts[1:])):
        rest = values[a + 1 : b]
        mine = heads["point_row"] == i
        start = heads["x"][mine][-1] if heads["status"][i] in ("periodic", "unsettled", "aperiodic") and mine.any() else None
        parts.append(client.submit(_bifurcation_part, name, param, rest, dict(kw, walk="chain", start=start), pure=False) if len(rest) else None)
    done = _gather(client, [p for p in parts if p is not None])
    rests = iter(done)
    # Rows in the order of the values: head i, then the rest of chunk i.
    tables: list[tuple[dict[str, Any], int]] = []
    for i, p in enumerate(parts):
        tables.append((heads, i))
        if p is not None:
            t = next(rests)
            tables.extend((t, j) for j in range(len(t["value"])))
    out: dict[str, Any] = {"param": param}
    for key, dtype in (("value", np.float64), ("period", np.int64), ("fell_after", np.int64)):
        out[key] = np.array([t[key][j] for t, j in tables], dtype=dtype)
    out["status"] = tuple(t["status"][j] for t, j in tables)
    out["why"] = tuple(t["why"][j] for t, j in tables)
    point_row: list[np.ndarray] = []
    step_period: list[np.ndarray] = []
    length: list[np.ndarray] = []
    x: list[np.ndarray] = []
    for row, (t, j) in enumerate(tables):
        mine = t["point_row"] == j
        point_row.append(np.full(int(mine.sum()), row, dtype=np.int64))
        step_period.append(t["step_period"][mine])
        length.append(t["length"][mine])
        x.append(t["x"][mine])
    out["point_row"] = np.concatenate(point_row)
    out["step_period"] = np.concatenate(step_period)
    out["length"] = np.concatenate(length)
    out["x"] = np.concatenate(x).reshape(-1, 3)
    out["complete"] = all(s != "not_computed" for s in out["status"])
    if locate:
        last = np.full((len(tables), 3), np.nan)
        for row in range(len(tables)):
            mine = out["point_row"] == row
            if mine.any():
                last[row] = out["x"][mine][-1]
        out["doublings"] = ecc.locate_doublings(name, param, out["value"], list(out["status"]), out["period"].tolist(), last, threads=threads)
    else:
        out["doublings"] = []
    return out


def _mfpt_part(scenario: str, sigmas: np.ndarray, rng: tuple[int, int], kw: dict[str, Any]) -> dict[str, Any]:
    return dict(ecc.mfpt(scenario, sigmas, rollouts_range=rng, **kw))


def mfpt(
    client: "Client",
    scenario: _Scenario,
    sigmas: ArrayLike,
    *,
    ground: Literal["slope", "height"] = "slope",
    rollouts: int = 200,
    cap: int = 1000,
    seed: int = 1,
    level: float = 0.95,
    chunk: int = 256,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """``ecc.mfpt`` on the cluster: the rollouts of every sigma in chunks of ``chunk``. The
    same table as ``ecc.mfpt(scenario, sigmas, ...)`` (each rollout has its own random stream)."""
    name = _name(scenario)
    sigmas = np.asarray(sigmas, dtype=np.float64)
    start = ecc.cycle(name)["points"][0]
    kw: dict[str, Any] = dict(ground=ground, rollouts=rollouts, cap=cap, seed=seed, start=start, level=level, threads=threads)
    futures = [client.submit(_mfpt_part, name, sigmas, r, kw, pure=False) for r in _ranges(rollouts, chunk)]
    steps = np.full((len(sigmas), rollouts), -1, dtype=np.int64)
    fell = np.zeros((len(sigmas), rollouts), dtype=bool)
    for part in _gather(client, futures):
        a, b = part["rollouts_range"]
        steps[:, a:b] = part["rollout_steps"]
        fell[:, a:b] = part["rollout_fell"]
    done = steps >= 0
    tried = np.where(done, steps + fell, 0).sum(axis=1)
    falls = (fell & done).sum(axis=1)
    est = [ecc.mfpt_estimate(int(k), int(t), level) for k, t in zip(falls, tried)]
    return {
        "ground": ground,
        "sigma": sigmas,
        "rollouts": done.sum(axis=1).astype(np.int64),
        "falls": falls.astype(np.int64),
        "steps": tried.astype(np.int64),
        "mfpt": np.array([e[0] for e in est]),
        "mfpt_lo": np.array([e[1] for e in est]),
        "mfpt_hi": np.array([e[2] for e in est]),
        "rollout_steps": steps,
        "rollout_fell": fell,
        "rollouts_range": (0, rollouts),
        "complete": bool(done.all()),
    }


def _markov_plan_part(scenario: str, sigma: float, kw: dict[str, Any]) -> dict[str, Any]:
    return dict(ecc.markov_plan(scenario, sigma, **kw))


def _markov_rows_part(scenario: str, plan: np.ndarray, start: np.ndarray, rows: tuple[int, int], threads: Optional[int]) -> dict[str, Any]:
    return dict(ecc.markov_rows(scenario, plan, start, rows=rows, threads=threads))


def markov_mfpt(
    client: "Client",
    scenario: _Scenario,
    sigma: float,
    *,
    nodes: tuple[int, int, int, int] = (20, 16, 10, 4),
    pilot: int = 4000,
    seed: int = 0,
    start: Optional[ArrayLike] = None,
    chunk: int = 512,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """``ecc.markov_mfpt`` on the cluster: the pilot walk and the mesh as one task
    (``ecc.markov_plan``), the chain's rows in chunks of ``chunk`` mesh nodes
    (``ecc.markov_rows``), and the estimate from all of them here (``ecc.markov_estimate``,
    serial: a power iteration over the rows). The same dict as ``ecc.markov_mfpt(scenario,
    sigma, ...)``, bit for bit: each row depends on the plan and its node only."""
    name = _name(scenario)
    kw: dict[str, Any] = dict(nodes=nodes, pilot=pilot, seed=seed, threads=threads)
    if start is not None:
        kw["start"] = np.asarray(start, dtype=np.float64)
    plan = client.submit(_markov_plan_part, name, float(sigma), kw, pure=False).result()
    if not plan["complete"]:
        raise RuntimeError("ecc.dask.markov_mfpt: the pilot walk on the worker was stopped")
    n = int(plan["states"]) + 1
    futures = [
        client.submit(_markov_rows_part, name, plan["plan"], plan["start"], r, threads, pure=False)
        for r in _ranges(n, chunk)
    ]
    parts = _gather(client, futures)
    counts = [np.diff(p["indptr"]) for p in parts]
    indptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int64)
    return dict(
        ecc.markov_estimate(
            plan["plan"],
            indptr,
            np.concatenate([p["columns"] for p in parts]),
            np.concatenate([p["probabilities"] for p in parts]),
            np.concatenate([p["outside"] for p in parts]),
            np.concatenate([p["steps"] for p in parts]),
        )
    )


def _design_part(scenario: str, x_param: str, xs: np.ndarray, y_param: str, ys: np.ndarray, rows: tuple[int, int], kw: dict[str, Any]) -> dict[str, Any]:
    return dict(ecc.design_map(scenario, x_param, xs, y_param, ys, rows=rows, **kw))


_DESIGN_COLUMNS = (
    "x",
    "y",
    "speed",
    "period",
    "length",
    "spectral_radius",
    "max_abs_u1",
    "max_abs_u2",
    "zmp_min",
    "zmp_max",
    "cost_of_transport",
    "mfpt",
)


def design_map(
    client: "Client",
    scenario: _Scenario,
    x_param: str,
    xs: ArrayLike,
    y_param: str,
    ys: ArrayLike,
    *,
    chunk_rows: int = 1,
    warmup: int = 20,
    mfpt_sigma: Optional[float] = None,
    mfpt_ground: Literal["slope", "height"] = "slope",
    rollouts: int = 50,
    cap: int = 500,
    seed: int = 1,
    threads: Optional[int] = None,
) -> dict[str, Any]:
    """``ecc.design_map`` on the cluster, ``chunk_rows`` rows of the grid per task (each row
    is one continuation). The same table as the single-process call."""
    name = _name(scenario)
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    kw: dict[str, Any] = dict(warmup=warmup, mfpt_sigma=mfpt_sigma, mfpt_ground=mfpt_ground, rollouts=rollouts, cap=cap, seed=seed, threads=threads)
    futures = [
        client.submit(_design_part, name, x_param, xs, y_param, ys, r, kw, pure=False)
        for r in _ranges(len(ys), chunk_rows)
    ]
    parts = _gather(client, futures)
    out: dict[str, Any] = {c: np.concatenate([p[c] for p in parts]) for c in _DESIGN_COLUMNS}
    out["status"] = tuple(s for p in parts for s in p["status"])
    out["why"] = tuple(w for p in parts for w in p["why"])
    out["rows"] = (0, len(ys))
    out["complete"] = all(bool(p["complete"]) for p in parts)
    return out


def frame(table: dict[str, Any], columns: Optional[Sequence[str]] = None) -> Any:
    """A table's per-item columns (those with one entry per cell, row or rollout) as a pandas
    DataFrame. ``ImportError`` when pandas is not installed."""
    try:
        import pandas as pd  # type: ignore[import-untyped]
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("ecc.dask.frame needs pandas (pip install pandas)") from e
    cols: dict[str, Any] = {}
    n: Optional[int] = None
    for k, v in table.items():
        if columns is not None and k not in columns:
            continue
        a = np.asarray(v) if isinstance(v, (np.ndarray, tuple)) else None
        if a is None or a.ndim == 0:
            continue
        a = a.reshape(-1) if a.ndim == 2 and k in ("fate", "steps") else a
        if a.ndim != 1:
            continue
        if n is None:
            n = len(a)
        if len(a) == n:
            cols[k] = a
    return pd.DataFrame(cols)
