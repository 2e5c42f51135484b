"""The package's layers, bottom first, and a check that no import goes against them.

A module may import modules of its own entry and of any lower layer; an import of a higher layer
is a back edge and fails the test, naming both modules and both layers. Entries that share a
layer may import each other, but not in a cycle. Every import counts, also one inside a function
(a lazy import still makes the lower layer depend on the higher one). A new package or top-level
module must be given a layer here before the test passes.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import activerl

# Bottom first. Each entry is a package (with its submodules) or a single module.
LAYERS: tuple[tuple[str, ...], ...] = (
    # base modules: atomic files, the machine record, the progress display, config range checks
    ("activerl.checks", "activerl.files", "activerl.machine", "activerl.progress"),
    # data layer: Transitions, DataSpec, ReplayBuffer, Minari I/O, transforms, caches
    ("activerl.datasets",),
    # environments, the registry, and each family's dataset generator and expert
    ("activerl.tasks",),
    ("activerl.learners",),
    # behaviour-policy training: above the learners it trains and the tasks it acts in
    ("activerl.behavior",),
    ("activerl.uncertainty",),
    ("activerl.collect",),
    ("activerl.experiment",),
    ("activerl.report",),
    ("activerl.cli",),
    # the package's front door (activerl/__init__.py alone): it imports activerl.tasks so that
    # `import activerl` registers the Gymnasium envs, and no module of ours imports it
    ("activerl",),
)

PACKAGE_ROOT = Path(activerl.__file__).parent
HERE = "tests/test_layers.py"


def module_sources(root: Path = PACKAGE_ROOT) -> dict[str, str]:
    """Dotted module name -> source text, for every .py file under the package."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path.read_text()
    return out


def imported_modules(name: str, source: str, known: set[str], is_package: bool) -> list[str]:
    """The activerl modules that `name` imports anywhere in its source (functions included)."""
    try:
        tree = ast.parse(source)
    except SyntaxError as e:
        raise AssertionError(f"{name}: cannot be parsed ({e})") from e
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the importing module's package
                package = name.split(".") if is_package else name.split(".")[:-1]
                package = package[: len(package) - node.level + 1]
                base = ".".join(package + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            # `from activerl.learners import sac` imports the module activerl.learners.sac
            subs = [f"{base}.{alias.name}" for alias in node.names if f"{base}.{alias.name}" in known]
            found += subs or [base]
    return [m for m in found if m == "activerl" or m.startswith("activerl.")]


def entry_of(module: str, layers=LAYERS) -> tuple[int, str] | None:
    """(layer index, entry) of the most specific entry holding `module`, or None."""
    best = None
    for index, entries in enumerate(layers):
        for entry in entries:
            holds = module == entry or (entry != "activerl" and module.startswith(entry + "."))
            if holds and (best is None or len(entry) > len(best[1])):
                best = (index, entry)
    return best


def layer_violations(sources: dict[str, str], layers=LAYERS) -> list[str]:
    """One line per module without a layer, per back edge and per cycle within a layer."""
    known = set(sources)
    packages = {m for m in known if any(k.startswith(m + ".") for k in known)}
    problems = []
    same_layer: dict[str, dict[str, str]] = {}  # entry -> {imported entry: "importer -> imported"}
    for name, source in sorted(sources.items()):
        mine = entry_of(name, layers)
        if mine is None:
            problems.append(f"{name} is in no layer: add it (or its package) to LAYERS in {HERE}")
            continue
        for target in imported_modules(name, source, known, name in packages):
            theirs = entry_of(target, layers)
            if theirs is None:
                problems.append(f"{name} imports {target}, which is in no layer")
            elif theirs[0] > mine[0]:
                problems.append(f"{name} (layer {mine[0]}, {mine[1]}) imports {target} (layer "
                                f"{theirs[0]}, {theirs[1]}): a lower layer may not import a higher one")
            elif theirs[0] == mine[0] and theirs[1] != mine[1]:
                same_layer.setdefault(mine[1], {}).setdefault(theirs[1], f"{name} -> {target}")
    problems += [f"cycle within a layer: {cycle}" for cycle in _cycles(same_layer)]
    return problems


def _cycles(edges: dict[str, dict[str, str]]) -> list[str]:
    """Each cycle of the entry graph once, as its chain of module imports."""
    found, done = [], set()

    def visit(node: str, path: list[str]) -> None:
        for nxt in sorted(edges.get(node, {})):
            if nxt in path:
                loop = path[path.index(nxt):] + [nxt]
                found.append(", ".join(edges[a][b] for a, b in zip(loop, loop[1:], strict=False)))
            elif nxt not in done:
                visit(nxt, path + [nxt])
        done.add(node)

    for start in sorted(edges):
        if start not in done:
            visit(start, [start])
    return found


# --- The package ---


def test_every_import_follows_the_layers():
    problems = layer_violations(module_sources())
    assert not problems, "imports against the layer order:\n" + "\n".join(problems)


def test_every_declared_entry_exists():
    known = set(module_sources())
    missing = [entry for entries in LAYERS for entry in entries if entry not in known]
    assert not missing, f"LAYERS names modules that do not exist: {missing}"


# --- The checker itself ---

TOY_LAYERS = (("activerl.files",), ("activerl.datasets",), ("activerl.tasks", "activerl.extra"),
              ("activerl.cli",), ("activerl",))


@pytest.mark.parametrize("source", [
    "from activerl.tasks.maze2d import Maze2dTask\n",
    "import activerl.tasks.maze2d\n",
    "from activerl import tasks\n",
    "def f():\n    from activerl.tasks import get_task\n    return get_task\n",
    "from ..tasks import maze2d\n",
])
def test_a_back_edge_is_named_with_both_layers(source):
    sources = {"activerl": "", "activerl.files": "", "activerl.datasets": "", "activerl.tasks": "",
               "activerl.tasks.maze2d": "", "activerl.datasets.gen": source}
    problems = layer_violations(sources, TOY_LAYERS)
    assert len(problems) == 1, problems
    assert problems[0].startswith("activerl.datasets.gen (layer 1, activerl.datasets) imports activerl.tasks")
    assert "(layer 2, activerl.tasks)" in problems[0]


def test_downward_and_own_package_imports_pass():
    sources = {"activerl": "", "activerl.files": "", "activerl.datasets": "from activerl import files\n",
               "activerl.tasks": "", "activerl.tasks.b": "from activerl.files import x\n",
               "activerl.tasks.a": "from activerl.tasks import b\nimport activerl.datasets\n",
               "activerl.cli": "import activerl.tasks.a\n"}
    assert layer_violations(sources, TOY_LAYERS) == []


def test_a_cycle_within_a_layer_fails_and_one_way_passes():
    one_way = {"activerl": "", "activerl.files": "", "activerl.datasets": "", "activerl.cli": "",
               "activerl.tasks": "import activerl.extra\n", "activerl.extra": ""}
    assert layer_violations(one_way, TOY_LAYERS) == []
    cycle = {**one_way, "activerl.extra": "def f():\n    import activerl.tasks\n"}
    problems = layer_violations(cycle, TOY_LAYERS)
    assert len(problems) == 1 and "cycle within a layer" in problems[0], problems
    assert "activerl.tasks -> activerl.extra" in problems[0]
    assert "activerl.extra -> activerl.tasks" in problems[0]


def test_a_module_without_a_layer_fails():
    sources = {"activerl": "", "activerl.files": "", "activerl.datasets": "", "activerl.tasks": "",
               "activerl.cli": "", "activerl.newfamily": ""}
    assert layer_violations(sources, TOY_LAYERS) == [
        f"activerl.newfamily is in no layer: add it (or its package) to LAYERS in {HERE}"]
