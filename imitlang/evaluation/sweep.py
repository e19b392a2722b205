"""Sweeps over random task sets: how the learner holds as tasks, demonstrations and noise change.

Each run of a sweep is ``imitlang evaluate`` on one random task set
(:func:`imitlang.world.random_scenario.random_scenario`) for one seed: the grid is
every (number of tasks, demonstrations per task, noise, variant, seed). The
task set of a run is drawn from (seed, number of tasks, demonstrations per
task), so that the noise levels and the variants are compared on the same
tasks, and the run's demonstrations and scenes from the seed, as in
``evaluate``. Runs go to local worker processes or to a Dask distributed
cluster; every finished run is one row of ``DIR/runs.csv``, so a sweep that
is stopped and started again skips what is there. :func:`plot` draws the
rates against each parameter, the variants side by side.
"""

from __future__ import annotations

import contextlib
import csv
import itertools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from imitlang.learning.multitask_learner import learner_config
from imitlang.world.random_scenario import random_scenario

from .experiment import run_seed
from .records import SeedRecord
from .setup import make_hearing

__all__ = ["Run", "grid", "run_one", "sweep", "read_rows", "rates", "plot", "COLUMNS"]

#: The columns of ``runs.csv``.
COLUMNS = ("tasks", "demos_per_task", "noise", "variant", "speech", "method", "scenes_per_task", "seed", "scenario",
           "tasks_found", "ari", "perfect", "framings_correct", "framings_total", "speech_relevance_correct",
           "speech_relevance_total", "selection_correct", "selection_total", "reproduction_success",
           "reproduction_total", "seconds")
_KEY = ("tasks", "demos_per_task", "noise", "variant", "speech", "method", "scenes_per_task", "seed")


@dataclass(frozen=True)
class Run:
    """One run of a sweep: the parameters that make its row."""

    tasks: int
    demos_per_task: int
    noise: float
    variant: str
    speech: str
    seed: int
    method: str = "grouping"
    scenes_per_task: int = 4

    @property
    def key(self) -> tuple:
        return (self.tasks, self.demos_per_task, float(self.noise), self.variant, self.speech, self.method,
                self.scenes_per_task, self.seed)

    def scenario(self):
        """The run's random task set (the same for every noise level, variant and method)."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.tasks, self.demos_per_task]))
        return random_scenario(self.tasks, rng, self.demos_per_task, self.noise,
                               name=f"random-{self.tasks}x{self.demos_per_task}-seed{self.seed}",
                               scenes_per_task=self.scenes_per_task)


def grid(tasks, demos_per_task, noise, seeds, variants=("default",), speech="oracle", methods=("grouping",),
         scenes_per_task: int = 4) -> list[Run]:
    """Every combination of the parameters, as runs."""
    return [Run(t, d, float(n), v, speech, s, m, scenes_per_task)
            for t, d, n, v, m, s in itertools.product(tasks, demos_per_task, noise, variants, methods, seeds)]


def run_one(run: Run) -> dict:
    """Run one grid point; returns its row (:data:`COLUMNS`)."""


    started = time.perf_counter()
    scenario = run.scenario()
    record = run_seed(scenario, run.seed, learner_config(run.variant), make_hearing(scenario, run.speech),
                      method=run.method)
    row = {**dict(zip(_KEY, run.key)), "scenario": scenario.name,
           "perfect": int(record.ari == 1.0 and record.tasks_found == len(scenario.tasks)),
           "seconds": round(time.perf_counter() - started, 2)}
    row.update({k: getattr(record, k) for k in COLUMNS if k in SeedRecord.model_fields and k not in _KEY})
    return row


def read_rows(path: Path) -> list[dict]:
    """The rows of a ``runs.csv`` (numbers as numbers); none when it does not exist."""
    if not Path(path).exists():
        return []
    rows = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            for k in COLUMNS:
                if k in ("variant", "speech", "method", "scenario"):
                    continue
                row[k] = float(row[k]) if k in ("noise", "ari", "seconds") else int(row[k])
            rows.append(row)
    return rows


def _row_key(row: dict) -> tuple:
    return tuple(float(row[k]) if k == "noise" else row[k] for k in _KEY)


def sweep(runs: list[Run], out: Path, jobs: int = 1, scheduler: str | None = None, progress=None) -> list[dict]:
    """Run what ``out/runs.csv`` does not hold yet; returns every row of the sweep's runs.

    Parameters
    ----------
    runs : list of Run
    out : Path
        Folder of ``runs.csv``.
    jobs : int
        Local worker processes (1: in this process).
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:port``); the runs go to its workers.
    progress : callable, optional
        ``progress(done, total, row)`` once before the first run (``row`` None: ``done`` runs are in ``runs.csv``)
        and after every finished run (:func:`progress_bar`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "runs.csv"
    have = {_row_key(r): r for r in read_rows(path)}
    wanted = {r.key for r in runs}
    todo = [r for r in runs if r.key not in have]
    done = len(runs) - len(todo)
    new_file = not path.exists()
    if progress is not None:
        progress(done, len(runs), None)
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new_file:
            writer.writeheader()
        for row in _results(todo, jobs, scheduler):
            writer.writerow(row)
            f.flush()
            have[_row_key(row)] = row
            done += 1
            if progress is not None:
                progress(done, len(runs), row)
    return [have[k] for k in (r.key for r in runs) if k in have and k in wanted]


def _results(todo: list[Run], jobs: int, scheduler: str | None):
    """The rows of ``todo`` as they finish."""
    if not todo:
        return
    if scheduler:
        from distributed import Client
        from distributed import as_completed as finished

        with Client(scheduler, timeout=30) as client:
            for future in finished(client.map(run_one, todo, pure=False)):
                yield future.result()
        return
    if jobs <= 1:
        yield from map(run_one, todo)
        return

    with ProcessPoolExecutor(jobs) as pool:
        for future in as_completed([pool.submit(run_one, r) for r in todo]):
            yield future.result()


def series(row: dict) -> str:
    """The line a row belongs to in the plots and tables: its variant, and its method if not the grouping."""
    method = row.get("method", "grouping")
    return row["variant"] if method == "grouping" else f"{row['variant']}, {method}"


def rates(rows: list[dict], by: str) -> dict:
    """Pooled rates per value of ``by`` and per series (:func:`series`).

    Returns
    -------
    table : dict
        ``{series: {value: {"runs", "perfect", "framing", "speech_relevance", "selection", "reproduction"}}}``
    """
    table: dict = {}
    for row in rows:
        table.setdefault(series(row), {}).setdefault(row[by], []).append(row)
    out = {}
    for variant, cells in table.items():
        out[variant] = {}
        for value, group in sorted(cells.items()):
            total = lambda k: sum(r[k] for r in group)  # noqa: E731
            out[variant][value] = {
                "runs": len(group),
                "perfect": total("perfect") / len(group),
                "framing": total("framings_correct") / max(total("framings_total"), 1),
                "speech_relevance": total("speech_relevance_correct") / max(total("speech_relevance_total"), 1),
                "selection": total("selection_correct") / max(total("selection_total"), 1),
                "reproduction": total("reproduction_success") / max(total("reproduction_total"), 1),
            }
    return out


def plot(rows: list[dict], out: Path, parameters=("tasks", "demos_per_task", "noise")) -> list[Path]:
    """One PNG per parameter: perfect grouping, selection and reproduction rates against it, a line per variant."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    metrics = (("perfect", "perfect grouping"), ("selection", "selection"), ("reproduction", "reproduction"))
    for parameter in parameters:
        table = rates(rows, parameter)
        fig, axes = plt.subplots(1, len(metrics), figsize=(4 * len(metrics), 3.2), sharey=True)
        for ax, (metric, title) in zip(axes, metrics):
            for variant, cells in sorted(table.items()):
                xs = sorted(cells)
                ax.plot(xs, [cells[x][metric] for x in xs], marker="o", label=variant)
            ax.set_title(title)
            ax.set_xlabel(parameter.replace("_", " "))
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
        axes[0].set_ylabel("rate")
        axes[-1].legend(fontsize=8)
        fig.tight_layout()
        path = Path(out) / f"vs_{parameter}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


@contextlib.contextmanager
def progress_bar(stream=None):
    """:func:`sweep`'s ``progress`` as tqdm's bar on stderr: the runs done, the time spent and left, the last run.

    The bar starts at the runs ``runs.csv`` already holds (the first call), so that the time left is that of the
    runs to do.
    """
    bar = None

    def progress(done: int, total: int, row: dict | None) -> None:
        nonlocal bar
        if bar is None:
            bar = tqdm(total=total, initial=done if row is None else done - 1, unit="run",
                       file=stream or sys.stderr, dynamic_ncols=True)
        if row is not None:
            bar.set_postfix_str(f"last: {row['tasks']} tasks x {row['demos_per_task']}, noise {row['noise']:g}, "
                                f"seed {row['seed']}: ARI {row['ari']:.2f}", refresh=False)
            bar.update(done - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()


def summary(rows: list[dict]) -> dict:
    """Pooled rates over every row, per variant, and the worst cell (tasks, demos, noise) of each rate."""
    out = {}
    for name, pooled in rates([{**r, "all": 0} for r in rows], "all").items():
        cells = rates([{**r, "cell": f"{r['tasks']}x{r['demos_per_task']}, noise {r['noise']:g}"}
                       for r in rows if series(r) == name], "cell")[name]
        out[name] = {"pooled": pooled[0], "worst_cell": {
            metric: min(((c, v[metric]) for c, v in cells.items()), key=lambda cv: cv[1])
            for metric in ("perfect", "framing", "speech_relevance", "selection", "reproduction")}}
    return out


def cell_table(rows: list[dict]) -> str:
    """A markdown table of the rates of every cell (series, tasks, demonstrations, noise)."""
    cells: dict = {}
    for row in rows:
        cells.setdefault((series(row), row["tasks"], row["demos_per_task"], row["noise"]), []).append(row)
    lines = ["| series | tasks x demos | noise | perfect | framing | speech relevance | selection | reproduction |",
             "|---|---|---|---|---|---|---|---|"]
    for (name, tasks, demos, noise), group in sorted(cells.items()):
        total = lambda k: sum(r[k] for r in group)  # noqa: E731
        lines.append(f"| {name} | {tasks} x {demos} | {noise:g} | {total('perfect')}/{len(group)} | "
                     f"{total('framings_correct') / max(total('framings_total'), 1):.0%} | "
                     f"{total('speech_relevance_correct') / max(total('speech_relevance_total'), 1):.0%} | "
                     f"{total('selection_correct') / max(total('selection_total'), 1):.1%} | "
                     f"{total('reproduction_success') / max(total('reproduction_total'), 1):.1%} |")
    return "\n".join(lines) + "\n"


def write_summary(rows: list[dict], out: Path) -> Path:
    """``summary.json`` (pooled rates and worst cells) and ``cells.md`` (every cell) in ``out``."""
    path = Path(out) / "summary.json"
    path.write_text(json.dumps(summary(rows), indent=2) + "\n")
    (Path(out) / "cells.md").write_text(cell_table(rows))
    return path
