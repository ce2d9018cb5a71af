"""Start and stop DPA's nodes in a loop, counting crashes at shutdown (not run by CI).

    python scripts/start_stop_cycles.py --cycles 300 --out /tmp/cycles

Each cycle starts one node as `dpa up` does (a process of its own on a ROS domain of its
own, PYTHONFAULTHANDLER=1, so a SIGSEGV leaves the Python stack of every thread in its
log), waits until it is up (its first log line) plus a random 0.5-1.5 s, sends SIGINT (what
`dpa up` and Ctrl-C send) and waits for its exit. `--pair` cycles start the sim and the
learner together, so the stop falls in the middle of lockstep traffic; `--together` cycles
start all the nodes, in `dpa up`'s order, and stop them as it does (the last started first),
which is one start/stop of each node per cycle. Run it with `ulimit -c unlimited` to get a
core dump of a crash for gdb. A clean exit is 0; anything else
counts as a crash, and its log is kept in OUT. The tally goes to OUT/cycles.json (rewritten
every 10 cycles) and stdout.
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
from dpa_runtime.sigint import take_sigint

NODES = {  # in the order `dpa up` starts them (and stops them in reverse)
    "recorder": contract.RECORDER_NODE,
    "detector": contract.DETECTOR_NODE,
    "evaluator": contract.EVALUATOR_NODE,
    "learner": contract.LEARNER_NODE,
    "sim": contract.SIM_NODE,
}
LOCKSTEP = ("learner", "sim")  # started last: their lockstep runs flat out until stopped


STOP_TIMEOUT_S = 60.0  # generous: under load a node's interpreter teardown alone can take seconds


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
    nodes: list[NodeProcess] = []
    try:
        # The lockstep pair starts once the others are up, so that the machine's time goes
        # to starts and stops, not to a lockstep running while the others still import.
        for batch in ([n for n in names if n not in LOCKSTEP], [n for n in names if n in LOCKSTEP]):
            started = [
                NodeProcess(
                    NODES[n].module, domain, ros_args(_params(n, work)), work / "logs", NODES[n].executable
                )
                for n in batch
            ]
            nodes += started
            for node in started:
                _wait_up(node)
        time.sleep(rng.uniform(0.5, 1.5))  # traffic flows: steps, actions, the first policy
        # A node that has not exited STOP_TIMEOUT_S after SIGINT is killed and counts as a crash.
        return {n: node.stop(timeout=STOP_TIMEOUT_S) for n, node in reversed(list(zip(names, nodes)))}
    finally:
        for node in nodes:  # interrupted (Ctrl-C, SIGTERM): leave no node behind
            node.stop(timeout=STOP_TIMEOUT_S)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--cycles", type=int, default=300, help="start/stop cycles per node (and of the pair)"
    )
    parser.add_argument("--nodes", nargs="+", default=list(NODES), choices=list(NODES))
    parser.add_argument(
        "--pair", action=argparse.BooleanOptionalAction, default=True, help="also sim + learner"
    )
    parser.add_argument("--together", action="store_true", help="one group: all the nodes at once, as dpa up")
    parser.add_argument(
        "--domains",
        type=int,
        nargs=2,
        default=(DOMAIN_ID_RANGE.start, DOMAIN_ID_RANGE.stop - 1),
        metavar=("FIRST", "LAST"),
        help="ROS domains to cycle through (two runs side by side need ranges of their own)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/cycles"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    take_sigint()  # SIGTERM too ends in the `finally` that stops the nodes
    rng = random.Random(args.seed)
    if args.together:
        groups = [args.nodes]
    else:
        groups = [[n] for n in args.nodes] + ([["sim", "learner"]] if args.pair else [])
    tally: dict[str, Counter] = {}
    crashes: list[dict] = []
    t0 = time.monotonic()

    def write_summary() -> None:
        summary = {
            "cycles_per_group": args.cycles,
            "cycles_done": {g: sum(c.values()) // len(g.split("+")) for g, c in tally.items()},
            "exit_codes": {g: dict(c) for g, c in tally.items()},
            "crashes": crashes,
            "seconds": round(time.monotonic() - t0),
        }
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "cycles.json").write_text(json.dumps(summary, indent=2) + "\n")

    try:
        for group in groups:
            label = "+".join(group)
            tally[label] = Counter()
            for k in range(args.cycles):
                domains = range(args.domains[0], args.domains[1] + 1)
                domain = domains[(k * 7 + len(label)) % len(domains)]
                work = args.out / "work"
                codes = cycle(group, domain, work, rng)
                for name, code in codes.items():
                    tally[label][f"{name} {code}"] += 1
                    if code != 0:
                        kept = args.out / "crashes" / f"{label}-{k:04d}"
                        shutil.copytree(work / "logs", kept, dirs_exist_ok=True)
                        crashes.append(
                            {"group": label, "cycle": k, "node": name, "exit": code, "logs": str(kept)}
                        )
                if k % 10 == 9:
                    write_summary()
            print(f"{label}: {args.cycles} cycles, exits {dict(tally[label])}", flush=True)
    except KeyboardInterrupt:
        print("interrupted: the tally so far", flush=True)
        write_summary()
        return 130
    write_summary()
    print(f"{len(crashes)} crash(es); {args.out / 'cycles.json'}")
    return 1 if crashes else 0


if __name__ == "__main__":
    raise SystemExit(main())
