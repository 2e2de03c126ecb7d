"""A PPO policy built to respect the robot's heading-reversal symmetry (``--mirror-symmetry``).

:mod:`sync_formation_env.symmetry` writes out the map ``M`` (the robot turned round, driving the other
way) under which the tasks' dynamics and reward are unchanged. :class:`MirrorSymmetricPolicy` is
stable-baselines3's MLP actor-critic made exactly equivariant by averaging over that two-element group:

    mean(o) = ½ (f(o) + M_a f(M o)),        V(o) = ½ (g(o) + g(M o))

with ``f`` and ``g`` the usual actor and critic networks, so ``mean(M o) = M_a mean(o)`` and
``V(M o) = V(o)`` for any weights. What the policy learns driving forwards it knows driving backwards,
without having to find out that reversing works. (On ``paper-vel-50ms-v0`` that did not change IPPO's result:
its robots spin rather than turn round; docs/leaderboard.md, "The learned robots spin".) The Gaussian's
state-independent standard deviation is left as it is.

The observations reach the policy normalised (VecNormalize). ``M`` commutes with that normalisation
only if the flipped columns have mean 0, so the statistics are those of the observations together
with their mirror images (:class:`MirroredRunningMeanStd`: the statistics data augmentation by ``M``
would give), which makes the normalised mirror image the mirror image of the normalised observation.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import FlattenExtractor

from .bound_policy import BoundLossPolicy, attach_bound_loss

__all__ = ["MirrorSymmetricPolicy", "MirroredRunningMeanStd"]


class MirroredRunningMeanStd(RunningMeanStd):
    """VecNormalize's running statistics of a batch and its mirror image ``signs · batch`` together.

    The mean of a flipped column is then exactly 0 and the variances are those of the augmented data.

    :param signs: ``(D,)`` of ±1, the observation's mirror map.
    """

    def __init__(self, signs: Sequence[float], epsilon: float = 1e-4) -> None:
        s = np.asarray(signs, dtype=np.float64)
        if s.ndim != 1 or not np.all(np.abs(s) == 1.0):
            raise ValueError(f"signs must be a 1-D array of +1 and -1, got {signs!r}")
        super().__init__(epsilon=epsilon, shape=s.shape)
        self.signs = s

    def update(self, arr: np.ndarray) -> None:
        super().update(np.concatenate([arr, arr * self.signs]))


class MirrorSymmetricPolicy(BoundLossPolicy):
    """SB3's ``MlpPolicy`` averaged over the mirror map: an equivariant mean action and an invariant value
    (with the optional bounds loss of :class:`~training.sb3.bound_policy.BoundLossPolicy` on the averaged mean).

    :param obs_signs: ``(D,)`` ±1 mirror map of the (flat) observation, ``D`` its size.
    :param action_matrix: ``(A, A)`` matrix ``M_a`` of the action's mirror map (its own inverse).
    :raises ValueError: mismatched sizes, gSDE or a squashed output (only the diagonal Gaussian is averaged),
        or a feature extractor other than the flat one shared by actor and critic.
    """

    def __init__(self, *args: Any, obs_signs: Sequence[float], action_matrix: Sequence[Sequence[float]],
                 **kwargs: Any) -> None:  # fmt: skip
        super().__init__(*args, **kwargs)
        signs = th.as_tensor(np.asarray(obs_signs, dtype=np.float32))
        matrix = th.as_tensor(np.asarray(action_matrix, dtype=np.float32))
        obs_dim = int(np.prod(self.observation_space.shape))
        act_dim = int(np.prod(self.action_space.shape))
        if signs.shape != (obs_dim,) or not bool(th.all(signs.abs() == 1)):
            raise ValueError(f"obs_signs must be {obs_dim} values of +1 or -1, got shape {tuple(signs.shape)}")
        if matrix.shape != (act_dim, act_dim) or not th.allclose(matrix @ matrix, th.eye(act_dim)):
            raise ValueError(f"action_matrix must be a ({act_dim}, {act_dim}) matrix that is its own inverse")
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("MirrorSymmetricPolicy averages a diagonal Gaussian: no gSDE, no squashed output")
        if not (self.share_features_extractor and isinstance(self.features_extractor, FlattenExtractor)):
            raise ValueError("MirrorSymmetricPolicy needs the flat feature extractor shared by actor and critic")
        self.obs_signs = [float(s) for s in signs]
        self.action_matrix = matrix.tolist()
        self.register_buffer("_signs", signs, persistent=False)
        self.register_buffer("_matrix_t", matrix.T.contiguous(), persistent=False)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(obs_signs=self.obs_signs, action_matrix=self.action_matrix)
        return data

    def _pair(self, obs: th.Tensor) -> th.Tensor:
        """The features of the batch stacked over those of its mirror image, ``(2B, D)``."""
        x = self.extract_features(obs)
        return th.cat([x, x * self._signs])

    def _mean(self, latent_pi: th.Tensor) -> th.Tensor:
        m = self.action_net(latent_pi)
        n = m.shape[0] // 2
        return 0.5 * (m[:n] + m[n:] @ self._matrix_t)

    def _value(self, latent_vf: th.Tensor) -> th.Tensor:
        v = self.value_net(latent_vf)
        n = v.shape[0] // 2
        return 0.5 * (v[:n] + v[n:])

    def _dist(self, mean: th.Tensor) -> Distribution:
        # the bounds loss's hook is attached only where gradients are taken (PPO's update)
        return self.action_dist.proba_distribution(attach_bound_loss(mean, self.bound_loss_coef), self.log_std)

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        latent_pi, latent_vf = self.mlp_extractor(self._pair(obs))
        distribution = self._dist(self._mean(latent_pi))
        actions = distribution.get_actions(deterministic=deterministic)
        log_prob = distribution.log_prob(actions)
        return actions.reshape((-1, *self.action_space.shape)), self._value(latent_vf), log_prob

    def evaluate_actions(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor, th.Tensor | None]:
        latent_pi, latent_vf = self.mlp_extractor(self._pair(obs))
        distribution = self._dist(self._mean(latent_pi))
        return self._value(latent_vf), distribution.log_prob(actions), distribution.entropy()

    def get_distribution(self, obs: th.Tensor) -> Distribution:
        return self._dist(self._mean(self.mlp_extractor.forward_actor(self._pair(obs))))

    def predict_values(self, obs: th.Tensor) -> th.Tensor:
        return self._value(self.mlp_extractor.forward_critic(self._pair(obs)))
