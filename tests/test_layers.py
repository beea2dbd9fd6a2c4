"""The floors of the house: each package is one layer and imports only downward.

Every import counts, also those inside functions (a lazy import is still a dependency). The
floors, bottom to top, are FLOORS; the README's "Layout" section draws them. `mpc` is a package
of its own below all of rcvsim and imports nothing of it.
"""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]

# Bottom to top. A module may import its own floor and any floor below it.
FLOORS = (
    ("mpc", ("mpc",)),
    ("util", ("rcvsim.util",)),
    ("paths", ("rcvsim.paths",)),
    ("road", ("rcvsim.road",)),
    ("opendrive", ("rcvsim.opendrive",)),
    ("estimation", ("rcvsim.estimation",)),
    ("inputs", ("rcvsim.inputs",)),
    ("plants", ("rcvsim.plants",)),
    ("loop", ("rcvsim.loop",)),
    ("review", ("rcvsim.review",)),
    ("pipeline", ("rcvsim.pipeline",)),
    ("studies", ("rcvsim.studies",)),
    ("face", ("rcvsim", "rcvsim.__main__", "rcvsim.cli", "rcvsim.api", "rcvsim.gym")),
)
FACE_MODULES = {"__init__.py", "__main__.py", "cli.py", "api.py", "gym.py"}


def module_files(root: pathlib.Path) -> dict[str, pathlib.Path]:
    """Dotted module name -> file, for every module of rcvsim and mpc under root."""
    modules = {}
    for package in ("rcvsim", "mpc"):
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _resolve(name: str, modules: dict) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def imported_modules(module: str, path: pathlib.Path, modules: dict) -> set[str]:
    """The project modules `module` imports anywhere in its source (not only at the top)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [_resolve(alias.name, modules) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            # `from a.b import c` imports the module a.b.c when c is one, else a.b.
            targets = [_resolve(f"{base}.{alias.name}", modules) for alias in node.names]
        else:
            continue
        found.update(t for t in targets if t and t != module)
    return found


def import_graph(root: pathlib.Path = ROOT) -> dict[str, set[str]]:
    modules = module_files(root)
    return {name: imported_modules(name, path, modules) for name, path in modules.items()}


def floor_of(module: str) -> int:
    """Index in FLOORS of the floor a module lives on (the longest matching prefix)."""
    best, best_length = None, -1
    for index, (_, prefixes) in enumerate(FLOORS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > best_length:
                best, best_length = index, len(prefix)
    if best is None:
        raise AssertionError(f"{module} is on no floor; add its package to FLOORS")
    return best


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """'a (floor) imports b (floor)' for every import that goes up."""
    found = []
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if floor_of(target) > floor_of(module):
                found.append(f"{module} ({FLOORS[floor_of(module)][0]}) imports {target} "
                             f"({FLOORS[floor_of(target)][0]})")
    return found


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), sorted."""
    index, low, stack, on_stack, result, counter = {}, {}, [], set(), [], [0]

    def visit(node):
        index[node] = low[node] = counter[0]
        counter[0] += 1
        stack.append(node)
        on_stack.add(node)
        for target in graph.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                result.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return sorted(result)


def test_the_checks_see_an_upward_import_and_a_cycle():
    graph = {"rcvsim.util.files": {"rcvsim.loop.runner"}, "rcvsim.loop.runner": {"rcvsim.util.files"}}
    assert upward_imports(graph) == ["rcvsim.util.files (util) imports rcvsim.loop.runner (loop)"]
    assert cycles(graph) == [["rcvsim.loop.runner", "rcvsim.util.files"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_import_reader_sees_lazy_and_relative_imports(tmp_path):
    package = tmp_path / "rcvsim" / "loop"
    package.mkdir(parents=True)
    (tmp_path / "rcvsim" / "__init__.py").write_text("")
    (tmp_path / "rcvsim" / "cli.py").write_text("")
    (package / "__init__.py").write_text("")
    (package / "trace.py").write_text("")
    (package / "runner.py").write_text("from . import trace\n\ndef f():\n    from rcvsim.cli import main\n")
    (tmp_path / "mpc").mkdir()
    graph = import_graph(tmp_path)
    assert graph["rcvsim.loop.runner"] == {"rcvsim.loop.trace", "rcvsim.cli"}
    assert upward_imports(graph) == ["rcvsim.loop.runner (loop) imports rcvsim.cli (face)"]


def test_no_import_goes_up_a_floor():
    assert upward_imports(import_graph()) == []


def test_mpc_imports_nothing_of_rcvsim():
    graph = import_graph()
    assert {m: sorted(t for t in targets if t.startswith("rcvsim"))
            for m, targets in graph.items()
            if m.startswith("mpc") and any(t.startswith("rcvsim") for t in targets)} == {}


def test_the_import_graph_has_no_cycle():
    graph = import_graph()
    # A package's __init__ re-exporting its own modules is the package, not a cycle through it.
    without_init_exports = {m: {t for t in targets if not m.startswith(t + ".")} for m, targets in graph.items()}
    assert cycles(without_init_exports) == []


def test_the_top_level_holds_only_the_face_and_the_packages():
    top = ROOT / "rcvsim"
    loose = sorted(p.name for p in top.glob("*.py") if p.name not in FACE_MODULES)
    assert loose == []
    packages = sorted(p.name for p in top.iterdir() if (p / "__init__.py").is_file())
    named = sorted(prefix.split(".")[1] for _, prefixes in FLOORS for prefix in prefixes
                   if prefix.count(".") == 1 and (top / prefix.split(".")[1]).is_dir())
    assert packages == named


def test_every_module_is_on_a_floor():
    for module in module_files(ROOT):
        floor_of(module)
