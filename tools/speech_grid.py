"""The speech issue's protocol: every pair of speakers x every word triple, each its own voices and words.

For each pair of the speakers of ``--speech-dir`` (``--speakers`` restricts the folder to the pair, so that the
environment, the demonstrations and the scenes are all theirs) and each triple of trigger words, runs
``imitlang evaluate`` (``--mode evaluate``: selection, speech relevance; paper2010, the given seeds) or
``imitlang speech-eval`` (``--mode identify``: how often the words are identified, faster), writing one JSON per
cell into ``--out``. The cells run in ``--workers`` processes (two by default, each evaluate on one core); a
cell's file is written whole or not at all, so a run that is stopped resumes where it stopped, skipping the
cells already there.

Printed: a table per cell (selection and speech relevance, or the two identification rates), the pooled rates
and the worst cell, and with ``--mode evaluate`` the confusion table of the trigger words pooled over the
cells: for the scenes of each word's task, how often the learner chose each word's task (the trigger word of
the task it chose; ``other`` for a task no word triggers). ``--json`` writes all of it.

Run::

    python tools/speech_grid.py --speech-dir ../shared/data/fsdd/recordings --seeds 0-4 --mode evaluate \
        --out runs/speakers [--json grid.json]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import itertools
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from imitlang.cli import main as imitlang
from imitlang.speech.sources import WavDirectorySource
from imitlang.world.scenario import load_scenario

TRIPLES = ("1,5,9", "2,6,8", "0,3,7", "4,7,9", "3,5,6")

#: The confusion table's column for a chosen task that no word triggers.
OTHER = "other"


def cell_path(out: Path, mode: str, variant: str, pair: tuple[str, str], words: str) -> Path:
    """Where one cell's results are kept."""
    return out / f"{mode}-{variant}-{'+'.join(pair)}-{words.replace(',', '')}.json"


def run_cell(mode: str, common: list[str], path: Path) -> str:
    """Run one cell's command, its results written to a temporary file and renamed into ``path`` when whole;
    returns what it printed (or raises with it)."""
    partial = path.with_name(path.name + f".part{os.getpid()}")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
        code = imitlang([mode, *common, "--json", str(partial)])
    if code != 0 or not partial.exists():
        partial.unlink(missing_ok=True)
        raise RuntimeError(f"{path.name}: imitlang {mode} exited {code}: {printed.getvalue().strip()[-500:]}")
    partial.replace(path)
    return printed.getvalue()


def confusion(results: dict, words: list[str]) -> collections.Counter:
    """Scenes of each word's task by the word of the task chosen, from one ``imitlang evaluate`` results file
    of paper2010 with ``words`` as its trigger words: a Counter of ``(said, chosen)``, ``chosen`` being the
    chosen task's trigger word or :data:`OTHER`."""
    word_of = {t.name: t.trigger_word for t in load_scenario("paper2010").with_trigger_words(words).tasks}
    counts = collections.Counter()
    for seed in results["seeds"]:
        for episode in seed["episodes"]:
            said = word_of.get(episode["task"])
            if said is not None:
                counts[said, word_of.get(episode["selected_task"]) or OTHER] += 1
    return counts


def confusion_table(counts: collections.Counter) -> str:
    """The confusion table as markdown: a row per word said, a column per word chosen, fractions of the row."""
    said = sorted({s for s, _ in counts})
    chosen = sorted({c for _, c in counts} | set(said), key=lambda c: (c == OTHER, c))
    lines = ["| said \\ chosen | " + " | ".join(chosen) + " | scenes |", "|---" * (len(chosen) + 2) + "|"]
    for s in said:
        total = sum(counts[s, c] for c in chosen)
        lines.append(f"| {s} | " + " | ".join(f"{counts[s, c] / total:.1%}" if counts[s, c] else "-"
                                             for c in chosen) + f" | {total} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speech-dir", required=True)
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--triples", default=";".join(TRIPLES), help="triples separated by ';'")
    parser.add_argument("--mode", choices=["evaluate", "identify"], default="evaluate")
    parser.add_argument("--variant", default="default")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--workers", type=int, default=2, help="cells run at once (default %(default)s)")
    parser.add_argument("--json", type=Path, default=None, help="write the cells, pooled rates and confusions here")
    args = parser.parse_args()
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}")
    if not Path(args.speech_dir).is_dir():
        parser.error(f"--speech-dir: no such folder: {args.speech_dir}")
    args.out.mkdir(parents=True, exist_ok=True)
    speakers = WavDirectorySource(args.speech_dir, check=False).speakers()
    command = "evaluate" if args.mode == "evaluate" else "speech-eval"
    cells = list(itertools.product(itertools.combinations(speakers, 2), args.triples.split(";")))
    todo = {}
    for pair, words in cells:
        path = cell_path(args.out, args.mode, args.variant, pair, words)
        if not path.exists():
            todo[path] = ["--speech-dir", args.speech_dir, "--speakers", ",".join(pair), "--trigger-words", words,
                          "--seeds", args.seeds, "--variant", args.variant]
            if args.mode == "evaluate":
                todo[path] += ["--jobs", "1"]
    print(f"{len(cells)} cells, {len(cells) - len(todo)} already in {args.out}; running {len(todo)} "
          f"in {args.workers} workers", file=sys.stderr)
    failed = 0
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {pool.submit(run_cell, command, common, path): path for path, common in todo.items()}
        for done, future in enumerate(as_completed(futures), 1):
            try:
                future.result()
                print(f"[{done}/{len(todo)}] {futures[future].name}", file=sys.stderr)
            except RuntimeError as exc:
                failed += 1
                print(f"[{done}/{len(todo)}] failed: {exc}", file=sys.stderr)

    rows, counts = [], collections.Counter()
    for pair, words in cells:
        path = cell_path(args.out, args.mode, args.variant, pair, words)
        if not path.exists():
            continue
        result = json.loads(path.read_text())
        if args.mode == "evaluate":
            s = result["summary"]
            n_sel = sum(r["selection_total"] for r in result["seeds"])
            n_sp = sum(r["speech_relevance_total"] for r in result["seeds"])
            rows.append((pair, words, s["selection_rate"], n_sel, s["speech_relevance_rate"], n_sp))
            counts += confusion(result, words.split(","))
        else:
            rows.append((pair, words, result["demonstrations"], 1, result["prototype"], 1))
    if not rows:
        sys.exit("speech_grid: no cell finished")
    a, b = ("selection", "speech relevance") if args.mode == "evaluate" else ("by demonstrations", "by prototype")
    print(f"\n| speakers | words | {a} | {b} |\n|---|---|---|---|")
    for pair, words, x, _, y, _ in rows:
        print(f"| {'+'.join(pair)} | {words} | {x:.1%} | {y:.1%} |")
    pooled_x = sum(x * n for _, _, x, n, _, _ in rows) / sum(n for _, _, _, n, _, _ in rows)
    pooled_y = sum(y * n for *_, y, n in rows) / sum(n for *_, n in rows)
    worst = min(rows, key=lambda r: r[2])
    print(f"\npooled over {len(rows)} of {len(cells)} cells: {a} {pooled_x:.1%}, {b} {pooled_y:.1%}; "
          f"worst cell {'+'.join(worst[0])} {worst[1]}: {worst[2]:.1%}")
    if counts:
        print("\nscenes of each word's task, by the word of the task chosen (pooled over the cells):\n")
        print(confusion_table(counts))
    if args.json:
        args.json.write_text(json.dumps({
            "mode": args.mode, "variant": args.variant, "seeds": args.seeds,
            "cells": [{"speakers": list(p), "words": w, a: x, b: y} for p, w, x, _, y, _ in rows],
            "pooled": {a: pooled_x, b: pooled_y}, "worst_cell": {"speakers": list(worst[0]), "words": worst[1]},
            "confusion": [{"said": s, "chosen": c, "scenes": n} for (s, c), n in sorted(counts.items())],
        }, indent=2) + "\n")
        print(f"wrote {args.json}")
    if failed:
        sys.exit(f"speech_grid: {failed} cells failed (rerun to retry them)")


if __name__ == "__main__":
    main()
