"""Shared fixtures and the CI rule on skipped tests.

Shared fixtures: small synthetic environments (no dataset needed), and the CI rule that a
skipped test fails the run.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
FIXTURES = Path(__file__).resolve().parent / "fixtures"

from octnet_core.datasets import Environment  # noqa: E402
from octnet_core.synthetic import corridor_environment  # noqa: E402


def complete_predictions(paths: list, markers: list) -> dict:
    """Return the predictions whose every path has arrived (see octnet_ros.testing)."""
    from octnet_ros.testing import complete_predictions as complete

    return complete(paths, markers)


@pytest.fixture(scope="session")
def synthetic_envs() -> list[Environment]:
    return [corridor_environment(s) for s in range(12)]


@pytest.fixture(scope="session")
def tiny_model(synthetic_envs):
    """Train a model in seconds on synthetic maps."""
    from octnet_core.mdn import MDNConfig
    from octnet_core.octnet import OCTNetConfig
    from octnet_core.octnet_fit import fit_octnet

    cfg = OCTNetConfig(mdn=MDNConfig(n_components=3, width=64, depth=1), epochs=40, augment=False, maps_per_batch=4,
                       seed=0, lr=3e-3)
    return fit_octnet(synthetic_envs[:10], synthetic_envs[10:], cfg, progress=False, log=lambda s: None)


@pytest.fixture(scope="session")
def _domains():
    """Reserve ROS domains for the whole session.

    Domains reserved for the whole session, so no two tests share one (Fast DDS can deliver a
    dead process's latched samples for a while in a reused domain).
    """
    from contextlib import ExitStack

    from domain_coordinator import domain_id

    with ExitStack() as stack:
        yield lambda: stack.enter_context(domain_id())


@pytest.fixture
def ros_env(tmp_path_factory, _domains):
    """Give the test a ROS domain of its own."""
    from octnet_ros.testing import ros_environment

    did = _domains()
    env = dict(ros_environment(did, str(tmp_path_factory.mktemp("roslog"))), OMP_NUM_THREADS="1")
    old = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")}
    os.environ.update({k: env[k] for k in old})
    yield env
    for k, v in old.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


class Listener:
    """The test's side of a DDS test: an rclpy node in a context of its own, with its executor."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done, timeout: float, step: float = 0.05) -> bool:
        """Spin until ``done()`` is true (True) or ``timeout`` seconds pass (False)."""
        import time

        end = time.time() + timeout
        while not done():
            if time.time() > end:
                return False
            self.executor.spin_once(timeout_sec=step)
        return True

    def call(self, client, request, timeout: float = 20.0, resend: float = 2.0):
        """Call a service and return its response (None if none came within ``timeout`` s).

        ``service_is_ready`` only says that the server sees requests; its reply can still be lost
        while the reply topic is being matched (a ROS 2 discovery race), so a request that got no
        answer within ``resend`` s is sent again. Use it only for idempotent requests.
        """
        import time

        end = time.time() + timeout
        while time.time() < end:
            fut = client.call_async(request)
            if self.spin_until(fut.done, min(resend, max(0.0, end - time.time()))):
                return fut.result()
            client.remove_pending_request(fut)
        return None

    def outputs(self) -> tuple[list, list]:
        """Subscribe the predictor's ``predicted_paths`` and markers with its (latched) QoS.

        Returns the two lists the messages are appended to: (paths, marker arrays).
        """
        from nav_msgs.msg import Path
        from visualization_msgs.msg import MarkerArray

        from octnet_ros.qos import MARKERS_QOS, PATHS_QOS

        paths: list = []
        markers: list = []
        self.node.create_subscription(Path, "predicted_paths", paths.append, PATHS_QOS)
        self.node.create_subscription(MarkerArray, "predicted_paths/markers", markers.append, MARKERS_QOS)
        return paths, markers

    def wait_for_predictor(self, topic: str = "/predicted_paths/markers", timeout: float = 30.0) -> None:
        """Spin until the predictor subscribes ``/map`` and publishes ``topic`` (seen from here)."""
        assert self.spin_until(lambda: self.node.count_subscribers("/map") >= 1
                               and self.node.count_publishers(topic) >= 1, timeout, 0.1), "predictor did not come up"

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.context)


@pytest.fixture
def listener(ros_env, request):
    """Give the test a :class:`Listener` in its own ROS domain, closed after the test."""
    name = "test_" + "".join(c if c.isalnum() else "_" for c in request.node.name)[:40]
    lst = Listener(name)
    yield lst
    lst.close()


def pytest_sessionfinish(session, exitstatus):
    if os.environ.get("CI", "").lower() == "true":
        reporter = session.config.pluginmanager.get_plugin("terminalreporter")
        skipped = len(reporter.stats.get("skipped", [])) if reporter else 0
        if skipped:
            print(f"\nCI: {skipped} test(s) were skipped; a skipped test fails the run in CI", file=sys.stderr)
            session.exitstatus = 1
