"""The package's layers, read off its imports (``docs/development.md``, "Layers").

Every ``import`` of ``imitlang/`` and ``services/`` (installed as
``imitlang.services``), at the top of a module or inside a function, is an
arrow from one module to another. The arrows may only point down the
layers, never between two sub-packages of one layer, and never round in a
circle; Zenoh, Rerun and aiohttp are imported only by the input-output and
service layers; an import inside a function is a heavy or optional
dependency, or one command of the command line importing what it runs.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Lowest first; a module may import only from its own sub-package or from a lower layer.
LAYERS = (("numerics",), ("learning",), ("speech", "world"), ("io",), ("evaluation",), ("services",), ("cli",),
          ("__init__", "__main__"))
#: Imported only by these sub-packages.
BUS_AND_RECORDINGS = {"zenoh": {"services"}, "rerun": {"io", "services"}, "aiohttp": {"services"}}
#: Third-party imports that may sit inside a function: slow to import (seconds) and needed by few
#: commands, or optional (the peers of ``imitlang bench``, Dask).
HEAVY_OR_OPTIONAL = {"librosa", "sklearn", "matplotlib", "numba", "scipy.signal", "distributed", "gmr", "dtaidistance"}


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted((ROOT / "imitlang").rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[1] == "services":  # a link to services/ in a checkout that runs from its folder
            continue
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    for path in sorted((ROOT / "services").glob("*.py")):
        found["imitlang.services" + ("" if path.stem == "__init__" else f".{path.stem}")] = path
    return found


MODULES = _modules()


def _imports(module: str, path: Path) -> list[tuple[str, bool, int]]:
    """(imported module, inside a function, line) of every import of ``module``."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    inner = {id(n) for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
             for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, id(node) in inner, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(parent + ([node.module] if node.module else []))
            for a in node.names:  # ``from package import module`` imports the module
                target = f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                out.append((target, id(node) in inner, node.lineno))
    return out


GRAPH = {m: _imports(m, p) for m, p in MODULES.items()}


def _room(module: str) -> str:
    """The sub-package (or top-level module) a module of imitlang belongs to."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _rank(room: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if room in layer)


def test_every_module_is_in_a_layer():
    assert {_room(m) for m in MODULES} <= {room for layer in LAYERS for room in layer}


def test_imports_point_down_the_layers():
    wrong = []
    for module, imports in GRAPH.items():
        for target, _, line in imports:
            if target in MODULES and _room(target) != _room(module):
                a, b = _rank(_room(module)), _rank(_room(target))
                if b >= a:
                    wrong.append(f"{MODULES[module].relative_to(ROOT)}:{line} imports {target} "
                                 f"({'the same layer' if a == b else 'a higher layer'})")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycle():
    edges = defaultdict(set)
    for module, imports in GRAPH.items():
        edges[module] |= {t for t, _, _ in imports if t in MODULES and t != module}
    # Tarjan's strongly connected components
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(MODULES):
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_no_two_modules_share_a_name():
    names = defaultdict(list)
    for module in MODULES:
        leaf = module.rpartition(".")[2]
        if MODULES[module].name != "__init__.py" and leaf != "__main__":
            names[leaf].append(module)
    assert not {n: ms for n, ms in names.items() if len(ms) > 1}


def test_zenoh_rerun_and_aiohttp_only_in_io_and_services():
    wrong = []
    for module, imports in GRAPH.items():
        for target, inside, line in imports:
            allowed = BUS_AND_RECORDINGS.get(target.split(".")[0])
            if allowed is not None and _room(module) not in allowed:
                wrong.append(f"{MODULES[module].relative_to(ROOT)}:{line} imports {target}")
    assert not wrong, "\n".join(wrong)


def test_imports_sit_at_the_top_of_their_module():
    wrong = []
    for module, imports in GRAPH.items():
        for target, inside, line in imports:
            heavy = any(target == h or target.startswith(h + ".") for h in HEAVY_OR_OPTIONAL)
            if inside and not heavy and module != "imitlang.cli":
                wrong.append(f"{MODULES[module].relative_to(ROOT)}:{line} imports {target} inside a function")
    assert not wrong, "\n".join(wrong)


def _loaded_after(code: str, watched=("zenoh", "rerun", "aiohttp")) -> list[str]:
    probe = (f"import sys\n{code}\n"
             f"print(' '.join(m for m in {tuple(watched)!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.split()


def test_import_imitlang_and_the_experiment_load_no_bus_nor_recordings():
    assert _loaded_after("import imitlang") == []
    assert _loaded_after("import imitlang.cli; imitlang.cli.build_parser()") == []
    assert _loaded_after("import imitlang.evaluation.experiment, imitlang.evaluation.sweep") == []


def test_numba_is_imported_by_the_first_compiled_call_only():
    """The router and the launcher import modules with compiled functions and never call one: numba (a quarter
    of a second) is not imported for them; a compiled function that calls another compiles."""
    assert _loaded_after("import imitlang.services.router, imitlang.world.shapes", ("numba",)) == []
    code = ("import numpy as np\nfrom imitlang.learning.gmm import fit_gmm\n"
            "fit_gmm(np.random.default_rng(0).normal(size=(40, 3)), 2, np.random.default_rng(1))")
    assert _loaded_after(code, ("numba",)) == ["numba"]


def test_a_public_name_of_imitlang_is_found_where_it_is_said_to_be():
    import imitlang

    for name in imitlang.__all__:
        assert getattr(imitlang, name) is getattr(sys.modules[imitlang._EXPORTS[name]], name)
