"""Command-line options of the distributed commands (no Zenoh here, so building the parser loads none).

Each role's options are declared once, here, and used by ``imitlang
<role>`` and by the launcher that starts the roles.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from imitlang.evaluation.options import (
    add_experiment_options,
    endpoint,
    file_in_existing_folder,
    non_negative_int,
    output_file,
    output_folder,
    run_id,
    seconds,
)

__all__ = ["add_role_options", "add_router_options", "add_learner_options", "add_robot_options",
           "add_demonstrator_options", "add_status_options", "add_run_options", "add_credentials_options",
           "add_teacher_options", "add_teach_options"]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
#: Where ``imitlang teach`` writes, when neither ``--out`` nor ``--resume`` says.
DEFAULT_TEACH_OUT = "recordings"
#: Seconds a role may be missing before the others count it as gone (``--grace``).
DEFAULT_GRACE = 30.0


def _add_auth_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--auth", default=None, metavar="DIR",
                        help="log in with the credentials in DIR (written by 'imitlang credentials')")


def add_role_options(parser: argparse.ArgumentParser) -> None:
    """What every role takes: the router, the run, its recording, its lifetime."""
    parser.add_argument("--connect", type=endpoint, default=DEFAULT_ENDPOINT,
                        help="router endpoint (default %(default)s)")
    parser.add_argument("--run", dest="run_id", type=run_id, required=True,
                        help="run id: keys live under imitlang/<run>/")
    parser.add_argument("--record", default=None, help="write this process's Rerun recording to this .rrd")
    parser.add_argument("--viewer", default=None, metavar="URL",
                        help="also stream the logging live to the Rerun viewer at URL (rerun+http://HOST:PORT/proxy)")
    parser.add_argument("--lifetime", type=seconds, default=900.0,
                        help="give up and exit after this many seconds (default %(default)s)")
    parser.add_argument("--grace", type=seconds, default=DEFAULT_GRACE,
                        help="seconds a role may be missing before it counts as gone (default %(default)s)")
    _add_auth_option(parser)


def add_router_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--listen", type=endpoint, default=DEFAULT_ENDPOINT,
                        help="endpoint to listen on (default %(default)s)")
    parser.add_argument("--lifetime", type=seconds, default=None, help="exit after this many seconds (default: never)")
    parser.add_argument("--auth", default=None, metavar="DIR",
                        help="authentication and access control from DIR/router.json5 ('imitlang credentials')")


def add_credentials_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=output_folder, required=True, metavar="DIR",
                        help="folder of router.json5 and <role>.json")
    parser.add_argument("--listen", type=endpoint, default="tcp/0.0.0.0:7447",
                        help="the router's endpoint written into router.json5 (default %(default)s)")
    parser.add_argument("--tls-ca", default=None, help="certificate authority (PEM) the roles trust: enables TLS")
    parser.add_argument("--tls-cert", default=None, help="the router's certificate (PEM), signed by --tls-ca")
    parser.add_argument("--tls-key", default=None, help="the router's private key (PEM)")
    parser.add_argument("--mount", default=None, metavar="PATH",
                        help="where DIR is mounted for the processes that read it (a container): "
                             "paths inside start there")


def add_learner_options(parser: argparse.ArgumentParser) -> None:
    add_role_options(parser)
    parser.add_argument("--data-dir", type=output_folder, default=None, metavar="DIR",
                        help="store what is taught here before acknowledging it; reload it on start")


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    add_role_options(parser)
    parser.add_argument("--resend", type=seconds, default=1.0,
                        help="publish the state again after this many s without a command (default %(default)s)")
    parser.add_argument("--give-up", type=seconds, default=120.0,
                        help="end an episode with no command for this long (default %(default)s)")


def _add_seed_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seed", type=non_negative_int, default=0, help="the experiment's seed (default 0)")


def add_demonstrator_options(parser: argparse.ArgumentParser) -> None:
    add_role_options(parser)
    add_experiment_options(parser)
    _add_seed_option(parser)
    parser.add_argument("--json", type=output_file, default=None, help="write the results here (default: none)")
    parser.add_argument("--wait", type=seconds, default=60.0, help="seconds to wait for the learner and robot")
    parser.add_argument("--learn-timeout", type=seconds, default=300.0)
    parser.add_argument("--episode-timeout", type=seconds, default=120.0)
    parser.add_argument("--incremental", action="store_true",
                        help="the learner groups the demonstrations as they arrive, in the seed's arrival order")
    parser.add_argument("--attempts", type=int, default=5,
                        help="times an episode is tried when faults interrupt it (default %(default)s)")


def add_status_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--connect", type=endpoint, default=DEFAULT_ENDPOINT)
    parser.add_argument("--run", dest="run_id", type=run_id, required=True)
    parser.add_argument("--role", default="learner", help="role to ask (default learner; '*' for all)")
    parser.add_argument("--timeout", type=seconds, default=5.0)
    parser.add_argument("--json", action="store_true")
    _add_auth_option(parser)


def add_run_options(parser: argparse.ArgumentParser) -> None:
    add_experiment_options(parser)
    _add_seed_option(parser)
    parser.add_argument("--out", type=output_folder, default="recordings",
                        help="folder of <run-id>.rrd and <run-id>.json")
    parser.add_argument("--run-id", type=run_id, default=None, help="default: seed<N>-<date>-<time>")
    parser.add_argument("--timeout", type=seconds, default=600.0, help="stop everything after this many seconds")
    parser.add_argument("--keep-parts", action="store_true", help="keep each process's own .rrd")
    parser.add_argument("--quiet", action="store_true", help="no progress lines from the roles")
    parser.add_argument("--grace", type=seconds, default=DEFAULT_GRACE,
                        help="seconds a role may be missing before the run counts it as gone (default %(default)s)")
    parser.add_argument("--incremental", action="store_true",
                        help="the learner groups the demonstrations as they arrive, one at a time "
                             "(default: all at once)")
    parser.add_argument("--viewer", nargs="?", const="spawn", default=None, metavar="URL",
                        help="stream every process live to a Rerun viewer: a new one, or the one at URL "
                             "(rerun+http://HOST:PORT/proxy); the .rrd files are written as well")


def _add_teaching_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default="paper2010",
                        help="the table: a built-in scenario's name or a scenario file (default %(default)s)")
    parser.add_argument("--variant", default="default", choices=["default", "paper"], help="the learner variant")
    parser.add_argument("--port", type=int, default=8080,
                        help="the page's port on 127.0.0.1 (default %(default)s; 0: any free port)")
    parser.add_argument("--url-file", type=file_in_existing_folder, default=None, metavar="FILE",
                        help="also write the page's URL (with its secret token) to FILE, readable by its owner only")
    _add_seed_option(parser)


def add_teacher_options(parser: argparse.ArgumentParser) -> None:
    add_role_options(parser)
    _add_teaching_options(parser)
    parser.add_argument("--session", default=None, metavar="FILE",
                        help="write the session's data set here (a zip) when teaching ends")
    parser.add_argument("--data-dir", type=output_folder, default=None, metavar="DIR",
                        help="keep the session here as it is taught; take it up again on start")


def teaching_data_folder(text: str) -> str:
    """An argparse type: the data folder of an earlier ``imitlang teach``, ``OUT/<run-id>.data``, holding a session.

    Its ``teacher/`` folder must hold something (the teacher writes it from
    the environment sounds on). The ``--out`` folder that holds it is
    refused, naming the data folders in it that hold a session.
    """
    path = Path(text).expanduser()
    if not text or not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is not a folder")
    try:
        holds = (path / "teacher").is_dir() and any((path / "teacher").iterdir())
        inside = sorted(str(p) for p in path.glob("*.data") if (p / "teacher").is_dir())
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{text!r} cannot be read ({exc.strerror})") from None
    if not holds and inside:
        raise argparse.ArgumentTypeError(f"{text!r} is an output folder: name the session's data folder in it, "
                                         f"{' or '.join(inside[:3])}{' or ...' if len(inside) > 3 else ''}")
    if not holds:
        raise argparse.ArgumentTypeError(f"{text!r} holds no teaching session (no teacher/ folder of "
                                         "'imitlang teach' in it)")
    name = path.resolve().name
    if not name.endswith(".data"):
        raise argparse.ArgumentTypeError(f"{text!r} is not a <run-id>.data folder of 'imitlang teach'")
    run_id(name[: -len(".data")])
    return text


def add_teach_options(parser: argparse.ArgumentParser) -> None:
    _add_teaching_options(parser)
    parser.add_argument("--out", type=output_folder, default=None,
                        help=f"folder of <run-id>.rrd and <run-id>.session.zip (default {DEFAULT_TEACH_OUT}; "
                             "with --resume, the data folder's)")
    parser.add_argument("--run-id", type=run_id, default=None,
                        help="default: teach-<date>-<time> (with --resume, the data folder's)")
    parser.add_argument("--resume", type=teaching_data_folder, default=None, metavar="DIR",
                        help="take up the session of an earlier 'imitlang teach' whose teacher stopped, from its data "
                             "folder OUT/<run-id>.data: the same demonstrations, tasks and episodes")
    parser.add_argument("--timeout", type=seconds, default=12 * 3600.0,
                        help="stop after this many seconds (default 12 h)")
    parser.add_argument("--grace", type=seconds, default=DEFAULT_GRACE,
                        help="seconds a role may be missing before it counts as gone (default %(default)s)")
    parser.add_argument("--viewer", nargs="?", const="spawn", default=None, metavar="URL",
                        help="stream every process live to a Rerun viewer: a new one, or the one at URL")
