"""The kneed biped of §6 through Python: its model against independent oracles written here
(kinetic energy from the point masses' velocities, gravity as the gradient of the potential,
Eq. 43 from M), physical invariants along a simulated ``fig12`` walk (energy conserved by the
passive 3-link model, ``dE/dt = lambda`` under ECC, the knee strike's loss, the heel strike's
angular momentum), and ``simulate("fig12")`` / ``fixed_point("fig12")`` bit for bit against the
``ecc-sim`` command line. Bad inputs, Ctrl-C and the GIL release."""

from __future__ import annotations

import json
import math
import pickle
import signal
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
from conftest import read_csv
from test_bit_identical import assert_bits_equal

NAN = math.nan
DURATION = 4.0
RNG = np.random.default_rng(20070101)

MODEL = ecc.KneedModel.table2()
P = MODEL.params


def random_states(n: int) -> tuple[np.ndarray, np.ndarray]:
    theta = RNG.uniform(-0.6, 0.6, size=(n, 3))
    theta[:, 2] = theta[:, 1] + RNG.uniform(0.0, 1.0, size=n)  # a flexed knee
    return theta, RNG.uniform(-2.0, 2.0, size=(n, 3))


@pytest.fixture(scope="module")
def fig12() -> ecc.KneedSimResult:
    r = ecc.simulate("fig12", duration=DURATION)
    assert r.outcome.is_walking, r.outcome
    return r


# ---------------------------------------------------------------------------------------------
# Parameters and model


def test_table2_preset_specs_and_derived_values() -> None:
    t = ecc.KneedParams.table2()
    assert (t.m_h, t.m2, t.m3, t.a2, t.b2, t.a3, t.b3, t.g, t.phi) == (10.0, 3.0, 2.0, 0.2, 0.3, 0.25, 0.25, 9.81, 0.0)
    assert ecc.KneedParams() == t and ecc.KneedModel() == MODEL
    specs = ecc.KneedParams.specs()
    assert [s.name for s in specs] == ["m_h", "m2", "m3", "a2", "b2", "a3", "b3", "g", "phi"]
    assert all(getattr(t, s.name) == s.default == t.to_dict()[s.name] for s in specs)
    assert t.replace(m2=4.0).m2 == 4.0 and t.with_slope(0.02).phi == 0.02
    assert pickle.loads(pickle.dumps(t)) == t
    # Table 2 prints m1 = 5.0 kg, l1 = 1.00 m, a1 = 0.52 m, b1 = 0.48 m, I = 0.243 kg m^2.
    assert MODEL.m1 == pytest.approx(5.0, abs=1e-15)
    assert MODEL.l1 == pytest.approx(1.0, abs=1e-15)
    assert MODEL.a1 == pytest.approx(0.52, abs=1e-15)
    assert MODEL.b1 == pytest.approx(0.48, abs=1e-15)
    assert MODEL.inertia == pytest.approx(0.243, abs=1e-15)
    assert MODEL.total_mass == pytest.approx(20.0)
    assert "KneedParams(m_h=10.0" in repr(MODEL)


def test_mass_matrix_is_symmetric_positive_definite_and_gives_the_kinetic_energy() -> None:
    theta, dtheta = random_states(200)
    m = MODEL.mass_matrix(theta)
    assert m.shape == (200, 3, 3)
    assert np.array_equal(m, np.transpose(m, (0, 2, 1)))
    assert (np.linalg.eigvalsh(m) > 0).all()
    # Oracle: 1/2 sum m_i |v_i|^2 over the five point masses, velocities from the kinematics.
    v = MODEL.velocities(theta, dtheta)
    k = 0.5 * (P.m_h * (v["hip"] ** 2).sum(1)
               + P.m2 * ((v["stance_thigh_mass"] ** 2).sum(1) + (v["swing_thigh_mass"] ** 2).sum(1))
               + P.m3 * ((v["stance_shank_mass"] ** 2).sum(1) + (v["swing_shank_mass"] ** 2).sum(1)))
    np.testing.assert_allclose(np.einsum("ni,nij,nj->n", dtheta, m, dtheta) / 2, k, rtol=1e-12)
    np.testing.assert_allclose(MODEL.kinetic_energy(theta, dtheta), k, rtol=1e-12)
    # Single rows agree with batches.
    assert np.array_equal(MODEL.mass_matrix(theta[3]), m[3])
    assert MODEL.energy(theta[3], dtheta[3]) == MODEL.energy(theta, dtheta)[3]


def test_gravity_is_the_gradient_of_the_potential_and_the_com_height() -> None:
    theta, _ = random_states(50)
    d = 1e-6
    grad = np.stack([(MODEL.potential_energy(theta + d * e) - MODEL.potential_energy(theta - d * e)) / (2 * d)
                     for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(MODEL.gravity(theta), grad, atol=1e-6)
    # P = M g y_com (zero at the stance foot).
    com = MODEL.kinematics(theta)["com"]
    np.testing.assert_allclose(MODEL.potential_energy(theta), MODEL.total_mass * P.g * com[:, 1], rtol=1e-12)
    np.testing.assert_allclose(MODEL.x_g(theta), com[:, 0], rtol=1e-12)


def test_dynamics_inverse_of_forward_and_the_knee_is_passive() -> None:
    theta, dtheta = random_states(30)
    u = RNG.uniform(-5, 5, size=(30, 2))
    dd = MODEL.forward_dynamics(theta, dtheta, u)
    tau = MODEL.inverse_dynamics(theta, dtheta, dd)
    np.testing.assert_allclose(tau, MODEL.torque_of_inputs(u), atol=1e-9)
    assert np.array_equal(MODEL.torque_of_inputs([1.0, 2.0]), [3.0, -2.0, 0.0])  # S u, Eq. 39
    # M dd + C dtheta + g = S u.
    lhs = np.einsum("nij,nj->ni", MODEL.mass_matrix(theta), dd) + np.einsum(
        "nij,nj->ni", MODEL.coriolis(theta, dtheta), dtheta) + MODEL.gravity(theta)
    np.testing.assert_allclose(lhs, MODEL.torque_of_inputs(u), atol=1e-9)
    np.testing.assert_allclose(MODEL.bias(theta, dtheta), np.einsum(
        "nij,nj->ni", MODEL.coriolis(theta, dtheta), dtheta) + MODEL.gravity(theta), atol=1e-12)


def rk4_passive(theta: np.ndarray, dtheta: np.ndarray, h: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A batch of passive 3-link swings (u = 0), integrated here by RK4 on `forward_dynamics`."""
    u = np.zeros((len(theta), 2))
    x = np.hstack([theta, dtheta])

    def f(x: np.ndarray) -> np.ndarray:
        return np.hstack([x[:, 3:], MODEL.forward_dynamics(x[:, :3], x[:, 3:], u)])

    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:, :3], x[:, 3:]


def test_passive_model_conserves_energy_from_states_along_the_walk(fig12: ecc.KneedSimResult) -> None:
    free = np.flatnonzero(np.isin(fig12.phase, [2, 6]))
    pick = free[:: max(1, len(free) // 40)]
    th0, w0 = fig12.theta[pick], fig12.dtheta[pick]
    e0 = MODEL.energy(th0, w0)
    th1, w1 = rk4_passive(th0, w0, 1e-3, 200)
    drift = np.abs(MODEL.energy(th1, w1) - e0)
    assert drift.max() < 1e-7 * np.abs(e0).max(), drift.max()
    # And the motion was not trivial.
    assert np.abs(th1 - th0).max() > 0.05


def test_ecc_puts_in_lambda_between_events(fig12: ecc.KneedSimResult) -> None:
    """Eq. 40: dE/dt = lambda in every phase, so between two events E - lambda t is constant."""
    lam = fig12.scenario.controller.lambda_
    assert lam == 5.0
    assert (fig12.status == 0).all()
    np.testing.assert_allclose(MODEL.energy(fig12.theta, fig12.dtheta), fig12.E, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(MODEL.power(fig12.theta, fig12.dtheta, fig12.u), lam, rtol=1e-9)
    # Segments between events: the samples where t repeats are the event's before/after pair.
    cuts = np.flatnonzero(np.diff(fig12.t) == 0) + 1
    segments = [s for s in np.split(np.arange(len(fig12.t)), cuts) if len(s) > 10]
    assert len(segments) >= 4 * len(fig12.steps)
    for s in segments:
        drift = fig12.E[s] - lam * fig12.t[s]
        assert np.ptp(drift) < 1e-9, (fig12.t[s[0]], np.ptp(drift))


def test_the_walk_follows_fig11(fig12: ecc.KneedSimResult) -> None:
    kinds = [e.kind for e in fig12.events]
    assert kinds[:4] == ["knee_lock_on", "knee_lock_off", "knee_strike", "heel_strike"]
    assert [e.number for e in fig12.events[:4]] == [3, 5, 7, 9]
    assert [(e.phase_before, e.phase_after) for e in fig12.events[:4]] == [(2, 4), (4, 6), (6, 8), (8, 2)]
    assert set(np.unique(fig12.phase).tolist()) == {2, 4, 6, 8}
    assert len(fig12.steps) == sum(k == "heel_strike" for k in kinds) >= 3
    assert fig12.theta.shape == fig12.dtheta.shape == (len(fig12), 3)
    assert fig12.u.shape == fig12.stance_foot.shape == (len(fig12), 2)
    # The knee never hyper-extends; it is straight in the compass phase.
    knee = fig12.theta[:, 2] - fig12.theta[:, 1]
    assert knee.min() > -1e-12
    assert np.abs(knee[fig12.phase == 8]).max() < 1e-12
    table = fig12.step_table()
    assert np.array_equal(table["period"], [s.period for s in fig12.steps])
    assert table["energy_change"].shape == (len(fig12.steps), 4)


def test_knee_strike_loses_eq43_and_matches_the_impulse_form(fig12: ecc.KneedSimResult) -> None:
    strikes = [e for e in fig12.events if e.kind == "knee_strike"]
    locks = [e for e in fig12.events if e.kind == "knee_lock_on"]
    assert strikes and locks
    for e in strikes:
        m = MODEL.mass_matrix(e.pre_theta)
        j = np.array([0.0, 1.0, -1.0])
        # Eq. 43 computed here from M: -(J dtheta-)^2 / (2 J M^-1 J^T).
        eq43 = -(j @ e.pre_dtheta) ** 2 / (2 * j @ np.linalg.solve(m, j))
        assert e.energy_change <= 0
        assert eq43 < -1e-6, "a real impact, not a grazing one"
        assert e.energy_change == pytest.approx(eq43, rel=1e-9)
        assert MODEL.knee_strike_energy_change(e.pre_theta, e.pre_dtheta) == pytest.approx(eq43, rel=1e-12)
        ks = MODEL.knee_strike(e.pre_theta, e.pre_dtheta)
        oracle = MODEL.knee_strike_impulse(e.pre_theta, e.pre_dtheta)
        np.testing.assert_allclose(ks.dtheta, oracle.dtheta, atol=1e-12)
        np.testing.assert_allclose(ks.dtheta, e.post_dtheta, atol=1e-12)
        assert ks.dtheta[1] == ks.dtheta[2] and np.array_equal(ks.theta, e.pre_theta)
        assert ks.impulse == pytest.approx(e.knee_impulse, rel=1e-9) and ks.impulse > 0
        # Eq. 41: M (dtheta+ - dtheta-) = -J^T lambda_I.
        np.testing.assert_allclose(m @ (ks.dtheta - e.pre_dtheta), -j * ks.impulse, atol=1e-12)
    for e in locks:
        # The active lock fires at dtheta2 = dtheta3: no loss (Eq. 43 vanishes).
        assert abs(e.energy_change) < 1e-9
        assert abs(MODEL.knee_strike_energy_change(e.pre_theta, e.pre_dtheta)) < 1e-12


def test_heel_strike_conserves_angular_momentum_about_the_impact_point(fig12: ecc.KneedSimResult) -> None:
    heels = [e for e in fig12.events if e.kind == "heel_strike"]
    assert heels
    for e in heels:
        foot = MODEL.kinematics(e.pre_theta)["swing_foot"]
        before = MODEL.angular_momentum_about(e.pre_theta, e.pre_dtheta, foot)
        after = MODEL.angular_momentum_about(e.post_theta, e.post_dtheta)  # new stance foot = origin
        assert after == pytest.approx(before, rel=1e-10)
        hs = MODEL.heel_strike(e.pre_theta, e.pre_dtheta)
        oracle = MODEL.heel_strike_impulse(e.pre_theta, e.pre_dtheta)
        np.testing.assert_allclose(hs.dtheta, oracle.dtheta, atol=1e-10)
        np.testing.assert_allclose(hs.impulse, oracle.impulse, atol=1e-9)
        np.testing.assert_allclose(hs.dtheta, e.post_dtheta, atol=1e-12)
        assert np.array_equal(hs.theta, [e.pre_theta[1], e.pre_theta[0], e.pre_theta[0]])
        assert hs.energy_change <= 0 and hs.energy_change == pytest.approx(e.energy_change, rel=1e-9)
        assert hs.trailing_foot_lifts_off
        np.testing.assert_allclose(hs.impulse, e.impulse, atol=1e-10)


def test_kneed_ecc_is_eq40() -> None:
    c = ecc.KneedEcc(5.0, 4.0)
    assert c == ecc.KneedEcc.fig12() and (c.lambda_, c.mu) == (5.0, 4.0)
    assert c.gains == {"lambda": 5.0, "mu": 4.0} and c.law == "kneed_ecc" and c.mode == 0
    theta, dtheta = random_states(20)
    dtheta[:, 0] = np.abs(dtheta[:, 0]) + 0.5  # walking forward: the denominator is not small
    dtheta[:, 1] = RNG.uniform(-0.5, 0.5, size=20)
    out = c.compute(MODEL, theta, dtheta)
    assert out.u.shape == (20, 2) and (out.status == 0).all()
    np.testing.assert_allclose(out.u[:, 0], 4.0 * out.u[:, 1], rtol=1e-12)  # u1 = mu u2
    np.testing.assert_allclose(MODEL.power(theta, dtheta, out.u), 5.0, rtol=1e-12)  # dE/dt = lambda
    assert np.array_equal(c(MODEL, theta[0], dtheta[0]), out.u[0])
    lim = ecc.KneedEcc(5.0, 4.0, limits=ecc.Limits(u1_max=0.1, u2_max=0.1))
    o = lim.compute(MODEL, theta[0], dtheta[0])
    assert np.abs(o.u).max() <= 0.1 and o.status & ecc.STATUS_TORQUE_LIMITED


# ---------------------------------------------------------------------------------------------
# The command line, bit for bit


def mcap_messages(path: Path, topic: str) -> list[dict[str, Any]]:
    with open(path, "rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(topics=[topic])]


def test_simulate_fig12_is_bit_identical_to_the_cli(run_cli: Callable[..., Path], fig12: ecc.KneedSimResult) -> None:
    d = run_cli("run", "fig12", "--duration", str(DURATION), "--csv", "ts.csv", "--out", "log.mcap", "--quiet")
    ref = read_csv(d / "ts.csv")
    r = fig12
    cols = {"t": r.t, "E": r.E, "X_g": r.X_g, "clearance": r.clearance, "R_n": r.R_n, "R_t": r.R_t,
            "phase": r.phase, "status": r.status, "step": r.step,
            "foot_x": r.stance_foot[:, 0], "foot_y": r.stance_foot[:, 1],
            "u1": r.u[:, 0], "u2": r.u[:, 1]}
    for i in range(3):
        cols[f"theta{i + 1}"] = r.theta[:, i]
        cols[f"dtheta{i + 1}"] = r.dtheta[:, i]
    assert set(cols) == set(ref), sorted(set(ref) ^ set(cols))
    for name, arr in cols.items():
        assert_bits_equal(arr, ref[name], name)

    events = mcap_messages(d / "log.mcap", "/kneed/events")
    assert len(events) == len(r.events) > 0
    for e, m in zip(r.events, events):
        assert (e.kind, e.number, e.step, e.phase_before, e.phase_after) == (
            m["transition"], m["number"], m["step"], m["phase_before"], m["phase_after"])
        for k in ("t", "energy_change", "knee_impulse", "impulse"):
            assert_bits_equal(getattr(e, k), m[k], f"event {k}")
        for k in ("theta", "dtheta"):
            assert_bits_equal(getattr(e, f"pre_{k}"), m["pre"][k], f"event pre {k}")
            assert_bits_equal(getattr(e, f"post_{k}"), m["post"][k], f"event post {k}")
    steps = mcap_messages(d / "log.mcap", "/kneed/steps")
    assert len(steps) == len(r.steps) > 0
    none_nan = lambda v: [np.nan if x is None else x for x in v] if isinstance(v, list) else (np.nan if v is None else v)  # noqa: E731
    for s, m in zip(r.steps, steps):
        assert s.index == m["index"]
        for k in ("t_start", "period", "length", "speed", "energy_input", "actuator_work", "cost_of_transport",
                  "max_abs_u1", "max_abs_u2", "t_lock_on", "t_lock_off", "t_knee_strike", "lock_knee_angle",
                  "min_swing_clearance", "energy_change"):
            assert_bits_equal(getattr(s, k), none_nan(m[k]), f"step {k}")
        assert_bits_equal(s.post_theta, m["post_impact"]["theta"], "step post theta")
        assert_bits_equal(s.post_dtheta, m["post_impact"]["dtheta"], "step post dtheta")
    (outcome,) = mcap_messages(d / "log.mcap", "/kneed/outcome")
    assert outcome["kind"] == r.outcome.kind == "walking"
    assert outcome["description"] == r.outcome.description
    assert outcome["rk4_steps"] == r.rk4_steps
    assert outcome["phase_final"] == r.phase_final
    assert outcome["steps"] == r.outcome.steps == len(r.steps)


def test_the_scenario_object_and_the_name_run_the_same(fig12: ecc.KneedSimResult) -> None:
    sc = ecc.KneedScenario.named("fig12")
    assert ecc.KneedScenario.names() == ["fig12"] and ecc.KNEED_NAMED == ("fig12",)
    # fig12's x0 is the section point [0.5, 1.0, 0.5] (knee straight and released).
    assert np.array_equal(sc.theta0, [-0.25, 0.25, 0.25]) and np.array_equal(sc.dtheta0, [1.0, 0.5, 0.5])
    own = ecc.KneedScenario(ecc.KneedModel(ecc.KneedParams.table2()), ecc.KneedEcc(5.0, 4.0), sc.theta0, sc.dtheta0,
                            ecc.SimConfig(duration=DURATION))
    by_path = ecc.simulate(Path("fig12"), duration=DURATION)  # as `ecc-sim run fig12` resolves its argument
    assert isinstance(by_path, ecc.KneedSimResult)
    for r in (sc.simulate(duration=DURATION), ecc.simulate(sc, duration=DURATION), ecc.simulate(own)):
        for k in ("t", "theta", "dtheta", "u", "E", "X_g", "R_n", "stance_foot", "phase"):
            assert_bits_equal(getattr(r, k), getattr(fig12, k), k)
        assert [e.t for e in r.events] == [e.t for e in fig12.events]
        assert r.outcome == fig12.outcome
    assert sc.with_param("lambda", 4.0).controller.lambda_ == 4.0
    assert sc.with_param("m_h", 9.0).params.m_h == 9.0
    # A compass scenario is still a compass run.
    assert isinstance(ecc.simulate("fig7", duration=0.5), ecc.SimResult)


def test_fixed_point_fig12_matches_the_cli(run_cli: Callable[..., Path]) -> None:
    d = run_cli("fixed-point", "fig12", "--quiet")
    out = (d / "stdout.txt").read_text()
    fp = ecc.fixed_point("fig12")
    assert isinstance(fp, ecc.FixedPoint)
    assert f"x*        = [{fp.x[0]:.6f}, {fp.x[1]:.6f}, {fp.x[2]:.6f}]" in out
    assert f"period    = {fp.period:.6f} s" in out
    assert f"length    = {fp.length:.6f} m" in out
    assert f"E+        = {fp.energy:.6f} J" in out
    assert f"|F(x*) - x*| = {fp.residual:.2e}" in out and f"Newton: {fp.iterations} iterations" in out
    for i, e in enumerate(fp.eigenvalues):
        assert f"|lambda{i + 1}| = {abs(e):.6f}" in out
    assert f"spectral radius {fp.spectral_radius:.4f}" in out
    assert fp.is_stable and fp.walking and "verdict: stable" in out
    # The post-impact state on the cycle: three angles, the new swing knee straight and released.
    assert fp.theta.shape == fp.dtheta.shape == (3,)
    assert fp.theta[2] == fp.theta[1] and fp.dtheta[2] == fp.dtheta[1]
    assert fp.theta[1] - fp.theta[0] == pytest.approx(fp.x[0], rel=1e-15)
    assert fp.energy == MODEL.energy(fp.theta, fp.dtheta)
    # A fixed point: one step from it comes back to it.
    r = ecc.simulate(ecc.KneedScenario.named("fig12").replace(theta0=fp.theta, dtheta0=fp.dtheta), max_steps=1)
    np.testing.assert_allclose(r.steps[0].post_theta, fp.theta, atol=1e-9)
    np.testing.assert_allclose(r.steps[0].post_dtheta, fp.dtheta, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Bad input


@pytest.mark.parametrize(
    ("kwargs", "field", "kind"),
    [({"m_h": -1.0}, "m_h", "not_positive"), ({"b3": NAN}, "b3", "non_finite"),
     ({"g": math.inf}, "g", "non_finite"), ({"phi": 0.5}, "phi", "out_of_range"), ({"a2": 0.0}, "a2", "not_positive")],
)
def test_invalid_params_name_the_field(kwargs: dict[str, float], field: str, kind: str) -> None:
    with pytest.raises(ecc.ParamError) as e:
        ecc.KneedParams(**kwargs)
    assert (e.value.field, e.value.kind) == (field, kind) and f"`{field}`" in str(e.value)
    with pytest.raises(ecc.ParamError, match=f"`{field}`"):
        ecc.KneedParams.table2().replace(**kwargs)


@pytest.mark.parametrize(("make", "field"), [
    (lambda: ecc.KneedEcc(NAN, 4.0), "lambda"), (lambda: ecc.KneedEcc(5.0, -1.0), "mu"),
    (lambda: ecc.simulate("fig12", h=-1e-3), "h"), (lambda: ecc.simulate("fig12", duration=NAN), "duration"),
])
def test_invalid_gains_and_settings_name_the_field(make: Callable[[], Any], field: str) -> None:
    with pytest.raises(ecc.ParamError) as e:
        make()
    assert e.value.field == field


@pytest.mark.parametrize(("param", "value", "field"), [("mu", -2.0, "controller.mu"), ("m3", 0.0, "model.m3")])
def test_with_param_refuses_a_bad_value_as_the_compass_does(param: str, value: float, field: str) -> None:
    """As `Scenario.with_param`: a `ScenarioError` on the scenario's field (ecc-sim's one
    `KneedScenario::with_param`, which scenario files and `ecc-sim sweep` use too)."""
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.KneedScenario.named("fig12").with_param(param, value)
    assert e.value.field == field
    with pytest.raises(ecc.ScenarioError, match=field):
        ecc.sweep("fig12", param, [5.0 if param == "mu" else 2.0, value])


def test_sweep_follows_the_kneed_cycle_over_lambda() -> None:
    """`ecc.sweep` on the kneed biped, as `ecc-sim sweep fig12`: the middle value is fig12's own
    lambda, so its row is `ecc.fixed_point("fig12")`; more energy per second walks faster."""
    sw = ecc.sweep("fig12", "lambda", [4.5, 5.0, 5.5])
    assert sw.ok.all() and all(e is None for e in sw.errors)
    fp = ecc.fixed_point("fig12")
    np.testing.assert_allclose(sw.x[1], fp.x, atol=1e-9)
    assert sw.period[1] == pytest.approx(fp.period, abs=1e-9)
    assert (sw.spectral_radius < 1.0).all()
    assert sw.speed[0] < sw.speed[1] < sw.speed[2], sw.speed


@pytest.mark.parametrize(("call", "field"), [
    (lambda: MODEL.mass_matrix([0.1, NAN, 0.2]), "theta2"),
    (lambda: MODEL.energy([[0.1, 0.2, 0.3], [0.1, 0.2, math.inf]], [0.0, 0.0, 0.0]), "theta3"),
    (lambda: MODEL.forward_dynamics([0.1, 0.2, 0.3], [0.0, NAN, 0.0], [0.0, 0.0]), "dtheta2"),
    (lambda: MODEL.forward_dynamics([0.1, 0.2, 0.3], [0.0, 0.0, 0.0], [NAN, 0.0]), "u1"),
    (lambda: MODEL.knee_strike([0.1, 0.2, 0.3], [0.0, 0.0, NAN]), "dtheta3"),
    (lambda: ecc.KneedEcc.fig12().compute(MODEL, [0.1, 0.2, 0.3], [NAN, 0.0, 0.0]), "dtheta1"),
    (lambda: ecc.KneedScenario(MODEL, ecc.KneedEcc.fig12(), [NAN, 0.2, 0.2], [1.0, 0.5, 0.5]), "theta1"),
    (lambda: ecc.KneedScenario.named("fig12").replace(dtheta0=[1.0, math.inf, 0.5]), "dtheta2"),
])
def test_non_finite_states_raise_state_error(call: Callable[[], Any], field: str) -> None:
    with pytest.raises(ecc.StateError) as e:
        call()
    assert e.value.field == field and f"`{field}`" in str(e.value)


def test_wrong_shapes_and_kinds_are_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"shape \(3,\) or \(n, 3\)"):
        MODEL.mass_matrix([0.1, 0.2])
    with pytest.raises(ValueError, match="one state"):
        ecc.KneedScenario(MODEL, ecc.KneedEcc.fig12(), [[0.1, 0.2, 0.2]] * 2, [1.0, 0.5, 0.5])
    with pytest.raises(ValueError, match="straight and rigid"):
        MODEL.heel_strike([-0.2, 0.2, 0.4], [1.0, 0.5, 0.5])
    with pytest.raises(ValueError, match=r"straight and rigid.*row 1"):
        MODEL.heel_strike_impulse([[-0.2, 0.2, 0.2], [-0.2, 0.2, 0.2]], [[1.0, 0.5, 0.5], [1.0, 0.5, 0.9]])
    with pytest.raises(TypeError, match="KneedScenario"):
        ecc.simulate(MODEL)  # type: ignore[call-overload]
    with pytest.raises(TypeError, match="takes no controller"):
        ecc.simulate("fig12", ecc.EccRatio(0.34, 10.0))  # type: ignore[call-overload]
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.KneedScenario.named("fig7")
    assert e.value.kind == "unknown"
    with pytest.raises(ecc.ScenarioError, match="no parameter `zeta`"):
        ecc.KneedScenario.named("fig12").with_param("zeta", 1.0)
    with pytest.raises(MemoryError, match="record_every"):
        ecc.simulate("fig12", duration=1e6, h=1e-5)
    with pytest.raises(ValueError, match="`warmup`"):
        ecc.fixed_point("fig12", warmup=10**6)


def test_a_fall_is_an_outcome_and_a_failed_fixed_point_a_poincare_error() -> None:
    # Far too little energy: the walker falls back before the heel strike.
    slow = ecc.KneedScenario.named("fig12").replace(dtheta0=[0.2, 0.1, 0.1])
    r = ecc.simulate(slow, duration=3.0)
    assert not r.outcome.is_walking and r.outcome.kind in ("fell", "out_of_sequence")
    assert r.outcome.reason is not None and r.outcome.t is not None
    with pytest.raises(ecc.PoincareError) as e:
        ecc.fixed_point(slow, None, [0.5, 0.2, 0.1], warmup=0)
    assert e.value.kind in ("no_return", "no_convergence", "timeout")
    if e.value.kind == "no_return":
        assert isinstance(e.value.outcome, ecc.KneedOutcome) and not e.value.outcome.is_walking


# ---------------------------------------------------------------------------------------------
# Ctrl-C and the GIL

CHILD = textwrap.dedent(
    """
    import sys, time
    import ecc
    calls = {
        "simulate": lambda: ecc.simulate("fig12", duration=2e4, record_every=0),
        "simulate_recorded": lambda: ecc.simulate("fig12", duration=5e3),
        "fixed_point": lambda: ecc.fixed_point("fig12", warmup=100000),
    }
    print("started", flush=True)
    t0 = time.perf_counter()
    try:
        calls[sys.argv[1]]()
    except KeyboardInterrupt:
        print(f"KeyboardInterrupt after {time.perf_counter() - t0:.3f} s at {time.time():.6f}", flush=True)
        sys.exit(0)
    print(f"completed after {time.perf_counter() - t0:.3f} s", flush=True)
    sys.exit(3)
    """
)


@pytest.mark.parametrize("call", ["simulate", "simulate_recorded", "fixed_point"])
def test_ctrl_c_interrupts_kneed_calls_promptly(call: str) -> None:
    p = subprocess.Popen([sys.executable, "-c", CHILD, call], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "started"
    time.sleep(0.5)  # well inside the call (each takes tens of seconds uninterrupted)
    sent = time.time()
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert "PanicException" not in stderr, stderr
    assert p.returncode == 0, f"{stdout}\n{stderr}"
    assert stdout.startswith("KeyboardInterrupt after"), stdout
    latency = float(stdout.split()[-1]) - sent
    print(f"{call}: KeyboardInterrupt {latency * 1e3:.1f} ms after SIGINT")
    assert float(stdout.split()[2]) < 10.0, stdout
    # 50 ms is the promise; the margin is for a loaded, shared machine (the interpreter's own
    # start of the handler and the pipe are in this figure too).
    assert latency < 0.5, f"{latency * 1e3:.1f} ms"


def test_python_runs_while_the_kneed_walker_simulates() -> None:
    done = threading.Event()
    ticks = 0

    def sim() -> None:
        ecc.simulate("fig12", duration=300.0, record_every=0)
        done.set()

    th = threading.Thread(target=sim)
    th.start()
    while not done.is_set():
        ticks += 1
        time.sleep(0)
    th.join()
    assert ticks > 100, f"the main thread ran {ticks} times during a simulation"
