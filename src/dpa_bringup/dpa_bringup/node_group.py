"""The nodes of one run as processes on one ROS domain: start, watch, restart, stop.

A run ends when its `main` node (the learner) exits with 0. A node that dies before is
restarted, as `ros2 launch` does with `respawn`, when the group has a `Respawn` policy: up
to `max_restarts` times per node, after a back-off that doubles each time, with the
arguments it was given for restarts (a recorder appends to its bag, a sim goes on from its
progress file; the learner finds its checkpoint). A node that keeps dying, or any death
without a policy, ends the run: the caller is told which node and shown its last log lines.
A node that exits because a file it goes on from cannot be used, or because it has no room
to write its output (`exit_codes.NOT_RESTARTED`), is not started again, which could not help:
`NodeRefused` ends the run at once, with its line.
Nodes stop in the reverse order of their start, so a recorder started first records until
the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from dpa_bringup.node_process import NodeProcess, pick_domain_id, ros_args
from dpa_msgs_py import contract
from dpa_msgs_py.contract import NodeInfo
from dpa_runtime.exit_codes import NOT_RESTARTED

if TYPE_CHECKING:
    from dpa_bringup.run_plan import RunPlan


class NodeDied(RuntimeError):
    def __init__(self, node: NodeProcess, restarts: int = 0) -> None:
        again = f" after {restarts} restart(s)" if restarts else ""
        code = node.proc.returncode
        super().__init__(
            f"{node.name} exited with code {code}{again}; its last log lines:\n{node.log_tail()}"
        )
        self.node = node


class NodeRefused(NodeDied):
    """A node that cannot go on from its files; it reads as the node's own line about them."""

    def __str__(self) -> str:
        said = [line for line in self.node.log_tail().splitlines() if line.startswith(f"{self.node.name}: ")]
        return said[-1] if said else super().__str__()


@dataclass
class Respawn:
    max_restarts: int = 3  # per node; one more death ends the run
    backoff_s: float = 1.0  # before the first restart of a node, doubled for each further one


@dataclass
class _Member:
    info: NodeInfo
    restart_args: list[str]
    process: NodeProcess
    restarts: int = 0


class NodeGroup:
    def __init__(
        self,
        log_dir: str | Path,
        domain_id: int | None = None,
        respawn: Respawn | None = None,
        on_restart: Callable[[str], None] = lambda line: None,
    ) -> None:
        """`on_restart` is told of every restart, one line (for the live display and the log)."""
        self.log_dir = Path(log_dir)
        self.domain_id = pick_domain_id() if domain_id is None else domain_id
        self.respawn = respawn
        self.on_restart = on_restart
        self._members: list[_Member] = []

    @property
    def nodes(self) -> list[NodeProcess]:
        return [m.process for m in self._members]

    def restarts(self) -> dict[str, int]:
        return {m.process.name: m.restarts for m in self._members}

    def start(self, info: NodeInfo, args: list[str], restart_args: list[str] | None = None) -> NodeProcess:
        """Start a node as `python -m <its module>`; its log is LOG_DIR/<executable>.log.
        `restart_args`: its arguments when it is started again (default: `args`)."""
        node = NodeProcess(info.module, self.domain_id, args, self.log_dir, info.executable)
        self._members.append(_Member(info, restart_args if restart_args is not None else args, node))
        return node

    def _restart(self, member: _Member) -> None:
        dead = member.process
        delay = self.respawn.backoff_s * 2**member.restarts
        member.restarts += 1
        self.on_restart(
            f"{dead.name} died (exit {dead.proc.returncode}); restart {member.restarts}/"
            f"{self.respawn.max_restarts} in {delay:.0f} s"
        )
        dead.stop()  # closes its log
        time.sleep(delay)
        member.process = NodeProcess(
            member.info.module, self.domain_id, member.restart_args, self.log_dir, dead.name, append_log=True
        )

    def wait(
        self,
        main: NodeProcess,
        poll: Callable[[], None] = lambda: None,
        timeout_s: float | None = None,
        period_s: float = 0.2,
    ) -> None:
        """Until `main` exits with 0; restarts the nodes that die (with a Respawn policy),
        raises NodeDied for one that dies for good (NodeRefused for one whose files cannot be
        used), TimeoutError after `timeout_s`. `poll` runs every `period_s` (progress lines)."""
        t0 = time.monotonic()
        name = main.name
        while True:
            for member in self._members:
                node = member.process
                if node.alive():
                    continue
                if node.name == name and node.proc.returncode == 0:
                    poll()
                    return
                if node.proc.returncode in NOT_RESTARTED:
                    raise NodeRefused(node)
                if self.respawn is None or member.restarts >= self.respawn.max_restarts:
                    raise NodeDied(node, member.restarts)
                self._restart(member)
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"{name} did not finish within {timeout_s:.0f} s")
            poll()
            time.sleep(period_s)

    def stop(self) -> dict[str, int | None]:
        """Stop every node (SIGINT, then SIGKILL if it hangs), the last started first."""
        return {node.name: node.stop() for node in reversed(self.nodes)}

    def __enter__(self) -> NodeGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def start_plan(
    nodes: NodeGroup,
    plan: RunPlan,
    params: Path,
    resume: bool = False,
    after_recorder: Callable[[], None] | None = None,
) -> dict[NodeInfo, NodeProcess]:
    """The plan's nodes in its order, each with the parameter file `params`; a recorder
    started again (restarted, or the whole run resumed) adds splits to its bag.
    `after_recorder` runs once the recorder is started (`dpa up` waits there until it records,
    so the nodes after it lose no message to the bag)."""
    args = ros_args(params_file=params)
    append = ros_args({"append": True}, params)
    started = {}
    for node in plan.start_order():
        again = append if node == contract.RECORDER_NODE else None
        started[node] = nodes.start(node, again if resume and again else args, again)
        if node == contract.RECORDER_NODE and after_recorder is not None:
            after_recorder()
    return started
