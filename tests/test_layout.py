"""The architecture as the tree shows it: no import circles, and each folder imports only what its
``__init__`` docstring says it may (core imports no middleware; nothing imports the CLI).

Every import counts, those inside functions too: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "lca_ros"
MIDDLEWARE = ("rclpy", "rcl_interfaces", "lca_msgs", "std_msgs", "nav_msgs", "geometry_msgs", "visualization_msgs",
              "builtin_interfaces", "rosbags", "rosidl_runtime_py", "foxglove")

#: folder -> the lca_ros folders (and loose modules) it may import, besides itself
ALLOWED = {
    "_jax": set(),
    "core": {"_jax", "systems"},  # systems: the integrators the plant runs a problem's ODE with
    "systems": {"_jax"},
    "scenarios": {"core", "systems"},
    "graph": set(),
    "api": {"core", "systems", "scenarios", "graph", "nodes", "viz"},  # viz: the launcher's Foxglove bridge
    "nodes": {"core", "systems", "api", "graph", "scenarios", "viz", "mujoco"},  # viz: the planner's markers
    # client: serving rows; mujoco: the closed-loop study's MuJoCo rows; _jax: the benchmark jits its own
    "experiments": {"_jax", "core", "systems", "scenarios", "api", "graph", "nodes", "client", "mujoco"},
    "mujoco": {"core", "systems", "scenarios"},  # the physics engine's plant and robot (sim/models/)
    "faults": {"core", "systems", "scenarios", "api", "graph", "nodes", "experiments", "client"},
    "viz": {"core", "systems", "scenarios", "api", "graph", "nodes"},
    "client": {"core", "graph", "nodes"},  # the serving graph's client: messages -> the core's result
    "cli": {"core", "systems", "scenarios", "api", "graph", "nodes", "experiments", "faults", "viz", "client",
            "mujoco"},  # mujoco: --render
    "__main__": {"cli"},
    "__init__": set(),
}


def module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _targets(name: str):
    """``(line, imported module)`` of every import in module ``name`` (relative ones resolved)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package.split(".")[: len(package.split(".")) - node.level + 1]
            yield node.lineno, ".".join(base + ([node.module] if node.module else []))


@pytest.mark.parametrize("name", sorted(MODULES))
def test_every_relative_import_resolves(name):
    """A lazy ``from .x import y`` that names no module fails only when it runs: caught here."""
    bad = [(line, target) for line, target in _targets(name) if target not in MODULES]
    assert not bad, f"{name} imports modules that do not exist: {bad}"


def imports_of(name: str) -> set[str]:
    """The lca_ros modules ``name`` imports anywhere in its body (``from pkg import sub`` -> ``pkg.sub``)."""
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for a in node.names:
                sub = f"{target}.{a.name}"
                out.add(sub if sub in MODULES else target)
    return {m for m in out if m == "lca_ros" or m.startswith("lca_ros.")} | {
        m.split(".")[0] for m in out if m.split(".")[0] in MIDDLEWARE}


GRAPH = {name: imports_of(name) - {name} for name in MODULES}


def folder(name: str) -> str:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_no_import_circles():
    """Tarjan's strongly connected components of the module graph: each a single module."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in GRAPH[v] & MODULES.keys():
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                cycles.append(sorted(scc))

    for v in MODULES:
        if v not in index:
            visit(v)
    assert not cycles, f"modules that import each other: {cycles}"


@pytest.mark.parametrize("name", sorted(MODULES))
def test_folder_imports_what_it_may(name):
    own = folder(name)
    allowed = ALLOWED[own] | {own}
    bad = sorted(m for m in GRAPH[name] if m.startswith("lca_ros.") and folder(m) not in allowed)
    assert not bad, f"{name} ({own}/) imports {bad}; {own}/ may import {sorted(ALLOWED[own])}"
    if own in ("core", "systems", "scenarios", "api", "_jax", "mujoco"):
        assert not GRAPH[name] & set(MIDDLEWARE) or name == "lca_ros.api.launcher", \
            f"{name} imports middleware {sorted(GRAPH[name] & set(MIDDLEWARE))}"


#: The imports between api/ and nodes/, the one pair of folders that import each other, each with its
#: reason: the launcher (api) starts and reads the graph the nodes make up; a node process resolves
#: the scenario and its settings as the launcher does (``api.resolve`` is deterministic).
CROSSINGS = {
    ("lca_ros.api.collector", "lca_ros.nodes.process"): "the launcher's listening node announces itself and reads "
                                                       "the nodes' ready announcements with the nodes' own code",
    ("lca_ros.api.collector", "lca_ros.nodes.protocol"): "it parses the nodes' messages (Dual, Reference, "
                                                        "Trajectory) with the protocol's own parsers",
    ("lca_ros.api.collector", "lca_ros.nodes.rejections"): "it logs a sample it refuses as the nodes do",
    ("lca_ros.api.collector", "lca_ros.nodes.summary"): "it checks the plant's summary with the plant's check",
    ("lca_ros.api.launcher", "lca_ros.nodes.plant"): "the launcher's pre-flight check builds the plant's MuJoCo "
                                                    "stepper (the model file read and matched) before anything starts",
    ("lca_ros.api.launcher", "lca_ros.nodes.params"): "the launcher checks every node's parameters before it starts "
                                                     "a process (exit code 2, nothing started)",
    ("lca_ros.nodes.params", "lca_ros.api.spec"): "a node's parameters are the graph settings, declared once there",
    ("lca_ros.nodes.plant", "lca_ros.api.jsonsafe"): "the plant's summary is the command line's strict JSON",
    ("lca_ros.nodes.run", "lca_ros.api.problems"): "a node process resolves its scenario as the launcher did",
    ("lca_ros.nodes.run", "lca_ros.api.spec"): "its overrides are split and refused as the launcher's are",
    ("lca_ros.nodes.server", "lca_ros.api.spec"): "the serving plant publishes the settings (and their hash) that a "
                                                 "client checks its own against",
    ("lca_ros.nodes.solver", "lca_ros.api.problems"): "a goal's problem is the scenario re-resolved with that goal",
    ("lca_ros.nodes.solver", "lca_ros.api.spec"): "a goal the scenario refuses is its InputError",
}


def test_api_and_nodes_import_each_other_only_for_a_stated_reason():
    """Issue 30, item 5: every import from nodes/ in api/ and from api/ in nodes/ is in
    :data:`CROSSINGS` with its reason, and every entry there is still an import."""
    found = {(n, m) for n, deps in GRAPH.items() for m in deps
             if m.startswith("lca_ros.") and {folder(n), folder(m)} == {"api", "nodes"}}
    unstated, gone = sorted(found - CROSSINGS.keys()), sorted(CROSSINGS.keys() - found)
    assert not unstated, f"imports between api/ and nodes/ without a reason in CROSSINGS: {unstated}"
    assert not gone, f"reasons in CROSSINGS for imports that are gone: {gone}"


def test_the_iteration_and_the_dual_step_load_without_jax():
    """Issue 30, item 3 (and 32, item 1): the pure functions of one ADMM iteration and the dual
    step's NumPy form (:mod:`lca_ros.core.dual`), and the request policy, import no JAX."""
    script = ("import sys\nimport lca_ros.core.dual, lca_ros.nodes.arbiter\n"
              "print(sorted(m for m in ('jax', 'cvxpy', 'rclpy') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE.parent), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_launcher_checks_and_starts_a_graph_without_jax():
    """Issue 32, item 1: ``lca-ros launch``'s own process loads JAX only for the answer's summary, on a
    thread of its own once the nodes are starting (``launcher._preload_answer``): its module and its
    pre-flight checks (the problem, the plant's settings, the time limit; MPC too) import none."""
    script = ("import sys\nfrom lca_ros.api.launcher import preflight\nfrom lca_ros.graph.topics import NODES\n"
              "for sc, mpc in (('unicycle', False), ('unicycle-corridor', True), ('cartpole-rk4', True)):\n"
              "    preflight(sc, 0, 0, {'mismatch': {'u_gain': 1.1}}, mpc, NODES, None, None)\n"
              "print(sorted(m for m in ('jax', 'cvxpy') if m in sys.modules))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PACKAGE.parent), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stdout + out.stderr


def _third_party(name: str) -> set[str]:
    """The top-level packages module ``name`` imports anywhere in its body (absolute imports only)."""
    out = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_every_module_that_imports_jax_configures_it_too():
    """A module that imports JAX (at its top or where it first uses it) imports :mod:`lca_ros._jax` as well,
    which enables float64 and the compile cache before any tracing: seen when the launcher stopped importing
    JAX at its top, the stand-in robot jitted its step in float32 and failed on float64 input
    (RuntimeProgramInputMismatch)."""
    bare = sorted(n for n in MODULES
                  if "jax" in _third_party(n) and n != "lca_ros._jax" and "lca_ros._jax" not in GRAPH[n])
    assert not bare, f"{bare} import jax without lca_ros._jax"


#: the modules that may import lca_ros.mujoco: where a plant or robot runs MuJoCo, the launcher's pre-flight
#: check goes through the plant's, the closed-loop study's MuJoCo rows, and --render
MUJOCO_USERS = {"lca_ros.nodes.plant", "lca_ros.nodes.robot", "lca_ros.experiments.closed_loop", "lca_ros.cli.graph"}


def test_only_the_plant_and_the_robot_import_mujoco():
    """The core stays free of the physics engine: ``mujoco`` is imported in lca_ros/mujoco/ only, and that
    package only by :data:`MUJOCO_USERS`."""
    engine = sorted(n for n in MODULES if "mujoco" in _third_party(n) and folder(n) != "mujoco")
    assert not engine, f"{engine} import mujoco (only lca_ros/mujoco/ may)"
    users = sorted(n for n, deps in GRAPH.items() if folder(n) != "mujoco" and any(folder(d) == "mujoco" for d in deps))
    assert set(users) <= MUJOCO_USERS, f"{sorted(set(users) - MUJOCO_USERS)} import lca_ros.mujoco"
    assert not any(folder(n) == "core" for n in users)


def test_nothing_imports_the_cli():
    importers = sorted(n for n, deps in GRAPH.items() if folder(n) not in ("cli", "__main__")
                       and any(folder(d) == "cli" for d in deps))
    assert not importers, f"{importers} import the CLI"


def test_every_folder_says_what_it_holds_and_may_import():
    for init in sorted(PACKAGE.glob("*/__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text())) or ""
        assert doc, f"{init.relative_to(PACKAGE.parent)} has no docstring"
        assert "import" in doc, f"{init.relative_to(PACKAGE.parent)}: its docstring does not say what it may import"


def test_the_top_level_is_the_design():
    root = PACKAGE.parent
    for name in ("pyproject.toml", "lca_ros", "msgs_schema", "tests", "sim", "README.md"):
        assert (root / name).exists(), f"{name} missing at the top level"
    loose = sorted(p.name for p in PACKAGE.glob("*.py") if p.name not in ("__init__.py", "__main__.py", "_jax.py"))
    assert not loose, f"modules loose at lca_ros/'s root: {loose}"


def _docstrings(tree) -> set[int]:
    """ids of the string constants that are docstrings (module, class, function)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                out.add(id(first.value))
    return out


def test_topic_and_node_names_are_written_once():
    """Every name of the graph (``/lca/...``) comes from the topic table, ``graph/topics.py``."""
    found = []
    for name, path in MODULES.items():
        if name == "lca_ros.graph.topics":
            continue
        tree = ast.parse(path.read_text())
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs \
                    and node.value.startswith("/lca/"):
                found.append(f"{name}:{node.lineno} {node.value!r}")
    assert not found, found


@pytest.mark.parametrize("name", sorted(n for n, p in MODULES.items() if p.name not in ("__init__.py", "__main__.py")))
def test_every_module_says_what_it_exports(name):
    """An explicit ``__all__`` of names (not one computed from ``dir()``), each defined in the module."""
    tree = ast.parse(MODULES[name].read_text())
    assigned = [n for n in tree.body if isinstance(n, ast.Assign) and any(
        isinstance(t, ast.Name) and t.id == "__all__" for t in n.targets)]
    if not assigned:
        return  # nothing exported (a module run as a script or read by name only)
    value = assigned[0].value
    assert isinstance(value, (ast.List, ast.Tuple)) and all(
        isinstance(e, ast.Constant) and isinstance(e.value, str) for e in value.elts), f"{name}: __all__ is computed"
    defined = {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef))}
    for n in tree.body:
        if isinstance(n, (ast.Assign, ast.AnnAssign)):
            for t in (n.targets if isinstance(n, ast.Assign) else [n.target]):
                for e in ast.walk(t):
                    if isinstance(e, ast.Name):
                        defined.add(e.id)
        elif isinstance(n, (ast.Import, ast.ImportFrom)):
            defined.update((a.asname or a.name).split(".")[0] for a in n.names)
    missing = [e.value for e in value.elts if e.value not in defined]
    assert not missing, f"{name}: __all__ names {missing}, which it does not define"


#: what the command line must not load to help or to refuse bad input (seconds of start-up each)
HEAVY = ("jax", "cvxpy", "rclpy")
#: ``lca-ros ARGS`` -> its exit code; each answers without :data:`HEAVY` (a ``module:function`` user problem
#: is exempt: it brings its own imports)
LIGHT_COMMANDS = [
    (["--help"], 0),
    (["solve", "nope"], 2),
    (["scenarios"], 0),
    (["solve", "--help"], 0),
    (["launch", "nope", "--set", "plant_rate_hz=0"], 2),
    (["launch", "nope"], 2),
    (["launch", "unicycle", "--nodes", "dual,dual"], 2),
    (["launch", "unicycle", "--set", "tol=0"], 2),
    (["run", "dual", "unicycle", "--set", "horizon=2.5"], 2),
    (["solve", "unicycle", "--set", "tol=nan"], 2),
    (["solve", "unicycle", "--set", "x0=[nan,0,0]"], 2),
    (["solve", "unicycle", "--ic", "3:1"], 2),
    (["launch", "unicycle", "--timeout", "-1"], 2),
    (["experiment", "closed-loop", "--ics", "0"], 2),
]


@pytest.mark.parametrize("argv, code", LIGHT_COMMANDS, ids=[" ".join(a) for a, _ in LIGHT_COMMANDS])
def test_the_cli_helps_and_refuses_without_jax_cvxpy_or_rclpy(argv, code):
    """In a fresh process (this one has imported everything): the exit code, and none of :data:`HEAVY` loaded."""
    script = ("import json, sys\nfrom lca_ros.cli import main\ntry:\n    rc = main(sys.argv[1:])\n"
              "except SystemExit as e:\n    rc = e.code\n"
              f"print(json.dumps({{'rc': rc, 'heavy': [m for m in {HEAVY!r} if m in sys.modules]}}), file=sys.stderr)")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE.parent), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    out = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True, text=True, env=env, timeout=120)
    got = json.loads(out.stderr.strip().splitlines()[-1])
    assert got["rc"] == code, out.stderr
    assert not got["heavy"], f"lca-ros {' '.join(argv)} imported {got['heavy']}"


#: the layer nodes that load no JAX (their layers have NumPy forms; the dynamics are the tracker's and
#: the plant's), each on scenarios of each planner path: closed form, clipped closed form, QP
JAX_FREE_NODES = [(role, target) for role in ("planner", "dual")
                  for target in ("unicycle", "unicycle-corridor", "unicycle-obstacle")]


@pytest.mark.parametrize("role, target", JAX_FREE_NODES, ids=[f"{r}-{t}" for r, t in JAX_FREE_NODES])
def test_the_planner_and_the_dual_node_load_no_jax_and_cvxpy_only_for_a_qp(role, target):
    """Issue 32, item 1: in a fresh process, the node's module, then the node as ``lca-ros run`` builds it
    (its problem, its ROS entities, the planner's warm-up r-updates) and, for the dual, the layer and one
    step of a solve: no JAX and no cvxpy where no QP is solved (a closed form's path); a QP planner loads
    cvxpy (and, through cvxpy's solver probe, JAX)."""
    script = (
        "import json, sys\nimport numpy as np\n"
        f"import lca_ros.nodes.{role}\n"
        "seen = {m: m in sys.modules for m in ('jax', 'cvxpy')}\n"
        "from lca_ros.core.dual import make_dual_layer\nfrom lca_ros.core.result import initial_inputs\n"
        "from lca_ros.nodes.run import build_node\n"
        "node, obj = build_node(sys.argv[1], sys.argv[2])\n"
        "p = obj.spec.problem\n"
        "if sys.argv[1] == 'dual':\n"
        "    u, Cx = initial_inputs(p), np.tile(np.asarray(p.x0) @ np.asarray(p.C).T, (p.N + 1, 1))\n"
        "    a = u if p.has_input_reference else None\n"
        "    make_dual_layer(p, obj.spec.options, np.tile(p.x0, (p.N + 1, 1)), u).step(Cx, Cx, u, a)\n"
        "qp = sys.argv[1] == 'planner' and obj.planner(None).path != 'closed_form'\n"
        "node.shutdown()\n"
        "print(json.dumps({'module': seen, 'built': {m: m in sys.modules for m in ('jax', 'cvxpy')}, 'qp': qp}))\n")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE.parent), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    out = subprocess.run([sys.executable, "-c", script, role, target], capture_output=True, text=True, env=env,
                         timeout=180)
    assert out.returncode == 0, out.stdout + out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["module"] == {"jax": False, "cvxpy": False}, f"lca_ros.nodes.{role} imports {got['module']}"
    # (a planner that solves QPs gets JAX through cvxpy itself: importing cvxpy probes its solvers, and the
    # probe of MPAX imports jax wherever jax is installed; cvxpy/reductions/solvers/defines.py)
    assert not got["built"]["jax"] or got["qp"], f"the {role} node of {target} imported jax"
    assert got["built"]["cvxpy"] == got["qp"], \
        f"the {role} node of {target}: cvxpy imported {got['built']['cvxpy']}, a QP solved {got['qp']}"
