"""Figures and a summary from recordings (``imitlang inspect``, ``imitlang report``).

Everything here reads what :func:`imitlang.io.recording.load` returns, so a
shared ``.rrd`` is enough. The figures follow the paper's: the membership
matrix at chosen steps and the certainty over the steps (its figure 2), the
tasks found, each in its framing, the demonstrations coloured by task
(figure 3), and the reproductions over the shapes the scenes were set for,
with the local data ILO-GMR retrieved at a few ticks of one episode
(figure 4). Given several runs, each figure puts them side by side.

References
----------
.. [1] Cederborg, T., Oudeyer, P.-Y. (2010). Imitation learning of motor
   primitives and language bootstrapping in robots. IEEE/RSJ IROS, fig. 2-4.
"""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from imitlang.io.recording import RecordedRun

__all__ = ["summary", "format_summary", "write_report", "MEMBERSHIP_STEPS"]

#: Grouping steps whose membership matrix is drawn (the last step is always added).
MEMBERSHIP_STEPS = (0, 5, 20)
DPI = 80


def summary(run: RecordedRun) -> dict:
    """The grouping and the episodes of a run, as plain values."""
    n_steps = len(run.memberships) - 1
    episodes = [{"episode": e.episode, "task": e.score.get("task"), "selected_task": e.score.get("selected_task"),
                 "found_task": e.selected_task, "framing": e.framing or e.score.get("framing"),
                 "ticks": None if e.path is None else len(e.path) - 1, "success": e.score.get("success")}
                for e in run.episodes]
    done = [e for e in episodes if e["success"] is not None]
    return {
        "demonstrations": len(run.demonstration_ids) or (run.memberships.shape[1] if n_steps >= 0 else 0),
        "grouping_steps": max(n_steps, 0),
        "tasks_found": None if run.framings is None else len(run.framings),
        "labels": None if run.labels is None else run.labels.tolist(),
        "framings": run.framings,
        "certain_fraction": float(run.certainty()[-1]) if n_steps >= 0 else None,
        "episodes": episodes,
        "reproduction_success": (sum(bool(e["success"]) for e in done) / len(done)) if done else None,
    }


def format_summary(name: str, s: dict) -> str:
    """A readable table of :func:`summary`."""
    lines = [f"{name}: {s['demonstrations']} demonstrations, {s['grouping_steps']} grouping steps, "
             f"{s['tasks_found']} tasks found, certain fraction {s['certain_fraction']:.3f}"
             if s["certain_fraction"] is not None else f"{name}: no grouping recorded"]
    if s["framings"] is not None:
        for t, framing in enumerate(s["framings"]):
            members = [i for i, label in enumerate(s["labels"]) if label == t]
            lines.append(f"  task {t}: {framing:<9} demonstrations {members}")
    if s["episodes"]:
        lines.append(f"  {'episode':>7} {'task':>5} {'selected':>8} {'framing':>9} {'ticks':>5}  result")
        for e in s["episodes"]:
            result = "-" if e["success"] is None else ("success" if e["success"] else "failure")
            selected = e['selected_task'] or e['found_task']
            lines.append(f"  {e['episode']:>7} {str(e['task'] or '-'):>5} {str(selected):>8} "
                         f"{str(e['framing'] or '-'):>9} {str(e['ticks'] or '-'):>5}  {result}")
        if s["reproduction_success"] is not None:
            lines.append(f"  reproduced: {100 * s['reproduction_success']:.1f}% of {len(s['episodes'])} episodes")
    return "\n".join(lines)


def _subplots(n_rows: int, n_cols: int, figsize, squeeze: bool = False):
    """A figure and its axes, drawn with Agg and without pyplot (no global state, a faster import)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(n_rows, n_cols, squeeze=squeeze)


def _colours(n: int):
    import matplotlib

    return matplotlib.colormaps["tab10"](np.arange(max(n, 1)) % 10)


def plot_memberships(runs: Sequence[tuple[str, RecordedRun]], path: Path) -> None:
    n_cols = len(MEMBERSHIP_STEPS) + 2
    fig, axes = _subplots(len(runs), n_cols, figsize=(2.3 * n_cols, 2.4 * len(runs)), squeeze=False)
    for row, (name, run) in zip(axes, runs):
        last = len(run.memberships) - 1
        for ax, step in zip(row, [s for s in MEMBERSHIP_STEPS if s < last] + [last]):
            ax.imshow(run.memberships[step], vmin=0, vmax=1, cmap="Greys", aspect="auto", interpolation="nearest")
            ax.set_title(f"{name}: step {step}", fontsize=8)
            ax.set_xlabel("candidate task", fontsize=7)
            ax.set_ylabel("demonstration", fontsize=7)
            ax.set_xticks([])
            ax.set_yticks([])
        for ax in row[len([s for s in MEMBERSHIP_STEPS if s < last]) + 1:-1]:
            ax.axis("off")
        ax = row[-1]
        ax.plot(run.certainty(), color="black")
        ax.set_ylim(0, 1.02)
        ax.set_title(f"{name}: certainty", fontsize=8)
        ax.set_xlabel("grouping step", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.88, wspace=0.35, hspace=0.55)
    fig.savefig(path, dpi=DPI)


def _thinned(path: np.ndarray, at_most: int = 200) -> np.ndarray:
    """At most ``at_most`` points of a path, evenly spaced (drawing thousands adds nothing visible)."""
    return path if len(path) <= at_most else path[np.linspace(0, len(path) - 1, at_most).round().astype(int)]


def plot_tasks(runs: Sequence[tuple[str, RecordedRun]], path: Path) -> None:
    from matplotlib.collections import LineCollection

    n_cols = max((len(r.framings or []) for _, r in runs), default=1) or 1
    fig, axes = _subplots(len(runs), n_cols, figsize=(2.6 * n_cols, 2.6 * len(runs)), squeeze=False)
    for row, (name, run) in zip(axes, runs):
        colours = _colours(len(run.framings or []))
        for t, ax in enumerate(row):
            if run.framings is None or t >= len(run.framings) or run.framings[t] not in run.framed:
                ax.axis("off")
                continue
            paths = [_thinned(p) for p in run.framed[run.framings[t]]]
            members = run.labels == t
            ax.add_collection(LineCollection([p for p, m in zip(paths, members) if not m], colors=[(0.85,) * 3],
                                             linewidths=0.5, zorder=1))
            ax.add_collection(LineCollection([p for p, m in zip(paths, members) if m], colors=[colours[t]],
                                             linewidths=1.2, zorder=2))
            ax.autoscale_view()
            ax.set_title(f"{name}: task {t} ({run.framings[t]})", fontsize=8)
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.88, wspace=0.35, hspace=0.55)
    fig.savefig(path, dpi=DPI)


def plot_reproductions(runs: Sequence[tuple[str, RecordedRun]], path: Path, at_most: int = 20,
                       per_row: int = 5) -> None:
    blocks = [max(-(-min(len(r.episodes), at_most) // per_row), 1) for _, r in runs]
    fig, axes = _subplots(sum(blocks), per_row, figsize=(1.9 * per_row, 2.0 * sum(blocks)), squeeze=False)
    first = 0
    for (name, run), n_rows in zip(runs, blocks):
        cells = axes[first:first + n_rows].ravel()
        first += n_rows
        for ax, e in zip(cells, run.episodes[:at_most]):
            if e.ideal_shape is not None:
                ax.plot(e.ideal_shape[:, 0], e.ideal_shape[:, 1], color=(0.75, 0.75, 0.75), lw=3)
            if e.path is not None:
                ax.plot(e.path[:, 0], e.path[:, 1], color=(0.1, 0.6, 0.1), lw=0.9)
            if e.object_position is not None:
                ax.plot(*e.object_position, "o", color=(0.15, 0.15, 0.8), ms=5)
            ok = e.score.get("success")
            task = e.score.get("task")
            ax.set_title(f"{name} ep {e.episode}" + ("" if task is None else f" ({task})")
                         + ("" if ok is None else (" ok" if ok else " failed")), fontsize=7,
                         color="black" if ok in (None, True) else "red")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xticks([])
            ax.set_yticks([])
        for ax in cells[len(run.episodes[:at_most]):]:
            ax.axis("off")
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.94, wspace=0.1, hspace=0.3)
    fig.savefig(path, dpi=DPI)


def plot_local_data(runs: Sequence[tuple[str, RecordedRun]], path: Path, n_ticks: int = 4) -> None:
    fig, axes = _subplots(len(runs), n_ticks, figsize=(2.4 * n_ticks, 2.4 * len(runs)), squeeze=False)
    for row, (name, run) in zip(axes, runs):
        shown = next((e for e in run.episodes if e.neighbours and e.path is not None), None)
        if shown is None:
            for ax in row:
                ax.axis("off")
            continue
        ticks = sorted(shown.neighbours)
        for ax, tick in zip(row, [ticks[int(i)] for i in np.linspace(0, len(ticks) - 1, n_ticks)]):
            if shown.ideal_shape is not None:
                ax.plot(shown.ideal_shape[:, 0], shown.ideal_shape[:, 1], color=(0.8, 0.8, 0.8), lw=2)
            ax.plot(shown.path[:tick + 1, 0], shown.path[:tick + 1, 1], color=(0.1, 0.6, 0.1), lw=1)
            local = shown.neighbours[tick]
            ax.scatter(local[:, 0], local[:, 1], s=6, color=(1.0, 0.55, 0.0), zorder=3)
            ax.plot(*shown.path[tick], "o", color=(0.1, 0.6, 0.1), ms=4)
            ax.set_title(f"{name} ep {shown.episode}, tick {tick}", fontsize=7)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xticks([])
            ax.set_yticks([])
    fig.subplots_adjust(left=0.06, right=0.98, bottom=0.12, top=0.88, wspace=0.35, hspace=0.55)
    fig.savefig(path, dpi=DPI)


def _draw_on_two_cores(jobs: list) -> None:
    """Run the drawing jobs, half of them in a forked child where fork exists (drawing is most of the time)."""
    if "fork" not in multiprocessing.get_all_start_methods() or (os.cpu_count() or 1) < 2 or len(jobs) < 2:
        for plot, args in jobs:
            plot(*args)
        return
    _subplots(1, 1, (1, 1))  # matplotlib's imports done once, before the fork
    child_jobs, own_jobs = jobs[::2], jobs[1::2]
    child = multiprocessing.get_context("fork").Process(target=lambda: [plot(*args) for plot, args in child_jobs])
    child.start()
    for plot, args in own_jobs:
        plot(*args)
    child.join()
    if child.exitcode != 0:
        raise RuntimeError(f"drawing {', '.join(str(a[1].name) for _, a in child_jobs)} failed "
                           f"(exit code {child.exitcode})")


def write_report(runs: Sequence[tuple[str, RecordedRun]], out: str | Path) -> list[Path]:
    """The four figures and ``report.md`` (results table and figures) in ``out``; returns the paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    figures = {"memberships.png": plot_memberships, "tasks.png": plot_tasks,
               "reproductions.png": plot_reproductions, "local_data.png": plot_local_data}
    written = [out / name for name in figures]
    _draw_on_two_cores([(plot, (runs, out / name)) for name, plot in figures.items()])
    text = ["# Report", ""]
    for name, run in runs:
        text += [f"## {name}", "", "```", format_summary(name, summary(run)), "```", ""]
    captions = {"memberships.png": "Memberships at chosen grouping steps, and the certainty over the steps.",
                "tasks.png": "The tasks found, each in its framing; its demonstrations in colour.",
                "reproductions.png": "Reproductions (green) over the shapes the scenes were set for (grey), "
                                     "with the object (blue).",
                "local_data.png": "The local data ILO-GMR retrieved (orange) at a few ticks of one episode."}
    for name in figures:
        text += [f"![{captions[name]}]({name})", "", captions[name], ""]
    (out / "report.md").write_text("\n".join(text))
    written.append(out / "report.md")
    return written
