"""The house rules, checked on the source: no import loops in the core, no plugin importing another
plugin, no core module naming a plugin's module."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CORE = ROOT / "retargetkit"
PLUGINS = ROOT / "plugins"


def _module_name(path: Path, base: Path) -> str:
    parts = list(path.relative_to(base).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, module: str) -> set[str]:
    """Every module ``path`` imports, at any depth in the file (function-local imports count too; those
    under ``if TYPE_CHECKING:`` do not run)."""
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    tree = ast.parse(path.read_text(), str(path))
    typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                   and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
                   for stmt in block.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.add(target)
            out.update(f"{target}.{a.name}" for a in node.names)  # `from pkg import submodule`
    return out


def _core_graph() -> dict[str, set[str]]:
    files = {_module_name(p, ROOT): p for p in CORE.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = {d for d in _imports(path, name) if d in files and d != name}
        graph[name] = {d for d in deps if not name.startswith(d + ".")}  # a package's own __init__ is not a loop
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_core_has_no_import_loops():
    graph = _core_graph()
    assert len(graph) > 40  # the walk saw the core
    assert _cycles(graph) == []


def test_the_loop_checker_finds_a_loop():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def _plugin_packages() -> list[str]:
    return sorted(p.name for p in PLUGINS.iterdir() if (p / "__init__.py").exists())


def test_no_plugin_imports_another_plugin():
    names = _plugin_packages()
    assert len(names) >= 10
    offences = []
    for name in names:
        for path in (PLUGINS / name).rglob("*.py"):
            mod = _module_name(path, PLUGINS)
            for dep in _imports(path, mod):
                top = dep.split(".")[0]
                if top in names and top != name:
                    offences.append(f"{path.relative_to(ROOT)} imports {dep}")
    assert offences == []


def test_core_never_imports_a_plugin():
    names = set(_plugin_packages())
    offences = [f"{p.relative_to(ROOT)} imports {d}" for p in CORE.rglob("*.py")
                for d in _imports(p, _module_name(p, ROOT)) if d.split(".")[0] in names]
    assert offences == []


def test_old_import_paths_give_the_moved_modules():
    import importlib
    import warnings

    from retargetkit._moved import MOVED

    for old, new in MOVED.items():
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            module = importlib.import_module(old)
        assert module is importlib.import_module(new), old
        assert module.__spec__.name == new  # the module keeps its own identity
    from retargetkit.ik.config import IKConfig  # a submodule through an aliased package
    from retargetkit.retargeting.ik.config import IKConfig as Same
    from retargetkit.evaluation import run_evaluation  # names of the former module, from the package
    from retargetkit.evaluation.runner import run_evaluation as same_eval
    from retargetkit.pipeline import run_offline  # noqa: F401

    assert IKConfig is Same and run_evaluation is same_eval


def test_moved_table_covers_no_module_that_exists_at_its_old_path():
    from retargetkit._moved import MOVED

    for old in MOVED:
        rel = Path(*old.split("."))
        assert not (ROOT / rel).with_suffix(".py").exists() and not (ROOT / rel / "__init__.py").exists(), old


def test_core_names_no_plugin_in_its_code():
    """The core reaches plugins through the registry only: no string in its code is a built-in
    plugin's name (``"files"``, ``"mujoco"``, ``("mink", "placo")``...)."""
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    names = set(project["project"]["entry-points"]["retargetkit"])
    assert {"files", "mujoco", "mink", "placo"} <= names
    offences = []
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        # a key the core writes into its own output (``summary["recording"] = ...``) is not a lookup
        written = {id(n.slice) for n in ast.walk(tree) if isinstance(n, ast.Subscript) and isinstance(n.ctx, ast.Store)}
        for node in ast.walk(tree):
            if id(node) in written:
                continue
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in names:
                offences.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r}")
    assert offences == []


def test_an_old_module_path_still_runs_as_a_script():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "retargetkit.splits", "--help"], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0 and "--hold-out" in r.stdout, r.stderr
