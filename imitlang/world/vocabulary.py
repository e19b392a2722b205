"""Words a teacher may use as the name of a task (trigger words).

Random task sets (:mod:`imitlang.world.random_scenario`) and random trigger words
(``--trigger-words random``) draw from :data:`TRIGGER_VOCABULARY`: everyday
English words of one to three syllables, none of them among the
synthesizer's ordinary words (:data:`imitlang.speech.sources.ORDINARY_WORDS`),
which are the "other words" heard with tasks that no word triggers.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TRIGGER_VOCABULARY", "random_words"]

TRIGGER_VOCABULARY = (
    "flower", "triangle", "point", "circle", "square", "spiral", "wave", "loop", "star", "moon",
    "sun", "cloud", "rocket", "dragon", "pepper", "lemon", "carrot", "tomato", "potato", "banana",
    "castle", "bridge", "tunnel", "ladder", "hammer", "needle", "button", "ribbon", "pillow", "blossom",
    "feather", "pebble", "marble", "crystal", "thunder", "rainbow", "garlic", "onion", "peanut", "walnut",
    "turtle", "dolphin", "penguin", "giraffe", "zebra", "kitten", "puppy", "lizard", "spider", "beetle",
    "violin", "trumpet", "guitar", "piano", "drum", "whistle", "anchor", "compass", "lantern", "mirror",
    "wagon", "tractor", "engine", "saddle", "helmet", "jacket", "sandal", "mitten", "scarf", "basin",
    "forest", "meadow", "island", "desert", "valley", "canyon", "harbor", "orchard", "village", "market",
)
"""80 trigger words."""


def random_words(n: int, rng: np.random.Generator, vocabulary=TRIGGER_VOCABULARY) -> list[str]:
    """``n`` different words of the vocabulary, in random order."""
    if not 0 <= n <= len(vocabulary):
        raise ValueError(f"cannot draw {n} different words from a vocabulary of {len(vocabulary)}")
    return [vocabulary[i] for i in rng.choice(len(vocabulary), size=n, replace=False)]
