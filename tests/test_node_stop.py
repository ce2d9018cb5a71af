"""Ctrl-C (SIGINT) and SIGTERM stop a node cleanly, exit 0, even while nothing arrives.

The nodes install none of rclpy's signal handlers (see dpa_runtime.node_main): the signal
is only noted, and the main thread must wake from its waits to see the note. A
learner with no sim is the hardest case: its lockstep wait would never end on its own."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from contextlib import contextmanager, nullcontext

import pytest

from dpa_recorder.bag_writer import completed_splits

LEARNER = "dpa_learner.learner_node"
SIM = "dpa_sim.sim_node"
FREE_RUNNING = {"autostep_hz": 50.0, "num_envs": 2}
STOP_S = 10.0  # from the SIGINT to the exit, on a busy machine


def wait_for_log(node, text: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in node.log_tail(50):
        assert node.alive() and time.monotonic() < deadline, f"no {text!r}; log:\n{node.log_tail()}"
        time.sleep(0.1)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_learner_waiting_for_a_sim_that_never_comes_stops_on_the_signal(start_node, tmp_path, signum):
    learner = start_node(LEARNER, {"out_dir": str(tmp_path / "learner")})
    wait_for_log(learner, "waiting for")
    time.sleep(0.5)  # deep in its wait now
    learner.proc.send_signal(signum)
    assert learner.proc.wait(15) == 0, learner.log_tail()


def test_a_stop_during_the_imports_waits_for_the_node_and_is_clean(start_node, tmp_path):
    """NodeProcess starts a node with the stop signals blocked until its handler is set."""
    learner = start_node(LEARNER, {"out_dir": str(tmp_path / "learner")})
    time.sleep(0.3)  # torch is still being imported
    learner.proc.send_signal(signal.SIGINT)
    assert learner.proc.wait(60) == 0, learner.log_tail()
    assert "Traceback" not in learner.log_tail(100)


@contextmanager
def sigint_ignored():
    """While a script's background job would be started: SIGINT ignored, which the child inherits."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


@pytest.mark.slow
def test_one_sigint_at_any_moment_of_the_start_up_stops_the_node(start_node):
    """A free-running sim, started again and again, each time sent one SIGINT at another
    moment of its start-up (its imports, rclpy's init, the node's construction, the hand-over
    to spinning, its first steps): each stops within STOP_S, exit 0. Every other start inherits
    an ignored SIGINT, as a script's background job does; NodeProcess's blocked start keeps the
    signal pending, ignored or not, until the node's handler takes it."""
    timed = start_node(SIM, FREE_RUNNING, name="sim_timed")
    t0 = time.monotonic()
    wait_for_log(timed, "free-running")
    up_s = time.monotonic() - t0
    timed.proc.send_signal(signal.SIGINT)
    assert timed.proc.wait(STOP_S) == 0, timed.log_tail()
    starts = 12
    rng = random.Random()
    for k in range(starts):
        moment = (k + rng.random()) / starts * 1.5 * up_s  # spread over the start-up and a bit beyond
        with sigint_ignored() if k % 2 else nullcontext():
            sim = start_node(SIM, FREE_RUNNING, name=f"sim_{k}")
        time.sleep(moment)  # the moment under test
        sim.proc.send_signal(signal.SIGINT)
        try:
            code = sim.proc.wait(STOP_S)
        except subprocess.TimeoutExpired:
            code = None
        assert code == 0, (
            f"start {k}: SIGINT {moment:.2f} s in (up in {up_s:.2f} s), exit {code}:\n{sim.log_tail()}"
        )
        assert "Traceback" not in sim.log_tail(100)


def _catches_sigint(pid: int) -> bool:
    """Whether the process has a SIGINT handler of its own (SigCgt in /proc/PID/status)."""
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    return False


def _maps(pid: int, library: str) -> bool:
    return library in open(f"/proc/{pid}/maps").read()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("package", "node", "library"),
    [("dpa_sim", "sim_node", "mujoco"), ("dpa_learner", "learner_node", "libtorch")],
)
def test_a_console_script_started_with_sigint_ignored_takes_sigint_before_its_imports(
    repo_root, domain_id, tmp_path, package, node, library
):
    """What `ros2 run dpa_sim sim_node &` from a script starts: no NodeProcess, SIGINT inherited
    as ignored. The console script takes the stop signals before the node's heavy imports
    (dpa_runtime.node_start): its handler is there before MuJoCo or torch is loaded, and one
    SIGINT at a moment from then on (in the imports, the start-up, while it runs) stops it,
    exit 0. Before the handler only Python's start-up and the console script's own look-up of
    its entry point run, which no code of a package can reach."""
    from dpa_bringup.node_process import isolated_env, ros_args

    script = repo_root / "install" / package / "lib" / package / node
    assert script.exists(), "build the workspace first (make build)"
    params = FREE_RUNNING if node == "sim_node" else {"out_dir": str(tmp_path / "learner")}
    for k, after in enumerate([0.0, 0.2, 0.5, 1.0, 2.0]):  # s after the handler is in place
        with sigint_ignored():
            proc = subprocess.Popen(
                [str(script), *ros_args(params)],
                env=isolated_env(domain_id),
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
        deadline = time.monotonic() + 60
        while True:
            # the library first: once it is loaded, the handler must be in place already
            loaded = _maps(proc.pid, library)
            if _catches_sigint(proc.pid):
                break
            assert not loaded, f"{library} was loaded before the SIGINT handler"
            assert proc.poll() is None and time.monotonic() < deadline, "no SIGINT handler came"
            time.sleep(0.002)
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(STOP_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = "none: it ran on"
        err = proc.stderr.read()
        assert code == 0, f"start {k}: SIGINT {after:.2f} s after its handler, exit {code}:\n{err[-2000:]}"
        assert "Traceback" not in err, err


def test_a_deferred_stop_is_noted_first_and_raises_on_the_second_signal(tmp_path):
    """take_sigint(defer=True): the first signal lets the code run on; the second raises."""
    script = (
        "import os, signal\n"
        "from dpa_runtime.sigint import stop_requested, take_sigint\n"
        "take_sigint(defer=True)\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "print('noted', stop_requested(), flush=True)\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    print('not raised')\n"
        "except KeyboardInterrupt as stop:\n"
        "    print('raised', stop)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["noted True", "raised SIGINT"]


def _ended(pid: int) -> bool:
    """Whether a process that is not our child has exited (gone, or a zombie its new parent
    has not reaped yet)."""
    try:
        stat = open(f"/proc/{pid}/stat").read()
    except FileNotFoundError:
        return True
    return stat.rsplit(")", 1)[1].split()[0] in ("Z", "X")


def test_nodes_whose_starter_is_killed_stop_cleanly_and_close_their_bag(domain_id, tmp_path):
    """A `dpa up` (or a test) killed by SIGKILL cannot stop its nodes: they see their parent
    is gone and stop as on Ctrl-C, the recorder closing its bag."""
    out = tmp_path / "bag"
    starter = (
        "import sys, time\n"
        "from dpa_bringup.node_process import NodeProcess, ros_args\n"
        f"sim = NodeProcess('dpa_sim.sim_node', {domain_id},"
        f" ros_args({{'autostep_hz': 50.0, 'num_envs': 2}}), {str(tmp_path)!r})\n"
        f"rec = NodeProcess('dpa_recorder.recorder_node', {domain_id},"
        f" ros_args({{'out_dir': {str(out)!r}, 'discovery_period_s': 0.2}}), {str(tmp_path)!r})\n"
        "print(sim.proc.pid, rec.proc.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", starter], stdout=subprocess.PIPE, text=True)
    pids = [int(pid) for pid in parent.stdout.readline().split()]
    try:
        deadline = time.monotonic() + 60
        rec_log = tmp_path / "recorder_node.log"
        while not list(out.glob("split_*")):  # a split is opened with its first message
            assert time.monotonic() < deadline, f"the recorder recorded nothing:\n{rec_log.read_text()}"
            time.sleep(0.2)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 30
        while not all(_ended(pid) for pid in pids):
            assert time.monotonic() < deadline, "a node outlived the process that started it"
            time.sleep(0.2)
    finally:
        for pid in pids:
            if not _ended(pid):
                os.kill(pid, signal.SIGKILL)
    for log in ("sim_node.log", "recorder_node.log"):
        text = (tmp_path / log).read_text(errors="replace")
        assert f"the process that started this one ({parent.pid}) is gone: stopping" in text, text
        assert "Traceback" not in text, text
    assert f"closed {out}: 1 split(s)" in rec_log.read_text()
    (split,) = completed_splits(out)
    assert (split / "metadata.yaml").exists()
