"""Profile every process of ``imitlang run`` with cProfile, and print where each spends its time.

Each process the launcher starts (the launcher itself, the router, the
learner, the robot, the demonstrator) runs under ``cProfile`` through a
``sitecustomize`` module put first on ``PYTHONPATH``; each writes
``OUT/<role>-<pid>.prof`` when it exits. The table printed is each role's
functions by their own time (``--sort tottime``, the default) or by the
time under them (``--sort cumulative``).

Run::

    python tools/profile_run.py --out profile -- --scenario paper2010 --seed 0

(the options after ``--`` are ``imitlang run``'s; ``--out`` and
``--run-id`` of the run are set here).
"""

from __future__ import annotations

import argparse
import os
import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

SITECUSTOMIZE = '''
import atexit, cProfile, os, sys
_roles = ("learner", "robot", "demonstrator", "router", "run", "teacher")
_role = next((a for a in sys.argv[1:] if a in _roles), None)
if _role is not None:
    _profile = cProfile.Profile()
    _profile.enable()

    def _write():
        _profile.disable()
        _profile.dump_stats(os.path.join(os.environ["IMITLANG_PROFILE_DIR"], f"{_role}-{os.getpid()}.prof"))

    _exit = os._exit

    def _write_and_exit(code):  # a role ends by os._exit (imitlang/__main__.py): no atexit
        _write()
        _exit(code)

    atexit.register(_write)
    os._exit = _write_and_exit
'''


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True, help="folder of the profiles (<role>-<pid>.prof)")
    parser.add_argument("--sort", choices=("tottime", "cumulative"), default="tottime")
    parser.add_argument("--top", type=int, default=15, help="functions shown per role")
    parser.add_argument("run", nargs=argparse.REMAINDER, help="-- then the options of imitlang run")
    args = parser.parse_args(argv)
    run_options = [a for a in args.run if a != "--"]
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as hook, tempfile.TemporaryDirectory() as recordings:
        Path(hook, "sitecustomize.py").write_text(SITECUSTOMIZE)
        env = {**os.environ, "RERUN_ANALYTICS": "off", "IMITLANG_PROFILE_DIR": str(args.out.resolve()),
               "PYTHONPATH": os.pathsep.join([hook, *filter(None, [os.environ.get("PYTHONPATH")])])}
        done = subprocess.run([sys.executable, "-m", "imitlang", "run", *run_options, "--out", recordings,
                               "--run-id", "profiled", "--quiet"], env=env)
    if done.returncode != 0:
        print(f"imitlang run failed ({done.returncode})", file=sys.stderr)
        return done.returncode
    for path in sorted(args.out.glob("*.prof")):
        print(f"\n=== {path.stem}")
        pstats.Stats(str(path)).sort_stats(args.sort).print_stats(args.top)
    return 0


if __name__ == "__main__":
    sys.exit(main())
