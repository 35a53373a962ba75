"""Loopback by default, shown: while a launch (and a CLI tool) runs, a capture on every non-loopback
interface of this machine finds no DDS (RTPS) packet, and nodes run with the project's Fast DDS
profile (captures: root and tcpdump, which `.ci/run` installs); Fast DDS's own log lines go to stderr."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from lca_ros.faults.netns import wait_listening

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
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, bufsize=0))
    try:
        for iface, (_, proc) in caps.items():  # each listening before the graph starts (not a fixed sleep)
            assert wait_listening(proc), f"tcpdump on {iface} failed: {proc.stderr.read().decode()[-300:]}"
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


# ---- the project's Fast DDS profile is in effect ---------------------------------------------------
def _pcap_packets(path: Path):
    """The frames of a pcap file (either byte order)."""
    import struct

    data = path.read_bytes()
    e = "<" if data[:4] == b"\xd4\xc3\xb2\xa1" else ">"
    off = 24
    while off + 16 <= len(data):
        incl = struct.unpack(e + "I", data[off + 8:off + 12])[0]
        yield data[off + 16:off + 16 + incl]
        off += 16 + incl


def spdp_lease_durations(frames) -> list[float]:
    """The lease duration (s) in every SPDP announcement (RTPS DATA from the writer 0x000100c2) of
    ``frames``: PID_PARTICIPANT_LEASE_DURATION (0x0002) of its parameter list (RTPS 2.3, 9.4.5.3 and
    9.6.2.2)."""
    import struct

    out = []
    for frame in frames:
        i = frame.find(b"RTPS")
        j = i + 20  # past the RTPS header
        while 0 <= i and j + 4 <= len(frame):
            sid, flags = frame[j], frame[j + 1]
            e = "<" if flags & 1 else ">"
            length = struct.unpack(e + "H", frame[j + 2:j + 4])[0]
            if sid == 0x15 and frame[j + 12:j + 16] == b"\x00\x01\x00\xc2":  # DATA of the SPDP writer
                try:
                    out += _lease(frame[j + 4:j + 4 + length], flags, e)
                except (IndexError, struct.error):
                    pass  # a frame cut short by the capture
            if length == 0:
                break
            j += 4 + length
    return out


def _lease(body: bytes, flags: int, e: str) -> list[float]:
    import struct

    k = 4 + struct.unpack(e + "H", body[2:4])[0]  # octetsToInlineQos: past the ids and the SN
    if flags & 0x02:  # inline QoS: skip its parameter list
        while struct.unpack(e + "H", body[k:k + 2])[0] != 1:
            k += 4 + struct.unpack(e + "H", body[k + 2:k + 4])[0]
        k += 4
    pe = "<" if body[k + 1] & 1 else ">"  # the payload's encapsulation (PL_CDR_LE: 0x0003)
    k += 4
    while k + 4 <= len(body):
        pid, plen = struct.unpack(pe + "HH", body[k:k + 4])
        if pid == 1:  # PID_SENTINEL
            break
        if pid == 2 and plen == 8:
            sec, frac = struct.unpack(pe + "iI", body[k + 4:k + 12])
            return [sec + frac / 2**32]
        k += 4 + plen
    return []


@pytest.mark.skipif(shutil.which("tcpdump") is None, reason="tcpdump is not installed (.ci/run installs it)")
@pytest.mark.skipif(os.geteuid() != 0, reason="capturing needs root")
def test_nodes_run_with_the_projects_fast_dds_profile(tmp_path):
    """``lca_ros/graph/fastdds.xml`` is what Fast DDS uses (Jazzy's Fast DDS 2.14 reads
    FASTRTPS_DEFAULT_PROFILES_FILE only; the FASTDDS_ variable alone was ignored): a node process
    announces the profile's 10 s lease, not Fast DDS's default 20 s."""
    import sys

    from lca_ros.graph.env import domain_id, ros_environment

    base = 7400 + 250 * domain_id()
    pcap = tmp_path / "lo.pcap"
    cap = subprocess.Popen(["tcpdump", "-i", "lo", "-nn", "-U", "-w", str(pcap), "udp", "portrange",
                            f"{base}-{base + 249}"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, bufsize=0)
    env = {k: v for k, v in os.environ.items() if not k.endswith("_DEFAULT_PROFILES_FILE")}
    try:
        assert wait_listening(cap), cap.stderr.read().decode()[-300:]
        node = ("from lca_ros.graph.node import RosNode; import time; n = RosNode('/lca_test/profile'); "
                "t = time.monotonic()\nwhile time.monotonic() - t < 1.5: n.spin_once(0.05)\nn.shutdown()")
        subprocess.run([sys.executable, "-c", node], env=ros_environment(env), check=True, timeout=120)
        time.sleep(0.3)
    finally:
        cap.send_signal(signal.SIGINT)
        cap.wait(timeout=10)
        cap.stderr.close()
    leases = spdp_lease_durations(_pcap_packets(pcap))
    assert leases and set(leases) == {10.0}, sorted(set(leases))


def test_fast_dds_logs_to_stderr_under_the_projects_profile(tmp_path):
    """Fast DDS's own log lines (its default consumer writes them to stdout, where one broke a
    ``--json`` answer: ``Failed init_port ...``) go to stderr under ``lca_ros/graph/fastdds.xml``:
    the project's file with one invalid participant profile added after its ``<log>`` makes Fast
    DDS log parse errors; the same without the ``<log>`` section logs them to stdout."""
    import sys

    from lca_ros.graph.env import ros_environment

    text = (Path(__file__).resolve().parents[2] / "lca_ros/graph/fastdds.xml").read_text()
    bad = '<participant profile_name="bad"><rtps><no_such_element>1</no_such_element></rtps></participant>'
    with_bad = text.replace("<profiles>", "<profiles>" + bad, 1)
    assert with_bad != text and "<log>" in text
    node = "from lca_ros.graph.node import RosNode; RosNode('/lca_test/log').shutdown()"
    for name, xml, where in [("project", with_bad, "stderr"),
                             ("no_log", with_bad[:with_bad.index("<log>")] + with_bad[with_bad.index("</log>") + 6:],
                              "stdout")]:
        path = tmp_path / f"{name}.xml"
        path.write_text(xml)
        env = {k: v for k, v in os.environ.items() if not k.endswith("_DEFAULT_PROFILES_FILE")}
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)
        out = subprocess.run([sys.executable, "-c", node], env=ros_environment(env), capture_output=True, text=True,
                             timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        logged = out.stderr if where == "stderr" else out.stdout
        other = out.stdout if where == "stderr" else out.stderr
        assert "XMLPARSER" in logged and "no_such_element" in logged, (name, out.stdout[-500:], out.stderr[-500:])
        assert "XMLPARSER" not in other, (name, other[-500:])
