"""The predictor's nav2 CostmapFilterInfo, published where nav2_msgs imports.

nav2_msgs has no PyPI wheel for Jazzy, so this machine never takes that path through DDS. Here
a stand-in ``nav2_msgs.msg`` module with the message's fields (``__slots__``: a misspelt field
fails, as it would on the real message) and a stand-in node check what the predictor fills in
and where it publishes it; without nav2_msgs, that it says so and publishes nothing.
"""
import sys
import types

import pytest

pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from octnet_ros.predictor import Predictor  # noqa: E402
from octnet_ros.qos import HEATMAP_QOS  # noqa: E402


class CostmapFilterInfo:
    """nav2_msgs/msg/CostmapFilterInfo's fields (Jazzy): header, type, filter_mask_topic, base, multiplier."""

    __slots__ = ("header", "type", "filter_mask_topic", "base", "multiplier")

    def __init__(self):
        self.header, self.type, self.filter_mask_topic, self.base, self.multiplier = Header(), 0, "", 0.0, 0.0


class _Node:
    """What ``Predictor._publish_filter_info`` asks of the node: parameters, a clock, a publisher, a log."""

    def __init__(self, params):
        self.params, self.publishers, self.log = params, [], []

    def get_parameter(self, name):
        return types.SimpleNamespace(value=self.params[name])

    def get_clock(self):
        return types.SimpleNamespace(now=lambda: types.SimpleNamespace(to_msg=lambda: Time(sec=7, nanosec=5)))

    def resolve_topic_name(self, name):
        return "/robot1/" + name

    def create_publisher(self, msg_type, topic, qos):
        pub = types.SimpleNamespace(msg_type=msg_type, topic=topic, qos=qos, sent=[])
        pub.publish = pub.sent.append
        self.publishers.append(pub)
        return pub

    def get_logger(self):
        return types.SimpleNamespace(info=self.log.append)


def test_the_filter_info_names_the_heat_map_and_the_speed_filters_numbers(monkeypatch):
    msg = types.ModuleType("nav2_msgs.msg")
    msg.CostmapFilterInfo = CostmapFilterInfo
    monkeypatch.setitem(sys.modules, "nav2_msgs", types.ModuleType("nav2_msgs"))
    monkeypatch.setitem(sys.modules, "nav2_msgs.msg", msg)
    node = _Node({"filter_type": 1, "filter_base": 100.0, "filter_multiplier": -0.5})
    pub = Predictor._publish_filter_info(node)
    assert node.publishers == [pub] and pub.msg_type is CostmapFilterInfo
    assert pub.topic == "predicted_paths/costmap_filter_info" and pub.qos == HEATMAP_QOS  # latched, as the mask
    (info,) = pub.sent  # once
    assert info.filter_mask_topic == "/robot1/predicted_paths/heatmap"  # resolved: remaps and namespaces hold
    assert (info.type, info.base, info.multiplier) == (1, 100.0, -0.5)
    assert isinstance(info.type, int) and isinstance(info.base, float) and isinstance(info.multiplier, float)
    assert info.header.frame_id == "map" and (info.header.stamp.sec, info.header.stamp.nanosec) == (7, 5)
    assert "published a CostmapFilterInfo (type 1)" in node.log[-1] and "frame 'map'" in node.log[-1]
    # a map in another frame (a namespaced robot's): the same publisher sends it again in that frame
    assert Predictor._publish_filter_info(node, "robot1/map", pub) is pub and node.publishers == [pub]
    assert [i.header.frame_id for i in pub.sent] == ["map", "robot1/map"]
    assert (pub.sent[1].type, pub.sent[1].filter_mask_topic) == (1, "/robot1/predicted_paths/heatmap")
    assert "frame 'robot1/map'" in node.log[-1]


def test_without_nav2_msgs_it_says_so_and_publishes_nothing(monkeypatch):
    monkeypatch.setitem(sys.modules, "nav2_msgs", None)  # import nav2_msgs.msg raises ImportError
    node = _Node({})
    assert Predictor._publish_filter_info(node) is None and node.publishers == []
    assert "nav2_msgs is not importable" in node.log[-1]
