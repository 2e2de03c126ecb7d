"""Every command in the code blocks of the README and of the documentation pages works: each is run in a
temporary folder, as a user would.

The commands are read from the files themselves (:data:`PAGES`: ``README.md``, then every ``docs/*.md``
but :data:`NOT_SCANNED`), so a command added later is run too:

* every logical command of a ``bash`` block (``\\`` continuations and multi-line quotes joined; ``&&`` chains
  split) and every ``python`` block (run as a script) is one test, named by its file and line; a python block
  whose first line is ``# <name>.py`` is also written as that file into the folders of its page's later blocks
  (e.g. the policy module that ``docs/submit.md``'s command evaluates);
* a command (or python block) already shown in an earlier file is skipped there with the place where it
  runs (the README first), so a command repeated on a page runs once;
* a command whose trailing comment starts with ``# slow`` (e.g. ``# slow: takes minutes``) is skipped
  with that comment as the reason, and so is a ``python`` block containing such a comment;
  ``training.train`` is the one exception: marked slow, it runs with a smoke budget of 512 robot-steps
  (:data:`SMOKE_FLAGS`), so that the evaluation of its ``model.zip`` that follows it in its code block has a model;
* ``pip install …`` (changes the environment: CI installs from a clean clone) and ``python -m pytest …``
  (this suite) are skipped with that reason; every other command runs;
* a command must exit with 0 and write the files it is documented to write (:func:`_expected_files`);
  commands of one code block run in order in one folder (a later one may use an earlier one's output).

The temporary folder holds links to the checkout's data folders (``models``, ``docs``) so that paths in the
README and the pages resolve as from a clone; the project's code is imported from the checkout (``PYTHONPATH``).

Not scanned (:data:`NOT_SCANNED`): ``docs/tasks.md``, ``docs/leaderboard.md``, ``docs/mappo.md`` and
``docs/synchronisation.md`` with its evidence pages ``docs/synchronisation-cascade.md`` and
``docs/synchronisation-analysis.md``, pages written for their own subject whose commands are long runs (MAPPO
trainings, the synchronisation study and its sweeps, minutes each) documented with their cost, and the
generated tables under ``docs/results/``; their subjects have their own tests (``test_tasks.py``,
``test_leaderboard.py``, ``test_mappo.py``, ``test_sync_study.py``).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import pytest

from sync_formation_env import INFO_KEYS

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: pages that are not scanned for commands (see the module docstring)
NOT_SCANNED = (
    "docs/tasks.md",
    "docs/leaderboard.md",
    "docs/mappo.md",
    "docs/synchronisation.md",
    "docs/synchronisation-cascade.md",
    "docs/synchronisation-analysis.md",
)
#: the files whose code blocks are run, the README first
PAGES = (
    README,
    *(p for p in sorted((ROOT / "docs").glob("*.md")) if p.relative_to(ROOT).as_posix() not in NOT_SCANNED),
)
SLOW = re.compile(r"#\s*slow\b[:,]?\s*(.*)$")
#: the smoke budget that stands in for a slow ``training.train`` run (so the commands after it have a model)
SMOKE_FLAGS = ("--total-timesteps", "512", "--num-envs", "2", "--n-steps", "32", "--batch-size", "64",
               "--log-every", "128", "--checkpoint-every", "256", "--progress", "false")  # fmt: skip
DATA_LINKS = ("models", "docs")
TIMEOUT_S = 300


@dataclass(frozen=True)
class Command:
    file: str  #: the file (relative to the checkout) whose code block holds the command
    line: int  #: line where the command (or python block) starts
    block: int  #: index of its code block
    lang: str  #: "bash" or "python"
    text: str  #: the command as written (or the python block's code)
    slow: str | None  #: the reason after "# slow", if marked
    same_as: str | None = None  #: ``file:line`` of the same command in an earlier file (it runs there)

    @property
    def id(self) -> str:
        if self.lang != "bash":
            return f"{self.file}:{self.line} python block"
        flat = " ".join(self.text.split())
        return f"{self.file}:{self.line} " + (flat if len(flat) <= 90 else f"{flat[:55]} ... {flat[-30:]}")


def _blocks(text: str) -> list[tuple[int, str, list[str]]]:
    """Fenced code blocks: (first line number of the body, language, body lines)."""
    out, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if m:
            j = i + 1
            while not lines[j].startswith("```"):
                j += 1
            out.append((i + 2, m.group(1), lines[i + 1 : j]))
            i = j
        i += 1
    return out


def _complete(text: str) -> bool:
    """Whether ``text`` is a whole shell command (no open quote, no trailing continuation)."""
    if text.rstrip().endswith("\\"):
        return False
    try:
        shlex.split(text, comments=True)
    except ValueError:
        return False
    return True


def _trailing_comment(text: str) -> str:
    """The comment at the end of the command's last line (outside quotes), or ''."""
    offset = text.rfind("\n") + 1
    for k in range(offset, len(text)):
        if text[k] == "#" and text[k - 1].isspace() and _complete(text[:k]):
            return text[k:]
    return ""


def readme_commands() -> list[Command]:
    """The commands of every file of :data:`PAGES`, in order; repeats marked with :attr:`Command.same_as`."""
    cmds: list[Command] = []
    for page in PAGES:
        cmds += _page_commands(page)
    first: dict[tuple[str, str], Command] = {}
    for k, c in enumerate(cmds):
        seen = first.setdefault((c.lang, c.text), c)
        if seen is not c and seen.file != c.file:
            cmds[k] = replace(c, same_as=f"{seen.file}:{seen.line}")
    return cmds


def _page_commands(page: Path) -> list[Command]:
    name = page.relative_to(ROOT).as_posix()
    cmds: list[Command] = []
    for b, (start, lang, body) in enumerate(_blocks(page.read_text(encoding="utf-8"))):
        if lang == "python":
            slow = next((m.group(1) or "marked slow" for ln in body if (m := SLOW.search(ln))), None)
            cmds.append(Command(name, start, b, lang, "\n".join(body), slow))
            continue
        if lang not in ("bash", "sh", "shell", "console"):
            continue
        buf: list[str] = []
        for k, ln in enumerate(body):
            if not buf and (not ln.strip() or ln.lstrip().startswith("#")):
                continue
            buf.append(ln)
            text = "\n".join(buf)
            if _complete(text):
                m = SLOW.search(_trailing_comment(text))
                slow = (m.group(1) or "marked slow") if m else None
                first = start + k - len(buf) + 1
                parts = _segments(text)
                for argv in parts:  # a chain `a && b` gives one test per part, so none is skipped unseen
                    cmds.append(Command(name, first, b, "bash", text if len(parts) == 1 else shlex.join(argv), slow))
                buf = []
        assert not buf, f"{name}:{start}: unterminated command {buf}"
    return cmds


def _segments(text: str) -> list[list[str]]:
    """The command's ``&&``-separated parts, each as argv tokens (comments removed)."""
    lex = shlex.shlex(text.replace("\\\n", " "), posix=True, punctuation_chars=True)
    lex.whitespace_split = True
    parts: list[list[str]] = [[]]
    for tok in lex:
        if tok == "&&":
            parts.append([])
        elif tok in (";", "|", "||", "&"):
            raise AssertionError(f"the command test runs '&&' chains only, not {tok!r}: {text!r}")
        else:
            parts[-1].append(tok)
    return [p for p in parts if p]


def _module(argv: list[str]) -> str | None:
    if len(argv) >= 3 and argv[0] in ("python", "python3") and argv[1] == "-m":
        return argv[2]
    return None


def _flag(argv: list[str], name: str, default: str | None = None) -> list[str] | None:
    """The values after ``name`` (up to the next flag), or ``[default]``."""
    if name not in argv:
        return None if default is None else [default]
    k = argv.index(name) + 1
    vals = []
    while k < len(argv) and not argv[k].startswith("--"):
        vals.append(argv[k])
        k += 1
    return vals


def _expected_files(argv: list[str], cwd: Path) -> list[Path]:
    """What a command is documented to write (README, pages and the scripts' docstrings), relative to ``cwd``."""
    mod, args = _module(argv), argv[3:]
    if "--help" in args or "-h" in args:
        return []
    if mod == "evaluation.evaluate":
        out = cwd / _flag(args, "--out", "results/eval")[0]
        files = [out / f for f in ("summary.md", "summary.json", "episodes.csv", "episodes.json")]
        if "--no-figures" not in args:
            import json

            rows = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else []
            n_fig2, n_fig3 = len(list(out.glob("fig2_trajectories_*.png"))), len(list(out.glob("fig3_errors_*.png")))
            assert rows and n_fig2 == n_fig3 == len(rows), f"{len(rows)} runs but {n_fig2} / {n_fig3} figures"
        return files
    if mod == "training.train":
        from training.config import parse_args

        run = cwd / parse_args(args).run_dir
        return [run / f for f in ("config.json", "model.zip", "obs_rms.npz", "progress.csv", "summary.json")]
    if mod == "benchmarks.bench":
        return [cwd / _flag(args, "--json", "bench_results.json")[0]]
    if mod == "evaluation.task_eval":
        return [cwd / f for flag in ("--json", "--row") for f in (_flag(args, flag) or [])]
    out = _flag(args, "--out")
    return [cwd / out[0]] if out else []


_FOLDERS: dict[tuple[str, int], Path] = {}
#: the first line of a python block that is also a file of its page's folder (e.g. ``# my_policy.py``)
NAMED_FILE = re.compile(r"^# (\w+\.py)\n")


def _folder(cmd: Command, factory: pytest.TempPathFactory) -> Path:
    key = (cmd.file, cmd.block)
    if key not in _FOLDERS:
        d = factory.mktemp(f"{Path(cmd.file).stem}_block{cmd.block}")
        for name in DATA_LINKS:
            (d / name).symlink_to(ROOT / name, target_is_directory=True)
        for c in COMMANDS:  # a python block that opens with `# <name>.py` is a file the page's later commands use
            m = NAMED_FILE.match(c.text)
            if c.file == cmd.file and c.lang == "python" and c.block < cmd.block and m:
                (d / m.group(1)).write_text(c.text)
        _FOLDERS[key] = d
    return _FOLDERS[key]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")  # `python` is this one
    env["MPLBACKEND"] = "Agg"
    return env


def _run(args: list[str] | str, cwd: Path, lang: str = "bash") -> subprocess.CompletedProcess:
    argv = ["bash", "-c", args] if isinstance(args, str) else args
    if lang == "python":
        argv = [sys.executable, "-c", args]
    return subprocess.run(argv, cwd=cwd, env=_env(), capture_output=True, text=True, timeout=TIMEOUT_S)


COMMANDS = readme_commands()


def _plan(cmd: Command) -> tuple[str, list[str]] | str:
    """What to run for ``cmd``: ``(shell text, argv)``, or the reason it is skipped."""
    argv = _segments(cmd.text)[0]
    mod = _module(argv)
    if (argv[0] in ("pip", "pip3") and argv[1:2] == ["install"]) or mod == "pip":
        return f"'{shlex.join(argv)}' installs packages (CI installs the project from a clean clone)"
    if mod == "pytest":
        return f"'{shlex.join(argv)}' is this test suite"
    if cmd.slow is None:
        return cmd.text, argv
    if mod != "training.train":
        return f"marked '# slow' in {cmd.file}: {cmd.slow}"
    argv = argv + list(SMOKE_FLAGS)
    return shlex.join(argv), argv


_DONE: set[Command] = set()


def _execute(cmd: Command, text: str, argv: list[str], cwd: Path) -> None:
    proc = _run(text, cwd)
    assert proc.returncode == 0, f"{cmd.file}:{cmd.line}: {text}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
    if "--help" in argv:
        assert proc.stdout.startswith("usage:"), proc.stdout[:200]
    for f in _expected_files(argv, cwd):
        assert f.is_file() and f.stat().st_size > 0, f"{cmd.file}:{cmd.line}: {text} did not write {f}"
    _DONE.add(cmd)


@pytest.mark.parametrize("cmd", COMMANDS, ids=[c.id for c in COMMANDS])
def test_readme_command(cmd: Command, tmp_path_factory: pytest.TempPathFactory) -> None:
    if cmd.same_as is not None:
        pytest.skip(f"the same command as {cmd.same_as}, which runs it")
    cwd = _folder(cmd, tmp_path_factory)
    if cmd.lang == "python":
        if cmd.slow is not None:
            pytest.skip(f"marked '# slow' in {cmd.file}: {cmd.slow}")
        proc = _run(cmd.text, cwd, "python")
        assert proc.returncode == 0, f"{cmd.file}:{cmd.line}\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}"
        return
    plan = _plan(cmd)
    if isinstance(plan, str):
        pytest.skip(plan)
    for earlier in COMMANDS:  # a command may use what the ones before it in its block wrote (run alone: -k)
        if (earlier.file, earlier.block) == (cmd.file, cmd.block) and earlier.line < cmd.line and earlier not in _DONE:
            prev = _plan(earlier)
            if not isinstance(prev, str):
                _execute(earlier, *prev, cwd)
    _execute(cmd, *plan, cwd)


def _page(name: str) -> str:
    return (ROOT / name).read_text(encoding="utf-8")


def test_the_readme_has_commands_and_marks_the_slow_ones():
    assert len(COMMANDS) >= 10
    texts = [c.text for c in COMMANDS]
    for needed in ("python -m evaluation.evaluate --out results/main", "models/residual_annealed_over_cascade_noisy_5ms",
                   "python -m baselines.coupling_analysis", "python -m sync_formation_env"):  # fmt: skip
        assert any(needed in t for t in texts), needed
    train = [c for c in COMMANDS if "python -m training.train --scenario" in c.text]
    assert train and all(c.slow for c in train)


def test_every_script_has_its_help_command_in_the_docs():
    from test_cli_help import _script_modules

    shown = {_module(argv) for c in COMMANDS if c.lang == "bash" for argv in _segments(c.text) if "--help" in argv}
    missing = sorted(m for m in _script_modules() if m not in shown)
    assert not missing, f"add `python -m <script> --help` to docs/cli.md for {missing}"


def _python_block(marker: str) -> Command:
    return next(c for c in COMMANDS if c.lang == "python" and marker in c.text)


def test_minimal_example_prints_the_same_numbers_every_run(tmp_path):
    code = _python_block("parallel_env(scenario=").text
    first, second = (_run(code, tmp_path, "python") for _ in range(2))
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    assert first.stdout.strip() and first.stdout == second.stdout


def _table_after(text: str, anchor: str) -> list[list[str]]:
    lines = text.splitlines()
    k = next(i for i, ln in enumerate(lines) if anchor in ln)
    while not lines[k].startswith("|"):
        k += 1
    rows = []
    while k < len(lines) and lines[k].startswith("|"):
        rows.append([c.strip() for c in lines[k].strip().strip("|").split("|")])
        k += 1
    return rows


def test_baseline_page_main_table_has_the_columns_summary_md_writes(tmp_path):
    proc = _run(["python", "-m", "evaluation.evaluate", "--seeds", "1", "--steps", "3", "--no-figures",
                 "--no-progress", "--out", "res"], tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    written = _table_after((tmp_path / "res" / "summary.md").read_text(), "| policy")
    shown = _table_after(_page("docs/baseline.md"), "The main command (")
    assert shown[0] == written[0]
    assert [r[:3] for r in shown[2:]] == [r[:3] for r in written[2:]]  # the same runs (policy, scenario, τ_max)


def test_environment_page_info_table_is_info_keys():
    rows = _table_after(_page("docs/environment.md"), "**Info**")
    keys = [r[0].strip("`") for r in rows[2:]]
    assert keys == list(INFO_KEYS)
    for r in rows[2:]:
        shape = INFO_KEYS[r[0].strip("`")][0]
        assert r[1] == (" × ".join(str(n) for n in shape) if shape else "1"), r
        assert [r[2], r[3]] == list(INFO_KEYS[r[0].strip("`")][1:]), r
