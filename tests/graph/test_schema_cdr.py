"""Serialization and type hashes of every message type against rosbags (independent CDR)."""

from __future__ import annotations

import random

import numpy as np
import pytest
from ros2_pyterfaces.core import Array, BoundedString, Sequence
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Nodetype

from lca_ros.graph import schema
from lca_ros.graph.introspect import msg_to_dict
from lca_ros.graph.msgs import LCA_TYPES

STD_TYPES = [
    "std_msgs/msg/Header", "builtin_interfaces/msg/Time", "std_msgs/msg/String",
    "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path",
]
RMW_TYPES = list(schema.RMW_DDS_COMMON_MSGS)
ALL_TYPES = list(LCA_TYPES) + STD_TYPES + RMW_TYPES

_INT_RANGES = {
    "int8": (-128, 127), "uint8": (0, 255), "byte": (0, 255), "char": (0, 255),
    "int16": (-2**15, 2**15 - 1), "uint16": (0, 2**16 - 1), "int32": (-2**31, 2**31 - 1),
    "uint32": (0, 2**32 - 1), "int64": (-2**63, 2**63 - 1), "uint64": (0, 2**64 - 1),
}
_NP = {"float64": np.float64, "float32": np.float32, "uint8": np.uint8, "int8": np.int8,
       "uint16": np.uint16, "int16": np.int16, "uint32": np.uint32, "int32": np.int32,
       "uint64": np.uint64, "int64": np.int64, "char": np.uint8, "byte": np.uint8}


@pytest.fixture(scope="module")
def typestore():
    """Jazzy typestore + lca_msgs registered from the same .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in LCA_TYPES:
        types.update(get_types_from_msg(schema.get_msg_text(name), name))
    store.register(types)
    return store


def _random_value(entry, rng: random.Random):
    if isinstance(entry, str):
        if entry == "bool":
            return rng.random() < 0.5
        if entry == "string":
            return "".join(rng.choice("abcxyz_ /09") for _ in range(rng.randint(0, 12)))
        if entry in ("float32",):
            return float(np.float32(rng.uniform(-1e3, 1e3)))
        if entry == "float64":
            return rng.uniform(-1e6, 1e6)
        lo, hi = _INT_RANGES[entry]
        return rng.randint(lo, hi)
    if isinstance(entry, BoundedString):
        return "".join(rng.choice("abc/") for _ in range(rng.randint(0, 20)))
    if isinstance(entry, Array):
        return [_random_value(entry.subtype, rng) for _ in range(entry.length)]
    if isinstance(entry, Sequence):
        return [_random_value(entry.subtype, rng) for _ in range(rng.randint(0, 7))]
    return _random_msg(entry[schema.TYPENAME_KEY], rng)


def _random_msg(typename: str, rng: random.Random):
    sch = schema.get_schema(typename)
    cls = schema.get_type(typename)
    return cls(**{k: _random_value(v, rng) for k, v in sch.items() if k != schema.TYPENAME_KEY})


def _to_rosbags(msg, typename: str, store):
    """Build the rosbags message object holding the same values as our ``msg``."""
    _, fields = store.fielddefs[typename]
    kwargs = {}
    for name, (kind, detail) in fields:
        value = getattr(msg, name)
        if kind == Nodetype.BASE:
            kwargs[name] = value
        elif kind == Nodetype.NAME:
            kwargs[name] = _to_rosbags(value, detail, store)
        else:
            (sub_kind, sub_detail), _ = detail
            if sub_kind == Nodetype.NAME:
                kwargs[name] = [_to_rosbags(v, sub_detail, store) for v in value]
            elif sub_detail[0] == "string":
                kwargs[name] = list(value)
            else:
                kwargs[name] = np.array(value, dtype=_NP[sub_detail[0]])
    return store.types[typename](**kwargs)


@pytest.mark.parametrize("typename", ALL_TYPES)
def test_cdr_bytes_equal_rosbags(typename, typestore):
    rng = random.Random(hash(typename) & 0xFFFF)
    for _ in range(20):
        msg = _random_msg(typename, rng)
        ours = msg.serialize()
        theirs = bytes(typestore.serialize_cdr(_to_rosbags(msg, typename, typestore), typename))
        assert ours[:4] == b"\x00\x01\x00\x00"  # XCDR1 / CDR_LE, as rmw_cyclonedds
        assert ours == theirs
        back = type(msg).deserialize(theirs)
        assert msg_to_dict(back) == msg_to_dict(msg)


def test_dds_type_names():
    ref = schema.get_type("lca_msgs/msg/Reference")
    assert ref.__idl_typename__ == "lca_msgs::msg::dds_::Reference_"
    assert schema.dds_type_name("std_msgs/msg/String") == "std_msgs::msg::dds_::String_"
    assert schema.ros_type_name("lca_msgs::msg::dds_::Dual_") == "lca_msgs/msg/Dual"
    assert schema.ros_type_name("std_msgs/Header") == "std_msgs/msg/Header"
    assert ref.__idl__.keyless
    annotations = getattr(ref, "__idl_annotations__", {})
    assert annotations.get("extensibility", "final") == "final"


def test_string_type_hash():
    assert schema.type_hash("std_msgs/msg/String") == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )


@pytest.mark.parametrize("typename", list(LCA_TYPES) + STD_TYPES)
def test_type_hash_matches_rosbags(typename, typestore):
    assert schema.type_hash(typename) == typestore.hash_rihs01(typename)


def test_rmw_dds_common_hash_matches_rosbags_on_same_text():
    # rosbags' Jazzy store spells Gid.data as char[16] (another hash), so register the
    # Jazzy .msg text (uint8[16]) in an empty store and compare there.
    store = get_typestore(Stores.EMPTY)
    types = {}
    for name, text in schema.RMW_DDS_COMMON_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    for name in RMW_TYPES:
        assert schema.type_hash(name) == store.hash_rihs01(name)


def test_msg_files_parsed_at_import():
    ref = schema.get_schema("lca_msgs/msg/Reference")
    assert list(ref)[1:] == ["header", "solve_id", "iteration", "horizon", "ref_dim", "r",
                             "input_dim", "a", "rho"]
    traj = schema.get_schema("lca_msgs/msg/Trajectory")
    assert "gain_type" in traj and traj["k_fb"] == Sequence("float64")
    assert schema.msg_dir().name == "msg"


def test_msgdef_is_readable_by_rosbags():
    text = schema.msgdef("lca_msgs/msg/Dual")
    assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    # rosbags can rebuild the types from the bag message definition
    types = get_types_from_msg(text.split("=" * 80)[0], "lca_msgs/msg/Dual")
    assert "lca_msgs/msg/Dual" in types


def test_parse_msg_features():
    text = "# comment\nint32 A=3\nuint8[4] fixed\nfloat64[<=3] bounded\nstring<=5 name  # c\n"
    sch = schema.parse_msg(text, "pkg/msg/T")
    assert sch["fixed"] == Array("uint8", 4)
    assert sch["bounded"] == Sequence("float64", 3)
    assert sch["name"] == BoundedString(5)
    assert "A" not in sch
    with pytest.raises(ValueError, match="line 1"):
        schema.parse_msg("not a field line!", "pkg/msg/Bad")
