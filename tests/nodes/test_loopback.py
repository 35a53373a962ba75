"""Loopback by default, shown: while a launch (and a CLI tool) runs, a capture on every non-loopback
interface of this machine finds no DDS (RTPS) packet. Needs root and tcpdump (`.ci/run` installs it)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def _interfaces() -> list[str]:
    """The non-loopback interfaces that are up (a capture on a down one fails)."""
    def up(p: Path) -> bool:
        return (p / "operstate").read_text().strip() != "down"

    return sorted(p.name for p in Path("/sys/class/net").iterdir() if p.name != "lo" and up(p))


@pytest.mark.skipif(shutil.which("tcpdump") is None, reason="tcpdump is not installed (.ci/run installs it)")
@pytest.mark.skipif(os.geteuid() != 0, reason="capturing needs root")
def test_no_dds_packet_leaves_loopback(tmp_path, run_cli):
    from lca_ros.api.launcher import launch

    ifaces = _interfaces()
    if not ifaces:
        pytest.skip("this machine has no non-loopback interface")
    caps = {}
    for iface in ifaces:
        pcap = tmp_path / f"{iface}.pcap"
        caps[iface] = (pcap, subprocess.Popen(["tcpdump", "-i", iface, "-nn", "-U", "-w", str(pcap), "udp"],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
    try:
        time.sleep(1.0)  # tcpdump is listening
        for iface, (_, proc) in caps.items():
            assert proc.poll() is None, f"tcpdump on {iface} failed: {proc.stderr.read().decode()[-300:]}"
        out = launch("unicycle", verbose=False, log_dir=tmp_path / "logs")
        assert out["converged"]
        assert run_cli("node", "list", "--wait", "1").returncode == 0
        time.sleep(0.5)
    finally:
        for _, proc in caps.values():
            proc.send_signal(signal.SIGINT)
        for _, proc in caps.values():
            proc.wait(timeout=10)
            proc.stderr.close()
    for iface, (pcap, _) in caps.items():
        data = pcap.read_bytes()
        assert data[:4] in (b"\xd4\xc3\xb2\xa1", b"\xa1\xb2\xc3\xd4"), f"no capture file from {iface}"
        assert b"RTPS" not in data, f"a DDS packet went out on {iface}"
