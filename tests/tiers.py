"""The test tiers, by rule: ``integration`` is every test that starts a program or a server, and no other.

A test *starts a program or a server* when its own code, the fixtures it
uses, or the helpers of ``tests/`` it calls (``deployment.Deployment``,
``teach_session.TeachSession``, ``browser.Chromium``, ...):

- run a program: ``subprocess`` (``run``, ``Popen``, ...), ``os.system``,
  ``os.exec*``, ``os.spawn*``, ``os.posix_spawn``, asyncio's subprocesses;
- open a server or a Zenoh session: ``zenoh.open``, a socket's
  ``listen()``, aiohttp's and the standard library's servers;
- or run a command of :func:`imitlang.cli.main` that does (``run``,
  ``teach``, ``router``, the three roles, ``teacher``, ``status``, and
  ``bench`` without ``--quick``), with arguments the parser accepts.

:func:`starts` reads this from the source (``ast``) at collection;
the library is not followed, except through its command line. The
library's forks of its own process (the synthesizer's isolated child, the
report's second plotter, the worker pools of ``evaluate`` and ``sweep``)
run no other program and open nothing, and do not count.

:class:`Watch` checks the rule as the tests run: it sees every program the
project's code starts (``subprocess.Popen`` and ``os.system`` called from
``tests/``, ``imitlang/`` or ``services/``, not a lookup a library makes on
its own such as matplotlib's ``fc-list``), every socket that listens and
every Zenoh session, during a test or during the setup of a fixture it
uses; a test that passed fails at teardown when what it did disagrees with
its mark.
"""

from __future__ import annotations

import ast
import contextlib
import functools
import importlib.util
import inspect
import io
import os
import socket
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"

#: Calls that run a program, by their dotted name (``os.exec*`` and ``os.spawn*`` by prefix).
PROGRAMS = frozenset({
    "subprocess.run", "subprocess.Popen", "subprocess.call", "subprocess.check_call", "subprocess.check_output",
    "subprocess.getoutput", "subprocess.getstatusoutput", "os.system", "os.popen", "os.posix_spawn",
    "os.posix_spawnp", "asyncio.create_subprocess_exec", "asyncio.create_subprocess_shell"})
PROGRAM_PREFIXES = ("os.exec", "os.spawn")
#: Calls that open a server or a Zenoh session (and any ``.listen()``).
SERVERS = frozenset({
    "zenoh.open", "aiohttp.web.run_app", "aiohttp.web.TCPSite", "aiohttp.web.UnixSite", "http.server.HTTPServer",
    "http.server.ThreadingHTTPServer", "socketserver.TCPServer", "socketserver.ThreadingTCPServer"})
#: The commands of ``imitlang`` that start programs or servers.
COMMANDS = frozenset({"run", "teach", "router", "learner", "robot", "demonstrator", "teacher", "status"})
CLI_MAIN = "imitlang.cli.main"


# -- the rule, read from the source ---------------------------------------------------------------------------------
class _Module:
    """A module's top-level definitions and imports, by name."""

    def __init__(self, path: Path) -> None:
        self.path = path
        tree = ast.parse(path.read_text(), str(path))
        self.defs: dict[str, ast.AST] = {}
        self.imports = _imports(tree.body)
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                self.defs[node.name] = node
            elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
                for target in node.targets if isinstance(node, ast.Assign) else [node.target]:
                    if isinstance(target, ast.Name):
                        self.defs[target.id] = node.value


def _imports(body) -> dict[str, str]:
    """``{local name: dotted name}`` of the imports in ``body`` (``import a.b`` binds ``a``)."""
    out = {}
    for node in body:
        if isinstance(node, ast.Import):
            for alias in node.names:
                out[alias.asname or alias.name.split(".")[0]] = alias.name if alias.asname else alias.name.split(".")[0]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            for alias in node.names:
                out[alias.asname or alias.name] = f"{node.module}.{alias.name}"
    return out


@functools.cache
def _module(path: str) -> _Module:
    return _Module(Path(path))


def _helper_module(dotted: str) -> tuple[_Module, str] | None:
    """The module of ``tests/`` and the name in it that ``dotted`` (``deployment.Deployment``) refers to."""
    module, _, name = dotted.rpartition(".")
    path = TESTS / f"{module}.py"
    return (_module(str(path)), name) if module and "." not in module and path.is_file() else None


def _dotted(node: ast.AST, scope: dict[str, str]) -> str | None:
    """The dotted name of a call's target (``sp.run`` after ``import subprocess as sp``: ``subprocess.run``)."""
    if isinstance(node, ast.Name):
        return scope.get(node.id, node.id)
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value, scope)
        return None if base is None else f"{base}.{node.attr}"
    return None


@functools.cache
def _parser():
    from imitlang.cli import build_parser

    return build_parser()


@functools.cache
def command_starts(argv: tuple[str | None, ...]) -> bool:
    """Whether ``imitlang ARGV`` starts a program or a server (``None``: an argument known only when it runs)."""
    if not argv or argv[0] is None:
        return False
    if None not in argv:
        try:
            with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
                _parser().parse_args(list(argv))
        except SystemExit:  # refused by the parser, or --help: nothing runs
            return False
    return argv[0] in COMMANDS or (argv[0] == "bench" and "--quick" not in argv)


def _argv(node: ast.AST, params: dict) -> tuple[str | None, ...] | None:
    """A command line as the source gives it: a parametrized argument's value, or a list of which the strings are
    known and the rest is ``None`` (a starred part counts as absent: the command's defaults)."""
    if isinstance(node, ast.Name) and node.id in params:
        return tuple(str(a) for a in params[node.id])
    if isinstance(node, (ast.List, ast.Tuple)):
        return tuple(e.value if isinstance(e, ast.Constant) and isinstance(e.value, str) else None
                     for e in node.elts if not isinstance(e, ast.Starred))
    return None


@functools.cache
def _uses(node: ast.AST, module: _Module) -> tuple[tuple[str, ...], tuple[ast.AST, ...], tuple]:
    """What ``node`` (a function, a class, an expression of ``module``) does itself: the programs and servers it
    starts, the command lines it gives :func:`imitlang.cli.main`, and the definitions of the module and of the
    helpers of ``tests/`` it uses."""
    walked = list(ast.walk(node))
    scope = {**module.imports, **_imports([n for n in walked if isinstance(n, (ast.Import, ast.ImportFrom))])}
    arguments = {a.arg for n in walked if isinstance(n, ast.arguments)
                 for a in [*n.posonlyargs, *n.args, *n.kwonlyargs, n.vararg, n.kwarg] if a is not None}
    starts, command_lines, used = [], [], []
    for sub in walked:
        if isinstance(sub, ast.Call):
            name = _dotted(sub.func, scope)
            if name in PROGRAMS or (name or "").startswith(PROGRAM_PREFIXES):
                starts.append(f"runs a program ({name})")
            elif name in SERVERS or (isinstance(sub.func, ast.Attribute) and sub.func.attr == "listen"):
                starts.append(f"opens a server ({name or sub.func.attr})")
            elif name == CLI_MAIN and sub.args:
                command_lines.append(sub.args[0])
        found = None
        if isinstance(sub, ast.Name) and isinstance(sub.ctx, ast.Load) and sub.id not in arguments:
            target = scope.get(sub.id)  # a definition of this module, or one imported from a helper
            found = (module, sub.id) if target is None and sub.id in module.defs else (
                _helper_module(target) if target else None)
        elif isinstance(sub, ast.Attribute) and isinstance(sub.value, ast.Name) and sub.value.id in scope:
            found = _helper_module(f"{scope[sub.value.id]}.{sub.attr}")  # helper.name after ``import helper``
        if found is not None and found[1] in found[0].defs and found not in used:
            used.append(found)
    return tuple(starts), tuple(command_lines), tuple(used)


def _reasons(node: ast.AST, module: _Module, params: dict, seen: set) -> list[str]:
    """What ``node`` starts, following what it uses (``params``: the values of a parametrized test's arguments)."""
    starts, command_lines, used = _uses(node, module)
    out = list(starts)
    for command_line in command_lines:
        argv = _argv(command_line, params)
        if argv is not None and command_starts(argv):
            out.append(f"runs imitlang {argv[0]}")
    for helper, name in used:
        if (helper.path, name) not in seen:
            seen.add((helper.path, name))
            out += [f"{name}: {r}" for r in _reasons(helper.defs[name], helper, {}, seen)]
    return out


def starts(item) -> list[str]:
    """Why the test ``item`` starts a program or a server (nothing: it does not), from its source and its fixtures'."""
    if getattr(item, "function", None) is None:
        return []
    roots = [("", item.function, getattr(getattr(item, "callspec", None), "params", {}))]
    for name in item.fixturenames:
        defs = item._fixtureinfo.name2fixturedefs.get(name)
        if defs and callable(getattr(defs[-1], "func", None)):
            roots.append((f"fixture {name}: ", defs[-1].func, {}))
    out = []
    for label, func, params in roots:
        func = inspect.unwrap(func)
        path = func.__code__.co_filename
        if not path.startswith(str(TESTS) + os.sep):
            continue  # pytest's own fixtures (tmp_path, capsys, ...) start nothing
        module = _module(path)
        node = module.defs.get(func.__name__)
        if "." in func.__qualname__:  # a method of a test class
            owner = module.defs.get(func.__qualname__.split(".")[0])
            node = next((n for n in getattr(owner, "body", []) if getattr(n, "name", None) == func.__name__), None)
        if node is not None:
            out += [label + r for r in dict.fromkeys(_reasons(node, module, params, set()))]
    return out


# -- the check, as the tests run ------------------------------------------------------------------------------------
_STDLIB = sysconfig.get_paths()["stdlib"]
#: The modules through which a program is started: the caller beyond them is who starts it.
_THROUGH = tuple(os.path.join(_STDLIB, name) for name in ("subprocess.py", "os.py", "asyncio" + os.sep))
_PROJECT = tuple(str(ROOT / d) + os.sep for d in ("tests", "imitlang", "services"))


def _project_caller() -> bool:
    """Whether the project's own code starts the program (not a lookup that a library, the standard one included,
    makes on its own: ``platform``'s ``uname -p``, ``ctypes.util``'s ``ldconfig``, matplotlib's ``fc-list``)."""
    frame = sys._getframe(2)
    while frame is not None and frame.f_code.co_filename.startswith(_THROUGH):
        frame = frame.f_back
    path = "" if frame is None else frame.f_code.co_filename
    return path.startswith(_PROJECT) and os.sep + "site-packages" + os.sep not in path


class Watch:
    """What the project starts while a test or a fixture is set up, run or torn down (one per process)."""

    def __init__(self) -> None:
        self.current: list[list[str]] = []  # the records being written: the test's and a fixture's being set up
        popen_init, system, listen = subprocess.Popen.__init__, os.system, socket.socket.listen

        @functools.wraps(popen_init)
        def watched_popen(popen, args, *rest, **kwargs):
            if _project_caller():
                self.saw(f"ran {Path(str(args if isinstance(args, (str, bytes)) else args[0])).name}")
            popen_init(popen, args, *rest, **kwargs)

        @functools.wraps(system)
        def watched_system(command):
            if _project_caller():
                self.saw(f"ran {command.split()[0] if command.strip() else command}")
            return system(command)

        @functools.wraps(listen)
        def watched_listen(sock, *args):
            self.saw(f"listened on {sock.getsockname()}")
            return listen(sock, *args)

        subprocess.Popen.__init__, os.system, socket.socket.listen = watched_popen, watched_system, watched_listen
        if "zenoh" in sys.modules:
            self._watch_zenoh(sys.modules["zenoh"])
        else:
            sys.meta_path.insert(0, self)

    def saw(self, what: str) -> None:
        for record in self.current:
            if what not in record:
                record.append(what)

    def _watch_zenoh(self, zenoh) -> None:
        open_ = zenoh.open

        @functools.wraps(open_)
        def watched_open(*args, **kwargs):
            self.saw("opened a Zenoh session")
            return open_(*args, **kwargs)

        zenoh.open = watched_open

    def find_spec(self, name, path=None, target=None):
        """Wraps ``zenoh.open`` when ``zenoh`` is imported (a meta path finder that finds nothing itself)."""
        if name != "zenoh":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
            exec_module = spec.loader.exec_module

            def exec_and_watch(module):
                exec_module(module)
                self._watch_zenoh(module)

            spec.loader.exec_module = exec_and_watch
        return spec

    @contextlib.contextmanager
    def recording(self, record: list[str]):
        self.current.append(record)
        try:
            yield
        finally:
            del self.current[next(i for i, r in enumerate(self.current) if r is record)]
