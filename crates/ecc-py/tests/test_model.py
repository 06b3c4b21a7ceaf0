"""The model and the controllers through numpy: shapes in and out, batches equal to single rows,
and physical invariants of the Rust core seen from Python (energy conserved in a passive swing,
the two heel-strike maps agree, ECC's power equals lambda)."""

from __future__ import annotations

import copy
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ecc

TH = np.array([0.15, -0.2])
DTH = np.array([0.8, -0.4])


def test_params_presets_and_specs() -> None:
    t = ecc.CompassParams.table1()
    assert (t.m_h, t.m, t.a, t.b, t.l, t.g, t.phi) == (3.0, 0.4, 0.215, 0.465, 0.68, 9.81, 0.0)
    assert ecc.CompassParams() == t
    g = ecc.CompassParams.goswami()
    assert (g.m_h, g.m, g.a, g.b, g.l) == (10.0, 5.0, 0.5, 0.5, 1.0)
    specs = ecc.CompassParams.specs()
    assert [s.name for s in specs] == ["m_h", "m", "a", "b", "l", "g", "phi"]
    assert all(getattr(t, s.name) == s.default for s in specs)
    assert t.to_dict()["l"] == 0.68
    c = ecc.CompassParams(m_h=5.0, m=1.0, a=0.3, b=0.5)
    assert c.l == 0.8
    assert t.replace(a=0.3).l == 0.3 + 0.465
    assert t.with_slope(0.02).phi == 0.02
    assert pickle.loads(pickle.dumps(t)) == t
    assert "CompassParams(m_h=3.0" in repr(t)


def test_shapes_single_and_batch(model: ecc.CompassModel) -> None:
    assert model.mass_matrix(TH).shape == (2, 2)
    assert model.coriolis(TH, DTH).shape == (2, 2)
    assert model.gravity(TH).shape == (2,)
    assert isinstance(model.energy(TH, DTH), float)
    assert isinstance(model.is_heel_strike(TH, DTH), bool)
    n = 7
    rng = np.random.default_rng(1)
    th = rng.uniform(-0.3, 0.3, (n, 2))
    dth = rng.uniform(-1, 1, (n, 2))
    u = rng.uniform(-1, 1, (n, 2))
    assert model.mass_matrix(th).shape == (n, 2, 2)
    assert model.energy(th, dth).shape == (n,)
    assert model.forward_dynamics(th, dth, u).shape == (n, 2)
    assert model.is_heel_strike(th, dth).dtype == np.bool_
    # A batch is the rows one by one, exactly.
    for i in range(n):
        assert model.energy(th[i], dth[i]) == model.energy(th, dth)[i]
        np.testing.assert_array_equal(model.forward_dynamics(th[i], dth[i], u[i]), model.forward_dynamics(th, dth, u)[i])
        np.testing.assert_array_equal(model.mass_matrix(th[i]), model.mass_matrix(th)[i])
    # A single row broadcasts; lists and ints are accepted.
    np.testing.assert_array_equal(model.energy(th, DTH), model.energy(th, np.tile(DTH, (n, 1))))
    assert model.energy([0, 0], [1, 1]) == model.energy(np.zeros(2), np.ones(2))
    kin = model.kinematics(th)
    assert set(kin) == {"hip", "stance_mass", "swing_mass", "swing_foot", "com"}
    assert kin["hip"].shape == (n, 2)


def test_dynamics_consistency(model: ecc.CompassModel) -> None:
    u = np.array([0.3, -0.2])
    dd = model.forward_dynamics(TH, DTH, u)
    tau = model.inverse_dynamics(TH, DTH, dd)
    np.testing.assert_allclose(ecc.CompassModel.inputs_for_torque(tau), u, atol=1e-13)
    m = model.mass_matrix(TH)
    np.testing.assert_allclose(m, m.T)
    assert np.all(np.linalg.eigvalsh(m) > 0)
    np.testing.assert_allclose(
        model.bias(TH, DTH), model.coriolis(TH, DTH) @ DTH + model.gravity(TH), atol=1e-14
    )
    e = model.energy(TH, DTH)
    assert e == pytest.approx(model.kinetic_energy(TH, DTH) + model.potential_energy(TH), abs=1e-13)
    assert model.power(TH, DTH, u) == pytest.approx(DTH[0] * u[0] + (DTH[0] - DTH[1]) * u[1])
    p = model.params
    k = model.kinematics(TH)
    assert model.potential_energy(TH) == pytest.approx(
        p.g * (p.m_h * k["hip"][1] + p.m * k["stance_mass"][1] + p.m * k["swing_mass"][1]), abs=1e-12
    )


def test_passive_swing_conserves_energy(model: ecc.CompassModel) -> None:
    """Zero torque between impacts (level ground): E is constant to integration error."""
    r = ecc.simulate(model, ecc.Passive(), [-0.2, 0.2], [0.9, 0.8], duration=0.5)
    swing = r.step == 0
    assert np.ptp(r.E[swing]) < 1e-9
    np.testing.assert_allclose(model.energy(r.theta, r.dtheta), r.E, rtol=0, atol=1e-12)


def test_heel_strike_maps_agree(model: ecc.CompassModel) -> None:
    pre_t, pre_d = np.array([0.2, -0.2]), np.array([0.9, 0.8])
    a = model.heel_strike(pre_t, pre_d)
    b = model.heel_strike_impulse(pre_t, pre_d)
    np.testing.assert_array_equal(a.theta, [-0.2, 0.2])
    np.testing.assert_allclose(a.dtheta, b.dtheta, atol=1e-12)
    np.testing.assert_allclose(a.impulse, b.impulse, atol=1e-12)
    assert a.energy_change < 0
    assert a.energy_change == pytest.approx(b.energy_change, abs=1e-12)
    assert bool(a.trailing_foot_lifts_off)
    # Angular momentum about the new stance foot is conserved through the impact.
    foot = model.kinematics(pre_t)["swing_foot"]
    before = model.angular_momentum_about(pre_t, pre_d, foot)
    after = model.angular_momentum_about(a.theta, a.dtheta)
    assert after == pytest.approx(before, abs=1e-12)
    batch = model.heel_strike(np.tile(pre_t, (3, 1)), np.tile(pre_d, (3, 1)))
    assert batch.dtheta.shape == (3, 2) and batch.energy_change.shape == (3,)


def test_ground_reaction_and_zmp(model: ecc.CompassModel) -> None:
    u = np.array([0.2, 0.1])
    c = model.contact(TH, DTH, u)
    assert c.ddtheta is not None
    g = model.ground_reaction(TH, DTH, c.ddtheta)
    assert c.r_n == g.r_n and c.r_t == g.r_t
    assert c.r_n > 0
    assert c.zmp == ecc.zmp(u[0], c.r_n) == pytest.approx(-u[0] / c.r_n)
    assert np.isnan(ecc.zmp(0.1, -1.0))
    z = ecc.zmp(np.array([0.1, 0.2, 0.3]), np.array([30.0, 0.0, 40.0]))
    assert z.shape == (3,) and np.isnan(z[1]) and z[0] == pytest.approx(-0.1 / 30)
    assert ecc.zmp(0.1, 30.0, 0.05) == pytest.approx(-0.15 / 30)


def test_every_controller_is_constructible_and_callable(model: ecc.CompassModel) -> None:
    ctrls = [
        ecc.Passive(),
        ecc.VirtualGravity(0.05),
        ecc.EccRatio(0.34, 10.0),
        ecc.EnergyTracking(10.0, 10.0, 22.0),
        ecc.EnergyFeedback(0.34, 10.0, 1.0, 21.8575),
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05),
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05, ankle_rule="virtual_time", t_switch=0.1),
        ecc.EccZmp.fig5(),
        ecc.EccRatio(0.34, 10.0, limits=ecc.Limits(1.0, 1.0, 1e-3)),
    ]
    laws = {"passive", "virtual_gravity", "ecc_ratio", "energy_tracking", "energy_feedback", "ecc_zmp"}
    assert {c.law for c in ctrls} == laws
    x = ([-0.1, 0.1], [0.8, 0.5])
    for c in ctrls:
        assert isinstance(c, ecc.Controller)
        u = c(model, *x)
        assert u.shape == (2,) and np.all(np.isfinite(u))
        out = c.compute(model, *x, t=0.2)
        assert out.u.shape == (2,) and isinstance(out.status, int)
        assert ecc.status_text(out.status) in ("ok", "torque limited")
        batch = c.compute(model, np.tile(x[0], (4, 1)), np.tile(x[1], (4, 1)), t=np.linspace(0, 0.3, 4))
        assert batch.u.shape == (4, 2) and batch.status.dtype == np.uint8
        c2 = copy.deepcopy(c)
        assert type(c2) is type(c) and repr(c2) == repr(c)
    # The power input of ECC is lambda (Eq. 13).
    ecc_ratio = ctrls[2]
    assert isinstance(ecc_ratio, ecc.EccRatio)
    assert model.power(*x, ecc_ratio(model, *x)) == pytest.approx(0.34, abs=1e-12)
    assert ecc_ratio.lambda_ == 0.34 and ecc_ratio.mu == 10.0
    assert ecc_ratio.gains == {"lambda": 0.34, "mu": 10.0}
    # Virtual gravity is the model's virtual-gravity torques.
    np.testing.assert_array_equal(ctrls[1](model, *x), model.virtual_gravity_torques(x[0], 0.05))
    # Limits saturate.
    limited = ctrls[-1].compute(model, *x)
    assert limited.status & ecc.STATUS_TORQUE_LIMITED or np.all(np.abs(limited.u) <= 1.0)


def test_ecc_zmp_discrete_state(model: ecc.CompassModel) -> None:
    c = ecc.EccZmp.fig5()
    assert (c.lambda_, c.u_plus, c.u_minus, c.psi, c.ankle_rule, c.t_switch) == (0.07, 0.15, -0.05, 0.05, "power", None)
    th, dth = [-0.14, 0.14], [0.68, 0.62]
    c.begin_step(model, th, dth)
    assert (c.mode, c.mode_name) == (0, "ankle_negative")
    assert c(model, th, dth)[0] == -0.05
    s = c.switching_surfaces(model, th, dth)
    assert len(s) == 2 and all(v is not None for v in s)
    c.on_switch(model, th, dth, 1)
    assert c.mode_name == "hip" and c.eta != 0
    c.begin_step(model, th, dth)
    assert c.mode == 0
    assert c.poll_switches(model, [0.1, -0.1], [0.68, 0.62]) >= 1
    assert c.mode == 2
    # simulate copies the controller: the object passed in is unchanged by a run.
    c.begin_step(model, th, dth)
    ecc.simulate(model, c, th, dth, duration=1.0)
    assert c.mode == 0


def test_energy_feedback_reference() -> None:
    c = ecc.EnergyFeedback(0.34, 10.0, 2.0, 21.8575)
    assert c.reference_energy(0.5) == pytest.approx(21.8575 + 0.34 * 0.5)
    assert (c.mu, c.zeta, c.e0) == (10.0, 2.0, 21.8575)


def test_scenarios() -> None:
    assert ecc.Scenario.names() == list(ecc.NAMED) == ["fig3", "fig5", "fig6", "fig7", "fig9"]
    sc = ecc.Scenario.named("fig9")
    fb = sc.controller
    assert isinstance(fb, ecc.EnergyFeedback)
    assert fb.zeta == 1.0
    fb4 = sc.with_param("zeta", 4.0).controller
    assert isinstance(fb4, ecc.EnergyFeedback) and fb4.zeta == 4.0
    assert sc.with_param("m_h", 3.5).params.m_h == 3.5
    np.testing.assert_array_equal(sc.theta0, [-0.2, 0.2])
    assert sc.config.duration == 10.0
    s2 = sc.replace(config=ecc.SimConfig(duration=1.0), name="short")
    assert (s2.name, s2.config.duration) == ("short", 1.0)
    r = s2.simulate(max_steps=1)
    assert r.outcome.steps == 1 and len(r.steps) == 1


def test_sim_config() -> None:
    c = ecc.SimConfig()
    assert (c.h, c.duration, c.max_steps, c.record_every) == (1e-3, 10.0, None, 1)
    assert c.replace(max_steps=5).max_steps == 5
    cleared: dict[str, Any] = {**c.replace(max_steps=5).to_dict(), "max_steps": None}
    assert ecc.SimConfig(**cleared) == c
    r = ecc.simulate("fig7", duration=2.0, record_every=0)
    assert len(r) == 0 and len(r.steps) >= 2
    r10 = ecc.simulate("fig7", duration=2.0, record_every=10)
    r1 = ecc.simulate("fig7", duration=2.0)
    assert len(r10) < len(r1) / 5


def test_result_arrays_are_read_only() -> None:
    r = ecc.simulate("fig5", duration=2.0)
    assert r.theta.shape == (len(r), 2) and r.t.dtype == np.float64
    assert r.mode.dtype == np.uint8 and r.step.dtype == np.uint32
    with pytest.raises(ValueError):
        r.t[0] = 1.0
    table = r.step_table()
    assert table["period"].shape == (len(r.steps),)
    np.testing.assert_array_equal(table["period"], [s.period for s in r.steps])
    assert table["E_post"][0] == pytest.approx(
        ecc.CompassModel.table1().energy(r.steps[0].post_theta, r.steps[0].post_dtheta)
    )
    ev = r.events[0]
    assert ev.t > 0 and ev.pre_theta.shape == (2,)
    np.testing.assert_array_equal(r.theta_final, r.theta[-1])


def _every_controller() -> list[ecc.Controller]:
    return [
        ecc.Passive(),
        ecc.VirtualGravity(0.05),
        ecc.EccRatio(0.34, 10.0, limits=ecc.Limits(5.0, 6.0, 1e-3)),
        ecc.EnergyTracking(10.0, 10.0, 22.0),
        ecc.EnergyFeedback(0.34, 10.0, 1.0, 21.8575),
        ecc.EccZmp.fig5(),
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05, ankle_rule="virtual_time", t_switch=0.1),
    ]


def test_gains_are_the_scenario_files_names(tmp_path: Path) -> None:
    """`gains` names what a scenario file, `with_param` and the log's metadata name."""
    for c in _every_controller():
        toml = f'[controller]\nlaw = "{c.law}"\n' + "".join(f"{k} = {v!r}\n" for k, v in c.gains.items())
        if isinstance(c, ecc.EccZmp):
            toml += f'ankle_rule = "{c.ankle_rule}"\n'
        toml += "[initial]\ntheta = [-0.2, 0.2]\ndtheta = [0.9, 0.8]\n[sim]\nduration = 0.2\n"
        sc = ecc.Scenario.from_toml(toml, "g")
        assert sc.controller.gains == c.gains and repr(sc.controller) == repr(c), toml
        for k, v in c.gains.items():
            if k not in ("u1_max", "u2_max", "denom_min"):
                assert sc.with_param(k, v).controller.gains == c.gains, k
        log = tmp_path / f"{c.law}.mcap"
        ecc.simulate_to_file(sc, log)
        params = ecc.read_mcap(log).metadata["ecc.params"]
        for k, v in c.gains.items():
            assert params[k] == repr(v).removesuffix(".0"), (k, params)
    # The repr is the constructor call.
    for c in _every_controller():
        assert repr(eval(repr(c), vars(ecc))) == repr(c)


def test_virtual_gravity_phi_is_a_deprecated_spelling() -> None:
    c = ecc.VirtualGravity(0.05)
    assert c.phi_virtual == 0.05 and c.gains == {"phi_virtual": 0.05}
    assert repr(c) == "VirtualGravity(phi_virtual=0.05)"
    assert repr(ecc.VirtualGravity(phi_virtual=0.05)) == repr(c)
    with pytest.warns(DeprecationWarning, match="phi_virtual"):
        assert repr(ecc.VirtualGravity(phi=0.05)) == repr(c)
    with pytest.warns(DeprecationWarning, match="phi_virtual"):
        assert c.phi == 0.05
    with pytest.raises(TypeError, match="phi_virtual"):
        ecc.VirtualGravity()
    with pytest.raises(TypeError, match="not both"):
        ecc.VirtualGravity(0.05, phi=0.05)
