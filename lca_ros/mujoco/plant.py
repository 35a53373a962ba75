"""MuJoCo as the plant: ``x_{t+1} = F(x_t, u_t)`` by stepping a ``mujoco.MjData`` (``plant_integrator: mujoco``).

The scenario key ``mujoco_model`` (``--set mujoco_model=FILE``) names an MJCF file: a bare name is one under
``sim/models/``, anything else a path. A :class:`Binding` says how a system's state and input sit in its model,
keyed by the system's vector field (the one the model replaces)::

    x = (qpos[j_1..j_k], qvel[j_1..j_k])   the binding's joints, in the state's order (hinge/slide: 1 dof each)
    ctrl = input_map(g u, params)          the binding's actuators; g the mismatch's u_gain

(the cart-pole: joints ``slider``, ``hinge``, actuator ``force``, ``ctrl = force_limit tanh(u / input_gain)``
with the problem's parameters). One step sets ``qpos, qvel, ctrl`` from ``(x, u)`` and calls ``mj_step``
``substeps`` times: ``opt.timestep = dt / substeps`` and ``opt.integrator = RK4`` always, a model file's own
values overridden (:attr:`MujocoStepper.notes` says which, for the plant's log). With the nominal model this
is the project's RK4 plant (``core/plant.py``) on the same vector field: equal to ~1e-13 per run.

``mismatch`` scales the model's own values: a binding's mass keys (``m_c``, ``m_p``) a body's mass and inertia,
its length keys (``l``) a body's centre of mass and (squared) inertia, ``g`` the gravity; the input map's
parameters (``force_limit``, ``input_gain``) and ``u_gain`` scale the input as in the RK4 plant.

A state or control MuJoCo cannot integrate (a NaN, an infinity, or a magnitude past its ``mjMAXVAL``, 1e10:
MuJoCo's own checks, after which it would silently zero the control or reset the data and go on; auto-reset is
disabled here) comes back as a NaN state, so the plant's loop ends the run at that step (``stop_reason:
non_finite``); :attr:`MujocoStepper.warning` names MuJoCo's warning (``mjWARN_BADCTRL``, ``mjWARN_BADQACC``, ...).
MuJoCo's warning text goes to this module's :mod:`logging` logger (``mju_user_warning``), not to the
``MUJOCO_LOG.TXT`` that MuJoCo would otherwise append to in the working directory.
Bad input (a file that is missing or does not parse, a joint or an actuator the binding names that the model
lacks or that has the wrong type, a system without a binding) is a ``ValueError`` naming it.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import mujoco
import numpy as np

from ..core.plant_settings import INPUT_GAIN, check_mismatch
from ..core.problem import Problem
from ..scenarios.data import sim_dir
from ..systems import cartpole

__all__ = ["BINDINGS", "Binding", "MujocoStepper", "load_model", "model_path"]


@dataclass(frozen=True)
class Binding:
    """How a system sits in an MJCF model (module docstring): its joints (state order), its actuators (input
    order), the input map ``(u, params) -> ctrl``, and the mismatch keys it scales: ``masses`` and
    ``lengths`` name a body each, ``gravity`` the key that scales ``opt.gravity``."""

    system: str
    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    input_map: Callable[[np.ndarray, dict], np.ndarray]
    masses: dict
    lengths: dict
    gravity: str | None = None


def _cartpole_force(u, params) -> np.ndarray:
    """``force_limit * tanh(u / input_gain)`` (:func:`lca_ros.systems.cartpole.force`, in numpy)."""
    return np.array([params["force_limit"] * np.tanh(float(u[0]) / params["input_gain"])])


#: the systems MuJoCo can be the plant of, by their vector field
BINDINGS = {cartpole.ode: Binding("cartpole", ("slider", "hinge"), ("force",), _cartpole_force,
                                  masses={"m_c": "cart", "m_p": "pole"}, lengths={"l": "pole"}, gravity="g")}

#: MuJoCo's warnings (mju_warning): logged here instead of appended to MUJOCO_LOG.TXT in the working directory
mujoco.set_mju_user_warning(logging.getLogger(__name__).warning)

_JOINT_TYPES = (int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))
#: MuJoCo's checks of what it integrates (past them it would zero the control or reset the data, and go on)
_BAD_STATE = (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC,
              mujoco.mjtWarning.mjWARN_BADCTRL)


def model_path(name: str) -> Path:
    """The MJCF file ``name`` names: a bare file name under ``sim/models/``, else a path as given."""
    p = Path(str(name))
    return sim_dir() / "models" / p if len(p.parts) == 1 and not p.is_absolute() else p


def load_model(name: str) -> mujoco.MjModel:
    """The compiled model of ``name`` (ValueError naming the file: missing, or MuJoCo's parse error)."""
    path = model_path(name)
    if not path.is_file():
        raise ValueError(f"mujoco_model {name!r}: no such file {path}")
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as e:  # MuJoCo's XML/compile error, on one line
        raise ValueError(f"mujoco_model {path}: does not parse: {' '.join(str(e).split())}") from None


def _id(model, kind, name: str) -> int:
    return mujoco.mj_name2id(model, kind, name)


class MujocoStepper:
    """The MuJoCo plant's one-step map (module docstring): ``stepper(x, u) -> x_next`` (numpy)."""

    def __init__(self, problem: Problem, model: str | None = None, substeps: int = 10,
                 mismatch: dict | None = None) -> None:
        binding = BINDINGS.get(problem.ode)
        if binding is None:
            raise ValueError(f"plant_integrator mujoco: {problem.name}'s system has no MuJoCo model binding "
                             f"(MuJoCo plants: {', '.join(b.system for b in BINDINGS.values())})")
        name = model or problem.mujoco_model
        if not name:
            raise ValueError(f"plant_integrator mujoco: {problem.name} names no MJCF model (scenario key "
                             "mujoco_model, or --set mujoco_model=FILE)")
        self.binding, self.path = binding, model_path(name)
        self.model = m = load_model(name)
        self._check(problem, binding)
        mismatch = dict(mismatch or {})
        check_mismatch(mismatch)
        self.gain = float(mismatch.pop(INPUT_GAIN, 1.0))
        known = {*binding.masses, *binding.lengths, *([binding.gravity] if binding.gravity else []), *problem.params}
        unknown = sorted(set(mismatch) - known)
        if unknown:
            raise ValueError(f"mismatch: unknown parameter(s) {unknown}; {problem.name} has {sorted(problem.params)}")
        self.params = {k: v * float(mismatch.get(k, 1.0)) for k, v in problem.params.items()}
        self.notes = self._plant_options(float(problem.dt) / int(substeps))
        self._scale(mismatch)
        self.substeps = int(substeps)
        self.data = mujoco.MjData(m)
        self.qpos = np.array([m.jnt_qposadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in binding.joints])
        self.qvel = np.array([m.jnt_dofadr[_id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in binding.joints])
        self.ctrl = np.array([_id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in binding.actuators])
        self.warning = None  # MuJoCo's warning at the first step it could not integrate

    def _check(self, problem: Problem, b: Binding) -> None:
        """The binding's joints and actuators exist (joints: slide or hinge), and its sizes are the problem's."""
        m, where = self.model, f"mujoco_model {self.path}"
        if 2 * len(b.joints) != problem.n or len(b.actuators) != problem.m:
            raise ValueError(f"{where}: {b.system} binds {len(b.joints)} joints and {len(b.actuators)} actuator(s), "
                             f"{problem.name} has {problem.n} states and {problem.m} input(s)")
        for j in b.joints:
            jid = _id(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            if jid < 0:
                names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)]
                raise ValueError(f"{where}: no joint {j!r} ({b.system}'s state {', '.join(b.joints)}; the model's "
                                 f"joints: {names})")
            if int(m.jnt_type[jid]) not in _JOINT_TYPES:
                raise ValueError(f"{where}: joint {j!r} is a {mujoco.mjtJoint(m.jnt_type[jid]).name}, expected a "
                                 "slide or hinge joint (one coordinate of the state)")
        for a in b.actuators:
            if _id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) < 0:
                names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
                raise ValueError(f"{where}: no actuator {a!r} ({b.system}'s input; the model's actuators: {names})")
        if m.nu != len(b.actuators) or m.na:
            raise ValueError(f"{where}: {m.nu} actuator(s) ({m.na} with activation state); {b.system} drives "
                             f"exactly {list(b.actuators)}, stateless")

    def _plant_options(self, timestep: float) -> list[str]:
        """The plant's timestep and RK4 over the model's own (what changed, as log lines); auto-reset off."""
        opt, notes = self.model.opt, []
        if opt.timestep != timestep:
            notes.append(f"{self.path.name}: timestep {opt.timestep:g} -> {timestep:g} s (dt / plant_substeps)")
        if opt.integrator != mujoco.mjtIntegrator.mjINT_RK4:
            notes.append(f"{self.path.name}: integrator {mujoco.mjtIntegrator(opt.integrator).name} -> mjINT_RK4")
        opt.timestep, opt.integrator = timestep, mujoco.mjtIntegrator.mjINT_RK4
        opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET  # a blow-up stays one (no silent reset)
        return notes

    def _scale(self, mismatch: dict) -> None:
        """The mismatch's factors on the model's masses, lengths and gravity (module docstring)."""
        m, b = self.model, self.binding
        for key, body in b.masses.items():
            i, f = _id(m, mujoco.mjtObj.mjOBJ_BODY, body), float(mismatch.get(key, 1.0))
            m.body_mass[i] *= f
            m.body_inertia[i] *= f
        for key, body in b.lengths.items():
            i, f = _id(m, mujoco.mjtObj.mjOBJ_BODY, body), float(mismatch.get(key, 1.0))
            m.body_ipos[i] *= f
            m.body_inertia[i] *= f * f
        if b.gravity:
            m.opt.gravity[:] = m.opt.gravity * float(mismatch.get(b.gravity, 1.0))
        mujoco.mj_setConst(m, mujoco.MjData(m))  # the derived constants of the scaled model

    def set_state(self, x) -> None:
        """``qpos``, ``qvel`` of the binding's joints from the state ``x`` (forward kinematics done)."""
        d, k = self.data, len(self.qpos)
        d.qpos[self.qpos], d.qvel[self.qvel] = x[:k], x[k:]
        mujoco.mj_forward(self.model, d)

    def __call__(self, x, u) -> np.ndarray:
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        d, k = self.data, len(self.qpos)
        d.time = 0.0
        d.qpos[self.qpos], d.qvel[self.qvel] = x[:k], x[k:]
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            return np.full_like(x, np.nan)
        d.ctrl[self.ctrl] = self.binding.input_map(self.gain * u, self.params)
        before = [d.warning[w].number for w in _BAD_STATE]
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, d)
        bad = [w for w, n in zip(_BAD_STATE, before) if d.warning[w].number > n]
        out = np.concatenate([d.qpos[self.qpos], d.qvel[self.qvel]])
        if bad or not np.all(np.isfinite(out)):
            if self.warning is None:
                self.warning = ", ".join(mujoco.mjtWarning(w).name for w in bad) or "non-finite state"
            return np.full_like(x, np.nan)
        return out
