"""A PPO policy whose Gaussian mean is kept inside the action limits by an auxiliary loss (``--bound-loss-coef``).

stable-baselines3 samples ``a ~ N(μ, σ²)`` and clips ``a`` to the action box before the environment sees it; the
log-probability in the PPO loss is the unclipped sample's. Once ``μ`` has drifted beyond a limit by a few ``σ``,
every sample is clipped to the same action, the advantage no longer depends on where the sample fell, and the
gradient on ``μ`` is noise with mean zero: nothing pulls the mean back. From-scratch IPPO on
``paper-vel-50ms-v0`` ends there: its yaw-rate mean sits at 1.3–2.5 times the limit (σ = 0.18 of it), so its
robots spin at the limit for the whole episode (docs/leaderboard.md). The loss

    L_bound = coef · mean over the batch of Σ_k max(|μ_k| − 1, 0)²

(the bounds loss of rl_games' PPO, with the bound at the limit itself) is zero inside the box and pulls a mean
that left it back to the limit, where samples fall on both sides again. It is added to SB3's PPO loss exactly,
through a gradient hook on ``μ`` where the policy builds its distribution (the hook is attached only where gradients
are taken, i.e. in PPO's update), so SB3's update itself is not copied or changed; the rollouts and the
deterministic action are untouched.
"""

from __future__ import annotations

from typing import Any

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = ["BoundLossPolicy", "attach_bound_loss"]


def attach_bound_loss(mean: th.Tensor, coef: float) -> th.Tensor:
    """Make the backward pass through ``mean`` ``(B, A)`` add the gradient of ``coef · mean_b Σ max(|μ| − 1, 0)²``.

    :returns: ``mean`` itself (the forward values are unchanged).
    """
    if coef > 0 and mean.requires_grad and th.is_grad_enabled():
        excess = (mean.detach().abs() - 1.0).clamp_min(0.0)
        extra = coef * 2.0 * excess * mean.detach().sign() / mean.shape[0]
        mean.register_hook(lambda g: g + extra)
    return mean


def bound_loss(mean: th.Tensor, coef: float) -> th.Tensor:
    """The loss whose gradient :func:`attach_bound_loss` adds (for logging and tests)."""
    return coef * (mean.abs() - 1.0).clamp_min(0.0).pow(2).sum(dim=-1).mean()


class BoundLossPolicy(ActorCriticPolicy):
    """SB3's ``MlpPolicy`` with the bounds loss on its Gaussian mean (module doc).

    :param bound_loss_coef: ``coef`` (finite, >= 0; 0: the plain policy).
    :raises ValueError: a negative or non-finite coefficient, or an action distribution other than the diagonal
        Gaussian (gSDE, the squashed output).
    """

    def __init__(self, *args: Any, bound_loss_coef: float = 0.0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not (isinstance(bound_loss_coef, (int, float)) and 0 <= bound_loss_coef < float("inf")):
            raise ValueError(f"bound_loss_coef must be a finite number >= 0, got {bound_loss_coef!r}")
        if bound_loss_coef and not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("the bounds loss acts on a diagonal Gaussian's mean: no gSDE, no squashed output")
        self.bound_loss_coef = float(bound_loss_coef)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(bound_loss_coef=self.bound_loss_coef)
        return data

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        if not self.bound_loss_coef:
            return super()._get_action_dist_from_latent(latent_pi)
        mean = attach_bound_loss(self.action_net(latent_pi), self.bound_loss_coef)  # a no-op outside gradient mode
        return self.action_dist.proba_distribution(mean, self.log_std)
