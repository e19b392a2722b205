"""The results of one or many seeds: the summary and the tables that are printed.

A seed's record (:class:`~imitlang.evaluation.records.SeedRecord`) comes from
:func:`imitlang.evaluation.scoring.seed_record` (through ``imitlang evaluate``
or ``imitlang run``); :func:`summarize` totals records over seeds (a
:class:`~imitlang.evaluation.records.Summary`, the ``summary`` of the
results JSON);
:func:`print_results` prints the per-seed table and the summary, which both
commands show, and :func:`print_episodes` the per-episode table of a run.
"""

from __future__ import annotations

import math
import sys
from typing import TextIO

from .records import SeedRecord, Summary

__all__ = ["summarize", "print_results", "print_episodes", "ORACLE_NOTE"]

#: What every output made with the oracle ablation says.
ORACLE_NOTE = "ORACLE ablation: label-derived speech vectors, not audio"


def _rate(records: list[SeedRecord], key: str, total: str) -> float:
    n = sum(getattr(r, total) for r in records)
    return sum(getattr(r, key) for r in records) / n if n else float("nan")


def is_perfect(record: SeedRecord) -> bool:
    """Every task found once, with ARI 1."""
    return record.ari == 1.0 and record.tasks_found == record.framings_total


def summarize(records: list[SeedRecord]) -> Summary:
    """Totals and rates over seeds."""
    if not records:
        raise ValueError("no results to summarize")
    perfect = [r for r in records if is_perfect(r)]
    per_task: dict[str, list[int]] = {}
    for r in records:
        for e in r.episodes:
            ok = per_task.setdefault(e.task, [0, 0])
            ok[0] += e.success
            ok[1] += 1
    return Summary(
        seeds=len(records),
        perfect_grouping_seeds=len(perfect),
        mean_ari=sum(r.ari for r in records) / len(records),
        mean_certain_fraction=sum(r.certain_fraction for r in records) / len(records),
        framings_correct_in_perfect_seeds=_rate(perfect, "framings_correct", "framings_total") if perfect else None,
        framing_rate=_rate(records, "framings_correct", "framings_total"),
        speech_relevance_rate=_rate(records, "speech_relevance_correct", "speech_relevance_total"),
        speech_relevance_rate_in_perfect_seeds=(
            _rate(perfect, "speech_relevance_correct", "speech_relevance_total") if perfect else None),
        selection_rate=_rate(records, "selection_correct", "selection_total"),
        selection_rate_in_perfect_seeds=_rate(perfect, "selection_correct", "selection_total") if perfect else None,
        reproduction_rate=_rate(records, "reproduction_success", "reproduction_total"),
        reproduction_rate_per_task={t: ok / n for t, (ok, n) in sorted(per_task.items())},
    )


def _error_text(error: float | None) -> str:
    return "   inf" if error is None or not math.isfinite(error) else f"{error:6.3f}"


def print_results(records: list[SeedRecord], speech_note: str, out: TextIO | None = None) -> Summary:
    """Print the per-seed table and the summary; returns the summary.

    Parameters
    ----------
    records : list of SeedRecord
        Per-seed records.
    speech_note : str
        Where the speech came from (:data:`ORACLE_NOTE` for the ablation).
    """
    out = sys.stdout if out is None else out
    summary = summarize(records)
    print(f"{'seed':>4} {'tasks':>5} {'ARI':>5} {'certain':>7} {'framing':>7} {'speech':>6} {'select':>6} "
          f"{'reproduce':>9} {'error':>6}", file=out)
    for r in records:
        print(f"{r.seed:>4} {r.tasks_found:>5} {r.ari:>5.2f} {r.certain_fraction:>7.3f} "
              f"{r.framings_correct:>3}/{r.framings_total:<3} "
              f"{r.speech_relevance_correct:>2}/{r.speech_relevance_total:<3} "
              f"{r.selection_correct:>2}/{r.selection_total:<3} "
              f"{r.reproduction_success:>4}/{r.reproduction_total:<4} "
              f"{_error_text(r.reproduction_error_median)}", file=out)
    s = summary
    print(f"perfect grouping (all tasks, ARI = 1): {s.perfect_grouping_seeds}/{s.seeds} seeds; "
          f"framing {s.framing_rate:.1%}; speech relevance {s.speech_relevance_rate:.1%}; "
          f"selection {s.selection_rate:.1%}; reproduction {s.reproduction_rate:.1%} "
          f"({', '.join(f'{t} {v:.0%}' for t, v in s.reproduction_rate_per_task.items())})", file=out)
    if s.perfect_grouping_seeds:
        print(f"in the {s.perfect_grouping_seeds} seeds grouped perfectly: speech relevance "
              f"{s.speech_relevance_rate_in_perfect_seeds:.1%}; "
              f"selection {s.selection_rate_in_perfect_seeds:.1%}",
              file=out)
    print(f"speech: {speech_note}", file=out)
    return summary


def print_episodes(record: SeedRecord, out: TextIO | None = None) -> None:
    """One line per reproduction episode of a seed's record."""
    out = sys.stdout if out is None else out
    print(f"{'episode':>7} {'task':>4} {'selected':>8} {'framing':>8} {'ticks':>5} {'laps':>5} {'error':>6}  result",
          file=out)
    for e in record.episodes:
        print(f"{e.episode:>7} {e.task:>4} {str(e.selected_task):>8} {e.framing:>8} {e.ticks:>5} "
              f"{e.laps:>5.2f} {_error_text(e.reproduction_error)}  {'success' if e.success else 'failure'}",
              file=out)
