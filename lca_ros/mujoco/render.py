"""``--render FILE.gif``: the MuJoCo closed loop drawn off-screen after the run, from its recorded states.

Never inside the plant's tick: the launcher records the plant's states (``closed_loop.x``) and this module
replays them through the scenario's ``mujoco_model`` (:class:`~.plant.MujocoStepper`'s kinematics, no
stepping), one frame per plant step, with the plan drawn in the scene: the planned positions of the
binding's tracked body (the cart-pole's pole mass) as small green spheres, the one planned for the frame's
step larger and yellow. The camera follows the tracked body's root (the cart). ``MUJOCO_GL`` is ``egl``
unless the user set it, before ``mujoco`` is imported (this module imports it only then, and ``--render``
checks it before anything else imports it); :func:`check_gl` opens and closes a renderer first, so that a
missing back end is an error (:class:`GLMissing`, naming the Debian package) before the run, not after it.
The GIF is written with Pillow (matplotlib's dependency). ``mujoco.Renderer`` is closed after use (else its
EGL context warns at exit).

A unicycle (the differential-drive base, ``plant_interface=robot``) is drawn on the base's model
(``robot_model``, :mod:`.base`): each recorded pose ``(x, y, theta)`` put on the chassis (its height the
base's at rest), the wheels turned by the arc between poses (what the encoders would read, not the physics:
the recording has no wheel angles), seen from above and behind the path; the plan's positions as green
spheres (the frame's step's larger and yellow), the poses already driven as small blue ones, and the flat
areas ``areas`` (the constraint sets and the goal disc of :mod:`lca_ros.viz.markers`, passed by the caller:
this module does not draw a problem's sets itself) as translucent boxes and discs on the floor.
"""

from __future__ import annotations

import gc
import math
import os
import sys

import numpy as np

from ..core.problem import Problem
from ..core.robot import is_unicycle

__all__ = ["GL_PACKAGES", "GLMissing", "check_gl", "frames", "render_gif", "write_png"]

#: the Debian packages each MUJOCO_GL back end needs
GL_PACKAGES = {"egl": "libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0", "osmesa": "libosmesa6",
               "glfw": "libglfw3 libgl1"}
#: the body whose planned positions are drawn, by system
TRACKED = {"cartpole": "pole"}
HEIGHT, WIDTH = 240, 320
BASE_HEIGHT, BASE_WIDTH = 360, 480  # the base's frames: a path of metres around a base of 30 cm
BASE_MODEL = "diffdrive.xml"  # a unicycle's (the robot's robot_model default)


class GLMissing(RuntimeError):
    """No OpenGL back end for MuJoCo's off-screen renderer (the message names the Debian package)."""


def _missing(e: Exception) -> GLMissing:
    backend = os.environ.get("MUJOCO_GL", "egl")
    detail = (str(e).strip().splitlines() or ["no detail"])[0].split(": ")[0][:120]
    return GLMissing(f"--render: no OpenGL back end for MuJoCo (MUJOCO_GL={backend}: {type(e).__name__}: {detail}); "
                     f"install the Debian package(s): apt-get install {GL_PACKAGES.get(backend, GL_PACKAGES['egl'])}")


def _mujoco():
    """``mujoco``, imported with ``MUJOCO_GL=egl`` unless set (GLMissing where its GL context cannot load)."""
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported: the off-screen back end
    try:
        import mujoco  # noqa: PLC0415  (after MUJOCO_GL)
    except (ImportError, RuntimeError, AttributeError, OSError) as e:  # PyOpenGL/EGL fail in many ways
        raise _missing(e) from None
    return mujoco


def _renderer(model, height: int = HEIGHT, width: int = WIDTH):
    mujoco = _mujoco()
    # a half-made GL context's __del__ fails too: its complaint dropped (the error below says what failed)
    hook, sys.unraisablehook = sys.unraisablehook, lambda _: None
    try:
        try:
            return mujoco.Renderer(model, height, width)
        except Exception as e:  # noqa: BLE001  (PyOpenGL/EGL raise ImportError, AttributeError, RuntimeError, ...)
            err = _missing(e)
        gc.collect()
    finally:
        sys.unraisablehook = hook
    raise err


def check_gl() -> None:
    """Open and close a renderer on an empty model (GLMissing where the back end is missing)."""
    model = _mujoco().MjModel.from_xml_string("<mujoco><visual><global offwidth='320' offheight='240'/></visual>"
                                              "<worldbody><geom size='1'/></worldbody></mujoco>")
    _renderer(model).close()


def frames(problem: Problem, states, plan_x=None, model: str | None = None, areas=()) -> list[np.ndarray]:
    """One ``HEIGHT x WIDTH x 3`` uint8 image per state of ``states`` (``[T, n]``; a None row, a step the
    recording missed, repeats the last frame), the plan ``plan_x`` (``[N+1, n]``) drawn in each; a unicycle's
    on the base (module docstring; ``model`` its MJCF, default :data:`BASE_MODEL`) with ``areas``, each
    ``(kind, center, size, rgba)``: ``cube`` (full extents) or ``cylinder`` (diameter, diameter, height)."""
    if is_unicycle(problem):
        return _base_frames(states, plan_x, model or BASE_MODEL, areas)
    mujoco = _mujoco()
    from .plant import BINDINGS, MujocoStepper  # noqa: PLC0415  (mujoco after MUJOCO_GL)

    stepper = MujocoStepper(problem, model)
    m, d = stepper.model, stepper.data
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TRACKED[BINDINGS[problem.ode].system])
    root = int(m.body_rootid[body]) if m.body_parentid[body] == 0 else int(m.body_parentid[body])
    planned = []
    for x in ([] if plan_x is None else np.asarray(plan_x, dtype=float)):
        stepper.set_state(x)
        planned.append(d.xipos[body].copy())
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 3.0, 90.0, -10.0
    out, renderer = [], _renderer(m)
    try:
        for t, x in enumerate(states):
            if x is None:
                out.append(out[-1] if out else np.zeros((HEIGHT, WIDTH, 3), np.uint8))
                continue
            stepper.set_state(np.asarray(x, dtype=float))
            cam.lookat[:] = [d.xpos[root][0], 0.0, -0.2]
            renderer.update_scene(d, cam)
            for k, pos in enumerate(planned):
                _sphere(renderer.scene, pos, 0.035 if k == t else 0.015,
                        (1.0, 0.85, 0.1, 0.9) if k == t else (0.1, 0.8, 0.2, 0.6))
            out.append(renderer.render().copy())
    finally:
        renderer.close()
    return out


def _base_frames(states, plan_x, model: str, areas) -> list[np.ndarray]:
    """A unicycle's frames on the diff-drive base (module docstring)."""
    mujoco = _mujoco()
    from .base import DiffDriveBase  # noqa: PLC0415  (mujoco after MUJOCO_GL)
    from .plant import model_path  # noqa: PLC0415  (as above)

    rows = [np.asarray(x, dtype=float) for x in states if x is not None]
    if not rows:
        raise ValueError("no recorded state to render")
    b = DiffDriveBase(model_path(model), rows[0])  # (at rest: its height on its wheels)
    m, d = b.model, b.data
    q, a = d.qpos, b.fadr
    planned = [] if plan_x is None else [np.array([x[0], x[1], 0.02]) for x in np.asarray(plan_x, dtype=float)]
    pts = np.array([p[:2] for p in planned] + [x[:2] for x in rows])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0]
    cam.distance, cam.azimuth, cam.elevation = float(np.max(hi - lo)) + 1.0, 90.0, -60.0
    m.vis.headlight.ambient[:] = 0.45  # (the model's one light is above its origin)
    out, renderer, last, driven = [], _renderer(m, BASE_HEIGHT, BASE_WIDTH), None, []
    try:
        for t, x in enumerate(states):
            if x is None:
                out.append(out[-1] if out else np.zeros((BASE_HEIGHT, BASE_WIDTH, 3), np.uint8))
                continue
            x = np.asarray(x, dtype=float)
            if last is not None:  # the wheels turned by the arc from the last pose (what its encoders would read)
                mid = (last[2] + x[2]) / 2.0
                ds = float(np.dot(x[:2] - last[:2], (math.cos(mid), math.sin(mid))))
                dth = float(x[2] - last[2])
                q[b.qadr[0]] += (ds - dth * b.track / 2.0) / b.radius
                q[b.qadr[1]] += (ds + dth * b.track / 2.0) / b.radius
            q[a:a + 2] = x[:2]
            q[a + 3:a + 7] = (math.cos(x[2] / 2.0), 0.0, 0.0, math.sin(x[2] / 2.0))
            mujoco.mj_forward(m, d)
            last = x
            renderer.update_scene(d, cam)
            for kind, center, size, rgba in areas:
                _geom(renderer.scene, kind, center, size, rgba)
            for k, pos in enumerate(planned):
                _sphere(renderer.scene, pos, 0.05 if k == t else 0.025,
                        (1.0, 0.85, 0.1, 0.9) if k == t else (0.1, 0.8, 0.2, 0.7))
            for pos in driven:
                _sphere(renderer.scene, pos, 0.015, (0.1, 0.3, 0.9, 0.9))
            driven.append(np.array([x[0], x[1], 0.03]))
            out.append(renderer.render().copy())
    finally:
        renderer.close()
    return out


def _geom(scene, kind: str, center, size, rgba) -> None:
    """A flat ``cube`` (full extents ``size``) or ``cylinder`` (diameter, diameter, height) in ``scene``."""
    mujoco = _mujoco()
    size = np.asarray(size, dtype=float)
    if kind == "cube":
        _add(scene, mujoco.mjtGeom.mjGEOM_BOX, size / 2.0, center, rgba)
    elif kind == "cylinder":
        _add(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, np.array([size[0] / 2.0, size[2] / 2.0, 0.0]), center, rgba)
    else:
        raise ValueError(f"an area is a cube or a cylinder, not {kind!r}")


def _sphere(scene, pos, radius: float, rgba) -> None:
    """A marker sphere in ``scene``."""
    _add(scene, _mujoco().mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]), pos, rgba)


def _add(scene, kind, size, pos, rgba) -> None:
    """A marker geom in ``scene`` (skipped when its geom buffer is full)."""
    mujoco = _mujoco()
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, dtype=float), np.asarray(pos, dtype=float),
                        np.eye(3).ravel(), np.asarray(rgba, dtype=np.float32))
    scene.ngeom += 1


def render_gif(path, problem: Problem, states, plan_x=None, model: str | None = None, areas=()) -> int:
    """Write the closed loop's frames (:func:`frames`) to the GIF ``path``, one per plant step at ``dt``
    (real time); returns the number of frames."""
    from PIL import Image  # noqa: PLC0415  (Pillow only to write a render)

    imgs = [Image.fromarray(f) for f in frames(problem, states, plan_x, model, areas)]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(round(1000 * float(problem.dt))),
                 loop=0, optimize=True)
    return len(imgs)


def write_png(path, image: np.ndarray) -> None:
    """One frame as a PNG (the docs' still)."""
    from PIL import Image  # noqa: PLC0415  (as above)

    Image.fromarray(image).save(path, optimize=True)
