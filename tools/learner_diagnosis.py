"""The learner on random task sets without reproduction: grouping, framings, speech verdicts, selections.

Faster than ``imitlang sweep`` (no closed-loop reproduction), for finding where the learner goes wrong: per
cell (tasks, demonstrations per task, noise) the perfect groupings and the wrong framings, speech verdicts and
selections, and a JSON file of every wrong one. Environment variables override the default variant for an
experiment: ``EVIDENCE_CHANNELS`` (the region prior's, comma-separated, empty for none), ``SPEECH`` (oracle or
audio). Tasks 0 means paper2010 itself.

Run::

    python tools/learner_diagnosis.py 3,5,8 4,8 0.5,1,2 0 5 default out.json
    EVIDENCE_CHANNELS= python tools/learner_diagnosis.py 3,5,8 4,8 0.5,1,2 0 5 default out.json
"""
import collections
import itertools
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from imitlang.evaluation.dataset import make_demonstrations, make_scenes
from imitlang.evaluation.metrics import adjusted_rand_index
from imitlang.evaluation.setup import make_hearing
from imitlang.evaluation.scoring import majority_labels
from imitlang.evaluation.sweep import Run
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.numerics.seeds import SeedStreams


def one(args):
    T, D, noise, seed, variant = args
    import os
    speech = os.environ.get("SPEECH", "oracle")
    if T == 0:
        from imitlang.world.scenario import load_scenario
        sc = load_scenario("paper2010")
    else:
        sc = Run(T, D, noise, variant, speech, seed).scenario()
    h = make_hearing(sc, speech)
    st = SeedStreams.from_seed(seed)
    demos, plan = make_demonstrations(sc, h, st)
    truth = [t.name for t in plan]
    import dataclasses
    import os
    cfg = learner_config(variant)
    ev = os.environ.get("EVIDENCE_CHANNELS")
    if ev is not None:
        cfg = dataclasses.replace(cfg, region_prior=dataclasses.replace(cfg.region_prior, evidence_channels=tuple(c for c in ev.split(",") if c)))
    L = Learner(cfg, st.learner)
    for d in demos: L.add_demonstration(d)
    res = L.learn()
    ari = adjusted_rand_index(truth, res.labels)
    found = majority_labels(res.labels, truth, res.n_tasks)
    kinds = {t.name: ("word" if t.trigger_word else "hand" if t.hand_start else "object") for t in sc.tasks}
    T = len(sc.tasks)
    out = {"T": T, "D": D, "noise": noise, "seed": seed, "ari": ari, "n": res.n_tasks, "perfect": ari == 1 and res.n_tasks == T,
           "framing_bad": [], "verdict_bad": [], "sel_bad": [], "groups": []}
    if not out["perfect"]:
        for k in range(res.n_tasks):
            out["groups"].append(sorted(collections.Counter(truth[i] for i in np.flatnonzero(res.labels == k)).items()))
    for t in sc.tasks:
        members = [int(res.labels[i]) for i, n in enumerate(truth) if n == t.name]
        f = max(set(members), key=members.count)
        if L.tasks[f].framing.name != t.frame: out["framing_bad"].append((t.name, t.shape, t.frame, t.open))
        if L.tasks[f].speech_triggers != (t.trigger_word is not None):
            out["verdict_bad"].append((t.name, kinds[t.name], round(L.tasks[f].speech_relevance, 2)))
    out["scenes"] = 0
    for scene in make_scenes(sc, h, st):
        out["scenes"] += 1
        s = L.select(scene.context)
        if found[s.task] != scene.task.name:
            out["sel_bad"].append((scene.task.name, kinds[scene.task.name], found[s.task], kinds.get(found[s.task])))
    return out

if __name__ == "__main__":
    Ts = [int(x) for x in sys.argv[1].split(",")]; Ds = [int(x) for x in sys.argv[2].split(",")]
    Ns = [float(x) for x in sys.argv[3].split(",")]; seeds = range(int(sys.argv[4]), int(sys.argv[5]))
    variant = sys.argv[6] if len(sys.argv) > 6 else "default"
    jobs = list(itertools.product(Ts, Ds, Ns, seeds, [variant]))
    t0 = time.time()
    with ProcessPoolExecutor(2) as pool:
        results = list(pool.map(one, jobs))
    n = len(results)
    perfect = sum(r["perfect"] for r in results)
    tasks = sum(r["T"] for r in results)
    fb = sum(len(r["framing_bad"]) for r in results); vb = sum(len(r["verdict_bad"]) for r in results)
    scenes = sum(r["scenes"] for r in results); sb = sum(len(r["sel_bad"]) for r in results)
    print(f"{n} sets in {time.time()-t0:.0f}s: perfect {perfect}/{n}; framing wrong {fb}/{tasks}; verdict wrong {vb}/{tasks}; selection wrong {sb}/{scenes}")
    cells = collections.defaultdict(list)
    for r in results: cells[(r["T"], r["D"], r["noise"])].append(r)
    for c, rs in sorted(cells.items()):
        print(c, "perfect", sum(r["perfect"] for r in rs), "/", len(rs), "framing bad", sum(len(r["framing_bad"]) for r in rs),
              "verdict bad", sum(len(r["verdict_bad"]) for r in rs), "sel bad", sum(len(r["sel_bad"]) for r in rs))
    json.dump(results, open(sys.argv[7] if len(sys.argv) > 7 else "/tmp/diag.json", "w"), default=str)
