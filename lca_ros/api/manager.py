"""Drive a serving graph's managed nodes through their lifecycle, as nav2's lifecycle_manager does.

:class:`LifecycleManager` calls each node's ``lifecycle_msgs`` services (``<node>/change_state``,
``<node>/get_state``): :meth:`~LifecycleManager.bring_up` configures every node (each builds and
compiles its layer), then activates them; :meth:`~LifecycleManager.bring_down` deactivates and shuts
them down (each process then exits 0). A transition that fails, or a node that does not answer
within the timeout, is a :class:`LifecycleError` naming the node. ``lca-ros launch --serve`` and
``lca-ros manage`` (the launch file's ``serve:=true``) use it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from ..graph.msgs import message_class
from ..graph.node import ASK_AGAIN_S, Asking

__all__ = ["LifecycleError", "LifecycleManager", "TARGET"]

#: the state each transition ends in (lifecycle_msgs' primary states)
TARGET = {"configure": "inactive", "activate": "active", "deactivate": "inactive", "cleanup": "unconfigured",
          "shutdown": "finalized"}


class LifecycleError(RuntimeError):
    """A node's transition failed or it did not answer: ``node`` names it."""

    def __init__(self, message: str, node: str) -> None:
        super().__init__(message)
        self.node = node


class LifecycleManager:
    """The lifecycle clients of ``names`` (full node names) on ``node`` (a RosNode); ``spin(period)``
    runs its executor, ``check()`` raises for a node process that died (both the caller's)."""

    def __init__(self, node, names, spin: Callable[[float], None], check: Callable[[], None] = lambda: None) -> None:
        self.ChangeState = message_class("lifecycle_msgs/srv/ChangeState")
        self.GetState = message_class("lifecycle_msgs/srv/GetState")
        self.names, self.spin, self.check = list(names), spin, check
        n = node.rclpy_node
        self.change = {name: n.create_client(self.ChangeState, f"{name}/change_state") for name in self.names}
        self.get = {name: n.create_client(self.GetState, f"{name}/get_state") for name in self.names}

    def _wait(self, done: Callable[[], list], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while True:
            missing = done()
            if not missing:
                return
            if time.monotonic() > deadline:
                raise LifecycleError(f"{what}: no answer from {', '.join(missing)} within {timeout:g} s", missing[0])
            self.check()
            self.spin(0.05)

    def wait_for_services(self, timeout: float) -> None:
        self._wait(lambda: [n for n in self.names if not (self.change[n].service_is_ready()
                                                           and self.get[n].service_is_ready())],
                   timeout, "the lifecycle services")

    def _asking(self, names) -> Callable[[], dict[str, str]]:
        """A poll of the lifecycle states of ``names``: each call returns the labels answered so far
        (a node whose answer has not come is asked again: :class:`~lca_ros.graph.node.Asking`)."""
        asks = {n: Asking(self._get_state(n)) for n in names}
        got: dict[str, str] = {}

        def poll() -> dict[str, str]:
            for n in names:
                if n not in got and (answer := asks[n].poll()) is not None:
                    got[n] = answer.current_state.label
            return got

        return poll

    def _get_state(self, name: str) -> Callable:
        return lambda: self.get[name].call_async(self.GetState.Request())

    def states(self, timeout: float = 5.0) -> dict[str, str]:
        """Each node's lifecycle state label now."""
        poll = self._asking(self.names)
        self._wait(lambda: [n for n in self.names if n not in poll()], timeout, "get_state")
        got = poll()
        return {n: got[n] for n in self.names}

    def transition(self, label: str, names=None, timeout: float = 30.0) -> None:
        """Transition ``label`` (``configure``, ``activate``, ``deactivate``, ``cleanup``,
        ``shutdown``) of ``names`` (default: all), all at once; LifecycleError for one that fails.
        A node whose answer has not come within ``ASK_AGAIN_S`` (a lost response) is asked its state meanwhile
        (again while it has not moved): in :data:`TARGET`'s state it has made the transition."""
        names = self.names if names is None else list(names)
        futures = {}
        for n in names:
            req = self.ChangeState.Request()
            req.transition.label = label
            futures[n] = self.change[n].call_async(req)
        outcome: dict[str, bool] = {}
        checks = {n: Asking(self._get_state(n), delay=ASK_AGAIN_S) for n in names}  # first one ASK_AGAIN_S on

        def missing() -> list[str]:
            for n in names:
                if n in outcome:
                    continue
                if futures[n].done():
                    outcome[n] = bool(futures[n].result().success)
                elif (state := checks[n].poll()) is not None:
                    if state.current_state.label == TARGET[label]:
                        outcome[n] = True  # made; its answer was lost
                    else:  # not there yet (configure compiles): asked again
                        checks[n] = Asking(self._get_state(n), delay=ASK_AGAIN_S)
            return [n for n in names if n not in outcome]

        self._wait(missing, timeout, label)
        failed = [n for n in names if not outcome[n]]
        if failed:
            raise LifecycleError(f"{label} failed on {', '.join(failed)} (its log says why)", failed[0])

    def bring_up(self, timeout: float) -> None:
        """Configure every node, then activate them (``timeout`` for the services and each step)."""
        self.wait_for_services(timeout)
        taken = {n: s for n, s in self.states(timeout).items() if s != "unconfigured"}
        if taken:
            name, state = next(iter(taken.items()))
            raise LifecycleError(f"{name} is {state}, not unconfigured: another graph's node of that name answers "
                                 "(a graph already serving in this namespace and ROS_DOMAIN_ID?)", name)
        self.transition("configure", timeout=timeout)
        self.transition("activate", timeout=timeout)

    def bring_down(self, timeout: float = 5.0) -> None:
        """Deactivate the active nodes, then shut every node down (best effort: a node that does
        not answer is stopped by its process group's SIGTERM afterwards)."""
        try:
            states = self.states(timeout)
            active = [n for n, s in states.items() if s == "active"]
            if active:
                self.transition("deactivate", active, timeout)
            self.transition("shutdown", [n for n, s in states.items() if s != "finalized"], timeout)
        except LifecycleError:
            pass
