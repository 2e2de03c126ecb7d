"""Training streams are the documented ones, disjoint across training seeds and from every evaluation seed set."""

import pytest

import evaluation.evaluate as evaluate_cli
from evaluation.evaluate import parse_seeds
from sync_formation_env.seeds import (
    DEFAULT_EVAL_SEEDS,
    MAX_TRAIN_SEEDS,
    TEST_SEEDS,
    TRAIN_SEED_OFFSET,
    TRAINING_STREAM_RANGE,
    VALIDATION_SEEDS,
    check_disjoint_from_training,
    training_stream_seeds,
)
from sync_formation_env.vector import BatchedEnv, episode_seeds


def test_streams_are_disjoint_across_training_seeds_and_from_evaluation_sets():
    streams = [training_stream_seeds(s, 1000) for s in range(MAX_TRAIN_SEEDS)]  # every allowed seed, widest batch
    everything = {x for st in streams for x in st}
    assert len(everything) == MAX_TRAIN_SEEDS * 1000  # no two training seeds share a stream
    assert min(everything) == TRAIN_SEED_OFFSET and everything == set(TRAINING_STREAM_RANGE)
    for eval_set in (VALIDATION_SEEDS, TEST_SEEDS, parse_seeds(DEFAULT_EVAL_SEEDS), parse_seeds("100-109")):
        assert not everything & set(eval_set)
        check_disjoint_from_training(eval_set)
    assert not set(VALIDATION_SEEDS) & set(TEST_SEEDS)
    assert not set(parse_seeds(DEFAULT_EVAL_SEEDS)) & (set(VALIDATION_SEEDS) | set(TEST_SEEDS))
    with pytest.raises(ValueError, match="training streams"):
        check_disjoint_from_training([5, TRAIN_SEED_OFFSET + 3])
    with pytest.raises(ValueError, match="num_envs"):
        training_stream_seeds(0, 1001)
    with pytest.raises(ValueError, match="training seed"):
        training_stream_seeds(MAX_TRAIN_SEEDS, 1)


def test_evaluate_cli_default_seeds_are_not_training_episodes(monkeypatch, tmp_path):
    seen = {}

    def fake_evaluate(policies, scenarios, seeds, out, *args, **kwargs):
        seen["seeds"] = list(seeds)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.md").write_text("")
        return []

    monkeypatch.setattr(evaluate_cli, "evaluate", fake_evaluate)
    assert evaluate_cli.main(["--out", str(tmp_path / "e"), "--no-progress"]) == 0
    assert seen["seeds"] == parse_seeds(DEFAULT_EVAL_SEEDS)
    assert all(s < TRAIN_SEED_OFFSET for s in seen["seeds"])
    # the streams of the old seeding (training seed s + env j for the experiment's 3 seeds × 8 envs) too
    assert not set(seen["seeds"]) & set(range(0, 2 + 8))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_training_resets_use_the_documented_streams(monkeypatch, tmp_path, algo):
    pytest.importorskip("stable_baselines3")
    from training.config import TrainConfig
    from training.train import train

    seeds_seen: list = []
    original = BatchedEnv.reset

    def recording_reset(self, seed=None):
        seeds_seen.append(episode_seeds(seed, self.num_envs))
        return original(self, seed=seed)

    monkeypatch.setattr(BatchedEnv, "reset", recording_reset)
    cfg = TrainConfig(name=algo, out_dir=str(tmp_path), algo=algo, seed=2, num_envs=3, total_timesteps=96,
                      n_steps=8, batch_size=24, n_epochs=1, learning_starts=0, buffer_size=500, gradient_steps=1,
                      log_every=48, checkpoint_every=0, progress=False)  # fmt: skip
    train(cfg)
    seeded = [s for s in seeds_seen if s[0] is not None]
    assert seeded, "the training environments were never seeded"
    expected = [TRAIN_SEED_OFFSET + 2000 + j for j in range(3)]
    assert seeded[-1] == expected == training_stream_seeds(2, 3)
    # the reset that starts learning is the last seeded one (nothing reseeds after it)
    assert all(s == expected for s in seeded)


def test_train_config_refuses_overlapping_streams():
    pytest.importorskip("stable_baselines3")
    from training.config import TrainConfig

    with pytest.raises(ValueError, match="num_envs"):
        TrainConfig(num_envs=1001)
    with pytest.raises(ValueError, match="seed"):
        TrainConfig(seed=-1)
    with pytest.raises(ValueError, match="test seeds"):
        TrainConfig(seed=MAX_TRAIN_SEEDS)


@pytest.mark.parametrize("argv", [["--seed", "1000"], ["--num-envs", "1500"]])
def test_mappo_refuses_seeds_outside_the_training_streams(argv, capsys):
    """``--seed 1000`` would start environment 0 on the first test seed; ``--num-envs 1500`` would overlap the
    next training seed's streams: both refused with the seeds module's message, before anything is built."""
    from training.mappo.train import parse_args

    with pytest.raises(SystemExit) as exc:
        parse_args(["--task", "paper-vel-50ms-v0", *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "training seed must be an integer in [0, 999]" in err or "so that training seeds never share" in err


def test_formation_seed_roles_are_disjoint_and_tasks_keep_to_them():
    """Each role (train, validation, test formations) has its own named range; no two overlap, and every
    procedural task draws each role's formations from that role's range only."""
    from sync_formation_env.procedural import FORMATION_SEED_RANGES
    from sync_formation_env.tasks import TASKS

    ranges = list(FORMATION_SEED_RANGES.items())
    for i, (a, ra) in enumerate(ranges):
        for b, rb in ranges[i + 1 :]:
            assert max(ra.start, rb.start) >= min(ra.stop, rb.stop), f"{a} and {b} formation seeds overlap"
    procedural = [s for s in TASKS.values() if s.procedural]
    assert procedural
    for spec in procedural:
        for role, seeds in (("train", spec.train_formations), ("validation", spec.validation_formations),
                            ("test", spec.test_formations)):  # fmt: skip
            assert seeds and all(s in FORMATION_SEED_RANGES[role] for s in seeds), (spec.id, role)


def test_the_final_split_is_new_on_every_task():
    """Every task has a sealed final split: seeds no other split uses and, on procedural tasks, formations of their
    own range."""
    from sync_formation_env.procedural import FORMATION_SEED_RANGES
    from sync_formation_env.seeds import FINAL_SEEDS, GENERALISATION_SEEDS
    from sync_formation_env.tasks import make_task, task_ids

    others = set(VALIDATION_SEEDS) | set(TEST_SEEDS) | set(GENERALISATION_SEEDS) | set(TRAINING_STREAM_RANGE)
    assert not set(FINAL_SEEDS) & others
    for tid in task_ids():
        task = make_task(tid)
        assert "final" in task.splits
        final = task.episodes("final")
        assert len(final) == 32 and {s for _, s in final} <= set(FINAL_SEEDS)
        if task.spec.procedural:
            final_phi = {c.formation for c, _ in final}
            test_phi = {c.formation for c, _ in task.episodes("test")}
            assert not final_phi & test_phi
            assert all(s in FORMATION_SEED_RANGES["final"] for s in (task.spec.final_formations or range(1_010_000, 1_010_032)))
