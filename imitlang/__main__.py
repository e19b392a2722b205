"""``python -m imitlang``: the command line.

A role the launcher starts (``router``, ``learner``, ``robot``,
``demonstrator``, ``teacher``) has closed its session and its recording, and
written what it writes, when its ``serve`` returns: it then ends at once,
without the interpreter's teardown (freeing every object and extension),
which the launcher would wait for at the end of every run
(``docs/benchmarks.md``).
"""

import os
import sys

from imitlang.cli import main

ROLES = ("router", "learner", "robot", "demonstrator", "teacher")

code = main()
if len(sys.argv) > 1 and sys.argv[1] in ROLES:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
raise SystemExit(code)
