"""The ``imitlang`` command.

``imitlang evaluate`` runs the paper's experiment over many seeds in this
process (a worker process per core); ``imitlang scenario show NAME`` prints a
scenario as a file to copy and edit; the distributed commands (``run``,
``router``, ``learner``, ``robot``, ``demonstrator``, ``status``) are added by
:mod:`imitlang.cli_services` when present.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .scenario import ScenarioError, builtin_scenarios, load_scenario

__all__ = ["main", "parse_seeds", "summarize"]


def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"3"`` or ``"0,4,7-9"`` to a list of seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = part.split("-", 1)
                if int(hi) < int(lo):
                    raise ValueError
                seeds.extend(range(int(lo), int(hi) + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 0-19, 5 or 0,3,7-9; got {text!r}") from None
    return seeds


def add_experiment_options(parser: argparse.ArgumentParser) -> None:
    """Options shared by ``evaluate`` and ``run``: scenario, variant and speech."""
    parser.add_argument("--scenario", default="paper2010", help="built-in scenario name or a scenario file")
    parser.add_argument("--variant", default="default", choices=["default", "paper"],
                        help="grouping and selection as printed (paper) or as measured best (default)")
    parser.add_argument("--speech", default="audio", choices=["audio", "oracle"],
                        help="audio through MFCC and DTW, or the label-derived oracle (an ablation)")
    parser.add_argument("--speech-dir", default=None, help="take every sound from this directory of WAV files")
    parser.add_argument("--trigger-words", default=None,
                        help="comma-separated words replacing the scenario's trigger words, in order")
    parser.add_argument("--prototype-speakers", default=None,
                        help="comma-separated speakers of --speech-dir used only for the speech prototypes; "
                             "utterances come from the other speakers")


def experiment_setup(args: argparse.Namespace):
    """Scenario, learner config and hearing from the shared options."""
    from .hearing import make_hearing
    from .learner import learner_config

    scenario = load_scenario(args.scenario)
    if args.trigger_words:
        scenario = scenario.with_trigger_words([w.strip() for w in args.trigger_words.split(",")])
    speakers = [s.strip() for s in args.prototype_speakers.split(",")] if args.prototype_speakers else None
    hearing = make_hearing(scenario, args.speech, args.speech_dir, speakers)
    return scenario, learner_config(args.variant), hearing


def _evaluate_one(job: tuple) -> dict:
    args, seed = job
    from .experiment import run_seed

    scenario, config, hearing = experiment_setup(args)
    record = run_seed(scenario, seed, config, hearing)
    record["speech_source"] = hearing.description()
    return record


def _rate(records: list[dict], key: str, total: str) -> float:
    n = sum(r[total] for r in records)
    return sum(r[key] for r in records) / n if n else float("nan")


def summarize(records: list[dict]) -> dict:
    """Totals and rates over seeds."""
    perfect = [r for r in records if r["ari"] == 1.0 and r["tasks_found"] == r["framings_total"]]
    per_task: dict[str, list[int]] = {}
    for r in records:
        for e in r["episodes"]:
            ok = per_task.setdefault(e["task"], [0, 0])
            ok[0] += e["success"]
            ok[1] += 1
    return {
        "seeds": len(records),
        "perfect_grouping_seeds": len(perfect),
        "mean_ari": sum(r["ari"] for r in records) / len(records),
        "mean_certain_fraction": sum(r["certain_fraction"] for r in records) / len(records),
        "framings_correct_in_perfect_seeds": _rate(perfect, "framings_correct", "framings_total") if perfect else None,
        "framing_rate": _rate(records, "framings_correct", "framings_total"),
        "speech_relevance_rate": _rate(records, "speech_relevance_correct", "speech_relevance_total"),
        "speech_relevance_rate_in_perfect_seeds": (
            _rate(perfect, "speech_relevance_correct", "speech_relevance_total") if perfect else None),
        "selection_rate": _rate(records, "selection_correct", "selection_total"),
        "selection_rate_in_perfect_seeds": _rate(perfect, "selection_correct", "selection_total") if perfect else None,
        "reproduction_rate": _rate(records, "reproduction_success", "reproduction_total"),
        "reproduction_rate_per_task": {t: ok / n for t, (ok, n) in sorted(per_task.items())},
    }


def _progress(done: int, total: int, started: float, note: str = "") -> None:
    width = 30
    filled = int(width * done / total) if total else width
    elapsed = time.time() - started
    eta = elapsed / done * (total - done) if done else 0.0
    sys.stderr.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} seeds "
                     f"{elapsed:5.0f}s elapsed, ~{eta:4.0f}s left {note:<30}")
    sys.stderr.flush()
    if done == total:
        sys.stderr.write("\n")


def print_table(records: list[dict], summary: dict, speech_note: str, out=None) -> None:
    """The per-seed results table and the summary."""
    out = sys.stdout if out is None else out
    header = f"{'seed':>4} {'tasks':>5} {'ARI':>5} {'certain':>7} {'framing':>7} {'speech':>6} {'select':>6} {'reproduce':>9} {'error':>6}"
    print(header, file=out)
    for r in records:
        print(f"{r['seed']:>4} {r['tasks_found']:>5} {r['ari']:>5.2f} {r['certain_fraction']:>7.3f} "
              f"{r['framings_correct']:>3}/{r['framings_total']:<3} {r['speech_relevance_correct']:>2}/{r['speech_relevance_total']:<3} "
              f"{r['selection_correct']:>2}/{r['selection_total']:<3} {r['reproduction_success']:>4}/{r['reproduction_total']:<4} "
              f"{(r['reproduction_error_median'] or float('nan')):>6.3f}", file=out)
    s = summary
    print(f"perfect grouping (all tasks, ARI = 1): {s['perfect_grouping_seeds']}/{s['seeds']} seeds; "
          f"framing {s['framing_rate']:.1%}; speech relevance {s['speech_relevance_rate']:.1%}; "
          f"selection {s['selection_rate']:.1%}; reproduction {s['reproduction_rate']:.1%} "
          f"({', '.join(f'{t} {v:.0%}' for t, v in s['reproduction_rate_per_task'].items())})", file=out)
    if s["perfect_grouping_seeds"]:
        print(f"in the {s['perfect_grouping_seeds']} seeds grouped perfectly: speech relevance "
              f"{s['speech_relevance_rate_in_perfect_seeds']:.1%}; selection {s['selection_rate_in_perfect_seeds']:.1%}",
              file=out)
    print(f"speech: {speech_note}", file=out)


def cmd_evaluate(args: argparse.Namespace) -> int:
    scenario, config, hearing = experiment_setup(args)  # fail early on a bad scenario or speech source
    jobs = args.jobs or min(len(args.seeds), os.cpu_count() or 1)
    started = time.time()
    records: list[dict] = []
    _progress(0, len(args.seeds), started)
    work = [(args, seed) for seed in args.seeds]
    if jobs <= 1:
        results = map(_evaluate_one, work)
        for record in results:
            records.append(record)
            _progress(len(records), len(args.seeds), started, f"seed {record['seed']} done")
    else:
        with ProcessPoolExecutor(jobs) as pool:
            for record in pool.map(_evaluate_one, work):
                records.append(record)
                _progress(len(records), len(args.seeds), started, f"seed {record['seed']} done")
    summary = summarize(records)
    speech = records[0]["speech_source"] if records else hearing.description()
    if args.speech == "oracle":
        note = "ORACLE ablation: label-derived speech vectors, not audio"
    else:
        note = json.dumps(speech.get("source", speech))
    print_table(records, summary, note)
    if args.json:
        out = {
            "scenario": scenario.name,
            "variant": config.name,
            "speech": speech,
            "seeds": records,
            "summary": summary,
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
        print(f"wrote {args.json}")
    return 0


def cmd_scenario_show(args: argparse.Namespace) -> int:
    sys.stdout.write(load_scenario(args.name).to_json())
    return 0


def cmd_scenario_list(args: argparse.Namespace) -> int:
    for name in builtin_scenarios():
        print(name)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from .bench import run_bench

    results = run_bench(repeat=args.repeat)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2) + "\n")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="imitlang", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("evaluate", help="the whole experiment in one process per seed")
    add_experiment_options(ev)
    ev.add_argument("--seeds", type=parse_seeds, default=parse_seeds("0-19"), help="e.g. 0-19")
    ev.add_argument("--jobs", type=int, default=0, help="worker processes (default: one per core)")
    ev.add_argument("--json", default=None, help="write the results here")
    ev.set_defaults(func=cmd_evaluate)

    bench = sub.add_parser("bench", help="time speech encoding, an ILO-GMR tick and the grouping")
    bench.add_argument("--repeat", type=int, default=100)
    bench.add_argument("--json", default=None, help="write the numbers here")
    bench.set_defaults(func=cmd_bench)

    sc = sub.add_parser("scenario", help="built-in scenarios")
    sc_sub = sc.add_subparsers(dest="scenario_command", required=True)
    show = sc_sub.add_parser("show", help="print a scenario as a file you can edit and pass to --scenario")
    show.add_argument("name")
    show.set_defaults(func=cmd_scenario_show)
    sc_sub.add_parser("list", help="names of the built-in scenarios").set_defaults(func=cmd_scenario_list)

    try:
        from .cli_services import add_service_commands
    except ImportError:
        pass
    else:
        add_service_commands(sub)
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
