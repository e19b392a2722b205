"""The experiment's command-line options, shared by ``evaluate``, ``run`` and the demonstrator role.

:func:`add_experiment_options` declares them, with the argument types of
every command; :func:`imitlang.evaluation.setup.experiment_setup` turns
them into a scenario, a learner configuration and a hearing. Nothing is
imported here that a command's parser does not need.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from imitlang.io.run_ids import check_run_id

__all__ = ["parse_seeds", "parse_floats", "non_negative_int", "positive_int", "non_negative_float", "seconds",
           "run_id", "output_folder", "output_file", "file_in_existing_folder", "endpoint",
           "add_experiment_options", "split_list", "GROUPING_METHODS"]

#: How ``evaluate --method`` groups: the paper's grouping, or a baseline of :mod:`imitlang.evaluation.baselines`.
GROUPING_METHODS = ("grouping", "dynamics", "self-tuning", "kmedoids", "spectral", "single")


#: Most seeds (or counts) one list may name: a sweep of more would run for weeks.
MAX_SEEDS = 100_000


def parse_seeds(text: str) -> list[int]:
    """``"0-19"``, ``"3"`` or ``"0,4,7-9"`` to a list of seeds (a minus sign only makes a range, so
    every seed is >= 0)."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(v) for v in part.split("-", 1))
                if hi < lo or hi - lo >= MAX_SEEDS - len(seeds):
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds must look like 0-19, 5 or 0,3,7-9, at most {MAX_SEEDS:,} of them; "
                                         f"got {text!r}") from None
    return seeds


def parse_floats(text: str) -> list[float]:
    """``"0.5,1,2"`` to ``[0.5, 1.0, 2.0]`` (each >= 0)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be numbers separated by commas, like 0.5,1,2; got {text!r}") from None
    if not values or any(not v >= 0 for v in values):
        raise argparse.ArgumentTypeError(f"must be numbers >= 0 separated by commas, like 0.5,1,2; got {text!r}")
    return values


def _bounded(kind, low: float, strict: bool, text: str):
    what = f"{'an integer' if kind is int else 'a number'} {'>' if strict else '>='} {low:g}"
    try:
        value = kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
    if value < low or (strict and value == low) or value != value:
        raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (a seed)."""
    return _bounded(int, 0, False, text)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1 (a count)."""
    return _bounded(int, 0, True, text)


def non_negative_float(text: str) -> float:
    """An argparse type: a number >= 0 (a scale)."""
    return _bounded(float, 0.0, False, text)


def seconds(text: str) -> float:
    """An argparse type: a finite duration > 0 in seconds (a timeout, a grace period)."""
    value = _bounded(float, 0.0, True, text)
    if value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def run_id(text: str) -> str:
    """An argparse type: a run id, one path component (``DIR/<run-id>.json``) and one key segment
    (``imitlang/<run-id>/...``): letters, digits, ``_``, ``-`` and ``.``, not ``.`` or ``..``."""
    try:
        return check_run_id(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _nearest_existing(path: Path) -> Path:
    for folder in [path, *path.parents]:
        if folder.exists():
            return folder
    return Path(".")


def output_folder(text: str) -> str:
    """An argparse type: a folder to write in, there already or to be made (the nearest existing part of the
    path a writable folder, not a file)."""
    path = Path(text).expanduser()
    if not text or (path.exists() and not path.is_dir()):
        raise argparse.ArgumentTypeError(f"{text!r} is not a folder")
    there = _nearest_existing(path)
    if not there.is_dir() or not os.access(there, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: cannot make a folder in {str(there)!r}")
    return text


def output_file(text: str) -> str:
    """An argparse type: a file to write, whose folder is there or can be made (not a folder itself, nor under
    a file)."""
    path = Path(text).expanduser()
    if not text or path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, not a file")
    there = _nearest_existing(path.parent)
    if not there.is_dir() or not os.access(there, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text!r}: cannot write in {str(there)!r}")
    return text


def file_in_existing_folder(text: str) -> str:
    """An argparse type: a file to write in a folder that is there already (a secret file: no folder is made)."""
    path = Path(text).expanduser()
    if not path.parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r}: no folder {str(path.parent)!r}")
    return output_file(text)


#: The transports an endpoint may name (Zenoh's ``PROTO/ADDRESS``).
ENDPOINT_PROTOCOLS = ("tcp", "tls", "udp", "quic", "ws", "unixsock-stream")


def endpoint(text: str) -> str:
    """An argparse type: a Zenoh endpoint, ``tcp/HOST:PORT`` (or ``tls/``, ...), the port 0-65535."""
    proto, _, address = text.partition("/")
    if proto not in ENDPOINT_PROTOCOLS or not address:
        raise argparse.ArgumentTypeError(f"{text!r} is not an endpoint like tcp/127.0.0.1:7447 "
                                         f"(transports: {', '.join(ENDPOINT_PROTOCOLS)})")
    if proto != "unixsock-stream":
        host, _, port = address.rpartition(":")
        if not host or not port.isdigit() or not 0 <= int(port) <= 65535:
            raise argparse.ArgumentTypeError(f"{text!r}: the address must be HOST:PORT with a port 0-65535")
    return text


def split_list(text: str | None) -> list[str] | None:
    """``"a, b,c"`` to ``["a", "b", "c"]`` (None stays None)."""
    return None if not text else [w.strip() for w in text.split(",") if w.strip()]


def add_experiment_options(parser: argparse.ArgumentParser) -> None:
    """Scenario, variant and speech: the options ``evaluate``, ``run`` and ``demonstrator`` share."""
    parser.add_argument("--scenario", default="paper2010", help="built-in scenario name or a scenario file")
    parser.add_argument("--variant", default="default", choices=["default", "paper"],
                        help="grouping and selection as printed (paper) or as measured best (default)")
    parser.add_argument("--speech", default="audio", choices=["audio", "oracle"],
                        help="audio through MFCC and DTW, or the label-derived oracle (an ablation)")
    parser.add_argument("--speech-dir", default=None, help="take every sound from this directory of WAV files")
    parser.add_argument("--trigger-words", default=None,
                        help="comma-separated words replacing the scenario's trigger words, in order; 'random': "
                             "other words for every seed, from the vocabulary (or the words of --speech-dir)")
    parser.add_argument("--speakers", default=None,
                        help="comma-separated speakers of --speech-dir: use only theirs, as if it held nothing else")
    parser.add_argument("--prototype-speakers", default=None,
                        help="comma-separated speakers of --speech-dir used only for the speech prototypes; "
                             "utterances come from the other speakers")
    parser.add_argument("--no-cache", action="store_true",
                        help="make every synthesized sound anew: neither read nor write the cache of sounds "
                             "($IMITLANG_CACHE_DIR/sounds, or the user's cache folder)")
