"""Test-wide settings and fixtures. Every DDS participant the tests start stays on loopback,
whatever the calling shell says, on this test process's own ROS_DOMAIN_ID (``domains.private_domain``)."""

import faulthandler
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from domains import private_domain

REPO = Path(__file__).resolve().parents[1]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ["ROS_DOMAIN_ID"] = str(private_domain())  # every conftest and test below keeps it

# A native crash of this process (rclpy, Fast DDS) writes its Python stacks to CRASH_LOG: rclpy's EventsExecutor()
# calls faulthandler.enable() on sys.stderr, which inside a test is pytest's capture, lost with the process (a
# crash at stop 36 left nothing). .ci/run prints the file when pytest dies of a signal.
CRASH_LOG = Path(os.environ.get("LCA_ROS_CRASH_LOG")
                 or Path(tempfile.gettempdir()) / f"lca_ros_pytest_{os.getpid()}.crash")
_crash_file = open(CRASH_LOG, "w")  # noqa: SIM115  (open for the whole session: a crash can come at any time)
_enable = faulthandler.enable


def _enable_to_crash_log(file=None, all_threads: bool = True) -> None:
    _enable(file=_crash_file if file is None else file, all_threads=all_threads)


faulthandler.enable = _enable_to_crash_log


def pytest_unconfigure(config) -> None:
    """The crash log goes with a session that did not crash."""
    _crash_file.close()
    if CRASH_LOG.exists() and CRASH_LOG.stat().st_size == 0:
        CRASH_LOG.unlink()


class ProcessGroup:
    """Child processes, each in its own process group, all stopped at teardown (no orphans)."""

    def __init__(self) -> None:
        self.procs: list[tuple[subprocess.Popen, int]] = []

    def start(self, argv, env=None, cwd=None, stop_signal=signal.SIGTERM) -> subprocess.Popen:
        proc = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
        for stream in (proc.stdout, proc.stderr):
            # readline() reads no further than its line (one byte at a time; an empty buffer below reads
            # the pipe directly), so select() on the pipe says whether a line is unread. With the default
            # 8 KiB chunk, two lines written at once (a loaded machine) left the second in Python's buffer
            # while select() waited on an empty pipe: conftest's wait_stderr timed out on a line it had read.
            stream._CHUNK_SIZE = 1
        self.procs.append((proc, stop_signal))
        return proc

    def stop_all(self, timeout: float = 10.0) -> None:
        for proc, sig in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, sig)
        for proc, _ in self.procs:
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


@pytest.fixture
def processes():
    group = ProcessGroup()
    yield group
    group.stop_all()


@pytest.fixture(scope="module")
def module_processes():
    """:func:`processes` for a module's shared processes (a serving graph its tests share)."""
    group = ProcessGroup()
    yield group
    group.stop_all()


class ColconInstall:
    """A plain ``colcon build`` of the two packages in a temporary workspace (:func:`colcon_install`),
    or why there is none (``missing``)."""

    def __init__(self, ws: Path | None, missing: str | None = None) -> None:
        self.ws, self.missing = ws, missing
        self.install = None if ws is None else ws / "install"

    def env(self) -> dict:
        """A user's shell after ``source install/setup.bash``: the install spaces first, nothing of this clone."""
        out = subprocess.run(["bash", "-c", f"source {self.install}/setup.bash && env -0"], env=user_env(),
                             capture_output=True, check=True)
        return dict(kv.split("=", 1) for kv in out.stdout.decode().split("\0") if "=" in kv)

    def executable(self, name: str) -> str:
        """``lib/lca_ros/NAME``: what ``ros2 run lca_ros NAME`` runs."""
        return str(self.install / "lca_ros" / "lib" / "lca_ros" / name)


def user_env() -> dict:
    """This environment as a user's shell: its tools first, its ROS prefix, nothing of this clone on PYTHONPATH."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "COLCON_PREFIX_PATH")}
    env.update(PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}", AMENT_PREFIX_PATH=sys.prefix,
               CMAKE_PREFIX_PATH=sys.prefix, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    return env


def _colcon_missing() -> str | None:
    if shutil.which("colcon", path=str(Path(sys.executable).parent)) is None:
        return "colcon is not installed beside this Python (pip install -e '.[test]' brings colcon-common-extensions)"
    for pkg in ("ament_cmake", "rosidl_default_generators", "rosidl_typesupport_fastrtps_c"):
        if not (Path(sys.prefix) / "share" / pkg).is_dir():
            return f"{pkg} is not installed in {sys.prefix} (pip install -e '.[test]' brings the rosidl generators)"
    return None


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """The README's ``colcon build --paths src/lca_ros/msgs_schema/lca_msgs src/lca_ros/ament/lca_ros``
    (plain install, no CMake arguments) in a temporary workspace holding what the packages need of this
    clone, with colcon and the ros-jazzy-* wheels of this environment; None (with the reason) where
    this Python has no colcon or no rosidl generators (``missing`` says why). About a minute: rosidl
    compiles lca_msgs."""
    missing = _colcon_missing()
    if missing is not None:
        return ColconInstall(None, missing)
    ws = tmp_path_factory.mktemp("colcon_ws")
    src = ws / "src" / "lca_ros"
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "build", "install", "log")
    for part in ("ament", "msgs_schema", "lca_ros", "sim"):
        shutil.copytree(REPO / part, src / part, symlinks=True, ignore=skip)  # the link ament/lca_ros/lca_ros kept
    build = subprocess.run([str(Path(sys.executable).parent / "colcon"), "build", "--paths",
                            "src/lca_ros/msgs_schema/lca_msgs", "src/lca_ros/ament/lca_ros"], cwd=ws, env=user_env(),
                           capture_output=True, text=True, timeout=900)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return ColconInstall(ws)
