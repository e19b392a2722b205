"""Who may say what on the bus: credentials, the router's access control, TLS.

``imitlang credentials --out DIR`` writes what a secured run needs:

* ``DIR/router.json5``: a Zenoh router configuration (the project's router
  and the official ``eclipse/zenoh`` image read the same file) with
  user/password authentication (``DIR/users.txt``) and an access-control
  list that denies everything but what :data:`RULES` allows;
* ``DIR/<role>.json``: the user name and password of each role (readable by
  its owner only), and the certificate authority to trust with TLS.

The rules, per role (keys under ``imitlang/<any run>/``):

* demonstrator: sends the setup, sounds, demonstrations, learn requests,
  scenes, episode setups and ``control``; asks for outcomes and status;
* teacher: the same as the demonstrator (a person teaching through the
  page), and it may subscribe to robot states, to draw the robot's path;
* learner: answers what the demonstrator sends; the only one that may
  publish robot commands;
* robot: answers episode setups and outcome requests; the only one that may
  publish robot states and episode outcomes;
* status: may only ask for status.

A client without credentials, or with wrong ones, cannot connect at all;
with the credentials of a role it can do that role's part and nothing else:
what it may not send is dropped by the router, before any other process
sees it.

Nothing here imports Zenoh: the configurations are plain JSON.
"""

from __future__ import annotations

import json
import os
import secrets
from pathlib import Path

__all__ = ["ROLES", "RULES", "write_credentials", "write_private", "router_auth", "client_auth", "read_role", "serve"]

ROLES = ("demonstrator", "teacher", "learner", "robot", "status")
_PREFIX = "imitlang/*/"

# (messages the role may send into the router, keys); everything the role receives is then the
# reply to its own queries and what the others may send to it, allowed on egress for its subscriptions
_TEACHING_KEYS = ["learner/setup", "sound/*", "demo/*", "learner/learn", "learner/holds", "scene/*", "robot/setup/*",
                  "episode/*", "status/*"]
RULES = {
    "demonstrator": {
        "query": _TEACHING_KEYS,
        "put": ["control", "score/*", "error/demonstrator"],
        "declare_subscriber": ["episode/*", "score/*", "error/*", "learner/holds"],
        "declare_queryable": ["status/demonstrator"],
        "reply": ["status/demonstrator"],
        "liveliness_token": ["alive/demonstrator"],
    },
    "learner": {
        "declare_queryable": ["learner/setup", "sound/*", "demo/*", "learner/learn", "learner/holds", "scene/*",
                              "status/learner"],
        "reply": ["learner/setup", "sound/*", "demo/*", "learner/learn", "learner/holds", "scene/*", "status/learner"],
        "put": ["robot/command", "learner/holds", "error/learner"],
        "declare_subscriber": ["robot/state", "control"],
        "liveliness_token": ["alive/learner"],
    },
    "robot": {
        "declare_queryable": ["robot/setup/*", "episode/*", "status/robot"],
        "reply": ["robot/setup/*", "episode/*", "status/robot"],
        "put": ["robot/state", "episode/*", "error/robot"],
        "declare_subscriber": ["robot/command", "control"],
        "liveliness_token": ["alive/robot"],
    },
    "status": {
        "query": ["status/*"],
    },
}
RULES["teacher"] = {k: [v.replace("demonstrator", "teacher") for v in vs] for k, vs in RULES["demonstrator"].items()}
RULES["teacher"]["declare_subscriber"].append("robot/state")  # the page draws the robot's path as it moves
for _rules in RULES.values():  # every role may watch who is alive
    _rules["declare_liveliness_subscriber"] = ["alive/*"]
    _rules["liveliness_query"] = ["alive/*"]

#: What the router may pass on to a role (egress): the messages of the others that its part needs.
_RECEIVES = ["put", "query", "reply", "liveliness_token", "declare_subscriber", "declare_queryable",
             "declare_liveliness_subscriber", "liveliness_query"]


def _keys(keys: list[str]) -> list[str]:
    return [_PREFIX + k for k in keys]


def access_control() -> dict:
    """The router's access-control list: deny by default, allow :data:`RULES`."""
    rules, policies = [], []
    for role, allowed in RULES.items():
        ids = []
        for message, keys in allowed.items():
            rule_id = f"{role}-sends-{message}"
            rules.append({"id": rule_id, "permission": "allow", "flows": ["ingress"], "messages": [message],
                          "key_exprs": _keys(keys)})
            ids.append(rule_id)
        rules.append({"id": f"{role}-receives", "permission": "allow", "flows": ["egress"], "messages": _RECEIVES,
                      "key_exprs": ["imitlang/**"]})
        ids.append(f"{role}-receives")
        policies.append({"id": f"{role}-policy", "rules": ids, "subjects": [role]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": role, "usernames": [role]} for role in ROLES], "policies": policies}


def write_credentials(out: str | Path, tls: dict | None = None, listen: str = "tcp/0.0.0.0:7447",
                      mount: str | None = None) -> dict:
    """Write the router configuration, the users file and one credentials file per role.

    Parameters
    ----------
    out : path
    tls : dict, optional
        ``{"ca": CA.pem, "cert": server.pem, "key": server.key}``, files the
        user made; the router then listens on TLS and every role trusts the CA.
    listen : str
        The router's endpoint in the configuration (the project's router
        replaces it with its ``--listen``).
    mount : str, optional
        Where ``out`` will be seen by the processes that read it (a
        container's mount point): the paths written inside the files start
        there. The TLS files must then be in ``out`` too.

    Returns
    -------
    paths : dict
        ``router``, ``users`` and one entry per role.
    """
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)

    def seen(path: str | Path) -> str:
        path = Path(path).resolve()
        if mount is None:
            return str(path)
        if path.parent != out:
            raise ValueError(f"--mount {mount}: {path} must be in --out {out} to be seen there")
        return f"{mount.rstrip('/')}/{path.name}"

    passwords = {role: secrets.token_urlsafe(24) for role in ROLES}
    users = out / "users.txt"
    write_private(users, "".join(f"{role}:{pw}\n" for role, pw in passwords.items()))
    router = {
        "mode": "router",
        "listen": {"endpoints": [listen if tls is None else listen.replace("tcp/", "tls/", 1)]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": seen(users)}}},
        "access_control": access_control(),
    }
    if tls is not None:
        router["transport"]["link"] = {"tls": {"root_ca_certificate": seen(tls["ca"]),
                                               "listen_certificate": seen(tls["cert"]),
                                               "listen_private_key": seen(tls["key"])}}
    paths = {"router": out / "router.json5", "users": users}
    write_private(paths["router"], json.dumps(router, indent=2) + "\n")
    for role, pw in passwords.items():
        entry = {"user": role, "password": pw}
        if tls is not None:
            entry["tls_ca"] = seen(tls["ca"])
        paths[role] = out / f"{role}.json"
        write_private(paths[role], json.dumps(entry, indent=2) + "\n")
    return paths


def write_private(path: str | Path, text: str) -> None:
    """Write a secret to ``path``, readable and writable by its owner only (mode 0600), whether or not the file
    was there: a new file of that mode in the same folder, then renamed over the path (an existing file, of any
    mode, is replaced whole, never left half written or with its old mode)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    fd = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def read_role(auth_dir: str | Path, role: str) -> dict:
    """A role's credentials from ``auth_dir`` (one-line errors naming the file)."""
    path = Path(auth_dir) / f"{role}.json"
    try:
        entry = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"--auth {auth_dir}: no credentials for the {role} ({path} is missing)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"--auth {auth_dir}: {path} is not JSON ({exc.msg})") from None
    if not {"user", "password"} <= set(entry):
        raise ValueError(f"--auth {auth_dir}: {path} needs 'user' and 'password'")
    return entry


def router_auth(auth_dir: str | Path) -> dict:
    """The router configuration of ``auth_dir`` (``router.json5``), as a dict."""
    path = Path(auth_dir) / "router.json5"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"--auth {auth_dir}: no router configuration ({path} is missing)") from None


def client_auth(auth_dir: str | Path, role: str) -> dict:
    """Zenoh configuration entries (``key -> JSON value``) that make a client ``role``."""
    entry = read_role(auth_dir, role)
    out = {"transport/auth/usrpwd/user": entry["user"], "transport/auth/usrpwd/password": entry["password"]}
    if entry.get("tls_ca"):
        out["transport/link/tls/root_ca_certificate"] = entry["tls_ca"]
    return out


def serve(args) -> int:
    """``imitlang credentials --out DIR [--listen EP] [--tls-ca CA --tls-cert CERT --tls-key KEY]``."""
    given = [args.tls_ca, args.tls_cert, args.tls_key]
    if any(given) and not all(given):
        raise ValueError("--tls-ca, --tls-cert and --tls-key go together (TLS needs all three)")
    tls = None
    if all(given):
        for option, path in zip(("--tls-ca", "--tls-cert", "--tls-key"), given):
            if not Path(path).is_file():
                raise ValueError(f"{option} {path}: no such file")
        tls = {"ca": args.tls_ca, "cert": args.tls_cert, "key": args.tls_key}
    paths = write_credentials(args.out, tls, args.listen, args.mount)
    print(f"wrote {paths['router']} (the router's: imitlang router --auth {Path(args.out)}) and the credentials of "
          + ", ".join(ROLES) + f" in {Path(args.out)}")
    return 0
