"""Random task sets: scenarios drawn from a seed, valid by construction.

A random task set is a scenario of ``n_tasks`` tasks of the paper's kind
(section III-A): each a shape (circle, square, triangle, pentagon or
figure-eight, cyclic or an open stroke), a size, a centre, a frame
(absolute or relative to the object) and a direction, and one trigger:

* a word (``trigger_word``, drawn from :data:`imitlang.world.vocabulary.TRIGGER_VOCABULARY`),
  the object then lying in the set's common object region;
* where the object is (``object_region``, a box of its own);
* where the hand starts (``hand_start``, a box of its own), the paper's
  "sometimes on the initial position of its own hand".

What the learner must find is then in the demonstrations and nowhere else:

* regions that trigger different tasks do not overlap: every object region
  of its own is disjoint from the others and from the common one, every hand
  region of its own from the others and from the scenario's hand region;
* trigger words are all different, and a set has no word task or at least
  two: a single word task would be the only one in the common object
  region with the common hand start, so that the scene alone would trigger
  it and nothing would show that the word does;
* any two tasks are different motor primitives: a different shape, frame,
  direction or kind of trace, or else centres at least one shape size (the
  larger diameter) apart or sizes at least a factor of two apart.

:func:`problems` checks these rules for any scenario; :func:`random_scenario`
draws until they hold. A set with W trigger words gets W speech prototypes
(II-A: one per word the interactant uses), at least two, since the softmax
similarity to a single prototype is always 1.
"""

from __future__ import annotations

import numpy as np

from .scenario import DemonstratorNoise, Region, Scenario, SpeechSpec, TaskSpec
from .shapes import SHAPES, shape_scale
from .vocabulary import random_words

__all__ = ["TABLE", "HAND_START", "COMMON_OBJECT_REGION", "MAX_TASKS", "random_scenario", "problems"]

#: The table: x from -2.4 to 2.4, y from -1.6 to 2.4.
TABLE = Region(x=(-2.4, 2.4), y=(-1.6, 2.4))
#: Where the hand starts for tasks that the hand does not trigger (the paper's).
HAND_START = Region(x=(-0.25, 0.25), y=(-1.5, -1.25))
#: Where the object lies for tasks that the object does not trigger (the paper's, for its word tasks).
COMMON_OBJECT_REGION = Region(x=(-1.0, 1.0), y=(1.0, 2.0))

#: Sizes (the shape's own size parameter) drawn uniformly from these ranges.
SIZES = {"circle": (0.3, 0.7), "square": (0.6, 1.4), "triangle": (0.8, 1.6), "pentagon": (0.45, 0.9),
         "figure_eight": (0.55, 1.0)}
#: Chance of each trigger kind, and of an open stroke.
TRIGGER_KINDS = {"word": 0.5, "object": 0.3, "hand": 0.2}
#: Most tasks of a set: the drawing of motor primitives unlike all the others slows as the square of the count, and
#: the table holds only so many regions; a set far beyond what a learner is checked on is refused, not drawn.
MAX_TASKS = 100
OPEN_CHANCE = 0.25
OBJECT_BOX = (0.75, 0.75)
HAND_BOX = (0.5, 0.25)
_GAP = 0.1  # between two regions that must not overlap


def _overlap(a: Region, b: Region, gap: float = 0.0) -> bool:
    return (a.x[0] < b.x[1] + gap and b.x[0] < a.x[1] + gap and a.y[0] < b.y[1] + gap and b.y[0] < a.y[1] + gap)


def _box(rng: np.random.Generator, size: tuple[float, float], within: Region) -> Region:
    x0 = rng.uniform(within.x[0], within.x[1] - size[0])
    y0 = rng.uniform(within.y[0], within.y[1] - size[1])
    return Region(x=(round(x0, 3), round(x0 + size[0], 3)), y=(round(y0, 3), round(y0 + size[1], 3)))


def _free_box(rng, size, within, taken: list[Region], tries: int = 200) -> Region | None:
    for _ in range(tries):
        box = _box(rng, size, within)
        if not any(_overlap(box, other, _GAP) for other in taken):
            return box
    return None


def _extent(shape: str, size: float) -> float:
    """Radius of the smallest disc round the centre holding the shape."""
    if shape == "square":
        return size / np.sqrt(2)
    if shape == "figure_eight":
        return size
    return shape_scale(shape, size)


def _same_primitive(a: TaskSpec, b: TaskSpec) -> bool:
    """Whether two tasks would be one motor primitive (the module docstring's rule)."""
    if (a.shape, a.frame, a.direction, a.open) != (b.shape, b.frame, b.direction, b.open):
        return False
    apart = np.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1])
    diameter = 2 * max(shape_scale(a.shape, a.size), shape_scale(b.shape, b.size))
    return apart < diameter and max(a.size, b.size) < 2 * min(a.size, b.size)


def problems(scenario: Scenario) -> list[str]:
    """What breaks the rules of a task set (module docstring); empty when it is sound."""
    found = []
    tasks = scenario.tasks
    words = [t.trigger_word for t in tasks if t.trigger_word is not None]
    if len(set(words)) < len(words):
        found.append(f"trigger words repeat: {words}")
    if len(words) == 1:
        found.append("a single word task: the scene alone would trigger it")
    own_objects = [t for t in tasks if t.trigger_word is None and t.hand_start is None]
    own_hands = [t for t in tasks if t.hand_start is not None]
    common = [t.object_region for t in tasks if t not in own_objects]
    for i, a in enumerate(own_objects):
        for b in own_objects[i + 1:]:
            if _overlap(a.object_region, b.object_region):
                found.append(f"object regions of {a.name} and {b.name} overlap")
        if any(_overlap(a.object_region, c) for c in common):
            found.append(f"object region of {a.name} overlaps the object region of another trigger")
    for i, a in enumerate(own_hands):
        if _overlap(a.hand_start, scenario.hand_start):
            found.append(f"hand region of {a.name} overlaps the scenario's hand region")
        for b in own_hands[i + 1:]:
            if _overlap(a.hand_start, b.hand_start):
                found.append(f"hand regions of {a.name} and {b.name} overlap")
    for i, a in enumerate(tasks):
        for b in tasks[i + 1:]:
            if _same_primitive(a, b):
                found.append(f"tasks {a.name} and {b.name} are the same motor primitive")
    return found


def _draw_task(rng: np.random.Generator, name: str, kind: str, object_region: Region, hand_start: Region | None,
               demonstrations: int) -> TaskSpec:
    shape = SHAPES[int(rng.integers(len(SHAPES)))]
    size = round(float(rng.uniform(*SIZES[shape])), 3)
    frame = "object" if rng.random() < 0.5 else "absolute"
    if frame == "object":  # round the object, off it by up to half the shape's extent
        angle, r = rng.uniform(0, 2 * np.pi), rng.uniform(0, 0.5 * _extent(shape, size))
        center = (round(r * np.cos(angle), 3), round(r * np.sin(angle), 3))
    else:  # anywhere the whole shape stays on the table
        e = _extent(shape, size)
        center = (round(float(rng.uniform(TABLE.x[0] + e, TABLE.x[1] - e)), 3),
                  round(float(rng.uniform(TABLE.y[0] + e, TABLE.y[1] - e)), 3))
    is_open = bool(rng.random() < OPEN_CHANCE)
    return TaskSpec(name=name, shape=shape, size=size, center=center, frame=frame,
                    direction="ccw" if rng.random() < 0.5 else "cw", open=is_open,
                    extent=round(float(rng.uniform(0.6, 0.85)), 3) if is_open else 0.75,
                    trigger_word=None, object_region=object_region, hand_start=hand_start,
                    demonstrations=demonstrations)


def random_scenario(
    n_tasks: int,
    rng: np.random.Generator,
    demos_per_task: int = 4,
    noise: float = 1.0,
    name: str | None = None,
    scenes_per_task: int = 4,
) -> Scenario:
    """A random task set (module docstring) of ``n_tasks`` tasks.

    Parameters
    ----------
    n_tasks : int
    rng : numpy.random.Generator
    demos_per_task : int
    noise : float
        Every noise of the simulated demonstrator times this
        (:meth:`~imitlang.world.scenario.DemonstratorNoise.scaled`).
    name : str, optional
    scenes_per_task : int
        Reproduction scenes per task.

    Returns
    -------
    scenario : Scenario
        With no :func:`problems`.
    """
    if not 1 <= n_tasks <= MAX_TASKS:
        raise ValueError(f"a task set has 1 to {MAX_TASKS} tasks, not {n_tasks} (--tasks)")
    names, chances = list(TRIGGER_KINDS), np.array(list(TRIGGER_KINDS.values()))
    kinds = [names[int(rng.choice(len(names), p=chances))] for _ in range(n_tasks)]
    if kinds.count("word") == 1:  # one word task alone: a second one, or (a single task) none
        other = next((i for i, k in enumerate(kinds) if k != "word"), None)
        kinds[kinds.index("word") if other is None else other] = "word" if other is not None else "object"
    taken_objects, taken_hands = [COMMON_OBJECT_REGION], [HAND_START]
    tasks: list[TaskSpec] = []
    for i, kind in enumerate(kinds):
        object_region, hand_start = COMMON_OBJECT_REGION, None
        if kind == "object":
            box = _free_box(rng, OBJECT_BOX, Region(x=TABLE.x, y=(-1.25, TABLE.y[1])), taken_objects)
            kind, object_region = ("object", box) if box is not None else ("word", COMMON_OBJECT_REGION)
        if kind == "hand":
            box = _free_box(rng, HAND_BOX, TABLE, taken_hands)
            kind, hand_start = ("hand", box) if box is not None else ("word", None)
        for _ in range(1000):
            task = _draw_task(rng, f"t{i}", kind, object_region, hand_start, demos_per_task)
            if not any(_same_primitive(task, other) for other in tasks):
                break
        else:
            raise ValueError(f"no motor primitive unlike the {len(tasks)} others found for task {i}: fewer tasks "
                             "(--tasks)")
        taken_objects += [object_region] if kind == "object" else []
        taken_hands += [hand_start] if kind == "hand" else []
        tasks.append(task)
    word_tasks = [i for i, t in enumerate(tasks) if t.trigger_word is None and t.hand_start is None
                  and t.object_region == COMMON_OBJECT_REGION]
    for i, word in zip(word_tasks, random_words(len(word_tasks), rng)):
        tasks[i] = tasks[i].model_copy(update={"trigger_word": word})
    scenario = Scenario(
        name=name or f"random-{n_tasks}x{demos_per_task}",
        description=(f"{n_tasks} random tasks ({len(word_tasks)} triggered by a word), "
                     f"{demos_per_task} demonstrations each, noise x{noise:g} (imitlang scenario random)"),
        hand_start=HAND_START, tasks=tasks, noise=DemonstratorNoise().scaled(noise),
        speech=SpeechSpec(prototypes=max(len(word_tasks), 2)),
        reproduction_scenes_per_task=scenes_per_task, reproduction_ticks=600)
    found = problems(scenario)
    if found:  # the drawing above makes none; a failure here is a bug
        raise RuntimeError(f"random task set breaks its own rules: {found}")
    return scenario
