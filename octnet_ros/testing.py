"""Process helpers for the tests, the demo and the benches.

Process helpers for the tests, the demo and the benches: nodes in processes of their own, in
a ROS domain of their own, that never send traffic off the machine, stopped by PID with SIGINT.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ros_environment(domain: int, log_dir: str) -> dict:
    """Environment for nodes that never send traffic off the machine, in a domain of their own."""
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                ROS_LOG_DIR=log_dir,
                PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])),
                PYTHONUNBUFFERED="1")


def start_node(module: str, env: dict, *params: str, params_file: str | None = None) -> subprocess.Popen:
    """``python -m module --ros-args [--params-file F] -p NAME:=VALUE ...`` in its own process."""
    args = [sys.executable, "-m", module, "--ros-args"]
    if params_file:
        args += ["--params-file", params_file]
    for p in params:
        args += ["-p", p]
    return subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_node(p: subprocess.Popen, timeout: float = 10.0) -> str:
    """SIGINT by PID, then collect its output (SIGKILL only if it has not stopped in ``timeout`` s)."""
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
    try:
        out, _ = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, _ = p.communicate()
    return out or ""


def peak_memory_mib(pid: int) -> float | None:
    """Peak resident memory (VmHWM) of a running process, MiB; None if it cannot be read."""
    try:
        with open(f"/proc/{pid}/status") as f:
            kb = next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM"))
    except (OSError, StopIteration, ValueError):
        return None
    return kb / 1024
