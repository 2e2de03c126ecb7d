"""Imperfect sensing and communication: noisy self-measurement and delayed / dropped neighbour messages.

**Measurement noise.** Each robot measures its own state with independent Gaussian noise, drawn every
step from its environment's generator: position ``x, y`` (std ``position_noise`` [m]), heading ``θ``
(``heading_noise`` [rad]), forward speed ``v`` (``speed_noise`` [m/s]) and yaw rate ``ω``
(``yaw_rate_noise`` [rad/s]). Every *own* entry of the observation (``v``, ``ω``, ``cos θ``, ``sin θ``,
``e_i``, ``ė_i`` and the body-frame rotations of the targets) is computed from the measured state, so
the observation stays self-consistent (``cos²θ + sin²θ = 1``). The formation schedule (``q^d``, ``c_i``
and their derivatives, ``m(t)``) is known exactly. Rewards and termination use the true state.

**Messages.** Every step each robot ``j`` broadcasts the pair ``μ_j = (c_j e_j, d/dt(c_j e_j))`` computed
from its own measurement. Robot ``i`` keeps the last message it received on each of its two links
(from ``i−1`` and from ``i+1``). A message takes ``message_delay = d`` environment steps to arrive, and
each link independently loses each message with probability ``message_drop_prob``; a lost message
leaves the last received value in place. The synchronisation terms of robot ``i``'s observation are
then formed from its own fresh value and the received ones:

    ε_i     = c_i e_i − ĉe_{i+1},        ε̇_i     = d/dt(c_i e_i) − ĉė_{i+1}
    ε_{i−1} = ĉe_{i−1} − c_i e_i,        ε̇_{i−1} = ĉė_{i−1} − d/dt(c_i e_i)

where ``ĉe_j``, ``ĉė_j`` are the last received values. At reset every link holds the robots' reset-time
broadcast, and until ``d`` steps have passed the arriving message is that one. With every option at
zero the observation is exactly the noise-free one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ._validate import check_int_nonneg, check_nonneg, check_probability
from .errors import FormationErrors, compute_errors, ring_next, ring_prev
from .observation import OBS_SLICES
from .options import EngineOption, ObservationView

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .config import EnvConfig

__all__ = ["SensingSpec", "SensingOption", "MessageChannel", "broadcast_of", "measure", "SYNC_COLUMNS"]

#: the observation columns that neighbour messages feed: ε_i, ε_{i−1}, ε̇_i, ε̇_{i−1}
SYNC_COLUMNS = OBS_SLICES["sync"]

_MAX_DELAY = 1000


@dataclass(frozen=True)
class SensingSpec:
    """Sensing and communication model (all zero: perfect, instantaneous).

    :param position_noise: std of the measured x, y [m], >= 0.
    :param heading_noise: std of the measured heading [rad], >= 0.
    :param speed_noise: std of the measured forward speed [m/s], >= 0.
    :param yaw_rate_noise: std of the measured yaw rate [rad/s], >= 0.
    :param message_delay: neighbour-message latency in environment steps, integer in [0, 1000].
    :param message_drop_prob: probability that a link loses a message, in [0, 1).
    """

    position_noise: float = 0.0
    heading_noise: float = 0.0
    speed_noise: float = 0.0
    yaw_rate_noise: float = 0.0
    message_delay: int = 0
    message_drop_prob: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_noise", "heading_noise", "speed_noise", "yaw_rate_noise"):
            check_nonneg(f"sensing.{name}", getattr(self, name))
        check_int_nonneg("sensing.message_delay", self.message_delay, _MAX_DELAY)
        check_probability("sensing.message_drop_prob", self.message_drop_prob)

    @property
    def noise_std(self) -> np.ndarray:
        """Std per state entry ``(x, y, θ, v, ω)``, shape ``(5,)``."""
        p, h, s, w = self.position_noise, self.heading_noise, self.speed_noise, self.yaw_rate_noise
        return np.array([p, p, h, s, w])

    @property
    def noisy(self) -> bool:
        """Whether any measurement is noisy."""
        return bool(np.any(self.noise_std > 0))

    @property
    def messages_imperfect(self) -> bool:
        """Whether neighbour messages are delayed or dropped."""
        return self.message_delay > 0 or self.message_drop_prob > 0

    @property
    def enabled(self) -> bool:
        """Whether observations differ from the perfect ones."""
        return self.noisy or self.messages_imperfect

    def check_config(self, config: EnvConfig) -> None:
        """Nothing to check against the rest of the settings.

        :param config: the environment settings.
        """

    def make_option(self, config: EnvConfig, batch_size: int) -> SensingOption | None:
        """The engine option (``None`` with perfect sensing and messages).

        :param config: the environment settings.
        :param batch_size: ``B``.
        """
        return SensingOption(self, batch_size, config.n_robots) if self.enabled else None


class SensingOption(EngineOption):
    """Sensing inside the engine: the robots observe their measured state, and their neighbours through messages.

    Rewards and termination keep the true state; only the observation changes.

    :param spec: the sensing model.
    :param batch_size: ``B``.
    :param n_robots: ``N``.
    """

    def __init__(self, spec: SensingSpec, batch_size: int, n_robots: int) -> None:
        super().__init__(batch_size, n_robots)
        self.spec = spec
        self.channel = MessageChannel(spec, batch_size, n_robots)

    def measure(self, view: ObservationView) -> None:
        spec = self.spec
        if not spec.noisy:
            view.measured_state = view.robot_state
            return
        if view.ids is None:  # a step: every environment measures anew
            view.measured_state = measure(view.robot_state, spec, view.rngs)  # type: ignore[arg-type]
        else:  # a reset: the reset environments measure anew (a copy; the others keep their measurement)
            measured = view.measured_state.copy()
            rngs = [view.rngs[i] for i in view.ids]
            measured[view.ids] = measure(view.robot_state[view.ids], spec, rngs)  # type: ignore[arg-type]
            view.measured_state = measured
        view.seen_state = view.measured_state[view.ids] if view.partial else view.measured_state
        view.seen_errors = compute_errors(view.seen_state, view.targets, lateral_velocity=view.lateral_velocity)

    def amend_observation(self, view: ObservationView, obs: np.ndarray) -> None:
        if not self.spec.messages_imperfect:
            return
        message = broadcast_of(view.seen_errors)
        if view.ids is None:
            self.channel.transmit(message, view.rngs)  # type: ignore[arg-type]
        else:
            self.channel.reset(view.ids, message if view.partial else message[view.ids])
        obs[..., SYNC_COLUMNS] = self.channel.sync_terms(view.seen_errors, view.ids if view.partial else None)


def measure(state: np.ndarray, spec: SensingSpec, rngs: list[np.random.Generator]) -> np.ndarray:
    """The measured state ``(B, N, 5)``: ``state`` plus noise, one draw per environment from its generator."""
    std = spec.noise_std
    if not np.any(std > 0):
        return state
    out = state.copy()
    cols = np.flatnonzero(std > 0)
    n = state.shape[1]
    for k, rng in enumerate(rngs):
        view = out[k]
        view[:, cols] += rng.standard_normal((n, cols.size)) * std[cols]
    return out


class MessageChannel:
    """The neighbour links of ``B`` environments: broadcast history and last received messages.

    A message is the 4-vector ``(c e, d/dt(c e))`` per robot; arrays are ``(B, N, 4)``.
    """

    def __init__(self, spec: SensingSpec, batch_size: int, n_robots: int) -> None:
        self.spec = spec
        d = spec.message_delay
        self.history = np.zeros((d + 1, batch_size, n_robots, 4))  # ring buffer of broadcasts
        self._head = 0  # index of the newest broadcast
        self.from_next = np.zeros((batch_size, n_robots, 4))  # robot i's last message from i+1
        self.from_prev = np.zeros((batch_size, n_robots, 4))  # robot i's last message from i−1

    def reset(self, ids: np.ndarray, broadcast: np.ndarray) -> None:
        """Fill every slot and link of environments ``ids`` with their reset-time ``broadcast`` ``(len(ids), N, 4)``."""
        self.history[:, ids] = broadcast[None]
        self.from_next[ids] = ring_next(broadcast)
        self.from_prev[ids] = ring_prev(broadcast)

    def transmit(self, broadcast: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Record this step's ``broadcast`` ``(B, N, 4)`` and deliver the messages that arrive now."""
        d = self.spec.message_delay
        self._head = (self._head + 1) % (d + 1)
        self.history[self._head] = broadcast
        arriving = self.history[(self._head - d) % (d + 1)]
        nxt, prv = ring_next(arriving), ring_prev(arriving)
        p = self.spec.message_drop_prob
        if p == 0:
            self.from_next[:] = nxt
            self.from_prev[:] = prv
            return
        n = broadcast.shape[1]
        for k, rng in enumerate(rngs):
            keep = rng.random((2, n)) >= p
            self.from_next[k, keep[0]] = nxt[k, keep[0]]
            self.from_prev[k, keep[1]] = prv[k, keep[1]]

    def sync_terms(self, err: FormationErrors, ids: np.ndarray | None = None) -> np.ndarray:
        """Robot-side ``(ε_i, ε_{i−1}, ε̇_i, ε̇_{i−1})`` from fresh own values and received ones, ``(B, N, 8)``.

        :param ids: the environments ``err`` belongs to (``None``: all of them, in order).
        """
        nxt, prv = (self.from_next, self.from_prev) if ids is None else (self.from_next[ids], self.from_prev[ids])
        out = np.empty(err.ce.shape[:2] + (8,))
        out[..., 0:2] = err.ce - nxt[..., 0:2]
        out[..., 2:4] = prv[..., 0:2] - err.ce
        out[..., 4:6] = err.ce_dot - nxt[..., 2:4]
        out[..., 6:8] = prv[..., 2:4] - err.ce_dot
        return out


def broadcast_of(err: FormationErrors) -> np.ndarray:
    """Each robot's message ``(c e, d/dt(c e))``, shape ``(B, N, 4)``."""
    return np.concatenate([err.ce, err.ce_dot], axis=-1)
