"""numpy field helpers, dimension checks and the generated participant configuration."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from lca_ros.graph import Dual, PlantState, Reference, SolveRequest, Trajectory
from lca_ros.graph.arrays import check_dims, from_field, to_field
from lca_ros.graph.config import participant_config_xml

NS = {"c": "https://cdds.io/config"}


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


def _parse(env):
    return ET.fromstring(participant_config_xml(env))


def test_default_config_is_loopback_only():
    root = _parse({})
    dom = root.find("c:Domain", NS)
    assert dom.get("id") == "0"
    ifs = dom.findall("c:General/c:Interfaces/c:NetworkInterface", NS)
    assert [i.get("name") for i in ifs] == ["lo"]
    assert dom.find("c:General/c:AllowMulticast", NS).text == "false"
    assert dom.find("c:Discovery/c:ParticipantIndex", NS).text == "auto"
    assert dom.find("c:Discovery/c:MaxAutoParticipantIndex", NS).text == "32"
    peers = dom.findall("c:Discovery/c:Peers/c:Peer", NS)
    assert [p.get("address") for p in peers] == ["localhost"]


@pytest.mark.parametrize("rng", ["LOCALHOST", "OFF", "SYSTEM_DEFAULT", "subnetx", ""])
def test_other_ranges_stay_on_loopback(rng):
    root = _parse({"ROS_AUTOMATIC_DISCOVERY_RANGE": rng, "ROS_DOMAIN_ID": "42"})
    assert root.find("c:Domain", NS).get("id") == "42"
    assert root.find(".//c:NetworkInterface", NS).get("name") == "lo"
    assert root.find(".//c:AllowMulticast", NS).text == "false"


def test_subnet_only_when_asked():
    root = _parse({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "10.0.0.2;hostb"})
    assert root.find(".//c:NetworkInterface", NS) is None
    assert root.find(".//c:AllowMulticast", NS) is None
    assert [p.get("address") for p in root.findall(".//c:Peer", NS)] == ["10.0.0.2", "hostb"]


def test_static_peers_without_subnet_keep_multicast_off():
    root = _parse({"ROS_STATIC_PEERS": "10.0.0.2"})
    assert root.find(".//c:AllowMulticast", NS).text == "false"
    assert [p.get("address") for p in root.findall(".//c:Peer", NS)] == ["localhost", "10.0.0.2"]


def test_bad_domain_id():
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        participant_config_xml({"ROS_DOMAIN_ID": "300"})
