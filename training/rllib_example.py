"""Train one policy shared by every robot with RLlib's PPO, through RLlib's PettingZoo wrapper.

    python -m training.rllib_example --scenario mismatch --iterations 50 --num-cpus 2

The parallel environment (:func:`sync_formation_env.parallel_env`) goes to RLlib unchanged, wrapped in
``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``; every agent (``robot_0`` …) maps to
one module ``shared`` (parameter sharing, as in ``training.train``). The learner learns the wheel
torques from scratch (no residual, no observation normalisation): this is an example of the
integration, not a tuned baseline; ``training.train`` (stable-baselines3) remains the project's
trainer. Each iteration prints the environment steps sampled, the team episodes finished and their
mean return; ``--checkpoint DIR`` saves the algorithm at the end (``Algorithm.save_to_path``).

Needs the ``ray`` extra (``pip install 'sync-formation-env[ray]'``).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env._validate import check_positive
from sync_formation_env.scenarios import scenario_names

__all__ = ["ENV_NAME", "POLICY_ID", "make_rllib_env", "build_config", "train_rllib", "main"]

ENV_NAME = "sync_formation_v0"
POLICY_ID = "shared"
RAY_EXTRA = "pip install 'sync-formation-env[ray]'"


def _require_rllib() -> Any:
    try:
        import ray  # noqa: F401
        from ray.rllib.algorithms.ppo import PPOConfig
    except ImportError as exc:
        raise ImportError(f"the RLlib example needs the 'ray' extra: {RAY_EXTRA}") from exc
    return PPOConfig


def make_rllib_env(env_config: dict[str, Any] | None = None) -> Any:
    """The parallel environment wrapped for RLlib.

    :param env_config: ``{"scenario": name, **settings}`` — keywords of :func:`sync_formation_env.parallel_env`
        (default scenario ``paper``); RLlib passes its ``EnvContext`` here.
    :returns: a ``ParallelPettingZooEnv`` (an RLlib ``MultiAgentEnv``).
    """
    _require_rllib()
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from sync_formation_env import parallel_env

    settings = dict(env_config or {})
    scenario = settings.pop("scenario", "paper")
    return ParallelPettingZooEnv(parallel_env(scenario=scenario, **settings))


def build_config(
    scenario: str = "mismatch",
    *,
    horizon: float | None = None,
    train_batch_size: int = 4000,
    minibatch_size: int = 500,
    num_epochs: int = 5,
    rollout_fragment_length: int | str = "auto",
    num_env_runners: int = 0,
    learning_rate: float = 3e-4,
    gamma: float = 0.99,
    seed: int = 0,
) -> Any:
    """RLlib's ``PPOConfig`` for the environment, with one module shared by all robots.

    :param scenario: scenario preset (:func:`sync_formation_env.scenario_names`).
    :param horizon: episode length [s] (default: the scenario's).
    :param train_batch_size: environment steps per training iteration (each holds every robot's transition).
    :param minibatch_size: SGD minibatch size.
    :param num_epochs: SGD epochs per iteration.
    :param rollout_fragment_length: steps per sampling fragment (``"auto"``: from the batch size).
    :param num_env_runners: sampling workers (0: sample in the driver).
    :param learning_rate: Adam learning rate.
    :param gamma: discount factor.
    :param seed: seed of RLlib's sampling and network initialisation.
    :raises ValueError: an unknown scenario or a non-positive size.
    """
    PPOConfig = _require_rllib()
    from ray.tune.registry import register_env

    if scenario not in scenario_names():
        raise ValueError(f"unknown scenario {scenario!r}; available: {', '.join(scenario_names())}")
    for k, v in (
        ("train_batch_size", train_batch_size),
        ("minibatch_size", minibatch_size),
        ("num_epochs", num_epochs),
    ):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{k} must be an integer >= 1, got {v!r}")
    if minibatch_size > train_batch_size:
        raise ValueError(f"minibatch_size ({minibatch_size}) must be <= train_batch_size ({train_batch_size})")
    if isinstance(num_env_runners, bool) or not isinstance(num_env_runners, int) or num_env_runners < 0:
        raise ValueError(f"num_env_runners must be an integer >= 0, got {num_env_runners!r}")
    if horizon is not None:
        check_positive("horizon", horizon)
    register_env(ENV_NAME, make_rllib_env)
    env_config: dict[str, Any] = {"scenario": scenario}
    if horizon is not None:
        env_config["horizon"] = horizon
    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=env_config)
        .env_runners(num_env_runners=num_env_runners, rollout_fragment_length=rollout_fragment_length)
        .training(
            train_batch_size=train_batch_size,
            minibatch_size=minibatch_size,
            num_epochs=num_epochs,
            lr=learning_rate,
            gamma=gamma,
        )  # fmt: skip
        .multi_agent(policies={POLICY_ID}, policy_mapping_fn=lambda agent_id, *args, **kwargs: POLICY_ID)
        .debugging(seed=seed)
    )


def train_rllib(config: Any, iterations: int, *, checkpoint: str | None = None, verbose: bool = True) -> list[dict]:
    """Build the algorithm from ``config`` and train it for ``iterations`` iterations (Ray must be running).

    :param config: a ``PPOConfig`` from :func:`build_config`.
    :param iterations: training iterations (each samples ``train_batch_size`` environment steps).
    :param checkpoint: folder to save the trained algorithm in (``None``: do not save).
    :param verbose: print one line per iteration.
    :returns: per iteration: ``iteration``, ``env_steps`` (lifetime), ``episodes`` (this iteration),
        ``episode_return_mean`` (team return, NaN before the first finished episode).
    """
    if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
        raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
    algo = config.build_algo()
    rows = []
    try:
        for i in range(1, iterations + 1):
            res = algo.train()
            runners = res.get("env_runners", {})
            row = {"iteration": i, "env_steps": int(res.get("num_env_steps_sampled_lifetime", 0)),
                   "episodes": int(runners.get("num_episodes", 0)),
                   "episode_return_mean": float(runners.get("episode_return_mean", math.nan))}  # fmt: skip
            rows.append(row)
            if verbose:
                print(f"iteration {i}: {row['env_steps']} env-steps, {row['episodes']} episodes, "
                      f"mean team return {row['episode_return_mean']:.3f}")  # fmt: skip
        if checkpoint is not None:
            algo.save_to_path(checkpoint)
            if verbose:
                print(f"saved the algorithm to {checkpoint}")
    finally:
        algo.stop()
    return rows


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m training.rllib_example", description=__doc__,
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--scenario", default="mismatch", choices=scenario_names(), help="scenario preset")
    p.add_argument("--horizon", type=float, default=None, help="episode length [s] (default: the scenario's)")
    p.add_argument("--iterations", type=int, default=20, help="training iterations")
    p.add_argument("--train-batch-size", type=int, default=4000, help="environment steps per iteration")
    p.add_argument("--minibatch-size", type=int, default=500, help="SGD minibatch size")
    p.add_argument("--num-epochs", type=int, default=5, help="SGD epochs per iteration")
    p.add_argument("--num-env-runners", type=int, default=0, help="sampling workers (0: in the driver)")
    p.add_argument("--lr", type=float, default=3e-4, help="learning rate")
    p.add_argument("--seed", type=int, default=0, help="seed")
    p.add_argument("--checkpoint", default=None, help="folder to save the trained algorithm in")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--address", default=None, help="join this Ray cluster (HEAD:6379) instead")
    args = p.parse_args(argv)
    try:
        _require_rllib()
        config = build_config(args.scenario, horizon=args.horizon, train_batch_size=args.train_batch_size,
                              minibatch_size=args.minibatch_size, num_epochs=args.num_epochs,
                              num_env_runners=args.num_env_runners, learning_rate=args.lr, seed=args.seed)  # fmt: skip
        if args.iterations < 1:
            raise ValueError(f"--iterations must be >= 1, got {args.iterations}")
    except (ImportError, ValueError) as exc:
        p.error(str(exc))
    import ray

    if args.address is not None:
        ray.init(address=args.address, include_dashboard=False)
    else:
        ray.init(num_cpus=args.num_cpus, include_dashboard=False)
    try:
        train_rllib(config, args.iterations, checkpoint=args.checkpoint)
    finally:
        ray.shutdown()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
