"""PEP 517 backend of lca_ros: setuptools, plus the ``lca_msgs`` interfaces built with rosidl.

``pip install [-e] .`` runs setuptools as usual and then, in the same (isolated) build
environment, configures, builds and installs ``msgs_schema/lca_msgs`` with CMake + Ninja against
the ROS 2 Jazzy wheels listed in ``[build-system] requires`` (rosidl generators, ament_cmake),
with C, C++ and Python type support. The install tree goes into the wheel:

* ``lca_msgs/`` (the generated Python package and its type-support extension modules) at the
  wheel's root, so it lands in ``site-packages`` beside ``rclpy`` and ``std_msgs``;
* ``lib/liblca_msgs__*.so``, ``include/lca_msgs``, ``share/lca_msgs`` and the ament index
  markers as the wheel's data, so they land in the venv's ``lib/``, ``include/`` and ``share/``
  exactly where the ``ros-jazzy-*`` wheels keep theirs.

The libraries are linked with an RPATH relative to themselves (``$ORIGIN`` for ``lib/``,
``$ORIGIN/../../..`` for the extension modules in ``lib/pythonX.Y/site-packages/lca_msgs``), so
they load from the runtime venv although they were linked in the temporary build environment.
A changed ``.msg`` is rebuilt by installing again (``pip install -e .``).

Quirk handled here: the wheels' exported CMake targets name the include directories of the
machine they were built on (a Python include under ``/opt/python/cp3XX-cp3XX`` and that
Python's numpy include); ``lca_msgs/cmake/fix_wheel_includes.cmake`` (included by the package's
CMakeLists.txt, so a plain ``colcon build`` gets it too) maps them to this interpreter's.
A built (non-editable) wheel also carries the top-level ``sim/`` as ``lca_ros/_sim/``.
Set ``LCA_ROS_SKIP_MSGS=1`` to build the wheel without the interfaces (nothing graph-related
then works).
"""

from __future__ import annotations

import base64
import csv
import hashlib
import io
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

from setuptools import build_meta as _setuptools
from setuptools.build_meta import (  # noqa: F401  (re-exported hooks)
    get_requires_for_build_editable,
    get_requires_for_build_sdist,
    get_requires_for_build_wheel,
    prepare_metadata_for_build_editable,
    prepare_metadata_for_build_wheel,
)

HERE = Path(__file__).resolve().parent
PACKAGE = HERE / "lca_msgs"


def build_sdist(sdist_directory, config_settings=None):
    return _setuptools.build_sdist(sdist_directory, config_settings)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    name = _setuptools.build_wheel(wheel_directory, config_settings, metadata_directory)
    _complete_wheel(Path(wheel_directory) / name, sim_data=True)
    return name


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    # an editable install reads sim/ from the clone (lca_ros/scenarios/data.py)
    name = _setuptools.build_editable(wheel_directory, config_settings, metadata_directory)
    _complete_wheel(Path(wheel_directory) / name, sim_data=False)
    return name


def _sim_files() -> dict[str, Path]:
    """The top-level ``sim/`` (scenarios, experiments, plant defaults, MJCF models) as package data
    ``lca_ros/_sim/``."""
    sim = HERE.parent / "sim"
    files = [*sim.rglob("*.yaml"), *sim.rglob("*.xml")]  # (xml: the MJCF models, sim/models/)
    return {f"lca_ros/_sim/{f.relative_to(sim).as_posix()}": f for f in sorted(files)}


# ---------------------------------------------------------------------------------------------
def _ros_prefix() -> Path:
    """The prefix the ``ros-jazzy-*`` build requirements were installed under (their ``share/``)."""
    import ament_package  # a build requirement  # noqa: PLC0415  (a build requirement, only where the build runs)

    return Path(ament_package.__file__).resolve().parents[4]


def _tool(name: str) -> str:
    found = shutil.which(name, path=os.pathsep.join([str(Path(sys.executable).parent), os.environ.get("PATH", "")]))
    if found is None:
        raise RuntimeError(f"lca_msgs: {name} not found (it is a build requirement of lca_ros)")
    return found


def _run(cmd: list[str], log: Path, env: dict) -> None:
    with open(log, "ab") as fh:
        fh.write(("$ " + " ".join(cmd) + "\n").encode())
        fh.flush()
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
    if proc.returncode:
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-40:])
        raise RuntimeError(f"lca_msgs: {cmd[0]} failed (exit {proc.returncode}); last lines:\n{tail}")


def build_interfaces(dest: Path) -> Path:
    """Configure, build and install ``lca_msgs`` into ``dest``; returns ``dest``."""
    prefix = _ros_prefix()
    env = dict(os.environ)
    path_list = lambda var: os.pathsep.join([str(prefix)] + [p for p in env.get(var,
                                                                                "").split(os.pathsep) if p])  # noqa: E731
    env["AMENT_PREFIX_PATH"] = path_list("AMENT_PREFIX_PATH")
    env["CMAKE_PREFIX_PATH"] = path_list("CMAKE_PREFIX_PATH")
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    build = dest.parent / "build"
    log = dest.parent / "lca_msgs_build.log"
    cmake = _tool("cmake")
    _run([cmake, "-S", str(PACKAGE), "-B", str(build), "-G", "Ninja", f"-DCMAKE_MAKE_PROGRAM={_tool('ninja')}",
          f"-DCMAKE_INSTALL_PREFIX={dest}", f"-DPython3_EXECUTABLE={sys.executable}",
          f"-DPython3_INCLUDE_DIR={sysconfig.get_paths()['include']}",
          "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release",
          "-DCMAKE_INSTALL_RPATH=$ORIGIN;$ORIGIN/../../..;$ORIGIN/../../../../lib",
          "-DCMAKE_BUILD_WITH_INSTALL_RPATH=OFF"], log, env)
    _run([cmake, "--build", str(build)], log, env)
    _run([cmake, "--install", str(build)], log, env)
    return dest


def _wheel_files(install: Path, data_dir: str) -> dict[str, Path]:
    """Archive name -> file of the install tree (the generated C sources are left out)."""
    out: dict[str, Path] = {}
    site = next(install.glob("lib/python*/site-packages"))
    for f in sorted((site / "lca_msgs").rglob("*")):
        if f.is_file() and f.suffix not in (".c", ".pyc"):
            out[f"lca_msgs/{f.relative_to(site / 'lca_msgs').as_posix()}"] = f
    for sub in ("lib", "include", "share"):
        for f in sorted((install / sub).rglob("*")):
            rel = f.relative_to(install).as_posix()
            if f.is_file() and not rel.startswith("lib/python") and "__pycache__" not in rel:
                out[f"{data_dir}/data/{rel}"] = f
    return out


def _record_line(name: str, data: bytes) -> list[str]:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()
    return [name, f"sha256={digest}", str(len(data))]


def _complete_wheel(wheel: Path, sim_data: bool) -> None:
    """Append the built interfaces (and, with ``sim_data``, ``sim/``) to ``wheel`` (a zip) and
    rewrite its RECORD and WHEEL."""
    skip_msgs = bool(os.environ.get("LCA_ROS_SKIP_MSGS"))
    if skip_msgs and not sim_data:
        return
    with tempfile.TemporaryDirectory(prefix="lca_msgs_") as tmp:
        install = None if skip_msgs else build_interfaces(Path(tmp) / "install")
        with zipfile.ZipFile(wheel) as zin:
            names = zin.namelist()
            dist_info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/RECORD"))
            data_dir = dist_info[: -len(".dist-info")] + ".data"
            items = [(n, zin.read(n)) for n in names if not n.endswith("/RECORD")]
        items = [(n, d.replace(b"Root-Is-Purelib: true", b"Root-Is-Purelib: false") if n.endswith("/WHEEL") else d)
                 for n, d in items]
        if install is not None:
            items += [(n, f.read_bytes()) for n, f in _wheel_files(install, data_dir).items()]
        else:  # nothing compiled: the wheel stays pure
            items = [(n, d.replace(b"Root-Is-Purelib: false", b"Root-Is-Purelib: true") if n.endswith("/WHEEL") else d)
                     for n, d in items]
        if sim_data:
            items += [(n, f.read_bytes()) for n, f in _sim_files().items()]
        record = io.StringIO()
        writer = csv.writer(record, lineterminator="\n")
        for n, d in items:
            writer.writerow(_record_line(n, d))
        writer.writerow([f"{dist_info}/RECORD", "", ""])
        tmp_wheel = wheel.with_suffix(".tmp")
        with zipfile.ZipFile(tmp_wheel, "w", zipfile.ZIP_DEFLATED) as zout:
            for n, d in items:
                info = zipfile.ZipInfo(n, date_time=(2020, 1, 1, 0, 0, 0))
                info.external_attr = (0o755 if n.endswith(".so") else 0o644) << 16
                info.compress_type = zipfile.ZIP_DEFLATED
                zout.writestr(info, d)
            zout.writestr(f"{dist_info}/RECORD", record.getvalue())
        tmp_wheel.replace(wheel)
