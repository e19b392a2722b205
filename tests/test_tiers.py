"""The rule that marks a test ``integration`` (``tests/tiers.py``), on small test modules written for it.

That the rule agrees with what the tests really do is checked as they run (``tiers.Watch``, in ``conftest.py``).
"""

import textwrap

import pytest
import tiers

CASES = [
    ("import subprocess as sp\ndef test_x():\n    sp.run(['true'])", {}, ["runs a program (subprocess.run)"]),
    ("def test_x():\n    from subprocess import Popen\n    Popen(['true'])", {}, ["runs a program (subprocess.Popen)"]),
    ("import os\ndef _go():\n    os.system('true')\ndef test_x():\n    _go()", {}, ["_go: runs a program (os.system)"]),
    ("import os\ndef test_x():\n    os.execv('/bin/true', ['true'])", {}, ["runs a program (os.execv)"]),
    ("from deployment import Deployment\ndef test_x(tmp_path):\n    with Deployment(tmp_path, None) as d:\n"
     "        d.start_all()", {}, None),
    ("import deployment\ndef test_x():\n    deployment.pids_matching('x')", {},
     ["pids_matching: runs a program (subprocess.run)"]),
    ("from deployment import short_scenario\ndef test_x(tmp_path):\n    short_scenario(tmp_path)", {}, []),
    ("import socket\ndef test_x():\n    s = socket.socket()\n    s.bind(('127.0.0.1', 0))\n    s.listen()", {},
     ["opens a server (s.listen)"]),
    ("import zenoh\ndef test_x():\n    zenoh.open(zenoh.Config())", {}, ["opens a server (zenoh.open)"]),
    ("from imitlang.cli import main\ndef test_x():\n    main(['run', '--seed', '1'])", {}, ["runs imitlang run"]),
    ("from imitlang.cli import main\ndef test_x(tmp_path):\n    main(['status', '--run', str(tmp_path)])", {},
     ["runs imitlang status"]),
    ("from imitlang.cli import main\ndef test_x():\n    main(['run', '--seed', '-1'])", {}, []),  # refused
    ("from imitlang.cli import main\ndef test_x():\n    main(['teach', '--help'])", {}, []),
    ("from imitlang.cli import main\ndef test_x(argv):\n    main(argv)", {"argv": ["router"]},
     ["runs imitlang router"]),
    ("from imitlang.cli import main\ndef test_x(argv):\n    main(argv)", {"argv": ["router", "--lifetime", "x"]},
     []),  # refused
    ("from imitlang.cli import main\ndef test_x():\n    main(['bench'])", {}, ["runs imitlang bench"]),
    ("from imitlang.cli import main\ndef test_x():\n    main(['bench', '--quick'])", {}, []),
    # the library's forks of its own process (a worker pool, the synthesizer) start no other program
    ("from imitlang.cli import main\ndef test_x():\n    main(['evaluate', '--seeds', '0-3'])", {}, []),
    ("from concurrent.futures import ProcessPoolExecutor\ndef test_x():\n    ProcessPoolExecutor(2).map(abs, [1])",
     {}, []),
    # an argument named like a helper of the module is not that helper
    ("import subprocess\ndef run():\n    subprocess.run(['true'])\ndef test_x(run):\n    assert run", {}, []),
]


@pytest.mark.parametrize("source, params, why", CASES, ids=[str(i) for i in range(len(CASES))])
def test_the_rule_reads_what_a_test_starts(tmp_path, source, params, why):
    path = tmp_path / "test_case.py"
    path.write_text(textwrap.dedent(source) + "\n")
    module = tiers._module(str(path))
    found = tiers._reasons(module.defs["test_x"], module, params, set())
    if why is None:  # the harness: whatever else it says, it starts programs
        assert any("runs a program" in r for r in found), found
    else:
        assert list(dict.fromkeys(found)) == why
