"""Who may say what: credentials, the router's access control, TLS, network namespaces, compose.

The stranger tests run the real experiment on a secured deployment
(:mod:`deployment`) while other clients, without credentials, with wrong
ones, or with those of another role, send valid fakes of everything; the
results must equal the undisturbed run's, and what the access control
drops must never reach the learner or the robot.
"""

import json
import os
import shutil
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from deployment import ENV, ROOT, Deployment, free_port, same_results

SEED = 0


# -- the files ---------------------------------------------------------------
def test_existing_secret_files_of_mode_0644_are_rewritten_private(tmp_path):
    from imitlang.services.security import write_credentials, write_private

    out = tmp_path / "auth"
    out.mkdir()
    for name in ("users.txt", "learner.json", "router.json5"):
        (out / name).write_text("STALE, readable by all\n")
        (out / name).chmod(0o644)
    paths = write_credentials(out)
    for name in ("users.txt", "learner.json", "router.json5"):
        assert stat.S_IMODE((out / name).stat().st_mode) == 0o600, name
        assert "STALE" not in (out / name).read_text()
    url = tmp_path / "url"
    url.write_text("old\n")
    url.chmod(0o644)
    write_private(url, "http://127.0.0.1:1/?token=t\n")  # what teacher --url-file writes
    assert stat.S_IMODE(url.stat().st_mode) == 0o600 and url.read_text() == "http://127.0.0.1:1/?token=t\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["auth", "url"]  # no temporary file left
    assert paths["users"] == out / "users.txt"


def test_credentials_are_private_and_the_access_control_denies_by_default(tmp_path):
    from imitlang.services.security import ROLES, write_credentials

    paths = write_credentials(tmp_path / "auth")
    for role in ROLES:
        assert stat.S_IMODE(paths[role].stat().st_mode) == 0o600
        assert json.loads(paths[role].read_text())["user"] == role
    assert stat.S_IMODE(paths["users"].stat().st_mode) == 0o600
    router = json.loads(paths["router"].read_text())
    acl = router["access_control"]
    assert acl["enabled"] and acl["default_permission"] == "deny"
    senders = {r["id"]: r for r in acl["rules"]}
    only = {"robot/command": "learner", "robot/state": "robot"}
    for key, role in only.items():
        allowed = {rid.split("-sends-")[0] for rid, r in senders.items()
                   if "put" in r["messages"] and "ingress" in r["flows"] and f"imitlang/*/{key}" in r["key_exprs"]}
        assert allowed == {role}, key
    passwords = {json.loads(paths[r].read_text())["password"] for r in ROLES}
    assert len(passwords) == len(ROLES)
    again = write_credentials(tmp_path / "auth2")
    assert json.loads(again["robot"].read_text())["password"] != json.loads(paths["robot"].read_text())["password"]


def test_credentials_command_names_a_missing_tls_file(tmp_path):
    done = subprocess.run([sys.executable, "-m", "imitlang", "credentials", "--out", str(tmp_path / "a"), "--tls-ca",
                           str(tmp_path / "ca.pem"), "--tls-cert", "x", "--tls-key", "y"],
                          cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip().count("\n") == 0 and "--tls-ca" in done.stderr


def test_compose_uses_the_official_router_with_the_credentials_it_mounts(tmp_path):
    import yaml

    from imitlang.cli import build_parser
    from imitlang.services.security import write_credentials

    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    services = compose["services"]
    router = services["router"]
    assert router["image"].startswith("eclipse/zenoh:")
    mount = {v.split(":")[1]: v.split(":")[0] for v in router["volumes"]}
    config_path = router["command"][router["command"].index("-c") + 1]
    folder = str(Path(config_path).parent)
    assert mount[folder] == "./auth"
    paths = write_credentials(tmp_path / "auth", mount=folder)
    written = json.loads(paths["router"].read_text())
    assert written["transport"]["auth"]["usrpwd"]["dictionary_file"] == f"{folder}/users.txt"
    assert written["access_control"]["default_permission"] == "deny"
    parser = build_parser()
    for name, service in services.items():
        if name == "router":
            continue
        argv = service["command"]
        args = parser.parse_args(argv)  # every imitlang command and option named exists
        assert args.command == name
        assert args.auth == folder and args.connect == "tcp/router:7447"
        assert any(v.endswith(f":{folder}:ro") for v in service["volumes"])


# -- strangers -----------------------------------------------------------------
def _open(deployment: Deployment, role: str | None, auth: Path | None = None, timeout_ms: int = 3000):
    import zenoh

    from imitlang.services.bus import client_config

    credentials = None if role is None else str(auth or deployment.auth)
    return zenoh.open(client_config(deployment.connect, timeout_ms, credentials, role))


def test_a_client_without_or_with_wrong_credentials_cannot_connect(tmp_path, scenario_file):
    import zenoh

    with Deployment(tmp_path, scenario_file) as d:
        d.start("router")
        d.wait_for("router", "listening on", 20)
        with pytest.raises(zenoh.ZError):
            _open(d, None)
        wrong = tmp_path / "wrong"
        wrong.mkdir()
        entry = json.loads((d.auth / "demonstrator.json").read_text())
        (wrong / "demonstrator.json").write_text(json.dumps({**entry, "password": entry["password"][::-1]}))
        with pytest.raises(zenoh.ZError):
            _open(d, "demonstrator", wrong)
        (wrong / "learner.json").write_text(json.dumps({"user": "stranger", "password": "secret"}))
        with pytest.raises(zenoh.ZError):
            _open(d, "learner", wrong)
        with _open(d, "status"):  # the right ones do
            pass


def _status(deployment: Deployment, role: str) -> dict:
    """The status of a role, asked with the status credentials."""
    from imitlang.io.protocol import Keys, StatusMessage, decode

    with _open(deployment, "status") as session:
        replies = [r for r in session.get(Keys(deployment.run_id).status(role), timeout=5.0) if r.ok is not None]
    assert replies, f"the {role} did not answer status/{role}"
    return decode(StatusMessage, replies[0].ok.payload.to_bytes()).model_dump()


class Stranger(threading.Thread):
    """Sends valid fakes of everything, again and again, with the credentials of ``role``."""

    def __init__(self, deployment: Deployment, role: str, fakes) -> None:
        super().__init__(daemon=True)
        self.session = _open(deployment, role, timeout_ms=10000)
        from imitlang.io.protocol import Keys

        self.keys = Keys(deployment.run_id)
        self.fakes = fakes
        self.answered: list[str] = []
        self.refused: list[str] = []
        self.sent = 0
        self.done = threading.Event()
        self.paused = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            if not self.paused.is_set():
                for kind, key, payload in self.fakes(self.keys):
                    self.sent += 1
                    if kind == "put":
                        self.session.put(key, payload)
                        continue
                    for reply in self.session.get(key, payload=payload, timeout=1.0):
                        (self.answered if reply.ok is not None else self.refused).append(key)
            time.sleep(0.3)

    def stop(self) -> None:
        self.done.set()
        self.join(10)
        self.session.close()


def _teaching_fakes(keys):
    """What a stranger would send the learner: demonstrations, sounds, a setup, learning, scenes, a stop."""
    import numpy as np

    from imitlang.io.protocol import (
        Control,
        DemonstrationMessage,
        ExperimentSetup,
        LearnRequest,
        SceneMessage,
        SoundMessage,
        encode,
    )

    rng = np.random.default_rng(1)
    hand = np.cumsum(rng.normal(size=(50, 2)), axis=0)
    fakes = [("get", keys.demo(f"demo-{i:03d}"),
              encode(DemonstrationMessage.from_arrays(f"demo-{i:03d}", i, hand, (1.0, 2.0), speech=[0.0, 0.0, 0.0])))
             for i in range(0, 20, 3)]
    fakes += [
        ("get", keys.sound("env-000"), encode(SoundMessage(id="env-000", index=0, sample_rate=8000,
                                                           samples=[0.1] * 800))),
        ("get", keys.learner_setup, encode(ExperimentSetup(seed=99, variant="paper", n_demonstrations=1))),
        ("get", keys.learner_learn, encode(LearnRequest(demonstration_ids=["demo-000"]))),
        ("get", keys.scene(99), encode(SceneMessage(episode=99, hand_start=(0, 0), object_position=(1, 1),
                                                    speech=[0, 0, 0]))),
        ("get", keys.scene(1), encode(SceneMessage(episode=1, hand_start=(0, 0), object_position=(1, 1),
                                                   speech=[0, 0, 0]))),
        ("put", keys.control, encode(Control(command="stop", reason="a stranger"))),
    ]
    return fakes


def _robot_fakes(keys):
    """What would move the robot or end an episode: commands for every tick, states, outcomes."""
    from imitlang.io.protocol import EpisodeOutcome, RobotCommand, RobotState, encode

    fakes = [("put", keys.robot_command, encode(RobotCommand(episode=e, tick=t, displacement=(5.0, -5.0),
                                                             direction=(1.0, 0.0), amplitude=5.0)))
             for e in range(5) for t in range(0, 600, 3)]
    fakes += [("put", keys.robot_state, encode(RobotState(episode=e, tick=0, step=0, hand=(0, 0), velocity=(0, 0),
                                                          object_position=(0, 0)))) for e in range(5)]
    fakes += [("put", keys.episode(e), encode(EpisodeOutcome(episode=e, ticks=1, path=[(0, 0), (1, 1)],
                                                             ended_by="laps"))) for e in range(5)]
    return fakes


def test_strangers_and_other_roles_change_nothing_that_was_taught(tmp_path, scenario_file, undisturbed):
    from imitlang.io.protocol import DemonstrationMessage, encode

    with Deployment(tmp_path, scenario_file) as d:
        d.start("router")
        d.wait_for("router", "listening on", 20)
        strangers = [Stranger(d, "robot", lambda k: _teaching_fakes(k)),
                     Stranger(d, "status", lambda k: _teaching_fakes(k) + _robot_fakes(k)),
                     Stranger(d, "demonstrator", _robot_fakes)]
        for s in strangers:
            s.start()
        for role in ("learner", "robot", "demonstrator"):
            d.start(role)
        # with the demonstrator's own credentials, what the learner's limits refuse: an id not announced, and a
        # different demonstration under an id it holds
        d.wait_for("learner", "(20 of 20)", 120)
        import numpy as np

        hand = np.cumsum(np.ones((30, 2)), axis=0)
        limits = Stranger(d, "demonstrator", lambda k: [
            ("get", k.demo("demo-999"), encode(DemonstrationMessage.from_arrays("demo-999", 0, hand, (0, 0),
                                                                                speech=[0, 0, 0]))),
            ("get", k.demo("demo-004"), encode(DemonstrationMessage.from_arrays("demo-004", 4, hand, (0, 0),
                                                                                speech=[0, 0, 0])))])
        limits.start()
        deadline = time.monotonic() + 60
        while len(limits.refused) < 4 and time.monotonic() < deadline:
            time.sleep(0.1)
        for s in (*strangers, limits):
            s.paused.set()
        time.sleep(1.0)
        learner, robot = _status(d, "learner"), _status(d, "robot")
        for s in (*strangers, limits):
            s.paused.clear()
        code, record = d.finish()
        for s in (*strangers, limits):
            s.stop()
        assert code == 0, d.output()[-4000:]
        assert same_results(record, undisturbed) == []
        assert record["episodes_redone"] == 0
        for s in strangers:  # nothing they asked was even seen: no answer, no refusal
            assert s.sent > 0 and s.answered == [] and s.refused == [], s.session
        assert limits.answered == [] and len(limits.refused) > 0
        assert learner["refusals"].keys() == {"conflict", "not announced"}, learner
        assert learner["errors"] == sum(learner["refusals"].values())
        assert learner["demonstrations"] == 20
        assert robot["errors"] == 0


# -- TLS -----------------------------------------------------------------------
def _certificates(folder: Path) -> dict:
    """A certificate authority and a server certificate it signs (for 127.0.0.1 and localhost)."""
    if shutil.which("openssl") is None:
        pytest.skip("no openssl command to make the test's certificates")

    def openssl(*args):
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True, timeout=60)

    openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
            "-subj", "/CN=imitlang test CA")
    openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out", "server.csr", "-subj",
            "/CN=localhost")
    (folder / "san.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial", "-out",
            "server.pem", "-days", "2", "-extfile", "san.ext")
    return {"ca": folder / "ca.pem", "cert": folder / "server.pem", "key": folder / "server.key"}


def test_over_tls_the_run_completes_and_equals_the_undisturbed_one(tmp_path, scenario_file, undisturbed):
    tls = _certificates(tmp_path)
    port = free_port()
    endpoints = {"listen": f"tls/127.0.0.1:{port}", "connect": f"tls/localhost:{port}"}
    with Deployment(tmp_path, scenario_file, tls=tls, endpoints=endpoints) as d:
        assert json.loads((d.auth / "router.json5").read_text())["transport"]["link"]["tls"]
        d.start_all()
        code, record = d.finish()
        assert code == 0, d.output()[-4000:]
        assert same_results(record, undisturbed) == []
        with pytest.raises(Exception):  # plain TCP to the TLS port is no way in
            import zenoh

            from imitlang.services.bus import client_config

            zenoh.open(client_config(f"tcp/127.0.0.1:{port}", 3000, str(d.auth), "status"))


# -- across machines -----------------------------------------------------------
NAMESPACES = {"router": "iml-router", "learner": "iml-learner", "robot": "iml-robot", "demonstrator": "iml-demo"}
#: 198.18.0.0/15 is the range set aside for network tests (RFC 2544).
SUBNET = {"learner": 1, "robot": 2, "demonstrator": 3}


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=30)


@pytest.fixture
def namespaces():
    """The router and each role in a network namespace of its own, joined to the router's by a veth pair."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and the ip command")
    tag = f"{os.getpid() % 10000}"
    names = {role: f"{ns}-{tag}" for role, ns in NAMESPACES.items()}
    made = []
    try:
        for ns in names.values():
            done = _ip("netns", "add", ns, check=False)
            if done.returncode != 0:
                pytest.skip(f"cannot make a network namespace: {done.stderr.strip()}")
            made.append(ns)
            _ip("-n", ns, "link", "set", "lo", "up")
        router_ns = names["router"]
        links = {}
        for role, n in SUBNET.items():
            outer, inner = f"vr{n}-{tag}", f"vl{n}-{tag}"
            _ip("link", "add", outer, "netns", router_ns, "type", "veth", "peer", "name", inner, "netns", names[role])
            _ip("-n", router_ns, "addr", "add", f"198.18.{n}.1/24", "dev", outer)
            _ip("-n", router_ns, "link", "set", outer, "up")
            _ip("-n", names[role], "addr", "add", f"198.18.{n}.2/24", "dev", inner)
            _ip("-n", names[role], "link", "set", inner, "up")
            links[role] = (router_ns, outer)
        yield names, links
    finally:
        for ns in made:
            _ip("netns", "del", ns, check=False)


def test_across_network_namespaces_with_a_link_cut_for_5_s(tmp_path, scenario_file, undisturbed, namespaces):
    names, links = namespaces
    wrap = {role: ["ip", "netns", "exec", ns] for role, ns in names.items()}
    endpoints = {"listen": "tcp/0.0.0.0:7447", "connect": "tcp/198.18.1.1:7447"}
    with Deployment(tmp_path, scenario_file, wrap=wrap, endpoints=endpoints, grace=30.0) as d:
        for role, n in SUBNET.items():  # each role reaches the router on its own link
            d.argv[role][d.argv[role].index("--connect") + 1] = f"tcp/198.18.{n}.1:7447"
        d.start_all()
        d.wait_for("demonstrator", "episode 0:", 120)
        ns, link = links["learner"]
        _ip("-n", ns, "link", "set", link, "down")
        time.sleep(5.0)
        _ip("-n", ns, "link", "set", link, "up")
        code, record = d.finish()
        assert code == 0, d.output()[-4000:]
        assert same_results(record, undisturbed) == []
        hosts = {p["role"] for p in record["processes"]}
        assert hosts == {"demonstrator", "learner", "robot"}
