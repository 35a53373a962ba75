"""Message schemas: ``.msg`` parsing, RIHS01 type hashes and Cyclone DDS IDL types.

Every message type used on the graph is described once, as a *core schema* in the
format of :mod:`ros2_pyterfaces.core` (a dict ``{"__typename": "pkg/msg/Name",
field: entry, ...}``):

* ROS 2 ``common_interfaces`` (``std_msgs``, ``builtin_interfaces``, ``geometry_msgs``,
  ``nav_msgs`` ...) come from :mod:`ros2_pyterfaces.core`;
* our own ``lca_msgs`` are parsed at import time from the ``.msg`` files of the ROS 2
  interface package ``msgs_schema/lca_msgs``;
* any other type can be registered from ``.msg`` text with :func:`register_msg`.

From the schema we derive the RIHS01 type hash (rosidl's algorithm, implemented by
:func:`ros2_pyterfaces.core.hash_rihs01`) and a Python Cyclone DDS type
(:class:`cyclonedds.idl.IdlStruct`, final extensibility, keyless) whose DDS type name
follows rmw_cyclonedds (``pkg::msg::dds_::Name_``).
"""

from __future__ import annotations

import os
import re
import sys
import sysconfig
from pathlib import Path
from typing import Any

from cyclonedds.idl import IdlStruct, make_idl_struct
from cyclonedds.idl import types as t
from ros2_pyterfaces import core as _core
from ros2_pyterfaces.core import Array, BoundedString, Sequence
from ros2_pyterfaces.core import all_msgs as _all_msgs

__all__ = [
    "TYPENAME_KEY",
    "msg_dir",
    "parse_msg",
    "register_msg",
    "get_schema",
    "get_type",
    "get_msg_text",
    "type_hash",
    "ros_type_name",
    "dds_type_name",
    "known_types",
    "msgdef",
]

TYPENAME_KEY = "__typename"

_PRIMITIVES = {
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32",
    "int64", "uint64", "float32", "float64", "string", "wstring",
}
# .msg aliases kept by rosidl for ROS 1 compatibility
_ALIASES = {"time": "builtin_interfaces/msg/Time", "duration": "builtin_interfaces/msg/Duration"}

_IDL_PRIMITIVES: dict[str, Any] = {
    "bool": bool,
    "byte": t.byte,
    "char": t.uint8,
    "int8": t.int8,
    "uint8": t.uint8,
    "int16": t.int16,
    "uint16": t.uint16,
    "int32": t.int32,
    "uint32": t.uint32,
    "int64": t.int64,
    "uint64": t.uint64,
    "float32": t.float32,
    "float64": t.float64,
    "string": str,
}

_SCHEMAS: dict[str, dict[str, Any]] = {}
_MSG_TEXT: dict[str, str] = {}
_TYPES: dict[str, type[IdlStruct]] = {}
_HASHES: dict[str, str] = {}


# --------------------------------------------------------------------------- names
def ros_type_name(name: str) -> str:
    """Normalise a ROS type name to ``pkg/msg/Name``.

    Accepts ``pkg/msg/Name``, ``pkg/Name`` and the DDS form ``pkg::msg::dds_::Name_``.
    """
    if "::" in name:
        parts = [p for p in name.split("::") if p and p != "dds_"]
        pkg, kind, base = parts[0], parts[1], parts[-1]
        return f"{pkg}/{kind}/{base.removesuffix('_')}"
    parts = name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    if len(parts) == 3:
        return name
    raise ValueError(f"not a ROS type name: {name!r}")


def dds_type_name(name: str) -> str:
    """``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_`` (rmw_cyclonedds convention)."""
    pkg, kind, base = ros_type_name(name).split("/")
    return f"{pkg}::{kind}::dds_::{base}_"


# --------------------------------------------------------------------------- .msg
def msg_dir() -> Path:
    """Directory holding the ``lca_msgs`` ``.msg`` files.

    Looked up, in order: ``$LCA_MSGS_DIR``; ``<repo root>/msgs_schema/lca_msgs/msg``
    (source tree, editable install); ``<prefix>/share/lca_msgs/msg`` (installed wheel,
    shipped as data files, the ament layout).
    """
    here = Path(__file__).resolve()
    candidates = []
    if os.environ.get("LCA_MSGS_DIR"):
        candidates.append(Path(os.environ["LCA_MSGS_DIR"]))
    candidates.append(here.parents[2] / "msgs_schema" / "lca_msgs" / "msg")
    for prefix in dict.fromkeys([sysconfig.get_path("data"), sys.prefix]):
        candidates.append(Path(prefix) / "share" / "lca_msgs" / "msg")
    for cand in candidates:
        if (cand / "Reference.msg").is_file():
            return cand
    raise FileNotFoundError(
        "lca_msgs .msg files not found; looked in: " + ", ".join(map(str, candidates))
    )


_FIELD_RE = re.compile(
    r"^(?P<type>[A-Za-z0-9_/]+)(?P<sbound><=\d+)?(?P<arr>\[(?P<abound><=)?(?P<n>\d*)\])?"
    r"\s+(?P<name>[A-Za-z][A-Za-z0-9_]*)(?P<rest>.*)$"
)


def _resolve_nested(type_token: str, package: str) -> dict[str, Any]:
    if type_token in _ALIASES:
        full = _ALIASES[type_token]
    elif "/" in type_token:
        full = ros_type_name(type_token)
    else:
        full = f"{package}/msg/{type_token}"
    return get_schema(full)


def parse_msg(text: str, typename: str) -> dict[str, Any]:
    """Parse ``.msg`` text into a core schema.

    Parameters
    ----------
    text : str
        Contents of a ``.msg`` file (comments, constants and default values allowed;
        constants and defaults are not part of the wire type and are ignored).
    typename : str
        Full name ``pkg/msg/Name`` of the type being defined.

    Returns
    -------
    dict
        Core schema (see :mod:`ros2_pyterfaces.core`). Nested types must already be
        known (common_interfaces, or registered earlier).
    """
    typename = ros_type_name(typename)
    package = typename.split("/")[0]
    schema: dict[str, Any] = {TYPENAME_KEY: typename}
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        m = _FIELD_RE.match(line)
        if m is None:
            raise ValueError(f"{typename}: cannot parse line {lineno}: {raw!r}")
        rest = m["rest"].strip()
        if rest.startswith("="):  # constant: not a field
            continue
        ttype = m["type"]
        if ttype in _PRIMITIVES:
            if ttype == "wstring":
                raise ValueError(f"{typename}: wstring is not supported (line {lineno})")
            entry: Any = BoundedString(int(m["sbound"][2:])) if m["sbound"] else ttype
        else:
            if m["sbound"]:
                raise ValueError(f"{typename}: bound on non-string type (line {lineno})")
            try:
                entry = _resolve_nested(ttype, package)
            except KeyError:
                raise ValueError(
                    f"{typename}: unknown field type {ttype!r} on line {lineno}: {raw!r}"
                ) from None
        if m["arr"]:
            if m["abound"]:
                entry = Sequence(entry, int(m["n"]))
            elif m["n"]:
                entry = Array(entry, int(m["n"]))
            else:
                entry = Sequence(entry)
        schema[m["name"]] = entry
    return schema


def register_msg(text: str, typename: str) -> type[IdlStruct]:
    """Register a message type from ``.msg`` text and return its Cyclone DDS type."""
    typename = ros_type_name(typename)
    schema = parse_msg(text, typename)
    _SCHEMAS[typename] = schema
    _MSG_TEXT[typename] = text
    _TYPES.pop(typename, None)
    _HASHES.pop(typename, None)
    return get_type(typename)


# --------------------------------------------------------------------------- lookup
_COMMON: dict[str, dict[str, Any]] = {
    obj[TYPENAME_KEY]: obj
    for obj in vars(_all_msgs).values()
    if isinstance(obj, dict) and isinstance(obj.get(TYPENAME_KEY), str)
}


def _common_interfaces_schema(typename: str) -> dict[str, Any] | None:
    return _COMMON.get(typename)


def get_schema(typename: str) -> dict[str, Any]:
    """Core schema of ``typename`` (``pkg/msg/Name``); KeyError if unknown."""
    typename = ros_type_name(typename)
    schema = _SCHEMAS.get(typename)
    if schema is None:
        schema = _common_interfaces_schema(typename)
        if schema is None:
            raise KeyError(f"unknown message type {typename!r}")
        _SCHEMAS[typename] = schema
    return schema


def known_types() -> list[str]:
    """Names of the types registered so far (lca_msgs and every type already used)."""
    return sorted(_SCHEMAS)


def get_msg_text(typename: str) -> str | None:
    """The ``.msg`` text a type was registered from (None for common_interfaces)."""
    return _MSG_TEXT.get(ros_type_name(typename))


def type_hash(msg_type: type | str) -> str:
    """RIHS01 type hash (``RIHS01_<64 hex>``) of a message type or type name."""
    name = msg_type if isinstance(msg_type, str) else msg_type.__ros_typename__
    name = ros_type_name(name)
    if name not in _HASHES:
        _HASHES[name] = _core.hash_rihs01(get_schema(name))
    return _HASHES[name]


def _idl_annotation(entry: Any) -> Any:
    if isinstance(entry, str):
        return _IDL_PRIMITIVES[entry]
    if isinstance(entry, BoundedString):
        return t.bounded_str[entry.max_length]
    if isinstance(entry, Array):
        return t.array[_idl_annotation(entry.subtype), entry.length]
    if isinstance(entry, Sequence):
        sub = _idl_annotation(entry.subtype)
        return t.sequence[sub, entry.max_length] if entry.max_length else t.sequence[sub]
    if isinstance(entry, dict):
        return get_type(entry[TYPENAME_KEY])
    raise TypeError(f"unsupported schema entry {entry!r}")


def get_type(typename: str) -> type[IdlStruct]:
    """Cyclone DDS type (an :class:`~cyclonedds.idl.IdlStruct` dataclass) of ``typename``.

    Fields get ROS default values (0, "", False, empty lists, zero-filled fixed arrays,
    default nested messages), so ``Reference()`` is a valid message. The class carries
    ``__ros_typename__`` (``pkg/msg/Name``). Empty ROS messages get rosidl's dummy
    member ``structure_needs_at_least_one_member`` (uint8).
    """
    typename = ros_type_name(typename)
    cls = _TYPES.get(typename)
    if cls is not None:
        return cls
    schema = get_schema(typename)
    fields = {k: _idl_annotation(v) for k, v in schema.items() if k != TYPENAME_KEY}
    if not fields:
        fields = {"structure_needs_at_least_one_member": t.uint8}
    cls = make_idl_struct(typename.split("/")[-1], dds_type_name(typename), fields,
                          dataclassify=False)
    _add_defaults(cls, schema)
    cls.__ros_typename__ = typename
    cls.__module__ = __name__
    _TYPES[typename] = cls
    return cls


def _default_factory(entry: Any):
    if isinstance(entry, str):
        return {"bool": lambda: False, "string": lambda: "",
                "float32": lambda: 0.0, "float64": lambda: 0.0}.get(entry, lambda: 0)
    if isinstance(entry, BoundedString):
        return lambda: ""
    if isinstance(entry, Array):
        sub = _default_factory(entry.subtype)
        return lambda: [sub() for _ in range(entry.length)]
    if isinstance(entry, Sequence):
        return list
    if isinstance(entry, dict):
        return get_type(entry[TYPENAME_KEY])
    raise TypeError(f"unsupported schema entry {entry!r}")


def _add_defaults(cls: type, schema: dict[str, Any]) -> None:
    import dataclasses

    for name, entry in schema.items():
        if name != TYPENAME_KEY:
            setattr(cls, name, dataclasses.field(default_factory=_default_factory(entry)))
    if len(schema) == 1:
        cls.structure_needs_at_least_one_member = 0
    dataclasses.dataclass(cls)


def _load_lca_msgs() -> None:
    folder = msg_dir()
    for path in sorted(folder.glob("*.msg")):
        register_msg(path.read_text(), f"lca_msgs/msg/{path.stem}")


# rmw_dds_common (Jazzy) is not in ros2_pyterfaces: its three .msg definitions.
RMW_DDS_COMMON_MSGS = {
    "rmw_dds_common/msg/Gid": "uint8[16] data\n",
    "rmw_dds_common/msg/NodeEntitiesInfo": (
        "string<=256 node_namespace\nstring<=256 node_name\n"
        "Gid[] reader_gid_seq\nGid[] writer_gid_seq\n"
    ),
    "rmw_dds_common/msg/ParticipantEntitiesInfo": "Gid gid\nNodeEntitiesInfo[] node_entities_info_seq\n",
}
for _name, _text in RMW_DDS_COMMON_MSGS.items():
    register_msg(_text, _name)
_load_lca_msgs()


# --------------------------------------------------------------------------- msgdef
def _entry_text(entry: Any) -> str:
    if isinstance(entry, str):
        return entry
    if isinstance(entry, BoundedString):
        return f"string<={entry.max_length}"
    if isinstance(entry, Array):
        return f"{_entry_text(entry.subtype)}[{entry.length}]"
    if isinstance(entry, Sequence):
        bound = f"<={entry.max_length}" if entry.max_length else ""
        return f"{_entry_text(entry.subtype)}[{bound}]"
    pkg, _, name = entry[TYPENAME_KEY].split("/")
    return f"{pkg}/{name}"


def _own_text(typename: str) -> str:
    text = _MSG_TEXT.get(typename)
    if text is not None:
        return text
    schema = get_schema(typename)
    return "".join(f"{_entry_text(v)} {k}\n" for k, v in schema.items() if k != TYPENAME_KEY)


def _dependencies(entry: Any, out: list[str], top: bool = True) -> None:
    if isinstance(entry, (Array, Sequence)):
        _dependencies(entry.subtype, out, top=False)
    elif isinstance(entry, dict):
        if not top and entry[TYPENAME_KEY] not in out:
            out.append(entry[TYPENAME_KEY])
        for key, sub in entry.items():
            if key != TYPENAME_KEY:
                _dependencies(sub, out, top=False)


def msgdef(typename: str) -> str:
    """rosbag2 ``ros2msg`` message definition: the type's ``.msg`` text followed by
    every nested type (``====...`` + ``MSG: pkg/Name`` blocks)."""
    typename = ros_type_name(typename)
    deps: list[str] = []
    _dependencies(get_schema(typename), deps)
    parts = [_own_text(typename).rstrip("\n") + "\n"]
    for dep in deps:
        pkg, _, name = dep.split("/")
        parts.append("=" * 80 + f"\nMSG: {pkg}/{name}\n" + _own_text(dep).rstrip("\n") + "\n")
    return "".join(parts)
