"""The speech issue's protocol: every pair of speakers x every word triple, each its own voices and words.

For each pair of the speakers of ``--speech-dir`` (``--speakers`` restricts the folder to the pair, so that the
environment, the demonstrations and the scenes are all theirs) and each triple of trigger words, runs
``imitlang evaluate`` (``--mode evaluate``: selection, speech relevance; paper2010, the given seeds) or
``imitlang speech-eval`` (``--mode identify``: how often the words are identified, faster), writing one JSON per
cell into ``--out`` and skipping cells already there. Prints a table per cell and the pooled rates.

Run::

    python tools/speech_grid.py --speech-dir ../shared/data/fsdd/recordings --seeds 0-9 --mode evaluate \
        --out runs/speakers
"""

from __future__ import annotations

import argparse
import itertools
import json
from pathlib import Path

from imitlang.cli import main as imitlang
from imitlang.speech.sources import WavDirectorySource

TRIPLES = ("1,5,9", "2,6,8", "0,3,7", "4,7,9", "3,5,6")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speech-dir", required=True)
    parser.add_argument("--seeds", default="0-9")
    parser.add_argument("--triples", default=";".join(TRIPLES), help="triples separated by ';'")
    parser.add_argument("--mode", choices=["evaluate", "identify"], default="evaluate")
    parser.add_argument("--variant", default="default")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    speakers = WavDirectorySource(args.speech_dir, check=False).speakers()
    rows = []
    for pair, words in itertools.product(itertools.combinations(speakers, 2), args.triples.split(";")):
        path = args.out / f"{args.mode}-{args.variant}-{'+'.join(pair)}-{words.replace(',', '')}.json"
        if not path.exists():
            common = ["--speech-dir", args.speech_dir, "--speakers", ",".join(pair), "--trigger-words", words,
                      "--seeds", args.seeds, "--variant", args.variant, "--json", str(path)]
            imitlang(["evaluate", *common] if args.mode == "evaluate" else ["speech-eval", *common])
        result = json.loads(path.read_text())
        if args.mode == "evaluate":
            s = result["summary"]
            n_sel = sum(r["selection_total"] for r in result["seeds"])
            n_sp = sum(r["speech_relevance_total"] for r in result["seeds"])
            rows.append((pair, words, s["selection_rate"], n_sel, s["speech_relevance_rate"], n_sp))
        else:
            rows.append((pair, words, result["demonstrations"], 1, result["prototype"], 1))
    a, b = ("selection", "speech relevance") if args.mode == "evaluate" else ("by demonstrations", "by prototype")
    print(f"\n| speakers | words | {a} | {b} |\n|---|---|---|---|")
    for pair, words, x, _, y, _ in rows:
        print(f"| {'+'.join(pair)} | {words} | {x:.1%} | {y:.1%} |")
    pooled_x = sum(x * n for _, _, x, n, _, _ in rows) / sum(n for _, _, _, n, _, _ in rows)
    pooled_y = sum(y * n for *_, y, n in rows) / sum(n for *_, n in rows)
    worst = min(rows, key=lambda r: r[2])
    print(f"\npooled: {a} {pooled_x:.1%}, {b} {pooled_y:.1%}; "
          f"worst cell {'+'.join(worst[0])} {worst[1]}: {worst[2]:.1%}")


if __name__ == "__main__":
    main()
