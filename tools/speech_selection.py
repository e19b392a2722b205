"""Selection by speech, candidate against candidate, without the reproductions (issue 23).

Each run is taught exactly as ``imitlang evaluate`` teaches it (the same demonstrations, sounds and scenes for a
seed) and each scene's task is selected; the robot is not run, so a whole grid takes a minute or two. Printed: per
candidate, the selection rate pooled over the runs and in the worst cell, the speech verdicts right, and the runs
grouped perfectly.

Candidates (every one groups and takes its speech verdicts from the environment's speech vector first):

* ``environment``: selection with the environment's speech vector alone (the default before ``task_sounds``);
* ``task-sounds``: the default (``learning.task_sounds``): a second speech channel, each sound's similarity to
  every found task's own demonstration sounds (nearest member), the verdicts kept;
* ``replace-nn1`` / ``replace-nn2``: that vector *instead of* the environment's, the verdicts taken again on it
  (nearest member; mean of the two nearest);
* ``replace-dba``: the same with one prototype per task, the DTW barycentre of its sounds (DBA);
* ``replace-triggered``: the same with one class per task speech triggers and one for all the others;
* ``concat-verdicts``: both vectors as one speech channel, the verdicts taken again on it;
* ``concat-one-channel``: both vectors as one speech channel, the verdicts kept.

``--trigger-words`` runs one cell of every speaker of ``--speech-dir`` instead of the grid; ``--soften M`` divides
the task-sound dissimilarities by M (a softer second channel); ``--prototypes K`` sets the environment's k.

Run::

    python tools/speech_selection.py --speech-dir ../shared/data/fsdd/recordings --seeds 5-9
    python tools/speech_selection.py --speech-dir ../shared/data/fsdd/recordings --trigger-words 1,5,9 --seeds 0-59
    python tools/speech_selection.py --random-sets 3,5,8 --seeds 0-9     # synthesizer speech, random task sets
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from imitlang.cli import build_parser
from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.experiment import arrival_order
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.options import parse_seeds
from imitlang.evaluation.roles import Lesson, LocalLearner
from imitlang.evaluation.scoring import majority_labels, score_tasks
from imitlang.learning.demonstration import CONTEXT_CHANNELS, SPEECH_DIMS
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.learning.sharing import fit_shared_regions, with_background_channel
from imitlang.learning.task_sounds import task_sound_vectors
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.dtw import dtw_barycenter, dtw_to_many, pairwise_dtw
from imitlang.speech.hearing import DemonstrationSounds

CANDIDATES = ("environment", "task-sounds", "replace-nn1", "replace-nn2", "replace-dba", "replace-triggered",
              "concat-verdicts", "concat-one-channel")
TRIPLES = ("1,5,9", "2,6,8", "0,3,7", "4,7,9", "3,5,6")


def _mean_nearest(d, labels, n_tasks, n_near, leave=None):
    """softmax(-mean of the n_near smallest dissimilarities to each task's members), rows of d (the library's
    ``task_sound_vectors`` for the nearest member alone)."""
    if n_near == 1:
        return task_sound_vectors(d, labels, n_tasks, leave_own=bool(leave))
    d = np.array(d, float)
    if leave is not None:
        np.fill_diagonal(d, np.inf)
    near = np.full((len(d), n_tasks), np.inf)
    for t in range(n_tasks):
        part = np.sort(d[:, labels == t], axis=1)[:, :n_near]
        ok = np.isfinite(part).any(axis=1)
        near[ok, t] = np.nanmean(np.where(np.isfinite(part[ok]), part[ok], np.nan), axis=1)
    z = -near - np.max(-near, axis=1, keepdims=True)
    e = np.exp(z)
    return np.maximum(e / e.sum(axis=1, keepdims=True), 1e-6)


def _barycentre_vectors(refs, sounds_traj, labels, n_tasks, unit, own=False):
    """softmax(-DTW to each task's DBA barycentre); a demonstration's own sound left out of its task's."""
    def prototypes(leave=None):
        out = []
        for t in range(n_tasks):
            idx = [i for i in np.flatnonzero(labels == t) if i != leave] or list(np.flatnonzero(labels == t))
            traj = [refs[i] for i in idx]
            medoid = int(np.argmin(pairwise_dtw(traj).sum(axis=1))) if len(traj) > 1 else 0
            out.append(dtw_barycenter(traj, traj[medoid], 3))
        return out
    shared = None if own else prototypes()
    rows = []
    for i, x in enumerate(sounds_traj):
        z = -dtw_to_many(x, prototypes(i) if own else shared) / unit
        e = np.exp(z - z.max())
        rows.append(np.maximum(e / e.sum(), 1e-6))
    return np.array(rows)


def _relearn(config, seed, lesson, speech, grouping):
    learner = Learner(config, SeedStreams.from_seed(seed).learner, seed)
    for d, s in zip(lesson.demonstrations, speech):
        learner.add_demonstration(dataclasses.replace(d, speech=s))
    learner.learn(grouper=lambda demos, cfg, rng: grouping)
    return learner


def run(candidate, scenario, config, hearing, seed):
    """(selections right, scenes, speech verdicts right, tasks, grouped perfectly) of one run."""
    streams = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(scenario, hearing, streams)
    scenes = make_scenes(scenario, hearing, streams)
    order = arrival_order(seed, len(demos), False)
    heard = [hearing.demonstration_sounds[i] for i in order]
    lesson = Lesson(seed, dataclasses.replace(config, task_sounds=candidate == "task-sounds"),
                    [demos[i] for i in order], heard, len(scenes), False)
    truth = [plan[i].name for i in order]
    local = LocalLearner(None, None, hearing)
    found = local.learn(lesson)
    labels, n = found.labels, found.n_tasks
    tasks, select = local.learner.tasks, (lambda s: local.select(s).task)
    if candidate not in ("environment", "task-sounds"):
        sounds = DemonstrationSounds(hearing.encoder, heard)
        own = sounds.among_themselves()
        scene_d = np.array([sounds.to(s.sound) for s in scenes])
        if candidate == "replace-dba":
            unit = hearing.encoder.temperature * hearing.encoder.scale_
            demo_v = _barycentre_vectors(sounds.references, sounds.references, labels, n, unit, own=True)
            scene_v = _barycentre_vectors(sounds.references, [hearing.encoder.trajectory(s.sound) for s in scenes],
                                          labels, n, unit)
        else:
            n_near = 2 if candidate == "replace-nn2" else 1
            classes, n_classes = labels, n
            if candidate == "replace-triggered":
                triggers = np.array([t.speech_triggers for t in tasks])
                if triggers.any() and not triggers.all():
                    index = np.where(triggers, np.cumsum(triggers) - 1, triggers.sum())
                    classes, n_classes = index[labels], int(triggers.sum()) + 1
            demo_v = _mean_nearest(own, classes, n_classes, n_near, leave=True)
            scene_v = _mean_nearest(scene_d, classes, n_classes, n_near)
        env_demo = [d.speech for d in lesson.demonstrations]
        if candidate.startswith("concat"):
            demo_v = np.hstack([env_demo, demo_v])
            scene_v = np.hstack([[s.speech for s in scenes], scene_v])
        relearned = _relearn(lesson.config, seed, lesson, demo_v, local.learner.grouping)
        if candidate == "concat-one-channel":
            triggers = np.array([t.speech_triggers for t in tasks])
            contexts = np.array([d.context for d in relearned.demonstrations])
            regions = fit_shared_regions(contexts, labels, n, CONTEXT_CHANNELS, config.region_prior)
            if not triggers.all():
                regions = with_background_channel(regions, contexts, labels, "speech", SPEECH_DIMS,
                                                  np.flatnonzero(~triggers), config.region_prior)
            relearned.regions = regions
        else:
            tasks = relearned.tasks
        chosen = {id(s): relearned.select(dataclasses.replace(s, speech=v).context).task
                  for s, v in zip(scenes, scene_v)}
        select = lambda s: chosen[id(s)]  # noqa: E731
    found_as = majority_labels(labels, truth, n)
    right = sum(found_as[select(s)] == s.task.name for s in scenes)
    _, _, speech_right = score_tasks(scenario, truth, labels, [t.framing.name for t in tasks],
                                     [t.speech_triggers for t in tasks], [t.speech_relevance for t in tasks])
    return np.array([right, len(scenes), speech_right, len(scenario.tasks),
                     adjusted_rand_index(truth, labels) > 0.999], float)


def _cell(job):
    candidate, cell, seeds, speech_dir, soften, prototypes = job
    if soften != 1.0:
        among, to = DemonstrationSounds.among_themselves, DemonstrationSounds.to
        DemonstrationSounds.among_themselves = lambda self: among(self) / soften
        DemonstrationSounds.to = lambda self, sound: to(self, sound) / soften
    from imitlang.evaluation.setup import experiment_setup, make_hearing
    from imitlang.evaluation.sweep import Run

    runs = []
    for seed in seeds:
        if speech_dir:
            pair, words = cell
            speakers = ["--speakers", ",".join(pair)] if pair else []
            args = build_parser().parse_args(["evaluate", "--speech-dir", speech_dir, *speakers,
                                              "--trigger-words", words, "--seeds", str(seed)])
            scenario, config, hearing = experiment_setup(args, seed)
        else:
            scenario = Run(cell, 4, 1.0, "default", "audio", seed).scenario()
            config, hearing = learner_config("default"), make_hearing(scenario, "audio")
        if prototypes:
            hearing.k = prototypes
        runs.append(run(candidate, scenario, config, hearing, seed))
    return candidate, cell, runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speech-dir", default=None, help="the speakers' grid of this folder (FSDD's layout)")
    parser.add_argument("--random-sets", default=None, help="instead: random task sets of these sizes, synthesizer")
    parser.add_argument("--seeds", type=parse_seeds, default=parse_seeds("5-9"))
    parser.add_argument("--candidates", default=",".join(CANDIDATES))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--trigger-words", default=None, help="with --speech-dir: one cell, every speaker, these words")
    parser.add_argument("--soften", type=float, default=1.0, help="task-sound dissimilarities divided by this")
    parser.add_argument("--prototypes", type=int, default=None, help="the environment's k instead of the scenario's")
    args = parser.parse_args()
    candidates = args.candidates.split(",")
    unknown = [c for c in candidates if c not in CANDIDATES]
    if unknown:
        parser.error(f"--candidates: unknown {unknown}; known: {', '.join(CANDIDATES)}")
    if bool(args.speech_dir) == bool(args.random_sets):
        parser.error("give one of --speech-dir and --random-sets")
    if args.speech_dir:
        from imitlang.speech.sources import WavDirectorySource

        speakers = WavDirectorySource(args.speech_dir, check=False).speakers()
        if args.trigger_words:
            jobs = [(c, ((), args.trigger_words), [s], args.speech_dir, args.soften, args.prototypes)
                    for c in candidates for s in args.seeds]
        else:
            cells = list(itertools.product(itertools.combinations(speakers, 2), TRIPLES))
            # one job per cell and seed group: a grid of 30 cells keeps both workers busy
            jobs = [(c, cell, args.seeds, args.speech_dir, args.soften, args.prototypes)
                    for c in candidates for cell in cells]
    else:
        cells = [int(t) for t in args.random_sets.split(",")]
        jobs = [(c, cell, [s], None, args.soften, args.prototypes)
                for c in candidates for cell in cells for s in args.seeds]
    totals: dict = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for candidate, cell, runs in pool.map(_cell, jobs):
            totals.setdefault(candidate, {}).setdefault(cell, []).extend(runs)
    print("| candidate | selection, pooled | in the runs grouped perfectly | worst cell | speech verdicts right | "
          "grouped perfectly |\n|---|---|---|---|---|---|")
    for candidate in candidates:
        rows = {cell: np.array(runs) for cell, runs in totals[candidate].items()}
        every = np.concatenate(list(rows.values()))
        pooled, perfect = every.sum(axis=0), every[every[:, 4] == 1].sum(axis=0)
        worst_cell, worst = min(((c, r.sum(axis=0)) for c, r in rows.items()), key=lambda kv: kv[1][0] / kv[1][1])
        name = ("+".join(worst_cell[0]) or "every speaker") + " " + worst_cell[1] if args.speech_dir \
            else f"{worst_cell} tasks"
        print(f"| {candidate} | {pooled[0] / pooled[1]:.1%} | {perfect[0] / max(perfect[1], 1):.1%} | "
              f"{worst[0] / worst[1]:.1%} ({name}) | {pooled[2] / pooled[3]:.1%} | {int(pooled[4])}/{len(every)} |")


if __name__ == "__main__":
    main()
