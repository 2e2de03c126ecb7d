"""An analytic tracking law at the velocity level, for tasks with the velocity interface.

The synchronous controller commands wheel torques; on a velocity task (``action_interface="velocity"``)
the fair analytic reference is a law that commands ``(v, ω)`` at the task's own control rate, as a
real robot stack would. This one is the classic look-ahead ("carrot") law of a unicycle, each robot
alone (no coupling), from the robot's own observation (body frame, :data:`OBS_INDEX`):

* aim point ``p = e + τ_a q̇^d`` — where the target will be ``τ_a`` seconds ahead, relative to the robot;
* ``v = q̇^d_fwd + k_v p_fwd`` — feed-forward of the target's forward speed plus a proportional term
  (negative when the aim point is behind: the robot backs up instead of turning around);
* ``ω = k_ω atan2(p_lat, |p_fwd| + d_0)`` — steer toward the aim point; ``|p_fwd|`` keeps the
  steering direction right when backing up, and ``d_0`` makes the steering vanish smoothly as the aim
  point reaches the robot (where the direction to it is undefined).

Gains (:class:`VelocityLawGains`): ``k_v = 2 /s``, ``k_ω = 4 /s``, ``τ_a = 0.3 s``, ``d_0 = 0.3 m``;
set once from the robot's scale (loop bandwidth 20 /s, a few metres of formation), not tuned on any
evaluation seed. Commands are normalised by the velocity limits and clipped to the action box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sync_formation_env._validate import check_positive
from sync_formation_env.config import EnvConfig, is_normalised
from sync_formation_env.observation import OBS_INDEX

from .policy import check_obs, reset_ids

__all__ = ["VelocityLawGains", "VelocityTrackingPolicy"]

_E_FWD, _E_LAT = OBS_INDEX["e_fwd"], OBS_INDEX["e_lat"]
_QD_FWD, _QD_LAT = OBS_INDEX["qd_dot_fwd"], OBS_INDEX["qd_dot_lat"]


@dataclass(frozen=True)
class VelocityLawGains:
    """Gains of :class:`VelocityTrackingPolicy` (all finite and > 0).

    :param k_v: forward gain [1/s].
    :param k_w: steering gain [1/s].
    :param lookahead: ``τ_a`` [s], how far ahead along the target's velocity the robot aims.
    :param soft_distance: ``d_0`` [m], below which the steering fades out.
    """

    k_v: float = 2.0
    k_w: float = 4.0
    lookahead: float = 0.3
    soft_distance: float = 0.3

    def __post_init__(self) -> None:
        for name in ("k_v", "k_w", "lookahead", "soft_distance"):
            check_positive(f"VelocityLawGains.{name}", getattr(self, name))


class VelocityTrackingPolicy:
    """The look-ahead velocity law (module docstring); needs ``action_interface="velocity"``.

    :param config: the environment settings (velocity limits, action units).
    :param gains: the law's gains.
    """

    def __init__(self, config: EnvConfig, gains: VelocityLawGains | None = None) -> None:
        if config.action_interface != "velocity":
            raise ValueError(
                "the velocity_tracking law commands (v, ω): it needs action_interface='velocity', "
                f"got {config.action_interface!r}"
            )
        self.n_robots = config.n_robots
        self.gains = gains or VelocityLawGains()
        v_max, w_max = config.velocity_loop.limits(config.robot)
        self.limits = np.array([v_max, w_max])
        self.normalised = is_normalised(config.action_mode)

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        reset_ids(batch_size, env_ids)  # stateless: only validates

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = check_obs(obs, self.n_robots)
        g = self.gains
        p_fwd = x[..., _E_FWD] + g.lookahead * x[..., _QD_FWD]
        p_lat = x[..., _E_LAT] + g.lookahead * x[..., _QD_LAT]
        v = x[..., _QD_FWD] + g.k_v * p_fwd
        w = g.k_w * np.arctan2(p_lat, np.abs(p_fwd) + g.soft_distance)
        cmd = np.clip(np.stack((v, w), axis=-1), -self.limits, self.limits)
        if self.normalised:
            cmd = cmd / self.limits
        return cmd.astype(np.float32)
