"""The packages depend one way: ``sync_formation_env`` ← ``baselines`` ← ``evaluation`` ← ``training`` ← ``benchmarks``.

Every module of these packages is parsed (``ast``), so an import inside a function (a lazy import) counts
as much as one at the top; so does ``importlib.import_module`` with a literal name. A module may import
its own package and the ones below it, never one above; there is no cycle between packages, and none
between modules either (a lazy cycle such as ``package/__init__`` ↔ one of its modules hides an order
dependence). Imports under ``if TYPE_CHECKING:`` are left out: they are never executed, only read by type
checkers (an option's spec names ``EnvConfig`` in its annotations, the config holds the spec). No module of the packages
above the environment is longer than :data:`MAX_LINES`.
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
    assert "evaluation.registry" in MODULE_FILES and "training.model_policy" in MODULE_FILES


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


#: the longest a module of the packages above the environment may grow (a longer one is split along its seams)
MAX_LINES = 450


@pytest.mark.parametrize("package", LAYERS[1:])
def test_no_module_is_too_long(package):
    long = {m: n for m, p in MODULE_FILES.items() if m.split(".")[0] == package
            and (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}  # fmt: skip
    assert not long, f"modules over {MAX_LINES} lines: {long}"
