"""The learner on random task sets without reproduction: grouping, framings, speech verdicts, selections.

Faster than ``imitlang sweep`` (no closed-loop reproduction), for finding where the learner goes wrong: per
cell (tasks, demonstrations per task, noise) the perfect groupings and the wrong framings, speech verdicts and
selections, and a JSON file of every set's outcome. ``--override`` replaces fields of the variant's
LearnerConfig (a JSON object; ``grouping`` and ``region_prior`` take objects of their own fields, framings by
name, e.g. ``'{"regions": "separate", "speech_background": false}'`` or
``'{"grouping": {"framings": ["absolute", "object", "both"]}}'``); ``--evidence-channels`` replaces the region prior's
(comma-separated; empty for none: the set scales of ``RegionPrior.channel_variance_scales``); ``--speech`` is
oracle (the default) or audio (the synthesizer, or the recordings of ``--speech-dir`` with ``--trigger-words``
and ``--prototype-speakers`` as for ``imitlang evaluate``; each variant with its own hearing). Tasks 0 means
paper2010 itself. ``--true-grouping`` hands the learner the true grouping (each task's framing then found as the
grouping finds it, :func:`imitlang.learning.grouping.task_framings`), so that the speech verdicts and selections are
measured without grouping errors; ``--split-task`` splits one task of that grouping (the task ``seed % T``) into two
halves, as a grouping that splits a task would. Besides the verdict of each true task (that of the found task
holding most of its members), the verdict of each found task is scored against the task most of its members
belong to. Seeds ``FIRST`` to ``STOP - 1``; two worker processes.

Run::

    python tools/learner_diagnosis.py 3,5,8 4,8 0.5,1,2 0 5 default out.json
    python tools/learner_diagnosis.py 3,5,8 4,8 0.5,1,2 0 5 default out.json --evidence-channels ''
    python tools/learner_diagnosis.py 0 4 1 0 40 default out.json --override '{"speech_background": false}'
    python tools/learner_diagnosis.py 3,5,8,12 4,8 0.5,1,2 0 10 default out.json --true-grouping
    python tools/learner_diagnosis.py 3,5,8,12 4,8 0.5,1,2 0 10 default out.json --true-grouping --split-task
    python tools/learner_diagnosis.py 0 4 1 0 60 default out.json --speech audio \
        --speech-dir ../shared/data/fsdd/recordings --trigger-words 1,5,9
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import itertools
import json
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.scoring import majority_labels
from imitlang.evaluation.setup import make_hearing
from imitlang.evaluation.sweep import Run
from imitlang.learning.framing import framings_by_name
from imitlang.learning.grouping import GroupingResult, policy_differences, task_framings
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.world.scenario import load_scenario


def learner_configuration(variant, overrides, evidence_channels):
    """The variant's LearnerConfig with the overrides (nested for ``grouping`` and ``region_prior``)."""
    config = learner_config(variant)
    overrides = dict(overrides)
    for nested in ("grouping", "region_prior"):
        if nested in overrides:
            fields = dict(overrides[nested])
            if "framings" in fields:
                fields["framings"] = framings_by_name(fields["framings"])
            overrides[nested] = dataclasses.replace(getattr(config, nested), **fields)
    if evidence_channels is not None:
        prior = overrides.get("region_prior", config.region_prior)
        overrides["region_prior"] = dataclasses.replace(prior, evidence_channels=evidence_channels)
    return dataclasses.replace(config, **overrides)


def true_grouper(labels):
    """A learner's ``grouper`` that returns the true grouping ``labels`` (one-hot memberships, no history)."""
    def grouper(demonstrations, config, rng):
        diff = policy_differences(demonstrations, config.framings, config.velocity_weight, config.compare_points)
        k = int(labels.max()) + 1
        memberships = np.eye(k)[labels]
        columns = np.arange(k)
        return GroupingResult(memberships, columns, labels, task_framings(memberships, diff, columns), diff, [])
    return grouper


def given_labels(truth, task_names, seed, split):
    """The true grouping as labels, with the task ``seed % T`` split into two halves when ``split``."""
    labels = np.array([task_names.index(name) for name in truth])
    if split:
        members = np.flatnonzero(labels == seed % len(task_names))
        labels[members[len(members) // 2:]] = len(task_names)
    return labels


def one(job):
    """Learn one set and score its framings, speech verdicts and selections."""
    n_tasks, per_task, noise, seed, variant, (speech, speech_dir, words, prototype_speakers), overrides, \
        evidence_channels, (given, split) = job
    if n_tasks == 0:
        scenario = load_scenario("paper2010")
    else:
        scenario = Run(n_tasks, per_task, noise, variant, speech, seed).scenario()
    if words:
        scenario = scenario.with_trigger_words(words)
    hearing = make_hearing(scenario, speech, speech_dir, prototype_speakers,
                           printed=learner_config(variant).hearing == "printed")
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    truth = [t.name for t in plan]
    learner = Learner(learner_configuration(variant, overrides, evidence_channels), streams.learner)
    for demo in demos:
        learner.add_demonstration(demo)
    names = [t.name for t in scenario.tasks]
    result = learner.learn(grouper=true_grouper(given_labels(truth, names, seed, split)) if given else None)
    ari = adjusted_rand_index(truth, result.labels)
    found = majority_labels(result.labels, truth, result.n_tasks)
    kinds = {t.name: ("word" if t.trigger_word else "hand" if t.hand_start else "object") for t in scenario.tasks}
    out = {"T": len(scenario.tasks), "D": per_task, "noise": noise, "seed": seed, "ari": ari, "n": result.n_tasks,
           "perfect": ari == 1 and result.n_tasks == len(scenario.tasks),
           "framing_bad": [], "verdict_bad": [], "found_verdict_bad": [], "sel_bad": [], "groups": []}
    if not out["perfect"]:
        for k in range(result.n_tasks):
            members = np.flatnonzero(result.labels == k)
            out["groups"].append(sorted(collections.Counter(truth[i] for i in members).items()))
    for task in scenario.tasks:
        members = [int(result.labels[i]) for i, name in enumerate(truth) if name == task.name]
        learned = learner.tasks[max(set(members), key=members.count)]
        if learned.framing.name != task.frame:
            out["framing_bad"].append((task.name, task.shape, task.frame, task.open))
        if learned.speech_triggers != (task.trigger_word is not None):
            out["verdict_bad"].append((task.name, kinds[task.name], round(learned.speech_relevance, 2)))
    by_name = {t.name: t for t in scenario.tasks}
    for learned in learner.tasks:
        task = by_name[found[learned.index]]
        if learned.speech_triggers != (task.trigger_word is not None):
            out["found_verdict_bad"].append((task.name, kinds[task.name], round(learned.speech_relevance, 2)))
    out["scenes"] = 0
    for scene in make_scenes(scenario, hearing, streams):
        out["scenes"] += 1
        selected = found[learner.select(scene.context).task]
        if selected != scene.task.name:
            out["sel_bad"].append((scene.task.name, kinds[scene.task.name], selected, kinds.get(selected)))
    return out


def numbers(kind):
    return lambda text: [kind(x) for x in text.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("tasks", type=numbers(int), help="numbers of tasks, e.g. 3,5,8 (0: paper2010)")
    parser.add_argument("demos", type=numbers(int), help="demonstrations per task, e.g. 4,8")
    parser.add_argument("noise", type=numbers(float), help="noise levels, e.g. 0.5,1,2")
    parser.add_argument("first_seed", type=int)
    parser.add_argument("stop_seed", type=int, help="one past the last seed")
    parser.add_argument("variant", nargs="?", default="default")
    parser.add_argument("out", nargs="?", default="learner_diagnosis.json", help="the JSON of every set")
    parser.add_argument("--evidence-channels", type=lambda s: tuple(c for c in s.split(",") if c), default=None)
    parser.add_argument("--speech", choices=["oracle", "audio"], default="oracle")
    parser.add_argument("--speech-dir", help="with --speech audio: the recordings, as for imitlang evaluate")
    parser.add_argument("--trigger-words", type=lambda s: s.split(","), help="comma-separated, for paper2010")
    parser.add_argument("--prototype-speakers", type=lambda s: s.split(","))
    parser.add_argument("--override", type=json.loads, default={}, help="JSON object of LearnerConfig fields")
    parser.add_argument("--true-grouping", action="store_true", help="give the learner the true grouping")
    parser.add_argument("--split-task", action="store_true",
                        help="with --true-grouping: one task (seed %% T) split into two halves")
    args = parser.parse_args()
    try:  # a bad field fails here, in one line, not in a worker
        learner_configuration(args.variant, args.override, args.evidence_channels)
    except (TypeError, ValueError) as exc:
        parser.error(f"--override: {exc}")
    hearing = (args.speech, args.speech_dir, args.trigger_words, args.prototype_speakers)
    if args.split_task and not args.true_grouping:
        parser.error("--split-task splits a task of the true grouping: it needs --true-grouping")
    jobs = [(*cell, args.variant, hearing, args.override, args.evidence_channels, (args.true_grouping, args.split_task))
            for cell in itertools.product(args.tasks, args.demos, args.noise, range(args.first_seed, args.stop_seed))]
    start = time.time()
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(one, jobs))

    def wrong(rs, key):
        return sum(len(r[key]) for r in rs)

    print(f"{len(results)} sets in {time.time() - start:.0f} s: perfect {sum(r['perfect'] for r in results)}"
          f"/{len(results)}; framing wrong {wrong(results, 'framing_bad')}/{sum(r['T'] for r in results)}; "
          f"verdict wrong {wrong(results, 'verdict_bad')}/{sum(r['T'] for r in results)} "
          f"(of found tasks {wrong(results, 'found_verdict_bad')}/{sum(r['n'] for r in results)}); "
          f"selection wrong {wrong(results, 'sel_bad')}/{sum(r['scenes'] for r in results)}")
    cells = collections.defaultdict(list)
    for r in results:
        cells[(r["T"], r["D"], r["noise"])].append(r)
    for cell, rs in sorted(cells.items()):
        print(cell, "perfect", sum(r["perfect"] for r in rs), "/", len(rs), "framing bad", wrong(rs, "framing_bad"),
              "verdict bad", wrong(rs, "verdict_bad"), "sel bad", wrong(rs, "sel_bad"))
    with open(args.out, "w") as f:
        json.dump(results, f, default=str)


if __name__ == "__main__":
    main()
