"""``imitlang bench``: the speeds that matter, measured against the peers in the same run.

Every number is a median over repetitions after a warm-up, on this machine,
in milliseconds unless its name says otherwise; nothing is asserted (the
targets are in ``docs/benchmarks.md``). The peers are ``gmr`` (Fabisch)
for the local GMM fit and regression and ``dtaidistance`` (C) for DTW;
they come with the ``bench`` and ``dev`` extras.

- ``grouping_paper2010_ms``: :func:`imitlang.learning.grouping.group` (50 steps) on
  paper2010's 20 demonstrations, seed 0, default variant;
- ``grouping_scaling``: one row per data set and size, D = 20, 100, 400 and
  2,000 (``--quick``: up to 400) demonstrations of two sets, paper2010's tasks
  (D / 5 each) and one random 12-task set
  (:func:`imitlang.world.random_scenario.random_scenario`, noise 1, the same
  tasks at every size, about D / 12 each): ``pairs``, ``candidates_ms`` and
  ``differences_ms``, the candidate pairs
  (:func:`imitlang.learning.candidates.candidate_pairs`) and their policy
  differences (:func:`imitlang.learning.grouping.pair_differences`),
  ``memory_bytes`` what they hold (``dense_memory_bytes``: the full matrix
  instead), and ``ms`` and ``ari``, the whole grouping of the default variant
  (:meth:`imitlang.learning.multitask_learner.Learner.learn`, whatever grouping
  the variant has) and its adjusted Rand index against the true tasks. The
  whole grouping runs up to 100 demonstrations, and above when its time
  extrapolated from the sizes before (the fitted exponent; D^3 from one
  size) is within :data:`GROUPING_BUDGET_S` (``--quick``:
  :data:`QUICK_GROUPING_BUDGET_S`); otherwise ``ms`` and ``ari`` are None and
  ``predicted_s`` says why.
  ``grouping_exponent`` is the slope of log time against log D of the whole
  grouping on paper2010's tasks (``grouping_exponents`` of each set;
  ``pairs_exponents``, of the candidate pairs and their differences above
  100 demonstrations, where they are not every pair);
- ``incremental_add_ms`` against ``grouping_ms``: one arrival after 100
  demonstrations (:func:`imitlang.learning.grouping.regroup`) against grouping the
  101 from scratch; ``pairs_add_ms`` against ``pairs_scratch_ms``: the same
  arrival's candidate pairs and differences
  (:class:`imitlang.learning.candidates.CandidateGraph`,
  :func:`imitlang.learning.grouping.extend_pair_differences`) against those of
  the 101 from scratch;
- ``ilogmr_tick_ms``: one ILO-GMR control step at states of the
  demonstrations (N nearest samples, EM for M Gaussians, GMR);
- ``local_fit_ms``, ``local_fit_vs_gmr_speedup`` and
  ``local_fit_vs_gmr_error_ratio``: local data sets as ILO-GMR builds them
  (the N samples of a task nearest a state of one of its demonstrations,
  that demonstration left out), fitted with M = 2 and regressed at the
  state by ours and by ``gmr`` (``GMM.from_samples`` + ``predict``); the
  error is the distance of the predicted output to the left-out
  demonstration's true output there, and the ratio is ours over ``gmr``'s;
- ``dtw_pair_ms`` and ``dtw_vs_dtaidistance_ratio``: two recorded
  utterances' trajectories exactly as the encoder builds them
  (recorded-speech settings; the Free Spoken Digit Dataset beside the
  repository when it is there, synthesized utterances otherwise, named in
  ``speech_utterances``), :func:`imitlang.speech.dtw.dtw_distance` and
  ``dtaidistance.dtw_ndim.distance_fast`` on the same arrays (a ratio above
  1: ours is slower; dtaidistance's step pattern differs, so only the time
  is compared);
- ``speech_encode_ms``: one utterance, recorded-speech settings, the
  default encoder (MFCC and PLP cepstra, DTW to the k prototypes);
- ``speech_seed_s``: the whole hearing of one paper2010 seed (the environment, the prototypes, every
  demonstration's and scene's utterance; recorded words 1, 5, 9 as for ``speech_encode_ms``, named in
  ``speech_seed_utterances``): making the seed's demonstrations and scenes with that hearing, less with the
  oracle's;
- ``evaluate_seed_s``: one paper2010 seed in a fresh worker process (as
  ``evaluate``'s and ``sweep``'s are, not this one, grown by the numbers
  before) after a warm-up seed, synthesizer speech (hearing, grouping, 20 reproductions), its sounds
  in the cache of synthesized sounds (:mod:`imitlang.speech.synth_cache`);
  ``evaluate_seed_cold_s``, the same seed the first time, none of its sounds
  there;
- ``run_seed0_s``: ``imitlang run --seed 0`` from the command to its exit,
  processes included (not with ``--quick``), and ``run_seed0_phases_s``
  its parts (:data:`RUN_PHASES`).
"""

from __future__ import annotations

import json
import multiprocessing
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from importlib.metadata import version
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from imitlang.learning.candidates import ALL_PAIRS_UP_TO, CandidateGraph, candidate_pairs
from imitlang.learning.gmm import fit_gmm
from imitlang.learning.gmr import regress
from imitlang.learning.grouping import extend_pair_differences, group, pair_differences, regroup
from imitlang.learning.multitask_learner import Learner, learner_config
from imitlang.numerics.seeds import SeedStreams
from imitlang.speech.dtw import dtw_distance
from imitlang.speech.hearing import AudioHearing, DemonstrationSounds
from imitlang.speech.prototypes import SpeechEncoder
from imitlang.speech.sources import WavDirectorySource, make_source
from imitlang.world.random_scenario import random_scenario
from imitlang.world.scenario import load_scenario

from .dataset import make_demonstrations, make_scenes
from .experiment import run_seed
from .metrics import adjusted_rand_index
from .oracle import OracleHearing
from .setup import make_hearing

__all__ = ["run_bench", "median_ms", "SCALING_DEMOS", "QUICK_SCALING_DEMOS", "GROUPING_BUDGET_S",
           "QUICK_GROUPING_BUDGET_S", "scaling_sets", "bench_scaling"]

SCALING_DEMOS = (20, 100, 400, 2000)
QUICK_SCALING_DEMOS = (20, 100, 400)
#: ``--tiny``: every key and the plot, nothing worth timing (a size above ALL_PAIRS_UP_TO for the sparse graph).
TINY_SCALING_DEMOS = (20, 60, 130)
#: The longest whole grouping of one size the bench starts, in seconds, as extrapolated from the sizes before.
GROUPING_BUDGET_S = 400.0
QUICK_GROUPING_BUDGET_S = 30.0
TINY_GROUPING_BUDGET_S = 5.0


def median_ms(fn, repeat: int, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in milliseconds, after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def _paper2010(per_task: int | None = None):
    scenario = load_scenario("paper2010")
    if per_task is None:
        return scenario
    return scenario.model_copy(update={"tasks": [t.model_copy(update={"demonstrations": per_task})
                                                 for t in scenario.tasks]})


def _demonstrations(scenario, seed: int = 0):
    return make_demonstrations(scenario, OracleHearing(scenario.trigger_words), SeedStreams.from_seed(seed))


def bench_grouping(repeat: int) -> dict:
    """:func:`imitlang.learning.grouping.group` (50 steps) on paper2010's 20 demonstrations."""
    config = learner_config("default").grouping
    demos, _ = _demonstrations(_paper2010())
    return {"grouping_paper2010_ms": median_ms(lambda: group(demos, config, np.random.default_rng(0)), repeat)}


def scaling_sets(seed: int = 0) -> dict:
    """The data sets of the scaling rows: ``name -> (D -> scenario)``, equal numbers of demonstrations per task."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 12]))
    random12 = random_scenario(12, rng, 1, 1.0, name="random-12")

    def sized(scenario, d):
        per_task = max(int(round(d / len(scenario.tasks))), 1)
        return scenario.model_copy(update={"tasks": [t.model_copy(update={"demonstrations": per_task})
                                                     for t in scenario.tasks]})

    paper = _paper2010()
    return {"paper2010": lambda d: sized(paper, d), "random12": lambda d: sized(random12, d)}


def _slope(rows: list[dict], key) -> float | None:
    """Slope of log ``key(row)`` against log D over the rows, None below two."""
    if len(rows) < 2:
        return None
    return float(np.polyfit(np.log([r["demos"] for r in rows]), np.log([key(r) for r in rows]), 1)[0])


def _predicted_ms(measured: list[dict], demos: int) -> float:
    """The whole grouping's time at ``demos``, extrapolated from the sizes measured (0 with none)."""
    if not measured:
        return 0.0
    slope = _slope(measured, lambda r: r["ms"])
    return measured[-1]["ms"] * (demos / measured[-1]["demos"]) ** (3.0 if slope is None else max(slope, 1.0))


def bench_scaling(sizes: tuple[int, ...], budget_s: float, progress, seed: int = 0) -> dict:
    """The candidate pairs, their policy differences and the whole grouping, at each size of each set."""
    config = learner_config("default")
    grouping = config.grouping
    rows = []
    for name, scenario_of in scaling_sets(seed).items():
        measured: list[dict] = []
        for size in sizes:
            demos, plan = _demonstrations(scenario_of(size), seed)
            t = time.perf_counter()
            pairs = candidate_pairs(demos, grouping.framings, grouping.velocity_weight)
            candidates = time.perf_counter() - t
            t = time.perf_counter()
            diff = pair_differences(demos, pairs, grouping.framings, grouping.velocity_weight, grouping.compare_points,
                                    grouping.difference)
            differences = time.perf_counter() - t
            n = len(demos)
            row = {"set": name, "demos": n, "pairs": len(pairs), "candidates_ms": 1e3 * candidates,
                   "differences_ms": 1e3 * differences, "memory_bytes": int(pairs.nbytes + diff.nbytes),
                   "dense_memory_bytes": 8 * n * n * len(grouping.framings), "ms": None, "ari": None,
                   "predicted_s": None}
            text = (f"{name}, {n} demonstrations: {len(pairs)} pairs, {1e3 * candidates:.0f} + "
                    f"{1e3 * differences:.0f} ms")
            predicted = _predicted_ms(measured, n)
            if n <= ALL_PAIRS_UP_TO or predicted <= 1e3 * budget_s:
                learner = Learner(config, np.random.default_rng(0), seed)
                for d in demos:
                    learner.add_demonstration(d)
                t = time.perf_counter()
                learner.learn()
                row["ms"] = 1e3 * (time.perf_counter() - t)
                row["ari"] = float(adjusted_rand_index([task.name for task in plan], learner.grouping.labels))
                measured.append(row)
                text += f"; grouping {row['ms']:.0f} ms, ARI {row['ari']:.3f}"
            else:
                row["predicted_s"] = predicted / 1e3
                text += f"; grouping not run (predicted {predicted / 1e3:.0f} s)"
            rows.append(row)
            progress(text)
    sets = sorted({r["set"] for r in rows}, key=[r["set"] for r in rows].index)
    grouped = {s: [r for r in rows if r["set"] == s and r["ms"] is not None] for s in sets}
    return {"grouping_scaling": rows, "grouping_exponent": _slope(grouped.get("paper2010", []), lambda r: r["ms"]),
            "grouping_exponents": {s: _slope(grouped[s], lambda r: r["ms"]) for s in sets},
            "pairs_exponents": {s: _slope([r for r in rows if r["set"] == s and r["demos"] > ALL_PAIRS_UP_TO],
                                          lambda r: r["candidates_ms"] + r["differences_ms"]) for s in sets}}


def bench_incremental(n_held: int = 100, repeat: int = 3) -> dict:
    """One arrival after ``n_held`` demonstrations (paper2010's tasks): :func:`imitlang.learning.grouping.regroup`
    from the grouping of those held, against grouping all of them from scratch (the median of ``repeat``
    timings of each)."""
    config = learner_config("default").grouping
    demos, _ = _demonstrations(_paper2010(n_held // 5 + 1))
    held = demos[:n_held + 1]
    previous = group(held[:-1], config, np.random.default_rng(0))
    adds, batches = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        regroup(held, previous, config, np.random.default_rng(1))
        adds.append(time.perf_counter() - t)
        t = time.perf_counter()
        group(held, config, np.random.default_rng(0))
        batches.append(time.perf_counter() - t)
    add, batch = float(np.median(adds)), float(np.median(batches))
    return {"incremental_add_ms": 1e3 * add, "grouping_ms": 1e3 * batch, "incremental_held": n_held,
            "incremental_vs_grouping": add / batch}


def bench_incremental_pairs(n_held: int = 100) -> dict:
    """One arrival after ``n_held`` demonstrations (paper2010's tasks): its candidate pairs and their policy
    differences (:class:`imitlang.learning.candidates.CandidateGraph`,
    :func:`imitlang.learning.grouping.extend_pair_differences`), against those of all of them from scratch."""
    config = learner_config("default").grouping
    args = (config.framings, config.velocity_weight, config.compare_points)
    demos, _ = _demonstrations(_paper2010(n_held // 5 + 1))
    held = demos[:n_held + 1]
    graph = CandidateGraph(config.framings, config.velocity_weight)
    for d in held[:-1]:
        graph.add(d)
    known_pairs = graph.pairs
    known = pair_differences(held[:-1], known_pairs, *args)
    t = time.perf_counter()
    pairs = graph.add(held[-1])
    extend_pair_differences(held, pairs, known_pairs, known, *args)
    add = time.perf_counter() - t
    t = time.perf_counter()
    pair_differences(held, candidate_pairs(held, config.framings, config.velocity_weight), *args)
    scratch = time.perf_counter() - t
    return {"pairs_add_ms": 1e3 * add, "pairs_scratch_ms": 1e3 * scratch, "pairs_add_vs_scratch": add / scratch}


def _learned_paper2010():
    demos, _ = _demonstrations(_paper2010())
    learner = Learner(learner_config("default"), np.random.default_rng(0), 0)
    for d in demos:
        learner.add_demonstration(d)
    learner.learn()
    return learner


def bench_ilogmr(learner, rng: np.random.Generator, repeat: int) -> dict:
    policy = learner.policy(0, 0)
    member = learner.demonstrations[learner.tasks[0].members[0]]
    states = [(policy.hand[i], np.zeros(2), member.object_position) for i in rng.integers(len(policy.hand),
                                                                                          size=repeat + 5)]
    it = iter(states)
    return {"ilogmr_tick_ms": median_ms(lambda: policy.step(*next(it)), repeat, warmup=5)}


def local_data_sets(learner, n_sets: int, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(samples, query, true_output)``: the N samples of a task nearest a state of one of its
    demonstrations, that demonstration left out; shapes (N, n_inputs + 3), (n_inputs,), (3,)."""
    sets = []
    tasks = [t for t in learner.tasks if len(t.members) >= 2]
    while len(sets) < n_sets:
        task = tasks[len(sets) % len(tasks)]
        left_out = int(rng.choice(task.members))
        others = [learner.demonstrations[i] for i in task.members if i != left_out]
        inputs = np.vstack([d.task_space(task.framing, learner.config.grouping.velocity_weight) for d in others])
        outputs = np.vstack([d.outputs for d in others])
        demo = learner.demonstrations[left_out]
        s = int(rng.integers(demo.n_samples))
        query = demo.task_space(task.framing, learner.config.grouping.velocity_weight)[s]
        _, near = cKDTree(inputs).query(query, k=min(learner.config.n_neighbours, len(inputs)))
        sets.append((np.hstack([inputs[near], outputs[near]]), query, demo.outputs[s]))
    return sets


def bench_local_fit(learner, rng: np.random.Generator, n_sets: int) -> dict:
    from gmr import GMM as PeerGMM


    sets = local_data_sets(learner, n_sets, rng)
    n_inputs = len(sets[0][1])
    m = learner.config.n_components
    inputs = np.arange(n_inputs)

    def ours(data):
        samples, query, _ = data
        return regress(fit_gmm(samples, m, rng), query, n_inputs)

    def peer(data):
        samples, query, _ = data
        gmm = PeerGMM(n_components=m, random_state=int(rng.integers(2**31)))
        gmm.from_samples(samples)
        return gmm.predict(inputs, query[None, :])[0]

    times, errors = {"ours": [], "peer": []}, {"ours": [], "peer": []}
    for fn in (ours, peer):  # warm-up: compilation, imports
        fn(sets[0])
    for data in sets:
        for name, fn in (("ours", ours), ("peer", peer)):
            t = time.perf_counter()
            out = fn(data)
            times[name].append(time.perf_counter() - t)
            errors[name].append(float(np.linalg.norm(out - data[2])))
    ours_ms, peer_ms = 1e3 * np.median(times["ours"]), 1e3 * np.median(times["peer"])
    return {"local_fit_ms": float(ours_ms), "local_fit_gmr_ms": float(peer_ms),
            "local_fit_vs_gmr_speedup": float(peer_ms / ours_ms),
            "local_fit_vs_gmr_error_ratio": float(np.mean(errors["ours"]) / np.mean(errors["peer"])),
            "local_fit_sets": len(sets)}


#: Recorded speech the bench uses when it is there (the Free Spoken Digit Dataset beside the repository).
FSDD = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "fsdd" / "recordings"


def bench_speech(rng: np.random.Generator, repeat: int, speech_dir: str | Path | None = None) -> dict:
    """Encoding and DTW on recorded utterances (``speech_dir``, or FSDD when present), else synthesized ones."""
    from dtaidistance import dtw_ndim


    folder = Path(speech_dir) if speech_dir else (FSDD if FSDD.is_dir() else None)
    if folder is not None:
        source = make_source("directory", path=folder)
        words = sorted(source.words())[:3]
    else:
        source, words = make_source("synthesizer"), ["flower", "triangle", "point"]
    hearing = AudioHearing(source, words)
    hearing.hear_demonstrations([], rng)
    sounds = [source.utterance(words[i % 3], rng) for i in range(repeat + 1)]
    recorded = SpeechEncoder(k=hearing.encoder.k, **WavDirectorySource.encoder_options)
    recorded.fit(hearing.environment, rng)
    it = iter(sounds)
    encode = median_ms(lambda: recorded.encode(next(it)), repeat)
    a, b = recorded.trajectory(sounds[0]), recorded.trajectory(sounds[1])
    ours = median_ms(lambda: dtw_distance(a, b), 10 * repeat, warmup=3)
    peer = median_ms(lambda: dtw_ndim.distance_fast(a, b), 10 * repeat, warmup=3)
    return {"speech_encode_ms": encode, "speech_utterances": "synthesizer" if folder is None else str(folder),
            "speech_utterance_s": float(np.median([len(x.wave) / x.sample_rate for x in sounds])),
            "dtw_pair_ms": ours, "dtw_dtaidistance_ms": peer, "dtw_vs_dtaidistance_ratio": ours / peer,
            "dtw_frames": [len(a), len(b)], "dtw_dims": int(a.shape[1])}


def bench_speech_seed(speech_dir: str | Path | None = None) -> dict:
    """The whole hearing of one paper2010 seed: the environment, the prototypes, every demonstration's and every
    scene's utterance, and, when the default selects with the tasks' own sounds (``LearnerConfig.task_sounds``),
    the comparisons that needs (each demonstration's sound with the others, each scene's with every
    demonstration's: :class:`~imitlang.speech.hearing.DemonstrationSounds`), with recorded
    words 1, 5, 9 of ``speech_dir`` or FSDD when present, else the synthesizer; as the time of making the seed's
    demonstrations and scenes with that hearing less the time with the oracle's, after one warm-up."""
    folder = Path(speech_dir) if speech_dir else (FSDD if FSDD.is_dir() else None)
    scenario = _paper2010() if folder is None else _paper2010().with_trigger_words(["1", "5", "9"])

    def seed_s(speech):
        t = time.perf_counter()
        hearing = make_hearing(scenario, speech, folder if speech == "audio" else None)
        streams = SeedStreams.from_seed(0)
        make_demonstrations(scenario, hearing, streams)
        scenes = list(make_scenes(scenario, hearing, streams))
        heard = DemonstrationSounds.of(getattr(hearing, "encoder", None), hearing.demonstration_sounds)
        if heard is not None and learner_config("default").task_sounds:
            heard.among_themselves()
            for scene in scenes:
                heard.to(scene.sound)
        return time.perf_counter() - t

    seed_s("audio")  # warm-up: the compiled DTW, the files read
    return {"speech_seed_s": seed_s("audio") - seed_s("oracle"),
            "speech_seed_utterances": "synthesizer" if folder is None else str(folder)}


def bench_evaluate_seed() -> dict:
    """One paper2010 seed in this process after a warm-up seed: with none of its sounds in the cache of
    synthesized sounds (``evaluate_seed_cold_s``, a cache of its own, empty but for the warm-up's) and again
    with them all there (``evaluate_seed_s``)."""
    scenario = _paper2010()
    config = learner_config("default")
    with tempfile.TemporaryDirectory() as cache:
        def once(seed):
            t = time.perf_counter()
            run_seed(scenario, seed, config, make_hearing(scenario, "audio", cache=cache))
            return time.perf_counter() - t

        once(1)  # warm-up: imports, compilation, the synthesizer
        cold = once(0)
        return {"evaluate_seed_cold_s": cold, "evaluate_seed_s": once(0)}


#: The parts of ``run_seed0_s``, each from the moment the demonstrator saw it begin (the results' ``moments``)
#: to the next: from the command to the setup sent, the sounds and demonstrations sent, the grouping, the
#: reproductions, and from the last episode scored to the command's exit.
RUN_PHASES = ("start_up", "teaching", "grouping", "reproduction", "write_out")


def bench_run_seed0() -> dict:
    """``imitlang run --seed 0`` from the command to its exit, and its parts (:data:`RUN_PHASES`)."""
    with tempfile.TemporaryDirectory() as out:
        began, t = time.time(), time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "imitlang", "run", "--seed", "0", "--out", out, "--run-id",
                               "bench", "--quiet"], capture_output=True, text=True, timeout=900)
        seconds, ended = time.perf_counter() - t, time.time()
        results = Path(out) / "bench.json"
        record = json.loads(results.read_text()) if results.exists() else {}
    if done.returncode != 0:
        why = record.get("reason", "") or done.stderr.strip()[-500:]
        raise RuntimeError(f"imitlang run --seed 0 failed ({done.returncode}): {why}")
    moments = record.get("moments", {})
    times = [began, *(moments.get(name) for name in RUN_PHASES[1:]), ended]
    phases = ({name: b - a for name, a, b in zip(RUN_PHASES, times, times[1:])} if None not in times else None)
    return {"run_seed0_s": seconds, "run_seed0_phases_s": phases}


def _versions() -> dict:
    return {name: version(name) for name in ("numpy", "scipy", "gmr", "dtaidistance", "librosa", "numba")}


def _fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def print_table(r: dict, out=sys.stdout) -> None:
    """The numbers beside their targets (``docs/benchmarks.md``)."""
    targets = {400: "<= 5 s, ARI >= 0.98", 2000: "<= 60 s, ARI >= 0.98"}
    rows = [
        ("grouping paper2010 (20 demos, 50 steps)", f"{r['grouping_paper2010_ms']:.1f} ms", "<= 15 ms"),
    ]
    for s in r["grouping_scaling"]:
        rows.append((f"{s['set']} {s['demos']} demos: candidate pairs + differences",
                     f"{s['candidates_ms'] + s['differences_ms']:.0f} ms, {s['pairs']} pairs", ""))
        rows.append(("  their memory (the full matrix)",
                     f"{s['memory_bytes'] / 2**20:.2f} ({s['dense_memory_bytes'] / 2**20:.2f}) MiB", ""))
        whole = (f"{s['ms']:.0f} ms, ARI {s['ari']:.3f}" if s["ms"] is not None
                 else f"not run: ~{s['predicted_s']:.0f} s")
        rows.append(("  whole grouping (default variant)", whole, targets.get(round(s["demos"], -2), "")))
    rows += [
        ("grouping exponent, paper2010 (log time / log D)", _fmt(r["grouping_exponent"]), ""),
        ("  candidate pairs + differences above 100, " + ", ".join(r["pairs_exponents"]),
         ", ".join(_fmt(v) for v in r["pairs_exponents"].values()), ""),
        (f"incremental: one arrival after {r['incremental_held']}", f"{r['incremental_add_ms']:.0f} ms", ""),
        (f"  grouping all {r['incremental_held'] + 1} from scratch", f"{r['grouping_ms']:.0f} ms", ""),
        ("  ratio", f"{r['incremental_vs_grouping']:.3f}", "<= 0.1"),
        ("  its candidate pairs + differences", f"{r['pairs_add_ms']:.1f} ms", ""),
        ("  those of all from scratch", f"{r['pairs_scratch_ms']:.0f} ms", ""),
        ("  ratio", f"{r['pairs_add_vs_scratch']:.3f}", ""),
        ("ILO-GMR tick", f"{r['ilogmr_tick_ms']:.3f} ms", "<= 0.2 ms"),
        (f"local fit + GMR, ours (median of {r['local_fit_sets']})", f"{r['local_fit_ms']:.3f} ms", ""),
        ("local fit + GMR, gmr (peer)", f"{r['local_fit_gmr_ms']:.3f} ms", ""),
        ("  speedup over gmr", f"{r['local_fit_vs_gmr_speedup']:.1f}x", ">= 10x"),
        ("  error ratio, ours / gmr", f"{r['local_fit_vs_gmr_error_ratio']:.3f}", "<= 1.05"),
        (f"DTW {r['dtw_frames'][0]}x{r['dtw_frames'][1]} frames, {r['dtw_dims']} dims, ours",
         f"{r['dtw_pair_ms']:.3f} ms", ""),
        ("DTW, dtaidistance (peer)", f"{r['dtw_dtaidistance_ms']:.3f} ms", ""),
        ("  ratio ours / dtaidistance", f"{r['dtw_vs_dtaidistance_ratio']:.2f}", "<= 1.5"),
        (f"speech encode, recorded settings ({r['speech_utterance_s']:.2f} s utterances)",
         f"{r['speech_encode_ms']:.2f} ms", "<= 3 ms"),
        ("the hearing of one paper2010 seed" + (" (synthesizer)" if r["speech_seed_utterances"] == "synthesizer"
                                                else ", recorded words 1, 5, 9"),
         f"{r['speech_seed_s']:.1f} s", ""),
        ("evaluate one paper2010 seed (synthesizer), its sounds not cached", f"{r['evaluate_seed_cold_s']:.1f} s",
         "<= 4 s"),
        ("  its sounds cached", f"{r['evaluate_seed_s']:.1f} s", "<= 1.5 s"),
        ("imitlang run --seed 0", "-" if r.get("run_seed0_s") is None else f"{r['run_seed0_s']:.1f} s", "<= 15 s"),
    ]
    for name, seconds in (r.get("run_seed0_phases_s") or {}).items():
        rows.append((f"  {name.replace('_', '-')}", f"{seconds:.1f} s", ""))
    width = max(len(a) for a, _, _ in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>22}  {target}", file=out)
    print("versions: " + ", ".join(f"{k} {v}" for k, v in r["versions"].items()), file=out)


def plot_scaling(rows: list[dict], path: str | Path) -> None:
    """Log-log plot of the whole grouping's time and of its candidate pairs and differences, against D (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 3.8), dpi=120)
    for (name, colour) in zip(sorted({r["set"] for r in rows}), ("C0", "C1", "C2")):
        mine = [r for r in rows if r["set"] == name]
        whole = [r for r in mine if r["ms"] is not None]
        if whole:
            ax.loglog([r["demos"] for r in whole], [r["ms"] / 1e3 for r in whole], "o-", color=colour,
                      label=f"{name}: whole grouping")
        ax.loglog([r["demos"] for r in mine], [(r["candidates_ms"] + r["differences_ms"]) / 1e3 for r in mine],
                  "s--", color=colour, label=f"{name}: candidate pairs + differences")
    ax.plot([400], [5.0], "kv", ms=6, label="targets: 5 s at 400, 60 s at 2,000")
    ax.plot([2000], [60.0], "kv", ms=6)
    ax.set_xlabel("demonstrations")
    ax.set_ylabel("seconds")
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def run_bench(repeat: int = 20, seed: int = 0, quick: bool = False, json_path: str | None = None,
              plot_path: str | None = None, tiny: bool = False) -> dict:
    """Run every benchmark, print the table, and write the JSON and the plot when asked.

    ``quick``: grouping up to 400 demonstrations, no ``imitlang run``;
    ``tiny``: every key and the plot with the least work (sizes of
    :data:`TINY_SCALING_DEMOS`, one repetition), for a test of the bench
    itself, not for its numbers.
    """
    rng = np.random.default_rng(seed)
    quick = quick or tiny
    few = 1 if tiny else None

    def progress(text: str) -> None:
        print(f"[bench] {text}", file=sys.stderr, flush=True)

    results: dict = {"quick": quick, "tiny": tiny, "versions": _versions()}
    progress("grouping")
    results.update(bench_grouping(few or (3 if quick else repeat // 4 or 1)))
    sizes = TINY_SCALING_DEMOS if tiny else QUICK_SCALING_DEMOS if quick else SCALING_DEMOS
    budget = TINY_GROUPING_BUDGET_S if tiny else QUICK_GROUPING_BUDGET_S if quick else GROUPING_BUDGET_S
    results.update(bench_scaling(sizes, budget, progress, seed))
    held = 20 if tiny else 100
    progress(f"incremental grouping: one arrival after {held}")
    results.update(bench_incremental(held, few or 3))
    results.update(bench_incremental_pairs(held))
    learner = _learned_paper2010()
    progress("ILO-GMR and the local fits")
    results.update(bench_ilogmr(learner, rng, few or (50 if quick else 10 * repeat)))
    results.update(bench_local_fit(learner, rng, 20 if tiny else 200))
    progress("speech")
    results.update(bench_speech(rng, few or (10 if quick else repeat)))
    results.update(bench_speech_seed())
    progress("one evaluate seed, its sounds not in the cache and then in it")
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as worker:
        results.update(worker.submit(bench_evaluate_seed).result())
    results["run_seed0_s"], results["run_seed0_phases_s"] = None, None
    if not quick:
        progress("imitlang run --seed 0")
        results.update(bench_run_seed0())
    print_table(results)
    if json_path:
        Path(json_path).write_text(json.dumps(results, indent=2) + "\n")
    if plot_path:
        plot_scaling(results["grouping_scaling"], plot_path)
    return results
