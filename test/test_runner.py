"""One SIGINT stops a node with status 0, even when Python delivers it again during the cleanup."""
import pytest

from octnet_ros import runner


class _Node:
    def __init__(self, interrupts: int):
        self.calls, self.destroyed, self.interrupts = 0, False, interrupts

    def destroy_node(self):
        self.calls += 1
        if self.calls <= self.interrupts:
            raise KeyboardInterrupt  # the late KeyboardInterrupt, landing inside the cleanup
        self.destroyed = True


def test_a_late_interrupt_during_the_cleanup_runs_it_again(monkeypatch):
    shutdowns = []
    monkeypatch.setattr(runner.rclpy, "try_shutdown", lambda: shutdowns.append(1))
    node = _Node(interrupts=1)
    runner._shut_down(node)
    assert node.calls == 2 and node.destroyed and shutdowns == [1]
    runner._shut_down(None)  # no node (it failed to build): rclpy is still shut down
    assert shutdowns == [1, 1]
    with pytest.raises(KeyboardInterrupt):  # a user pressing Ctrl-C again and again still gets out
        runner._shut_down(_Node(interrupts=2))


def test_run_returns_0_when_the_interrupt_escapes_the_spin(monkeypatch):
    monkeypatch.setattr(runner.rclpy, "init", lambda args=None: None)

    def late(make_node, name):
        raise KeyboardInterrupt  # delivered after the spin's own handler, in its except or finally

    monkeypatch.setattr(runner, "_spin", late)
    assert runner.run(lambda: None, "node", ["node"]) == 0
