"""Actuator imperfections: a control delay of ``k`` steps and first-order motor lag.

The chain from action to wheel torque is::

    action ──clip/scale/saturate──> τ_cmd(t) ──delay k steps──> τ_cmd(t − k·Δt) ──motor lag T_m──> τ

* **Control delay** (``control_delay = k`` environment steps): the command issued at step ``t`` acts
  at step ``t + k``. Until ``k`` commands have been issued after a reset the motors receive zero.
* **Motor lag** (``motor_time_constant = T_m`` [s]): the applied torque follows the (delayed)
  command through ``T_m τ̇ = τ_cmd − τ``, discretised exactly for a command held over each physics
  step ``dt``: ``τ ← τ + (1 − e^{−dt/T_m}) (τ_cmd − τ)``, after which ``τ`` is held for that step.
  The torque is a convex combination of saturated commands, so it never exceeds ``±τ_max``. At reset
  ``τ = 0``.

The torque limit itself is :attr:`EnvConfig.torque_limit <sync_formation_env.config.EnvConfig>`.
``T_m = 0`` and ``k = 0`` (the defaults) switch both off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._validate import check_int_nonneg, check_nonneg
from .options import EngineOption

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig

__all__ = ["ActuatorSpec", "ActuatorState", "ActuatorOption"]

_MAX_DELAY = 1000


@dataclass(frozen=True)
class ActuatorSpec:
    """Actuator model.

    :param motor_time_constant: ``T_m`` [s], >= 0 (0: torque follows the command instantly).
    :param control_delay: ``k``, delay of the command in environment steps, integer in [0, 1000].
    """

    motor_time_constant: float = 0.0
    control_delay: int = 0

    def __post_init__(self) -> None:
        check_nonneg("actuators.motor_time_constant", self.motor_time_constant)
        check_int_nonneg("actuators.control_delay", self.control_delay, _MAX_DELAY)

    @property
    def enabled(self) -> bool:
        """Whether the motors lag or the commands are delayed."""
        return self.motor_time_constant > 0 or self.control_delay > 0

    def check_config(self, config: EnvConfig) -> None:
        """Nothing to check against the rest of the settings.

        :param config: the environment settings.
        """

    def make_option(self, config: EnvConfig, batch_size: int) -> ActuatorOption | None:
        """The engine option (``None`` when both effects are off).

        :param config: the environment settings.
        :param batch_size: ``B``.
        """
        return ActuatorOption(self, batch_size, config.n_robots, config.dt) if self.enabled else None


class ActuatorState:
    """Per-environment actuator memory: the delay line ``(k, B, N, 2)`` and the lagged torque ``(B, N, 2)``.

    :param spec: the actuator model.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    :param dt: physics step [s].
    """

    def __init__(self, spec: ActuatorSpec, batch_size: int, n_robots: int, dt: float) -> None:
        self.spec = spec
        self.queue = np.zeros((spec.control_delay, batch_size, n_robots, 2))
        self.torque = np.zeros((batch_size, n_robots, 2))
        self._head = 0
        self.alpha = 1.0 if spec.motor_time_constant == 0 else -math.expm1(-dt / spec.motor_time_constant)

    def reset(self, ids: np.ndarray) -> None:
        """Empty the delay line and zero the torque of environments ``ids``."""
        self.queue[:, ids] = 0.0
        self.torque[ids] = 0.0

    def delay(self, command: np.ndarray) -> np.ndarray:
        """Push this step's command ``(B, N, 2)``; return the one issued ``k`` steps ago."""
        if self.spec.control_delay == 0:
            return command
        out = self.queue[self._head].copy()
        self.queue[self._head] = command
        self._head = (self._head + 1) % self.spec.control_delay
        return out

    def lag(self, command: np.ndarray) -> np.ndarray:
        """Advance the motor torque by one physics step towards ``command``; return the held torque."""
        if self.spec.motor_time_constant == 0:
            self.torque = command.copy()
        else:
            self.torque = self.torque + self.alpha * (command - self.torque)
        return self.torque


class ActuatorOption(EngineOption):
    """The actuator model inside the engine: delays each control step's command, lags each physics step's torque.

    :param spec: the actuator model.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    :param dt: physics step [s].
    """

    def __init__(self, spec: ActuatorSpec, batch_size: int, n_robots: int, dt: float) -> None:
        super().__init__(batch_size, n_robots)
        self.memory = ActuatorState(spec, batch_size, n_robots, dt)

    def reset(self, ids: np.ndarray) -> None:
        self.memory.reset(ids)

    def command(self, command: np.ndarray) -> np.ndarray:
        return self.memory.delay(command)

    def motor_torque(self, torque: np.ndarray) -> np.ndarray:
        return self.memory.lag(torque)
