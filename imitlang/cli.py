"""The ``imitlang`` command.

Experiment commands, in this process: ``evaluate`` (the paper's experiment
over many seeds, a worker process per core), ``sweep``, ``bench``,
``speech-eval``, ``group``, ``inspect``, ``report`` and ``scenario``.
Distributed commands, over a Zenoh router: ``run`` (a local router and the
three roles as processes), ``teach``, ``router``, ``learner``, ``robot``,
``demonstrator``, ``teacher``, ``status`` and ``credentials``.

Building the parser imports only the options; each command's handler
imports what that command runs when it runs, so that a command loads no
dependency it does not need (the experiment commands neither Zenoh nor
Rerun) and ``imitlang --help`` answers at once.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from imitlang.evaluation.options import (
    GROUPING_METHODS,
    add_experiment_options,
    non_negative_float,
    non_negative_int,
    output_file,
    output_folder,
    parse_floats,
    parse_seeds,
    positive_int,
    split_list,
)
from imitlang.world.scenario import ScenarioError, builtin_scenarios, load_scenario

__all__ = ["main", "build_parser"]


def _evaluate_one(job: tuple):
    from imitlang.evaluation.experiment import run_seed
    from imitlang.evaluation.records import EvaluatedSeed
    from imitlang.evaluation.setup import experiment_setup

    args, seed = job

    scenario, config, hearing = experiment_setup(args, seed)
    record = run_seed(scenario, seed, config, hearing, method=args.method, incremental=args.incremental)
    return EvaluatedSeed(**dict(record), trigger_words=scenario.trigger_words, speech_source=hearing.description())


def _progress(total: int):
    """``evaluate``'s bar on stderr (tqdm): the seeds done, the time spent and left, the last seed."""
    from tqdm import tqdm

    return tqdm(total=total, unit="seed", file=sys.stderr, dynamic_ncols=True)


def cmd_evaluate(args: argparse.Namespace) -> int:
    from imitlang.evaluation.records import ResultsFile, write_json
    from imitlang.evaluation.results import ORACLE_NOTE, print_results
    from imitlang.evaluation.setup import experiment_setup

    scenario, config, hearing = experiment_setup(args)  # fail early on a bad scenario or speech source
    jobs = args.jobs or min(len(args.seeds), os.cpu_count() or 1)
    records = []
    work = [(args, seed) for seed in args.seeds]
    pool = ProcessPoolExecutor(jobs) if jobs > 1 else None
    try:
        with _progress(len(args.seeds)) as bar:
            for record in (pool.map if pool else map)(_evaluate_one, work):
                records.append(record)
                bar.set_postfix_str(f"seed {record.seed} done", refresh=False)
                bar.update()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    speech = records[0].speech_source if records else hearing.description()
    note = ORACLE_NOTE if args.speech == "oracle" else json.dumps(speech.get("source", speech))
    summary = print_results(records, note)
    if args.json:
        write_json(args.json, ResultsFile(scenario=scenario.name, variant=config.name, method=args.method,
                                          incremental=args.incremental, speech=speech, seeds=records,
                                          summary=summary))
        print(f"wrote {args.json}")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    from imitlang.evaluation import sweep as sweeps
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.world.random_scenario import MAX_TASKS

    for variant in args.variant:
        learner_config(variant)  # an unknown variant is refused before anything runs
    if not all(1 <= n <= MAX_TASKS for n in args.tasks):
        raise ValueError(f"--tasks: a task set has 1 to {MAX_TASKS} tasks, not {max(args.tasks)}")
    runs = sweeps.grid(args.tasks, args.demos_per_task, args.noise, args.seeds, args.variant, args.speech,
                       args.method, args.scenes_per_task)
    print(f"{len(runs)} runs into {args.out}/runs.csv"
          + (f" on the Dask scheduler {args.scheduler}" if args.scheduler else f", {args.jobs} worker processes"),
          file=sys.stderr)
    with sweeps.progress_bar() as progress:
        rows = sweeps.sweep(runs, Path(args.out), args.jobs, args.scheduler, progress)
    for path in sweeps.plot(rows, Path(args.out)):
        print(f"wrote {path}")
    path = sweeps.write_summary(rows, Path(args.out))
    for variant, s in json.loads(path.read_text()).items():
        p = s["pooled"]
        print(f"{variant}: {p['runs']} runs; perfect grouping {p['perfect']:.1%}, framing {p['framing']:.1%}, "
              f"speech relevance {p['speech_relevance']:.1%}, selection {p['selection']:.1%}, "
              f"reproduction {p['reproduction']:.1%}")
        print("  worst cell: " + "; ".join(f"{m} {v:.0%} ({c})" for m, (c, v) in s["worst_cell"].items()))
    print(f"wrote {path}")
    return 0


def cmd_speech_eval(args: argparse.Namespace) -> int:
    from imitlang.evaluation.setup import experiment_setup
    from imitlang.evaluation.word_identification import identify_words

    if args.speech != "audio":
        raise ValueError("speech-eval measures hearing: --speech must be audio")
    scenario, _, _ = experiment_setup(args, args.seeds[0])  # fail early on bad options

    def make(seed):
        scenario, _, hearing = experiment_setup(args, seed)
        return scenario, hearing

    started = time.time()
    result = identify_words(make, scenario, args.seeds, args.utterances)
    print(f"{'seed':>4}  {'words':<24} {'prototype':>9} {'demos':>6}  prototypes' words")
    for s in result["seeds"]:
        print(f"{s['seed']:>4}  {','.join(s['trigger_words']):<24} {s['prototype']:>9.3f} {s['demonstrations']:>6.3f}"
              f"  {','.join(s['prototype_words'])}")
    print(f"identified by the nearest prototype: {result['prototype']:.3f}; nearest demonstrations' word: "
          f"{result['demonstrations']:.3f} ({len(args.seeds)} seeds, {args.utterances} utterances of each word, "
          f"{time.time() - started:.0f} s)")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


#: ``imitlang group`` lists the demonstrations whose membership in their own task is below this.
HESITANT = 0.9


def cmd_group(args: argparse.Namespace) -> int:
    import numpy as np

    from imitlang.evaluation.metrics import adjusted_rand_index
    from imitlang.io.demonstration_files import RecordingError, group_recorded, read_demonstrations
    from imitlang.learning.demonstration import CONTEXT_CHANNELS
    from imitlang.learning.multitask_learner import learner_config
    from imitlang.learning.triggers import task_triggers



    try:
        demos = read_demonstrations(args.file)
    except RecordingError as exc:
        print(f"imitlang: error: {exc}", file=sys.stderr)
        return 2
    config = learner_config(args.variant).grouping
    recorder = None
    if args.record:
        from imitlang.io.recording import Recorder

        recorder = Recorder(Path(args.record).stem, args.record, blueprint_framings=tuple(
            f.name for f in config.framings if demos.objects is not None or f.origins == ("absolute",)))
    # the batch grouping's steps are logged after it (their colours need the demonstrations as grouped)
    observer = recorder.arrival_state if recorder is not None and args.incremental else None
    result, demonstrations, config = group_recorded(demos, config, np.random.default_rng(args.seed), observer,
                                                    incremental=args.incremental)
    if recorder is not None:
        recorder.demonstrations(demonstrations, config.framings)
        for state in result.history:
            recorder.grouping_state(state)
        recorder.grouping_result(f"**{result.n_tasks} tasks found** in {len(demos)} demonstrations of {args.file}",
                                 len(result.history) - 1, result.labels,
                                 [config.framings[f].name for f in result.framings])
        recorder.close()
    framings = [config.framings[f].name for f in result.framings]
    given = {"hand": CONTEXT_CHANNELS["hand"]}  # the context channels the file carries
    if demos.objects is not None:
        given["object"] = CONTEXT_CHANNELS["object"]
    if demos.speech is not None:
        given["speech"] = CONTEXT_CHANNELS["speech"]
    triggers = task_triggers(np.array([d.context for d in demonstrations]), result.labels, result.n_tasks, given)
    shares = result.memberships[:, result.columns]  # each demonstration's membership in each task found
    certainty = shares[np.arange(len(demos)), result.labels]
    out = {"file": str(args.file), "variant": args.variant, "demonstrations": len(demos),
           "tasks_found": result.n_tasks, "labels": [int(v) for v in result.labels], "framings": framings,
           "certainty": [round(float(c), 4) for c in certainty],
           "triggers": [t.trigger for t in triggers],
           "ari": None if demos.labels is None else adjusted_rand_index(demos.labels, result.labels)}
    print(f"{len(demos)} demonstrations of {args.file}: {result.n_tasks} tasks found"
          + ("" if out["ari"] is None else f", ARI {out['ari']:.3f} against the labels"))
    print(f"{'task':>4} {'members':>7} {'framing':>8} {'trigger':>7}  demonstrations")
    for t in range(result.n_tasks):
        members = np.flatnonzero(result.labels == t)
        named = [demos.labels[i] for i in members] if demos.labels is not None else members.tolist()
        print(f"{t:>4} {len(members):>7} {framings[t]:>8} {triggers[t].trigger:>7}  {', '.join(map(str, named))}")
    print(f"trigger: what tells a task from the others, of the context channels in {args.file} ({', '.join(given)})")
    hesitant = np.flatnonzero(certainty < HESITANT)
    print(f"certainty (membership in its own task): median {np.median(certainty):.2f}, lowest {certainty.min():.2f}; "
          f"{len(hesitant)} below {HESITANT}" + (":" if len(hesitant) else ""))
    for i in hesitant:
        other = int(np.argsort(shares[i])[-2]) if result.n_tasks > 1 else result.labels[i]
        name = f" ({demos.labels[i]})" if demos.labels is not None else ""
        print(f"  demonstration {i}{name}: task {result.labels[i]} {certainty[i]:.2f}, task {other} "
              f"{shares[i, other]:.2f}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def cmd_scenario_show(args: argparse.Namespace) -> int:
    sys.stdout.write(load_scenario(args.name).to_json())
    return 0


def cmd_scenario_random(args: argparse.Namespace) -> int:
    import numpy as np

    from imitlang.world.random_scenario import random_scenario

    scenario = random_scenario(args.tasks, np.random.default_rng(args.seed), args.demos_per_task, args.noise,
                               name=f"random-{args.tasks}x{args.demos_per_task}-seed{args.seed}")
    sys.stdout.write(scenario.to_json())
    return 0


def cmd_scenario_list(args: argparse.Namespace) -> int:
    for name in builtin_scenarios():
        print(name)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from imitlang.evaluation.bench import run_bench

    run_bench(repeat=args.repeat, quick=args.quick, json_path=args.json, plot_path=args.plot, tiny=args.tiny)
    return 0


def _loaded(paths: list[str]):
    from imitlang.io.recording import load

    names = [Path(p).stem for p in paths]
    if len(set(names)) < len(names):
        names = [str(p) for p in paths]
    return [(name, load(p)) for name, p in zip(names, paths)]


def cmd_inspect(args: argparse.Namespace) -> int:
    from imitlang.evaluation.report import format_summary, summary

    runs = _loaded(args.recordings)
    out = {}
    for name, run in runs:
        out[name] = summary(run)
        print(format_summary(name, out[name]))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out if len(runs) > 1 else out[runs[0][0]], indent=2) + "\n")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from imitlang.evaluation.report import write_report

    started = time.monotonic()
    written = write_report(_loaded(args.recordings), args.out)
    print(f"wrote {', '.join(p.name for p in written)} in {args.out} ({time.monotonic() - started:.1f} s)")
    return 0


def _service(module: str, function: str = "serve"):
    """A handler that imports ``imitlang.services.<module>`` and calls its ``serve(args)`` (or ``function``)."""
    def handler(args: argparse.Namespace) -> int:
        return getattr(importlib.import_module(f"imitlang.services.{module}"), function)(args)
    return handler


def build_parser() -> argparse.ArgumentParser:
    """The ``imitlang`` parser with every command (building it imports neither Zenoh nor Rerun)."""
    from imitlang.services import role_options as service_options

    parser = argparse.ArgumentParser(prog="imitlang", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("evaluate", help="the whole experiment in one process per seed")
    add_experiment_options(ev)
    ev.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-19"), help="e.g. 0-19")
    ev.add_argument("--jobs", type=int, default=0, help="worker processes (default: one per core)")
    ev.add_argument("--json", type=output_file, default=None, help="write the results here")
    ev.add_argument("--method", default="grouping", choices=GROUPING_METHODS,
                    help="the paper's grouping, or a baseline given the true number of tasks")
    ev.add_argument("--incremental", action="store_true",
                    help="the demonstrations arrive one at a time, in a random order, and the learner regroups "
                         "after each (default: all at once)")
    ev.set_defaults(func=cmd_evaluate)

    sw = sub.add_parser("sweep", help="evaluate over random task sets: tasks x demonstrations x noise x seeds")
    sw.add_argument("--tasks", type=parse_seeds, default=parse_seeds("3-10"), help="numbers of tasks, e.g. 3-10")
    sw.add_argument("--demos-per-task", type=parse_seeds, default=parse_seeds("2,4,8"), help="e.g. 2,4,8")
    sw.add_argument("--noise", type=parse_floats, default=parse_floats("0.5,1,2"),
                    help="factors on every noise of the demonstrator, e.g. 0.5,1,2")
    sw.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-19"))
    sw.add_argument("--speech", default="oracle", choices=["oracle", "audio"])
    sw.add_argument("--variant", type=split_list, default=["default"], help="variants side by side, e.g. default,paper")
    sw.add_argument("--method", type=split_list, default=["grouping"],
                    help=f"methods, of {', '.join(GROUPING_METHODS)}")
    sw.add_argument("--scenes-per-task", type=positive_int, default=4, help="reproduction scenes of each task")
    sw.add_argument("--out", type=output_folder, required=True, help="folder of runs.csv, summary.json and the plots")
    sw.add_argument("--jobs", type=positive_int, default=os.cpu_count() or 1, help="local worker processes")
    sw.add_argument("--scheduler", default=None, help="a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    sw.set_defaults(func=cmd_sweep)

    bench = sub.add_parser("bench", help="time the grouping, ILO-GMR, the local fits, DTW and speech against the peers")
    bench.add_argument("--repeat", type=positive_int, default=20, help="repetitions of each timing (default 20)")
    bench.add_argument("--quick", action="store_true", help="grouping up to 400 demonstrations, no imitlang run")
    bench.add_argument("--tiny", action="store_true",
                       help="every number with the least work, for a test of the bench (its numbers mean nothing)")
    bench.add_argument("--json", type=output_file, default=None, help="write the numbers here")
    bench.add_argument("--plot", type=output_file, default=None,
                       help="write the log-log plot of grouping time here (PNG)")
    bench.set_defaults(func=cmd_bench)

    se = sub.add_parser("speech-eval", help="how well the learner's hearing identifies the trigger words")
    add_experiment_options(se)
    se.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-9"))
    se.add_argument("--utterances", type=positive_int, default=20, help="new utterances of each word per seed")
    se.add_argument("--json", type=output_file, default=None)
    se.set_defaults(func=cmd_speech_eval)

    gr = sub.add_parser("group", help="group demonstrations from a file (.npz, .csv or .jsonl)")
    gr.add_argument("file")
    gr.add_argument("--variant", default="default", choices=["default", "paper"])
    gr.add_argument("--seed", type=non_negative_int, default=0, help="draws the initial memberships")
    gr.add_argument("--json", type=output_file, default=None,
                    help="write the tasks found, labels, framings, triggers, certainties, ARI")
    gr.add_argument("--record", default=None, help="write the grouping's Rerun recording here (.rrd)")
    gr.add_argument("--incremental", action="store_true",
                    help="as if they arrived one at a time in the file's order: regroup after each")
    gr.set_defaults(func=cmd_group)

    ins = sub.add_parser("inspect", help="what a recording holds: the grouping, the tasks, the episodes")
    ins.add_argument("recordings", nargs="+", metavar="RUN.rrd")
    ins.add_argument("--json", type=output_file, default=None, help="write the summary here")
    ins.set_defaults(func=cmd_inspect)

    rep = sub.add_parser("report", help="figures and report.md from one recording, or several side by side")
    rep.add_argument("recordings", nargs="+", metavar="RUN.rrd")
    rep.add_argument("--out", type=output_folder, default="report",
                     help="folder of the figures and report.md (default %(default)s)")
    rep.set_defaults(func=cmd_report)

    sc = sub.add_parser("scenario", help="built-in scenarios")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True)
    show = sc_sub.add_parser("show", help="print a scenario as a file you can edit and pass to --scenario")
    show.add_argument("name")
    show.set_defaults(func=cmd_scenario_show)
    sc_sub.add_parser("list", help="names of the built-in scenarios").set_defaults(func=cmd_scenario_list)
    rnd = sc_sub.add_parser("random", help="a random task set (imitlang.world.random_scenario), as a scenario file")
    rnd.add_argument("--tasks", type=positive_int, required=True, help="number of tasks")
    rnd.add_argument("--demos-per-task", type=positive_int, default=4)
    rnd.add_argument("--seed", type=non_negative_int, default=0)
    rnd.add_argument("--noise", type=non_negative_float, default=1.0, help="every noise of the demonstrator times this")
    rnd.set_defaults(func=cmd_scenario_random)

    services = (
        ("run", "launcher", service_options.add_run_options,
         "the distributed experiment: a local router and three processes"),
        ("router", "router", service_options.add_router_options, "a Zenoh router in this process"),
        ("learner", "learner", service_options.add_learner_options, "the learner role"),
        ("robot", "robot", service_options.add_robot_options, "the simulated robot role"),
        ("demonstrator", "demonstrator", service_options.add_demonstrator_options,
         "the demonstrator role (drives the experiment, writes the results)"),
        ("teacher", "teacher", service_options.add_teacher_options, "the teacher role: the teaching page"),
        ("status", "status", service_options.add_status_options, "ask the roles of a run what they hold and do"),
        ("credentials", "security", service_options.add_credentials_options,
         "write a router configuration with authentication and access control, and each role's credentials"),
    )
    for name, module, add_options, text in services:
        p = sub.add_parser(name, help=text, description=text)
        add_options(p)
        p.set_defaults(func=_service(module))
    text = "teach the robot yourself: a page where you draw and speak, the learner regrouping as you go"
    p = sub.add_parser("teach", help=text, description=text)
    service_options.add_teach_options(p)
    p.set_defaults(func=_service("launcher", "teach"))
    return parser


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("RERUN_ANALYTICS", "off")
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"imitlang: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
