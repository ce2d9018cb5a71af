"""Fixtures of dpa_bringup's tests."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

HOLD = (
    "import sys, time\n"
    "from pathlib import Path\n"
    "from dpa_bringup.run_lock import hold_run_folder\n"
    "with hold_run_folder(Path(sys.argv[1])):\n"
    "    print('held', flush=True)\n"
    "    time.sleep(600)\n"
)


@pytest.fixture
def hold_elsewhere():
    """hold_elsewhere(folder): another process that holds the folder's run lock (until the
    test ends or kills it); its Popen, once it holds it."""
    holders: list[subprocess.Popen] = []

    def hold(folder):
        holder = subprocess.Popen(
            [sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True
        )
        holders.append(holder)
        assert holder.stdout.readline() == "held\n"
        return holder

    yield hold
    for holder in holders:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
