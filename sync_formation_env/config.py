"""Configuration of the environment: one frozen dataclass, validated on construction."""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
from dataclasses import dataclass, field
from typing import Any

from ._deprecation import warn_deprecated
from ._validate import check_finite, check_int_at_least, check_nonneg, check_positive, check_positive_or_inf
from .actuators import ActuatorSpec
from .disturbances import Disturbance, DisturbanceSpec
from .dynamics import INTEGRATORS
from .events import EventSpec
from .formation import FormationSpec
from .options import option_specs
from .params import RobotParams
from .randomisation import DomainRandomisation
from .sensing import SensingSpec
from .slip import SlipSpec, check_friction
from .velocity import ACTION_INTERFACES, VelocityLoopSpec

__all__ = ["EnvConfig", "RewardWeights", "ACTION_MODES", "NORMALISED", "REWARD_KINDS", "is_normalised"]


#: ``action_mode="normalised"``: actions in [−1, 1], scaled to the physical limits
NORMALISED = "normalised"
ACTION_MODES = (NORMALISED, "physical")
#: deprecated spellings of action modes -> the canonical one
_ACTION_MODE_ALIASES = {"normalized": NORMALISED}
#: what ``EnvConfig.action_mode`` holds for the normalised mode, whichever spelling it was given; files written
#: before the spelling changed hold the old one, so compare through :func:`is_normalised`, which accepts both
_STORED_NORMALISED = NORMALISED


def is_normalised(action_mode: str) -> bool:
    """Whether ``action_mode`` is the normalised mode (either spelling).

    :param action_mode: an ``EnvConfig.action_mode`` value.
    """
    return action_mode == NORMALISED or action_mode in _ACTION_MODE_ALIASES


def _warn_if_old_action_mode(value: object) -> None:
    """A ``DeprecationWarning`` when the caller spelled the action mode the old way."""
    if isinstance(value, str) and value in _ACTION_MODE_ALIASES:
        warn_deprecated(
            f'action_mode="{value}" is deprecated; use action_mode="{_ACTION_MODE_ALIASES[value]}" (same behaviour)'
        )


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
            check_nonneg(f"reward.{name}", getattr(self, name))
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
    :param action_mode: ``"normalised"`` — actions in [−1, 1] are multiplied by ``τ_max`` (torque
        interface) or by ``(v_max, ω_max)`` (velocity interface) — or ``"physical"`` — actions are wheel
        torques in N·m, in [−τ_max, τ_max], or ``(v [m/s], ω [rad/s])`` within ``(±v_max, ±ω_max)``. The American
        spelling ``"normalized"`` is a deprecated alias (same behaviour; ``from_kwargs`` and the
        environments warn); a config given it holds ``"normalised"``, and :func:`is_normalised` accepts
        both spellings (files written before the change hold the old one).
    :param reward: reward weights (:class:`RewardWeights`).
    :param max_position_error: terminate when any robot's ‖e_i‖ exceeds this [m] (> 0, ``inf`` disables).
    :param initial_heading: heading of every robot at reset [rad]. Paper: 0.
    :param init_position_noise: std of Gaussian noise added to the initial positions at reset [m] (0: off).
    :param init_heading_noise: std of Gaussian noise added to the initial headings at reset [rad] (0: off).
    :param randomisation: per-robot parameter factors drawn at reset (:class:`DomainRandomisation`; off).
    :param actuators: motor lag and control delay (:class:`ActuatorSpec`; off).
    :param sensing: measurement noise and neighbour-message delay/drops (:class:`SensingSpec`; off).
    :param disturbances: external pushes (:class:`DisturbanceSpec`; none). A bare tuple of
        :class:`Disturbance` is deprecated: it is converted (with a ``DeprecationWarning``).
    :param events: disturbance events drawn per episode on random robots (:class:`EventSpec`; none). See
        :mod:`sync_formation_env.events`.
    :param slip: the lateral friction limit (:class:`SlipSpec`; off: the robot never slips).
        See :mod:`sync_formation_env.slip`.
    :param friction_coefficient: deprecated, use ``slip=SlipSpec(friction_coefficient=μ)``: a ``μ`` given
        here is converted into ``slip`` (with a ``DeprecationWarning``). Always reads
        ``slip.friction_coefficient``.

    ``randomization`` is the deprecated spelling of ``randomisation``: accepted as a keyword (converted,
    with a ``DeprecationWarning``) and readable as a property.

    The robustness options ``actuators``, ``sensing``, ``disturbances`` and ``slip`` are engine plug-ins
    (:mod:`sync_formation_env.options`): the engine finds every field whose value is an
    :class:`~sync_formation_env.options.OptionSpec`, in field order.
    """

    n_robots: int = 4
    formation: FormationSpec = field(default_factory=FormationSpec)
    robot: RobotParams = field(default_factory=RobotParams)
    dt: float = 0.005
    frame_skip: int = 1
    integrator: str = "rk4"
    horizon: float = 10.0
    torque_limit: float = 50.0
    action_mode: str = NORMALISED
    action_interface: str = "torque"
    velocity_loop: VelocityLoopSpec = field(default_factory=VelocityLoopSpec)
    reward: RewardWeights = field(default_factory=RewardWeights)
    max_position_error: float = 10.0
    initial_heading: float = 0.0
    init_position_noise: float = 0.0
    init_heading_noise: float = 0.0
    randomisation: DomainRandomisation = field(default_factory=DomainRandomisation)
    actuators: ActuatorSpec = field(default_factory=ActuatorSpec)
    sensing: SensingSpec = field(default_factory=SensingSpec)
    disturbances: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    events: EventSpec = field(default_factory=EventSpec)
    slip: SlipSpec = field(default_factory=SlipSpec)
    friction_coefficient: float | None = None

    def __post_init__(self) -> None:
        check_int_at_least("n_robots", self.n_robots, 3)
        if not isinstance(self.formation, FormationSpec):
            raise ValueError(f"formation must be a FormationSpec, got {type(self.formation).__name__}")
        if not isinstance(self.robot, RobotParams):
            raise ValueError(f"robot must be a RobotParams, got {type(self.robot).__name__}")
        if not isinstance(self.reward, RewardWeights):
            raise ValueError(f"reward must be a RewardWeights, got {type(self.reward).__name__}")
        self.formation.resolve_phi(self.n_robots)
        self.robot.check_size(self.n_robots)
        check_finite("dt", self.dt, "in (0, 0.1] s")
        if not 0 < self.dt <= 0.1:
            raise ValueError(f"dt must be in (0, 0.1] s, got {self.dt!r}")
        check_int_at_least("frame_skip", self.frame_skip, 1)
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        check_finite("horizon", self.horizon, "finite and > 0 s")
        if self.horizon <= 0:
            raise ValueError(f"horizon must be finite and > 0 s, got {self.horizon!r}")
        if self.max_steps < 1:
            raise ValueError(f"horizon={self.horizon} s is shorter than one step of {self.control_dt} s")
        self._check_interface()
        check_positive_or_inf("max_position_error", self.max_position_error, "m")
        check_finite("initial_heading", self.initial_heading, "a finite angle in rad")
        check_nonneg("init_position_noise", self.init_position_noise)
        check_nonneg("init_heading_noise", self.init_heading_noise)
        self._check_robustness()

    def _check_interface(self) -> None:
        if isinstance(self.action_mode, str) and is_normalised(self.action_mode):
            object.__setattr__(self, "action_mode", _STORED_NORMALISED)
        elif self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        tl = self.torque_limit
        check_positive_or_inf("torque_limit", tl, "N·m")
        if self.action_interface not in ACTION_INTERFACES:
            raise ValueError(f"action_interface must be one of {ACTION_INTERFACES}, got {self.action_interface!r}")
        if not isinstance(self.velocity_loop, VelocityLoopSpec):
            raise ValueError(f"velocity_loop must be a VelocityLoopSpec, got {type(self.velocity_loop).__name__}")
        if self.velocity_loop.bandwidth * self.dt > 1.0:
            raise ValueError(
                f"velocity_loop.bandwidth={self.velocity_loop.bandwidth} 1/s is too fast for dt={self.dt} s "
                f"(needs bandwidth·dt <= 1, i.e. <= {1.0 / self.dt:g} 1/s)"
            )
        if math.isinf(tl) and is_normalised(self.action_mode) and self.action_interface == "torque":
            raise ValueError("torque_limit=inf needs action_mode='physical' (normalised torques need a finite limit)")

    def _check_robustness(self) -> None:
        self._convert_deprecated_options()
        for name, kind in (
            ("randomisation", DomainRandomisation),
            ("actuators", ActuatorSpec),
            ("sensing", SensingSpec),
            ("events", EventSpec),
            ("slip", SlipSpec),
        ):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        for _, spec in option_specs(self):
            spec.check_config(self)

    def _convert_deprecated_options(self) -> None:
        """Turn the deprecated forms (a bare tuple of pushes, ``friction_coefficient``) into spec objects."""
        d = self.disturbances
        if isinstance(d, (tuple, list)):
            if d and all(isinstance(x, Disturbance) for x in d):
                warn_deprecated(
                    "disturbances=(Disturbance(...), ...) is deprecated; use "
                    "disturbances=DisturbanceSpec(pushes=(...)) (same behaviour)"
                )
            object.__setattr__(self, "disturbances", DisturbanceSpec(pushes=tuple(d)))
        elif not isinstance(d, DisturbanceSpec):
            raise ValueError(f"disturbances must be a tuple of Disturbance or a DisturbanceSpec, got {d!r}")
        mu = self.friction_coefficient
        check_friction(mu)
        if not isinstance(self.slip, SlipSpec):
            return
        if mu is not None and not self.slip.enabled:
            warn_deprecated(
                f"friction_coefficient={mu!r} is deprecated; use slip=SlipSpec(friction_coefficient={mu!r}) "
                "(same behaviour)"
            )
            object.__setattr__(self, "slip", SlipSpec(friction_coefficient=mu))
        elif mu is not None and mu != self.slip.friction_coefficient:
            raise ValueError(
                f"friction_coefficient={mu!r} (deprecated) and slip.friction_coefficient="
                f"{self.slip.friction_coefficient!r} disagree; set slip=SlipSpec(friction_coefficient=...) only"
            )
        object.__setattr__(self, "friction_coefficient", self.slip.friction_coefficient)

    @property
    def randomization(self) -> DomainRandomisation:
        """Deprecated spelling of :attr:`randomisation` (the same spec)."""
        return self.randomisation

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
        check_finite("control_dt", control_dt, "a finite number > 0 s")
        if control_dt <= 0:
            raise ValueError(f"control_dt must be a finite number > 0 s, got {control_dt!r}")
        check_finite("dt", dt, "in (0, 0.1] s")
        if dt <= 0:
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
        names = extra + cls.field_names() + ("control_dt",) + tuple(_RENAMED_SETTINGS)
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
        kwargs = dict(kwargs)
        if "control_dt" in kwargs:
            kwargs["frame_skip"] = cls._frame_skip_of(kwargs.pop("control_dt"), kwargs, base)
        if "friction_coefficient" in kwargs and "slip" not in kwargs:  # the deprecated field overrides base's slip
            mu = kwargs["friction_coefficient"]
            check_friction(mu)
            warn_deprecated(
                f"friction_coefficient={mu!r} is deprecated; use slip=SlipSpec(friction_coefficient={mu!r}) "
                "(same behaviour)"
            )
            kwargs["slip"] = SlipSpec(friction_coefficient=mu)
        elif "slip" in kwargs and "friction_coefficient" not in kwargs and isinstance(kwargs["slip"], SlipSpec):
            kwargs["friction_coefficient"] = kwargs["slip"].friction_coefficient  # base's copy follows the new slip
        _rename_settings(kwargs)
        _warn_if_old_action_mode(kwargs.get("action_mode"))
        base = base if base is not None else cls()
        return dataclasses.replace(base, **kwargs)


#: settings renamed to the British spelling: old keyword -> field
_RENAMED_SETTINGS = {"randomization": "randomisation"}


def _rename_settings(kwargs: dict[str, Any]) -> None:
    """Replace (in place) each deprecated keyword of ``kwargs`` by its new name, with a ``DeprecationWarning``."""
    for old, new in _RENAMED_SETTINGS.items():
        if old in kwargs:
            if new in kwargs:
                raise ValueError(f"{old} is the deprecated spelling of {new}: give only {new}")
            warn_deprecated(f"the setting {old} is deprecated; use {new} (same behaviour)")
            kwargs[new] = kwargs.pop(old)


_dataclass_init = EnvConfig.__init__


@functools.wraps(_dataclass_init)
def _init_with_renamed_settings(self: EnvConfig, *args: Any, **kwargs: Any) -> None:
    _rename_settings(kwargs)
    _dataclass_init(self, *args, **kwargs)


EnvConfig.__init__ = _init_with_renamed_settings  # type: ignore[method-assign]
