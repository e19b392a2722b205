"""``Service.request``: a timeout is a miss to retry, a role's refusal ends it (one piece, a stand-in session)."""

from types import SimpleNamespace

import pytest

from imitlang.io.protocol import ErrorMessage, ProtocolError, StatusMessage, encode
from imitlang.services.bus import Service, is_refusal


class _Payload:
    def __init__(self, data: bytes) -> None:
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


def _ok(message):
    return SimpleNamespace(ok=SimpleNamespace(payload=_Payload(encode(message))), err=None)


def _err(data: bytes):
    return SimpleNamespace(ok=None, err=SimpleNamespace(payload=_Payload(data)))


class _Session:
    """Answers each ``get`` with the next list of replies."""

    def __init__(self, *answers) -> None:
        self.answers = list(answers)
        self.gets = 0

    def get(self, key, **options):
        self.gets += 1
        return iter(self.answers.pop(0))


def _service(session) -> Service:
    service = Service.__new__(Service)
    service.session, service.role, service.requests_asked_again = session, "demonstrator", 0
    return service


STATUS = StatusMessage(role="learner", pid=1, host="h", state="ready")


def test_zenoh_timeout_replies_are_misses_retried_until_answered(capsys, monkeypatch):
    monkeypatch.setattr("imitlang.services.bus.time.sleep", lambda s: None)
    session = _Session([_err(b"Timeout")], [_err(b"Timeout")], [_ok(STATUS)])
    assert _service(session).request("imitlang/r/learner/status", None, StatusMessage, timeout=1.0) == STATUS
    assert session.gets == 3
    log = capsys.readouterr().out
    assert "try 1" in log and "try 2" in log and "asking again" in log


def test_a_refusal_ends_the_request_with_its_problem(monkeypatch):
    monkeypatch.setattr("imitlang.services.bus.time.sleep", lambda s: None)
    refusal = encode(ErrorMessage(role="learner", key="k", problem="a different demonstration under the id"))
    session = _Session([_err(refusal)], [_ok(STATUS)])
    with pytest.raises(ProtocolError, match="refused: .*a different demonstration"):
        _service(session).request("k", None, StatusMessage)
    assert session.gets == 1


def test_timeouts_until_the_deadline_give_a_timeout_error(monkeypatch):
    monkeypatch.setattr("imitlang.services.bus.time.sleep", lambda s: None)
    clock = iter(range(0, 1000, 5))
    monkeypatch.setattr("imitlang.services.bus.time.monotonic", lambda: next(clock))
    session = _Session(*[[_err(b"Timeout")]] * 50)
    with pytest.raises(TimeoutError, match="within 30 s"):
        _service(session).request("k", None, StatusMessage, timeout=5.0, deadline=30.0)


@pytest.mark.parametrize("payload, refusal", [
    (b"Timeout", False), (b"", False), (b"\xff\xfe", False), (b"[1, 2]", False),
    (encode(ErrorMessage(role="robot", key="k", problem="p")), True)])
def test_is_refusal(payload, refusal):
    assert is_refusal(payload) is refusal
