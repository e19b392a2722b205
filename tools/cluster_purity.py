"""Word purity of the environment clustering: the project's spectral clustering against scikit-learn's.

What it measures
----------------
For each seed it builds the learner's environment exactly as an experiment
does (``SeedStreams.from_seed(seed)`` of ``imitlang.numerics.seeds``: the 50 environment
sounds drawn by ``source.environment_sample(50, trigger_words, streams.speech)``
on a fresh source, the first use of the speech stream in an experiment),
computes the distance matrix ``SpeechEncoder.fit`` clusters (``dc``: with the
source's ``encoder_options``; ``cluster_features="power"`` -> pairwise DTW of
the power-law cepstra, ``"same"`` -> pairwise DTW of the encoding features),
and partitions it into k=3 clusters with

* ``project``: :func:`imitlang.numerics.clustering.spectral_clusters` (with
  ``streams.prototypes``, the encoder's stream in an experiment, and the
  encoder's ``n_neighbors`` / ``n_restarts``): exactly the labels the
  experiment's encoder gets;
* ``sklearn-<assign_labels>``: ``sklearn.cluster.spectral_clustering`` on the
  *same* affinity (rebuilt here as in ``spectral_clusters``: local scaling
  ``sigma_i`` = distance to the ``n_neighbors``-th neighbour,
  ``exp(-d^2 / (sigma_i sigma_j))`` kept on ``near | near.T``, zero diagonal),
  ``n_clusters=3``, ``n_init=10``, ``random_state`` an int drawn from the
  seed's prototype stream, for ``assign_labels`` in kmeans / discretize /
  cluster_qr.

The rebuilt affinity is checked once per seed: the project's own embedding
(normalised affinity, top-k eigenvectors, unit rows) clustered by the
project's k-means with the same generator must give ``spectral_clusters``'s
labels exactly (column ``affinity check`` of the output).

Purity
------
* ``trigger purity`` (the convention of docs/speech.md): over the trigger-word
  utterances only (41 of 50); a cluster's majority word is the most frequent
  trigger word among its trigger-word members; the fraction of trigger-word
  utterances whose cluster's majority word is their own.
* ``all purity``: over all 50 sounds, silences counted as their own class
  "silence" and every other (non-trigger) word as its own class; the majority
  is taken over all members of the cluster.

For every sklearn variant: seeds where it is worse / better than the project
(trigger purity; differences below 1e-9 count as ties), seeds with the very
same partition (adjusted Rand index 1), and seeds with fewer than 3
non-empty clusters (the encoder needs a medoid per cluster).

How to run
----------
One process::

    python tools/cluster_purity.py --source synthesizer --seeds 0-39
    python tools/cluster_purity.py --source fsdd --seeds 0-39
    python tools/cluster_purity.py --source fsdd-heldout --seeds 0-39

``--source`` may be given several times (or ``all``); ``--seeds`` takes
ranges and lists (``0-39``, ``0,3,7-9``); ``--fsdd`` the recordings
directory (default ``../shared/data/fsdd/recordings`` beside the repository); ``--cache DIR``
keeps each seed's distance matrix and words (``.npz``) so that a rerun skips
the synthesis and DTW; ``--per-seed`` prints every seed's purities.
"""

import argparse
import sys
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
from sklearn.cluster import spectral_clustering
from sklearn.metrics import adjusted_rand_score

from imitlang.evaluation.options import parse_seeds
from imitlang.numerics.clustering import kmeans_rows, neighbour_affinity, spectral_clusters
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.dtw import pairwise_dtw
from imitlang.speech.prototypes import SpeechEncoder
from imitlang.speech.sources import make_source

K = 3
N_ENVIRONMENT = 50
FSDD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "fsdd" / "recordings"
ASSIGN_LABELS = ("kmeans", "discretize", "cluster_qr")

SOURCES = {
    "synthesizer": {"kind": "synthesizer", "options": {}, "words": ["flower", "triangle", "point"],
                    "title": "synthesizer (flower, triangle, point)"},
    "fsdd": {"kind": "directory", "options": {}, "words": ["1", "5", "9"],
             "title": "FSDD 1,5,9, all four speakers"},
    "fsdd-heldout": {"kind": "directory", "options": {"prototype_speakers": ["jackson", "nicolas"]},
                     "words": ["1", "5", "9"], "title": "FSDD 1,5,9, prototype speakers jackson,nicolas"},
}


def seed_streams(seed):
    """The experiment's speech and prototype streams of one seed (:class:`SeedStreams`)."""
    streams = SeedStreams.from_seed(seed)
    return streams.speech, streams.prototypes


def clustering_distances(encoder, sounds):
    """``dc`` exactly as ``SpeechEncoder.fit`` computes it."""
    if encoder.cluster_features == "power":
        return pairwise_dtw([encoder._cluster_trajectory(s) for s in sounds])
    trajectories = [encoder._raw_trajectory(s) for s in sounds]
    if encoder.normalise == "environment":
        frames = np.concatenate(trajectories)
        mean = frames.mean(axis=0)
        std = frames.std(axis=0)
        std = np.where(std > 1e-8, std, 1.0)
        if float(encoder.energy_weight) > 0:
            std[-1] /= float(encoder.energy_weight)
        trajectories = [np.ascontiguousarray((t - mean) / std) for t in trajectories]
    return pairwise_dtw(trajectories)


def environment(name, seed, fsdd, cache):
    """(dc, words, encoder) of one seed's environment; words: None for a silence."""
    spec = SOURCES[name]
    options = dict(spec["options"])
    if spec["kind"] == "directory":
        options["path"] = str(fsdd)
    source = make_source(spec["kind"], **options)
    encoder = SpeechEncoder(k=K, **dict(getattr(source, "encoder_options", {})))
    path = None if cache is None else Path(cache) / f"{name}-{seed}.npz"
    if path is not None and path.is_file():
        data = np.load(path, allow_pickle=False)
        words = [None if w == "" else str(w) for w in data["words"]]
        return data["dc"], words, encoder
    speech_rng, _ = seed_streams(seed)
    sounds = source.environment_sample(N_ENVIRONMENT, spec["words"], speech_rng)
    dc = clustering_distances(encoder, sounds)
    words = [s.word for s in sounds]
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, dc=dc, words=np.array(["" if w is None else w for w in words]))
    return dc, words, encoder


def affinity_check(affinity, labels, k, rng, n_restarts):
    """True when the project's embedding of ``affinity``, clustered by the project's k-means with a
    generator in the state ``spectral_clusters`` got, gives the partition ``labels`` (up to the
    cluster numbering, which ``spectral_clusters`` orders by medoid)."""
    degree = np.maximum(affinity.sum(axis=1), 1e-300)
    _, vectors = np.linalg.eigh(affinity / np.sqrt(np.outer(degree, degree)))
    u = vectors[:, -k:]
    u = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
    raw = kmeans_rows(u, k, rng, n_restarts)
    pairs = set(zip(raw.tolist(), np.asarray(labels).tolist()))
    return len(pairs) == len(set(raw.tolist())) == len(set(np.asarray(labels).tolist()))


def purity(labels, classes):
    """Fraction of items whose cluster's majority class is their own (items with class None skipped)."""
    labels = np.asarray(labels)
    keep = np.array([c is not None for c in classes])
    if not keep.any():
        return float("nan")
    good = 0
    for c in np.unique(labels[keep]):
        members = [classes[i] for i in np.flatnonzero((labels == c) & keep)]
        good += Counter(members).most_common(1)[0][1]
    return good / int(keep.sum())


def sklearn_labels(affinity, k, assign_labels, random_state):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Graph is not fully connected" on a split kNN graph
        return spectral_clustering(affinity, n_clusters=k, assign_labels=assign_labels,
                                   random_state=random_state, n_init=10)


def run_seed(name, seed, fsdd, cache):
    dc, words, encoder = environment(name, seed, fsdd, cache)
    triggers = set(SOURCES[name]["words"])
    trigger_classes = [w if w in triggers else None for w in words]
    all_classes = ["silence" if w is None else w for w in words]
    _, prototype_rng = seed_streams(seed)
    _, labels = spectral_clusters(dc, K, rng=prototype_rng, n_neighbors=encoder.n_neighbors,
                                  n_restarts=encoder.n_restarts)
    affinity = neighbour_affinity(dc, encoder.n_neighbors)
    check = affinity_check(affinity, labels, K, seed_streams(seed)[1], encoder.n_restarts)
    # one int from the seed's prototype stream (scikit-learn 1.9 refuses a Generator)
    random_state = int(seed_streams(seed)[1].integers(2 ** 31 - 1))
    results = {"project": {"labels": labels}}
    for al in ASSIGN_LABELS:
        results[f"sklearn-{al}"] = {"labels": sklearn_labels(affinity, K, al, random_state)}
    for r in results.values():
        r["trigger"] = purity(r["labels"], trigger_classes)
        r["all"] = purity(r["labels"], all_classes)
        r["ari"] = adjusted_rand_score(labels, r["labels"])
        r["n_clusters"] = len(np.unique(r["labels"]))
    return results, check


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--source", action="append", choices=list(SOURCES) + ["all"],
                        help="environment(s) to measure (repeatable; default synthesizer)")
    parser.add_argument("--seeds", default="0-39", help="e.g. 0-39 or 0,3,7-9 (default 0-39)")
    parser.add_argument("--fsdd", default=FSDD, help=f"FSDD recordings directory (default {FSDD})")
    parser.add_argument("--cache", default=None, help="folder for per-seed distance matrices (.npz)")
    parser.add_argument("--per-seed", action="store_true", help="print every seed's purities")
    args = parser.parse_args(argv)
    names = args.source or ["synthesizer"]
    if "all" in names:
        names = list(SOURCES)
    seeds = parse_seeds(args.seeds)
    for name in names:
        t0 = time.time()
        per_method = {}
        checks = []
        for seed in seeds:
            results, check = run_seed(name, seed, args.fsdd, args.cache)
            checks.append(check)
            for m, r in results.items():
                per_method.setdefault(m, []).append(r)
            if args.per_seed:
                print(f"  {name} seed {seed}: " + "  ".join(
                    f"{m} {r['trigger']:.3f}/{r['all']:.3f}" for m, r in results.items()), flush=True)
        report(name, seeds, per_method, checks, time.time() - t0)


def report(name, seeds, per_method, checks, seconds):
    base_t = np.array([r["trigger"] for r in per_method["project"]])
    ok = sum(c is True for c in checks)
    print(f"\n{SOURCES[name]['title']}: seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} seeds), "
          f"k={K}, n={N_ENVIRONMENT}; affinity check {ok}/{len(checks)}; {seconds:.0f} s")
    header = (f"| {'method':<20} | trigger purity | all purity | min trigger | worse | better | "
              f"same partition | <{K} clusters |")
    print(header)
    print("|" + "|".join("-" * (len(c)) for c in header.split("|")[1:-1]) + "|")
    for m, rs in per_method.items():
        t = np.array([r["trigger"] for r in rs])
        a = np.array([r["all"] for r in rs])
        worse = int(np.sum(t < base_t - 1e-9))
        better = int(np.sum(t > base_t + 1e-9))
        same = int(sum(r["ari"] > 1 - 1e-12 for r in rs))
        few = int(sum(r["n_clusters"] < K for r in rs))
        w, b = ("-", "-") if m == "project" else (str(worse), str(better))
        print(f"| {m:<20} | {t.mean():>14.4f} | {a.mean():>10.4f} | {t.min():>11.3f} | {w:>5} | "
              f"{b:>6} | {same:>14} | {few:>12} |")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
