"""The commands that talk to a running graph: `dpa demo`, `dpa sim`, `dpa task`, `dpa events`."""

from __future__ import annotations

import argparse
import os

from dpa_bringup.commands import Subparsers, error


def _domain_from_env() -> int | None:
    value = os.environ.get("ROS_DOMAIN_ID")
    return int(value) if value else None


def _demo(args: argparse.Namespace) -> int:
    from dpa_bringup.demo import DemoConfig, run_demo

    return run_demo(DemoConfig(seed=args.seed))


def _sim(args: argparse.Namespace) -> int:
    from dpa_msgs_py.contract import SIM_NODE
    from dpa_sim.sim_node import main as sim_main

    return sim_main([SIM_NODE.executable, *args.ros_args])


def _task(args: argparse.Namespace) -> int:
    from dpa_bringup.graph_client import GraphClient
    from dpa_msgs_py.contract import set_task_service

    try:
        service = set_task_service(args.name)
    except ValueError as err:
        return error("task", err)
    with GraphClient("dpa_task", domain_id=_domain_from_env()) as client:
        try:
            reply = client.call_trigger(service, timeout=args.timeout)
        except TimeoutError as err:
            return error("task", err, 1)
    print(reply.message)
    return 0 if reply.success else 1


def _events(args: argparse.Namespace) -> int:
    from dpa_bringup.event_watch import watch_events

    try:
        watch_events(_domain_from_env(), count=args.count, timeout_s=args.timeout, as_json=args.json)
    except KeyboardInterrupt:
        pass
    return 0


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "demo", help="the sim alone, free-running with random actions, one task switch by service"
    )
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_demo)

    # The node's own arguments (--ros-args -p num_envs:=4 ...) are not the parser's: main() hands
    # them over untouched.
    p = sub.add_parser(
        "sim", help="run sim_node (arguments after it go to ROS, e.g. --ros-args -p num_envs:=4)"
    )
    p.set_defaults(func=_sim, takes_ros_args=True)

    p = sub.add_parser("task", help="switch the sim's task via /dpa_sim/set_task/NAME (uses ROS_DOMAIN_ID)")
    p.add_argument("name")
    p.add_argument("--timeout", type=float, default=10.0)
    p.set_defaults(func=_task)

    p = sub.add_parser(
        "events", help="print /dpa/task_change and /dpa/flip events as they come (uses ROS_DOMAIN_ID)"
    )
    p.add_argument("--count", type=int, default=0, help="stop after this many events (0: run until Ctrl-C)")
    p.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0: no limit)")
    p.add_argument("--json", action="store_true", help="one JSON object per event")
    p.set_defaults(func=_events)
