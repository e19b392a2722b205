"""Real handwriting through ``imitlang group``: random choices of letters, mixed and shuffled.

For each of ``--choices`` random draws of ``--letters`` letters (A to Z),
the first ``--takes`` takes of each letter of ``../shared/data/letters``
(pbdlib's 2D letters, 200 samples a take, raw units) are shuffled into one
``.npz`` file (``demo_000``, ... and ``label_000``, ... the letter, used only
for scoring) under ``--out``, and grouped with ``imitlang group FILE --json``.
Prints the ARI of each choice, the mean and the number of choices grouped
perfectly (as many tasks as letters, ARI 1).

Run::

    python tools/letters.py --takes 10 --choices 10 --variant default
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.io import loadmat

from imitlang.cli import main as imitlang

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "letters"


def load_letter(data: Path, letter: str) -> list[np.ndarray]:
    """Every take of one letter, each shape (200, 2)."""
    demos = loadmat(str(data / f"{letter}.mat"))["demos"]
    return [np.asarray(demos[0, i][0, 0]["pos"], dtype=float).T for i in range(demos.shape[1])]


def write_choice(data: Path, letters: list[str], takes: int, rng: np.random.Generator, path: Path) -> Path:
    """One shuffled ``.npz`` of the first ``takes`` takes of each letter."""
    items = [(letter, take) for letter in letters for take in load_letter(data, letter)[:takes]]
    order = rng.permutation(len(items))
    arrays = {}
    for i, j in enumerate(order):
        letter, take = items[j]
        arrays[f"demo_{i:03d}"] = take
        arrays[f"label_{i:03d}"] = np.array(letter)
    np.savez(path, **arrays)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--letters", type=int, default=5)
    parser.add_argument("--takes", type=int, default=10)
    parser.add_argument("--choices", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--variant", default="default")
    parser.add_argument("--out", type=Path, default=Path("letters-runs"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    alphabet = sorted(p.stem for p in args.data.glob("*.mat"))
    aris, perfect = [], 0
    for c in range(args.choices):
        letters = sorted(rng.choice(alphabet, size=args.letters, replace=False).tolist())
        path = write_choice(args.data, letters, args.takes, rng, args.out / f"choice{c:02d}-{''.join(letters)}.npz")
        result_path = path.with_suffix(".json")
        imitlang(["group", str(path), "--variant", args.variant, "--json", str(result_path)])
        result = json.loads(result_path.read_text())
        aris.append(result["ari"])
        perfect += result["ari"] == 1.0 and result["tasks_found"] == args.letters
        print(f"choice {c}: {''.join(letters)}: {result['tasks_found']} tasks, ARI {result['ari']:.3f}", flush=True)
    print(f"{args.variant}, {args.letters} letters x {args.takes} takes, {args.choices} choices: "
          f"mean ARI {np.mean(aris):.3f}, perfect {perfect}/{args.choices}")


if __name__ == "__main__":
    main()
