"""How well a learner's hearing identifies the words of a set of voices (``imitlang speech-eval``).

For each seed the hearing is built and hears the demonstrations exactly as
in ``imitlang evaluate`` (the environment sample, the prototypes, every
demonstration's utterance), and then hears new utterances of each trigger
word, as the reproduction scenes do. Two rates say how well it tells the
words apart:

* **prototype**: the utterance's nearest prototype is the one whose
  environment cluster holds most utterances of its word (the prototypes'
  words are read off the labels the learner never sees);
* **demonstrations**: the utterance's speech vector is nearer the mean
  vector of the demonstrations of its own word than of any other trigger
  word's, which is what selecting between the word-triggered tasks needs.
"""

from __future__ import annotations

import numpy as np

from imitlang.numerics.seeds import SeedStreams

from .dataset import demonstration_plan

__all__ = ["identify_words"]


def _prototype_words(hearing) -> list:
    encoder = hearing.encoder
    words = []
    for c in range(encoder.k):
        heard = [hearing.environment[i].word for i in np.flatnonzero(encoder.labels_ == c)]
        heard = [w for w in heard if w is not None] or [None]
        words.append(max(set(heard), key=lambda w: (heard.count(w), str(w))))
    return words


def identify_words(make_hearing, scenario, seeds, utterances: int = 20) -> dict:
    """Identification rates of the trigger words over seeds.

    Parameters
    ----------
    make_hearing : callable
        ``make_hearing(seed) -> (scenario, hearing)``: the scenario (its trigger
        words) and a new :class:`~imitlang.speech.hearing.AudioHearing` for a seed.
    scenario : Scenario
        Only for the demonstration plan's size; the words come from ``make_hearing``.
    seeds : iterable of int
    utterances : int
        New utterances of each trigger word per seed.

    Returns
    -------
    result : dict
        ``{"seeds": [...], "prototype": rate, "demonstrations": rate, "per_word": {word: rate}}``.
    """
    per_seed, hits, per_word = [], {"prototype": 0, "demonstrations": 0}, {}
    total = 0
    for seed in seeds:
        scenario, hearing = make_hearing(seed)
        streams = SeedStreams.from_seed(seed)
        plan = demonstration_plan(scenario, streams.demonstrations)
        words = [t.trigger_word for t in plan]
        speech = hearing.hear_demonstrations(words, streams.speech, streams.prototypes)
        triggers = scenario.trigger_words
        centroids = np.array([speech[[w == word for w in words]].mean(axis=0) for word in triggers])
        labels = _prototype_words(hearing)
        seed_hits = {"prototype": 0, "demonstrations": 0}
        for word in triggers:
            for _ in range(utterances):
                _, vector = hearing.hear(word, streams.speech)
                by_prototype = labels[int(np.argmax(vector))] == word
                by_demos = triggers[int(np.argmin(np.linalg.norm(centroids - vector, axis=1)))] == word
                seed_hits["prototype"] += by_prototype
                seed_hits["demonstrations"] += by_demos
                right = per_word.setdefault(word, [0, 0])
                right[0] += by_demos
                right[1] += 1
        n = utterances * len(triggers)
        total += n
        for k in hits:
            hits[k] += seed_hits[k]
        per_seed.append({"seed": seed, "trigger_words": list(triggers), "prototype_words": [str(w) for w in labels],
                         **{k: v / n for k, v in seed_hits.items()}})
    return {"seeds": per_seed, **{k: v / max(total, 1) for k, v in hits.items()},
            "per_word": {w: ok / n for w, (ok, n) in per_word.items()}}
