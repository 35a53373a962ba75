"""lca_ros.faults.netns on its own (no DDS): the /30 choice, the link, the loss rule, the cleanup."""

from __future__ import annotations

import ipaddress
import subprocess
import sys
import time

import pytest

from lca_ros.faults import netns

pytestmark = pytest.mark.timeout(120)

SINK = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
s.bind(("0.0.0.0", 9999))
print("bound", flush=True)
s.settimeout(1.5)
n = 0
try:
    while True:
        s.recv(64)
        n += 1
except socket.timeout:
    print(n)
"""
SEND = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for i in range(int(sys.argv[2])):
    s.sendto(b"x", (sys.argv[1], 9999))
    if i % 50 == 49:
        time.sleep(0.002)
"""


def _udp(hosts, count: int) -> int:
    """Send ``count`` datagrams from host A to host B; how many B's socket received."""
    sink = hosts.b.popen([sys.executable, "-c", SINK], stdout=subprocess.PIPE, text=True)
    assert sink.stdout.readline().strip() == "bound"
    hosts.a.run([sys.executable, "-c", SEND, hosts.b.address, str(count)])
    out, _ = sink.communicate(timeout=30)
    return int(out.strip())


def _namespaces() -> str:
    return subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout


def test_free_subnet_avoids_the_taken_networks():
    taken = [ipaddress.ip_network("10.251.0.0/25"), ipaddress.ip_network("10.251.0.128/26")]
    net = netns.free_subnet("10.251.0.0/24", taken=taken, start=0)
    assert net == ipaddress.ip_network("10.251.0.192/30")
    with pytest.raises(netns.NetnsError, match="every /30"):
        netns.free_subnet("10.251.0.0/25", taken=taken, start=3)


def test_free_subnet_by_default_misses_this_machines_addresses():
    net = netns.free_subnet()
    assert net.prefixlen == 30 and net.is_private
    assert not any(net.overlaps(t) for t in netns.machine_networks())


def test_two_hosts_refuses_a_subnet_of_this_machine(needs_netns):
    mine = netns.machine_networks()[0]  # loopback's 127.0.0.0/8 at least
    clash = next(mine.subnets(new_prefix=30))
    with pytest.raises(netns.NetnsError, match="overlaps"):
        with netns.two_hosts(clash):
            pass
    with pytest.raises(ValueError, match="/30"):
        with netns.two_hosts("10.251.0.0/29"):
            pass


def test_the_link_carries_udp_and_counts_it(needs_netns):
    with netns.two_hosts() as hosts:
        before = hosts.b.counters()
        assert _udp(hosts, 200) == 200
        crossed = hosts.b.counters() - before
        assert crossed.rx_packets >= 200 and crossed.rx_bytes >= 200 * 29  # IPv4 + UDP + 1 byte each
        assert hosts.a.address in hosts.a.run(["ip", "-4", "addr", "show", "dev", hosts.a.iface])


def test_loss_drops_about_that_fraction_of_udp_into_one_host(needs_netns):
    with netns.two_hosts() as hosts:
        sent = 2000
        with hosts.loss(30):
            received = _udp(hosts, sent)
            dropped = hosts.dropped("b")
        assert dropped == sent - received  # every missing datagram is the rule's
        assert 0.24 < dropped / sent < 0.36, (dropped, sent)  # binomial: sd 1 %
        assert hosts.dropped("b") == 0  # the rule is gone
        assert _udp(hosts, 300) == 300


def test_loss_refuses_a_bad_percentage(needs_netns):
    with netns.two_hosts() as hosts:
        for bad in (-1, 101, 2.5, "10"):
            with pytest.raises(ValueError, match="integer percentage"):
                hosts.set_loss(bad)
        with pytest.raises(ValueError, match="'a' or 'b'"):
            hosts.set_loss(10, into="c")


def test_everything_is_removed_even_when_the_body_fails(needs_netns):
    with pytest.raises(RuntimeError, match="boom"):
        with netns.two_hosts() as hosts:
            names = (hosts.a.netns, hosts.b.netns)
            sleeper = hosts.b.popen(["sleep", "600"])
            assert all(n in _namespaces() for n in names)
            raise RuntimeError("boom")
    assert sleeper.poll() is not None
    assert not any(n in _namespaces() for n in names)
    time.sleep(0.1)
    assert hosts.a.iface not in subprocess.run(["ip", "link"], capture_output=True, text=True).stdout


def test_switched_hosts_reach_each_other_through_the_bridge_and_leave_nothing(needs_netns):
    """Four hosts on one bridge: UDP from the first to the last arrives; each host's static peers
    are the other three; the namespaces (switch included) are gone afterwards, also after a failure."""
    with pytest.raises(RuntimeError, match="body failed"), netns.switched_hosts(4) as sw:
        names = [h.netns for h in sw.hosts] + [sw.switch]
        assert sw.subnet.prefixlen == 28 and len({h.address for h in sw.hosts}) == 4
        assert sw.peers(sw.hosts[1]) == [sw.hosts[k].address for k in (0, 2, 3)]
        first, last = sw.hosts[0], sw.hosts[-1]
        sink = last.popen([sys.executable, "-c", SINK], stdout=subprocess.PIPE, text=True)
        assert sink.stdout.readline().strip() == "bound"
        first.run([sys.executable, "-c", SEND, last.address, "100"])
        out, _ = sink.communicate(timeout=30)
        assert int(out.strip()) == 100
        raise RuntimeError("body failed")
    left = _namespaces()
    assert not [n for n in names if n in left]
    with pytest.raises(ValueError, match="2..14"):
        with netns.switched_hosts(15):
            pass
