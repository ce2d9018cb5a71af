"""sim_node for real: a process on its own domain, driven over DDS topics and services."""

from __future__ import annotations

import signal
import subprocess
import threading

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from dpa_bringup.node_process import isolated_env
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_action, encode_table
from dpa_msgs_py.event_codec import decode_events, episode_from_event
from dpa_msgs_py.records import ActionBatch

SIM = "dpa_sim.sim_node"
WAIT = 20.0


def latest_diagnostics(diags) -> dict[str, str]:
    """The values of the sim's latest /diagnostics status ({} before the first)."""
    for msg in reversed(list(diags)):
        for ev in decode_events(msg):
            if ev.name == contract.SIM_NODE.name:
                return ev.values
    return {}


def diagnostics_values(client, diags, key_values: dict[str, str]) -> dict[str, str]:
    """Wait until the sim's /diagnostics status shows the given values; return them all."""
    client.wait_for(
        lambda: all(latest_diagnostics(diags).get(k) == v for k, v in key_values.items()),
        WAIT,
        f"diagnostics {key_values}",
    )
    return latest_diagnostics(diags)


def test_lockstep_rejects_bad_actions_and_keeps_running(start_node, client):
    start_node(SIM, {"num_envs": 3, "diagnostics_period_s": 0.2})
    steps = client.collect(contract.STEP, decode_step)
    diags = client.collect(contract.DIAGNOSTICS)
    actions = client.publisher(contract.ACTION)
    client.wait_for(lambda: steps, WAIT, "the latched first step batch")
    first = steps[-1]
    assert first.is_reset and first.num_envs == 3 and first.task == "vanilla" and len(first.obs_names) == 17

    def turned_away() -> int:  # the action batches the sim has rejected or found stale so far
        values = latest_diagnostics(diags)
        return int(values.get("rejected_actions", 0)) + int(values.get("stale_actions", 0))

    def send_and_expect_next(batch, expect_next=True):
        count, before = len(steps), turned_away()
        actions.publish(batch)
        if expect_next:
            client.wait_for(lambda: len(steps) > count, WAIT, "the next step batch")
            return steps[-1]
        client.wait_for(lambda: turned_away() > before, WAIT, "the sim's count of the bad batch")
        assert len(steps) == count, "the sim stepped on a bad action"

    rng = np.random.default_rng(0)
    for k in range(5):
        nxt = send_and_expect_next(encode_action(ActionBatch(steps[-1].step_id, rng.uniform(-1, 1, (3, 6)))))
        assert nxt.step_id == first.step_id + k + 1 and not nxt.is_reset
    current = steps[-1]

    send_and_expect_next(encode_action(ActionBatch(current.step_id, np.zeros((2, 6)))), expect_next=False)
    nan = np.zeros((3, 6))
    nan[1, 2] = np.nan
    send_and_expect_next(encode_action(ActionBatch(current.step_id, nan)), expect_next=False)
    send_and_expect_next(encode_table(("step", "oops"), np.zeros((3, 2))), expect_next=False)
    send_and_expect_next(encode_action(ActionBatch(current.step_id - 1, np.zeros((3, 6)))), expect_next=False)
    values = diagnostics_values(client, diags, {"rejected_actions": "3", "stale_actions": "1"})
    assert "action" in values["last_rejection"]
    assert values["env_steps"] == "15"

    nxt = send_and_expect_next(encode_action(ActionBatch(current.step_id, np.zeros((3, 6)))))
    assert nxt.step_id == current.step_id + 1


def test_task_service_switches_body_and_latched_task_topic(start_node, client):
    start_node(SIM, {"num_envs": 2})
    tasks = client.collect(contract.TASK, lambda m: m.data)
    steps = client.collect(contract.STEP, decode_step)
    client.wait_for(lambda: tasks == ["vanilla"] and steps, WAIT, "latched task and batch")

    reply = client.call_trigger(contract.set_task_service("bigleg"))
    assert reply.success and "vanilla -> bigleg" in reply.message
    client.wait_for(lambda: tasks[-1:] == ["bigleg"] and steps[-1].task == "bigleg", WAIT, "the switch")
    assert steps[-1].is_reset

    late = client.collect(contract.TASK, lambda m: m.data)  # a late joiner sees the current task
    client.wait_for(lambda: late == ["bigleg"], WAIT, "latched task for a late subscriber")

    again = client.call_trigger(contract.set_task_service("bigleg"))
    assert again.success and "already on bigleg" in again.message
    reset = client.call_trigger(contract.SIM_RESET_SERVICE)
    assert reset.success and "reset 2 envs on bigleg" in reset.message
    with pytest.raises(TimeoutError, match="not available"):
        client.call_trigger("/dpa_sim/set_task/nope", timeout=1.0)


def test_free_running_publishes_episodes_and_follows_the_schedule(start_node, client):
    start_node(
        SIM,
        {
            "num_envs": 2,
            "autostep_hz": 200.0,
            "idle_action": "random",
            "max_episode_steps": 5,
            "switch_every": 100,
        },
    )
    tasks = client.collect(contract.TASK, lambda m: m.data)
    episodes = client.collect(contract.EPISODE, lambda m: [episode_from_event(e) for e in decode_events(m)])
    client.wait_for(lambda: len(tasks) >= 3, WAIT, "two scheduled switches")
    seen = list(tasks)  # the first is the latched current task, then every switch
    assert set(seen) == {"vanilla", "bigleg"} and all(a != b for a, b in zip(seen, seen[1:]))
    finished = [e for group in list(episodes) for e in group]
    assert any(e.length == 5 and not e.terminated for e in finished)
    assert {e.task for e in finished} >= {"vanilla", "bigleg"}


def test_free_running_follows_explicit_blocks_through_three_bodies(start_node, client, repo_root):
    """`blocks` as a ROS string list: vanilla -> bigfoot -> bigleg -> vanilla ..., not the
    order of `tasks`."""
    start_node(
        SIM,
        {
            "num_envs": 2,
            "autostep_hz": 200.0,
            "tasks": ["vanilla", "bigleg", "bigfoot"],
            "morphology_file": str(repo_root / "config" / "morphologies.yaml"),
            "blocks": ["vanilla:40", "bigfoot:20", "bigleg:20"],
        },
    )
    tasks = client.collect(contract.TASK, lambda m: m.data)
    client.wait_for(lambda: len(tasks) >= 5, WAIT, "four scheduled switches")
    seen = list(tasks)  # from the latched task on, every switch
    following = {"vanilla": "bigfoot", "bigfoot": "bigleg", "bigleg": "vanilla"}
    assert all(following[a] == b for a, b in zip(seen, seen[1:])), seen


def test_console_script_with_the_shipped_params_file(repo_root, domain_id, client):
    """What `ros2 run dpa_sim sim_node --ros-args --params-file config/sim.yaml` runs."""
    script = repo_root / "install" / "dpa_sim" / "lib" / "dpa_sim" / "sim_node"
    assert script.exists(), "build the workspace first (make build)"
    steps = client.collect(contract.STEP, decode_step)
    proc = subprocess.Popen(
        [
            str(script),
            "--ros-args",
            "--params-file",
            str(repo_root / "config" / "sim.yaml"),
            "-p",
            "num_envs:=4",
        ],
        env=isolated_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        client.wait_for(lambda: steps, WAIT, "a step batch from the console script")
        assert steps[-1].num_envs == 4
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0


def test_console_script_runs_another_robot_and_switches_its_bodies(repo_root, domain_id, client):
    """`ros2 run dpa_sim sim_node --ros-args -p robot:=hopper -p "tasks:=[vanilla,bigthigh]"`."""
    script = repo_root / "install" / "dpa_sim" / "lib" / "dpa_sim" / "sim_node"
    steps = client.collect(contract.STEP, decode_step)
    args = ["-p", "robot:=hopper", "-p", "tasks:=[vanilla,bigthigh]", "-p", "num_envs:=3"]
    proc = subprocess.Popen(
        [str(script), "--ros-args", *args],
        env=isolated_env(domain_id),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        # its batches; in one CI run a cheetah's batch of another test's sim came too (a domain
        # shared by two test workers, not yet found)
        hoppers = lambda: [b for b in steps if b.num_envs == 3]  # noqa: E731
        client.wait_for(hoppers, WAIT, "a step batch of hoppers")
        first = hoppers()[-1]
        assert first.obs.shape == (3, 11) and first.action_names == ("thigh_joint", "leg_joint", "foot_joint")
        reply = client.call_trigger(contract.set_task_service("bigthigh"))
        assert reply.success and "vanilla -> bigthigh" in reply.message
        client.wait_for(lambda: steps[-1].task == "bigthigh", WAIT, "the switch to the big thigh")
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10) == 0


@pytest.mark.parametrize(
    "args,match",
    [
        (["-p", "robot:=hopper"], "unknown task/morphology ['bigleg'] of robot hopper; known: ['bigthigh'"),
        (
            ["-p", "robot:=spider"],
            "unknown robot 'spider'; known: ['ant', 'halfcheetah', 'hopper', 'walker2d']",
        ),
        (["-p", "initial_task:=nope"], "initial_task 'nope' is not one of"),
        (["-p", "tasks:=[vanilla,bogus]"], "unknown task/morphology"),
        (["-p", "num_envs:=0"], "num_envs must be >= 1"),
    ],
)
def test_bad_configuration_exits_with_a_clear_reason(refuses_configuration, args, match):
    refuses_configuration(SIM, args, match)


def test_killed_sim_comes_back_and_serves_again(start_node, client):
    sim = start_node(SIM, {"num_envs": 2})
    steps = client.collect(contract.STEP, decode_step)
    client.wait_for(lambda: steps, WAIT, "first batch")
    client.publisher(contract.ACTION).publish(encode_action(ActionBatch(steps[-1].step_id, np.zeros((2, 6)))))
    client.wait_for(lambda: len(steps) >= 2, WAIT, "second batch")
    sim.proc.kill()
    sim.proc.wait()
    count = len(steps)
    start_node(SIM, {"num_envs": 2}, name="sim_node_again")
    client.wait_for(lambda: len(steps) > count and steps[-1].is_reset, WAIT, "the restarted sim's batch")
    assert steps[-1].step_id == 0


def test_sim_node_in_process_with_its_own_context(domain_id, client):
    from dpa_sim.sim_node import SimNode

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = SimNode(context=context, parameter_overrides=[rclpy.parameter.Parameter("num_envs", value=5)])
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        steps = client.collect(contract.STEP, decode_step)
        client.wait_for(lambda: steps, WAIT, "a batch from the in-process node")
        assert steps[-1].num_envs == 5
        reply = client.call_trigger(contract.set_task_service("bigleg"))
        assert reply.success and node.session.task == "bigleg"
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        thread.join(5)
