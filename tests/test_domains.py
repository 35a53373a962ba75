"""The tests' ROS_DOMAIN_ID: in ROS 2's range for Linux (1..101 here), one per test process, and under
pytest-xdist disjoint per worker (:func:`domains.private_domain`, set by tests/conftest.py)."""

import os

from domains import DOMAINS, private_domain


def test_this_process_has_a_domain_in_ros2s_linux_range():
    assert DOMAINS.start >= 1 and DOMAINS.stop - 1 <= 101
    assert int(os.environ["ROS_DOMAIN_ID"]) in DOMAINS


def test_xdist_workers_draw_from_disjoint_slices():
    for count in (2, 3, 4):
        drawn = {k: {private_domain({"PYTEST_XDIST_WORKER": f"gw{k}", "PYTEST_XDIST_WORKER_COUNT": str(count)}, pid)
                     for pid in range(2000)} for k in range(count)}
        for k, ids in drawn.items():
            assert ids <= set(DOMAINS), (count, k)
            for j in range(k):
                assert not ids & drawn[j], (count, k, j)
    assert {private_domain({}, pid) for pid in range(5000)} == set(DOMAINS)  # no xdist: the whole range
