"""The analyses at scale from Python: the same numbers as the `ecc-sim` commands, tables that do
not depend on the threads or on how the work is cut, both walkers, and the Dask path on a
LocalCluster of worker processes (the same table bit for bit, a killed worker's chunk redone
once)."""

from __future__ import annotations

import csv
import os
import subprocess
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

import ecc

REPO = Path(__file__).resolve().parents[3]
GOSWAMI = str(REPO / "scenarios" / "goswami.toml")
XS = np.linspace(0.35, 0.75, 12)
YS = np.linspace(0.7, 1.5, 10)


def test_bifurcation_locates_the_doubling_printed_by_the_cli(ecc_sim_bin: Path, tmp_path: Path) -> None:
    values = np.linspace(0.066, 0.0785, 6)
    t = ecc.bifurcation(GOSWAMI, "phi", values, transient=80, window=16)
    assert t["complete"]
    assert t["status"][:4] == ("periodic",) * 4 and t["period"][5] == 2
    (d,) = [d for d in t["doublings"] if d["k"] == 1]
    assert d["value"] is not None and abs(d["value"] - 0.0766356) < 2e-6
    assert d["multipliers"][0] > -1.0 > d["multipliers"][1]
    out = subprocess.run(
        [str(ecc_sim_bin), "bifurcation", GOSWAMI, "--param", "phi", "--from", "0.066", "--to", "0.0785",
         "--steps", "6", "--transient", "80", "--window", "16", "--no-png", "--csv", "b.csv"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    ).stdout
    assert f"period doubling 1 -> 2 at phi = {d['value']:.9f}" in out, out
    # Every recorded step the same to the last bit as the CLI's CSV.
    with open(tmp_path / "b.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(t["step_period"]) == 6 * 16
    assert [float(r["step_period"]) for r in rows] == t["step_period"].tolist()
    assert [float(r["x1"]) for r in rows] == t["x"][:, 1].tolist()


def test_cycle_and_both_walkers() -> None:
    c = ecc.cycle(GOSWAMI)
    assert c["k"] == 1 and c["points"].shape == (1, 3) and c["spectral_radius"] < 1.0
    # The fixed point `ecc-sim fixed-point scenarios/goswami.toml` prints: theta+ = [-0.218775, 0.323775].
    assert abs(c["points"][0, 0] - (0.323775 + 0.218775)) < 1e-5
    k = ecc.bifurcation("fig12", "lambda", [4.8, 5.0], transient=20, window=8, locate=False)
    assert k["complete"] and k["status"] == ("periodic", "periodic"), k["status"]
    kc = ecc.cycle("fig12")
    assert kc["k"] == 1 and kc["spectral_radius"] < 0.5


def test_basin_parts_and_threads_give_the_same_table() -> None:
    whole = ecc.basin(GOSWAMI, XS, YS, max_steps=20)
    assert whole["fate"].shape == (10, 12) and whole["complete"]
    assert set(np.unique(whole["fate"])) <= {0, 1, 2} and (whole["fate"] == 0).any() and (whole["fate"] == 1).any()
    one = ecc.basin(GOSWAMI, XS, YS, max_steps=20, threads=1)
    assert np.array_equal(one["fate"], whole["fate"]) and np.array_equal(one["steps"], whole["steps"])
    part = ecc.basin(GOSWAMI, XS, YS, max_steps=20, cells=(37, 81), cycle=whole["cycle"])
    assert np.array_equal(part["fate"], whole["fate"].reshape(-1)[37:81])
    assert part["why"] == whole["why"][37:81]
    with pytest.raises(ValueError, match="cells"):
        ecc.basin(GOSWAMI, XS, YS, cells=(0, 10**6))
    with pytest.raises(ValueError, match="axes"):
        ecc.basin(GOSWAMI, XS, YS, axes=(1, 1))


def test_mfpt_is_unbounded_without_roughness_and_parts_match() -> None:
    t = ecc.mfpt(GOSWAMI, [0.0, 0.02], rollouts=12, cap=60, seed=3)
    assert t["falls"][0] == 0 and np.isinf(t["mfpt"][0]) and t["steps"][0] == 12 * 60
    assert t["falls"][1] > 0 and t["mfpt_lo"][1] < t["mfpt"][1] < t["mfpt_hi"][1]
    part = ecc.mfpt(GOSWAMI, [0.0, 0.02], rollouts=12, cap=60, seed=3, rollouts_range=(5, 9))
    assert np.array_equal(part["rollout_steps"], t["rollout_steps"][:, 5:9])
    assert ecc.mfpt_estimate(int(t["falls"][1]), int(t["steps"][1])) == (t["mfpt"][1], t["mfpt_lo"][1], t["mfpt_hi"][1])
    other_seed = ecc.mfpt(GOSWAMI, [0.02], rollouts=12, cap=60, seed=4)
    assert not np.array_equal(other_seed["rollout_steps"], t["rollout_steps"][1:])


def test_markov_chain_estimate_matches_the_cli_on_any_number_of_threads(ecc_sim_bin: Path, tmp_path: Path) -> None:
    # A small mesh: the numbers of a coarse chain, compared exactly with the CLI's (the agreement
    # with Monte Carlo on a finer mesh is a Rust test).
    nodes = (8, 6, 4, 2)
    m = ecc.markov_mfpt(GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=2, threads=2)
    assert m["complete"] and m["states"] == 8 * 6 * 4 * 2 and m["transitions"] > m["states"]
    assert 0.5 < m["lambda2"] < 1.0 and m["mfpt"] == pytest.approx(1.0 / (1.0 - m["lambda2"]), rel=1e-12)
    assert m["mfpt_start"] >= 1.0 and 0.0 <= m["outside_max"] and m["steps"] > m["pilot_steps"] >= 800
    assert ecc.markov_mfpt(GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=2, threads=1) == m
    assert ecc.markov_mfpt(GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=3)["lambda2"] != m["lambda2"]
    subprocess.run(
        [str(ecc_sim_bin), "mfpt", GOSWAMI, "--sigma", "0:0.006", "--sigmas", "2", "--rollouts", "8",
         "--cap", "50", "--seed", "2", "--markov", "--markov-nodes", "8,6,4,2", "--no-png", "--csv", "m.csv"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )
    # The CLI's pilot has 4000 steps: the same chain with pilot=4000.
    full = ecc.markov_mfpt(GOSWAMI, 0.006, nodes=nodes, seed=2)
    with open(tmp_path / "m.csv") as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["markov_mfpt"] == "NaN" and rows[0]["markov_states"] == "0", "no chain at sigma 0"
    assert float(rows[1]["markov_mfpt"]) == full["mfpt_start"]
    assert float(rows[1]["markov_lambda2"]) == full["lambda2"] and int(rows[1]["markov_states"]) == full["states"]
    assert int(rows[1]["markov_pilot_falls"]) == full["pilot_falls"] >= 50, "the pilot walks until 50 falls"
    with pytest.raises(ValueError, match="sigma"):
        ecc.markov_mfpt(GOSWAMI, 0.0)
    with pytest.raises(ValueError, match="nodes"):
        ecc.markov_mfpt(GOSWAMI, 0.006, nodes=(1, 6, 4, 2))


def test_mfpt_on_step_heights_matches_the_cli(ecc_sim_bin: Path, tmp_path: Path) -> None:
    # Footholds sigma z metres below the one before: none falls on flat ground, and a spread of
    # 3 mm (a 1 m leg) brings the passive walker down within tens of steps.
    t = ecc.mfpt(GOSWAMI, [0.0, 0.003], ground="height", rollouts=12, cap=60, seed=3)
    assert t["ground"] == "height" and t["falls"][0] == 0 and np.isinf(t["mfpt"][0])
    assert t["falls"][1] > 0 and t["mfpt"][1] < 60
    slope = ecc.mfpt(GOSWAMI, [0.003], rollouts=12, cap=60, seed=3)
    assert slope["ground"] == "slope" and not np.array_equal(slope["rollout_steps"], t["rollout_steps"][1:])
    subprocess.run(
        [str(ecc_sim_bin), "mfpt", GOSWAMI, "--ground", "height", "--sigma", "0:0.003", "--sigmas", "2",
         "--rollouts", "12", "--cap", "60", "--seed", "3", "--no-png", "--csv", "m.csv"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )
    with open(tmp_path / "m.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["ground"] for r in rows] == ["height", "height"]
    assert [int(r["falls"]) for r in rows] == t["falls"].tolist()
    assert [int(r["steps"]) for r in rows] == t["steps"].tolist()
    with pytest.raises(ValueError, match="ground"):
        ecc.mfpt(GOSWAMI, [0.01], ground="gravel")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="mfpt_ground"):
        ecc.design_map("fig7", "lambda", [0.25], "mu", [8.0], mfpt_sigma=0.01, mfpt_ground="ice")  # type: ignore[arg-type]


def test_design_map_matches_the_cli(ecc_sim_bin: Path, tmp_path: Path) -> None:
    t = ecc.design_map("fig7", "lambda", [0.25, 0.34], "mu", [8.0, 10.0])
    subprocess.run(
        [str(ecc_sim_bin), "design-map", "fig7", "--x", "lambda=0.25:0.34", "--y", "mu=8:10", "--cells", "2",
         "--no-png", "--csv", "d.csv"],
        cwd=tmp_path, capture_output=True, text=True, check=True,
    )
    with open(tmp_path / "d.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["status"] for r in rows] == list(t["status"])
    for col in ("speed", "spectral_radius", "max_abs_u1", "cost_of_transport"):
        # (NaN where a cell has no stable gait: compared as NaN.)
        assert np.array_equal([float(r[col]) for r in rows], t[col], equal_nan=True), col
    part = ecc.design_map("fig7", "lambda", [0.25, 0.34], "mu", [8.0, 10.0], rows=(1, 2))
    assert np.array_equal(part["speed"], t["speed"][2:], equal_nan=True)


def test_bifurcation_chunks_shrink_as_the_root_of_what_is_left() -> None:
    for n in (0, 1, 2, 40, 400, 1001):
        lengths = ecc.bifurcation_chunks(n)
        assert sum(lengths) == n and lengths == sorted(lengths, reverse=True)
        left: int = n
        for s in lengths:
            assert (s - 1) ** 2 < left <= s * s, (n, lengths)
            left -= s
    assert ecc.bifurcation_chunks(400)[:4] == [20, 20, 19, 19] and len(ecc.bifurcation_chunks(400)) == 35
    with pytest.raises(ValueError, match="`n`"):
        ecc.bifurcation_chunks(-1)
    with pytest.raises(TypeError):
        ecc.bifurcation_chunks(4.0)  # type: ignore[arg-type]


def test_bad_arguments_are_clear_errors() -> None:
    with pytest.raises(ecc.ScenarioError):
        ecc.bifurcation("nope", "phi", [0.05])
    with pytest.raises(ValueError, match="nope"):
        ecc.bifurcation(GOSWAMI, "nope", [0.05])
    with pytest.raises(ValueError, match="values"):
        ecc.bifurcation(GOSWAMI, "phi", [0.05, float("nan")])
    with pytest.raises(ValueError, match="threads"):
        ecc.basin(GOSWAMI, XS, YS, threads=0)
    with pytest.raises(ValueError, match="sigma"):
        ecc.mfpt(GOSWAMI, [-0.1])


# ---------------------------------------------------------------------------------------------
# Dask


@pytest.fixture(scope="module")
def client() -> Iterator[Any]:
    distributed = pytest.importorskip("distributed")
    import ecc.dask  # noqa: F401  (imported here, after the skip)

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_dask_tables_equal_the_single_process_ones(client: Any) -> None:
    import ecc.dask

    whole = ecc.basin(GOSWAMI, XS, YS, max_steps=20)
    d = ecc.dask.basin(client, GOSWAMI, XS, YS, max_steps=20, chunk=17, threads=1)
    assert np.array_equal(d["fate"], whole["fate"]) and np.array_equal(d["steps"], whole["steps"])
    assert d["why"] == whole["why"] and d["complete"]
    m = ecc.mfpt(GOSWAMI, [0.0, 0.02], rollouts=12, cap=60, seed=3)
    dm = ecc.dask.mfpt(client, GOSWAMI, [0.0, 0.02], rollouts=12, cap=60, seed=3, chunk=5, threads=1)
    for k in ("rollouts", "falls", "steps", "mfpt", "mfpt_lo", "mfpt_hi", "rollout_steps", "rollout_fell"):
        assert np.array_equal(dm[k], m[k]), k
    h = ecc.mfpt(GOSWAMI, [0.003], ground="height", rollouts=10, cap=60, seed=3)
    dh = ecc.dask.mfpt(client, GOSWAMI, [0.003], ground="height", rollouts=10, cap=60, seed=3, chunk=4, threads=1)
    assert dh["ground"] == "height" and np.array_equal(dh["rollout_steps"], h["rollout_steps"])
    t = ecc.design_map("fig7", "lambda", [0.25, 0.34], "mu", [8.0, 10.0])
    dt = ecc.dask.design_map(client, "fig7", "lambda", [0.25, 0.34], "mu", [8.0, 10.0], threads=1)
    assert dt["status"] == t["status"] and np.array_equal(dt["speed"], t["speed"], equal_nan=True)
    values = np.linspace(0.066, 0.0785, 40)
    b: dict[str, Any] = dict(ecc.bifurcation(GOSWAMI, "phi", values, transient=60, window=16))
    db = ecc.dask.bifurcation(client, GOSWAMI, "phi", values, transient=60, window=16, threads=1)
    for k in ("value", "period", "fell_after", "point_row", "step_period", "length", "x"):
        assert np.array_equal(db[k], b[k]), k
    assert db["status"] == b["status"] and db["why"] == b["why"] and db["doublings"] == b["doublings"]
    assert [d["k"] for d in b["doublings"]] == [1]
    pd = pytest.importorskip("pandas")
    f = ecc.dask.frame(d)
    assert isinstance(f, pd.DataFrame) and len(f) == 120 and list(f.columns[:2]) == ["fate", "steps"]


def test_dask_markov_chain_equals_the_single_process_one(client: Any) -> None:
    import ecc.dask

    nodes = (6, 4, 3, 2)
    whole = ecc.markov_mfpt(GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=2)
    d = ecc.dask.markov_mfpt(client, GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=2, chunk=40, threads=1)
    assert d == whole and d["complete"] and d["states"] == 144
    # The parts by hand: rows in any cut are the rows of the whole, the estimate the same.
    plan = ecc.markov_plan(GOSWAMI, 0.006, nodes=nodes, pilot=800, seed=2)
    assert plan["states"] == 144 and plan["plan"].shape == (41,) and plan["complete"]
    a = ecc.markov_rows(GOSWAMI, plan["plan"], plan["start"], rows=(0, 100))
    b = ecc.markov_rows(GOSWAMI, plan["plan"], plan["start"], rows=(100, 145), threads=1)
    full = ecc.markov_rows(GOSWAMI, plan["plan"], plan["start"])
    assert full["rows"] == (0, 145) and np.array_equal(np.concatenate([a["columns"], b["columns"]]), full["columns"])
    assert np.array_equal(np.concatenate([a["probabilities"], b["probabilities"]]), full["probabilities"])
    e = ecc.markov_estimate(plan["plan"], full["indptr"], full["columns"], full["probabilities"], full["outside"], full["steps"])
    assert e == whole
    # Bad parts are clear errors naming what is wrong, not a panic or a made-up estimate.
    with pytest.raises(ValueError, match="plan"):
        ecc.markov_rows(GOSWAMI, plan["plan"][:-1], plan["start"])
    with pytest.raises(ValueError, match="rows"):
        ecc.markov_rows(GOSWAMI, plan["plan"], plan["start"], rows=(100, 146))
    with pytest.raises(ValueError, match="145 rows"):
        ecc.markov_estimate(plan["plan"], a["indptr"], a["columns"], a["probabilities"], a["outside"], a["steps"])
    cols = full["columns"].copy()
    cols[0] = 10_000
    with pytest.raises(ValueError, match="columns"):
        ecc.markov_estimate(plan["plan"], full["indptr"], cols, full["probabilities"], full["outside"], full["steps"])
    with pytest.raises(ValueError, match="indptr"):
        ecc.markov_estimate(plan["plan"], full["indptr"][:-1], full["columns"], full["probabilities"], full["outside"], full["steps"])


@pytest.mark.parametrize("when", ["at_once", "mid_run"])
def test_a_worker_killed_mid_run_loses_and_duplicates_nothing(client: Any, when: str) -> None:
    import signal
    import threading
    import time

    import ecc.dask

    xs = np.linspace(0.35, 0.75, 40)
    ys = np.linspace(0.7, 1.5, 40)
    t0 = time.perf_counter()
    whole = ecc.basin(GOSWAMI, xs, ys, max_steps=30, threads=1)
    alone = time.perf_counter() - t0
    client.wait_for_workers(2, timeout=60)
    pids = client.run(os.getpid)
    victim = sorted(pids)[0]
    killed = threading.Event()
    # At once: while the run hands out its first tasks (a broadcast scatter of the grid once
    # waited for ever on a worker killed then). Mid-run: well inside it (two workers take about
    # half the single-process time).
    delay = 0.0 if when == "at_once" else min(0.25 * alone, 2.0)

    def kill_one() -> None:
        # The worker process dies as a crash would end it; its nanny starts a new one and the
        # scheduler runs the tasks it held again.
        time.sleep(delay)
        os.kill(pids[victim], signal.SIGKILL)
        killed.set()

    result: dict[str, Any] = {}

    def run() -> None:
        result["table"] = ecc.dask.basin(client, GOSWAMI, xs, ys, max_steps=30, chunk=16, threads=1)

    # The run in a thread of its own, so that a hang fails the test instead of stopping the suite.
    runner = threading.Thread(target=run, daemon=True)
    k = threading.Thread(target=kill_one)
    t1 = time.perf_counter()
    runner.start()
    k.start()
    runner.join(timeout=300)
    took = time.perf_counter() - t1
    k.join()
    assert not runner.is_alive(), f"the run hung after a worker was killed {when}"
    d = result["table"]
    print(f"single process {alone:.2f} s, on the cluster with a worker killed {when} {took:.2f} s")
    assert killed.is_set()
    # The run outlived the kill: the cluster did lose a worker during it.
    assert took > delay, (alone, took)
    assert np.array_equal(d["fate"], whole["fate"]) and np.array_equal(d["steps"], whole["steps"])
    assert d["why"] == whole["why"] and d["complete"]
    client.wait_for_workers(2, timeout=60)
    assert victim not in client.scheduler_info()["workers"] or client.run(os.getpid)[victim] != pids[victim]


def test_dask_takes_scenarios_by_name_only(client: Any) -> None:
    import ecc.dask

    with pytest.raises(TypeError, match="by name or path"):
        ecc.dask.basin(client, ecc.Scenario.named("fig7"), XS, YS)  # type: ignore[arg-type]
