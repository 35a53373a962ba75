"""The lifecycle manager's waits without DDS: a lost response (rmw_fastrtps drops one whose client's
reader the server has not yet discovered) is followed up, never waited for until the timeout."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from lca_ros.api import manager
from lca_ros.api.manager import LifecycleError, LifecycleManager


class _Future:
    def __init__(self, value=None, done: bool = True) -> None:
        self.value, self._done = value, done

    def done(self) -> bool:
        return self._done

    def result(self):
        return self.value


class _Node:
    """Lifecycle services of one node ``/n`` whose answers the test scripts: ``state`` (its label),
    ``lose`` (how many of each service's next answers are lost), ``refuse`` (a transition fails)."""

    def __init__(self, state: str, lose_get: int = 0, lose_change: int = 0, refuse: bool = False) -> None:
        self.state, self.lose = state, {"get_state": lose_get, "change_state": lose_change}
        self.refuse, self.calls = refuse, {"get_state": 0, "change_state": 0}
        self.rclpy_node = self

    def create_client(self, _type, name: str):
        service = name.rsplit("/", 1)[1]
        return SimpleNamespace(call_async=lambda req, service=service: self._call(service, req))

    def _call(self, service: str, req):
        self.calls[service] += 1
        if service == "change_state" and not self.refuse:
            self.state = manager.TARGET[req.transition.label]
        lost = self.lose[service] > 0
        self.lose[service] -= lost
        value = (SimpleNamespace(current_state=SimpleNamespace(label=self.state)) if service == "get_state"
                 else SimpleNamespace(success=not self.refuse))
        return _Future(value, done=not lost)


def _manager(node: _Node, clock: list) -> LifecycleManager:
    def spin(period: float) -> None:
        clock[0] += period

    return LifecycleManager(node, ["/n"], spin)


@pytest.fixture
def clock(monkeypatch):
    t = [0.0]
    monkeypatch.setattr(manager.time, "monotonic", lambda: t[0])
    return t


def test_a_lost_get_state_answer_is_asked_again(clock):
    node = _Node("unconfigured", lose_get=2)
    assert _manager(node, clock).states(timeout=5.0) == {"/n": "unconfigured"}
    assert node.calls["get_state"] == 3 and clock[0] < 3 * manager.ASK_AGAIN_S + 0.1


def test_a_transition_whose_answer_was_lost_is_read_from_the_state(clock):
    node = _Node("unconfigured", lose_change=1, lose_get=1)
    _manager(node, clock).transition("configure", timeout=10.0)
    assert node.state == "inactive" and node.calls["change_state"] == 1  # never sent twice


def test_a_refused_transition_and_a_node_that_never_answers_still_fail(clock):
    with pytest.raises(LifecycleError, match="configure failed on /n"):
        _manager(_Node("unconfigured", refuse=True), clock).transition("configure")
    with pytest.raises(LifecycleError, match="get_state: no answer from /n within 5 s"):
        _manager(_Node("active", lose_get=10**6), clock).states(timeout=5.0)
