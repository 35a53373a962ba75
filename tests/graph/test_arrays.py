"""numpy field helpers and the dimension checks, on the generated lca_msgs classes."""

from __future__ import annotations

import numpy as np
import pytest
from lca_msgs.msg import Dual, PlantState, Reference, SolveRequest, Trajectory

from lca_ros.graph.arrays import check_dims, from_field, to_field


def _traj(**kw):
    n, m, N = 3, 2, 4
    base = dict(horizon=N, state_dim=n, input_dim=m, x=[0.0] * ((N + 1) * n), u=[0.0] * (N * m),
                gain_type="lqr_2dof", k_fb=[0.0] * (N * m * n), ff_dim=2,
                k_ff=[0.0] * (N * m * 2), nu=[0.0] * (N * m))
    base.update(kw)
    return Trajectory(**base)


def test_roundtrip_row_major():
    r = np.arange(12.0).reshape(4, 3)
    msg = Reference(horizon=3, ref_dim=3, r=to_field(r))
    check_dims(msg)
    assert np.array_equal(from_field(msg, "r", (4, 3)), r)
    assert list(msg.r[:3]) == [0.0, 1.0, 2.0]
    with pytest.raises(ValueError, match="shape"):
        to_field(r, shape=(3, 4))


def test_valid_messages_pass():
    check_dims(_traj())
    check_dims(_traj(gain_type="ilqr", ff_dim=0, k_ff=[], nu=[]))
    check_dims(Dual(horizon=2, ref_dim=1, v=[0.0] * 3, input_dim=1, w=[0.0] * 2))
    check_dims(PlantState(state_dim=2, input_dim=1, x=[1.0, 2.0], u=[0.5]))
    check_dims(SolveRequest(state_dim=2, x0=[0.0, 1.0], input_dim=1, u_init=[0.0] * 5))


@pytest.mark.parametrize("msg, field", [
    (Reference(horizon=3, ref_dim=2, r=[0.0] * 7), "Reference.r"),
    (Reference(horizon=3, ref_dim=2, r=[0.0] * 8, input_dim=1, a=[0.0] * 2), "Reference.a"),
    (_traj(x=[0.0] * 14), "Trajectory.x"),
    (_traj(k_fb=[0.0] * 5), "Trajectory.k_fb"),
    (_traj(nu=[]), "Trajectory.nu"),
    (_traj(gain_type="pid"), "Trajectory.gain_type"),
    (Dual(horizon=2, ref_dim=1, v=[0.0] * 2), "Dual.v"),
    (PlantState(state_dim=2, x=[1.0]), "PlantState.x"),
    (SolveRequest(state_dim=2, x0=[0.0, 1.0], input_dim=2, u_init=[0.0] * 3), "SolveRequest.u_init"),
])
def test_mismatch_names_the_field(msg, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        check_dims(msg)


def test_non_finite_rejected():
    msg = PlantState(state_dim=2, x=[1.0, float("nan")])
    with pytest.raises(ValueError, match=r"PlantState\.x: contains NaN"):
        check_dims(msg)
    check_dims(msg, finite=False)


def test_from_field_error_names_field():
    with pytest.raises(ValueError, match=r"Dual\.w: expected 6 values"):
        from_field(Dual(w=[1.0]), "w", (3, 2))
