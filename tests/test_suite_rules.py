"""The suite's own rules, each checked on a small pytest run of its own: a test that starts a
node or a `dpa` command says so by a marker (or `make test-fast` would run it), and a node
that ignores SIGINT fails the test that started it."""

import os
import subprocess
import sys

import pytest

UNMARKED = """
import subprocess, sys
import pytest

def test_a_dpa_command():
    subprocess.run(["dpa", "up"])

def test_a_node():
    subprocess.run([sys.executable, "-m", "no_such_node"])

def test_dpa_help():
    assert subprocess.run(["dpa", "--help"], capture_output=True).returncode == 0

@pytest.mark.nodes
def test_a_marked_node():
    assert subprocess.run([sys.executable, "-m", "no_such_node"], capture_output=True).returncode == 1
"""

# A "node" that takes SIGINT for nothing, as one whose signal was lost would.
IGNORES_SIGINT = """
import signal, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})  # NodeProcess blocks them
print("ignoring SIGINT", flush=True)
time.sleep(600)
"""

STARTS_IT = """
import time
import tests.conftest
from tests.conftest import domain_id, start_node  # the fixtures under test

tests.conftest.STOP_TIMEOUT_S = 2.0  # it never stops: no need to wait the suite's time for that

def test_it(start_node):
    node = start_node("ignores_sigint")
    deadline = time.monotonic() + 60
    while "ignoring SIGINT" not in node.log_tail():
        assert node.alive() and time.monotonic() < deadline, node.log_tail()
        time.sleep(0.05)
"""


def pytest_run(folder, repo_root, env: dict | None = None) -> subprocess.CompletedProcess:
    """pytest on the test files in `folder`, with the repository's root conftest.py (`-p
    conftest`: the folder lies outside the repository) and none of this run's xdist settings."""
    base = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", "-p", "conftest",
         str(folder)],
        cwd=repo_root, env=base | (env or {}), capture_output=True, text=True, timeout=240,
    )  # fmt: skip


def test_an_unmarked_test_that_starts_a_node_or_a_dpa_command_fails_asking_for_a_marker(tmp_path, repo_root):
    (tmp_path / "test_probe.py").write_text(UNMARKED)
    result = pytest_run(tmp_path, repo_root)
    assert "2 failed, 2 passed" in result.stdout, result.stdout + result.stderr
    assert "this test runs ['dpa', 'up']: mark it `@pytest.mark.nodes`" in result.stdout
    assert "'-m', 'no_such_node']: mark it" in result.stdout  # and never started it


@pytest.mark.nodes
def test_a_node_that_ignores_sigint_fails_the_test_that_started_it(tmp_path, repo_root):
    (tmp_path / "ignores_sigint.py").write_text(IGNORES_SIGINT)
    (tmp_path / "test_probe.py").write_text(STARTS_IT)
    path = os.pathsep.join(p for p in (str(tmp_path), os.environ.get("PYTHONPATH", "")) if p)
    result = pytest_run(tmp_path, repo_root, {"PYTHONPATH": path})
    assert result.returncode == 1 and "1 passed, 1 error" in result.stdout, result.stdout + result.stderr
    assert "ERROR at teardown of test_it" in result.stdout
    said = "ignores_sigint ignored SIGINT or hung in its shutdown: still running 2 s after it, it was killed"
    assert said in result.stdout
