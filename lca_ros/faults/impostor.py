"""A foreign participant that speaks for a node of the graph (issue 20, items 2 and 3): its own
process, on the graph's domain, in the graph's namespace, with the graph's QoS.

It asserts the DDS liveliness of node ``role`` on that node's topic (a second writer there, with
the graph's QoS and the same lease: what a forged heartbeat was) every assertion period, and
with ``states`` publishes plausible ``PlantState`` samples at 50 Hz (step counting up, finite
values): what a watcher that trusted a topic would take for the node being alive. With
``once_at`` it announces the node ready on ``ready`` (unsigned, latched: before the node is up)
and asserts only once, when the plant's states reach that step, and then falls silent (its
lease runs out: a not-alive change on the node's topic). It writes no sign of life and never
signs (it has no key).

``python -m lca_ros.faults.impostor ROLE LEASE_S [--states] [--once-at STEP]`` runs it until
SIGTERM; :class:`Impostor` starts and stops it around a block.
"""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["IMPOSTOR_SOLVE", "Impostor"]

#: The solve id of the impostor's PlantStates (a fault trial's trigger ignores them).
IMPOSTOR_SOLVE = 2**40


class Impostor:
    """``with Impostor(role, lease_s, states):`` the impostor process (module docstring) runs in
    the block, from the moment it asserts the node's liveliness."""

    def __init__(self, role: str, lease_s: float, states: bool = False, env: dict | None = None,
                 once_at: int | None = None) -> None:
        self.cmd = [sys.executable, "-m", "lca_ros.faults.impostor", role, str(lease_s),
                    *(["--states"] if states else []), *(["--once-at", str(once_at)] if once_at is not None else [])]
        self.env = dict(os.environ if env is None else env, PYTHONUNBUFFERED="1")
        self.env.pop("LCA_ROS_KEY_FILE", None)  # a foreign participant has no key
        self.proc = None
        self.output = ""  # what it printed after "asserting" (read once it ended)

    def __enter__(self) -> "Impostor":
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, start_new_session=True)
        lines = []
        while not lines or "asserting" not in lines[-1]:  # once its writers exist
            lines.append(self.proc.stdout.readline())
            if not lines[-1]:
                self.__exit__()
                raise RuntimeError("the impostor did not start: " + "".join(lines[-5:]).strip())
        return self

    def __exit__(self, *exc) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc is not None:
            self.output = self.proc.stdout.read() if self.proc.poll() is not None else ""
            self.proc.stdout.close()


def _main(argv: list[str]) -> None:
    from ..graph.liveliness import assert_period  # noqa: PLC0415  (rclpy in the impostor's process only)
    from ..graph.msgs import message_class  # noqa: PLC0415  (as above)
    from ..graph.node import RosNode  # noqa: PLC0415  (as above)
    from ..graph.qos import to_rclpy  # noqa: PLC0415  (as above)
    from ..graph.topics import TOPICS, alive_topic, full_name  # noqa: PLC0415  (as above)
    from ..nodes import protocol as c  # noqa: PLC0415  (as above)
    from ..nodes.process import StopFlag, install_shutdown  # noqa: PLC0415  (as above)

    role, lease, states = argv[0], float(argv[1]), "--states" in argv
    once_at = int(argv[argv.index("--once-at") + 1]) if "--once-at" in argv else None
    node = RosNode(full_name(f"impostor_{role}"))
    topic = alive_topic(role)
    writer = node.rclpy_node.create_publisher(message_class(topic.type), topic.name, to_rclpy(topic.writer, lease))
    if once_at is None:
        node.create_timer(assert_period(lease), writer.assert_liveliness)
    else:  # once, at the plant's step once_at, then silent; and a forged readiness of the node's at once
        ready = node.publisher(TOPICS["ready"])
        ready.publish(ready.msg_type(data=f"{role} {full_name(role)}"))
        seen = {"step": 0, "done": False}

        def on_state(m):
            seen["step"] = max(seen["step"], int(m.step)) if int(m.solve_id) != IMPOSTOR_SOLVE else seen["step"]
            if seen["step"] >= once_at and not seen["done"]:
                seen["done"] = True
                writer.assert_liveliness()
                print(f"asserted once at step {seen['step']} ({writer.get_subscription_count()} readers)", flush=True)

        node.create_subscription(c.PlantState, TOPICS["plant/state"].full(), on_state)
    if states:
        pub = node.publisher(TOPICS["plant/state"])
        step = [10_000]

        def state():
            step[0] += 1
            pub.publish(c.PlantState(header=c.make_header(), step=step[0], solve_id=IMPOSTOR_SOLVE,
                                     time=0.02 * step[0],
                                     state_dim=3, input_dim=2, x=[0.0, 0.0, 0.0], u=[0.0, 0.0],
                                     tracking_error=0.0, constraint_violated=False))

        node.create_timer(0.02, state)
    flag: StopFlag = install_shutdown(node)
    print("asserting", flush=True)
    try:
        while not flag.stop:
            node.spin_once(0.05)
    finally:
        node.shutdown()


if __name__ == "__main__":
    _main(sys.argv[1:])
