"""Compare two results JSON files of ``imitlang evaluate`` seed by seed.

Used to check that a change that should not change what the learner does
(a restructuring, a fast path) leaves every seed's grouping, framings,
speech verdicts, selections and reproductions as they were. Prints, per
field, the seeds where the two files differ, and both summaries. Both
files are read as :class:`imitlang.evaluation.records.ResultsFile`.

Run::

    python tools/compare_results.py before.json after.json
"""

from __future__ import annotations

import argparse
import math

from imitlang.evaluation.records import ResultsFile, read_json

FIELDS = ("tasks_found", "ari", "framings_correct", "speech_relevance_correct", "selection_correct",
          "reproduction_success")


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b)) or abs(a - b) <= 1e-9 * max(abs(a), abs(b))
    return a == b


def compare(before: ResultsFile, after: ResultsFile) -> dict:
    """Seeds where each field differs, plus per-episode selections and outcomes."""
    seeds_a = {r.seed: r for r in before.seeds}
    seeds_b = {r.seed: r for r in after.seeds}
    common = sorted(set(seeds_a) & set(seeds_b))
    differ = {f: [s for s in common if not _same(getattr(seeds_a[s], f), getattr(seeds_b[s], f))] for f in FIELDS}
    differ["task framings and verdicts"] = [
        s for s in common
        if [(t.framing, t.speech_triggers) for t in seeds_a[s].tasks]
        != [(t.framing, t.speech_triggers) for t in seeds_b[s].tasks]]
    differ["episode selections"] = [
        s for s in common
        if [e.selected_task for e in seeds_a[s].episodes] != [e.selected_task for e in seeds_b[s].episodes]]
    differ["episode outcomes"] = [
        s for s in common
        if [(e.ticks, e.success) for e in seeds_a[s].episodes] != [(e.ticks, e.success) for e in seeds_b[s].episodes]]
    return {"seeds": common, "differ": differ}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("before")
    parser.add_argument("after")
    args = parser.parse_args()
    try:
        before, after = (read_json(ResultsFile, p) for p in (args.before, args.after))
    except (OSError, ValueError) as exc:
        parser.error(str(exc))
    result = compare(before, after)
    print(f"{len(result['seeds'])} seeds in both")
    for field, seeds in result["differ"].items():
        print(f"  {field}: {'same in every seed' if not seeds else 'differs in seeds ' + str(seeds)}")
    for name, data in (("before", before), ("after", after)):
        s = data.summary
        print(f"{name}: perfect {s.perfect_grouping_seeds}/{s.seeds}, framing {s.framing_rate:.3f}, "
              f"speech relevance {s.speech_relevance_rate:.3f}, selection {s.selection_rate:.4f}, "
              f"reproduction {s.reproduction_rate:.4f}")


if __name__ == "__main__":
    main()
