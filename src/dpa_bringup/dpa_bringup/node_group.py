"""The nodes of one run as processes on one ROS domain: start, watch, stop.

A run ends when its `main` node (the learner) exits. If any other node dies first, the run
is over too, and the caller is told which node and shown its last log lines. Nodes stop in
the reverse order of their start, so a recorder started first records until the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from dpa_bringup.node_process import NodeProcess, pick_domain_id
from dpa_msgs_py.contract import NodeInfo


class NodeDied(RuntimeError):
    def __init__(self, node: NodeProcess) -> None:
        super().__init__(
            f"{node.name} exited with code {node.proc.returncode}; its last log lines:\n{node.log_tail()}"
        )
        self.node = node


class NodeGroup:
    def __init__(self, log_dir: str | Path, domain_id: int | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.domain_id = pick_domain_id() if domain_id is None else domain_id
        self.nodes: list[NodeProcess] = []

    def start(self, info: NodeInfo, args: list[str]) -> NodeProcess:
        """Start a node as `python -m <its module>`; its log is LOG_DIR/<executable>.log."""
        node = NodeProcess(info.module, self.domain_id, args, self.log_dir, info.executable)
        self.nodes.append(node)
        return node

    def wait(
        self,
        main: NodeProcess,
        poll: Callable[[], None] = lambda: None,
        timeout_s: float | None = None,
        period_s: float = 0.2,
    ) -> None:
        """Until `main` exits; raises NodeDied when it fails or another node dies first,
        TimeoutError after `timeout_s`. `poll` runs every `period_s` (progress lines)."""
        t0 = time.monotonic()
        while main.alive():
            for node in self.nodes:
                if node is not main and not node.alive():
                    raise NodeDied(node)
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"{main.name} did not finish within {timeout_s:.0f} s")
            poll()
            time.sleep(period_s)
        poll()
        if main.proc.returncode != 0:
            raise NodeDied(main)

    def stop(self) -> dict[str, int | None]:
        """Stop every node (SIGINT, then SIGKILL if it hangs), the last started first."""
        return {node.name: node.stop() for node in reversed(self.nodes)}

    def __enter__(self) -> NodeGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
