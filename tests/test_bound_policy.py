"""The bounds loss on the PPO Gaussian's mean (training.sb3.bound_policy, TrainConfig.bound_loss_coef)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from training.config import TrainConfig  # noqa: E402
from training.sb3.bound_policy import BoundLossPolicy, attach_bound_loss, bound_loss  # noqa: E402
from training.sb3.train import _make_model, make_training_env, train  # noqa: E402


def test_the_hook_adds_exactly_the_gradient_of_the_bounds_loss():
    mu = torch.tensor([[1.5, -0.2], [-2.0, 0.9], [0.3, 1.2]], requires_grad=True)
    w = torch.randn(3, 2, generator=torch.Generator().manual_seed(0))
    (attach_bound_loss(mu * 1.0, 0.7) * w).sum().backward()
    hooked = mu.grad.clone()
    mu.grad = None
    ((mu * w).sum() + bound_loss(mu, 0.7)).backward()
    torch.testing.assert_close(hooked, mu.grad)
    assert float(bound_loss(torch.tensor([[0.9, -1.0]]), 5.0)) == 0.0  # zero inside the limits
    assert float(bound_loss(torch.tensor([[1.5, -3.0]]), 2.0)) == pytest.approx(2.0 * (0.25 + 4.0))


def _model(tmp_path, coef):
    cfg = TrainConfig(task="paper-vel-50ms-v0", mode="scratch", num_envs=2, n_steps=8, batch_size=64, n_epochs=1,
                      total_timesteps=64, out_dir=str(tmp_path), name=f"b{coef}", progress=False,
                      bound_loss_coef=coef)  # fmt: skip
    venv = make_training_env(cfg)
    return _make_model(cfg, venv), venv


def test_the_policy_update_pulls_a_mean_beyond_the_limits_back(tmp_path):
    """The same PPO surrogate's gradient with and without the bounds loss differs by the bounds loss's own gradient,
    and only where the mean is out of the limits."""
    obs = torch.randn(128, 29, generator=torch.Generator().manual_seed(1))
    actions = torch.randn(128, 2, generator=torch.Generator().manual_seed(2))
    grads = {}
    for coef in (0.0, 2.0):
        model, venv = _model(tmp_path, coef)
        assert isinstance(model.policy, BoundLossPolicy) == (coef > 0)
        with torch.no_grad():
            model.policy.action_net.bias.copy_(torch.tensor([1.8, 0.0]))  # v's mean beyond its limit, ω's inside
        _, log_prob, _ = model.policy.evaluate_actions(obs, actions)
        (-log_prob.mean()).backward()
        grads[coef] = model.policy.action_net.bias.grad.clone()
        venv.close()
    with torch.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
    excess = (mean.abs() - 1).clamp_min(0)
    want = 2.0 * 2.0 * (excess * mean.sign()).mean(dim=0)
    torch.testing.assert_close(grads[2.0] - grads[0.0], want, atol=1e-5, rtol=1e-4)
    assert float(want[0]) > 0 and float(want[1]) == 0.0


def test_a_bound_model_trains_saves_and_reloads_with_its_coefficient(tmp_path):
    from stable_baselines3 import PPO

    cfg = TrainConfig(task="paper-vel-50ms-v0", mode="scratch", num_envs=2, n_steps=8, batch_size=64, n_epochs=1,
                      total_timesteps=128, out_dir=str(tmp_path), name="bound", progress=False,
                      bound_loss_coef=0.5)  # fmt: skip
    run = train(cfg)
    reloaded = PPO.load(str(run / "model.zip"), device="cpu")
    assert isinstance(reloaded.policy, BoundLossPolicy) and reloaded.policy.bound_loss_coef == 0.5
    assert TrainConfig.from_json((run / "config.json").read_text()).bound_loss_coef == 0.5
    act, _ = reloaded.predict(np.zeros((3, 29), dtype=np.float32), deterministic=True)
    assert act.shape == (3, 2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(bound_loss_coef=-1.0), "bound_loss_coef must be a finite number >= 0"),
        (dict(bound_loss_coef=float("inf")), "bound_loss_coef must be a finite number >= 0"),
        (dict(bound_loss_coef=True), "bound_loss_coef must be a finite number >= 0"),
        (dict(bound_loss_coef=1.0, sde_sample_freq=4), "bound_loss_coef is a PPO option"),
        (dict(bound_loss_coef=1.0, algo="sac"), "bound_loss_coef is a PPO option"),
    ],
)
def test_bad_bound_loss_settings_are_refused_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(mode="scratch", **kwargs)
