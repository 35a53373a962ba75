"""Hosts on one Linux machine: network namespaces joined by a veth pair (two) or a bridge (many).

:func:`two_hosts` creates namespaces ``A`` and ``B`` (unique names), moves one end of a new veth
pair into each, gives them the two usable addresses of a private ``/30`` that no interface of the
calling namespace has, brings up ``lo`` and the veth in both, and removes everything on exit, also
when the body raised. Deleting a namespace deletes its veth end, and the pair with it; processes
started in a namespace are stopped first (SIGTERM, then SIGKILL of their process group).
:func:`switched_hosts` does the same for ``n`` hosts on one private subnet (a ``/28``): each host's
veth pair has its other end on a bridge in a namespace of its own (the switch), so no interface
is added to the calling namespace.

:meth:`TwoHosts.loss` drops a fraction of the UDP packets that enter one namespace through its
veth, at random, with one nftables rule (``numgen random mod 100 < P drop``) in a table of that
namespace; its counter says how many were dropped. Needs root, iproute2 (``ip netns``) and ``nft``;
:func:`missing` names what is absent. Only the standard library is used here.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import select
import shutil
import signal
import subprocess
import time
import uuid
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

__all__ = ["NetnsError", "Host", "LinkCounters", "TwoHosts", "SwitchedHosts", "missing", "machine_networks",
           "free_subnet", "two_hosts", "switched_hosts", "wait_listening"]

#: where :func:`free_subnet` looks for a /30 (private, RFC 1918)
DEFAULT_POOL = "10.251.0.0/16"
LOSS_TABLE = "lca_loss"


class NetnsError(RuntimeError):
    """An ``ip``/``nft`` command failed; the message holds the command and its stderr."""


def _cmd(argv: Sequence[str], input_text: str | None = None) -> str:
    """Run ``argv``; its stdout, or NetnsError naming the command and its stderr."""
    proc = subprocess.run(list(argv), input=input_text, capture_output=True, text=True, timeout=30)
    if proc.returncode != 0:
        raise NetnsError(f"{' '.join(argv)}: {proc.stderr.strip() or f'exit {proc.returncode}'}")
    return proc.stdout


def missing() -> str | None:
    """Why :func:`two_hosts` cannot run here (not root, no ``ip`` or ``nft``, namespaces refused),
    or None when it can."""
    if os.geteuid() != 0:
        return "network namespaces need root"
    for tool, package in (("ip", "iproute2"), ("nft", "nftables")):
        if shutil.which(tool) is None:
            return f"{tool} is not installed (Debian package {package}; .ci/run installs it)"
    probe = f"lca-probe-{uuid.uuid4().hex[:8]}"
    try:
        _cmd(["ip", "netns", "add", probe])
    except (NetnsError, OSError) as e:
        return f"cannot create a network namespace: {e}"
    try:
        _cmd(["ip", "netns", "exec", probe, "nft", "list", "tables"])
    except (NetnsError, OSError) as e:
        return f"nftables does not work in a network namespace: {e}"
    finally:
        subprocess.run(["ip", "netns", "delete", probe], capture_output=True)
    return None


def machine_networks() -> list[ipaddress.IPv4Network]:
    """The IPv4 networks of every address on this namespace's interfaces (``ip -4 addr``)."""
    data = json.loads(_cmd(["ip", "-j", "-4", "addr", "show"]) or "[]")
    return [ipaddress.ip_interface(f"{a['local']}/{a['prefixlen']}").network
            for link in data for a in link.get("addr_info", []) if a.get("family") == "inet"]


def free_subnet(pool: str = DEFAULT_POOL, taken: Sequence[ipaddress.IPv4Network] | None = None,
                start: int | None = None, prefix: int = 30) -> ipaddress.IPv4Network:
    """A ``/prefix`` (default ``/30``) of ``pool`` that overlaps none of ``taken`` (default:
    :func:`machine_networks`), searched from the ``start``-th one (default: one derived from the
    pid, so that concurrent sessions tend to pick different ones). NetnsError when every one overlaps."""
    taken = machine_networks() if taken is None else list(taken)
    subnets = list(ipaddress.ip_network(pool).subnets(new_prefix=prefix))
    first = (os.getpid() if start is None else start) % len(subnets)
    for k in range(len(subnets)):
        net = subnets[(first + k) % len(subnets)]
        if not any(net.overlaps(t) for t in taken):
            return net
    raise NetnsError(f"every /{prefix} of {pool} overlaps an address of this machine")


@dataclass(frozen=True)
class LinkCounters:
    """Packet and byte counters of one interface (``ip -s link``), as seen from its namespace."""

    rx_packets: int
    tx_packets: int
    rx_bytes: int
    tx_bytes: int

    def __sub__(self, other: "LinkCounters") -> "LinkCounters":
        return LinkCounters(self.rx_packets - other.rx_packets, self.tx_packets - other.tx_packets,
                            self.rx_bytes - other.rx_bytes, self.tx_bytes - other.tx_bytes)


@dataclass
class Host:
    """One namespace: its name, its veth end and that end's address (the other host's peer address)."""

    netns: str
    iface: str
    address: str
    procs: list[subprocess.Popen] = field(default_factory=list)

    def argv(self, argv: Sequence[str]) -> list[str]:
        """``argv`` run inside this namespace (``ip netns exec``, which execs it: same pid)."""
        return ["ip", "netns", "exec", self.netns, *argv]

    def run(self, argv: Sequence[str], input_text: str | None = None) -> str:
        """Run ``argv`` in this namespace to completion; its stdout (NetnsError on failure)."""
        return _cmd(self.argv(argv), input_text)

    def popen(self, argv: Sequence[str], env: Mapping[str, str] | None = None, **kwargs) -> subprocess.Popen:
        """Start ``argv`` in this namespace in a new process group; stopped when the hosts are removed."""
        proc = subprocess.Popen(self.argv(argv), env=None if env is None else dict(env),
                                start_new_session=True, **kwargs)
        self.procs.append(proc)
        return proc

    def counters(self) -> LinkCounters:
        """The veth end's counters now."""
        link = json.loads(self.run(["ip", "-j", "-s", "link", "show", "dev", self.iface]))[0]
        s = link["stats64"]
        return LinkCounters(s["rx"]["packets"], s["tx"]["packets"], s["rx"]["bytes"], s["tx"]["bytes"])

    @contextlib.contextmanager
    def capture(self, path: str | os.PathLike, bpf: str = "udp") -> Iterator[str]:
        """tcpdump of this host's veth into the pcap file ``path`` while the body runs (needs tcpdump)."""
        proc = subprocess.Popen(self.argv(["tcpdump", "-i", self.iface, "-nn", "-U", "-w", str(path), bpf]),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, bufsize=0, start_new_session=True)
        try:
            if not wait_listening(proc):
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
                raise NetnsError(f"tcpdump on {self.iface} did not start: "
                                 f"{proc.stderr.read().decode(errors='replace').strip()}")
            yield str(path)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
            proc.stderr.close()

    def stop_processes(self, grace: float = 5.0) -> None:
        """SIGTERM every process group started here, SIGKILL what is left after ``grace`` s; reap them."""
        for proc in self.procs:
            _signal_group(proc, signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                pass
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
        self.procs.clear()


def wait_listening(proc: subprocess.Popen, timeout: float = 10.0) -> bool:
    """True once tcpdump says on stderr that it is listening; False if it exits or ``timeout`` passes.
    ``proc`` started with ``stderr=PIPE, bufsize=0``: an unbuffered pipe's readline() reads no further
    than its line, so select() sees a second line written with the first (a buffered one kept it)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if select.select([proc.stderr], [], [], 0.1)[0]:
            line = proc.stderr.readline()
            if b"listening" in line:
                return True
            if not line:
                return False
    return False


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


@dataclass
class TwoHosts:
    """Namespaces ``a`` and ``b`` joined by a veth pair on ``subnet`` (see :func:`two_hosts`)."""

    a: Host
    b: Host
    subnet: ipaddress.IPv4Network

    def host(self, name: str) -> Host:
        """``"a"`` or ``"b"``."""
        if name not in ("a", "b"):
            raise ValueError(f"host must be 'a' or 'b', got {name!r}")
        return self.a if name == "a" else self.b

    def peer(self, host: Host) -> Host:
        """The other host."""
        return self.b if host is self.a else self.a

    def peers(self, host: Host) -> list[str]:
        """The addresses ``host`` names as its static peers: the other host's."""
        return [self.peer(host).address]

    def set_loss(self, percent: int, into: str = "b") -> None:
        """Drop ``percent`` % of the UDP packets entering host ``into`` through its veth, at random
        (replaces an earlier rule there); 0 removes the rule."""
        if not (isinstance(percent, int) and 0 <= percent <= 100):
            raise ValueError(f"loss must be an integer percentage in 0..100, got {percent!r}")
        host = self.host(into)
        self.clear_loss(into)
        if percent == 0:
            return
        host.run(["nft", "-f", "-"], input_text=(
            f"table inet {LOSS_TABLE} {{\n"
            f"  chain input {{\n"
            f"    type filter hook input priority 0; policy accept;\n"
            f"    iifname \"{host.iface}\" meta l4proto udp numgen random mod 100 < {percent} counter drop\n"
            f"  }}\n"
            f"}}\n"))

    def clear_loss(self, into: str = "b") -> None:
        """Remove the loss rule of host ``into`` (nothing when there is none)."""
        host = self.host(into)
        if LOSS_TABLE in host.run(["nft", "list", "tables"]):
            host.run(["nft", "delete", "table", "inet", LOSS_TABLE])

    def dropped(self, into: str = "b") -> int:
        """Packets the loss rule of host ``into`` has dropped so far (0 without a rule)."""
        host = self.host(into)
        if LOSS_TABLE not in host.run(["nft", "list", "tables"]):
            return 0
        rules = json.loads(host.run(["nft", "-j", "list", "table", "inet", LOSS_TABLE]))["nftables"]
        return sum(e["counter"]["packets"] for r in rules if "rule" in r
                   for e in r["rule"]["expr"] if "counter" in e)

    @contextlib.contextmanager
    def loss(self, percent: int, into: str = "b") -> Iterator["TwoHosts"]:
        """:meth:`set_loss` for the body of a ``with``; the rule is removed afterwards."""
        self.set_loss(percent, into)
        try:
            yield self
        finally:
            self.clear_loss(into)


def _own_subnet(subnet, prefix: int, who: str) -> ipaddress.IPv4Network:
    """``subnet`` (None: :func:`free_subnet` of that size) checked: an IPv4 /``prefix`` that overlaps
    no address of this machine (ValueError / NetnsError naming ``who`` and what is wrong)."""
    net = free_subnet(prefix=prefix) if subnet is None else ipaddress.ip_network(subnet)
    if net.prefixlen != prefix or net.version != 4:
        raise ValueError(f"{who} needs an IPv4 /{prefix}, got {net}")
    clash = [t for t in machine_networks() if net.overlaps(t)]
    if clash:
        raise NetnsError(f"{net} overlaps this machine's {clash[0]}")
    return net


@contextlib.contextmanager
def two_hosts(subnet: str | ipaddress.IPv4Network | None = None, prefix: str = "lca") -> Iterator[TwoHosts]:
    """Create two namespaces joined by a veth pair (see the module docstring) and yield them.

    ``subnet``: a /30 of the caller's choice (default: :func:`free_subnet`); refused when it overlaps
    an address of this machine. Everything created is removed on exit, whatever happened.
    """
    net = _own_subnet(subnet, 30, "two_hosts")
    tag = uuid.uuid4().hex[:6]
    addr_a, addr_b = (str(h) for h in net.hosts())
    a = Host(f"{prefix}-{tag}-a", f"v{tag}a", addr_a)  # interface names: at most 15 characters
    b = Host(f"{prefix}-{tag}-b", f"v{tag}b", addr_b)
    created: list[str] = []
    try:
        for h in (a, b):
            _cmd(["ip", "netns", "add", h.netns])
            created.append(h.netns)
        _cmd(["ip", "link", "add", a.iface, "netns", a.netns, "type", "veth", "peer", "name", b.iface,
              "netns", b.netns])
        for h in (a, b):
            h.run(["ip", "link", "set", "lo", "up"])
            h.run(["ip", "addr", "add", f"{h.address}/{net.prefixlen}", "dev", h.iface])
            h.run(["ip", "link", "set", h.iface, "up"])
        yield TwoHosts(a, b, net)
    finally:
        for h in (a, b):
            h.stop_processes()
        for name in created:
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)


@dataclass
class SwitchedHosts:
    """``hosts`` on one bridge (the namespace ``switch``) on ``subnet`` (see :func:`switched_hosts`)."""

    hosts: list[Host]
    switch: str
    subnet: ipaddress.IPv4Network

    def peers(self, host: Host) -> list[str]:
        """The addresses ``host`` names as its static peers: every other host's."""
        return [h.address for h in self.hosts if h is not host]


@contextlib.contextmanager
def switched_hosts(n: int, subnet: str | ipaddress.IPv4Network | None = None,
                   prefix: str = "lca") -> Iterator[SwitchedHosts]:
    """``n`` namespaces (2..14) on one bridge: host ``k`` has the ``k+1``-th address of ``subnet`` (a
    /28 of the caller's choice, default :func:`free_subnet`), its veth's other end on the bridge of
    a switch namespace. Everything is removed on exit, whatever happened (processes first)."""
    if not 2 <= int(n) <= 14:
        raise ValueError(f"switched_hosts takes 2..14 hosts (a /28), got {n!r}")
    net = _own_subnet(subnet, 28, "switched_hosts")
    tag = uuid.uuid4().hex[:6]
    addresses = [str(a) for a in net.hosts()]
    switch = f"{prefix}-{tag}-sw"
    hosts = [Host(f"{prefix}-{tag}-{k}", f"v{tag}h{k}", addresses[k]) for k in range(int(n))]
    created: list[str] = []
    try:
        _cmd(["ip", "netns", "add", switch])
        created.append(switch)
        _cmd(["ip", "netns", "exec", switch, "ip", "link", "add", "br0", "type", "bridge"])
        _cmd(["ip", "netns", "exec", switch, "ip", "link", "set", "br0", "up"])
        for k, h in enumerate(hosts):
            _cmd(["ip", "netns", "add", h.netns])
            created.append(h.netns)
            port = f"v{tag}s{k}"
            _cmd(["ip", "link", "add", h.iface, "netns", h.netns, "type", "veth", "peer", "name", port,
                  "netns", switch])
            _cmd(["ip", "netns", "exec", switch, "ip", "link", "set", port, "master", "br0"])
            _cmd(["ip", "netns", "exec", switch, "ip", "link", "set", port, "up"])
            h.run(["ip", "link", "set", "lo", "up"])
            h.run(["ip", "addr", "add", f"{h.address}/{net.prefixlen}", "dev", h.iface])
            h.run(["ip", "link", "set", h.iface, "up"])
        yield SwitchedHosts(hosts, switch, net)
    finally:
        for h in hosts:
            h.stop_processes()
        for name in reversed(created):
            subprocess.run(["ip", "netns", "delete", name], capture_output=True)
