"""The README's tables of the predictor's interface say what the code does.

The topic table's names and QoS are read against ``octnet_ros/qos.py`` and the node's
``create_publisher`` / ``create_subscription`` calls; the parameter table's defaults against
``config/predictor.yaml`` (which test_settings checks against the node's declared parameters).
"""
import re

import pytest
import yaml

from conftest import ROOT

README = (ROOT / "README.md").read_text()
NODE = (ROOT / "octnet_ros/predictor.py").read_text()


def _table(after: str, before: str) -> list[list[str]]:
    """Return the rows ``[cells]`` of the README's table between the lines ``after`` and ``before``."""
    part = README[README.index(after):README.index(before)]
    rows = [ln.strip().strip("|").split(" | ") for ln in part.splitlines() if ln.startswith("| `")]
    assert rows, f"no table after {after!r}"
    return [[c.strip() for c in r] for r in rows]


def _topics() -> dict[str, list[str]]:
    return {r[0].strip("`"): r for r in _table("The predictor's interface:", "Parameters most often changed")}


def _qos_of(topic: str):
    """Return the QoS profile the node gives ``topic``, from its create_* call (the map's: its default)."""
    from octnet_ros import qos

    if topic == "map":
        return qos.map_qos("transient_local")
    call = r'create_(?:publisher|subscription)\(\s*\w+,\s*"' + re.escape(topic)
    m = re.search(call + r'",\s*(?:self\.\w+,\s*)?(\w+)\)', NODE)
    assert m, f"no create_publisher/create_subscription for {topic} in predictor.py"
    return getattr(qos, m.group(1))


def test_every_topic_in_the_table_is_the_nodes_and_every_topic_of_the_node_is_in_it():
    named = set(_topics())
    in_code = set(re.findall(r'create_(?:publisher|subscription|service)\(\s*\w+,\s*"([^"]+)"', NODE))
    assert named == in_code


def test_the_tables_qos_is_the_nodes():
    pytest.importorskip("rclpy")
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    for topic, row in _topics().items():
        if row[1] == "service":
            continue
        said, profile = row[3], _qos_of(topic)
        assert said.startswith("reliable") == (profile.reliability == ReliabilityPolicy.RELIABLE), topic
        durable = profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert ("transient_local" in said.split(" (")[0]) == durable, topic
        depth = re.search(r"(?:depth|keep_last) (\d+)", said)
        if depth:
            assert int(depth.group(1)) == profile.depth, topic


def test_the_parameter_tables_defaults_are_the_configs():
    params = yaml.safe_load((ROOT / "config/predictor.yaml").read_text())["predictor"]["ros__parameters"]
    rows = _table("Parameters most often changed", "**With nav2**")
    for row in rows:
        names = [n.strip().strip("`") for n in row[0].split(",")]
        defaults = [d.strip().strip("`") for d in row[1].split(", ")]
        assert len(names) == len(defaults), row
        for name, said in zip(names, defaults):
            value = params[name]
            if isinstance(value, bool):
                assert said == str(value).lower(), name
            elif isinstance(value, str):
                assert said == (value or '""'), name
            else:
                assert float(said) == value, name
