"""The packages depend one way: ``sync_formation_env`` ← ``baselines`` ← ``evaluation`` ← ``training`` ← ``benchmarks``.

Every module of these packages is parsed (``ast``), so an import inside a function (a lazy import) counts
as much as one at the top; so does ``importlib.import_module`` with a literal name. A module may import
its own package and the ones below it, never one above; there is no cycle between packages, and none
between modules either (a lazy cycle such as ``package/__init__`` ↔ one of its modules hides an order
dependence). Imports under ``if TYPE_CHECKING:`` are left out: they are never executed, only read by type
checkers (an option's spec names ``EnvConfig`` in its annotations, the config holds the spec). No module of the packages
above the environment is longer than :data:`MAX_LINES`.

Inside ``training``, each learner family is a subpackage (:data:`FAMILIES`): a family never imports another, and of
``training``'s top level it imports only :data:`FAMILY_MAY_IMPORT` (the shared configuration); the top-level modules
(the trainer of any ``TrainConfig``, the leaderboard, Ray Tune) choose between the families.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: the packages, bottom first: each may import only itself and the ones before it
LAYERS = ("sync_formation_env", "baselines", "evaluation", "training", "benchmarks")
RANK = {name: k for k, name in enumerate(LAYERS)}
#: modules allowed to point upwards: none (the deprecated forwarders of 0.1 were removed in 0.2)
EXEMPT: frozenset[str] = frozenset()


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in LAYERS for p in sorted((ROOT / pkg).rglob("*.py"))}


MODULE_FILES = _modules()


def _resolve(name: str, attr: str | None) -> str:
    """``from name import attr``: the submodule ``name.attr`` if it is one, else ``name``."""
    if attr and f"{name}.{attr}" in MODULE_FILES:
        return f"{name}.{attr}"
    return name


def _is_type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def imports_of(module: str) -> set[str]:
    """Every module (of any package) that ``module`` imports, anywhere in its file."""
    path = MODULE_FILES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and _is_type_checking(block.test)
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found |= {_resolve(name, a.name) for a in node.names}
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            found.add(node.args[0].value)
    return found


def _project_edges() -> dict[str, set[str]]:
    """module -> the project's modules it imports (itself left out)."""
    edges = {}
    for module in MODULE_FILES:
        targets = set()
        for imported in imports_of(module):
            while imported and imported not in MODULE_FILES:  # `import a.b.c` of a name inside a module
                imported = imported.rpartition(".")[0]
            if imported and imported != module:
                targets.add(imported)
        edges[module] = targets
    return edges


EDGES = _project_edges()


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of nodes, or ``None``."""
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_every_package_is_parsed():
    assert {m.split(".")[0] for m in MODULE_FILES} == set(LAYERS)
    assert "evaluation.registry" in MODULE_FILES and "training.sb3.model_policy" in MODULE_FILES


def test_typing_only_imports_are_not_edges_but_runtime_ones_are():
    assert "sync_formation_env.config" not in EDGES["sync_formation_env.actuators"]  # under TYPE_CHECKING only
    assert "sync_formation_env.actuators" in EDGES["sync_formation_env.config"]  # the config holds the spec


def test_the_parser_sees_lazy_and_relative_imports():
    assert "evaluation.rollout" in EDGES["evaluation.task_eval"]  # from .rollout import ...
    assert "training.train" in EDGES["training.tune_runner"] or any(
        "training.train" in EDGES[m] for m in EDGES if m.startswith("training.tune")
    )  # imported inside a function


@pytest.mark.parametrize("module", sorted(m for m in MODULE_FILES if m not in EXEMPT))
def test_no_import_points_upwards(module):
    rank = RANK[module.split(".")[0]]
    upward = sorted(t for t in EDGES[module] if RANK[t.split(".")[0]] > rank)
    assert not upward, f"{module} imports {upward}, above its package {module.split('.')[0]!r} ({' <- '.join(LAYERS)})"


def test_no_cycle_between_packages():
    graph: dict[str, set[str]] = {}
    for module, targets in EDGES.items():
        if module in EXEMPT:
            continue
        pkg = module.split(".")[0]
        graph.setdefault(pkg, set()).update(t.split(".")[0] for t in targets if t.split(".")[0] != pkg)
    assert _cycle(graph) is None, _cycle(graph)


def test_no_cycle_between_modules():
    graph = {m: {t for t in ts if t not in EXEMPT} for m, ts in EDGES.items() if m not in EXEMPT}
    cycle = _cycle(graph)
    assert cycle is None, " -> ".join(cycle or [])


def test_the_removed_forwarders_are_gone():
    """0.2 removed the deprecated forwarding modules of ``baselines`` and its forwarded names."""
    import baselines

    for old in ("rollout", "metrics", "evaluate", "task_eval", "figures", "sync_study", "oracle", "residual",
                "mappo_policy", "_forwarders"):  # fmt: skip
        assert f"baselines.{old}" not in MODULE_FILES
    for name in ("load_policy", "register_policy_loader", "POLICY_LOADERS"):
        assert not hasattr(baselines, name)


#: the learner families of ``training``, one subpackage each
FAMILIES = ("training.sb3", "training.mappo")
#: the top-level modules of ``training`` that a family may import (what every learner shares)
FAMILY_MAY_IMPORT = frozenset({"training", "training.config"})
#: the flat modules that 0.2 moved into the families (no forwarding module is left at the old path)
MOVED = {
    "training.bound_policy": "training.sb3.bound_policy", "training.initial_policy": "training.sb3.initial_policy",
    "training.mirror_policy": "training.sb3.mirror_policy", "training.model_policy": "training.sb3.model_policy",
    "training.residual": "training.sb3.residual", "training.residual_env": "training.sb3.residual_env",
    "training.vec_env": "training.sb3.vec_env", "training.mappo_env": "training.mappo.env",
    "training.mappo_policy": "training.mappo.policy", "training.mappo_results": "training.mappo.results",
    "training.mappo_run": "training.mappo.run",
}  # fmt: skip


def _family(module: str) -> str | None:
    return next((f for f in FAMILIES if module == f or module.startswith(f + ".")), None)


def test_the_families_are_parsed():
    for family in FAMILIES:
        assert family in MODULE_FILES and f"{family}.train" in MODULE_FILES
    assert "training.sb3.train" in EDGES["training.train"] and "training.mappo.run" in EDGES["training.train"]


@pytest.mark.parametrize("module", sorted(m for m in MODULE_FILES if _family(m)))
def test_a_family_imports_no_other_family_and_of_the_top_level_only_the_shared_configuration(module):
    own = _family(module)
    other = sorted(t for t in EDGES[module] if _family(t) not in (None, own))
    assert not other, f"{module} imports {other}, of another learner family than {own!r} ({', '.join(FAMILIES)})"
    top = sorted(t for t in EDGES[module] if t.split(".")[0] == "training" and not _family(t))
    assert set(top) <= FAMILY_MAY_IMPORT, (
        f"{module} imports {top}: of training's top level a family imports only {sorted(FAMILY_MAY_IMPORT)}"
    )


@pytest.mark.parametrize("family", FAMILIES)
def test_importing_a_family_package_imports_none_of_its_modules(family):
    """``training.mappo`` and ``training.sb3`` import nothing (the leaderboard reads ``training.mappo.policy`` without
    torchrl, ``python -m training.train --help`` answers before torch)."""
    assert not EDGES[family] - {"training"}, EDGES[family]


@pytest.mark.parametrize("package", LAYERS[:3])
def test_the_packages_below_training_never_import_it(package):
    found = sorted(
        {t for m, ts in EDGES.items() if m.split(".")[0] == package for t in ts if t.split(".")[0] == "training"}
    )
    assert not found, f"{package} imports {found}"


def test_the_moved_modules_left_nothing_at_their_old_paths():
    for old, new in MOVED.items():
        assert new in MODULE_FILES and old not in MODULE_FILES, (old, new)
        assert not (ROOT / Path(*old.split("."))).with_suffix(".py").exists()


#: the longest a module of the packages above the environment may grow (a longer one is split along its seams)
MAX_LINES = 450


@pytest.mark.parametrize("package", LAYERS[1:])
def test_no_module_is_too_long(package):
    long = {m: n for m, p in MODULE_FILES.items() if m.split(".")[0] == package
            and (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}  # fmt: skip
    assert not long, f"modules over {MAX_LINES} lines: {long}"
