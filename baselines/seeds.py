"""The project's episode-seed sets: training streams, validation seeds and test seeds, disjoint by design.

* **Training streams.** Training run ``s`` (``training.train --seed s``) seeds its environment ``j``
  with :func:`training_stream_seeds` ``= TRAIN_SEED_OFFSET + TRAIN_SEED_STRIDE·s + j`` (``j <
  TRAIN_SEED_STRIDE``), so two training seeds never share a stream and every stream is
  ``>= TRAIN_SEED_OFFSET``.
* **Validation seeds** (:data:`VALIDATION_SEEDS`, 100–119): every choice — a configuration, a
  checkpoint, a hyper-parameter — is made on these. ``baselines.evaluate``'s default seeds are
  among them.
* **Test seeds** (:data:`TEST_SEEDS`, 10 000–10 019): used once, for a final table, after every
  choice is made; nothing that selects reads them.

All evaluation seed sets lie below :data:`TRAIN_SEED_OFFSET`, so no evaluation episode is a training
episode (:func:`check_disjoint_from_training` enforces it for user-given sets).
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "TRAIN_SEED_OFFSET", "TRAIN_SEED_STRIDE", "VALIDATION_SEEDS", "TEST_SEEDS", "DEFAULT_EVAL_SEEDS",
    "training_stream_seeds", "check_disjoint_from_training",
]  # fmt: skip

TRAIN_SEED_OFFSET = 1_000_000  #: first training stream
TRAIN_SEED_STRIDE = 1000  #: streams per training seed (so at most this many training environments)
VALIDATION_SEEDS: tuple[int, ...] = tuple(range(100, 120))  #: seeds for every selection
TEST_SEEDS: tuple[int, ...] = tuple(range(10_000, 10_020))  #: seeds for the final table only
DEFAULT_EVAL_SEEDS = "100-104"  #: ``baselines.evaluate --seeds`` default: five validation seeds


def training_stream_seeds(seed: int, num_envs: int) -> list[int]:
    """The episode seeds of training run ``seed``'s environments: ``OFFSET + STRIDE·seed + j``, ``j < num_envs``.

    :param seed: the training seed (>= 0).
    :param num_envs: the number of training environments (1 .. :data:`TRAIN_SEED_STRIDE`).
    :raises ValueError: a negative seed, or more environments than the stride (streams would overlap).
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"training seed must be an integer >= 0, got {seed!r}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= TRAIN_SEED_STRIDE:
        raise ValueError(
            f"num_envs must be an integer in [1, {TRAIN_SEED_STRIDE}] so that training seeds never share "
            f"environment streams, got {num_envs!r}"
        )
    first = TRAIN_SEED_OFFSET + TRAIN_SEED_STRIDE * seed
    return list(range(first, first + num_envs))


def check_disjoint_from_training(seeds: Iterable[int], what: str = "evaluation seeds") -> None:
    """Refuse an evaluation seed set that reaches the training streams (``>= TRAIN_SEED_OFFSET``).

    :param seeds: the evaluation episode seeds.
    :param what: how the error names the set.
    :raises ValueError: a seed at or above :data:`TRAIN_SEED_OFFSET`.
    """
    bad = sorted(s for s in seeds if s >= TRAIN_SEED_OFFSET)
    if bad:
        raise ValueError(f"{what} must be < {TRAIN_SEED_OFFSET:_} (training streams start there), got {bad[:5]}")
