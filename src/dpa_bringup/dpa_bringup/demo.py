"""`dpa demo`: the sim free-running with random actions, one task switch by service.

It starts sim_node as its own process on an isolated ROS domain, watches its topics from an
in-process client, calls /dpa_sim/set_task/<task> once, and prints what happened.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dpa_bringup.graph_client import GraphClient
from dpa_bringup.node_process import NodeProcess, pick_domain_id, ros_args
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step
from dpa_msgs_py.event_codec import decode_events, episode_from_event


@dataclass
class DemoConfig:
    num_envs: int = 4
    autostep_hz: float = 100.0
    max_episode_steps: int = 100  # short episodes, so some finish within the demo
    batches_per_task: int = 300
    first_task: str = "vanilla"
    second_task: str = "bigleg"
    seed: int = 0
    timeout_s: float = 60.0


def _say(text: str) -> None:
    print(f"[dpa demo] {text}", flush=True)


def run_demo(cfg: DemoConfig = DemoConfig()) -> int:
    domain = pick_domain_id()
    params = {
        "num_envs": cfg.num_envs,
        "autostep_hz": cfg.autostep_hz,
        "idle_action": "random",
        "max_episode_steps": cfg.max_episode_steps,
        "seed": cfg.seed,
        "tasks": [cfg.first_task, cfg.second_task],
        "initial_task": cfg.first_task,
    }
    sim = NodeProcess(contract.SIM_NODE.module, domain, ros_args(params), name=contract.SIM_NODE.executable)
    _say(f"sim_node started (pid {sim.proc.pid}) on ROS domain {domain}, log {sim.log_path}")
    client = GraphClient("dpa_demo", domain_id=domain)
    try:
        tasks = client.collect(contract.TASK, lambda m: m.data)
        steps = client.collect(contract.STEP, decode_step)
        episodes = client.collect(
            contract.EPISODE, lambda m: [episode_from_event(e) for e in decode_events(m)]
        )

        def batches_on(task: str) -> int:
            return sum(1 for b in list(steps) if b.task == task)

        def wait(pred, what):
            deadline = time.monotonic() + cfg.timeout_s
            while not pred():
                if not sim.alive():
                    raise RuntimeError(f"sim_node died:\n{sim.log_tail()}")
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no {what} within {cfg.timeout_s:.0f} s; sim log:\n{sim.log_tail()}")
                time.sleep(0.05)

        wait(
            lambda: batches_on(cfg.first_task) >= cfg.batches_per_task,
            f"{cfg.batches_per_task} batches on {cfg.first_task}",
        )
        _say(
            f"/dpa/task = {tasks[-1]!r}; {batches_on(cfg.first_task)} step batches of {cfg.num_envs} "
            "envs received"
        )
        reply = client.call_trigger(contract.set_task_service(cfg.second_task))
        _say(
            f"called {contract.set_task_service(cfg.second_task)}: success={reply.success}, {reply.message!r}"
        )
        wait(
            lambda: batches_on(cfg.second_task) >= cfg.batches_per_task,
            f"{cfg.batches_per_task} batches on {cfg.second_task}",
        )
        _say(
            f"/dpa/task = {tasks[-1]!r}; {batches_on(cfg.second_task)} step batches received since the switch"
        )

        finished = [e for group in list(episodes) for e in group]
        _say("summary per task (random actions):")
        for task in (cfg.first_task, cfg.second_task):
            task_batches = [b for b in list(steps) if b.task == task and not b.is_reset]
            rewards = np.concatenate([b.reward for b in task_batches])
            flips = int(sum(b.flipped.sum() for b in task_batches))
            eps = [e for e in finished if e.task == task]
            mean_return = f"{np.mean([e.episode_return for e in eps]):.1f}" if eps else "n/a"
            _say(
                f"  {task:>8}: {rewards.size} env-steps, mean reward {rewards.mean():+.3f}, "
                f"{flips} flip steps, {len(eps)} episodes finished (mean return {mean_return})"
            )
        _say(f"task sequence seen on /dpa/task: {list(tasks)}")
        return 0
    finally:
        client.close()
        code = sim.stop()
        _say(f"sim_node stopped (exit code {code})")
