"""Start DPA nodes as processes on an isolated ROS domain, and stop them cleanly.

Isolation: each run picks its own ROS_DOMAIN_ID and keeps discovery on localhost, so
parallel runs (tests, sweeps, a colleague's demo) never see each other's topics.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from dpa_runtime.sigint import PARENT_PID_ENV

STOP_SIGNALS = {signal.SIGINT, signal.SIGTERM}
DOMAIN_ID_RANGE = range(1, 102)  # 1..101: valid for every RMW, and clear of the default 0
DOMAIN_IDS_ENV = "DPA_DOMAIN_IDS"


def usable_domain_ids(env: Mapping[str, str] | None = None) -> range:
    """The domain ids runs and tests pick from: 1..101, or FIRST-LAST from $DPA_DOMAIN_IDS
    (a machine shared with other ROS work that keeps to the other domains)."""
    text = (os.environ if env is None else env).get(DOMAIN_IDS_ENV, "").strip()
    if not text:
        return DOMAIN_ID_RANGE
    try:
        first, last = (int(v) for v in text.split("-"))
    except ValueError:
        raise ValueError(f"{DOMAIN_IDS_ENV}={text!r}: expected FIRST-LAST, e.g. 1-50") from None
    if not DOMAIN_ID_RANGE.start <= first <= last < DOMAIN_ID_RANGE.stop:
        raise ValueError(f"{DOMAIN_IDS_ENV}={text!r}: expected 1 <= FIRST <= LAST <= 101")
    return range(first, last + 1)


def pick_domain_id(salt: int = 0) -> int:
    """A usable domain id that differs between concurrent processes."""
    ids = usable_domain_ids()
    return ids[(os.getpid() * 7 + salt + int(time.time())) % len(ids)]


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


def ros_args(params: Mapping[str, Any] | None = None, params_file: str | Path | None = None) -> list[str]:
    """`--ros-args` for a parameter file and single overrides (`-p name:=value`)."""
    args = ["--ros-args"]
    if params_file:
        args += ["--params-file", str(params_file)]
    for name, value in (params or {}).items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, (list, tuple)):
            text = "[" + ",".join(f"'{v}'" if isinstance(v, str) else str(v) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{name}:={text}"]
    return args


class NodeProcess:
    """One node as a child process (`python -m module --ros-args ...`), its log in a file.

    The module must take the stop signals with `dpa_runtime.sigint.take_sigint` (every DPA
    node does, in `run_node`): it starts with them blocked (see below). It stops cleanly by
    itself when this process is gone (`PARENT_PID_ENV`)."""

    def __init__(
        self,
        module: str,
        domain_id: int,
        args: list[str],
        log_dir: str | Path | None = None,
        name: str = "",
        append_log: bool = False,
    ) -> None:
        """`append_log`: a node started again writes on after its earlier log."""
        self.name = name or module.rsplit(".", 1)[-1]
        self.killed_on_stop = False  # stop() had to SIGKILL it: it ignored SIGINT or hung in its shutdown
        log_dir = Path(log_dir or tempfile.mkdtemp(prefix="dpa-logs-"))
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f"{self.name}.log"
        self._log = open(self.log_path, "ab" if append_log else "wb")
        # The child starts with the stop signals blocked (a signal mask is inherited) and its
        # `take_sigint` unblocks them once its handler is set: a stop that comes during its
        # imports (torch's take seconds) waits for the node's clean stop, instead of raising
        # KeyboardInterrupt inside an extension module's init (seen: SIGABRT in torch's), or
        # of being lost where this process ignores SIGINT (a blocked signal stays pending).
        unblocked = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", module, *args],
                # the node stops by itself should this process end without stopping it
                env={**isolated_env(domain_id), PARENT_PID_ENV: str(os.getpid())},
                stdout=self._log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
            )
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, unblocked)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_tail(self, lines: int = 20) -> str:
        if not self._log.closed:
            self._log.flush()
        text = self.log_path.read_text(errors="replace").splitlines()
        return "\n".join(text[-lines:])

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT (the node's clean shutdown), then SIGKILL if it does not exit in time
        (`killed_on_stop` then says so); its exit code."""
        if self.alive():
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.killed_on_stop = True
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
