"""The recorder's typed configuration (the `dpa_recorder` section of `config/recorder.yaml`).

By default it records the low-rate DPA topics: what an experiment's analysis needs (task,
episodes, detector events, PPO updates, health). /dpa/step and /dpa/action carry every
env-step (tens of MB a minute); add them to `topics` when you need the raw stream.
"""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass

from dpa_msgs_py import contract
from dpa_msgs_py.params import option

STORAGES = ("mcap", "sqlite3")
DEFAULT_TOPICS = [
    t.name
    for t in (
        contract.TASK,
        contract.EPISODE,
        contract.TASK_CHANGE,
        contract.FLIP,
        contract.LEARNER_STATS,
        contract.EVAL,
        contract.DIAGNOSTICS,
        contract.CAMERA,  # only when the sim has its camera on (camera_hz)
    )
]

_TOPIC_NAME = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


@dataclass
class RecorderConfig:
    topics: list[str] = option(
        DEFAULT_TOPICS,
        "absolute names of the topics to record (DPA ones subscribed at start, others once published)",
    )
    out_dir: str = option(
        "", "run folder, one bag per split inside ('' = dpa_bag_<date>-<time> in the working directory)"
    )
    storage: str = option("mcap", "storage plugin of every split: 'mcap' or 'sqlite3'")
    split_bytes: int = option(
        256 * 2**20, "start a new split after this many bytes of messages (0: no limit)"
    )
    split_seconds: float = option(
        600.0, "start a new split after this many seconds of receive time (0: no limit)"
    )
    repeat_latched: bool = option(
        True,
        "re-write the last message of each transient-local topic (/dpa/task) at the start of every split",
    )
    discovery_period_s: float = option(
        1.0, "how often to look for the topics in the graph (s); also closes a split that is due"
    )
    append: bool = option(
        False,
        "out_dir may hold this run's earlier splits (a recorder started again): go on with new ones",
    )

    def validate(self) -> None:
        if not self.topics:
            raise ValueError("topics must name at least one topic")
        for name in self.topics:
            if not _TOPIC_NAME.match(name):
                raise ValueError(f"topic {name!r} is not an absolute ROS topic name (like /dpa/task)")
        if len(set(self.topics)) != len(self.topics):
            raise ValueError(f"topics lists a name twice: {self.topics}")
        if self.storage not in STORAGES:
            raise ValueError(f"storage must be one of {list(STORAGES)}, got {self.storage!r}")
        if self.split_bytes < 0:
            raise ValueError(f"split_bytes must be >= 0 (0: no limit), got {self.split_bytes}")
        if not (math.isfinite(self.split_seconds) and self.split_seconds >= 0):
            raise ValueError(
                f"split_seconds must be a finite number >= 0 (0: no limit), got {self.split_seconds}"
            )
        if not (math.isfinite(self.discovery_period_s) and self.discovery_period_s > 0):
            raise ValueError(f"discovery_period_s must be a finite number > 0, got {self.discovery_period_s}")

    def run_dir(self) -> str:
        """`out_dir`, or a fresh timestamped name as rosbag2 picks (it never overwrites a bag)."""
        return self.out_dir or time.strftime("dpa_bag_%Y_%m_%d-%H_%M_%S")
