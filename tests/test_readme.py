"""The README's Python example runs as printed (README.md, "Use it from Python")."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_python_example_runs_and_finds_the_five_tasks(capsys):
    section = README.read_text().split("## Use it from Python", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    exec(compile(code, str(README), "exec"), {})
    printed = capsys.readouterr().out
    assert printed.startswith("5 tasks:"), printed
    assert re.search(r"scene set for task a: reproduced found task \d+, \d+ ticks", printed), printed
