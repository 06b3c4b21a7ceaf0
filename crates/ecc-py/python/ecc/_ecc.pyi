"""Type stubs of the compiled module ``ecc._ecc`` (checked against it by mypy's stubtest).

States are ``theta`` (rad) and ``dtheta`` (rad/s) of shape ``(2,)`` for one state or ``(n, 2)``
for a batch; a function of one state returns a float or an array of shape ``(2,)`` / ``(2, 2)``,
of a batch arrays with a leading dimension ``n``.
"""

import os
from typing import Any, Literal, Optional, TypedDict, Union, final, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from typing_extensions import disjoint_base

_F = NDArray[np.float64]
# A float (bool) for one state, an array for a batch: the shape of the input decides, so the
# static type is left open.
_FloatOrArray = Any
_BoolOrArray = Any
_Path = Union[str, "os.PathLike[str]"]
_ScenarioLike = Union["Scenario", str, "os.PathLike[str]"]
_KneedScenarioLike = Union["KneedScenario", Literal["fig12"]]

__all__ = [
    "basin",
    "bifurcation",
    "bifurcation_chunks",
    "cycle",
    "design_map",
    "locate_doublings",
    "markov_estimate",
    "markov_mfpt",
    "markov_plan",
    "markov_rows",
    "mfpt",
    "mfpt_estimate",
    "CompassModel",
    "CompassParams",
    "ControlOutput",
    "Controller",
    "EccRatio",
    "EccZmp",
    "EnergyFeedback",
    "EnergyTracking",
    "FixedPoint",
    "GroundReaction",
    "HeelStrike",
    "KNEED_NAMED",
    "KneeStrike",
    "KneedEcc",
    "KneedEvent",
    "KneedHeelStrike",
    "KneedModel",
    "KneedOutcome",
    "KneedParams",
    "KneedScenario",
    "KneedSimResult",
    "KneedStepSummary",
    "Limits",
    "LogError",
    "MapReturn",
    "McapLog",
    "NAMED",
    "Outcome",
    "ParamError",
    "ParamSpec",
    "Passive",
    "PoincareConfig",
    "PoincareError",
    "STATUS_DENOMINATOR_SATURATED",
    "STATUS_NON_FINITE_OUTPUT",
    "STATUS_NON_FINITE_STATE",
    "STATUS_TORQUE_LIMITED",
    "Scenario",
    "ScenarioError",
    "SimConfig",
    "SimResult",
    "StateError",
    "StepEvent",
    "StepSummary",
    "Sweep",
    "VirtualGravity",
    "__version__",
    "_native_simulate_times",
    "fixed_point",
    "jacobian",
    "read_mcap",
    "return_map",
    "section_of",
    "simulate",
    "simulate_to_file",
    "spectrum",
    "state_from_section",
    "status_text",
    "sweep",
    "write_file",
    "write_mcap",
    "zmp",
]

__version__: str
NAMED: tuple[str, ...]
KNEED_NAMED: tuple[str, ...]
STATUS_DENOMINATOR_SATURATED: int
STATUS_TORQUE_LIMITED: int
STATUS_NON_FINITE_STATE: int
STATUS_NON_FINITE_OUTPUT: int

# ---------------------------------------------------------------------------------------------
# Exceptions

class ParamError(ValueError):
    """An invalid parameter, gain or setting; ``field`` names it."""

    field: str
    kind: str
    value: float
    range: tuple[float, float]
    unit: str

class StateError(ValueError):
    """A NaN or infinite entry in a state or input; ``field`` names it, ``index`` its row."""

    field: str
    index: Optional[int]

class ScenarioError(ValueError):
    """A scenario that cannot be loaded: ``kind`` is ``unknown``, ``parse`` or ``invalid``."""

    kind: str
    field: Optional[str]

class PoincareError(RuntimeError):
    """The return map failed: ``kind`` is ``no_return``, ``timeout`` or ``no_convergence``."""

    kind: str
    residual: Optional[float]
    outcome: Optional[Outcome]

class LogError(OSError):
    """An MCAP log could not be written or read."""

# ---------------------------------------------------------------------------------------------
# Parameters and model

@final
class ParamSpec:
    @property
    def name(self) -> str: ...
    @property
    def unit(self) -> str: ...
    @property
    def default(self) -> float: ...
    @property
    def min(self) -> float: ...
    @property
    def max(self) -> float: ...
    @property
    def doc(self) -> str: ...

@final
class CompassParams:
    def __new__(
        cls,
        m_h: float = 3.0,
        m: float = 0.4,
        a: float = 0.215,
        b: float = 0.465,
        l: Optional[float] = None,
        g: float = 9.81,
        phi: float = 0.0,
    ) -> CompassParams: ...
    @staticmethod
    def table1() -> CompassParams: ...
    @staticmethod
    def goswami() -> CompassParams: ...
    @staticmethod
    def specs() -> list[ParamSpec]: ...
    def with_slope(self, phi: float) -> CompassParams: ...
    def replace(
        self,
        *,
        m_h: Optional[float] = None,
        m: Optional[float] = None,
        a: Optional[float] = None,
        b: Optional[float] = None,
        l: Optional[float] = None,
        g: Optional[float] = None,
        phi: Optional[float] = None,
    ) -> CompassParams: ...
    def to_dict(self) -> dict[str, float]: ...
    def __reduce__(self) -> tuple[type[CompassParams], tuple[float, float, float, float, float, float, float]]: ...
    @property
    def m_h(self) -> float: ...
    @property
    def m(self) -> float: ...
    @property
    def a(self) -> float: ...
    @property
    def b(self) -> float: ...
    @property
    def l(self) -> float: ...
    @property
    def g(self) -> float: ...
    @property
    def phi(self) -> float: ...

@final
class HeelStrike:
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def impulse(self) -> _F: ...
    @property
    def energy_change(self) -> _FloatOrArray: ...
    @property
    def trailing_foot_velocity(self) -> _F: ...
    @property
    def trailing_foot_lifts_off(self) -> _BoolOrArray: ...

@final
class GroundReaction:
    @property
    def world(self) -> _F: ...
    @property
    def r_t(self) -> _FloatOrArray: ...
    @property
    def r_n(self) -> _FloatOrArray: ...
    @property
    def ddtheta(self) -> Optional[_F]: ...
    @property
    def zmp(self) -> _FloatOrArray: ...

@final
class CompassModel:
    def __new__(cls, params: Optional[CompassParams] = None) -> CompassModel: ...
    @staticmethod
    def table1() -> CompassModel: ...
    @staticmethod
    def goswami() -> CompassModel: ...
    @property
    def params(self) -> CompassParams: ...
    @property
    def k(self) -> float: ...
    @property
    def total_mass(self) -> float: ...
    def with_gravity(self, g: float) -> CompassModel: ...
    def mass_matrix(self, theta: ArrayLike) -> _F: ...
    def coriolis(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    def gravity(self, theta: ArrayLike) -> _F: ...
    def bias(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    def forward_dynamics(self, theta: ArrayLike, dtheta: ArrayLike, u: ArrayLike) -> _F: ...
    def inverse_dynamics(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> _F: ...
    @staticmethod
    def inputs_for_torque(tau: ArrayLike) -> _F: ...
    def kinetic_energy(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def potential_energy(self, theta: ArrayLike) -> _FloatOrArray: ...
    def energy(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def virtual_potential_energy(self, theta: ArrayLike) -> _FloatOrArray: ...
    def virtual_energy(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def power(self, theta: ArrayLike, dtheta: ArrayLike, u: ArrayLike) -> _FloatOrArray: ...
    def horizontal_gravity_torques(self, theta: ArrayLike, g_x: float) -> _F: ...
    def virtual_gravity_torques(self, theta: ArrayLike, phi: float) -> _F: ...
    def kinematics(self, theta: ArrayLike) -> dict[str, _F]: ...
    def velocities(self, theta: ArrayLike, dtheta: ArrayLike) -> dict[str, _F]: ...
    def accelerations(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> dict[str, _F]: ...
    def linear_momentum(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    def angular_momentum_about(
        self, theta: ArrayLike, dtheta: ArrayLike, p: Optional[ArrayLike] = None
    ) -> _FloatOrArray: ...
    def swing_foot_clearance(self, theta: ArrayLike) -> _FloatOrArray: ...
    def heel_strike_guard(self, theta: ArrayLike) -> _FloatOrArray: ...
    def is_heel_strike(self, theta: ArrayLike, dtheta: ArrayLike) -> _BoolOrArray: ...
    def heel_strike(self, theta: ArrayLike, dtheta: ArrayLike) -> HeelStrike: ...
    def heel_strike_impulse(self, theta: ArrayLike, dtheta: ArrayLike) -> HeelStrike: ...
    def ground_reaction(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> GroundReaction: ...
    def contact(self, theta: ArrayLike, dtheta: ArrayLike, u: ArrayLike) -> GroundReaction: ...

def zmp(u1: ArrayLike, r_n: ArrayLike, u_rm: Optional[ArrayLike] = None) -> _FloatOrArray: ...

# ---------------------------------------------------------------------------------------------
# Controllers

def status_text(bits: int) -> str: ...
@final
class Limits:
    def __new__(cls, u1_max: float = 100.0, u2_max: float = 100.0, denom_min: float = 1e-6) -> Limits: ...
    @property
    def u1_max(self) -> float: ...
    @property
    def u2_max(self) -> float: ...
    @property
    def denom_min(self) -> float: ...

@final
class ControlOutput:
    @property
    def u(self) -> _F: ...
    @property
    def status(self) -> Any: ...

@disjoint_base
class Controller:
    @property
    def law(self) -> str: ...
    @property
    def limits(self) -> Limits: ...
    @property
    def gains(self) -> dict[str, float]: ...
    @property
    def mode(self) -> int: ...
    def compute(
        self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, t: Optional[ArrayLike] = None
    ) -> ControlOutput: ...
    def __call__(
        self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, t: Optional[ArrayLike] = None
    ) -> _F: ...
    def begin_step(self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, t: float = 0.0) -> None: ...
    def switching_surfaces(
        self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, t: float = 0.0
    ) -> list[Optional[float]]: ...
    def on_switch(
        self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, which: int, t: float = 0.0
    ) -> None: ...
    def poll_switches(self, model: CompassModel, theta: ArrayLike, dtheta: ArrayLike, t: float = 0.0) -> int: ...
    def copy(self) -> Controller: ...
    def __copy__(self) -> Controller: ...
    def __deepcopy__(self, _memo: Any) -> Controller: ...

@final
class Passive(Controller):
    def __new__(cls) -> Passive: ...

@final
class VirtualGravity(Controller):
    # `phi` (keyword and property) is the deprecated spelling of `phi_virtual`: it warns.
    def __new__(
        cls, phi_virtual: Optional[float] = None, *, phi: Optional[float] = None, limits: Optional[Limits] = None
    ) -> VirtualGravity: ...
    @property
    def phi_virtual(self) -> float: ...
    @property
    def phi(self) -> float: ...

@final
class EccRatio(Controller):
    def __new__(cls, lambda_: float, mu: float, *, limits: Optional[Limits] = None) -> EccRatio: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def mu(self) -> float: ...

@final
class EnergyTracking(Controller):
    def __new__(cls, lambda_etc: float, mu: float, e_star: float, *, limits: Optional[Limits] = None) -> EnergyTracking: ...
    @property
    def lambda_etc(self) -> float: ...
    @property
    def mu(self) -> float: ...
    @property
    def e_star(self) -> float: ...

@final
class EnergyFeedback(Controller):
    def __new__(
        cls, lambda_: float, mu: float, zeta: float, e0: float, *, limits: Optional[Limits] = None
    ) -> EnergyFeedback: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def mu(self) -> float: ...
    @property
    def zeta(self) -> float: ...
    @property
    def e0(self) -> float: ...
    def reference_energy(self, t: float) -> float: ...

@final
class EccZmp(Controller):
    def __new__(
        cls,
        lambda_: float,
        u_plus: float,
        u_minus: float,
        psi: float,
        *,
        ankle_rule: Literal["power", "virtual_time"] = "power",
        t_switch: Optional[float] = None,
        limits: Optional[Limits] = None,
    ) -> EccZmp: ...
    @staticmethod
    def fig5() -> EccZmp: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def u_plus(self) -> float: ...
    @property
    def u_minus(self) -> float: ...
    @property
    def psi(self) -> float: ...
    @property
    def ankle_rule(self) -> str: ...
    @property
    def t_switch(self) -> Optional[float]: ...
    @property
    def eta(self) -> float: ...
    @property
    def mode_name(self) -> str: ...

# ---------------------------------------------------------------------------------------------
# Simulation

@final
class SimConfig:
    def __new__(
        cls,
        *,
        h: float = 1e-3,
        duration: float = 10.0,
        max_steps: Optional[int] = None,
        record_every: int = 1,
        event_tol: float = 1e-13,
        max_events_per_step: int = 8,
        hip_height_min: float = 0.5,
        fall_backward: bool = True,
        lift_off: bool = True,
        friction: Optional[float] = None,
        impact_lift_off: bool = True,
    ) -> SimConfig: ...
    def replace(
        self,
        *,
        h: Optional[float] = None,
        duration: Optional[float] = None,
        max_steps: Optional[int] = None,
        record_every: Optional[int] = None,
        event_tol: Optional[float] = None,
        max_events_per_step: Optional[int] = None,
        hip_height_min: Optional[float] = None,
        fall_backward: Optional[bool] = None,
        lift_off: Optional[bool] = None,
        friction: Optional[float] = None,
        impact_lift_off: Optional[bool] = None,
    ) -> SimConfig: ...
    def to_dict(self) -> dict[str, Any]: ...
    @property
    def h(self) -> float: ...
    @property
    def duration(self) -> float: ...
    @property
    def max_steps(self) -> Optional[int]: ...
    @property
    def record_every(self) -> int: ...
    @property
    def event_tol(self) -> float: ...
    @property
    def max_events_per_step(self) -> int: ...
    @property
    def hip_height_min(self) -> float: ...
    @property
    def fall_backward(self) -> bool: ...
    @property
    def lift_off(self) -> bool: ...
    @property
    def friction(self) -> Optional[float]: ...
    @property
    def impact_lift_off(self) -> bool: ...

@final
class Scenario:
    def __new__(
        cls,
        model: CompassModel,
        controller: Controller,
        theta0: ArrayLike,
        dtheta0: ArrayLike,
        config: Optional[SimConfig] = None,
        *,
        name: str = "scenario",
        description: str = "",
    ) -> Scenario: ...
    @staticmethod
    def names() -> list[str]: ...
    @staticmethod
    def named(name: str) -> Scenario: ...
    @staticmethod
    def load(name_or_path: _Path) -> Scenario: ...
    @staticmethod
    def from_toml(text: str, default_name: str = "scenario") -> Scenario: ...
    def with_param(self, name: str, value: float) -> Scenario: ...
    def replace(
        self,
        *,
        model: Optional[CompassModel] = None,
        controller: Optional[Controller] = None,
        theta0: Optional[ArrayLike] = None,
        dtheta0: Optional[ArrayLike] = None,
        config: Optional[SimConfig] = None,
        name: Optional[str] = None,
        description: Optional[str] = None,
    ) -> Scenario: ...
    def simulate(
        self,
        *,
        config: Optional[SimConfig] = None,
        duration: Optional[float] = None,
        h: Optional[float] = None,
        max_steps: Optional[int] = None,
        record_every: Optional[int] = None,
    ) -> SimResult: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def model(self) -> CompassModel: ...
    @property
    def params(self) -> CompassParams: ...
    @property
    def controller(self) -> Controller: ...
    @property
    def theta0(self) -> _F: ...
    @property
    def dtheta0(self) -> _F: ...
    @property
    def config(self) -> SimConfig: ...

@final
class Outcome:
    @property
    def kind(self) -> str: ...
    @property
    def is_walking(self) -> bool: ...
    @property
    def steps(self) -> Optional[int]: ...
    @property
    def t(self) -> Optional[float]: ...
    @property
    def reason(self) -> Optional[str]: ...
    @property
    def description(self) -> str: ...

@final
class StepEvent:
    @property
    def t(self) -> float: ...
    @property
    def kind(self) -> str: ...
    @property
    def surface(self) -> Optional[int]: ...
    @property
    def step(self) -> int: ...
    @property
    def pre_theta(self) -> _F: ...
    @property
    def pre_dtheta(self) -> _F: ...
    @property
    def post_theta(self) -> _F: ...
    @property
    def post_dtheta(self) -> _F: ...
    @property
    def energy_change(self) -> float: ...
    @property
    def impulse(self) -> _F: ...

@final
class StepSummary:
    @property
    def index(self) -> int: ...
    @property
    def t_start(self) -> float: ...
    @property
    def period(self) -> float: ...
    @property
    def length(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def energy_input(self) -> float: ...
    @property
    def actuator_work(self) -> float: ...
    @property
    def cost_of_transport(self) -> float: ...
    @property
    def max_abs_u1(self) -> float: ...
    @property
    def max_abs_u2(self) -> float: ...
    @property
    def zmp_range(self) -> tuple[float, float]: ...
    @property
    def post_theta(self) -> _F: ...
    @property
    def post_dtheta(self) -> _F: ...

@final
class SimResult:
    def __len__(self) -> int: ...
    @property
    def t(self) -> _F: ...
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def u(self) -> _F: ...
    @property
    def E(self) -> _F: ...
    @property
    def E_phi(self) -> _F: ...
    @property
    def zmp(self) -> _F: ...
    @property
    def R_n(self) -> _F: ...
    @property
    def R_t(self) -> _F: ...
    @property
    def mode(self) -> NDArray[np.uint8]: ...
    @property
    def status(self) -> NDArray[np.uint8]: ...
    @property
    def step(self) -> NDArray[np.uint32]: ...
    @property
    def stance_foot(self) -> _F: ...
    @property
    def events(self) -> tuple[StepEvent, ...]: ...
    @property
    def steps(self) -> tuple[StepSummary, ...]: ...
    @property
    def outcome(self) -> Outcome: ...
    @property
    def t_final(self) -> float: ...
    @property
    def rk4_steps(self) -> int: ...
    @property
    def theta_final(self) -> _F: ...
    @property
    def dtheta_final(self) -> _F: ...
    @property
    def scenario(self) -> Scenario: ...
    def step_table(self) -> dict[str, NDArray[Any]]: ...
    def write_mcap(
        self,
        path: _Path,
        *,
        name: Optional[str] = None,
        params: Optional[dict[str, Any]] = None,
        scene_every: int = 10,
        compress: bool = True,
    ) -> None: ...

@overload
def simulate(  # type: ignore[overload-overlap]
    scenario: _KneedScenarioLike,
    controller: None = None,
    theta0: None = None,
    dtheta0: None = None,
    /,
    *,
    config: Optional[SimConfig] = None,
    duration: Optional[float] = None,
    h: Optional[float] = None,
    max_steps: Optional[int] = None,
    record_every: Optional[int] = None,
) -> KneedSimResult: ...
@overload
def simulate(
    scenario_or_model: Union[_ScenarioLike, CompassModel],
    controller: Optional[Controller] = None,
    theta0: Optional[ArrayLike] = None,
    dtheta0: Optional[ArrayLike] = None,
    /,
    *,
    config: Optional[SimConfig] = None,
    duration: Optional[float] = None,
    h: Optional[float] = None,
    max_steps: Optional[int] = None,
    record_every: Optional[int] = None,
) -> SimResult: ...

def _native_simulate_times(scenario: Scenario, repeat: int) -> list[float]: ...

# ---------------------------------------------------------------------------------------------
# Poincaré analysis

@final
class PoincareConfig:
    def __new__(
        cls, sim: Optional[SimConfig] = None, *, fd_step: float = 1e-6, tol: float = 1e-11, max_iter: int = 30
    ) -> PoincareConfig: ...
    @property
    def sim(self) -> SimConfig: ...
    @property
    def fd_step(self) -> float: ...
    @property
    def tol(self) -> float: ...
    @property
    def max_iter(self) -> int: ...

@final
class FixedPoint:
    @property
    def x(self) -> _F: ...
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def energy(self) -> float: ...
    @property
    def residual(self) -> float: ...
    @property
    def iterations(self) -> int: ...
    @property
    def period(self) -> float: ...
    @property
    def length(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def jacobian(self) -> _F: ...
    @property
    def eigenvalues(self) -> NDArray[np.complex128]: ...
    @property
    def singular_values(self) -> _F: ...
    @property
    def fd_step(self) -> float: ...
    @property
    def spectral_radius(self) -> float: ...
    @property
    def max_singular_value(self) -> float: ...
    @property
    def is_stable(self) -> bool: ...
    @property
    def walking(self) -> bool: ...
    @property
    def walking_reason(self) -> Optional[str]: ...
    def walking_verdict(
        self, *, min_step_length: float = 0.01, min_speed: float = 0.01
    ) -> tuple[bool, Optional[str]]: ...

@final
class MapReturn:
    @property
    def x_next(self) -> _F: ...
    @property
    def period(self) -> float: ...
    @property
    def length(self) -> float: ...

@final
class Sweep:
    def __len__(self) -> int: ...
    @property
    def param(self) -> str: ...
    @property
    def values(self) -> _F: ...
    @property
    def ok(self) -> NDArray[np.bool_]: ...
    @property
    def x(self) -> _F: ...
    @property
    def period(self) -> _F: ...
    @property
    def length(self) -> _F: ...
    @property
    def speed(self) -> _F: ...
    @property
    def energy(self) -> _F: ...
    @property
    def spectral_radius(self) -> _F: ...
    @property
    def max_singular_value(self) -> _F: ...
    @property
    def eigenvalues(self) -> NDArray[np.complex128]: ...
    @property
    def singular_values(self) -> _F: ...
    @property
    def errors(self) -> tuple[Optional[str], ...]: ...

def return_map(
    model: CompassModel, controller: Controller, x: ArrayLike, /, *, config: Optional[SimConfig] = None
) -> MapReturn: ...
def jacobian(
    model: CompassModel,
    controller: Controller,
    x: ArrayLike,
    /,
    *,
    d: float = 1e-6,
    config: Optional[SimConfig] = None,
) -> _F: ...
def fixed_point(
    scenario_or_model: Union[_ScenarioLike, CompassModel, KneedScenario],
    controller: Optional[Controller] = None,
    guess: Optional[ArrayLike] = None,
    /,
    *,
    warmup: int = 10,
    config: Optional[PoincareConfig] = None,
) -> FixedPoint: ...
def spectrum(j: ArrayLike) -> tuple[NDArray[np.complex128], _F]: ...
def section_of(theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
def state_from_section(model: CompassModel, x: ArrayLike) -> tuple[_F, _F]: ...
def sweep(
    scenario: Union[_ScenarioLike, KneedScenario],
    param: str,
    values: ArrayLike,
    /,
    *,
    warmup: int = 10,
    config: Optional[PoincareConfig] = None,
) -> Sweep: ...

# ---------------------------------------------------------------------------------------------
# The kneed biped (§6): states of shape (3,) or (n, 3), theta = [stance leg, swing thigh, swing shank]

@final
class KneedParams:
    def __new__(
        cls,
        m_h: float = 10.0,
        m2: float = 3.0,
        m3: float = 2.0,
        a2: float = 0.2,
        b2: float = 0.3,
        a3: float = 0.25,
        b3: float = 0.25,
        g: float = 9.81,
        phi: float = 0.0,
    ) -> KneedParams: ...
    @staticmethod
    def table2() -> KneedParams: ...
    @staticmethod
    def specs() -> list[ParamSpec]: ...
    def with_slope(self, phi: float) -> KneedParams: ...
    def replace(
        self,
        *,
        m_h: Optional[float] = None,
        m2: Optional[float] = None,
        m3: Optional[float] = None,
        a2: Optional[float] = None,
        b2: Optional[float] = None,
        a3: Optional[float] = None,
        b3: Optional[float] = None,
        g: Optional[float] = None,
        phi: Optional[float] = None,
    ) -> KneedParams: ...
    def to_dict(self) -> dict[str, float]: ...
    def __reduce__(
        self,
    ) -> tuple[type[KneedParams], tuple[float, float, float, float, float, float, float, float, float]]: ...
    @property
    def m_h(self) -> float: ...
    @property
    def m2(self) -> float: ...
    @property
    def m3(self) -> float: ...
    @property
    def a2(self) -> float: ...
    @property
    def b2(self) -> float: ...
    @property
    def a3(self) -> float: ...
    @property
    def b3(self) -> float: ...
    @property
    def g(self) -> float: ...
    @property
    def phi(self) -> float: ...

@final
class KneeStrike:
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def impulse(self) -> _FloatOrArray: ...
    @property
    def energy_change(self) -> _FloatOrArray: ...

@final
class KneedHeelStrike:
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def impulse(self) -> _F: ...
    @property
    def energy_change(self) -> _FloatOrArray: ...
    @property
    def trailing_foot_velocity(self) -> _F: ...
    @property
    def trailing_foot_lifts_off(self) -> _BoolOrArray: ...

@final
class KneedModel:
    def __new__(cls, params: Optional[KneedParams] = None) -> KneedModel: ...
    @staticmethod
    def table2() -> KneedModel: ...
    @property
    def params(self) -> KneedParams: ...
    @property
    def m1(self) -> float: ...
    @property
    def l1(self) -> float: ...
    @property
    def l2(self) -> float: ...
    @property
    def l3(self) -> float: ...
    @property
    def a1(self) -> float: ...
    @property
    def b1(self) -> float: ...
    @property
    def inertia(self) -> float: ...
    @property
    def k(self) -> float: ...
    @property
    def p2(self) -> float: ...
    @property
    def p3(self) -> float: ...
    @property
    def total_mass(self) -> float: ...
    def mass_matrix(self, theta: ArrayLike) -> _F: ...
    def coriolis(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    def gravity(self, theta: ArrayLike) -> _F: ...
    def bias(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    @staticmethod
    def torque_of_inputs(u: ArrayLike) -> _F: ...
    def forward_dynamics(self, theta: ArrayLike, dtheta: ArrayLike, u: ArrayLike) -> _F: ...
    def inverse_dynamics(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> _F: ...
    def kinetic_energy(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def potential_energy(self, theta: ArrayLike) -> _FloatOrArray: ...
    def energy(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def power(self, theta: ArrayLike, dtheta: ArrayLike, u: ArrayLike) -> _FloatOrArray: ...
    def kinematics(self, theta: ArrayLike) -> dict[str, _F]: ...
    def velocities(self, theta: ArrayLike, dtheta: ArrayLike) -> dict[str, _F]: ...
    def accelerations(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> dict[str, _F]: ...
    def x_g(self, theta: ArrayLike) -> _FloatOrArray: ...
    def linear_momentum(self, theta: ArrayLike, dtheta: ArrayLike) -> _F: ...
    def angular_momentum_about(
        self, theta: ArrayLike, dtheta: ArrayLike, p: Optional[ArrayLike] = None
    ) -> _FloatOrArray: ...
    def ground_reaction(self, theta: ArrayLike, dtheta: ArrayLike, ddtheta: ArrayLike) -> GroundReaction: ...
    def swing_foot_clearance(self, theta: ArrayLike) -> _FloatOrArray: ...
    def swing_foot_ahead(self, theta: ArrayLike) -> _FloatOrArray: ...
    def hip_height(self, theta: ArrayLike) -> _FloatOrArray: ...
    def knee_strike(self, theta: ArrayLike, dtheta: ArrayLike) -> KneeStrike: ...
    def knee_strike_impulse(self, theta: ArrayLike, dtheta: ArrayLike) -> KneeStrike: ...
    def knee_strike_energy_change(self, theta: ArrayLike, dtheta: ArrayLike) -> _FloatOrArray: ...
    def heel_strike(self, theta: ArrayLike, dtheta: ArrayLike) -> KneedHeelStrike: ...
    def heel_strike_impulse(self, theta: ArrayLike, dtheta: ArrayLike) -> KneedHeelStrike: ...

@final
class KneedEcc:
    def __new__(cls, lambda_: float, mu: float, *, limits: Optional[Limits] = None) -> KneedEcc: ...
    @staticmethod
    def fig12() -> KneedEcc: ...
    @property
    def law(self) -> str: ...
    @property
    def lambda_(self) -> float: ...
    @property
    def mu(self) -> float: ...
    @property
    def limits(self) -> Limits: ...
    @property
    def gains(self) -> dict[str, float]: ...
    @property
    def mode(self) -> int: ...
    def compute(
        self, model: KneedModel, theta: ArrayLike, dtheta: ArrayLike, t: Optional[ArrayLike] = None
    ) -> ControlOutput: ...
    def __call__(
        self, model: KneedModel, theta: ArrayLike, dtheta: ArrayLike, t: Optional[ArrayLike] = None
    ) -> _F: ...

@final
class KneedScenario:
    def __new__(
        cls,
        model: KneedModel,
        controller: KneedEcc,
        theta0: ArrayLike,
        dtheta0: ArrayLike,
        config: Optional[SimConfig] = None,
        *,
        name: str = "scenario",
        description: str = "",
    ) -> KneedScenario: ...
    @staticmethod
    def names() -> list[str]: ...
    @staticmethod
    def named(name: str) -> KneedScenario: ...
    def with_param(self, name: str, value: float) -> KneedScenario: ...
    def replace(
        self,
        *,
        model: Optional[KneedModel] = None,
        controller: Optional[KneedEcc] = None,
        theta0: Optional[ArrayLike] = None,
        dtheta0: Optional[ArrayLike] = None,
        config: Optional[SimConfig] = None,
        name: Optional[str] = None,
        description: Optional[str] = None,
    ) -> KneedScenario: ...
    def simulate(
        self,
        *,
        config: Optional[SimConfig] = None,
        duration: Optional[float] = None,
        h: Optional[float] = None,
        max_steps: Optional[int] = None,
        record_every: Optional[int] = None,
    ) -> KneedSimResult: ...
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def model(self) -> KneedModel: ...
    @property
    def params(self) -> KneedParams: ...
    @property
    def controller(self) -> KneedEcc: ...
    @property
    def theta0(self) -> _F: ...
    @property
    def dtheta0(self) -> _F: ...
    @property
    def config(self) -> SimConfig: ...

@final
class KneedOutcome:
    @property
    def kind(self) -> str: ...
    @property
    def is_walking(self) -> bool: ...
    @property
    def steps(self) -> Optional[int]: ...
    @property
    def t(self) -> Optional[float]: ...
    @property
    def reason(self) -> Optional[str]: ...
    @property
    def phase(self) -> Optional[int]: ...
    @property
    def description(self) -> str: ...

@final
class KneedEvent:
    @property
    def t(self) -> float: ...
    @property
    def kind(self) -> str: ...
    @property
    def number(self) -> int: ...
    @property
    def step(self) -> int: ...
    @property
    def phase_before(self) -> int: ...
    @property
    def phase_after(self) -> int: ...
    @property
    def pre_theta(self) -> _F: ...
    @property
    def pre_dtheta(self) -> _F: ...
    @property
    def post_theta(self) -> _F: ...
    @property
    def post_dtheta(self) -> _F: ...
    @property
    def energy_change(self) -> float: ...
    @property
    def knee_impulse(self) -> float: ...
    @property
    def impulse(self) -> _F: ...

@final
class KneedStepSummary:
    @property
    def index(self) -> int: ...
    @property
    def t_start(self) -> float: ...
    @property
    def period(self) -> float: ...
    @property
    def length(self) -> float: ...
    @property
    def speed(self) -> float: ...
    @property
    def energy_input(self) -> float: ...
    @property
    def actuator_work(self) -> float: ...
    @property
    def cost_of_transport(self) -> float: ...
    @property
    def max_abs_u1(self) -> float: ...
    @property
    def max_abs_u2(self) -> float: ...
    @property
    def t_lock_on(self) -> float: ...
    @property
    def t_lock_off(self) -> float: ...
    @property
    def t_knee_strike(self) -> float: ...
    @property
    def lock_knee_angle(self) -> float: ...
    @property
    def energy_change(self) -> _F: ...
    @property
    def min_swing_clearance(self) -> float: ...
    @property
    def post_theta(self) -> _F: ...
    @property
    def post_dtheta(self) -> _F: ...

@final
class KneedSimResult:
    def __len__(self) -> int: ...
    @property
    def t(self) -> _F: ...
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def u(self) -> _F: ...
    @property
    def E(self) -> _F: ...
    @property
    def X_g(self) -> _F: ...
    @property
    def clearance(self) -> _F: ...
    @property
    def R_n(self) -> _F: ...
    @property
    def R_t(self) -> _F: ...
    @property
    def phase(self) -> NDArray[np.uint8]: ...
    @property
    def status(self) -> NDArray[np.uint8]: ...
    @property
    def step(self) -> NDArray[np.uint32]: ...
    @property
    def stance_foot(self) -> _F: ...
    @property
    def events(self) -> tuple[KneedEvent, ...]: ...
    @property
    def steps(self) -> tuple[KneedStepSummary, ...]: ...
    @property
    def outcome(self) -> KneedOutcome: ...
    @property
    def t_final(self) -> float: ...
    @property
    def phase_final(self) -> int: ...
    @property
    def rk4_steps(self) -> int: ...
    @property
    def theta_final(self) -> _F: ...
    @property
    def dtheta_final(self) -> _F: ...
    @property
    def scenario(self) -> KneedScenario: ...
    def step_table(self) -> dict[str, NDArray[Any]]: ...

# ---------------------------------------------------------------------------------------------
# MCAP logs

@final
class McapLog:
    def __len__(self) -> int: ...
    @property
    def t(self) -> _F: ...
    @property
    def theta(self) -> _F: ...
    @property
    def dtheta(self) -> _F: ...
    @property
    def u(self) -> _F: ...
    @property
    def E(self) -> _F: ...
    @property
    def E_phi(self) -> _F: ...
    @property
    def zmp(self) -> _F: ...
    @property
    def R_n(self) -> _F: ...
    @property
    def R_t(self) -> _F: ...
    @property
    def mode(self) -> NDArray[np.uint8]: ...
    @property
    def status(self) -> NDArray[np.uint8]: ...
    @property
    def step(self) -> NDArray[np.uint32]: ...
    @property
    def stance_foot(self) -> _F: ...
    @property
    def events(self) -> tuple[dict[str, Any], ...]: ...
    @property
    def steps(self) -> tuple[dict[str, Any], ...]: ...
    @property
    def outcome(self) -> Optional[dict[str, Any]]: ...
    @property
    def metadata(self) -> dict[str, dict[str, str]]: ...
    @property
    def topics(self) -> dict[str, int]: ...

def write_mcap(
    path: _Path,
    result: SimResult,
    *,
    name: Optional[str] = None,
    params: Optional[dict[str, Any]] = None,
    scene_every: int = 10,
    compress: bool = True,
) -> None: ...
def simulate_to_file(
    scenario: _ScenarioLike,
    path: _Path,
    /,
    *,
    config: Optional[SimConfig] = None,
    duration: Optional[float] = None,
    h: Optional[float] = None,
    max_steps: Optional[int] = None,
    record_every: Optional[int] = None,
    name: Optional[str] = None,
    params: Optional[dict[str, Any]] = None,
    scene_every: int = 10,
    compress: bool = True,
) -> Outcome: ...
def read_mcap(path: _Path) -> McapLog: ...
def write_file(path: _Path, data: bytes, /) -> None: ...

# ---------------------------------------------------------------------------------------------
# Analyses at scale (ecc_sim::analysis): tables as dicts of numpy arrays, on every core.

_AnyScenario = Union[_ScenarioLike, KneedScenario]
_I = NDArray[np.int64]

class _CycleTable(TypedDict):
    k: int
    points: _F
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    duration: float

class _Doubling(TypedDict):
    k: int
    value: Optional[float]
    bracket: tuple[float, float]
    multipliers: tuple[float, float]
    bisections: int
    note: str

class _BifurcationTable(TypedDict):
    param: str
    value: _F
    status: tuple[str, ...]
    period: _I
    fell_after: _I
    why: tuple[Optional[str], ...]
    point_row: _I
    step_period: _F
    length: _F
    x: _F
    doublings: list[_Doubling]
    complete: bool

class _BasinTable(TypedDict):
    fate: NDArray[np.int8]
    steps: NDArray[np.uint32]
    why: tuple[Optional[str], ...]
    cycle: _F
    fixed: tuple[int, float]
    cells: tuple[int, int]
    complete: bool

class _MfptTable(TypedDict):
    ground: Literal["slope", "height"]
    sigma: _F
    rollouts: _I
    falls: _I
    steps: _I
    mfpt: _F
    mfpt_lo: _F
    mfpt_hi: _F
    rollout_steps: _I
    rollout_fell: NDArray[np.bool_]
    rollouts_range: tuple[int, int]
    complete: bool

class _MarkovMfpt(TypedDict):
    sigma: float
    lambda2: float
    mfpt: float
    mfpt_start: float
    outside: float
    outside_max: float
    states: int
    transitions: int
    steps: int
    pilot_steps: int
    pilot_falls: int
    iterations: int
    complete: bool

class _DesignTable(TypedDict):
    x: _F
    y: _F
    status: tuple[str, ...]
    why: tuple[str, ...]
    speed: _F
    period: _F
    length: _F
    spectral_radius: _F
    max_abs_u1: _F
    max_abs_u2: _F
    zmp_min: _F
    zmp_max: _F
    cost_of_transport: _F
    mfpt: _F
    rows: tuple[int, int]
    complete: bool

def cycle(scenario: _AnyScenario, /, *, transient: int = 200, window: int = 64, tol: float = 1e-6) -> _CycleTable: ...
def bifurcation(
    scenario: _AnyScenario,
    param: str,
    values: ArrayLike,
    /,
    *,
    transient: int = 200,
    window: int = 64,
    tol: float = 1e-6,
    locate: bool = True,
    walk: Literal["chunked", "heads", "chain"] = "chunked",
    start: Optional[ArrayLike] = None,
    threads: Optional[int] = None,
) -> _BifurcationTable: ...
def bifurcation_chunks(n: int, /) -> list[int]: ...
def locate_doublings(
    scenario: _AnyScenario,
    param: str,
    value: ArrayLike,
    status: list[str],
    period: list[int],
    x: ArrayLike,
    /,
    *,
    threads: Optional[int] = None,
) -> list[_Doubling]: ...
def basin(
    scenario: _AnyScenario,
    xs: ArrayLike,
    ys: ArrayLike,
    /,
    *,
    axes: tuple[int, int] = (0, 1),
    fixed: Optional[float] = None,
    max_steps: int = 30,
    conv_tol: float = 1e-3,
    cycle: Optional[ArrayLike] = None,
    cells: Optional[tuple[int, int]] = None,
    threads: Optional[int] = None,
) -> _BasinTable: ...
def mfpt(
    scenario: _AnyScenario,
    sigmas: ArrayLike,
    /,
    *,
    ground: Literal["slope", "height"] = "slope",
    rollouts: int = 200,
    cap: int = 1000,
    seed: int = 1,
    start: Optional[ArrayLike] = None,
    rollouts_range: Optional[tuple[int, int]] = None,
    level: float = 0.95,
    threads: Optional[int] = None,
) -> _MfptTable: ...
def mfpt_estimate(falls: int, steps: int, /, level: float = 0.95) -> tuple[float, float, float]: ...
def markov_mfpt(
    scenario: _AnyScenario,
    sigma: float,
    /,
    *,
    nodes: tuple[int, int, int, int] = (20, 16, 10, 4),
    pilot: int = 4000,
    seed: int = 0,
    start: Optional[ArrayLike] = None,
    threads: Optional[int] = None,
) -> _MarkovMfpt: ...
class _MarkovPlan(TypedDict):
    plan: NDArray[np.float64]
    start: NDArray[np.float64]
    sigma: float
    nodes: tuple[int, int, int, int]
    states: int
    pilot_steps: int
    pilot_falls: int
    complete: bool

def markov_plan(
    scenario: _AnyScenario,
    sigma: float,
    /,
    *,
    nodes: tuple[int, int, int, int] = (20, 16, 10, 4),
    pilot: int = 4000,
    seed: int = 0,
    start: Optional[ArrayLike] = None,
    threads: Optional[int] = None,
) -> _MarkovPlan: ...

class _MarkovRows(TypedDict):
    rows: tuple[int, int]
    indptr: NDArray[np.int64]
    columns: NDArray[np.int64]
    probabilities: NDArray[np.float64]
    outside: NDArray[np.float64]
    steps: NDArray[np.int64]
    complete: bool

def markov_rows(
    scenario: _AnyScenario,
    plan: ArrayLike,
    start: ArrayLike,
    /,
    *,
    rows: Optional[tuple[int, int]] = None,
    threads: Optional[int] = None,
) -> _MarkovRows: ...
def markov_estimate(
    plan: ArrayLike,
    indptr: ArrayLike,
    columns: ArrayLike,
    probabilities: ArrayLike,
    outside: ArrayLike,
    steps: ArrayLike,
    /,
) -> _MarkovMfpt: ...
def design_map(
    scenario: _AnyScenario,
    x_param: str,
    xs: ArrayLike,
    y_param: str,
    ys: ArrayLike,
    /,
    *,
    warmup: int = 20,
    mfpt_sigma: Optional[float] = None,
    mfpt_ground: Literal["slope", "height"] = "slope",
    rollouts: int = 50,
    cap: int = 500,
    seed: int = 1,
    rows: Optional[tuple[int, int]] = None,
    threads: Optional[int] = None,
) -> _DesignTable: ...
