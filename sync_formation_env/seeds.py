"""The project's episode-seed sets: training streams, validation seeds and test seeds, disjoint by design.

* **Training streams.** Training run ``s`` (``training.train --seed s``, ``0 <= s <`` :data:`MAX_TRAIN_SEEDS`)
  seeds its environment ``j`` with :func:`training_stream_seeds` ``= TRAIN_SEED_OFFSET +
  TRAIN_SEED_STRIDE·s + j`` (``j < TRAIN_SEED_STRIDE``): two training seeds never share a stream, and
  every stream lies in ``[1 000 000, 2 000 000)`` (:data:`TRAINING_STREAM_RANGE`).
* **Validation seeds** (:data:`VALIDATION_SEEDS`, 3 000 000 – 3 000 015): every choice — a
  configuration, a checkpoint, a hyper-parameter — is made on these.
* **Test seeds** (:data:`TEST_SEEDS`, 2 000 000 – 2 000 031): used once, for a final table, after
  every choice is made; nothing that selects reads them.
* **Final seeds** (:data:`FINAL_SEEDS`, 5 000 000 – 5 000 031): the sealed final split of every task — scored once,
  by one command (``python -m training.final``), for the headline rows; no other result reads them.
* **Generalisation seeds** (:data:`GENERALISATION_SEEDS`, 4 000 000 – 4 000 031): the test episodes of a task's
  generalisation split (an event kind or magnitude range that training and validation never draw), used once.
* ``evaluation.evaluate``'s default seeds (:data:`DEFAULT_EVAL_SEEDS`, 100–104) are development
  seeds: neither training streams nor the validation or test sets.

:func:`check_disjoint_from_training` refuses a user-given evaluation set that reaches the training streams.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "TRAIN_SEED_OFFSET", "TRAIN_SEED_STRIDE", "MAX_TRAIN_SEEDS", "TRAINING_STREAM_RANGE", "VALIDATION_SEEDS",
    "TEST_SEEDS", "GENERALISATION_SEEDS", "FINAL_SEEDS", "DEFAULT_EVAL_SEEDS", "training_stream_seeds", "check_disjoint_from_training",
]  # fmt: skip

TRAIN_SEED_OFFSET = 1_000_000  #: first training stream
TRAIN_SEED_STRIDE = 1000  #: streams per training seed (so at most this many training environments)
MAX_TRAIN_SEEDS = 1000  #: training seeds 0 .. MAX_TRAIN_SEEDS - 1
TRAINING_STREAM_RANGE = range(TRAIN_SEED_OFFSET, TRAIN_SEED_OFFSET + TRAIN_SEED_STRIDE * MAX_TRAIN_SEEDS)
TEST_SEEDS: tuple[int, ...] = tuple(range(2_000_000, 2_000_032))  #: the final table only, used once
VALIDATION_SEEDS: tuple[int, ...] = tuple(range(3_000_000, 3_000_016))  #: every selection
GENERALISATION_SEEDS: tuple[int, ...] = tuple(range(4_000_000, 4_000_032))  #: generalisation split, used once
FINAL_SEEDS: tuple[int, ...] = tuple(range(5_000_000, 5_000_032))  #: the sealed final split, scored once
DEFAULT_EVAL_SEEDS = "100-104"  #: ``evaluation.evaluate --seeds`` default: development seeds


def training_stream_seeds(seed: int, num_envs: int) -> list[int]:
    """The episode seeds of training run ``seed``'s environments: ``OFFSET + STRIDE·seed + j``, ``j < num_envs``.

    :param seed: the training seed (``0 <= seed <`` :data:`MAX_TRAIN_SEEDS`).
    :param num_envs: the number of training environments (1 .. :data:`TRAIN_SEED_STRIDE`).
    :raises ValueError: a seed out of range (its streams would reach the test seeds), or more environments
        than the stride (streams would overlap).
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < MAX_TRAIN_SEEDS:
        raise ValueError(f"training seed must be an integer in [0, {MAX_TRAIN_SEEDS - 1}], got {seed!r}")
    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or not 1 <= num_envs <= TRAIN_SEED_STRIDE:
        raise ValueError(
            f"num_envs must be an integer in [1, {TRAIN_SEED_STRIDE}] so that training seeds never share "
            f"environment streams, got {num_envs!r}"
        )
    first = TRAIN_SEED_OFFSET + TRAIN_SEED_STRIDE * seed
    return list(range(first, first + num_envs))


def check_disjoint_from_training(seeds: Iterable[int], what: str = "evaluation seeds") -> None:
    """Refuse an evaluation seed set that reaches the training streams (:data:`TRAINING_STREAM_RANGE`).

    :param seeds: the evaluation episode seeds.
    :param what: how the error names the set.
    :raises ValueError: a seed in ``[1 000 000, 2 000 000)``.
    """
    r = TRAINING_STREAM_RANGE
    bad = sorted(s for s in seeds if s in r)
    if bad:
        raise ValueError(f"{what} must lie outside [{r.start:_}, {r.stop:_}) (the training streams), got {bad[:5]}")
