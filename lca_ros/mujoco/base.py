"""A differential-drive base on MuJoCo (``robot_sim: mujoco``): the stand-in robot's physics.

The model (``sim/models/diffdrive.xml``; any MJCF with these names) has a chassis on the free
joint ``base``, two wheel hinges ``left_wheel`` / ``right_wheel`` (a positive angle rolls the
base forwards) driven by the velocity actuators ``left_motor`` / ``right_motor`` (torque
``kv (target - speed)`` clamped to the actuator's forcerange: the torque limit), the wheels'
cylinder geoms ``left_tire`` / ``right_tire`` and a plane ``floor``. The kinematics are read
from it: wheel radius ``r`` (the tires' radius) and track ``b`` (the wheels' distance).

A command ``(v, omega)`` (a Twist's ``linear.x``, ``angular.z``) sets the wheels' target speeds

    w_l = (v - omega b / 2) / r,    w_r = (v + omega b / 2) / r      (rad/s)

and the physics (contacts with the floor, friction, the torque limit) decides what the chassis
does. :meth:`DiffDriveBase.pose` / :meth:`~DiffDriveBase.twist` are the chassis' truth (``x, y,
yaw``; forward speed and yaw rate in its own frame); :class:`EncoderOdometry` is dead reckoning
from the wheels' joint angles, updated every physics step: over a step with angle increments
``d_l, d_r``,

    ds = r (d_l + d_r) / 2,    dtheta = r (d_r - d_l) / b,
    (x, y) += ds sinc(dtheta / 2) (cos, sin)(theta + dtheta / 2),    theta += dtheta

(the exact arc of a constant-curvature step), which equals the truth while the wheels roll
without slipping and drifts when they slip.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["ACTUATORS", "BaseStepper", "DiffDriveBase", "EncoderOdometry", "FREE_JOINT", "JOINTS", "TIRES",
           "wheel_speeds"]

FREE_JOINT = "base"
JOINTS = ("left_wheel", "right_wheel")
ACTUATORS = ("left_motor", "right_motor")
TIRES = ("left_tire", "right_tire")
FLOOR = "floor"
SETTLE = 0.3  # s of physics at zero command before the first step: the base comes to rest on its contacts
#: MuJoCo's warnings a step that could not be integrated raises (MuJoCo then resets the data to the model's start)
_BAD_STATE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)
#: MuJoCo's warning text to this module's logger, not appended to MUJOCO_LOG.TXT in the working directory
mujoco.set_mju_user_warning(logging.getLogger(__name__).warning)


def wheel_speeds(v: float, omega: float, radius: float, track: float) -> tuple[float, float]:
    """``(w_l, w_r)`` in rad/s of command ``(v, omega)`` (module docstring)."""
    return (v - omega * track / 2.0) / radius, (v + omega * track / 2.0) / radius


def _yaw(q) -> float:
    """Yaw (ZYX) of MuJoCo quaternion ``q = (w, x, y, z)``."""
    w, x, y, z = (float(c) for c in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class EncoderOdometry:
    """Dead reckoning ``(x, y, theta)`` from the wheels' joint angles (module docstring)."""

    def __init__(self, radius: float, track: float, pose, angles) -> None:
        self.r, self.b = float(radius), float(track)
        self.pose = np.asarray(pose, dtype=float).copy()
        self.angles = np.asarray(angles, dtype=float).copy()

    def update(self, angles) -> np.ndarray:
        """The pose after the wheels turned to ``angles = (phi_l, phi_r)``."""
        angles = np.asarray(angles, dtype=float)
        d_l, d_r = angles - self.angles
        self.angles = angles.copy()
        ds, dth = self.r * (d_l + d_r) / 2.0, self.r * (d_r - d_l) / self.b
        half = dth / 2.0
        chord = ds * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
        x, y, th = self.pose
        self.pose = np.array([x + chord * math.cos(th + half), y + chord * math.sin(th + half), th + dth])
        return self.pose


class DiffDriveBase:
    """The base: its model and data, the command, the physics steps, what its sensors read.

    ``path``: the MJCF file; ``x0 = (x, y, yaw)``: where it starts; ``friction``: the tires' and
    the floor's sliding friction instead of the model's (None: the model's); ``torque_limit``: the
    motors' forcerange ``[-T, T]`` N m instead of the model's (None: the model's). ValueError for a
    file that does not exist or does not parse, or a model without the names above (naming them).
    """

    def __init__(self, path, x0=(0.0, 0.0, 0.0), friction: float | None = None,
                 torque_limit: float | None = None) -> None:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"diff-drive model {path}: no such file")
        try:
            self.model = m = mujoco.MjModel.from_xml_path(str(path))
        except ValueError as e:
            raise ValueError(f"diff-drive model {path} does not load: {str(e).strip().splitlines()[0]}") from None
        self.path = path
        self._check(m)
        self.data = d = mujoco.MjData(m)
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINTS]
        self.qadr = [int(m.jnt_qposadr[j]) for j in jid]
        self.vadr = [int(m.jnt_dofadr[j]) for j in jid]
        self.act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in ACTUATORS]
        free = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, FREE_JOINT)
        self.fadr, self.chassis = int(m.jnt_qposadr[free]), int(m.jnt_bodyid[free])
        tires = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in TIRES]
        if friction is not None:
            for g in (*tires, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR)):
                m.geom_friction[g, 0] = float(friction)
        if torque_limit is not None:
            for a in self.act:
                m.actuator_forcelimited[a] = 1
                m.actuator_forcerange[a] = (-float(torque_limit), float(torque_limit))
        mujoco.mj_forward(m, d)
        self.radius = float(m.geom_size[tires[0], 0])
        wheel_y = [float(d.xpos[m.jnt_bodyid[j]][1] - d.xpos[self.chassis][1]) for j in jid]
        self.track = abs(wheel_y[0] - wheel_y[1])
        if self.radius <= 0 or self.track <= 0 or wheel_y[0] <= wheel_y[1]:
            raise ValueError(f"diff-drive model {path}: {JOINTS[0]} must be left of {JOINTS[1]} (+y) with tires of "
                             f"positive radius (got wheel y {wheel_y}, radius {self.radius})")
        d.qpos[self.fadr:self.fadr + 2] = np.asarray(x0, dtype=float)[:2]
        d.qpos[self.fadr + 3:self.fadr + 7] = (math.cos(x0[2] / 2.0), 0.0, 0.0, math.sin(x0[2] / 2.0))
        self.time = 0.0  # s of physics since the start (after settling)
        for _ in range(round(SETTLE / m.opt.timestep)):
            mujoco.mj_step(m, d)
        bad = [mujoco.mjtWarning(w).name for w in _BAD_STATE if d.warning[w].number]
        if bad or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise ValueError(f"diff-drive model {path}: its state went non-finite while it settled at rest "
                             f"({', '.join(bad) or 'qpos/qvel'})")
        self.encoders = EncoderOdometry(self.radius, self.track, self.pose(), self.angles())

    @staticmethod
    def _check(m) -> None:
        """The names the base needs, each of its kind (ValueError naming what is missing or wrong)."""
        def named(kind, name):
            return mujoco.mj_name2id(m, kind, name)
        missing = [f"joint {n!r}" for n in (FREE_JOINT, *JOINTS) if named(mujoco.mjtObj.mjOBJ_JOINT, n) < 0]
        missing += [f"actuator {n!r}" for n in ACTUATORS if named(mujoco.mjtObj.mjOBJ_ACTUATOR, n) < 0]
        missing += [f"geom {n!r}" for n in (*TIRES, FLOOR) if named(mujoco.mjtObj.mjOBJ_GEOM, n) < 0]
        if missing:
            raise ValueError(f"the diff-drive model lacks {', '.join(missing)} (it needs the free joint "
                             f"{FREE_JOINT!r}, the wheel hinges {list(JOINTS)} driven by the velocity actuators "
                             f"{list(ACTUATORS)}, the tire cylinders {list(TIRES)} and the plane {FLOOR!r})")
        wrong = []
        if m.jnt_type[named(mujoco.mjtObj.mjOBJ_JOINT, FREE_JOINT)] != mujoco.mjtJoint.mjJNT_FREE:
            wrong.append(f"joint {FREE_JOINT!r} is not a free joint")
        for j, a in zip(JOINTS, ACTUATORS):
            jid, aid = named(mujoco.mjtObj.mjOBJ_JOINT, j), named(mujoco.mjtObj.mjOBJ_ACTUATOR, a)
            if m.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                wrong.append(f"joint {j!r} is not a hinge")
            if m.actuator_trntype[aid] != mujoco.mjtTrn.mjTRN_JOINT or m.actuator_trnid[aid, 0] != jid:
                wrong.append(f"actuator {a!r} does not drive joint {j!r}")
            kv = m.actuator_gainprm[aid, 0]
            if not (kv > 0 and m.actuator_biasprm[aid, 2] == -kv and m.actuator_biasprm[aid, 1] == 0):
                wrong.append(f"actuator {a!r} is not a velocity actuator (kv > 0)")
        for t in TIRES:
            if m.geom_type[named(mujoco.mjtObj.mjOBJ_GEOM, t)] != mujoco.mjtGeom.mjGEOM_CYLINDER:
                wrong.append(f"geom {t!r} is not a cylinder")
        if wrong:
            raise ValueError(f"the diff-drive model does not fit: {'; '.join(wrong)}")

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    def command(self, v: float, omega: float) -> None:
        """The wheels' target speeds from ``(v, omega)`` (module docstring)."""
        self.data.ctrl[self.act] = wheel_speeds(float(v), float(omega), self.radius, self.track)

    def steps(self, seconds: float) -> int:
        """How many physics steps make ``seconds`` (ValueError unless a whole number of them, to 1e-9)."""
        n = round(seconds / self.timestep)
        if n < 1 or abs(n * self.timestep - seconds) > 1e-9 * max(1.0, seconds):
            raise ValueError(f"{seconds:g} s is not a whole number of the model's {self.timestep:g} s steps "
                             f"({self.path})")
        return n

    def step(self, seconds: float) -> None:
        """``seconds`` of physics with the command as it is. FloatingPointError, naming the time and
        MuJoCo's warning, on a state that went non-finite or that MuJoCo could not integrate (it
        resets its data then: the base would jump back to the model's start)."""
        m, d = self.model, self.data
        before = [d.warning[w].number for w in _BAD_STATE]
        for k in range(self.steps(seconds)):
            mujoco.mj_step(m, d)
            bad = [mujoco.mjtWarning(w).name for w, n in zip(_BAD_STATE, before) if d.warning[w].number > n]
            if bad or not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
                t = self.time + (k + 1) * m.opt.timestep
                raise FloatingPointError(f"the MuJoCo base's state went non-finite at t = {t:g} s "
                                         f"({', '.join(bad) or 'qpos/qvel'})")
            self.encoders.update(self.angles())
        self.time += seconds

    def angles(self) -> np.ndarray:
        """The wheels' joint angles ``(phi_l, phi_r)`` (rad)."""
        return self.data.qpos[self.qadr].copy()

    def pose(self) -> np.ndarray:
        """The chassis' truth ``(x, y, yaw)`` (yaw in (-pi, pi])."""
        q = self.data.qpos
        return np.array([q[self.fadr], q[self.fadr + 1], _yaw(q[self.fadr + 3:self.fadr + 7])])

    def twist(self) -> tuple[float, float]:
        """The chassis' truth ``(forward speed, yaw rate)`` in its own frame."""
        out = np.zeros(6)  # (angular, linear) at the chassis' origin, world axes (MuJoCo's "local" are inertial)
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self.chassis, out, 0)
        rot = self.data.xmat[self.chassis].reshape(3, 3)  # chassis -> world
        return float(rot[:, 0] @ out[3:]), float(rot[:, 2] @ out[:3])

    def encoder_twist(self) -> tuple[float, float]:
        """``(v, omega)`` from the wheels' joint speeds through the kinematics (what the encoders say)."""
        w_l, w_r = self.data.qvel[self.vadr]
        return self.radius * (w_l + w_r) / 2.0, self.radius * (w_r - w_l) / self.track

    def joint_state(self) -> tuple[tuple[str, str], np.ndarray, np.ndarray, np.ndarray]:
        """The wheels' ``(names, positions (rad), velocities (rad/s), efforts (N m))``."""
        return JOINTS, self.angles(), self.data.qvel[self.vadr].copy(), self.data.actuator_force[self.act].copy()


class BaseStepper:
    """The unicycle's plant map ``x_{t+1} = f(x_t, u_t)`` executed on the MuJoCo base (``dt`` of its physics
    with the command ``gain * u``): the closed-loop study's plant for the unicycle on the MuJoCo base.

    The base has a state the unicycle's ``x = (x, y, theta)`` lacks (velocities, the wheels' speeds):
    the map keeps it between calls. A state that is not the one it returned last is put on the base:
    one more than ``RESTART`` m from it (a new run's start) on a fresh base at rest there; a nearer
    one (process noise added to its last) by moving the chassis' pose, its velocities kept. Returns
    the chassis' truth, its yaw unwrapped to the turn nearest the state it was given.
    """

    RESTART = 0.5  # m

    def __init__(self, path, dt: float, gain: float = 1.0) -> None:
        self.path, self.dt, self.gain = Path(path), float(dt), float(gain)
        self.base: DiffDriveBase | None = None
        self.last: np.ndarray | None = None

    def reset(self) -> None:
        """A new run: the next call puts a fresh base at rest on the state it is given, wherever that is."""
        self.base = self.last = None

    def _place(self, x) -> None:
        if self.base is None or self.last is None or np.hypot(*(x[:2] - self.last[:2])) > self.RESTART:
            self.base = DiffDriveBase(self.path, x)
            self.base.steps(self.dt)
            return
        q = self.base.data.qpos
        a = self.base.fadr
        q[a:a + 2] = x[:2]
        q[a + 3:a + 7] = (math.cos(x[2] / 2.0), 0.0, 0.0, math.sin(x[2] / 2.0))
        mujoco.mj_forward(self.base.model, self.base.data)

    def __call__(self, x, u) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.last is None or not np.array_equal(x, self.last):
            self._place(x)
        self.base.command(*(self.gain * np.asarray(u, dtype=float)))
        self.base.step(self.dt)
        p = self.base.pose()
        p[2] += 2.0 * math.pi * round((x[2] - p[2]) / (2.0 * math.pi))
        self.last = p.copy()
        return p
