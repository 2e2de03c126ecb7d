"""The training command (``sync-formation-train``) without the heavy imports up front: the command line is parsed
(``--help`` answered, every setting checked) and a missing ``train`` extra named in one line before torch and
stable-baselines3 are imported (as ``python -m training.train`` does: :func:`training.train.main`).
"""

from __future__ import annotations

from sync_formation_env.companions import require_extra

from .config import parse_args

__all__ = ["main"]


def main(argv: list[str] | None = None) -> None:
    """Parse, check the extra, then import :mod:`training.train` and run."""
    cfg = parse_args(argv)
    require_extra("train", ("torch", "stable_baselines3"), "training")
    from .train import train

    run = train(cfg)
    print(f"model: {run / 'model.zip'}")
