"""Process helpers for the tests, the demo and the benches.

Process helpers for the tests, the demo and the benches: nodes in processes of their own, in
a ROS domain of their own, that never send traffic off the machine, stopped by PID with SIGINT.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ros_environment(domain: int, log_dir: str) -> dict:
    """Environment for nodes that never send traffic off the machine, in a domain of their own."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_LOG_DIR=log_dir,
                PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
                PYTHONUNBUFFERED="1")


@contextlib.contextmanager
def ros_session(node_name: str):
    """Give this process, and the nodes it starts, a ROS domain of their own on localhost.

    Yields ``(env, node)``: the environment for :func:`start_node` and an rclpy node of this
    process (rclpy initialised in this domain); afterwards the node is destroyed, rclpy shut down
    and the domain given back.
    """
    from domain_coordinator import domain_id

    with domain_id() as did, tempfile.TemporaryDirectory() as logs:
        env = ros_environment(did, logs)
        os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR")})
        import rclpy

        rclpy.init()
        node = rclpy.create_node(node_name)
        try:
            yield env, node
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


def start_node(module: str, env: dict, *params: str, params_file: str | None = None,
               ros_args: tuple[str, ...] = ()) -> subprocess.Popen:
    """Start ``python -m module --ros-args [--params-file F] -p NAME:=VALUE ... [ros_args]`` in its own process.

    Its output goes to a temporary file, not a pipe: a pipe nobody reads fills up after 64 KB of
    log lines and then blocks the node's next log call (a soak of a thousand warnings did).
    """
    args = [sys.executable, "-m", module, "--ros-args"]
    if params_file:
        args += ["--params-file", params_file]
    for p in params:
        args += ["-p", p]
    args += list(ros_args)
    log = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    proc.log_file = log
    return proc


def stop_node(p: subprocess.Popen, timeout: float = 10.0) -> str:
    """SIGINT by PID, then return its output (SIGKILL only if it has not stopped in ``timeout`` s).

    A node that has not stopped by then is first asked for its threads' stacks
    (``octnet_ros.runner.STACKS_SIGNAL``), so its output says where it hung.
    """
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    if getattr(p, "log_file", None) is None and p.stdout is not None:  # started elsewhere, with a pipe
        return _end(p, timeout, lambda t: p.communicate(timeout=t)[0]) or ""
    _end(p, timeout, lambda t: p.wait(timeout=t))
    log = getattr(p, "log_file", None)
    if log is not None and not log.closed:
        log.seek(0)
        p.log_text = log.read()
        log.close()
    return getattr(p, "log_text", "")


STACKS_WAIT_S = 2.0  # seconds a node that did not stop has to print its stacks before it is killed


def _end(p: subprocess.Popen, timeout: float, finish):
    """Return ``finish(timeout)`` (a wait that raises TimeoutExpired); past it, the stacks, then SIGKILL."""
    try:
        return finish(timeout)
    except subprocess.TimeoutExpired:
        from .runner import STACKS_SIGNAL  # only here: the runner imports rclpy, this module does not

        p.send_signal(STACKS_SIGNAL)
    try:
        return finish(STACKS_WAIT_S)
    except subprocess.TimeoutExpired:
        p.kill()
        return finish(None)


def peak_memory_mib(pid: int) -> float | None:
    """Peak resident memory (VmHWM) of a running process, MiB; None if it cannot be read."""
    try:
        with open(f"/proc/{pid}/status") as f:
            kb = next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM"))
    except (OSError, StopIteration, ValueError):
        return None
    return kb / 1024


def complete_predictions(paths: list, markers: list) -> dict:
    """Return ``{stamp: paths}`` of the predictions whose every path has arrived.

    The node's contract (README): all Paths of a prediction share its stamp, and its MarkerArray
    (same stamp) holds one LINE_STRIP per path, so the set is complete when as many Paths with
    that stamp have arrived, whatever order the two topics deliver in.
    """
    want = {}
    for ma in markers:
        if len(ma.markers) > 1:
            st = ma.markers[0].header.stamp
            want[(st.sec, st.nanosec)] = sum(mk.type == mk.LINE_STRIP for mk in ma.markers)
    got: dict = {}
    for p in paths:
        got.setdefault((p.header.stamp.sec, p.header.stamp.nanosec), []).append(p)
    return {st: got[st] for st, n in want.items() if len(got.get(st, [])) == n}
