"""The QoS profiles of the package's topics, named once by purpose (as nav2 does)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: ``map`` as nav2 map_server and slam_toolbox publish it: reliable, transient_local, keep_last 1,
#: so a subscriber that starts later still gets the latched map
MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``map`` from a publisher that does not latch (``map_durability: volatile``)
VOLATILE_MAP_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE)

#: publisher/subscriber depth of ``predicted_paths``: one prediction's paths all fit
PATH_QUEUE = 1000
#: ``predicted_paths``: reliable and transient_local, so a subscriber that starts (or is
#: discovered) after a prediction went out still gets its paths; a volatile subscriber works too
PATHS_QOS = QoSProfile(depth=PATH_QUEUE, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``predicted_paths/markers``: the latest MarkerArray, latched like the paths (for RViz)
MARKERS_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: ``predicted_paths/heatmap``: latched like a map (a costmap filter that starts later gets it)
HEATMAP_QOS = MAP_QOS


def map_qos(durability: str) -> QoSProfile:
    """Return the map subscription's profile for ``durability`` (``transient_local`` or ``volatile``)."""
    profiles = {"transient_local": MAP_QOS, "volatile": VOLATILE_MAP_QOS}
    if durability not in profiles:
        raise ValueError(f"map_durability must be transient_local or volatile, got '{durability}'")
    return profiles[durability]


#: ``observed_tracks`` and ``observed_tracks/complete``: reliable, depth 100 (a tracker's burst of people)
OBSERVED_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)

#: ``predicted_paths/conditioned``: reliable, volatile (completions are for now, not for late joiners);
#: deep enough for 50 people's 20 completions at once
CONDITIONED_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

#: ``predicted_paths/conditioned/markers``: one MarkerArray per observed track
CONDITIONED_MARKERS_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
