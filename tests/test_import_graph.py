"""The package's import graph, read from the source tree with ``ast``: its modules import only downward,
in the order of :data:`LAYERS`, and no module imports itself in a cycle.

Every module of the folders that setup.cfg's ``package_dir`` maps into ``legged_thermal`` is parsed. An
import of ``legged_thermal.*`` (absolute or relative, at module level or inside a function) is an edge
to the module it names, not to that module's parent packages. Imports under ``if TYPE_CHECKING:`` are
edges of the layer rule (a type names what a module depends on) but not of the cycle check, as they
never run. A package ``__init__`` with ``lazy_exports`` has an edge to each submodule it serves.
"""

from __future__ import annotations

import ast
import configparser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "legged_thermal"

Graph = dict[str, set[str]]

LAYERS: tuple[dict[str, tuple[str, ...]], ...] = (
    {
        "utilities": (
            "",
            "config",
            "registry",
            "errors",
            "progress",
            "provenance",
            "cli",
            "lazy",
            "masks",
            "interrupts",
            "device",
            "resources",
        )
    },
    {"sim": ("sim",)},
    {"thermal": ("thermal",)},
    {"rewards": ("rewards",)},
    {"training config": ("learning.config",)},
    {"envs": ("envs",)},
    {"learning": ("learning",)},
    {"telemetry": ("telemetry",)},
    {"scenario": ("scenario",)},
    {"eval": ("eval",), "deploy": ("deploy",)},
    {"entry points": ("train", "play", "bench", "bench_graphs")},
)
"""The package's layers, lowest first: a module imports modules of its own layer and of the layers below,
never above, and never of a layer beside its own (eval and deploy: what both need lies below them, in
``scenario``). Names are relative to ``legged_thermal`` (``""``: its ``__init__``) and stand for the module
and, for a package, every module in it; the longest name wins, so the training config dataclasses
(``learning.config``, data that the task config holds) lie below the learner's code and the envs. ``cli``
(argument types, bad input answered in one line) is a utility: every tool's ``main`` uses it, in whichever
layer the tool lives."""


def package_dirs(root: Path) -> dict[str, Path]:
    """Package name -> source folder, from setup.cfg's ``[options] package_dir``."""
    setup = configparser.ConfigParser()
    setup.read(root / "setup.cfg")
    pairs = (line.split("=") for line in setup["options"]["package_dir"].strip().splitlines())
    return {name.strip(): root / folder.strip() for name, folder in pairs}


def discover_modules(dirs: dict[str, Path]) -> dict[str, Path]:
    """Module name -> file of every ``.py`` file under the package folders."""
    modules: dict[str, Path] = {}
    for package, folder in dirs.items():
        for path in sorted(folder.rglob("*.py")):
            parts = list(path.relative_to(folder).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join([package, *parts])] = path
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _nodes(tree: ast.AST, *, type_checking: bool) -> list[ast.AST]:
    """Every node of ``tree``; without ``type_checking``, not the bodies of ``if TYPE_CHECKING:`` (their
    ``else`` runs)."""
    nodes, stack = [], [tree]
    while stack:
        node = stack.pop()
        nodes.append(node)
        if not type_checking and isinstance(node, ast.If) and _is_type_checking(node.test):
            stack.extend(node.orelse)
            continue
        stack.extend(ast.iter_child_nodes(node))
    return nodes


def _lazy_export_targets(tree: ast.Module, nodes: list[ast.AST]) -> list[str]:
    """Submodule names that ``lazy_exports(__name__, mapping)`` calls in ``tree`` serve."""
    assigned = {
        target.id: node.value
        for node in tree.body
        if isinstance(node, ast.Assign)
        for target in node.targets
        if isinstance(target, ast.Name)
    }
    targets = []
    for node in nodes:
        if not (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "lazy_exports"):
            continue
        mapping = node.args[1]
        if isinstance(mapping, ast.Name):
            mapping = assigned.get(mapping.id, mapping)
        assert isinstance(mapping, ast.Dict), f"lazy_exports at line {node.lineno}: expected a dict literal"
        targets += [ast.literal_eval(value) for value in mapping.values]
    return targets


def module_imports(
    name: str, path: Path, modules: dict[str, Path], *, type_checking: bool = False
) -> set[str]:
    """The ``legged_thermal`` modules that module ``name`` (source ``path``) imports when it runs, and with
    ``type_checking`` those it imports for type checking too."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == "__init__.py"
    nodes = _nodes(tree, type_checking=type_checking)
    edges = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            edges |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[: len(base) - node.level + is_package]
                source = ".".join([*base, node.module] if node.module else base)
            else:
                source = node.module or ""
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                edges.add(submodule if submodule in modules else source)
    if is_package:
        edges |= {f"{name}.{target}" for target in _lazy_export_targets(tree, nodes)}
    return {e for e in edges if e == PACKAGE or e.startswith(PACKAGE + ".")}


def import_graph(root: Path, *, type_checking: bool = False) -> Graph:
    """Module -> the package modules it imports (with ``type_checking``: for type checking too), for every
    module of the tree at ``root``."""
    modules = discover_modules(package_dirs(root))
    return {
        name: module_imports(name, path, modules, type_checking=type_checking)
        for name, path in modules.items()
    }


def _layer_names() -> dict[str, tuple[int, str]]:
    return {
        name: (rank, layer)
        for rank, tier in enumerate(LAYERS)
        for layer, names in tier.items()
        for name in names
    }


def layer_of(module: str) -> tuple[int, str] | None:
    """(rank, name) of the layer of ``module`` in :data:`LAYERS`, or None where no name covers it."""
    names = _layer_names()
    parts = module.removeprefix(PACKAGE).removeprefix(".").split(".")
    for end in range(len(parts), 0, -1):
        key = ".".join(parts[:end])
        if key in names and (key or module == PACKAGE):
            return names[key]
    return None


def layer_violations(graph: Graph) -> list[str]:
    """Each edge of ``graph`` that goes up :data:`LAYERS` or to a layer beside its own, as one line."""
    violations = []
    for module, targets in sorted(graph.items()):
        rank, layer = layer_of(module) or (-1, "none")
        for target in sorted(targets):
            target_rank, target_layer = layer_of(target) or (len(LAYERS), "none")
            if target_rank > rank or (target_rank == rank and target_layer != layer):
                violations.append(f"{module} ({layer}) imports {target} ({target_layer})")
    return violations


def find_cycles(graph: Graph) -> list[list[str]]:
    """One cycle ``[a, b, ..., a]`` through each strongly connected component that has one (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for succ in sorted(graph.get(node, ())):
            if succ not in index:
                connect(succ)
                low[node] = min(low[node], low[succ])
            elif succ in on_stack:
                low[node] = min(low[node], index[succ])
        if low[node] == index[node]:
            component = []
            while not component or component[-1] != node:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1 or node in graph.get(node, ()):
                components.append(component)

    for node in sorted(graph):
        if node not in index:
            connect(node)
    return [_cycle_in(graph, set(component)) for component in components]


def _cycle_in(graph: Graph, component: set[str]) -> list[str]:
    """A cycle through the smallest module of a strongly connected ``component`` (a shortest one)."""
    start = min(component)
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        following = []
        for node in frontier:
            for succ in sorted(graph.get(node, set()) & component):
                if succ == start:
                    return [*paths[node], start]
                if succ not in paths:
                    paths[succ] = [*paths[node], succ]
                    following.append(succ)
        frontier = following
    raise AssertionError(f"no cycle through {start} in {sorted(component)}")


def test_the_package_has_no_import_cycle() -> None:
    graph = import_graph(ROOT)
    assert "legged_thermal.eval.scenario" in graph and "legged_thermal.thermal.network" in graph
    cycles = find_cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(cycle) for cycle in cycles)


def test_every_imported_package_module_exists() -> None:
    """A stale import (a module moved or renamed) fails here, not only when its function first runs."""
    graph = import_graph(ROOT)
    missing = sorted(
        f"{name} imports {target}"
        for name, targets in graph.items()
        for target in targets
        if target not in graph
    )
    assert not missing, "\n".join(missing)


def test_every_module_has_a_layer() -> None:
    unplaced = sorted(module for module in import_graph(ROOT) if layer_of(module) is None)
    assert not unplaced, "modules that no layer of LAYERS names: " + ", ".join(unplaced)


def test_imports_go_down_the_layers() -> None:
    violations = layer_violations(import_graph(ROOT, type_checking=True))
    assert not violations, "imports against LAYERS:\n" + "\n".join(violations)


def test_an_upward_or_sideways_import_breaks_the_layers() -> None:
    assert layer_of("legged_thermal") == layer_of("legged_thermal.cli") == (0, "utilities")
    assert layer_of("legged_thermal.learning.config")[0] < layer_of("legged_thermal.envs.config")[0]
    assert layer_of("legged_thermal.envs.config")[0] < layer_of("legged_thermal.learning.runner")[0]
    assert layer_of("legged_thermal.eval.scenario")[0] == layer_of("legged_thermal.deploy.session")[0]
    assert layer_of("legged_thermal.unknown") is None
    graph = import_graph(ROOT, type_checking=True)
    before = set(layer_violations(graph))
    graph["legged_thermal.thermal.network"].add("legged_thermal.envs.config")
    graph["legged_thermal.learning.config"].add("legged_thermal.learning.runner")
    graph["legged_thermal.deploy.session"].add("legged_thermal.eval.scenario")
    graph["legged_thermal.eval.tables"].add("legged_thermal.eval.plots")  # the same layer: allowed
    graph["legged_thermal.eval.tables"].add("legged_thermal.scenario.tally")  # downward: allowed
    assert [line for line in layer_violations(graph) if line not in before] == [
        "legged_thermal.deploy.session (deploy) imports legged_thermal.eval.scenario (eval)",
        "legged_thermal.learning.config (training config) imports legged_thermal.learning.runner (learning)",
        "legged_thermal.thermal.network (thermal) imports legged_thermal.envs.config (envs)",
    ]


@pytest.fixture
def toy_tree(tmp_path: Path) -> Path:
    """A package ``legged_thermal`` (folder pkg/) and ``legged_thermal.extra`` (folder extra/)."""
    (tmp_path / "setup.cfg").write_text(
        "[options]\npackage_dir =\n    legged_thermal = pkg\n    legged_thermal.extra = extra\n"
    )
    files = {
        "pkg/__init__.py": "",
        "pkg/a.py": "def f():\n    from legged_thermal.sub import b\n",
        "pkg/sub/__init__.py": (
            "from legged_thermal.lazy import lazy_exports\n_EXPORTS = {'C': 'c'}\n"
            "__getattr__ = lazy_exports(__name__, _EXPORTS)\n"
        ),
        "pkg/sub/b.py": "from .. import a\nfrom . import c\n",
        "pkg/sub/c.py": (
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from legged_thermal.sub import b\n"
            "else:\n    import legged_thermal.extra.d\n"
        ),
        "pkg/lazy.py": "import legged_thermal.extra.d\n",
        "extra/__init__.py": "",
        "extra/d.py": "from legged_thermal.sub.c import C\nimport os\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    return tmp_path


def test_the_graph_reads_every_kind_of_import(toy_tree: Path) -> None:
    assert import_graph(toy_tree) == {
        "legged_thermal": set(),
        "legged_thermal.a": {"legged_thermal.sub.b"},  # inside a function; b is a module: no edge to sub
        "legged_thermal.sub": {"legged_thermal.lazy", "legged_thermal.sub.c"},  # lazy_exports
        "legged_thermal.sub.b": {"legged_thermal.a", "legged_thermal.sub.c"},  # relative
        "legged_thermal.sub.c": {"legged_thermal.extra.d"},  # the TYPE_CHECKING import is skipped
        "legged_thermal.lazy": {"legged_thermal.extra.d"},
        "legged_thermal.extra": set(),
        "legged_thermal.extra.d": {"legged_thermal.sub.c"},  # C is no module: the edge goes to c
    }
    with_types = import_graph(toy_tree, type_checking=True)["legged_thermal.sub.c"]
    assert with_types == {"legged_thermal.sub.b", "legged_thermal.extra.d"}


def test_a_cycle_is_found_and_printed(toy_tree: Path) -> None:
    cycles = find_cycles(import_graph(toy_tree))
    assert sorted(cycles) == [
        ["legged_thermal.a", "legged_thermal.sub.b", "legged_thermal.a"],
        ["legged_thermal.extra.d", "legged_thermal.sub.c", "legged_thermal.extra.d"],
    ]
    assert find_cycles({"x": {"x"}, "y": set()}) == [["x", "x"]]
