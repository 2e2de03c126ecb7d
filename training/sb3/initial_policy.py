"""How far the untrained (initial) policy's exploration noise takes the robots: its episode return.

    python -m training.sb3.initial_policy --scenario paper --mode scratch --log-std-init -1 -3

builds the model exactly as ``training.train`` does (same network, initialisation, noise and
normalisation), runs one stochastic episode per validation seed with it, and prints the mean return
per robot beside that of zero torques and of the synchronous controller. It measures whether the
exploration noise is scaled to the plant: a policy whose noise alone loses an order of magnitude of
return against doing nothing explores in the wrong place.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from typing import Any

import numpy as np

from baselines import make_policy
from evaluation.rollout import run_episodes
from sync_formation_env._cli import DefaultsHelpFormatter
from sync_formation_env.seeds import VALIDATION_SEEDS

from ..config import ALGOS, MODES, TrainConfig

__all__ = ["initial_policy_return", "main"]


def initial_policy_return(cfg: TrainConfig, seeds: list[int]) -> float:
    """Mean return per robot of one stochastic episode per seed with the untrained model of ``cfg``.

    :param cfg: the training configuration (``num_envs`` is replaced by ``len(seeds)``).
    :param seeds: consecutive episode seeds (environment ``j`` gets ``seeds[0] + j``).
    :raises ValueError: seeds that are not consecutive.
    """
    import dataclasses

    from .train import _make_model, make_training_env

    if list(seeds) != list(range(seeds[0], seeds[0] + len(seeds))):
        raise ValueError(f"seeds must be consecutive, got {seeds}")
    import torch

    torch.set_num_threads(cfg.torch_threads)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = dataclasses.replace(cfg, num_envs=len(seeds), out_dir=tmp, progress=False)
        venv = make_training_env(cfg)
        model = _make_model(cfg, venv)
        venv.seed(seeds[0])
        obs = venv.reset()
        returns: dict[int, float] = {}
        while len(returns) < venv.num_envs:
            action, _ = model.predict(obs, deterministic=False)
            obs, _, _, infos = venv.step(action)
            for k, info in enumerate(infos):
                if "episode" in info and k not in returns:
                    returns[k] = float(info["episode"]["r"])
        venv.close()
    return float(np.mean(list(returns.values())))


def _analytic_return(scenario: str, name: str, seeds: list[int]) -> float:
    from sync_formation_env.scenarios import make_config

    cfg = make_config(scenario)
    trace = run_episodes(cfg, make_policy(name, cfg), seeds)
    return float(np.sum(trace.reward * trace.valid[..., None], axis=0).mean())


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m training.sb3.initial_policy", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument("--scenario", default="paper", help="scenario preset")
    p.add_argument("--algo", default="ppo", choices=ALGOS, help="algorithm whose initial policy is built")
    p.add_argument("--mode", default="scratch", choices=MODES, help="residual or scratch (sets the default log std)")
    p.add_argument("--log-std-init", type=float, nargs="+", default=[None], help="initial log std(s) to compare")
    p.add_argument("--seeds", type=int, default=5, help="how many validation seeds (the first of VALIDATION_SEEDS)")
    args = p.parse_args(argv)
    if not 1 <= args.seeds <= len(VALIDATION_SEEDS):
        p.error(f"--seeds must be in [1, {len(VALIDATION_SEEDS)}]")
    seeds = list(VALIDATION_SEEDS[: args.seeds])
    rows: dict[str, Any] = {
        "zero torques": _analytic_return(args.scenario, "zero", seeds),
        "synchronous": _analytic_return(args.scenario, "synchronous", seeds),
    }
    for s in args.log_std_init:
        kw = {} if s is None else {"log_std_init": s}
        cfg = TrainConfig(scenario=args.scenario, algo=args.algo, mode=args.mode, **kw)
        rows[f"{args.algo} {args.mode}, initial policy, log_std_init {cfg.log_std_init}"] = initial_policy_return(
            cfg, seeds
        )
    print(json.dumps({"scenario": args.scenario, "seeds": seeds, "mean return per robot": rows}, indent=2))


if __name__ == "__main__":
    main()
