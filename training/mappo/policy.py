"""MAPPO networks (TorchRL modules) and the loader of a trained MAPPO actor as a :class:`~baselines.policy.Policy`.

The networks are built here, where both the trainer (:mod:`training.mappo`) and the loader need them:

* the **actor** is shared by every robot: ``observation (29,) -> (loc, scale)`` through TorchRL's
  ``MultiAgentMLP`` (``share_params=True``, ``centralized=False``), a ``TanhNormal`` squashed into the
  environment's action box;
* the **centralised critic** reads the global state ``env.state()`` ``(12·N + 5,)`` and outputs one value per
  robot ``(N, 1)`` (rewards are per robot).

Both start with a fixed affine normalisation of their inputs (statistics measured before training and
saved with the policy). A saved policy (``*.mappo``, written by ``torch.save``) holds the actor's weights,
its architecture, the normalisation and the action box; :func:`load_mappo_policy` rebuilds it and acts
deterministically (the squashed mean, ``tanh(loc)`` mapped onto the box), on batched observations
``(B, N, 29)``, in the environment's action units. torch, tensordict and torchrl (the ``marl`` extra) are
imported only when a network is built.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.policy import check_obs, reset_ids
from sync_formation_env.config import NORMALISED, EnvConfig, is_normalised
from sync_formation_env.observation import OBS_DIM

__all__ = [
    "GROUP",
    "POLICY_SUFFIX",
    "FORMAT_VERSION",
    "build_actor",
    "build_critic",
    "MappoPolicy",
    "load_mappo_policy",
]

#: the TorchRL group name of the robots (``PettingZooWrapper`` names it after the agents' prefix ``robot_``)
GROUP = "robot"
#: file suffix of saved MAPPO policies (the ``mappo`` plug-in of :mod:`evaluation.registry`)
POLICY_SUFFIX = ".mappo"
FORMAT_VERSION = 1


def _normaliser(loc: Any, scale: Any) -> Any:
    import torch
    from torch import nn

    class Normalise(nn.Module):
        """``(x − loc) / scale`` with fixed statistics (buffers: saved and loaded with the weights)."""

        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("loc", torch.as_tensor(loc, dtype=torch.float32).clone())
            self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32).clone())

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return (x - self.loc) / self.scale

    return Normalise()


def _mirror_averaged(net: Any, interface: str) -> Any:
    """``x -> ½ (net(x) + P net(M x))``: ``net``'s 4 outputs (loc and scale parameter of the two actions) averaged
    over the heading-reversal symmetry (:mod:`sync_formation_env.symmetry`); ``P`` maps the loc by ``M_a`` and the
    scale by ``|M_a|``, so the Gaussian before the tanh is equivariant (``training.sb3.mirror_policy`` for PPO)."""
    import torch
    from torch import nn

    from sync_formation_env.symmetry import mirror_action_matrix, mirror_observation_signs

    m = mirror_action_matrix(interface)
    p = np.zeros((4, 4))
    p[:2, :2], p[2:, 2:] = m, np.abs(m)

    class MirrorAveraged(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.net = net
            self.register_buffer("signs", torch.as_tensor(mirror_observation_signs()).clone())
            self.register_buffer("out_map_t", torch.as_tensor(p.T, dtype=torch.float32).clone())

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return 0.5 * (self.net(x) + self.net(x * self.signs) @ self.out_map_t)

    return MirrorAveraged()


def mirror_input_stats(loc: np.ndarray, scale: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Observation statistics that commute with the mirror map: those of the observations and their mirror images
    (a flipped column's mean is 0 and its scale the root mean square about 0)."""
    from sync_formation_env.symmetry import mirror_observation_signs

    flip = mirror_observation_signs() < 0
    loc, scale = np.array(loc, dtype=np.float64), np.array(scale, dtype=np.float64)
    scale[flip] = np.sqrt(scale[flip] ** 2 + loc[flip] ** 2)
    loc[flip] = 0.0
    return loc, scale


def build_actor(
    n_robots: int,
    obs_loc: Any,
    obs_scale: Any,
    action_low: Any,
    action_high: Any,
    hidden: int = 64,
    depth: int = 2,
    init_scale: float = 1.0,
    mirror_interface: str | None = None,
) -> Any:
    """The shared actor: a TorchRL ``ProbabilisticActor`` reading ``("robot", "observation")`` ``(..., N, 29)``.

    :param n_robots: ``N``.
    :param obs_loc: per-column observation mean ``(29,)`` (normalisation).
    :param obs_scale: per-column observation scale ``(29,)``, > 0.
    :param action_low: lower corner of the action box ``(2,)`` in the environment's units.
    :param action_high: upper corner ``(2,)``.
    :param hidden: units per hidden layer.
    :param depth: hidden layers.
    :param init_scale: the Gaussian's standard deviation (before the tanh) when the network outputs zero.
    :param mirror_interface: ``None``, or the action interface whose mirror map the network is averaged over
        (``--mirror-symmetry``; give it statistics from :func:`mirror_input_stats` and symmetric action limits).
    :returns: the actor; it writes ``("robot", "action")`` and ``("robot", "sample_log_prob")``.
    """
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal

    mlp = MultiAgentMLP(
        n_agent_inputs=OBS_DIM, n_agent_outputs=4, n_agents=n_robots, centralized=False, share_params=True,
        depth=depth, num_cells=hidden, activation_class=nn.Tanh,
    )  # fmt: skip
    if mirror_interface is not None:
        if not np.allclose(np.asarray(action_low), -np.asarray(action_high)):
            raise ValueError(f"a mirror-symmetric actor needs symmetric action limits, got {action_low}, {action_high}")
        mlp = _mirror_averaged(mlp, mirror_interface)
    net = nn.Sequential(
        _normaliser(obs_loc, obs_scale), mlp, NormalParamExtractor(scale_mapping=f"biased_softplus_{float(init_scale)}")
    )
    module = TensorDictModule(net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")])
    low = torch.as_tensor(np.asarray(action_low, dtype=np.float32))
    high = torch.as_tensor(np.asarray(action_high, dtype=np.float32))
    return ProbabilisticActor(
        module,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high},
        return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"),
    )


def build_critic(n_robots: int, state_loc: Any, state_scale: Any, hidden: int = 64, depth: int = 2) -> Any:
    """The centralised critic: global ``state`` ``(..., 12·N + 5)`` -> ``("robot", "state_value")`` ``(..., N, 1)``.

    :param n_robots: ``N``.
    :param state_loc: per-column state mean (normalisation).
    :param state_scale: per-column state scale, > 0.
    :param hidden: units per hidden layer.
    :param depth: hidden layers.
    """
    from tensordict.nn import TensorDictModule
    from torch import nn
    from torchrl.modules import MLP

    state_dim = int(np.asarray(state_loc).shape[-1])

    class StateCritic(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.norm = _normaliser(state_loc, state_scale)
            self.mlp = MLP(
                in_features=state_dim, out_features=n_robots, depth=depth, num_cells=hidden, activation_class=nn.Tanh
            )

        def forward(self, state: Any) -> Any:
            return self.mlp(self.norm(state)).unsqueeze(-1)

    return TensorDictModule(StateCritic(), in_keys=["state"], out_keys=[(GROUP, "state_value")])


class MappoPolicy:
    """A trained MAPPO actor as a :class:`~baselines.policy.Policy`: deterministic, stateless.

    :param payload: the dict saved by :mod:`training.mappo` (``torch.load`` of a ``*.mappo`` file).
    :param config: the settings of the environments it will act in (checked against the saved ones).
    :raises ValueError: the file was trained for another number of robots, action interface or action units.
    """

    def __init__(self, payload: dict[str, Any], config: EnvConfig) -> None:
        if payload.get("format") != "sync_formation_mappo" or payload.get("version") != FORMAT_VERSION:
            raise ValueError("not a MAPPO policy file of this version (expected format 'sync_formation_mappo' v1)")
        want = {"n_robots": config.n_robots, "action_interface": config.action_interface,
                "action_mode": config.action_mode}  # fmt: skip
        saved = dict(payload)
        if is_normalised(saved["action_mode"]):  # files written before the spelling changed say "normalized"
            saved["action_mode"] = NORMALISED
        for k, v in want.items():
            if saved[k] != v:
                raise ValueError(f"the MAPPO policy was trained with {k}={payload[k]!r}, the environment has {v!r}")
        self.n_robots = config.n_robots
        arch = payload["arch"]
        self.actor = build_actor(
            self.n_robots, np.zeros(OBS_DIM), np.ones(OBS_DIM), payload["action_low"], payload["action_high"],
            hidden=arch["hidden"], depth=arch["depth"], init_scale=arch.get("init_scale", 1.0),
            mirror_interface=config.action_interface if arch.get("mirror", False) else None,
        )  # fmt: skip
        self.actor.load_state_dict(payload["actor"])
        self.actor.eval()
        self.task = payload.get("task")

    def reset(self, batch_size: int, env_ids: np.ndarray | None = None) -> None:
        reset_ids(batch_size, env_ids)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """``obs`` ``(B, N, 29)`` -> deterministic actions ``(B, N, 2)`` float32 in the env's action units."""
        import torch
        from tensordict import TensorDict
        from torchrl.envs.utils import ExplorationType, set_exploration_type

        x = check_obs(obs, self.n_robots)
        td = TensorDict({GROUP: TensorDict({"observation": torch.as_tensor(x, dtype=torch.float32)},
                                           batch_size=x.shape[:2])}, batch_size=x.shape[:1])  # fmt: skip
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            out = self.actor(td)
        return out.get((GROUP, "action")).numpy().astype(np.float32)


def load_mappo_policy(path: str, config: EnvConfig) -> MappoPolicy:
    """Load a ``*.mappo`` file written by :mod:`training.mappo` (needs the ``marl`` extra).

    :param path: the saved policy.
    :param config: the environment settings it will act in.
    :raises ValueError: torch/torchrl missing, or the file does not fit ``config``.
    """
    try:
        import torch
        import torchrl  # noqa: F401
    except ImportError as exc:
        raise ValueError(
            f"loading {path!r} needs the marl extra (pip install 'sync-formation-env[marl]'): {exc}"
        ) from exc
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 — any unreadable file is a bad input
        raise ValueError(f"cannot read MAPPO policy {path!r}: {exc}") from exc
    if not isinstance(payload, dict):
        raise ValueError(f"{path!r} is not a MAPPO policy file")
    return MappoPolicy(payload, config)
