"""Bad inputs raise the right exceptions with useful messages; NaN in, error out; nothing panics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import ecc

NAN = math.nan


@pytest.mark.parametrize(
    ("kwargs", "field", "kind", "words"),
    [
        ({"m_h": -1.0}, "m_h", "not_positive", "greater than zero"),
        ({"m": 0.0}, "m", "not_positive", "greater than zero"),
        ({"b": NAN}, "b", "non_finite", "finite"),
        ({"g": math.inf}, "g", "non_finite", "finite"),
        ({"phi": 0.5}, "phi", "out_of_range", "[-0.35, 0.35]"),
        ({"l": 0.7}, "l", "length_mismatch", "a + b"),
    ],
)
def test_params_name_the_field(kwargs: dict[str, float], field: str, kind: str, words: str) -> None:
    with pytest.raises(ecc.ParamError) as e:
        ecc.CompassParams(**kwargs)
    assert isinstance(e.value, ValueError)
    assert (e.value.field, e.value.kind) == (field, kind)
    assert f"`{field}`" in str(e.value) and words in str(e.value)
    value = kwargs.get(field, 0.7)
    assert e.value.value == value or (math.isnan(value) and math.isnan(e.value.value))


def test_param_error_attributes() -> None:
    with pytest.raises(ecc.ParamError) as e:
        ecc.CompassParams.table1().with_slope(-0.4)
    assert e.value.range == (-0.35, 0.35)
    assert e.value.unit == "rad"
    with pytest.raises(ecc.ParamError, match="`a`"):
        ecc.CompassParams.table1().replace(a=-0.1)
    with pytest.raises(ecc.ParamError, match="`g`"):
        ecc.CompassModel.table1().with_gravity(0.0)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: ecc.EccRatio(NAN, 10.0), "lambda"),
        (lambda: ecc.EccRatio(0.34, -1.0), "mu"),
        (lambda: ecc.EnergyTracking(0.0, 10.0, 22.0), "lambda_etc"),
        (lambda: ecc.EnergyTracking(10.0, 10.0, math.inf), "e_star"),
        (lambda: ecc.EnergyFeedback(0.34, 10.0, -1.0, 21.8575), "zeta"),
        (lambda: ecc.EccZmp(0.07, -0.15, -0.05, 0.05), "u_plus"),
        (lambda: ecc.EccZmp(0.07, 0.15, 0.05, 0.05), "u_minus"),
        (lambda: ecc.EccZmp(0.07, 0.15, -0.05, 0.05, ankle_rule="virtual_time", t_switch=-1.0), "t_switch"),
        (lambda: ecc.VirtualGravity(1.0), "phi_virtual"),
        (lambda: ecc.Limits(u1_max=0.0), "u1_max"),
        (lambda: ecc.Limits(denom_min=NAN), "denom_min"),
        (lambda: ecc.SimConfig(h=1.0), "h"),
        (lambda: ecc.SimConfig(duration=-1.0), "duration"),
        (lambda: ecc.SimConfig(max_events_per_step=0), "max_events_per_step"),
        (lambda: ecc.SimConfig(friction=0.0), "friction"),
        (lambda: ecc.PoincareConfig(fd_step=0.5), "fd_step"),
        (lambda: ecc.PoincareConfig(max_iter=0), "max_iter"),
        (lambda: ecc.simulate("fig7", h=0.0), "h"),
        (lambda: ecc.simulate("fig7", duration=NAN), "duration"),
    ],
)
def test_gains_and_settings_name_the_field(make: object, field: str) -> None:
    with pytest.raises(ecc.ParamError) as e:
        make()  # type: ignore[operator]
    assert e.value.field == field
    assert f"`{field}`" in str(e.value)


def test_ecc_zmp_rule_arguments() -> None:
    with pytest.raises(ValueError, match="needs `t_switch`"):
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05, ankle_rule="virtual_time")
    with pytest.raises(ValueError, match="must be \"power\" or \"virtual_time\""):
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05, ankle_rule="sometimes")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="only used with"):
        ecc.EccZmp(0.07, 0.15, -0.05, 0.05, t_switch=0.1)


def test_nan_in_error_out(model: ecc.CompassModel) -> None:
    x = ([0.1, -0.1], [0.5, 0.2])
    for bad_theta in ([NAN, 0.1], [0.1, math.inf]):
        with pytest.raises(ecc.StateError) as e:
            model.energy(bad_theta, x[1])
        assert e.value.field == ("theta1" if math.isnan(bad_theta[0]) else "theta2")
        assert e.value.index is None
        assert "not a finite number" in str(e.value)
    with pytest.raises(ecc.StateError, match="dtheta2"):
        model.mass_matrix([0.0, 0.0]) if False else model.coriolis(x[0], [0.0, NAN])
    with pytest.raises(ecc.StateError, match="u1"):
        model.forward_dynamics(*x, [NAN, 0.0])
    with pytest.raises(ecc.StateError, match="ddtheta2"):
        model.ground_reaction(*x, [0.0, NAN])
    batch = np.zeros((5, 2))
    batch[3, 1] = NAN
    with pytest.raises(ecc.StateError) as e:
        model.energy(batch, np.zeros((5, 2)))
    assert (e.value.field, e.value.index) == ("theta2", 3)
    assert "row 3" in str(e.value)
    ctrl = ecc.EccRatio(0.34, 10.0)
    with pytest.raises(ecc.StateError, match="dtheta1"):
        ctrl(model, x[0], [NAN, 0.1])
    with pytest.raises(ecc.StateError, match="`t`"):
        ctrl.compute(model, *x, t=NAN)
    with pytest.raises(ecc.StateError, match="`u1`"):
        ecc.zmp(NAN, 30.0)
    with pytest.raises(ecc.StateError, match="theta1"):
        ecc.simulate(model, ctrl, [NAN, 0.2], [0.9, 0.8])
    with pytest.raises(ecc.StateError, match="dtheta2"):
        ecc.Scenario.named("fig7").replace(dtheta0=[0.9, NAN])
    with pytest.raises(ecc.StateError, match=r"j\[1, 2\]"):
        ecc.spectrum([[1.0, 0.0, 0.0], [0.0, 1.0, NAN], [0.0, 0.0, 1.0]])
    with pytest.raises(ecc.StateError, match="values"):
        ecc.sweep("fig9", "zeta", [0.0, NAN])


def test_wrong_shapes(model: ecc.CompassModel) -> None:
    with pytest.raises(ValueError, match=r"`theta` must have shape \(2,\) or \(n, 2\), not \(3,\)"):
        model.energy([0.1, 0.2, 0.3], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"not \(2, 2, 2\)"):
        model.gravity(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="different numbers of rows"):
        model.energy(np.zeros((4, 2)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="one state"):
        ecc.EccZmp.fig5().begin_step(model, np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"shape \(3, 3\)"):
        ecc.spectrum(np.eye(2))
    with pytest.raises(ValueError):
        model.energy(["a", "b"], [0.0, 0.0])
    with pytest.raises(ValueError, match="surfaces 0..2"):
        ecc.EccZmp.fig5().on_switch(model, [0.0, 0.0], [1.0, 0.5], 5)


def test_wrong_types_and_missing_arguments(model: ecc.CompassModel) -> None:
    with pytest.raises(TypeError, match="a controller and the initial state are needed"):
        ecc.simulate(model)
    with pytest.raises(TypeError, match="takes no controller"):
        ecc.simulate("fig7", ecc.Passive())
    with pytest.raises(TypeError, match="not int"):
        ecc.simulate(42)  # type: ignore[call-overload]
    with pytest.raises(TypeError):
        ecc.simulate(model, "ecc_ratio", [0, 0], [0, 0])  # type: ignore[call-overload]
    with pytest.raises(TypeError):
        ecc.Controller()  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="a controller and a guess"):
        ecc.fixed_point(model, ecc.Passive())


def test_scenario_errors(tmp_path: Path) -> None:
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.simulate("fig42")
    assert (e.value.kind, e.value.field) == ("unknown", None)
    assert "fig3, fig5, fig6, fig7, fig9" in str(e.value)
    with pytest.raises(ecc.ScenarioError, match="unknown scenario"):
        ecc.Scenario.named("walk")

    bad_key = tmp_path / "bad_key.toml"
    bad_key.write_text('[controller]\nlaw = "passive"\ncolour = 1\n[initial]\ntheta = [0, 0]\ndtheta = [1, 1]\n')
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.simulate(bad_key)
    assert e.value.kind == "parse" and "colour" in str(e.value)

    bad_value = tmp_path / "bad_value.toml"
    bad_value.write_text('[model]\nm_h = -3.0\n[controller]\nlaw = "passive"\n[initial]\ntheta = [0, 0]\ndtheta = [1, 1]\n')
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.Scenario.load(bad_value)
    assert (e.value.kind, e.value.field) == ("invalid", "model.m_h")
    assert isinstance(e.value, ValueError)

    with pytest.raises(ecc.ScenarioError) as e:
        ecc.Scenario.from_toml('[controller]\nlaw = "ecc_ratio"\nlambda = 0.3\n[initial]\ntheta = [0, 0]\ndtheta = [1, 1]\n')
    assert e.value.field == "controller.mu"

    with pytest.raises(OSError, match="cannot read"):
        ecc.simulate(tmp_path / "missing.toml")
    with pytest.raises(ecc.ScenarioError) as e:
        ecc.Scenario.named("fig7").with_param("zeta", 1.0)
    assert e.value.field == "controller.zeta"
    with pytest.raises(ecc.ScenarioError, match="controller.mu"):
        ecc.sweep("fig7", "mu", [1.0, -1.0])


def test_poincare_errors(model: ecc.CompassModel) -> None:
    # A walker far too slow to step: it falls back before the next heel strike.
    with pytest.raises(ecc.PoincareError) as e:
        ecc.return_map(model, ecc.Passive(), [0.4, 0.05, 0.0])
    assert e.value.kind == "no_return"
    assert isinstance(e.value.outcome, ecc.Outcome) and e.value.outcome.kind == "fell"
    assert "no return to the section" in str(e.value)
    with pytest.raises(ecc.PoincareError) as e:
        ecc.fixed_point(model, ecc.Passive(), [0.4, 0.05, 0.0])
    assert e.value.kind == "no_return"
    with pytest.raises(ecc.ParamError, match="`d`"):
        ecc.jacobian(model, ecc.Passive(), [0.4, 1.0, 0.8], d=0.0)


def test_log_errors(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="missing.mcap"):
        ecc.read_mcap(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not an MCAP file at all" * 10)
    with pytest.raises(ecc.LogError, match="reading MCAP failed"):
        ecc.read_mcap(junk)
    assert issubclass(ecc.LogError, OSError)
    r = ecc.simulate("fig7", duration=0.5)
    with pytest.raises(FileNotFoundError):
        r.write_mcap(tmp_path / "no" / "such" / "dir" / "x.mcap")
    with pytest.raises(ValueError, match="file name"):
        r.write_mcap(tmp_path / "..")
    with pytest.raises(TypeError, match="str or os.PathLike"):
        ecc.read_mcap(3.5)  # type: ignore[arg-type]


def test_a_fall_is_a_result_not_an_exception(model: ecc.CompassModel) -> None:
    r = ecc.simulate(model, ecc.Passive(), [-0.2, 0.2], [0.3, 0.0])
    assert r.outcome.kind == "fell" and not r.outcome.is_walking
    assert r.outcome.reason in {"backward", "hip_too_low", "stance_foot_lift_off", "no_lift_off_at_impact"}
    assert r.outcome.t is not None and r.outcome.t > 0
    assert str(r.outcome).startswith("fell at t =")


def test_a_run_too_large_to_record_raises_memory_error() -> None:
    # 1e9 samples would need ~110 GiB: refused before anything is allocated (no abort).
    with pytest.raises(MemoryError, match="record_every"):
        ecc.simulate("fig7", duration=1e6)
