"""Experiment grids and hyper-parameter sweeps on Ray Tune: one trial = train one configuration, then evaluate it.

    python -m training.tune_runner grid --out runs/grid --scenarios mismatch noisy --modes residual scratch \\
        --seeds 0 1 2 -- --total-timesteps 2500000
    python -m training.tune_runner sweep --out runs/sweep --scenarios mismatch --num-samples 8 \\
        --space '{"learning_rate": {"loguniform": [1e-5, 1e-3]}, "n_epochs": {"choice": [3, 5, 10]}}' \\
        --eval-every 100000 -- --total-timesteps 1000000

A **trial** (:class:`Trial`) is a :class:`~training.config.TrainConfig` plus an optional
:class:`EvalSpec`. Each trial runs :func:`training.train.train` in a Tune worker (``cpus_per_trial``
CPUs, 1 by default), so its outputs lie where a direct ``python -m training.train`` run puts them:
``<out_dir>/<name>/`` (``model.zip``, ``progress.csv``, ``summary.json``, ...), plus
``trial_result.json`` (the trial's result row) and ``trial_attempts.jsonl`` (one line per start of the
trial, so restarts are visible). Tune's own state lies in ``<storage_path>/<experiment name>/``.

* **Where it runs.** A local Ray instance with ``num_cpus`` CPUs (default: all) unless ``address`` names
  an existing cluster (``ray start --head`` on one node, ``ray start --address HEAD:6379`` on the
  others, then the same command with ``--address HEAD:6379``). On a cluster ``--out`` must be a
  folder that every node sees at the same path (a shared file system).
* **Resume.** With ``resume=True`` an experiment folder that exists is restored with Tune's own
  restore (``Tuner.restore``): finished trials are not run again, unfinished and errored ones are
  started again from their beginning (a trial has no mid-training checkpoint). A trial whose
  ``trial_result.json`` already holds a finished result for the same configuration returns it
  without training, so a trial that finished in the instant of an interruption is not repeated
  either. Restoring with a different list of trials is refused.
* **Sweeps** (:func:`run_sweep`): a search space over :class:`~training.config.TrainConfig` fields
  (:func:`parse_space`, from a JSON string or file), sampled by Tune, and a scheduler (``asha``:
  :class:`ray.tune.schedulers.ASHAScheduler`, or ``fifo``) that stops poor trials early on the
  evaluation RMS position error, which each trial reports every ``EvalSpec.every`` robot-steps from
  the training callback. Sweeps select on **validation** seeds (default
  :data:`DEFAULT_VALIDATION_SEEDS`), never on the seeds of a final table.

A trial as it runs in a Tune worker (:class:`Trial`, :class:`EvalSpec`, the trainable) is defined in
:mod:`training.tune_trial`; its public names are importable from here too.

Ray is an optional extra (``pip install 'sync-formation-env[ray]'``): this module imports it only
inside the functions that need it, and :func:`require_ray` fails with a message naming the extra.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sync_formation_env._cli import DefaultsHelpFormatter, prog_name

from .config import MODES, TrainConfig, parse_args
from .tune_trial import (
    ATTEMPTS_FILE,
    RAY_EXTRA,
    RESULT_FILE,
    RESULT_METRICS,
    EvalSpec,
    Trial,
    _trial_fn,
    evaluate_run,
    require_ray,
)

__all__ = [
    "EvalSpec", "Trial", "run_trials", "run_sweep", "parse_space", "require_ray", "evaluate_run", "grid_trials",
    "RESULT_METRICS", "DEFAULT_VALIDATION_SEEDS", "RAY_EXTRA", "RESULT_FILE", "ATTEMPTS_FILE", "main",
]  # fmt: skip

#: episode seeds that sweeps select on by default: validation seeds, disjoint from training streams
#: (>= 1 000 000) and from the seeds of a final table
DEFAULT_VALIDATION_SEEDS = "100-104"
SCHEDULERS = ("asha", "fifo")
_DISTRIBUTIONS = {"uniform": 2, "loguniform": 2, "randint": 2, "choice": None, "grid": None}
TRIALS_FILE = "trials.json"


def _init_ray(num_cpus: int | None, address: str | None) -> bool:
    """Start (or join) Ray; returns whether this call started it (and so must shut it down)."""
    import ray

    if ray.is_initialized():
        return False
    if address is not None:
        ray.init(address=address, include_dashboard=False, log_to_driver=True)
    else:
        # "local": a new instance of our own, even when another Ray runs on this machine
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    return True


def _tune_run(param_space: dict[str, Any], trials: dict[str, str], *, name: str, storage_path: str | os.PathLike, num_cpus: int | None,
              address: str | None, cpus_per_trial: float, resume: bool, num_samples: int = 1,
              scheduler: Any = None, metric: str | None = None, mode: str | None = None,
              trials_key: Any = None, verbose: int = 1) -> list[dict[str, Any]]:  # fmt: skip
    tune = require_ray()
    if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
        raise ValueError(f"num_cpus must be an integer >= 1 (or None: all cores), got {num_cpus!r}")
    if not (cpus_per_trial > 0):
        raise ValueError(f"cpus_per_trial must be > 0, got {cpus_per_trial!r}")
    if num_cpus is not None and address is not None:
        raise ValueError("num_cpus applies to a local Ray instance; a cluster (address) brings its own CPUs")
    storage = Path(storage_path).resolve()
    exp_dir = storage / name
    key_file = exp_dir / TRIALS_FILE
    cwd = os.getcwd()
    trials_key = {"trials": trials_key, "cwd": cwd}
    restoring = resume and tune.Tuner.can_restore(str(exp_dir))
    if restoring and key_file.is_file() and json.loads(key_file.read_text()) != trials_key:
        raise ValueError(f"{exp_dir} holds an experiment with other trials (or started in another working "
                         "directory); resume it with the same trials from the same folder, remove that folder, "
                         "or choose another experiment name (--name)")  # fmt: skip
    if not resume and exp_dir.exists() and any(exp_dir.iterdir()):
        raise ValueError(f"{exp_dir} exists and resume is off: remove it or choose another experiment name")
    started = _init_ray(num_cpus, address)
    try:
        trainable = tune.with_resources(
            tune.with_parameters(_trial_fn, trials=trials, cwd=cwd), {"cpu": cpus_per_trial}
        )
        if restoring:
            print(f"resuming the experiment in {exp_dir} (finished trials are not run again)")
            tuner = tune.Tuner.restore(str(exp_dir), trainable, resume_unfinished=True, restart_errored=True)
        else:
            exp_dir.mkdir(parents=True, exist_ok=True)
            key_file.write_text(json.dumps(trials_key, indent=1))
            tuner = tune.Tuner(
                trainable,
                param_space=param_space,
                tune_config=tune.TuneConfig(num_samples=num_samples, scheduler=scheduler, metric=metric, mode=mode,
                                            trial_name_creator=_trial_name, trial_dirname_creator=_trial_name),
                run_config=tune.RunConfig(name=name, storage_path=str(storage), verbose=verbose),
            )  # fmt: skip
        grid = tuner.fit()
        rows = []
        for result in grid:
            if result.error is not None:
                raise RuntimeError(f"trial {result.path} failed: {result.error}")
            rows.append(dict(result.metrics or {}))
        return sorted(rows, key=lambda r: str(r.get("name", "")))
    finally:
        if started:
            import ray

            ray.shutdown()


def _trial_name(trial: Any) -> str:
    run = trial.config["run"]
    return run if not trial.config.get("hparams") else f"{run}_{trial.trial_id}"


def run_trials(
    trials: Sequence[Trial],
    *,
    name: str = "grid",
    storage_path: str | os.PathLike = "runs/tune",
    num_cpus: int | None = None,
    address: str | None = None,
    cpus_per_trial: float = 1,
    resume: bool = True,
    verbose: int = 1,
) -> list[dict[str, Any]]:
    """Run every trial once through Ray Tune (a grid: no sampling, no early stopping).

    :param trials: the trials; their run names must be distinct.
    :param name: the experiment name (Tune's state: ``<storage_path>/<name>/``).
    :param storage_path: folder of Tune's experiment state.
    :param num_cpus: CPUs of the local Ray instance (default: all cores); not with ``address``.
    :param address: join this Ray cluster (e.g. ``"HEAD:6379"`` or ``"auto"``) instead of starting one.
    :param cpus_per_trial: CPUs reserved by each trial (1: one run per core).
    :param resume: restore an existing experiment of this name (finished trials are not run again).
    :param verbose: Tune's progress output (0 silent, 1 status table, 2 trial results).
    :returns: one result row per trial (sorted by run name): the tags, scenario, algo, mode, seed,
        robot-steps, training wall time, the Ray node that ran it (``node_id``) and the
        :data:`RESULT_METRICS` of the evaluation.
    :raises ValueError: an empty list, duplicate run names, or an experiment folder of other trials.
    """
    trials = list(trials)
    if not trials or not all(isinstance(t, Trial) for t in trials):
        raise ValueError("trials must be a non-empty list of Trial")
    names = [t.config.name for t in trials]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"trials must have distinct run names (Tune names its trials after them); repeated: {dup}")
    tune = require_ray()
    key = [json.loads(t.to_json()) for t in trials]
    space = {"run": tune.grid_search(names)}
    return _tune_run(space, {t.config.name: t.to_json() for t in trials}, name=name, storage_path=storage_path, num_cpus=num_cpus, address=address,
                     cpus_per_trial=cpus_per_trial, resume=resume, trials_key=key, verbose=verbose)  # fmt: skip


def parse_space(spec: str | dict[str, Any]) -> dict[str, Any]:
    """Check a search space over :class:`~training.config.TrainConfig` fields and turn it into Tune's.

    Format (JSON): ``{"field": {"uniform": [lo, hi]} | {"loguniform": [lo, hi]} | {"randint": [lo, hi]}
    | {"choice": [v, ...]} | {"grid": [v, ...]}}``; a plain value fixes the field.

    :param spec: the space as a dict, a JSON string, or the path of a JSON file.
    :raises ValueError: unknown fields or distributions, bad bounds, or an unreadable file.
    """
    tune = require_ray()
    if isinstance(spec, str):
        text = Path(spec).read_text() if not spec.lstrip().startswith("{") and Path(spec).is_file() else spec
        try:
            spec = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"search space is neither a JSON object nor a JSON file: {exc}") from exc
    if not isinstance(spec, dict) or not spec:
        raise ValueError(f"search space must be a non-empty JSON object of TrainConfig fields, got {spec!r}")
    fields = {f.name for f in dataclasses.fields(TrainConfig)} - {"name", "out_dir", "seed", "scenario"}
    out: dict[str, Any] = {}
    for k, v in spec.items():
        if k not in fields:
            raise ValueError(f"search space: {k!r} is not a tunable TrainConfig field; fields: {sorted(fields)}")
        if not isinstance(v, dict):
            out[k] = v
            continue
        if len(v) != 1 or next(iter(v)) not in _DISTRIBUTIONS:
            raise ValueError(f"search space: {k!r} must be one of {{{', '.join(_DISTRIBUTIONS)}: ...}}, got {v!r}")
        (dist, args), = v.items()  # fmt: skip
        n = _DISTRIBUTIONS[dist]
        if not isinstance(args, list) or not args or (n is not None and len(args) != n):
            raise ValueError(f"search space: {k!r} {dist} needs {n or 'a non-empty list of'} values, got {args!r}")
        if n == 2 and not all(isinstance(a, (int, float)) for a in args):
            raise ValueError(f"search space: {k!r} {dist} bounds must be numbers, got {args!r}")
        if n == 2 and not args[0] < args[1]:
            raise ValueError(f"search space: {k!r} {dist} needs lo < hi, got {args!r}")
        if dist == "loguniform" and args[0] <= 0:
            raise ValueError(f"search space: {k!r} loguniform needs lo > 0, got {args!r}")
        out[k] = {"uniform": tune.uniform, "loguniform": tune.loguniform, "randint": tune.randint,
                  "choice": tune.choice, "grid": tune.grid_search}[dist](*args) if n else \
            {"choice": tune.choice, "grid": tune.grid_search}[dist](args)  # fmt: skip
    return out


def _describe(value: Any) -> Any:
    """A JSON-able description of a search-space entry (a Tune domain's repr holds a memory address)."""
    if hasattr(value, "sampler") and hasattr(value, "sample"):
        d: dict[str, Any] = {"domain": type(value).__name__, "sampler": type(value.sampler).__name__}
        for attr in ("lower", "upper", "categories"):
            if hasattr(value, attr):
                d[attr] = getattr(value, attr)
        return json.loads(json.dumps(d, default=repr))
    return json.loads(json.dumps(value, default=repr))


def run_sweep(
    base: Trial,
    space: dict[str, Any],
    *,
    num_samples: int = 8,
    scheduler: str = "asha",
    grace_period: int | None = None,
    reduction_factor: float = 3,
    name: str = "sweep",
    storage_path: str | os.PathLike = "runs/tune",
    num_cpus: int | None = None,
    address: str | None = None,
    cpus_per_trial: float = 1,
    resume: bool = True,
    verbose: int = 1,
) -> list[dict[str, Any]]:
    """Sample ``num_samples`` configurations from ``space`` around ``base`` and run them through Tune.

    The metric is the evaluation RMS position error (``base.evaluation``, on validation seeds),
    minimised; with ``scheduler="asha"`` a trial reports it every ``base.evaluation.every`` robot-steps
    and poor trials stop early (their run folder then has no ``model.zip``).

    ``name``, ``storage_path``, ``num_cpus``, ``address``, ``cpus_per_trial``, ``resume``, ``verbose``: as
    :func:`run_trials`.

    :param base: the trial that sampled values replace fields of (each run is named ``<name>_<trial id>``).
    :param space: the search space, from :func:`parse_space`.
    :param num_samples: configurations sampled (each ``grid`` value is crossed with them).
    :param scheduler: ``asha`` (early stopping) or ``fifo`` (every trial runs to the end).
    :param grace_period: ASHA: robot-steps before a trial may be stopped (default: ``evaluation.every``).
    :param reduction_factor: ASHA: the fraction 1/reduction_factor of trials promoted at each rung.
    :returns: one row per trial: the sampled values, robot-steps reached and the last evaluation.
    """
    require_ray()
    if base.evaluation is None:
        raise ValueError("a sweep needs base.evaluation (the metric is its RMS position error)")
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler must be one of {SCHEDULERS}, got {scheduler!r}")
    if isinstance(num_samples, bool) or not isinstance(num_samples, int) or num_samples < 1:
        raise ValueError(f"num_samples must be an integer >= 1, got {num_samples!r}")
    sched = None
    if scheduler == "asha":
        every = base.evaluation.every
        if every < 1:
            raise ValueError(
                "scheduler 'asha' needs intermediate reports: set the evaluation's every (--eval-every) > 0"
            )
        if not reduction_factor > 1:
            raise ValueError(f"reduction_factor must be > 1, got {reduction_factor!r}")
        from ray.tune.schedulers import ASHAScheduler

        sched = ASHAScheduler(time_attr="robot_steps", max_t=base.config.total_timesteps,
                              grace_period=grace_period or every, reduction_factor=reduction_factor)  # fmt: skip
    key = {"base": json.loads(base.to_json()), "space": {k: _describe(v) for k, v in sorted(space.items())},
           "num_samples": num_samples,
           "scheduler": scheduler}  # fmt: skip
    param_space = {"run": base.config.name, "hparams": space}
    return _tune_run(param_space, {base.config.name: base.to_json()}, name=name, storage_path=storage_path, num_cpus=num_cpus, address=address,
                     cpus_per_trial=cpus_per_trial, resume=resume, num_samples=num_samples, scheduler=sched,
                     metric="rms_position_error", mode="min", trials_key=key, verbose=verbose)  # fmt: skip


def grid_trials(scenarios: Sequence[str], modes: Sequence[str], seeds: Sequence[int], *, algo: str, out_dir: str,
                train_args: Sequence[str] = (), evaluation: EvalSpec | None = None) -> list[Trial]:  # fmt: skip
    """The trials of a scenario × mode × seed grid (run names ``<algo>_<mode>_<scenario>_s<seed>``).

    ``scenarios``, ``modes``, ``seeds``: the grid's axes.

    :param algo: learning algorithm.
    :param out_dir: folder of the runs.
    :param train_args: further ``training.train`` flags, applied to every trial.
    :param evaluation: the evaluation of every trial.
    """
    trials = []
    for sc in scenarios:
        for mode in modes:
            for seed in seeds:
                flags = ["--out-dir", out_dir, "--scenario", sc, "--algo", algo, "--mode", mode, "--seed", str(seed),
                         *train_args]  # fmt: skip
                cfg = parse_args(flags)
                trials.append(Trial(cfg, evaluation, {"task": sc, "learner": f"{algo}-{mode}"}))
    return trials


def format_table(rows: list[dict[str, Any]], extra: Sequence[str] = ()) -> str:
    """A markdown table of result rows (one line per trial)."""
    cols = ["name", *extra, "robot_steps", "train_wall_s", *RESULT_METRICS]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = [f"{r[c]:.4g}" if isinstance(r.get(c), float) else str(r.get(c, "")) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _build_parser() -> argparse.ArgumentParser:
    from evaluation.evaluate import parse_seeds

    p = argparse.ArgumentParser(prog=prog_name("python -m training.tune_runner"), description=__doc__,
                                formatter_class=DefaultsHelpFormatter)  # fmt: skip
    p.add_argument(
        "command", choices=("grid", "sweep"), help="grid: every scenario × mode × seed; sweep: sample a space"
    )
    p.add_argument("--out", default="runs/tune", help="folder of the runs, of Tune's state and of the result table")
    p.add_argument("--name", default=None, help="experiment name (default: the command)")
    p.add_argument("--scenarios", nargs="+", default=["mismatch"], help="scenario presets")
    p.add_argument("--modes", nargs="+", default=["residual"], choices=MODES, help="residual and/or scratch")
    p.add_argument("--algo", default="ppo", choices=("ppo", "sac"), help="learning algorithm")
    p.add_argument("--seeds", nargs="+", type=int, default=[0], help="training seeds")
    p.add_argument("--eval-seeds", type=parse_seeds, default=parse_seeds(DEFAULT_VALIDATION_SEEDS),
                   help="episode seeds of the evaluation (validation seeds)")  # fmt: skip
    p.add_argument(
        "--eval-horizon", type=float, default=None, help="evaluation episode length [s] (default: scenario's)"
    )
    p.add_argument("--eval-every", type=int, default=0, help="sweep: report an evaluation every this many robot-steps")
    p.add_argument("--space", default=None, help="sweep: search space, a JSON object or a JSON file (see parse_space)")
    p.add_argument("--num-samples", type=int, default=8, help="sweep: configurations to sample")
    p.add_argument("--scheduler", choices=SCHEDULERS, default="asha", help="sweep: Tune scheduler")
    p.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray instance (default: all)")
    p.add_argument("--address", default=None, help="join this Ray cluster (HEAD:6379) instead of a local instance")
    p.add_argument("--cpus-per-trial", type=float, default=1.0, help="CPUs reserved by each trial")
    p.add_argument("--no-resume", action="store_true", help="refuse to continue an existing experiment folder")
    p.epilog = "Flags after '--' go to training.train, for every trial."
    return p


def main(argv: list[str] | None = None) -> None:
    p = _build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    cut = argv.index("--") if "--" in argv else len(argv)
    args = p.parse_args(argv[:cut])
    args.train_args = argv[cut + 1 :]
    from sync_formation_env.scenarios import scenario_names

    unknown = [s for s in args.scenarios if s not in scenario_names()]
    if unknown:
        p.error(f"unknown scenario(s) {unknown}; available: {', '.join(scenario_names())}")
    if args.command == "grid" and args.space is not None:
        p.error("--space belongs to the sweep command")
    if args.command == "sweep" and args.space is None:
        p.error("sweep needs --space (a JSON object or file)")
    if args.command == "sweep" and len(args.scenarios) * len(args.modes) * len(args.seeds) != 1:
        p.error("sweep samples around one base trial: give one scenario, one mode and one seed")
    try:
        require_ray()
    except ImportError as exc:
        p.error(str(exc))
    name = args.name or args.command
    try:
        spec = EvalSpec(tuple(args.eval_seeds), horizon=args.eval_horizon, every=args.eval_every)
        trials = grid_trials(args.scenarios, args.modes, args.seeds, algo=args.algo, out_dir=args.out,
                             train_args=args.train_args, evaluation=spec)  # fmt: skip
        common = dict(name=name, storage_path=args.out, num_cpus=args.num_cpus, address=args.address,
                      cpus_per_trial=args.cpus_per_trial, resume=not args.no_resume)  # fmt: skip
        if args.command == "grid":
            rows = run_trials(trials, **common)
            extra: list[str] = ["task", "learner", "seed"]
        else:
            space = parse_space(args.space)
            rows = run_sweep(trials[0], space, num_samples=args.num_samples, scheduler=args.scheduler, **common)
            extra = sorted(space)
    except ValueError as exc:
        p.error(str(exc))
    except RuntimeError as exc:  # a trial failed: Tune has printed its traceback and kept its log
        sys.exit(f"{p.prog}: {exc}")
    table = format_table(rows, extra)
    out = Path(args.out)
    (out / f"{name}_results.json").write_text(json.dumps(rows, indent=2))
    (out / f"{name}_results.md").write_text(table + "\n")
    print(table)
    print(f"wrote {out / f'{name}_results.md'}, {out / f'{name}_results.json'}")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
