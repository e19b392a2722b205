"""How many words does the learner hear? Candidates for choosing k from the environment (issue 23, item 2).

For W trigger words (``--words``, e.g. 2-8) and seeds, a speech source's environment sample (50 sounds by
default, as the learner hears before learning: the trigger words 82 %, other words and silence the rest) is
clustered as the default's encoder clusters it (its DTW distances, the locally scaled affinity on the
10-nearest-neighbour graph, ``numerics.clustering.normalised_neighbour_affinity``), and each candidate count
is compared with W:

* ``gap``: the count after the largest gap of the normalised Laplacian's eigenvalues (as the default's
  grouping counts its tasks, ``learning.task_clustering``), over counts 2 to ``n / 3``;
* ``gap+1``: the same with one more cluster allowed for the other words and silence (a count of W or W + 1
  is right);
* ``silhouette``: the k of the largest silhouette (``sklearn.metrics.silhouette_score`` on the same distances)
  among the encoder's spectral partitions for k = 2 .. 16;
* ``self-tuning``: the count of the default's task clustering run on the same DTW distances
  (``learning.task_clustering.spectral_tasks``: dense local-scaling affinity, K 1 to 7 with its size rule, the
  largest eigengap), W or W + 1 counted right.

Printed: per W the fraction of seeds each candidate counts right, and the counts found. The source is the
synthesizer (trigger words drawn from ``world.vocabulary``) or a folder of recordings (``--speech-dir``: its
words drawn at random, e.g. FSDD's digits).

Run::

    python tools/word_count.py --words 2-8 --seeds 0-9
    python tools/word_count.py --words 2-7 --seeds 0-9 --speech-dir ../shared/data/fsdd/recordings
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

from imitlang.evaluation.options import parse_seeds as seed_list
from imitlang.learning.task_clustering import spectral_tasks
from imitlang.numerics.clustering import normalised_neighbour_affinity
from imitlang.speech.prototypes import SpeechEncoder
from imitlang.speech.sources import make_source
from imitlang.world.vocabulary import random_words


def eigengap_count(affinity: np.ndarray, largest: int) -> int:
    """The count after the largest gap of ``1 - eig(affinity)``, ascending, among counts 2 .. ``largest``."""
    values = np.sort(1.0 - np.linalg.eigvalsh(affinity))
    gaps = np.diff(values[:largest + 1])
    return int(np.argmax(gaps[1:])) + 2


def silhouette_count(distances: np.ndarray, largest: int = 16) -> int:
    """The k of the spectral partition (``numerics.clustering.spectral_clusters``) with the largest silhouette."""
    from sklearn.metrics import silhouette_score

    from imitlang.numerics.clustering import spectral_clusters

    scores = {}
    for k in range(2, min(largest, len(distances) - 1) + 1):
        _, labels = spectral_clusters(distances, k, rng=np.random.default_rng(0))
        if len(set(labels)) > 1:
            scores[k] = silhouette_score(distances, labels, metric="precomputed")
    return max(scores, key=scores.get)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--words", type=seed_list, default=seed_list("2-8"), help="numbers of trigger words")
    parser.add_argument("--seeds", type=seed_list, default=seed_list("0-9"))
    parser.add_argument("--environment", type=int, default=50, help="sounds sampled (default %(default)s)")
    parser.add_argument("--speech-dir", default=None)
    args = parser.parse_args()
    def new_source():  # a directory source gives each recording once: one source a seed
        return make_source("directory", path=args.speech_dir) if args.speech_dir else make_source("synthesizer")

    vocabulary = sorted(new_source().words()) if args.speech_dir else None
    started = time.time()
    print("| W | gap right | gap counts | gap+1 right | self-tuning right (W or W + 1) | self-tuning counts | "
          "silhouette right | silhouette counts |\n|---|---|---|---|---|---|---|---|")
    for w in args.words:
        counts, tuned, silhouettes = [], [], []
        for seed in args.seeds:
            rng, source = np.random.default_rng(seed), new_source()
            words = list(rng.choice(vocabulary, w, replace=False)) if vocabulary else random_words(w, rng)
            sounds = source.environment_sample(args.environment, words, rng)
            encoder = SpeechEncoder(k=w, **dict(source.encoder_options)).fit(sounds, np.random.default_rng(0))
            affinity = normalised_neighbour_affinity(encoder.cluster_distances_, encoder.n_neighbors)
            counts.append(eigengap_count(affinity, len(sounds) // 3))
            tuned.append(int(spectral_tasks(encoder.cluster_distances_, None).labels.max()) + 1)
            silhouettes.append(silhouette_count(encoder.cluster_distances_))

        def tally(found):
            return ", ".join(f"{c}: {n}" for c, n in sorted(collections.Counter(found).items()))

        print(f"| {w} | {sum(c == w for c in counts)}/{len(counts)} | {tally(counts)} | "
              f"{sum(c in (w, w + 1) for c in counts)}/{len(counts)} | "
              f"{sum(c in (w, w + 1) for c in tuned)}/{len(tuned)} | {tally(tuned)} | "
              f"{sum(c == w for c in silhouettes)}/{len(silhouettes)} | {tally(silhouettes)} |", flush=True)
    print(f"({time.time() - started:.0f} s)")


if __name__ == "__main__":
    main()
