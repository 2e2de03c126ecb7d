"""Configuration of the environment: one frozen dataclass, validated on construction."""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any

from .actuators import ActuatorSpec
from .disturbances import Disturbance, check_disturbances
from .dynamics import INTEGRATORS
from .formation import FormationSpec
from .params import RobotParams
from .randomization import DomainRandomization
from .sensing import SensingSpec
from .slip import check_friction

__all__ = ["EnvConfig", "RewardWeights", "ACTION_MODES"]

ACTION_MODES = ("normalized", "physical")


def _check_nonneg(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the per-robot reward (all >= 0).

    ``r_i = −(position·‖e_i‖² + sync·½(‖ε_i‖² + ‖ε_{i−1}‖²) + effort·½‖τ_i/τ_ref‖²)``

    :param position: weight of the squared position error [1/m²].
    :param sync: weight of the mean squared synchronisation error with both ring neighbours [1/m²].
    :param effort: weight of the squared normalised wheel torques.
    :param effort_reference_torque: ``τ_ref`` [N·m] used to normalise torques in the effort term.
    """

    position: float = 1.0
    sync: float = 0.5
    effort: float = 0.01
    effort_reference_torque: float = 50.0

    def __post_init__(self) -> None:
        for name in ("position", "sync", "effort"):
            _check_nonneg(f"reward.{name}", getattr(self, name))
        if not (math.isfinite(self.effort_reference_torque) and self.effort_reference_torque > 0):
            raise ValueError(
                f"reward.effort_reference_torque must be finite and > 0, got {self.effort_reference_torque!r}"
            )


@dataclass(frozen=True)
class EnvConfig:
    """Every setting of the environment. Invalid values raise ``ValueError`` naming the setting.

    :param n_robots: number of robots N (>= 3: the ring needs two distinct neighbours).
    :param formation: shape schedule, centre path and parameter angles (:class:`FormationSpec`).
    :param robot: robot parameters (:class:`RobotParams`), scalars or per-robot arrays of shape (N,).
    :param dt: physics step [s] (> 0). Paper: 0.005 s.
    :param frame_skip: physics steps per environment step (>= 1); the torques are held constant.
    :param integrator: ``"rk4"`` (default) or ``"euler"``.
    :param horizon: episode length [s]; the episode truncates after ``round(horizon / (dt·frame_skip))`` steps.
    :param torque_limit: ``τ_max`` [N·m] per wheel (> 0, ``inf`` allowed only with
        ``action_mode="physical"``). The default, 50 N·m, is a realistic geared drive for this 32 kg
        robot; it binds during the paper's start-up transient.
    :param action_mode: ``"normalized"`` — actions in [−1, 1] are multiplied by ``τ_max`` — or
        ``"physical"`` — actions are wheel torques in N·m, in [−τ_max, τ_max].
    :param reward: reward weights (:class:`RewardWeights`).
    :param max_position_error: terminate when any robot's ‖e_i‖ exceeds this [m] (> 0, ``inf`` disables).
    :param initial_heading: heading of every robot at reset [rad]. Paper: 0.
    :param init_position_noise: std of Gaussian noise added to the initial positions at reset [m] (0: off).
    :param init_heading_noise: std of Gaussian noise added to the initial headings at reset [rad] (0: off).
    :param randomization: per-robot parameter factors drawn at reset (:class:`DomainRandomization`; off).
    :param actuators: motor lag and control delay (:class:`ActuatorSpec`; off).
    :param sensing: measurement noise and neighbour-message delay/drops (:class:`SensingSpec`; off).
    :param disturbances: external pushes (a tuple of :class:`Disturbance`; empty).
    :param friction_coefficient: ``μ`` of the lateral friction limit ``|λ1| <= μ m g`` (> 0), or
        ``None`` (default): the robot never slips. See :mod:`sync_formation_env.slip`.
    """

    n_robots: int = 4
    formation: FormationSpec = field(default_factory=FormationSpec)
    robot: RobotParams = field(default_factory=RobotParams)
    dt: float = 0.005
    frame_skip: int = 1
    integrator: str = "rk4"
    horizon: float = 10.0
    torque_limit: float = 50.0
    action_mode: str = "normalized"
    reward: RewardWeights = field(default_factory=RewardWeights)
    max_position_error: float = 10.0
    initial_heading: float = 0.0
    init_position_noise: float = 0.0
    init_heading_noise: float = 0.0
    randomization: DomainRandomization = field(default_factory=DomainRandomization)
    actuators: ActuatorSpec = field(default_factory=ActuatorSpec)
    sensing: SensingSpec = field(default_factory=SensingSpec)
    disturbances: tuple[Disturbance, ...] = ()
    friction_coefficient: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.n_robots, bool) or not isinstance(self.n_robots, int) or self.n_robots < 3:
            raise ValueError(f"n_robots must be an integer >= 3, got {self.n_robots!r}")
        if not isinstance(self.formation, FormationSpec):
            raise ValueError(f"formation must be a FormationSpec, got {type(self.formation).__name__}")
        if not isinstance(self.robot, RobotParams):
            raise ValueError(f"robot must be a RobotParams, got {type(self.robot).__name__}")
        if not isinstance(self.reward, RewardWeights):
            raise ValueError(f"reward must be a RewardWeights, got {type(self.reward).__name__}")
        self.formation.resolve_phi(self.n_robots)
        self.robot.check_size(self.n_robots)
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and 0 < self.dt <= 0.1):
            raise ValueError(f"dt must be in (0, 0.1] s, got {self.dt!r}")
        if isinstance(self.frame_skip, bool) or not isinstance(self.frame_skip, int) or self.frame_skip < 1:
            raise ValueError(f"frame_skip must be an integer >= 1, got {self.frame_skip!r}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        if not (isinstance(self.horizon, (int, float)) and math.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"horizon must be finite and > 0 s, got {self.horizon!r}")
        if self.max_steps < 1:
            raise ValueError(f"horizon={self.horizon} s is shorter than one step of {self.control_dt} s")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        tl = self.torque_limit
        if not (isinstance(tl, (int, float)) and tl > 0) or math.isnan(tl):
            raise ValueError(f"torque_limit must be > 0 N·m, got {tl!r}")
        if math.isinf(tl) and self.action_mode == "normalized":
            raise ValueError("torque_limit=inf needs action_mode='physical' (normalised actions need a finite limit)")
        mpe = self.max_position_error
        if not (isinstance(mpe, (int, float)) and mpe > 0) or math.isnan(mpe):
            raise ValueError(f"max_position_error must be > 0 m (inf disables), got {mpe!r}")
        if not (isinstance(self.initial_heading, (int, float)) and math.isfinite(self.initial_heading)):
            raise ValueError(f"initial_heading must be a finite angle in rad, got {self.initial_heading!r}")
        _check_nonneg("init_position_noise", self.init_position_noise)
        _check_nonneg("init_heading_noise", self.init_heading_noise)
        self._check_robustness()

    def _check_robustness(self) -> None:
        for name, kind in (
            ("randomization", DomainRandomization),
            ("actuators", ActuatorSpec),
            ("sensing", SensingSpec),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        if isinstance(self.disturbances, Disturbance) or not isinstance(self.disturbances, (tuple, list)):
            raise ValueError(f"disturbances must be a tuple of Disturbance, got {self.disturbances!r}")
        object.__setattr__(self, "disturbances", check_disturbances(self.disturbances, self.n_robots))
        check_friction(self.friction_coefficient)

    # --- derived -------------------------------------------------------------------------------
    @property
    def control_dt(self) -> float:
        """Duration of one environment step ``dt·frame_skip`` [s]."""
        return self.dt * self.frame_skip

    @property
    def max_steps(self) -> int:
        """Environment steps per episode."""
        return int(round(self.horizon / self.control_dt))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def check_keywords(cls, kwargs: dict[str, Any], extra: tuple[str, ...] = ()) -> None:
        """Raise ``ValueError`` for keywords that are neither fields nor ``extra`` (a caller's own arguments).

        :param kwargs: the keywords to check.
        :param extra: the other keywords the caller accepts; listed with the fields in the message.
        """
        names = extra + cls.field_names()
        unknown = [k for k in kwargs if k not in names]
        if unknown:
            hints = []
            for k in unknown:
                close = difflib.get_close_matches(k, names, n=1)
                hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            raise ValueError(f"unknown setting(s) {', '.join(hints)}; allowed: {', '.join(names)}")

    @classmethod
    def from_kwargs(cls, base: EnvConfig | None = None, **kwargs: Any) -> EnvConfig:
        """``base`` (default: all defaults) with ``kwargs`` replaced; unknown keywords raise ``ValueError``."""
        cls.check_keywords(kwargs)
        base = base if base is not None else cls()
        return dataclasses.replace(base, **kwargs)
