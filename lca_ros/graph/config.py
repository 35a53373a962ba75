"""Cyclone DDS participant configuration, built in-process from ROS 2 environment variables.

By default every participant is confined to loopback, as rmw_cyclonedds does for
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: interface ``lo`` pinned, no multicast,
participant index ``auto`` (max 32) and unicast discovery of ``localhost`` only.

The configuration only widens when the user explicitly asks for it:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``: no interface pin, multicast as Cyclone
  (and Jazzy) do by default, static peers added;
* ``ROS_STATIC_PEERS="host1;host2"`` (with any other range): no interface pin, still no
  multicast, peers = localhost + the static peers.

Any other value (unset, ``LOCALHOST``, ``OFF``, ``SYSTEM_DEFAULT``) stays on loopback.
The domain id is ``ROS_DOMAIN_ID`` (default 0).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from xml.sax.saxutils import quoteattr

__all__ = ["domain_id", "discovery_range", "static_peers", "participant_config_xml"]


def domain_id(env: Mapping[str, str] | None = None) -> int:
    """DDS domain id from ``ROS_DOMAIN_ID`` (default 0); ValueError if out of 0..232."""
    env = os.environ if env is None else env
    raw = env.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {raw!r}") from None
    if not 0 <= value <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {value}")
    return value


def discovery_range(env: Mapping[str, str] | None = None) -> str:
    """``"SUBNET"`` only when explicitly requested, else ``"LOCALHOST"``."""
    env = os.environ if env is None else env
    value = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    return "SUBNET" if value == "SUBNET" else "LOCALHOST"


def static_peers(env: Mapping[str, str] | None = None) -> list[str]:
    """Hosts listed in ``ROS_STATIC_PEERS`` (separated by ``;``)."""
    env = os.environ if env is None else env
    return [p.strip() for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip()]


def participant_config_xml(env: Mapping[str, str] | None = None) -> str:
    """Cyclone DDS XML configuration for a participant, following the rules above.

    Parameters
    ----------
    env : Mapping, optional
        Environment to read (default ``os.environ``).

    Returns
    -------
    str
        A ``<CycloneDDS>`` document with a single ``<Domain id="...">``.
    """
    dom = domain_id(env)
    rng = discovery_range(env)
    peers = static_peers(env)
    general: list[str] = []
    if rng == "LOCALHOST" and not peers:
        general.append('<Interfaces><NetworkInterface name="lo"/></Interfaces>')
        general.append("<AllowMulticast>false</AllowMulticast>")
        peer_list = ["localhost"]
    elif rng == "LOCALHOST":
        general.append("<AllowMulticast>false</AllowMulticast>")
        peer_list = ["localhost", *peers]
    else:  # SUBNET: Cyclone defaults (multicast discovery), plus static peers
        peer_list = list(peers)
    discovery = ["<ParticipantIndex>auto</ParticipantIndex>",
                 "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"]
    if peer_list:
        discovery.append(
            "<Peers>" + "".join(f"<Peer address={quoteattr(p)}/>" for p in peer_list) + "</Peers>"
        )
    return (
        '<CycloneDDS xmlns="https://cdds.io/config">'
        f'<Domain id="{dom}">'
        f"<General>{''.join(general)}</General>"
        f"<Discovery>{''.join(discovery)}</Discovery>"
        "</Domain></CycloneDDS>"
    )
