"""How much of what the policy differences say the candidate pairs keep, for each number of neighbours.

For each data set the full policy differences ``diff_mnf`` (II-C) of the
default variant are computed (for a sample of rows when the set is large)
and, for each ``n_neighbours``, the candidate pairs by descriptor
(:func:`imitlang.learning.candidates.candidate_pairs`, with every pair
size's shortcut off, so that the descriptor is measured on small sets too).
For each demonstration ``m`` of the rows:

- ``recall@K``: the fraction of its K nearest others by ``diff[m].min(f)``
  (K = 3, 7) that are among its candidate partners;
- ``same``: the fraction of its own ``n_neighbours`` nearest by descriptor,
  over the framings, that are of its true task;
- ``mates``: the fraction of the others of its true task that are among its
  candidate partners;
- ``ratio@7``: its 7th smallest ``diff[m].min(f)`` over its partners against
  the 7th over everyone (1: the candidates hold others as near), median and
  95th percentile.

The data sets: the sweep grid's random task sets
(:meth:`imitlang.evaluation.sweep.Run.scenario`, oracle hearing), 12-task
sets with ``--large`` demonstrations per task (noise 1), paper2010's tasks
with ``--paper-per-task`` demonstrations each, and the 26 letters of
``../shared/data/letters`` (``--letters-takes`` takes each, as ``imitlang
group`` reads them, when the folder is there). The figures are quoted in
``docs/benchmarks.md``. Run::

    python tools/candidate_recall.py --tasks 3,5,8,12 --demos-per-task 4,8 --noise 0.5,1,2 --seeds 0-4 \\
        --large 16,32 --paper-per-task 80,400 --letters-takes 4,10 --neighbours 5,8,10,15,20
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np
from letters import DATA as LETTERS
from letters import load_letter

from imitlang.evaluation.dataset import make_demonstrations
from imitlang.evaluation.options import parse_seeds
from imitlang.evaluation.oracle import OracleHearing
from imitlang.evaluation.sweep import Run
from imitlang.io.demonstration_files import RecordedDemonstrations, normalise
from imitlang.learning.candidates import descriptors, nearest_by_descriptor, pairs_of
from imitlang.learning.demonstration import Demonstration
from imitlang.learning.grouping import _differences
from imitlang.learning.multitask_learner import learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario

KS = (3, 7)


def paper2010(per_task: int):
    scenario = load_scenario("paper2010")
    return scenario.model_copy(update={"tasks": [t.model_copy(update={"demonstrations": per_task})
                                                 for t in scenario.tasks]})


def simulated(scenario, seed: int):
    """The demonstrations of one seed (oracle hearing), their true tasks and the default variant's framings."""
    demos, plan = make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))
    return demos, [t.name for t in plan], learner_config("default").grouping.framings


def letters(data, takes: int):
    """The first ``takes`` takes of all 26 letters, as ``imitlang group`` groups them (normalised, no object:
    the absolute framing alone)."""
    items = [(letter, take) for letter in sorted(p.stem for p in data.glob("*.mat"))
             for take in load_letter(data, letter)[:takes]]
    positions, _, _ = normalise(RecordedDemonstrations([take for _, take in items]))
    demos = [Demonstration(p, np.zeros(2), np.ones(1)) for p in positions]
    return demos, [letter for letter, _ in items], learner_config("default").grouping.framings[:1]


def measure(demos, names, framings, neighbours: list[int], max_rows: int, seed: int = 0) -> dict[int, dict]:
    """The sums of every measure over the rows of one data set, for each number of neighbours."""
    config = learner_config("default").grouping
    labels = np.unique(names, return_inverse=True)[1]
    n = len(demos)
    rows = np.arange(n) if n <= max_rows else np.sort(np.random.default_rng(seed).choice(n, max_rows, replace=False))
    nearest = _differences(demos, framings, config.velocity_weight, config.compare_points, rows,
                           np.arange(n)).min(axis=2)
    nearest[np.arange(len(rows)), rows] = np.inf
    order = np.argsort(nearest, axis=1, kind="stable")
    widest = min(max(neighbours), n - 1)
    near = [nearest_by_descriptor(descriptors(demos, f, config.velocity_weight), widest) for f in framings]
    out = {}
    for asked in neighbours:
        k = min(asked, n - 1)
        pairs = pairs_of([x[:, :k] for x in near])
        partners = [set() for _ in range(n)]
        for i, j in pairs:
            partners[i].add(j)
            partners[j].add(i)
        sums = {"rows": len(rows), "pairs": len(pairs), "demos": n, "ratio": []}
        for K in KS:
            sums[f"recall@{K}"] = 0.0
        sums["same"] = sums["mates"] = 0.0
        for r, m in enumerate(rows):
            mine = partners[m]
            for K in KS:
                sums[f"recall@{K}"] += np.mean([j in mine for j in order[r, :min(K, n - 1)]])
            own = set(np.concatenate([x[m, :k] for x in near]).tolist())
            sums["same"] += np.mean([labels[j] == labels[m] for j in own])
            mates = [j for j in np.flatnonzero(labels == labels[m]) if j != m]
            sums["mates"] += np.mean([j in mine for j in mates]) if mates else 1.0
            held = np.sort(nearest[r, sorted(mine)])
            K = min(7, n - 1)
            sums["ratio"].append(held[min(K, len(held)) - 1] / nearest[r, order[r, K - 1]])
        out[asked] = sums
    return out


def report(name: str, results: list[dict[int, dict]]) -> None:
    for k in sorted(results[0]):
        rows = sum(r[k]["rows"] for r in results)
        ratio = np.concatenate([r[k]["ratio"] for r in results])
        pairs = sum(r[k]["pairs"] for r in results) / sum(r[k]["demos"] for r in results)
        text = ", ".join(f"{m} {sum(r[k][m] for r in results) / rows:.4f}"
                         for m in (*(f"recall@{K}" for K in KS), "same", "mates"))
        print(f"{name}, n_neighbours {k}: {text}, ratio@7 median {np.median(ratio):.3f} "
              f"p95 {np.percentile(ratio, 95):.3f}, pairs per demonstration {pairs:.1f} ({rows} rows)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ints = lambda s: [int(x) for x in s.split(",") if x]  # noqa: E731
    parser.add_argument("--tasks", type=ints, default=[3, 5, 8, 12])
    parser.add_argument("--demos-per-task", type=ints, default=[4, 8])
    parser.add_argument("--noise", type=lambda s: [float(x) for x in s.split(",")], default=[0.5, 1.0, 2.0])
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-4"))
    parser.add_argument("--large", type=ints, default=[16, 32], help="demonstrations per task of 12-task sets")
    parser.add_argument("--paper-per-task", type=ints, default=[80, 400])
    parser.add_argument("--letters-takes", type=ints, default=[4, 10], help="takes of each of the 26 letters")
    parser.add_argument("--letters-data", type=Path, default=LETTERS)
    parser.add_argument("--neighbours", type=ints, default=[5, 8, 10, 15, 20])
    parser.add_argument("--rows", type=int, default=200, help="rows of the full differences at most (sampled)")
    args = parser.parse_args()
    started = time.perf_counter()
    grid = [measure(*simulated(Run(t, d, noise, "default", "oracle", seed).scenario(), seed), args.neighbours,
                    args.rows, seed)
            for t, d, noise, seed in itertools.product(args.tasks, args.demos_per_task, args.noise, args.seeds)]
    if grid:
        report(f"grid ({len(grid)} task sets)", grid)
    for d in args.large:
        report(f"12 tasks x {d}, noise 1 ({len(args.seeds)} seeds)",
               [measure(*simulated(Run(12, d, 1.0, "default", "oracle", seed).scenario(), seed), args.neighbours,
                        args.rows, seed) for seed in args.seeds])
    for per_task in args.paper_per_task:
        report(f"paper2010 x {per_task}", [measure(*simulated(paper2010(per_task), 0), args.neighbours, args.rows)])
    for takes in args.letters_takes if args.letters_data.is_dir() else []:
        report(f"letters, 26 x {takes} takes", [measure(*letters(args.letters_data, takes), args.neighbours,
                                                         args.rows)])
    print(f"{time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
