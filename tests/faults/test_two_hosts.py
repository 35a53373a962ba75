"""The graph on two hosts: planner and dual (with the launcher) in one network namespace, tracker
and plant in another, joined by a veth pair; discovery by static peers, Fast DDS on UDPv4 only
(no shared memory). The answer equals the loopback run's (iterations, states, closed loop, 1e-9);
the link's counters and a capture show the graph's data crossed it. Then 10 % and 30 % of the UDP
packets entering the tracker's host are dropped: reliable QoS delivers the same answer; the time
penalty is printed (`pytest -s`), not asserted. Needs root, ``ip netns`` and nftables."""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from answers import assert_same_answer

from lca_ros.faults import netns
from lca_ros.faults.split import solve_split

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

SCENARIO = "unicycle"
#: a loss repair may take several of Fast DDS's heartbeat periods: a generous node_timeout
OPTIONS = {"node_timeout": 60}


@pytest.fixture(scope="module")
def loopback():
    """The same solve on loopback (every node in this namespace): summary and wall time."""
    from lca_ros.api.launcher import launch

    t0 = time.monotonic()
    out = launch(SCENARIO, overrides=OPTIONS, verbose=False)
    return out, time.monotonic() - t0


@pytest.fixture(scope="module")
def hosts(netns_missing):
    if netns_missing:
        pytest.skip(netns_missing)
    with netns.two_hosts() as h:
        yield h


@pytest.fixture(scope="module")
def split_run(hosts, tmp_path_factory):
    """One split solve without loss, captured on host A's veth where tcpdump exists."""
    tmp = tmp_path_factory.mktemp("split")
    if shutil.which("tcpdump") is None:
        return solve_split(hosts, SCENARIO, overrides=OPTIONS, log_dir=tmp / "logs"), None
    with hosts.a.capture(tmp / "a.pcap") as pcap:
        run = solve_split(hosts, SCENARIO, overrides=OPTIONS, log_dir=tmp / "logs")
    return run, pcap


def _report(label: str, run, loopback_s: float, loopback_solve_s: float) -> None:
    print(f"\n{label}: launcher {run.wall_s:.2f} s (loopback {loopback_s:.2f} s), solve {run.solve_s * 1e3:.1f} ms "
          f"(loopback {loopback_solve_s * 1e3:.1f} ms, penalty {(run.solve_s - loopback_solve_s) * 1e3:+.1f} ms), "
          f"{run.crossed.tx_packets} packets A->B, {run.crossed.rx_packets} B->A, {run.dropped} dropped")


def test_split_solve_gives_the_loopback_answer(split_run, loopback):
    run, _ = split_run
    ref, ref_s = loopback
    assert run.returncode == 0
    assert_same_answer(run.summary, ref, closed_loop=True)
    _report("two hosts", run, ref_s, ref["graph"]["solve_time_s"])


def test_split_solve_crossed_the_link(split_run):
    run, _ = split_run
    # discovery alone is a few hundred packets; the solve's References, Trajectories and Duals add theirs
    assert run.crossed.tx_packets > 100 and run.crossed.rx_packets > 100, run.crossed
    assert run.dropped == 0


def test_the_tracker_trajectories_crossed_the_link(split_run):
    """The final Trajectory's states, as the tracker (host B) serialised them, are in the capture of
    host A's veth: the data went over the link, not through shared memory."""
    run, pcap = split_run
    if pcap is None:
        pytest.skip("tcpdump is not installed (.ci/run installs it)")
    data = Path(pcap).read_bytes()
    rows = [np.asarray(row, dtype="<f8").tobytes() for row in run.summary["x"][1:]]
    found = sum(row in data for row in rows)
    # a row may be split between two IP fragments; nearly all are whole
    assert found >= 0.8 * len(rows), f"{found} of {len(rows)} state rows in the capture"


@pytest.mark.parametrize("percent", [10, 30])
def test_reliable_delivery_under_udp_loss(hosts, loopback, percent, tmp_path):
    ref, ref_s = loopback
    run = solve_split(hosts, SCENARIO, overrides=OPTIONS, loss=percent, log_dir=tmp_path)
    assert run.returncode == 0
    assert run.dropped > 0  # the rule took its share of the run's packets
    assert_same_answer(run.summary, ref, closed_loop=True)
    _report(f"two hosts, {percent} % UDP loss into B", run, ref_s, ref["graph"]["solve_time_s"])


def test_the_report_runs_the_two_host_trial(netns_missing):
    """``lca-ros faults --kind two-hosts``: one split solve, survived with the loopback answer."""
    if netns_missing:
        pytest.skip(netns_missing)
    from lca_ros.faults.report import run_report

    row, = run_report(1, kinds=["two-hosts"], progress=False)["rows"]
    assert (row["trials"], row["survived"], row["identical"], row["skipped"]) == (1, 1, 1, []), row
    assert row["median_penalty_s"] is not None


def test_split_trials_are_skipped_with_the_reason_where_namespaces_are_missing(monkeypatch):
    from lca_ros.faults import trials

    monkeypatch.setattr(netns, "missing", lambda: "network namespaces need root")
    t = trials.split_trial(trials.Context(), np.random.default_rng(0), 0, 10)
    assert t.skipped and "need root" in t.detail
