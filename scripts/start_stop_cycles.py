"""Start and stop DPA's nodes in a loop, counting crashes at shutdown (not run by CI).

    python scripts/start_stop_cycles.py --cycles 300 --out /tmp/cycles

Each cycle starts one node as `dpa up` does (a process of its own on a ROS domain of its
own, PYTHONFAULTHANDLER=1, so a SIGSEGV leaves the Python stack of every thread in its
log), waits until it is up (its first log line) plus a random 0-1 s, sends SIGINT (what
`dpa up` and Ctrl-C send) and waits for its exit. `--pair` cycles start the sim and the
learner together, so the stop falls in the middle of lockstep traffic. A clean exit is 0;
anything else counts as a crash, and its log is kept in OUT. The tally goes to
OUT/cycles.json and stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import time
from collections import Counter
from pathlib import Path

from dpa_bringup.node_process import DOMAIN_ID_RANGE, NodeProcess, ros_args
from dpa_msgs_py import contract

NODES = {
    "sim": contract.SIM_NODE,
    "learner": contract.LEARNER_NODE,
    "detector": contract.DETECTOR_NODE,
    "evaluator": contract.EVALUATOR_NODE,
    "recorder": contract.RECORDER_NODE,
}


def _params(name: str, work: Path) -> dict:
    """Small settings that start fast; every output under `work`."""
    return {
        "sim": {"num_envs": 4},
        "learner": {"out_dir": str(work / "learner"), "ppo.num_steps": 16, "ppo.num_minibatches": 2},
        "detector": {"methods": ["reward"]},
        "evaluator": {"out_dir": str(work / "evaluator"), "eval_episodes": 1},
        "recorder": {"out_dir": str(work / "bag")},
    }[name]


def _wait_up(node: NodeProcess, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while node.alive() and time.monotonic() < deadline and not node.log_path.read_bytes().strip():
        time.sleep(0.05)


def cycle(names: list[str], domain: int, work: Path, rng: random.Random) -> dict[str, int]:
    """One start/stop of the nodes `names` together; their exit codes."""
    os.environ["PYTHONFAULTHANDLER"] = "1"  # the children inherit it
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    nodes = [
        NodeProcess(NODES[n].module, domain, ros_args(_params(n, work)), work / "logs", NODES[n].executable)
        for n in names
    ]
    for node in nodes:
        _wait_up(node)
    time.sleep(rng.uniform(0.0, 1.0))
    return {name: node.stop(timeout=20.0) for name, node in zip(names, nodes)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cycles", type=int, default=300, help="start/stop cycles per node (and of the pair)"
    )
    parser.add_argument("--nodes", nargs="+", default=list(NODES), choices=list(NODES))
    parser.add_argument(
        "--pair", action=argparse.BooleanOptionalAction, default=True, help="also sim + learner"
    )
    parser.add_argument("--out", type=Path, default=Path("runs/cycles"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    groups = [[n] for n in args.nodes] + ([["sim", "learner"]] if args.pair else [])
    tally: dict[str, Counter] = {}
    crashes = []
    t0 = time.monotonic()
    for group in groups:
        label = "+".join(group)
        tally[label] = Counter()
        for k in range(args.cycles):
            domain = DOMAIN_ID_RANGE[(k * 7 + len(label)) % len(DOMAIN_ID_RANGE)]
            work = args.out / "work"
            codes = cycle(group, domain, work, rng)
            for name, code in codes.items():
                tally[label][str(code)] += 1
                if code != 0:
                    kept = args.out / "crashes" / f"{label}-{k:04d}"
                    shutil.copytree(work / "logs", kept, dirs_exist_ok=True)
                    crashes.append(
                        {"group": label, "cycle": k, "node": name, "exit": code, "logs": str(kept)}
                    )
        print(f"{label}: {args.cycles} cycles, exit codes {dict(tally[label])}", flush=True)
    summary = {
        "cycles_per_group": args.cycles,
        "exit_codes": {g: dict(c) for g, c in tally.items()},
        "crashes": crashes,
        "seconds": round(time.monotonic() - t0),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "cycles.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"{len(crashes)} crash(es); {args.out / 'cycles.json'}")
    return 1 if crashes else 0


if __name__ == "__main__":
    raise SystemExit(main())
