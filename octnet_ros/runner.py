"""Spinning a node until SIGINT/SIGTERM, shared by the package's nodes."""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import traceback
from typing import Callable, NoReturn

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from octnet_core.errors import OctnetError


def run(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> int:
    """Run a node until it is shut down.

    Init rclpy, build the node, spin it in a single-threaded executor until SIGINT/SIGTERM
    (a node's own work threads are its business: it stops them in ``destroy_node``).
    A user's mistake (a parameter out of range or of the wrong type, a params file that cannot
    be read, a missing model file) prints one line and returns 2.
    """
    argv = list(args if args is not None else sys.argv)
    enable_stack_dumps()
    for flag, path in zip(argv, argv[1:]):
        if flag == "--params-file" and not os.access(path, os.R_OK):
            print(f"{name}: error: --params-file {path}: no such readable file", file=sys.stderr)
            return 2
    try:
        rclpy.init(args=argv)
    except RCLError as e:  # e.g. --params-file that does not exist or does not parse
        first = str(e).split(", at ")[0]
        print(f"{name}: error: {first}", file=sys.stderr)
        return 2
    try:
        return _spin(make_node, name)
    except KeyboardInterrupt:  # the SIGINT that ended the spin, delivered again by Python (see _shut_down)
        return 0


#: ``kill -USR1 PID`` makes a running node print every thread's Python stack to stderr and go on: what
#: a node that does not stop (or answer) is doing, without a debugger
STACKS_SIGNAL = signal.SIGUSR1
STACKS_THREAD = "octnet-stacks"  # the thread that waits for it


def enable_stack_dumps() -> None:
    """Print every thread's stack to stderr on :data:`STACKS_SIGNAL`; the node goes on.

    Called before any other thread starts: the signal is blocked in this thread and so in every
    thread started after it, and one thread of its own waits for it (``signal.sigwait``) and
    prints the stacks holding the GIL, each thread stopped between two bytecodes. Not
    :mod:`faulthandler`'s handler: it reads the other threads' frames from inside the signal,
    while they run, and a node crashed with SIGSEGV under it (a clean-clone CI run; a storm of
    the signal during predictions crashed every process tried, 3 of 3). A thread that holds the
    GIL and never lets go (a C extension hung in it) is beyond this dump; the others are not.
    """
    if any(t.name == STACKS_THREAD for t in threading.enumerate()):  # asked before, in this process
        return
    try:
        signal.pthread_sigmask(signal.SIG_BLOCK, {STACKS_SIGNAL})
    except (ValueError, OSError, AttributeError):  # not the main thread, or no such signal here: no dumps
        return
    threading.Thread(target=_dump_stacks_on_signal, name=STACKS_THREAD, daemon=True).start()


def _dump_stacks_on_signal() -> None:
    while True:
        signal.sigwait({STACKS_SIGNAL})
        try:
            sys.stderr.write(thread_stacks())
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):  # stderr closed or missing: nothing to print to
            pass


def thread_stacks() -> str:
    """Return every thread's Python stack, each headed as faulthandler heads it ("... (most recent call first):")."""
    names = {t.ident: t.name for t in threading.enumerate()}
    out = []
    for ident, frame in sys._current_frames().items():
        out.append(f"Thread 0x{ident:016x} ({names.get(ident, '?')}) (most recent call first):\n")
        out += [f'  File "{f.filename}", line {f.lineno} in {f.name}\n'
                for f in reversed(traceback.extract_stack(frame))]
        out.append("\n")
    return "".join(out)


def _spin(make_node: Callable[[], Node], name: str) -> int:
    node = None
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (OctnetError, ParameterException) as e:
        print(f"{name}: error: {e}", file=sys.stderr)
        return 2
    except RuntimeError:
        # rclpy can fail to take a message whose context a SIGINT has just shut down (seen once in
        # 30 bench runs: "Unable to convert call argument '0' to Python object" in take_message):
        # that is the shutdown itself; the same error while the context is up is a real fault
        if rclpy.ok():
            raise
    finally:
        _shut_down(node)
    return 0


def _shut_down(node: Node | None) -> None:
    """Destroy ``node`` (if any) and shut rclpy down, even if a KeyboardInterrupt lands meanwhile.

    If a SIGINT can end the spin both through rclpy's handler (ExternalShutdownException) and
    through Python's (KeyboardInterrupt), the second may arrive a moment later, inside this
    cleanup (suspected, not confirmed, behind a rare exit status 1 in CI): then the cleanup runs
    once more (``destroy_node`` and ``try_shutdown`` may be called twice), so one SIGINT still
    stops the node with status 0.
    """
    for attempt in range(2):
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
            return
        except KeyboardInterrupt:
            if attempt:
                raise


def exit_process(code: int) -> NoReturn:
    """End a node's process with status ``code`` once :func:`run` has returned, skipping Python's teardown.

    By then the node is destroyed (its workers joined) and rclpy is shut down; what is left is
    the interpreter's finalisation of torch, scipy and rclpy's modules, which took 0.5-0.6 s of
    every SIGINT (a bare ``import torch, scipy.stats, rclpy`` process: 0.52-0.62 s to exit; an
    idle predictor 0.77-0.87 s, and 0.034-0.067 s without it). Python's and C's output buffers
    are flushed first, so no log line is lost. A SIGINT from here on is ignored: the node is
    already down, and a late one (see :func:`_shut_down`) must not turn its status 0 into 1.
    """
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread: nothing delivers SIGINT here
        pass
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):  # closed or missing stream: nothing to flush
            pass
    try:
        ctypes.CDLL(None).fflush(None)  # every C stdio stream (rcutils' console output)
    except (OSError, AttributeError):
        pass
    os._exit(code)


def run_process(main: Callable[[], int]) -> NoReturn:
    """Run a node's ``main`` (which calls :func:`run`) as the whole process and exit with its status.

    Exits through :func:`exit_process`. A KeyboardInterrupt that lands after :func:`run`'s own
    handlers (a late SIGINT) counts as the SIGINT it is: status 0.
    """
    try:
        code = main()
    except KeyboardInterrupt:
        code = 0
    exit_process(code)
