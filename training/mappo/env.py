"""The environment side of MAPPO: a task of the suite as a TorchRL environment (:func:`TaskTorchRLEnv`), over the
task's batched engine, with the key layout of TorchRL's ``PettingZooWrapper`` on the task's ``parallel_env()``; and
that wrapper itself (:func:`pettingzoo_env`). TorchRL is optional (the ``marl`` extra): it is imported when an
environment is made.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sync_formation_env.observation import OBS_DIM
from sync_formation_env.tasks import Task, make_task

from .policy import GROUP

__all__ = ["TaskTorchRLEnv", "pettingzoo_env"]


def _env_class() -> type:
    import torch
    from tensordict import TensorDict
    from torchrl.data import Bounded, Categorical, Composite, Unbounded
    from torchrl.envs import EnvBase

    class _TaskTorchRLEnv(EnvBase):
        """A task's batched engine as a TorchRL environment with ``batch_size=[B]`` (see :class:`TaskTorchRLEnv`)."""

        def __init__(self, task: Task, num_envs: int) -> None:
            super().__init__(device="cpu", batch_size=torch.Size([num_envs]))
            self.task = task
            self.batched = task.batched_env(num_envs)
            B, N = num_envs, self.batched.n_robots
            self.n_robots = N
            state_dim = int(self.batched.engine.state_low.shape[-1]) if hasattr(self.batched, "engine") else None
            if state_dim is None:
                state_dim = 12 * N + 5
            low = torch.as_tensor(self.batched.action_space.low).expand(B, N, 2)
            high = torch.as_tensor(self.batched.action_space.high).expand(B, N, 2)
            self.observation_spec = Composite(
                {GROUP: Composite(observation=Unbounded(shape=(B, N, OBS_DIM)), shape=(B, N)),
                 "state": Unbounded(shape=(B, state_dim))}, shape=(B,),
            )  # fmt: skip
            self.action_spec = Composite(
                {GROUP: Composite(action=Bounded(low, high, (B, N, 2)), shape=(B, N))}, shape=(B,)
            )
            self.reward_spec = Composite(
                {GROUP: Composite(reward=Unbounded(shape=(B, N, 1)), shape=(B, N))}, shape=(B,)
            )
            flag = Categorical(2, shape=(B, 1), dtype=torch.bool)
            self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(B,))
            self._seed: int | None = None
            self._obs: np.ndarray | None = None
            self._pending = np.zeros(B, dtype=bool)  # reset by the engine inside the last step
            self.finished_episodes: list[dict[str, float]] = []

        def _set_seed(self, seed: int | None) -> None:
            self._seed = seed

        def _out(self, obs: np.ndarray, state: np.ndarray) -> Any:
            B, N = self.batch_size[0], self.n_robots
            robot = TensorDict({"observation": torch.as_tensor(obs, dtype=torch.float32)}, batch_size=(B, N))
            return TensorDict({GROUP: robot, "state": torch.as_tensor(state, dtype=torch.float32)}, batch_size=(B,))

        def _reset(self, tensordict: Any = None, **kwargs: Any) -> Any:
            mask = None if tensordict is None else tensordict.get("_reset", None)
            want = np.ones(self.batch_size[0], bool) if mask is None else mask.reshape(-1).numpy().astype(bool)
            seed = kwargs.get("seed", self._seed)
            if seed is None and self._obs is not None and np.all(self._pending[want]):
                # the engine already started these environments' next episodes (same-step auto-reset)
                self._pending[want] = False
                out = self._out(self._obs, self.batched.state())
            else:
                obs, _ = self.batched.reset(seed=seed)
                self._seed = None  # later resets continue each environment's stream
                self._pending[:] = False
                out = self._out(obs, self.batched.state())
            z = torch.zeros(self.batch_size[0], 1, dtype=torch.bool)
            out.update({"done": z, "terminated": z.clone(), "truncated": z.clone()})
            return out

        def _step(self, tensordict: Any) -> Any:
            act = tensordict.get((GROUP, "action")).detach().numpy()
            obs, rew, term, trunc, infos = self.batched.step(act)
            done = term | trunc
            self._obs, self._pending = obs, done.copy()
            if done.any():
                ep = infos["episode"]
                for j in np.flatnonzero(done):
                    self.finished_episodes.append(
                        {
                            k: float(ep[k][j])
                            for k in (
                                "team_return",
                                "team_mean_position_error",
                                "team_mean_sync_error",
                                "team_final_position_error",
                            )
                        }  # fmt: skip
                    )
            out = self._out(infos["final_observation"], self.batched.final_state())  # the ended episodes' last step
            out.get(GROUP).set("reward", torch.as_tensor(rew, dtype=torch.float32).unsqueeze(-1))
            out.update({
                "done": torch.as_tensor(done).unsqueeze(-1),
                "terminated": torch.as_tensor(term).unsqueeze(-1),
                "truncated": torch.as_tensor(trunc).unsqueeze(-1),
            })  # fmt: skip
            return out

    return _TaskTorchRLEnv


def TaskTorchRLEnv(task: str | Task, num_envs: int) -> Any:  # noqa: N802 — a class factory (torchrl is optional)
    """A task as a TorchRL environment: ``num_envs`` environments of the batched engine, ``batch_size=[B]``.

    Keys (as TorchRL's ``PettingZooWrapper`` on ``task.parallel_env()`` names them): ``("robot",
    "observation")`` ``(B, N, 29)``, ``"state"`` ``(B, 12·N + 5)`` (``env.state()``), ``("robot", "action")``
    ``(B, N, 2)`` in the task's action box, ``("robot", "reward")`` ``(B, N, 1)``, and ``done`` /
    ``terminated`` / ``truncated`` ``(B, 1)``. The engine resets a finished environment inside the step
    (:mod:`sync_formation_env.vector`); this environment reports the finished episode's last observation and
    state (``final_observation``, ``final_state()``) as ``next`` and hands out the new episode's first one at
    TorchRL's following partial reset, so truncated episodes bootstrap from their true last state.
    ``set_seed(s)`` (or ``reset(seed=s)``) seeds the next full reset: environment ``j`` gets episode seed
    ``s + j``; later resets continue each environment's stream.

    :param task: a task id or :class:`~sync_formation_env.tasks.Task`.
    :param num_envs: ``B`` (>= 1).
    """
    t = task if isinstance(task, Task) else make_task(task)
    return _env_class()(t, num_envs)


def pettingzoo_env(task: Task) -> Any:
    """The task's ``parallel_env()`` through TorchRL's ``PettingZooWrapper`` (one environment: for checks)."""
    from torchrl.envs import PettingZooWrapper

    return PettingZooWrapper(task.parallel_env(), return_state=True, use_mask=False, categorical_actions=False)
