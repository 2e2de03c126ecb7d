"""Configuration of the environment: one frozen dataclass, validated on construction."""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass, field
from typing import Any

from ._validate import check_positive
from .actuators import ActuatorSpec
from .disturbances import Disturbance, check_disturbances
from .dynamics import INTEGRATORS
from .formation import FormationSpec
from .params import RobotParams
from .randomization import DomainRandomization
from .sensing import SensingSpec
from .slip import check_friction
from .velocity import ACTION_INTERFACES, VelocityLoopSpec

__all__ = ["EnvConfig", "RewardWeights", "ACTION_MODES", "REWARD_KINDS"]

ACTION_MODES = ("normalized", "physical")


def _check_nonneg(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")


REWARD_KINDS = ("quadratic", "bounded")


@dataclass(frozen=True)
class RewardWeights:
    """The per-robot reward: its kind, its weights (all >= 0) and the termination penalty.

    ``kind="quadratic"`` (the environment's default; the control-theory cost, unbounded)::

        r_i = −(position·‖e_i‖² + sync·½(‖ε_i‖² + ‖ε_{i−1}‖²) + effort·½‖τ_i/τ_ref‖²)

    ``kind="bounded"`` (the default of every task; bounded in ``[r_min, 0]``, see :meth:`worst_step_reward`)::

        r_i = −position·(ρ(‖e_i‖, σ_e) + far_field·min(‖e_i‖/d, 1))
              −sync·(ρ(s_i, σ_ε) + far_field·min(s_i/d, 1))
              −effort·min(½‖τ_i/τ_ref‖², 1)

    with ``ρ(x, σ) = 1 − exp(−x²/σ²)``, ``s_i = √(½(‖ε_i‖² + ‖ε_{i−1}‖²))`` and ``d`` the
    ``max_position_error`` bound (10 m; 10 m when the bound is off). ``ρ`` is sharp near zero (it
    separates 5 cm from 10 cm); the linear far-field term keeps a slope all the way to the bound.

    A quadratic cost makes ending the episode early pay (every further step only adds cost), so a
    learner with errors of a few metres is pulled toward the bound. ``termination_penalty=True``
    (tasks' default; needs ``kind="bounded"``) adds, at a termination, the worst per-step reward times
    the control steps left in the episode: ending early then never returns more than staying.

    :param kind: ``"quadratic"`` or ``"bounded"``.
    :param position: weight of the position term (quadratic: [1/m²]).
    :param sync: weight of the synchronisation term (quadratic: [1/m²]).
    :param effort: weight of the effort term.
    :param effort_reference_torque: ``τ_ref`` [N·m] used to normalise torques in the effort term.
    :param position_scale: ``σ_e`` [m] of the bounded position term (> 0).
    :param sync_scale: ``σ_ε`` [m] of the bounded synchronisation term (> 0).
    :param far_field: weight of the linear far-field part of each bounded term, relative to its ``ρ`` (>= 0).
    :param termination_penalty: add ``worst_step_reward · steps_left`` at a termination (bounded only).
    """

    position: float = 1.0
    sync: float = 0.5
    effort: float = 0.01
    effort_reference_torque: float = 50.0
    kind: str = "quadratic"
    position_scale: float = 0.5
    sync_scale: float = 0.5
    far_field: float = 1.0
    termination_penalty: bool = False

    def __post_init__(self) -> None:
        for name in ("position", "sync", "effort", "far_field"):
            _check_nonneg(f"reward.{name}", getattr(self, name))
        for name in ("effort_reference_torque", "position_scale", "sync_scale"):
            check_positive(f"reward.{name}", getattr(self, name))
        if self.kind not in REWARD_KINDS:
            raise ValueError(f"reward.kind must be one of {REWARD_KINDS}, got {self.kind!r}")
        if not isinstance(self.termination_penalty, bool):
            raise ValueError(f"reward.termination_penalty must be True or False, got {self.termination_penalty!r}")
        if self.termination_penalty and self.kind != "bounded":
            raise ValueError(
                "reward.termination_penalty needs kind='bounded' (a quadratic reward has no worst step to charge)"
            )

    @classmethod
    def bounded(cls, **kwargs: Any) -> RewardWeights:
        """The bounded reward with the termination penalty (the tasks' default); ``kwargs`` override fields."""
        return cls(**{"kind": "bounded", "termination_penalty": True, **kwargs})

    def worst_step_reward(self) -> float:
        """The lowest per-robot reward of one step (bounded kind): ``−(position + sync)(1 + far_field) − effort``."""
        if self.kind != "bounded":
            return -math.inf
        return -((self.position + self.sync) * (1.0 + self.far_field) + self.effort)


@dataclass(frozen=True)
class EnvConfig:
    """Every setting of the environment. Invalid values raise ``ValueError`` naming the setting.

    :param n_robots: number of robots N (>= 3: the ring needs two distinct neighbours).
    :param formation: shape schedule, centre path and parameter angles (:class:`FormationSpec`).
    :param robot: robot parameters (:class:`RobotParams`), scalars or per-robot arrays of shape (N,).
    :param dt: physics step [s] (> 0). Paper: 0.005 s.
    :param frame_skip: physics steps per control step (>= 1): the policy acts every
        ``control_dt = dt·frame_skip`` seconds and its action is held over the physics steps between.
        ``from_kwargs``/``make_config`` also take ``control_dt=`` [s] (a multiple of ``dt``) instead.
    :param integrator: ``"rk4"`` (default) or ``"euler"``.
    :param horizon: episode length [s]; the episode truncates after ``round(horizon / (dt·frame_skip))`` steps.
    :param action_interface: what an action commands: ``"torque"`` (default) — the two wheel
        torques — or ``"velocity"`` — a ``(v, ω)`` command that an inner wheel-torque loop tracks at
        every physics step (:mod:`sync_formation_env.velocity`).
    :param velocity_loop: limits and gain of that inner loop (:class:`VelocityLoopSpec`).
    :param torque_limit: ``τ_max`` [N·m] per wheel (> 0, ``inf`` allowed only with
        ``action_mode="physical"`` or the velocity interface). The default, 50 N·m, is a realistic geared drive for this 32 kg
        robot; it binds during the paper's start-up transient.
    :param action_mode: ``"normalized"`` — actions in [−1, 1] are multiplied by ``τ_max`` (torque
        interface) or by ``(v_max, ω_max)`` (velocity interface) — or ``"physical"`` — actions are wheel
        torques in N·m, in [−τ_max, τ_max], or ``(v [m/s], ω [rad/s])`` within ``(±v_max, ±ω_max)``.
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
    action_interface: str = "torque"
    velocity_loop: VelocityLoopSpec = field(default_factory=VelocityLoopSpec)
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
        self._check_interface()
        mpe = self.max_position_error
        if not (isinstance(mpe, (int, float)) and mpe > 0) or math.isnan(mpe):
            raise ValueError(f"max_position_error must be > 0 m (inf disables), got {mpe!r}")
        if not (isinstance(self.initial_heading, (int, float)) and math.isfinite(self.initial_heading)):
            raise ValueError(f"initial_heading must be a finite angle in rad, got {self.initial_heading!r}")
        _check_nonneg("init_position_noise", self.init_position_noise)
        _check_nonneg("init_heading_noise", self.init_heading_noise)
        self._check_robustness()

    def _check_interface(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        tl = self.torque_limit
        if not (isinstance(tl, (int, float)) and tl > 0) or math.isnan(tl):
            raise ValueError(f"torque_limit must be > 0 N·m, got {tl!r}")
        if self.action_interface not in ACTION_INTERFACES:
            raise ValueError(f"action_interface must be one of {ACTION_INTERFACES}, got {self.action_interface!r}")
        if not isinstance(self.velocity_loop, VelocityLoopSpec):
            raise ValueError(f"velocity_loop must be a VelocityLoopSpec, got {type(self.velocity_loop).__name__}")
        if self.velocity_loop.bandwidth * self.dt > 1.0:
            raise ValueError(
                f"velocity_loop.bandwidth={self.velocity_loop.bandwidth} 1/s is too fast for dt={self.dt} s "
                f"(needs bandwidth·dt <= 1, i.e. <= {1.0 / self.dt:g} 1/s)"
            )
        if math.isinf(tl) and self.action_mode == "normalized" and self.action_interface == "torque":
            raise ValueError("torque_limit=inf needs action_mode='physical' (normalised torques need a finite limit)")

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

    @staticmethod
    def _frame_skip_of(control_dt: Any, kwargs: dict[str, Any], base: EnvConfig | None) -> int:
        """``control_dt / dt`` as an integer ``frame_skip``; ``ValueError`` unless it is a whole multiple."""
        dt = kwargs.get("dt", base.dt if base is not None else EnvConfig.dt)
        ok = isinstance(control_dt, (int, float)) and not isinstance(control_dt, bool) and math.isfinite(control_dt)
        if not ok or control_dt <= 0:
            raise ValueError(f"control_dt must be a finite number > 0 s, got {control_dt!r}")
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be in (0, 0.1] s, got {dt!r}")
        k = round(control_dt / dt)
        if k < 1 or abs(k * dt - control_dt) > 1e-9 * max(control_dt, 1.0):
            raise ValueError(f"control_dt={control_dt} s must be a whole multiple of the physics step dt={dt} s")
        if "frame_skip" in kwargs and kwargs["frame_skip"] != k:
            raise ValueError(f"control_dt={control_dt} s and frame_skip={kwargs['frame_skip']} disagree (dt={dt} s)")
        return int(k)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def check_keywords(cls, kwargs: dict[str, Any], extra: tuple[str, ...] = ()) -> None:
        """Raise ``ValueError`` for keywords that are neither fields nor ``extra`` (a caller's own arguments).

        ``control_dt`` (the policy step, converted to ``frame_skip``) is always accepted.

        :param kwargs: the keywords to check.
        :param extra: the other keywords the caller accepts; listed with the fields in the message.
        """
        names = extra + cls.field_names() + ("control_dt",)
        unknown = [k for k in kwargs if k not in names]
        if unknown:
            hints = []
            for k in unknown:
                close = difflib.get_close_matches(k, names, n=1)
                hints.append(f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else ""))
            raise ValueError(f"unknown setting(s) {', '.join(hints)}; allowed: {', '.join(names)}")

    @classmethod
    def from_kwargs(cls, base: EnvConfig | None = None, **kwargs: Any) -> EnvConfig:
        """``base`` (default: all defaults) with ``kwargs`` replaced; unknown keywords raise ``ValueError``.

        ``control_dt=`` [s] sets ``frame_skip = control_dt / dt`` (a whole multiple of ``dt`` is required).
        """
        cls.check_keywords(kwargs)
        if "control_dt" in kwargs:
            kwargs = dict(kwargs)
            kwargs["frame_skip"] = cls._frame_skip_of(kwargs.pop("control_dt"), kwargs, base)
        base = base if base is not None else cls()
        return dataclasses.replace(base, **kwargs)
