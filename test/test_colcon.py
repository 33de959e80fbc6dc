"""``colcon build`` of the repository creates the ``ros2 run`` entry point, which starts and predicts."""
from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

rclpy = pytest.importorskip("rclpy")
from visualization_msgs.msg import MarkerArray  # noqa: E402

from octnet_ros.qos import MARKERS_QOS  # noqa: E402

from octnet_core.maps import read_map_server_yaml  # noqa: E402
from octnet_ros.testing import stop_node  # noqa: E402

COLCON = Path(sys.executable).with_name("colcon")


def test_colcon_build_installs_a_working_predictor(tmp_path, ros_env, listener):
    from nav_msgs.msg import OccupancyGrid

    from octnet_ros.conversions import map_to_grid
    from octnet_ros.qos import MAP_QOS

    assert COLCON.exists(), "colcon is not installed in this environment (requirements.txt)"
    ws = tmp_path / "ws"
    (ws / "src").mkdir(parents=True)
    src = ws / "src" / "octnet_ros"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(".venv", ".git", "runs", "demo_out", "build",
                                                              "install", "log", "*.egg-info", "__pycache__"))
    r = subprocess.run([str(COLCON), "build"], cwd=ws, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    exe = ws / "install/octnet_ros/lib/octnet_ros/predictor"
    assert exe.exists()
    env = dict(ros_env)
    env["PYTHONPATH"] = str(ws / "install/octnet_ros/lib/python3.11/site-packages")
    cmd = f"set +u; source install/setup.bash; exec {exe} --ros-args -p model_cell_size:=0.5"
    pred = subprocess.Popen(["bash", "-c", cmd], cwd=ws, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    node = listener.node
    markers: list[MarkerArray] = []
    node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
    pub = node.create_publisher(OccupancyGrid, "map", MAP_QOS)
    try:
        good = read_map_server_yaml(ROOT / "octnet_core/data/example_office.yaml")
        pub.publish(map_to_grid(good, "map", node.get_clock().now().to_msg()))
        assert listener.spin_until(lambda: any(len(m.markers) > 1 for m in markers), 40, 0.1), \
            "the colcon-installed predictor did not predict"
    finally:
        log = stop_node(pred)
    installed = ws / "install/octnet_ros/lib/python3.11/site-packages/octnet_core/data/models/cvae.json"
    assert installed.exists(), "the shipped model was not installed with the package"
    launch = ws / "install/octnet_ros/share/octnet_ros/launch/predictor.launch.py"
    assert launch.exists(), "the launch file was not installed with the package"
    compile(launch.read_text(), str(launch), "exec")  # launch_ros is not on PyPI: it cannot be run here
    assert "Traceback" not in log, log
