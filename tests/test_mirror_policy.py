"""The mirror-symmetric PPO policy (training.sb3.mirror_policy, TrainConfig.mirror_symmetry)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from sync_formation_env.symmetry import mirror_action_matrix, mirror_observation_signs  # noqa: E402
from sync_formation_env.tasks import make_task  # noqa: E402
from training.config import TrainConfig  # noqa: E402
from training.sb3.mirror_policy import MirroredRunningMeanStd, MirrorSymmetricPolicy  # noqa: E402
from training.sb3.train import _make_model, make_training_env, train  # noqa: E402

TASK = {"velocity": "paper-vel-50ms-v0", "torque": "paper-torque-5ms-v0"}


def _model(tmp_path, interface: str, mirror: bool = True):
    cfg = TrainConfig(task=TASK[interface], mode="scratch", num_envs=2, n_steps=8, batch_size=64, n_epochs=1,
                      total_timesteps=64, out_dir=str(tmp_path), name=f"m_{interface}", progress=False,
                      mirror_symmetry=mirror)  # fmt: skip
    venv = make_training_env(cfg)
    model = _make_model(cfg, venv)
    with torch.no_grad():  # random weights everywhere (the action layer starts at zero)
        g = torch.Generator().manual_seed(1)
        for p in model.policy.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.5)
    return model, venv


@pytest.mark.parametrize("interface", ["velocity", "torque"])
def test_the_mean_action_is_equivariant_and_the_value_invariant_for_any_weights(tmp_path, interface):
    model, venv = _model(tmp_path, interface)
    assert isinstance(model.policy, MirrorSymmetricPolicy)
    obs = torch.randn(256, 29, generator=torch.Generator().manual_seed(0))
    signs = torch.as_tensor(mirror_observation_signs())
    m = torch.as_tensor(mirror_action_matrix(interface), dtype=torch.float32)
    with torch.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
        mean_m = model.policy.get_distribution(obs * signs).distribution.mean
        _, values, _ = model.policy(obs, deterministic=True)
        values_m = model.policy.predict_values(obs * signs)
        ev_values, log_p, _ = model.policy.evaluate_actions(obs * signs, mean_m)
    assert float(mean.abs().mean()) > 0.1  # the check is not of a policy that outputs zeros
    torch.testing.assert_close(mean_m, mean @ m.T, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(values_m, values, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(ev_values, values, atol=1e-5, rtol=1e-5)
    assert log_p.shape == (256,)
    venv.close()


def test_the_plain_policy_is_not_equivariant(tmp_path):
    """The property above is the averaging's: SB3's MlpPolicy with the same random weights does not have it."""
    model, venv = _model(tmp_path, "velocity", mirror=False)
    obs = torch.randn(256, 29, generator=torch.Generator().manual_seed(0))
    signs = torch.as_tensor(mirror_observation_signs())
    m = torch.as_tensor(mirror_action_matrix("velocity"), dtype=torch.float32)
    with torch.no_grad():
        mean = model.policy.get_distribution(obs).distribution.mean
        mean_m = model.policy.get_distribution(obs * signs).distribution.mean
    assert not torch.allclose(mean_m, mean @ m.T, atol=1e-2)
    venv.close()


def test_mirrored_statistics_commute_with_the_mirror_map():
    signs = mirror_observation_signs()
    rms = MirroredRunningMeanStd(signs)
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 2.0, size=(500, signs.size))  # every column has a non-zero mean
    rms.update(x)
    np.testing.assert_allclose(rms.mean[signs < 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(rms.mean[signs > 0], x[:, signs > 0].mean(axis=0), rtol=1e-3)

    def normalise(o):
        return (o - rms.mean) / np.sqrt(rms.var + 1e-8)

    np.testing.assert_allclose(normalise(x * signs), normalise(x) * signs, atol=1e-12)
    with pytest.raises(ValueError, match="signs must be"):
        MirroredRunningMeanStd([1.0, 0.5])


def test_a_trained_mirror_model_reloads_and_acts_equivariantly(tmp_path):
    from training.sb3.model_policy import load_model_policy

    cfg = TrainConfig(task=TASK["velocity"], mode="scratch", num_envs=2, n_steps=16, batch_size=64, n_epochs=2,
                      total_timesteps=256, out_dir=str(tmp_path), name="mirror", progress=False,
                      mirror_symmetry=True, learning_rate=1e-2)  # fmt: skip
    run = train(cfg)
    with np.load(run / "obs_rms.npz") as z:
        np.testing.assert_allclose(z["mean"][mirror_observation_signs() < 0], 0.0, atol=1e-12)
    pol = load_model_policy(run / "model.zip", make_task(TASK["velocity"]).config)
    obs = make_task(TASK["velocity"]).batched_env(1).reset(seed=3)[0]  # (1, N, 29) real observations
    pol.reset(1)
    act = pol(obs)
    pol.reset(1)
    act_m = pol(obs * mirror_observation_signs())
    assert np.abs(act).max() > 1e-4  # training moved the mean off its zero start
    np.testing.assert_allclose(act_m, act @ mirror_action_matrix("velocity").T, atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(mode="residual"), "mirror_symmetry is a PPO or MAPPO option from scratch"),
        (dict(algo="sac", mode="scratch"), "mirror_symmetry is a PPO or MAPPO option from scratch"),
        (dict(mode="scratch", sde_sample_freq=2), "mirror_symmetry is a PPO or MAPPO option from scratch"),
        (dict(mode="scratch", mirror_symmetry=1), "mirror_symmetry must be True or False"),
    ],
)
def test_mirror_symmetry_is_refused_where_it_does_not_apply(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**{"mirror_symmetry": True, **kwargs})
