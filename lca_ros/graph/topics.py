"""The graph's names, each written once: its nodes and its topics (:data:`TOPICS`), with type and QoS.

Names are relative to the graph's namespace (:data:`NAMESPACE`, ``/lca`` by default): the nodes
live in it and create their topics by these relative names, so ``/lca/dual`` is the dual node's
topic ``dual`` in namespace ``/lca``, and ``-r __ns:=/robot1`` (``lca-ros launch --namespace``)
moves every one of them. Absolute, by ROS convention: ``/rosout`` and ``/parameter_events``; each
node's services (parameters, type description) are under its own name. Which topics the launcher
records, bridges to Foxglove and awaits before it starts the plant are fields of the table, not
lists of their own.

Per topic: ``writer`` / ``reader`` QoS (:mod:`.qos`); ``durable``: its writers are transient local
(the recorder and the bridge read it transient local, so a late match still hands over what was
written); ``latched``: its last sample is the current value (the bridge sends it again to a new
subscriber); ``recorded``; ``bridged``: ``"default"`` (``--foxglove``), ``"all"``
(``--foxglove-all`` only) or ``""``; ``awaited``: with a recorder, the launcher waits until it
hears a publisher of it; ``authenticated``: its samples are signed and checked under the graph's
message key (:mod:`.auth`); ``alive``: a node's liveliness topic (:mod:`.liveliness`), its signs of life
(written and read by :mod:`.liveliness` itself, which signs and checks them); ``writers`` / ``readers``:
the graph's nodes, by role, that write and read it on the solve path (the ring and its answer), from
which each node's readiness follows (:func:`awaited`).
A name that starts with ``/`` is absolute, in any namespace: a robot's standard interfaces
(``/cmd_vel``, ``/odom``, RViz's ``/goal_pose``), as a base in the root namespace has them (remap
them for a namespaced robot: ``--ros-args -r /cmd_vel:=/robot1/cmd_vel``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .qos import (
    QOS_ALIVE,
    QOS_ALIVE_READER,
    QOS_DEFAULT,
    QOS_LATCHED,
    QOS_PROTOCOL,
    QOS_READER,
    QOS_READY,
    QOS_SENSOR,
    QOS_SOLUTION,
    QoSProfile,
)

__all__ = ["BASE_FRAME", "FRAME", "LAUNCHER", "MANAGER", "NAMESPACE", "NODES", "ROBOT", "STARTER", "TOPICS", "Topic",
           "alive_topic", "awaited", "bridged", "full_name", "node_name", "recorded"]

NAMESPACE = "/lca"
#: The layer nodes and the plant, by role (their node names in the namespace).
NODES = ("planner", "tracker", "dual", "plant")
LAUNCHER = "launcher"
#: The lifecycle manager of a serving graph under ``ros2 launch ... serve:=true`` (``lca-ros manage``).
MANAGER = "lifecycle_manager"
#: The node that starts the graph's solves, once every other node said it is ready: no node waits
#: for its readers (it reads nothing before its first request).
STARTER = "plant"
#: The frame of every stamped message and path.
FRAME = "map"
#: The stand-in robot (``lca-ros run robot unicycle``): not a node of the graph, a robot's stand-in.
ROBOT = "robot"
#: The stand-in robot's body frame (its odometry's child frame).
BASE_FRAME = "base_link"


@dataclass(frozen=True)
class Topic:
    """One topic of the graph (see the module docstring)."""

    name: str
    type: str
    doc: str
    writer: QoSProfile = QOS_DEFAULT
    reader: QoSProfile = QOS_DEFAULT
    durable: bool = False
    latched: bool = False
    recorded: bool = True
    bridged: str = ""
    awaited: bool = False
    authenticated: bool = False
    writers: tuple[str, ...] = ()
    readers: tuple[str, ...] = ()

    @property
    def kind(self) -> str:
        """The message's short name (``Dual``)."""
        return self.type.rsplit("/", 1)[-1]

    def full(self, namespace: str = NAMESPACE) -> str:
        return full_name(self.name, namespace)


def _protocol(name: str, type_: str, doc: str, writers: tuple, readers: tuple, bridged: str = "all") -> Topic:
    return Topic(name, type_, doc, QOS_PROTOCOL, QOS_READER, durable=True, bridged=bridged, awaited=True,
                 authenticated=True, writers=writers, readers=readers)


def _alive(role: str) -> Topic:
    return Topic(f"alive/{role}", "std_msgs/msg/String", f"the {role}'s DDS liveliness (lease node_timeout), written "
                 "from its spin loop: its signs of life (epoch, sequence number, its writer's GID; signed)",
                 QOS_ALIVE, QOS_ALIVE_READER, recorded=False, authenticated=True)


TOPICS = {t.name: t for t in (
    _protocol("solve_request", "lca_msgs/msg/SolveRequest", "the plant's solve requests (x0, warm start, goal)",
              ("plant",), ("planner", "tracker", "dual")),
    _protocol("reference", "lca_msgs/msg/Reference", "the planner's r (and a) per ADMM iteration, eq. (6a)",
              ("planner",), ("tracker", "dual")),
    _protocol("trajectory", "lca_msgs/msg/Trajectory",
              "the tracker's x, u and gains per ADMM iteration, eq. (6b) (iteration 0: x^0, u^0, no gains)",
              ("tracker",), ("planner", "dual")),
    _protocol("dual", "lca_msgs/msg/Dual", "the duals, residuals, rho and status per ADMM iteration, eq. (6c)",
              ("dual",), ("planner", "tracker", "plant"), bridged="default"),  # the plant: serving, every Dual
    Topic("solution/reference", "lca_msgs/msg/Reference", "each solve's final Reference (latched)", QOS_SOLUTION,
          QOS_READER, durable=True, latched=True, bridged="default", awaited=True, authenticated=True,
          writers=("dual",), readers=("plant",)),
    Topic("solution/trajectory", "lca_msgs/msg/Trajectory", "each solve's final Trajectory (latched)", QOS_SOLUTION,
          QOS_READER, durable=True, latched=True, bridged="default", awaited=True, authenticated=True,
          writers=("dual",), readers=("plant",)),
    Topic("plant/state", "lca_msgs/msg/PlantState", "the plant's state, input and tracking error each step",
          bridged="default", awaited=True, authenticated=True),
    Topic("plant/summary", "std_msgs/msg/String", "the closed loop's summary as JSON (latched)", QOS_LATCHED,
          QOS_READER, durable=True, latched=True, bridged="default", awaited=True, authenticated=True),
    Topic("viz/reference_path", "nav_msgs/msg/Path", "the planned reference as a path (10 Hz)", bridged="default"),
    Topic("viz/executed_path", "nav_msgs/msg/Path", "the path the plant executed (10 Hz)", bridged="default"),
    Topic("viz/constraints", "visualization_msgs/msg/MarkerArray", "the constraint sets as markers (latched)",
          QOS_LATCHED, QOS_READER, durable=True, latched=True, bridged="default", awaited=True),
    Topic("goal", "geometry_msgs/msg/PoseStamped", "a new goal: a new solve from the plant's current state"),
    Topic("ready", "std_msgs/msg/String", "start-up handshake: each node's role and name once it is ready (latched)",
          QOS_READY, QOS_READY, durable=True),
    *(_alive(role) for role in NODES),
    # the serving graph (lca-ros launch --serve): the plant's Solve action is `solve` (rclpy.action)
    Topic("server_info", "std_msgs/msg/String", "serving graph: the plant's scenario, settings (and their hash), "
          "host and namespace as JSON, which clients check their problem against (latched)", QOS_LATCHED, QOS_READER,
          durable=True, latched=True, authenticated=True),
    Topic("solve_rejected", "std_msgs/msg/String", "serving graph: why a Solve goal was rejected, as JSON (the "
          "goal's digest and the reason: the action's goal response has no field for it)", authenticated=True),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "each node's health once a second (OK, WARN, "
          "ERROR: its state, last solve, rejected messages, the other nodes' liveliness; the plant's goal queue)",
          bridged="default"),
    # a robot's standard interfaces (plant_interface=robot), absolute as a base in the root namespace has them
    Topic("/cmd_vel", "geometry_msgs/msg/Twist", "plant_interface=robot: the law's (v, omega) to the robot, clamped "
          "to the input limits; a zero Twist on every stop"),
    Topic("/odom", "nav_msgs/msg/Odometry", "plant_interface=robot: the robot's pose, the state the plant executes "
          "from (read best effort: sensor-data writers match)", QOS_SENSOR, QOS_SENSOR),
    Topic("/joint_states", "sensor_msgs/msg/JointState", "the stand-in robot on MuJoCo (robot_sim=mujoco): its "
          "wheels' angles, speeds and motor torques, with each odometry"),
    Topic("/goal_pose", "geometry_msgs/msg/PoseStamped", "RViz's 2D Goal Pose: a goal as on goal (in the odometry's "
          "frame with plant_interface=robot)"),
)}


def full_name(name: str, namespace: str = NAMESPACE) -> str:
    """``name`` (relative) in ``namespace``: ``full_name("dual") == "/lca/dual"``; an absolute name as it is."""
    if name.startswith("/"):
        return name
    return f"{namespace.rstrip('/')}/{name}"


def node_name(role: str, namespace: str = NAMESPACE) -> str:
    """The full name of the node of ``role`` (a value of :data:`NODES` or :data:`LAUNCHER`)."""
    return full_name(role, namespace)


def alive_topic(role: str) -> Topic:
    """The liveliness topic of node ``role``."""
    return TOPICS[f"alive/{role}"]


def recorded(namespace: str = NAMESPACE) -> dict[str, Topic]:
    """``{full name: topic}`` of what ``--record`` writes."""
    return {t.full(namespace): t for t in TOPICS.values() if t.recorded}


def awaited(role: str) -> list[tuple[Topic, str, tuple[str, ...]]]:
    """What node ``role`` waits for before it says it is ready, from the table's ``writers`` and
    ``readers``: ``(topic, "readers", roles)`` for each topic it writes that other graph nodes read
    (the :data:`STARTER` aside), ``(topic, "writers", roles)`` for each topic it reads that graph
    nodes write. A reader or writer that is no graph node (a ``topic echo``, the recorder, the
    Foxglove bridge, a foreign client) is none of these roles."""
    out = []
    for t in TOPICS.values():
        readers = tuple(r for r in t.readers if r not in (role, STARTER))
        if role in t.writers and readers:
            out.append((t, "readers", readers))
        writers = tuple(w for w in t.writers if w != role)
        if role in t.readers and writers:
            out.append((t, "writers", writers))
    return out


def bridged(everything: bool = False, namespace: str = NAMESPACE) -> dict[str, Topic]:
    """``{full name: topic}`` of what ``--foxglove`` serves (``everything``: ``--foxglove-all``)."""
    levels = ("default", "all") if everything else ("default",)
    return {t.full(namespace): t for t in TOPICS.values() if t.bridged in levels}
