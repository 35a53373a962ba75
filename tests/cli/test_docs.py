"""Every setting and topic is declared once; what users read and what the nodes declare come from there.

The README's topics and parameters tables are ``lca-ros docs``'s output; the nodes' ROS parameters,
the ``--set`` keys and ``sim/plant.yaml`` are derived from the declarations, and a key or default
that does not come from them fails here.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lca_ros.api.spec import BUILD_KEYS, NODE_KEYS, OPTION_KEYS, GraphSettings, split_overrides
from lca_ros.cli.docs import MARKERS, parameters_table, readme_block, topics_table
from lca_ros.core.options import ADMMOptions
from lca_ros.core.plant import PlantSettings
from lca_ros.core.robot import RobotSettings
from lca_ros.core.settings import check_value, settings_of
from lca_ros.graph.topics import NODES, ROBOT, TOPICS
from lca_ros.nodes.params import DECLARED, declare, owned, ros_range

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", MARKERS)
def test_the_readme_tables_are_generated_from_the_declarations(name):
    block = readme_block((ROOT / "README.md").read_text(), name)
    assert block is not None, f"README.md has no generated {name} block"
    assert block == {"topics": topics_table, "parameters": parameters_table}[name](), \
        f"README.md's {name} table is stale: paste `lca-ros docs {name}`"


def test_lca_ros_docs_checks_the_readme():
    out = subprocess.run([sys.executable, "-m", "lca_ros", "docs", "parameters", "--check", str(ROOT / "README.md")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr


def test_every_declared_setting_and_topic_is_in_the_tables():
    params, topics = parameters_table(), topics_table()
    for name in DECLARED:
        assert params.count(f"| `{name}` |") == 1, name
    for t in TOPICS.values():
        assert f"`{t.full()}`" in topics


class _Node:
    """What ``declare`` asks of a RosNode: overrides and declarations, recorded."""

    namespace = "/lca"

    def __init__(self, overrides=None):
        self.overrides, self.declared = dict(overrides or {}), {}

    def override(self, name, default):
        return self.overrides.get(name, default)

    def declare_parameter(self, name, default, description, value_range, read_only):
        value = self.overrides.get(name, default)
        self.declared[name] = (value, description, value_range, read_only)
        return value


@pytest.mark.parametrize("role", NODES)
def test_each_node_declares_exactly_its_settings_with_their_descriptors(role):
    from lca_ros.scenarios import plant_settings

    values = plant_settings() if role == "plant" else ADMMOptions()
    node = _Node()
    out = declare(node, role, values)
    assert set(node.declared) == set(owned(role)) == set(out)
    for name, (value, doc, rng, read_only) in node.declared.items():
        s = DECLARED[name]
        assert doc == s.doc and read_only == s.read_only
        assert value == check_value(s, getattr(values, name, s.default))  # the declared default, checked
        if rng is not None:
            assert rng[0] <= value <= rng[1]
        if s.kind is float:
            assert isinstance(value, float)


def test_owners_are_nodes_or_the_graph():
    roles = {s.owner for s in DECLARED.values()}
    assert roles <= {*NODES, ROBOT, "all", "launcher", None}
    assert {n for n, s in DECLARED.items() if s.owner == "dual"} >= {"rho", "tol", "max_iters", "rho_rule"}
    assert {n for n, s in DECLARED.items() if s.owner == "tracker"} == {"tracker_iters", "tracker_tol"}


def test_set_keys_come_from_the_declarations():
    assert OPTION_KEYS == tuple(f.name for f in dataclasses.fields(ADMMOptions))
    assert set(NODE_KEYS) == {f.name for f in dataclasses.fields(PlantSettings)} | {
        f.name for f in dataclasses.fields(GraphSettings)} | {f.name for f in dataclasses.fields(RobotSettings)}
    pairs = {**dict.fromkeys(OPTION_KEYS, 1), **dict.fromkeys(NODE_KEYS, 1), **dict.fromkeys(BUILD_KEYS, 1), "m_p": 1}
    ov = split_overrides(pairs)
    assert set(ov.options) == set(OPTION_KEYS) and set(ov.node) == set(NODE_KEYS)
    assert set(ov.build) == set(BUILD_KEYS) and set(ov.system) == {"m_p"}


def test_sim_plant_yaml_holds_exactly_the_plant_settings():
    on_disk = yaml.safe_load((ROOT / "sim" / "plant.yaml").read_text())
    assert list(on_disk) == list(settings_of(PlantSettings))
    PlantSettings(**on_disk)  # every default passes its own check


def test_every_default_passes_its_own_check_and_every_setting_says_what_it_is():
    for cls in (ADMMOptions, GraphSettings):
        for name, s in settings_of(cls).items():
            assert s.doc and check_value(s, s.default) == s.default, name
    for name, s in DECLARED.items():
        if s.kind in (int, float) and s.interval:
            lo, hi = ros_range(s)
            assert lo <= hi, name


@pytest.mark.parametrize("name, value, message", [
    ("rho", 0, "rho must be positive and finite, got 0"),
    ("max_iters", 2.5, "max_iters must be an integer >= 1, got 2.5"),
    ("mpc_every", 0, "mpc_every must be an integer in [1, 1000000], got 0"),
    ("relax", 2.0, "relax must be in (0, 2), got 2"),
    ("node_timeout", -3, "node_timeout must be a finite number > 0 (seconds), got -3"),
    ("rho_rule", "magic", "rho_rule must be one of ['balance', 'spectral'], got 'magic'"),
    ("mismatch", [1, 2], "mismatch must be a mapping of names to numbers"),
    ("noise", "maybe", "noise must be true or false, got 'maybe'"),
])
def test_the_one_validator_names_the_setting_and_what_it_must_be(name, value, message):
    with pytest.raises(ValueError) as e:
        check_value(DECLARED[name], value)
    assert message in str(e.value)


def test_an_integer_for_a_real_setting_is_that_number():
    assert check_value(DECLARED["rho"], 10) == 10.0 and isinstance(check_value(DECLARED["rho"], 10), float)
    assert check_value(DECLARED["max_iters"], 3.0) == 3 and isinstance(check_value(DECLARED["max_iters"], 3.0), int)
    assert check_value(DECLARED["mismatch"], "{m_p: 2}") == {"m_p": 2.0}
