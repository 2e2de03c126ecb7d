"""``python -m training.mappo``: train MAPPO on a task (:func:`training.mappo.train.main`)."""

import sys

from .train import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
