"""One SIGINT stops a node with status 0, even when Python delivers it again during the cleanup."""
import pytest
from conftest import ROOT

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


def test_exit_process_keeps_the_status_and_every_buffered_line():
    """The node's process ends without Python's teardown, but with its exit status and all its output."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}  # buffered, as a node's output is
    code = ("import ctypes, sys; from octnet_ros.runner import exit_process; "
            "print('python line', end=''); sys.stderr.write('error line'); "
            "ctypes.CDLL(None).printf(b' c line'); exit_process(3)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert p.returncode == 3
    assert p.stdout.startswith("python line") and "c line" in p.stdout and p.stderr == "error line"


def test_the_entry_points_exit_through_exit_process():
    from pathlib import Path

    from octnet_ros import map_publisher, predictor

    setup = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    assert "predictor = octnet_ros.predictor:console_main" in setup
    assert "map_publisher = octnet_ros.map_publisher:console_main" in setup
    assert predictor.console_main.__module__ == "octnet_ros.predictor" and map_publisher.console_main


def test_an_executor_error_after_the_shutdown_began_is_the_shutdown(monkeypatch):
    """An rclpy error taking a message of a context a SIGINT has just shut down gives status 0."""
    shut = []
    monkeypatch.setattr(runner.rclpy, "try_shutdown", lambda: shut.append(1))

    def spin(node):
        raise RuntimeError("Unable to convert call argument '0' to Python object")

    monkeypatch.setattr(runner.rclpy, "spin", spin)
    monkeypatch.setattr(runner.rclpy, "ok", lambda: False)
    node = _Node(interrupts=0)
    assert runner._spin(lambda: node, "node") == 0 and node.destroyed and shut == [1]
    monkeypatch.setattr(runner.rclpy, "ok", lambda: True)  # the context is up: a real fault, raised
    with pytest.raises(RuntimeError):
        runner._spin(lambda: _Node(interrupts=0), "node")


def test_stop_node_gets_the_stacks_of_a_process_that_ignores_sigint():
    """A node that does not stop on SIGINT is asked for its stacks (SIGUSR1) before it is killed."""
    import subprocess
    import sys
    import tempfile
    import time

    from octnet_ros.testing import stop_node

    code = ("import signal, time; from octnet_ros.runner import enable_stack_dumps; "
            "enable_stack_dumps(); signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "def stuck_here():\n    print('ready', flush=True)\n    time.sleep(60)\nstuck_here()")
    log = tempfile.TemporaryFile(mode="w+")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=log, stderr=subprocess.STDOUT, text=True)
    p.log_file = log
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        log.seek(0)
        if "ready" in log.read():
            break
        time.sleep(0.05)
    t = time.monotonic()
    out = stop_node(p, timeout=1.0)
    assert p.returncode == -9 and time.monotonic() - t < 30  # killed, after its stacks
    assert "most recent call first" in out and "in stuck_here" in out, out


def test_a_storm_of_stack_dump_signals_during_predictions_does_not_crash_the_process(tmp_path):
    """A predicting process took 50-250 SIGUSR1s to crash under faulthandler's handler; none now."""
    import signal
    import subprocess
    import sys
    import time

    code = ("import sys; from octnet_ros.runner import enable_stack_dumps; enable_stack_dumps()\n"
            "from octnet_core.maps import read_map_server_yaml\n"
            "from octnet_core.methods import default_model_path, load_model\n"
            "from octnet_core.prediction import PredictionSettings, predict\n"
            f"m = read_map_server_yaml({str(ROOT / 'octnet_core/data/example_office.yaml')!r})\n"
            "model = load_model(default_model_path())\n"
            "s = PredictionSettings(trajectories_per_window=2, max_attempts=50)\n"
            "print('ready', flush=True)\n"
            "for n in range(10 ** 6):\n    predict(model, m, s, seed=n)\n")
    with open(tmp_path / "stderr", "w+") as err:
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=err, text=True,
                             cwd=str(ROOT))
        try:
            assert p.stdout.readline().strip() == "ready"
            end, sent = time.monotonic() + 3.0, 0
            while time.monotonic() < end and p.poll() is None:
                p.send_signal(signal.SIGUSR1)
                sent += 1
                time.sleep(0.002)
            assert p.poll() is None, f"the process died ({p.returncode}) after {sent} signals"
        finally:
            p.kill()
            p.wait()
            p.stdout.close()
        err.seek(0)
        assert err.read().count("most recent call first") > 100  # the stacks were printed, not lost
