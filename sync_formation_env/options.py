"""The robustness options as plug-ins of the engine: one small interface that the engine loops over.

Every option (actuator lag and delay, external pushes, slip, sensing and messages) is a frozen spec
dataclass held in one field of :class:`~sync_formation_env.config.EnvConfig`. A spec becomes an option of
the engine through its ``make_option(config, batch_size)`` method (the :class:`OptionSpec` protocol),
which returns an :class:`EngineOption` — or ``None`` when the spec is off, so that an environment with
no option takes the engine's plain path at full speed. The engine finds the specs by looking at the
fields of its config in their declared order (:func:`build_options`): a new option is one module (its
spec and its :class:`EngineOption`) and one config field, with no change to the engine.

The hooks, in the order the engine calls them during one control step; each is a no-op by default
and the engine calls only the hooks an option overrides:

| hook | called | does |
|---|---|---|
| :meth:`~EngineOption.reset` | at a reset, for the environments reset | clears the option's memory |
| :meth:`~EngineOption.draw` | at a reset, after ``reset``, with the reset environments' generators | draws the episode's randomness (e.g. disturbance events) |
| :meth:`~EngineOption.command` | once per control step | command (saturated torques or ``(v, ω)``) -> the command that reaches the drives (e.g. a delay) |
| :meth:`~EngineOption.motor_torque` | every physics step | commanded wheel torque -> applied wheel torque (e.g. motor lag) |
| :meth:`~EngineOption.forces` | every physics step, before integrating | adds wheel-torque equivalents and lateral forces to the :class:`PhysicsStep` |
| :meth:`~EngineOption.after_physics` | every physics step, after integrating | corrects the new state (e.g. sideways motion) |
| :meth:`~EngineOption.finish` | after the last physics step | corrects the reported Lagrange multipliers |
| :meth:`~EngineOption.measure` | at every evaluation, before the observation is built | replaces the state and errors the robots observe |
| :meth:`~EngineOption.amend_observation` | at every evaluation, after it is built | changes observation entries (e.g. neighbour messages) |

Options act in the order of their config fields, each hook in turn: an option that reads what another
wrote (slip reads the pushes' lateral force) comes after it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from .errors import FormationErrors
from .formation import FormationTargets
from .params import PhysicalParams

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig

__all__ = [
    "EngineOption", "OptionSpec", "PhysicsStep", "ObservationView", "HOOKS", "build_options", "option_specs",
    "overridden_hooks", "PHYSICS_HOOKS", "OBSERVATION_HOOKS",
]  # fmt: skip

#: the hooks of :class:`EngineOption` that act on the physics of a step, in calling order
PHYSICS_HOOKS = ("command", "motor_torque", "forces", "after_physics", "finish")
#: the hooks that act on what the robots observe, in calling order
OBSERVATION_HOOKS = ("measure", "amend_observation")
#: every hook of :class:`EngineOption`, in calling order
HOOKS = ("reset", "draw", *PHYSICS_HOOKS, *OBSERVATION_HOOKS)


@dataclass
class PhysicsStep:
    """What the options see and change during the physics steps of one control step (arrays ``(B, N, ...)``).

    :param state: robot states ``(B, N, 5)``: at the start of the physics step in :meth:`EngineOption.forces`,
        the integrated one in :meth:`EngineOption.after_physics` and :meth:`EngineOption.finish`.
    :param params: the robots' actual physical parameters.
    :param dt: physics step [s].
    :param control_dt: environment step [s].
    :param lateral_velocity: lateral (skid) velocity ``u`` ``(B, N)`` [m/s]; an option with sideways motion
        replaces it.
    :param slipping: ``(B, N)`` bool, whether each robot skidded during this control step so far.
    :param time: time at the start of the current physics step ``(B,)`` [s].
    :param torque: the applied wheel torques of the current physics step ``(B, N, 2)`` [N·m].
    :param total: ``torque`` plus the wheel-torque equivalents of external forces: what is integrated.
    :param lateral_force: external force along each robot's left normal ``F·n`` ``(B, N)`` [N], ``None``
        while no option has added one.
    """

    state: np.ndarray
    params: PhysicalParams
    dt: float
    control_dt: float
    lateral_velocity: np.ndarray
    slipping: np.ndarray
    time: np.ndarray | None = None
    torque: np.ndarray | None = None
    total: np.ndarray | None = None
    lateral_force: np.ndarray | None = None

    def add_lateral_force(self, force: np.ndarray) -> None:
        """Add ``force`` ``(B, N)`` [N] to the lateral external force (the first one is taken as it is)."""
        self.lateral_force = force if self.lateral_force is None else self.lateral_force + force

    def add_wheel_torque(self, torque: np.ndarray) -> None:
        """Add the wheel-torque equivalent ``torque`` ``(B, N, 2)`` [N·m] of an external wrench to ``total``."""
        self.total = self.total + torque


@dataclass
class ObservationView:
    """What the options see and change while the observations of the evaluated environments are built.

    :param state: true robot states of the evaluated rows ``(K, N, 5)``.
    :param targets: the formation targets of those rows.
    :param errors: their true formation errors.
    :param ids: ``None`` after a step of the whole batch; else the environments being reset.
    :param partial: the arrays hold only the rows ``ids`` (a reset of some environments), not all ``B``.
    :param robot_state: the true states of all ``B`` environments.
    :param measured_state: the measured states of all ``B`` environments (an option that measures replaces it).
    :param rngs: the generator of every environment (``None`` before its first reset).
    :param lateral_velocity: the rows' lateral velocities ``(K, N)``, ``None`` when no option moves sideways.
    :param seen_state: the states the observation is built from (default: ``state``).
    :param seen_errors: the errors it is built from (default: ``errors``).
    """

    state: np.ndarray
    targets: FormationTargets
    errors: FormationErrors
    ids: np.ndarray | None
    partial: bool
    robot_state: np.ndarray
    measured_state: np.ndarray
    rngs: list[np.random.Generator | None]
    lateral_velocity: np.ndarray | None
    seen_state: np.ndarray = dataclasses.field(default=None)  # type: ignore[assignment]
    seen_errors: FormationErrors = dataclasses.field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.seen_state is None:
            self.seen_state = self.state
        if self.seen_errors is None:
            self.seen_errors = self.errors


class EngineOption:
    """One robustness option inside the engine; override the hooks the option needs (module table).

    :param batch_size: ``B``.
    :param n_robots: ``N``.
    """

    #: whether the option gives the robots a lateral velocity (then the errors include it: ``q̇ = v h + u n``)
    lateral_motion: bool = False

    def __init__(self, batch_size: int, n_robots: int) -> None:
        self.batch_size = batch_size
        self.n_robots = n_robots

    def reset(self, ids: np.ndarray) -> None:
        """Clear the option's memory of environments ``ids``.

        :param ids: indices of the environments reset.
        """

    def draw(self, ids: np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Draw what the option needs for the new episodes of environments ``ids`` from their generators (after
        the reset's pose noise and parameter draws, so the streams of options without ``draw`` are unchanged).

        :param ids: indices of the environments reset.
        :param rngs: their generators, in the order of ``ids``.
        """

    def command(self, command: np.ndarray) -> np.ndarray:
        """The command ``(B, N, 2)`` that reaches the drives this control step.

        :param command: the clipped command in physical units (saturated wheel torques, or ``(v, ω)``).
        """
        return command

    def motor_torque(self, torque: np.ndarray) -> np.ndarray:
        """The wheel torques ``(B, N, 2)`` applied during this physics step.

        :param torque: the commanded wheel torques [N·m].
        """
        return torque

    def forces(self, step: PhysicsStep) -> None:
        """Add external forces to ``step`` before it is integrated (:meth:`PhysicsStep.add_wheel_torque`, ...).

        :param step: the physics step.
        """

    def after_physics(self, step: PhysicsStep) -> None:
        """Correct ``step.state`` (in place) or ``step.lateral_velocity`` after the integration.

        :param step: the physics step, with the integrated state.
        """

    def finish(self, step: PhysicsStep, lagrange: np.ndarray) -> None:
        """Correct the reported Lagrange multipliers ``(B, N, 3)`` in place at the end of the control step.

        :param step: the last physics step.
        :param lagrange: λ1, λ2, λ3 [N] computed from ``step``.
        """

    def measure(self, view: ObservationView) -> None:
        """Replace what the robots observe (``view.seen_state``, ``view.seen_errors``, ``view.measured_state``).

        :param view: the evaluation.
        """

    def amend_observation(self, view: ObservationView, obs: np.ndarray) -> None:
        """Change entries of the observations ``obs`` ``(K, N, OBS_DIM)`` in place.

        :param view: the evaluation.
        :param obs: the observations built from ``view.seen_state`` and ``view.seen_errors``.
        """


@runtime_checkable
class OptionSpec(Protocol):
    """A config field that is an engine option: a frozen spec with these two methods."""

    def check_config(self, config: EnvConfig) -> None:
        """Raise ``ValueError`` where the spec does not fit the rest of ``config`` (e.g. a robot index)."""

    def make_option(self, config: EnvConfig, batch_size: int) -> EngineOption | None:
        """The option for an engine of ``batch_size`` environments, or ``None`` when the spec is off."""


def option_specs(config: EnvConfig) -> list[tuple[str, OptionSpec]]:
    """``(field name, spec)`` of every field of ``config`` that is an :class:`OptionSpec`, in field order.

    :param config: the environment settings.
    """
    out = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, OptionSpec):
            out.append((f.name, value))
    return out


def build_options(config: EnvConfig, batch_size: int) -> tuple[EngineOption, ...]:
    """The enabled options of ``config`` for an engine of ``batch_size`` environments, in field order.

    :param config: the environment settings.
    :param batch_size: ``B``.
    :raises TypeError: a spec's ``make_option`` returned something other than an :class:`EngineOption` or ``None``.
    """
    out = []
    for name, spec in option_specs(config):
        option = spec.make_option(config, batch_size)
        if option is None:
            continue
        if not isinstance(option, EngineOption):
            raise TypeError(f"{name}.make_option must return an EngineOption or None, got {type(option).__name__}")
        out.append(option)
    return tuple(out)


def overridden_hooks(options: tuple[EngineOption, ...], hook: str) -> tuple:
    """The bound ``hook`` methods of the ``options`` that override it (the engine skips the no-ops).

    :param options: the options, in order.
    :param hook: one of :data:`HOOKS`.
    """
    if hook not in HOOKS:
        raise ValueError(f"hook must be one of {HOOKS}, got {hook!r}")
    base = getattr(EngineOption, hook)
    return tuple(getattr(o, hook) for o in options if getattr(type(o), hook) is not base)
