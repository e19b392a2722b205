"""Compare the default and the paper variant on one seed, from their recordings alone.

Runs ``imitlang run`` once per variant (the same seed, so the same
demonstrations and initial memberships), reads both recordings back with
:func:`imitlang.io.recording.load`, prints what each found, and plots the
certainty of the memberships over the grouping steps (the paper's figure 2)
for both::

    python docs/examples/compare_variants.py --seed 0 --out runs/compare

writes ``runs/compare/default.rrd``, ``runs/compare/paper.rrd`` and
``runs/compare/certainty.png`` (the figure of ``docs/analysis.md``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from imitlang.evaluation.report import format_summary, summary  # noqa: E402
from imitlang.io.recording import load  # noqa: E402

VARIANTS = ("default", "paper")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scenario", default="paper2010")
    parser.add_argument("--speech", default="oracle", help="oracle (fast) or audio")
    parser.add_argument("--out", default="runs/compare")
    args = parser.parse_args()
    out = Path(args.out)
    runs = {}
    for variant in VARIANTS:
        subprocess.run([sys.executable, "-m", "imitlang", "run", "--scenario", args.scenario, "--seed", str(args.seed),
                        "--variant", variant, "--speech", args.speech, "--out", str(out), "--run-id", variant,
                        "--quiet"], check=True, stdout=subprocess.DEVNULL)
        runs[variant] = load(out / f"{variant}.rrd")
        print(format_summary(variant, summary(runs[variant])))
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=110)
    for variant, run in runs.items():
        ax.plot(run.certainty(), label=f"{variant} ({len(run.framings)} tasks found)")
    ax.set_xlabel("grouping step")
    ax.set_ylabel("memberships above 0.95 or below 0.005")
    ax.set_ylim(0, 1.02)
    ax.set_title(f"{args.scenario}, seed {args.seed}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "certainty.png")
    print(f"wrote {out / 'certainty.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
