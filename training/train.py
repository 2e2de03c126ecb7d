"""Train one :class:`~training.config.TrainConfig`, whichever learner family its ``algo`` belongs to.

    python -m training.train --scenario mismatch --mode residual --seed 0 --time-budget-s 900

``ppo`` and ``sac`` train on stable-baselines3 (:mod:`training.sb3.train`), ``mappo`` on TorchRL
(:mod:`training.mappo.run`); the leaderboard, the experiment and the Ray Tune runner call :func:`train` and so
treat every learner alike. The command line is parsed (``--help`` answered, every setting checked) and a missing
``train`` extra named in one line before torch is imported (this module imports neither family up front).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sync_formation_env.companions import require_extra

from .config import TrainConfig, parse_args

__all__ = ["train", "main"]


def train(cfg: TrainConfig, callback: Any = None) -> Path:
    """Run one training; returns the run folder. Skips the work if the run's model is already there.

    :param cfg: the training configuration.
    :param callback: ``ppo``/``sac`` only: an optional extra stable-baselines3 callback
        (:func:`training.sb3.train.train`).
    :raises ValueError: a callback for ``mappo``.
    """
    if cfg.algo == "mappo":  # TorchRL's MAPPO, through the same configuration (training.mappo.run)
        if callback is not None:
            raise ValueError("algo mappo takes no stable-baselines3 callback")
        from .mappo.run import train_mappo_run

        return train_mappo_run(cfg)
    from .sb3.train import train as train_sb3

    return train_sb3(cfg, callback)


def main(argv: list[str] | None = None) -> None:
    """Parse, check the extra, train, and print where the model is."""
    cfg = parse_args(argv)
    require_extra("train", ("torch", "stable_baselines3"), "python -m training.train")
    run = train(cfg)
    print(f"model: {run / 'model.zip'}")


if __name__ == "__main__":
    main()
