"""Message authentication on the graph's internal topics: an HMAC-SHA256 tag under a per-launch key.

A signed message carries its tag in a string field it already has (no message field of its own):
``header.frame_id`` of the stamped ``lca_msgs`` messages (``"map#hmac-sha256:<64 hex digits>"``),
``data`` of a ``std_msgs/String`` (the plant summary: its JSON, then the same suffix). The tag is

    HMAC-SHA256(key, topic's full name, NUL, type name, then every field in order, carrier bare)

each field as its bytes (:func:`_feed`), so a sample moved to another topic (an
iteration's Reference as a solution) does not verify. (Not over ``serialize_message``: its CDR
padding bytes are not zeroed, and the same message serializes differently from call to call.)
A reader strips a valid tag (its callback sees the bare ``"map"``) and refuses a sample without
one or with a wrong one. Replays of the graph's own samples are the protocol's to refuse
(duplicate and stale solve ids and iterations, :mod:`lca_ros.nodes.solver`).

The key: 32 random bytes, written as 64 hex digits to a file of mode 0600 (:func:`write_key`),
which the launcher names to the nodes it starts in ``LCA_ROS_KEY_FILE``; it never travels over
ROS. A node without a key signs and checks nothing (and says so once, :mod:`.node`).
"""

from __future__ import annotations

import array
import hashlib
import hmac
import os
import secrets
import stat
import struct
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

__all__ = ["KEY_ENV", "KEY_BYTES", "TAG_SEP", "Authenticator", "SignedPublisher", "key_from_env", "new_key",
           "read_key", "write_key"]

KEY_ENV = "LCA_ROS_KEY_FILE"
KEY_BYTES = 32
TAG_SEP = "#hmac-sha256:"
_TAG_HEX = 2 * hashlib.sha256().digest_size


def new_key() -> bytes:
    """A fresh random key (:data:`KEY_BYTES` bytes)."""
    return secrets.token_bytes(KEY_BYTES)


def write_key(path: str | os.PathLike, key: bytes) -> Path:
    """Write ``key`` as hex to a new file ``path`` of mode 0600 (FileExistsError if it exists)."""
    path = Path(path)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(key.hex() + "\n")
    return path


def read_key(path: str | os.PathLike) -> bytes:
    """The key in file ``path``; ValueError (one line) if it cannot be read, is readable by others
    than its owner, or does not hold :data:`KEY_BYTES` bytes as hex."""
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_text().strip()
    except OSError as e:
        raise ValueError(f"{KEY_ENV}={path}: cannot read the key ({e.strerror or e})") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"{KEY_ENV}={path}: the key file is open to others (mode {stat.S_IMODE(mode):o}); "
                         "chmod 600 it")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise ValueError(f"{KEY_ENV}={path}: expected {2 * KEY_BYTES} hex digits (a key of {KEY_BYTES} bytes)")
    return key


def key_from_env(env: Mapping[str, str] | None = None) -> bytes | None:
    """The key of the file ``LCA_ROS_KEY_FILE`` names (None where it is unset or empty); ValueError
    as :func:`read_key`."""
    path = (os.environ if env is None else env).get(KEY_ENV, "").strip()
    return read_key(path) if path else None


def _split(text: str) -> tuple[str, str | None]:
    """``(the text without its tag, the tag)``; the tag is None where the text ends in none."""
    bare, sep, tag = text.rpartition(TAG_SEP)
    if sep and len(tag) == _TAG_HEX and all(c in "0123456789abcdef" for c in tag):
        return bare, tag
    return text, None


_FIELDS: dict[type, tuple[str, ...]] = {}


def _fields(cls) -> tuple[str, ...]:
    """The attributes holding a generated message class's fields, in the .msg order (cached)."""
    if cls not in _FIELDS:
        _FIELDS[cls] = tuple(f"_{name}" for name in cls.get_fields_and_field_types())
    return _FIELDS[cls]


def _feed(mac, msg) -> None:
    """Feed message ``msg`` to ``mac`` as bytes, unambiguously: each nested message and each
    numeric sequence (its byte count, then its buffer) in field order, then the ``repr`` of the
    list of its other fields (numbers, strings, lists: ``repr`` round-trips each exactly)."""
    rest = []
    for name in _fields(type(msg)):
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            _feed(mac, value)
        elif isinstance(value, (array.array, bytes, bytearray)) or hasattr(value, "tobytes"):
            view = memoryview(value)
            mac.update(struct.pack("<Q", view.nbytes))
            mac.update(view)
        elif isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            rest.append(len(value))
            for item in value:
                _feed(mac, item)
        else:
            rest.append(value)
    mac.update(repr(rest).encode())


def _holder(msg) -> tuple[Any, str]:
    """The object and the name of the string field that carries ``msg``'s tag."""
    return (msg.header, "frame_id") if hasattr(msg, "header") else (msg, "data")


class Authenticator:
    """Signs and checks messages under one key (see the module docstring)."""

    def __init__(self, key: bytes) -> None:
        if len(key) != KEY_BYTES:
            raise ValueError(f"a message key has {KEY_BYTES} bytes, got {len(key)}")
        self._key = bytes(key)

    def _tag(self, msg, topic: str) -> str:
        mac = hmac.new(self._key, topic.encode() + b"\0", hashlib.sha256)
        mac.update(f"{type(msg).__module__}.{type(msg).__name__}".encode() + b"\0")
        _feed(mac, msg)
        return mac.hexdigest()

    def tag(self, msg, scope: str) -> str:
        """The tag of ``msg`` as it is (every field, none stripped) under ``scope`` (e.g. an
        action's name): for a message that carries its tag in a field of its own (a Solve result's
        ``signature``, empty while it is computed)."""
        return self._tag(msg, scope)

    def sign(self, msg, topic: str):
        """Put the tag of ``msg`` on ``topic`` (a full name) into its carrier field (a tag already
        there is replaced); returns ``msg``."""
        holder, field = _holder(msg)
        bare = _split(getattr(holder, field))[0]
        setattr(holder, field, bare)
        setattr(holder, field, bare + TAG_SEP + self._tag(msg, topic))
        return msg

    def check(self, msg, topic: str) -> str | None:
        """Why ``msg`` received on ``topic`` is not authentic (None: it is; its tag is then stripped)."""
        holder, field = _holder(msg)
        text = getattr(holder, field)
        bare, tag = _split(text)
        if tag is None:
            return "not authenticated (no tag: not from this graph)"
        setattr(holder, field, bare)
        if not hmac.compare_digest(tag, self._tag(msg, topic)):
            setattr(holder, field, text)
            return "not authenticated (a wrong tag: not from this graph, or altered)"
        return None

    def checked(self, callback: Callable[[Any], None], topic: str,
                refused: Callable[[Any, str], None]) -> Callable[[Any], None]:
        """``callback`` for the authentic samples of ``topic``; ``refused(msg, reason)`` for the others."""

        def on_message(msg) -> None:
            why = self.check(msg, topic)
            if why is None:
                callback(msg)
            else:
                refused(msg, why)

        return on_message


class SignedPublisher:
    """An rclpy publisher whose ``publish(msg)`` signs ``msg`` first; everything else is the publisher's."""

    def __init__(self, publisher, auth: Authenticator) -> None:
        self._pub, self._auth = publisher, auth

    def publish(self, msg) -> None:
        self._pub.publish(self._auth.sign(msg, self._pub.topic_name))

    def __getattr__(self, name: str):
        return getattr(self._pub, name)
