"""Bad command-line and file input: exit 2 with one line on stderr naming the problem.

Never a traceback, never a silent run (exit 1 stays for runtime failures). Each row is
``(argv, env overrides, expected stderr substring)``; ``{tmp}`` in an argument is a directory
holding the problem files below (and the working directory, so ``module:function`` imports from it).
The launch rows must be refused before any node starts, so they are fast too.

Most rows run in this process (:func:`run_in_process`: ``lca_ros.cli.main(argv)`` with its output
captured, its exit code, and the environment, the working directory, ``sys.path``, the warning
filters and the user's modules put back after each row); the rows of :data:`SUBPROCESS` run as
``python -m lca_ros`` for the plumbing (the exit status, stderr through the launcher's line filter).
"""

import contextlib
import io
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

FILES = {
    "syntax.yaml": "scenario: unicycle\nhorizon: [1, 2\n",
    "unknown_key.yaml": "scenario: unicycle\nhorizont: 30\n",
    "wrong_type.yaml": "scenario: unicycle\nhorizon: many\n",
    "wrong_option_type.yaml": "scenario: unicycle\noptions: {tol: abc}\n",
    "not_a_mapping.yaml": "- unicycle\n",
    "empty.csv": "",
    "bad_x0.yaml": "scenario: unicycle\nx0: [0, 0]\n",
    "bad_factories.py": (
        "def raises():\n"
        "    raise RuntimeError('the factory is broken')\n\n"
        "def not_a_problem():\n"
        "    return 42\n"
    ),
}

_MJCF = (ROOT / "sim" / "models" / "cartpole.xml").read_text()
FILES.update({  # MJCF models of the MuJoCo plant (plant_integrator mujoco): the cart-pole's, broken
    "syntax.xml": _MJCF.replace("</worldbody>", "</wordbody>"),
    "no_hinge.xml": _MJCF.replace('name="hinge"', 'name="pivot"'),
    "no_motor.xml": _MJCF.replace('name="force"', 'name="push"'),
    "ball.xml": _MJCF.replace('name="hinge" type="hinge" axis="0 -1 0"', 'name="hinge" type="ball"'),
})

S = ("solve", "unicycle")
L = ("launch", "unicycle", "--quiet")
M = ("launch", "cartpole-rk4", "--quiet", "--set", "plant_integrator=mujoco")
DOMAIN = {"ROS_DOMAIN_ID": "999"}

ROWS = [
    # ---- ADMM options -------------------------------------------------------------------------
    ((*S, "--set", "tol=nan"), {}, "tol must be positive and finite, got nan"),
    ((*S, "--set", "tol=inf"), {}, "tol must be positive and finite, got inf"),
    ((*S, "--set", "tol=abc"), {}, "tol must be positive and finite, got 'abc'"),
    ((*S, "--set", "tol=0"), {}, "tol must be positive and finite, got 0"),
    ((*S, "--set", "rho=0"), {}, "rho must be positive and finite, got 0"),
    ((*S, "--set", "rho=-1"), {}, "rho must be positive and finite, got -1"),
    ((*S, "--set", "rho=.inf"), {}, "rho must be positive and finite, got inf"),
    ((*S, "--set", "max_iters=0"), {}, "max_iters must be an integer >= 1, got 0"),
    ((*S, "--set", "max_iters=2.5"), {}, "max_iters must be an integer >= 1, got 2.5"),
    ((*S, "--set", "max_iters=abc"), {}, "max_iters must be an integer >= 1, got 'abc'"),
    ((*S, "--set", "tracker_iters=-1"), {}, "tracker_iters must be an integer >= 1, got -1"),
    ((*S, "--set", "tracker_iters=1.5"), {}, "tracker_iters must be an integer >= 1, got 1.5"),
    ((*S, "--set", "variant=bogus"), {}, "variant must be one of"),
    # ---- problem build overrides -------------------------------------------------------------
    ((*S, "--set", "horizon=-5"), {}, "horizon must be an integer >= 1, got -5"),
    ((*S, "--set", "horizon=0"), {}, "horizon must be an integer >= 1, got 0"),
    ((*S, "--set", "horizon=2.5"), {}, "horizon must be an integer >= 1, got 2.5"),
    ((*S, "--set", "horizon=abc"), {}, "horizon must be an integer >= 1, got 'abc'"),
    ((*S, "--set", "x0=[nan,0,0]"), {}, "x0 must be finite numbers"),
    ((*S, "--set", "x0=[.inf,0,0]"), {}, "x0 must be finite numbers"),
    ((*S, "--set", "x0=[0,0]"), {}, "x0 has shape (2,), expected (3,)"),
    ((*S, "--set", "x0=[a,b,c]"), {}, "x0 must be a list of numbers, got ['a', 'b', 'c']"),
    ((*S, "--set", "goal=[1,2,3,4]"), {}, "goal has 4 entries, expected 1..3"),
    ((*S, "--set", "goal=[nan,1]"), {}, "goal must be finite numbers"),
    ((*S, "--set", "goal=abc"), {}, "goal must be a list of numbers, got 'abc'"),
    ((*S, "--set", "cost_form=bogus"), {}, "cost_form"),
    ((*S, "--set", "bogus=1"), {}, "unknown parameter(s) ['bogus']"),
    ((*S, "--set", "tol"), {}, "--set expects KEY=VALUE"),
    ((*S, "--set", "x0=[1,2"), {}, "--set x0: cannot parse value '[1,2': expected ',' or ']'"),
    ((*S, "--x0-file", "{tmp}/empty.csv"), {}, "empty.csv: no starts in the file"),
    # ---- --ic, --seed, commands and options (argparse) ---------------------------------------
    ((*S, "--ic", "-1"), {}, "--ic must be >= 0, got -1"),
    ((*S, "--ic", "abc"), {}, "--ic expects K or A:B"),
    ((*S, "--ic", "3:1"), {}, "the range is reversed"),
    ((*S, "--seed", "-1"), {}, "--seed must be >= 0, got -1"),
    ((*S, "--seed", "abc"), {}, "argument --seed: invalid int value"),
    (("solve", "nosuch"), {}, "unknown scenario 'nosuch'"),
    (("solve",), {}, "the following arguments are required: scenario"),
    (("nosuch",), {}, "invalid choice: 'nosuch'"),
    ((*S, "--bogus"), {}, "unrecognized arguments: --bogus"),
    ((*S, "--method", "bogus"), {}, "argument --method: invalid choice"),
    # ---- YAML problem files -------------------------------------------------------------------
    (("solve", "{tmp}/syntax.yaml"), {}, "malformed YAML"),
    (("solve", "{tmp}/unknown_key.yaml"), {}, "unknown key(s) ['horizont']"),
    (("solve", "{tmp}/wrong_type.yaml"), {}, "horizon must be an integer >= 1, got 'many'"),
    (("solve", "{tmp}/wrong_option_type.yaml"), {}, "tol must be positive and finite, got 'abc'"),
    (("solve", "{tmp}/not_a_mapping.yaml"), {}, "expected a mapping"),
    (("solve", "{tmp}/bad_x0.yaml"), {}, "x0 has shape (2,), expected (3,)"),
    (("solve", "{tmp}/missing.yaml"), {}, "missing.yaml: no such file"),
    # ---- Python problem factories -------------------------------------------------------------
    (("solve", "no_such_module:build"), {}, "cannot load the problem factory"),
    (("solve", "bad_factories:nosuch"), {}, "cannot load the problem factory"),
    (("solve", "bad_factories:raises"), {}, "the factory failed: RuntimeError: the factory is broken"),
    (("solve", "bad_factories:not_a_problem"), {}, "the factory must return a Problem"),
    # ---- launch: refused before any node starts ---------------------------------------------
    ((*L, "--mpc", "--set", "mpc_every=0"), {}, "mpc_every must be an integer in [1, 1000000], got 0"),
    ((*L, "--mpc", "--set", "mpc_every=2.5"), {}, "mpc_every must be an integer in [1, 1000000], got 2.5"),
    ((*L, "--set", "plant_rate_hz=0"), {}, "plant_rate_hz must be a number in [0.001, 10000], got 0"),
    ((*L, "--set", "plant_rate_hz=nan"), {}, "plant_rate_hz must be a number in [0.001, 10000], got nan"),
    ((*L, "--set", "noise_std=-1"), {}, "noise_std must be a number in [0, 1e+06], got -1"),
    ((*L, "--set", "plant_substeps=0"), {}, "plant_substeps must be an integer in [1, 10000], got 0"),
    ((*L, "--mpc", "--set", "mpc_deadline=2"), {}, "mpc_deadline must be a number in [0, 1], got 2"),
    ((*L, "--mpc", "--set", "mpc_margin=-1"), {}, "mpc_margin must be a number in [0, 1000], got -1"),
    ((*L, "--mpc", "--mpc-mode", "sideways"), {}, "invalid choice: 'sideways'"),
    ((*L, "--mpc", "--set", "mpc_mode=sideways"), {}, "mpc_mode must be one of ['shrinking', 'receding']"),
    ((*L, "--mpc", "--set", "mpc_hold=-1"), {}, "mpc_hold must be a number in [0, 1e+06], got -1"),
    ((*L, "--set", "mismatch={u_gain: 0}"), {}, "mismatch factors must be > 0, got {'u_gain': 0.0}"),
    ((*L, "--set", "mismatch={u_gain: -1.1}"), {}, "mismatch factors must be > 0, got {'u_gain': -1.1}"),
    ((*L, "--set", "plant_integrator=euler"), {}, "plant_integrator must be one of ['rk4', 'model', 'mujoco'], got "
                                                "'euler'"),
    # ---- the MuJoCo plant: its model, before any node starts ------------------------------------
    ((*L, "--set", "plant_integrator=mujoco"), {}, "unicycle's system has no MuJoCo model binding (MuJoCo plants: "
                                                 "cartpole)"),
    ((*M, "--set", "mujoco_model=nosuch.xml"), {}, "mujoco_model 'nosuch.xml': no such file"),
    ((*M, "--set", "mujoco_model={tmp}/syntax.xml"), {}, "syntax.xml: does not parse: XML parse error 14: "
                                                       "Error=XML_ERROR_MISMATCHED_ELEMENT"),
    ((*M, "--set", "mujoco_model={tmp}/no_hinge.xml"), {}, "no_hinge.xml: no joint 'hinge' (cartpole's state "
                                                         "slider, hinge; the model's joints: ['slider', 'pivot'])"),
    ((*M, "--set", "mujoco_model={tmp}/no_motor.xml"), {}, "no_motor.xml: no actuator 'force' (cartpole's input; "
                                                         "the model's actuators: ['push'])"),
    ((*M, "--set", "mujoco_model={tmp}/ball.xml"), {}, "ball.xml: joint 'hinge' is a mjJNT_BALL, expected a slide or "
                                                     "hinge joint"),
    ((*M, "--set", "mismatch={m_pole: 1.1}"), {}, "mismatch: unknown parameter(s) ['m_pole']"),
    ((*M, "--render", "{tmp}/run.png"), {}, "--render {tmp}/run.png: writes a GIF (FILE.gif)"),
    ((*M, "--render", "{tmp}/run.gif"), {"MUJOCO_GL": "osmesa"}, "--render: no OpenGL back end for MuJoCo "
                                                              "(MUJOCO_GL=osmesa"),
    ((*L, "--set", "noise=maybe"), {}, "noise must be true or false, got 'maybe'"),
    ((*L, "--set", "mismatch=[1, 2]"), {}, "mismatch must be a mapping of names to numbers"),
    ((*L, "--set", "node_timeout=abc"), {}, "node_timeout must be a finite number > 0 (seconds), got 'abc'"),
    ((*L, "--set", "node_timeout=0"), {}, "node_timeout must be a finite number > 0 (seconds), got 0"),
    ((*L, "--set", "node_timeout=-3"), {}, "node_timeout must be a finite number > 0 (seconds), got -3"),
    ((*L, "--set", "tol=nan"), {}, "tol must be positive and finite, got nan"),
    ((*L, "--set", "horizon=2.5"), {}, "horizon must be an integer >= 1, got 2.5"),
    ((*L, "--nodes", "planner,bogus"), {}, "--nodes takes a comma-separated subset of planner,tracker,dual,plant"),
    ((*L, "--nodes", "dual,dual"), {}, "without repeats, got 'dual,dual'"),
    ((*L, "--nodes", ""), {}, "--nodes takes a comma-separated subset"),
    ((*L, "--namespace", "robot1"), {}, "namespace 'robot1': namespace must be absolute"),
    ((*L, "--params-file", "{tmp}/not_a_mapping.yaml"), {}, "not_a_mapping.yaml: not a ROS parameters file"),
    ((*L, "--timeout", "-1"), {}, "argument --timeout: must be a finite number of seconds > 0, got '-1'"),
    ((*L, "--startup-timeout", "0"), {}, "argument --startup-timeout: must be a finite number of seconds > 0"),
    ((*L, "--record", "no/such/dir/bag"), {}, "argument --record: no/such/dir/bag: its directory 'no/such/dir' does "
                                             "not exist"),
    ((*L, "--record", "{tmp}"), {}, "already exists (a bag is written to a new directory)"),
    ((*L, "--set", "authenticate=maybe"), {}, "authenticate must be true or false, got 'maybe'"),
    (L, {"LCA_ROS_KEY_FILE": "{tmp}/no.key"}, "LCA_ROS_KEY_FILE={tmp}/no.key: cannot read the key"),
    (L, {"LCA_ROS_KEY_FILE": "{tmp}/open.key"}, "the key file is open to others (mode 644); chmod 600 it"),
    (L, DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (L, {"ROS_DOMAIN_ID": "abc"}, "ROS_DOMAIN_ID must be an integer, got 'abc'"),
    # ---- run: the plant's parameters, then the domain id, before rclpy starts ---------------
    (("run", "plant", "unicycle", "--set", "plant_rate_hz=0"), {}, "plant_rate_hz must be a number in"),
    (("run", "plant", "unicycle", "--mpc", "--set", "mpc_every=0"), {}, "mpc_every must be an integer in"),
    (("run", "plant", "unicycle", "--mpc", "--mpc-mode", "sideways"), {}, "invalid choice: 'sideways'"),
    (("run", "plant", "unicycle", "--set", "mismatch={u_gain: 0}"), {}, "mismatch factors must be > 0"),
    (("run", "plant", "unicycle", "--set", "mpc_hold=-0.5"), {}, "mpc_hold must be a number in"),
    (("run", "plant", "unicycle", "--ros-args", "-p", "plant_substeps:=0"), {}, "plant_substeps must be an integer in"),
    (("run", "dual", "unicycle"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (("run", "dual", "unicycle"), {"LCA_ROS_KEY_FILE": "{tmp}/short.key"}, "expected 64 hex digits"),
    # ---- experiment closed-loop ---------------------------------------------------------------
    (("experiment", "closed-loop", "--ics", "0"), {}, "--ics must be >= 1, got 0"),
    (("experiment", "closed-loop", "--graph-ics", "-1"), {}, "--graph-ics must be >= 0, got -1"),
    (("experiment", "closed-loop", "--graphs", "/a,/a"), {}, "--graphs takes all or a comma-separated list"),
    (("experiment", "closed-loop", "--graphs", "fleet0"), {}, "--graphs takes all or a comma-separated list"),
    (("experiment", "closed-loop", "--systems", "cartpole-rk4@nosuch.xml"), {},
     "--systems: unknown cartpole-rk4@nosuch.xml; the study's systems: linear2d, "),
    # ---- the serving graph: launch --serve, manage, solve --graph --------------------------------
    ((*L, "--serve", "--record", "{tmp}/bag"), {}, "--record is for a one-shot launch"),
    ((*L, "--serve", "--json"), {}, "--json is for a one-shot launch"),
    ((*L, "--serve", "--set", "tol=0"), {}, "tol must be positive and finite, got 0"),
    (("manage", "--namespace", "robot1"), {}, "namespace 'robot1': namespace must be absolute"),
    (("manage",), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    ((*S, "--graph", "--method", "ilqr"), {}, "--graph solves with the graph's ADMM layers"),
    ((*S, "--graph", "--x0-file", "{tmp}/starts.csv"), {}, "--graph takes --ic K or --ic A:B"),
    ((*S, "--graph", "--graph-timeout", "0"), {}, "argument --graph-timeout: must be a finite number of seconds"),
    ((*S, "--graph"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    # ---- introspection tools ------------------------------------------------------------------
    (("topic", "list"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (("topic", "echo", "/lca/dual"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (("topic", "echo", "bad//name"), {}, "bad//name"),
    (("topic", "hz", "/lca/dual", "--duration", "0"), {}, "--duration: must be a finite number of seconds > 0"),
    (("topic", "hz", "/lca/dual", "--duration", "-1"), {}, "argument --duration: must be a finite number of seconds"),
    (("topic", "echo", "/lca/dual", "--count", "-1"), {}, "argument --count: must be an integer >= 1, got '-1'"),
    (("topic", "echo", "/lca/dual", "--timeout", "nan"), {}, "argument --timeout: must be a finite number of seconds"),
    (("topic", "list", "--wait", "-1"), {}, "argument --wait: must be a finite number of seconds >= 0, got '-1'"),
    (("param", "get", "not a node", "rho"), {}, "invalid node name 'not a node': node name must not contain"),
    (("param", "get", "dual", "rho"), {}, "invalid node name 'dual': a full node name starts with '/'"),
    (("param", "list", "/lca/dual", "--timeout", "0"), {}, "argument --timeout: must be a finite number of seconds"),
    (("node", "list"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (("node", "info", "/lca/dual"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
    (("param", "list", "/lca/dual"), DOMAIN, "ROS_DOMAIN_ID must be in 0..232, got 999"),
]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad_input")
    for name, text in FILES.items():
        (d / name).write_text(text)
    for name, text, mode in (("open.key", "ab" * 32, 0o644), ("short.key", "abcd", 0o600)):  # LCA_ROS_KEY_FILE
        (d / name).write_text(text)
        os.chmod(d / name, mode)
    return d


def _env(extra: dict) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.pop("ROS_DOMAIN_ID", None)
    env.update(extra)
    return env


#: rows run as real processes: an argparse error, a CliError, an InputError, a launch refused behind the
#: launcher's stderr filter (a process of its own), and the node commands (``run``: a bad domain, a bad key,
#: ROS arguments, which rcl parses: rclpy starts, and that is not for the test process)
SUBPROCESS = {
    ("nosuch",),
    (*S, "--ic", "abc"),
    ("solve", "nosuch"),
    (*L, "--namespace", "robot1"),
    ("run", "dual", "unicycle"),
    ("run", "plant", "unicycle", "--ros-args", "-p", "plant_substeps:=0"),
    (*M, "--render", "{tmp}/run.gif"),  # MUJOCO_GL is read once, where mujoco is first imported
}


def _row_id(row) -> str:
    return " ".join(row[0]) + "".join(f" [{k}={v}]" for k, v in row[1].items())


def run_in_process(args: list[str], env: dict, cwd: Path, monkeypatch) -> subprocess.CompletedProcess:
    """``lca-ros ARGS`` as :func:`lca_ros.cli.main` in this process, as the subprocess would run it: in
    ``cwd``, with the environment :func:`_env` gives it, its stdout and stderr captured; everything it
    may change here is put back (the environment, the working directory, ``sys.path``, the warning
    filters, the modules it imported from ``cwd``). The launcher's stderr filter (a process on fd 2) is
    the subprocess rows' concern: here it stays off."""
    from lca_ros import cli  # noqa: PLC0415  (imported where a row runs it)

    monkeypatch.setattr("lca_ros.cli.graph.limit_stderr", lambda **kw: None)
    saved_env, saved_path, saved_modules = dict(os.environ), list(sys.path), set(sys.modules)
    out, err = io.StringIO(), io.StringIO()
    old_cwd = os.getcwd()
    try:
        os.environ.clear()
        os.environ.update(_env(env))
        os.chdir(cwd)
        with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(list(args))
            except SystemExit as e:  # argparse: its usage errors and --help
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        os.chdir(old_cwd)
        os.environ.clear()
        os.environ.update(saved_env)
        sys.path[:] = saved_path
        for name in set(sys.modules) - saved_modules:  # a user's problem module (module:function) from cwd
            path = getattr(sys.modules[name], "__file__", None) or ""
            if path.startswith(str(cwd)):
                del sys.modules[name]
    rclpy = sys.modules.get("rclpy")
    assert rclpy is None or not rclpy.ok(), "a refused row started rclpy in the test process"
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


def run_subprocess(args: list[str], env: dict, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "lca_ros", *args], capture_output=True, text=True, cwd=cwd,
                          env=_env(env), timeout=120)


@pytest.mark.parametrize("argv, env, expected", ROWS, ids=[_row_id(r) for r in ROWS])
def test_bad_input_exits_2_with_one_line(argv, env, expected, files, monkeypatch):
    args = [a.replace("{tmp}", str(files)) for a in argv]
    env = {k: v.replace("{tmp}", str(files)) for k, v in env.items()}
    expected = expected.replace("{tmp}", str(files))
    t0 = time.monotonic()
    if tuple(argv) in SUBPROCESS:
        out = run_subprocess(args, env, files)
    else:
        out = run_in_process(args, env, files, monkeypatch)
    elapsed = time.monotonic() - t0
    lines = out.stderr.splitlines()
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:], out.stdout[-500:])
    assert "Traceback" not in out.stderr
    assert len(lines) == 1 and lines[0].strip(), out.stderr
    assert expected in lines[0], lines[0]
    assert elapsed < 20, f"took {elapsed:.1f} s: the input must be refused before anything starts"


def test_some_rows_run_as_processes():
    """The plumbing is checked for real: each :data:`SUBPROCESS` entry is a row of the table."""
    assert SUBPROCESS <= {tuple(r[0]) for r in ROWS}
    assert 4 <= len([r for r in ROWS if tuple(r[0]) in SUBPROCESS]) < len(ROWS) // 4


def test_a_refused_record_path_creates_nothing(files, monkeypatch):
    out = run_in_process(["launch", "unicycle", "--quiet", "--record", "no/such/dir/bag"], {}, files, monkeypatch)
    assert out.returncode == 2, out.stderr
    assert not (files / "no").exists()
