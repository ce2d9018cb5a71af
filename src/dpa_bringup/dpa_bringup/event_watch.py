"""`dpa events`: print task-change and flip events as they arrive (like `ros2 topic echo`).

Each event becomes one line, `<topic> <method or kind>: <summary>`, or one JSON object with
`--json` (topic, name, message and the machine-readable values).
"""

from __future__ import annotations

import json
import queue
import time

from dpa_bringup.graph_client import GraphClient
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events
from dpa_msgs_py.records import Event

WATCHED = contract.EVENTS_COMMAND_READS


def one_line(text: str) -> str:
    """`text` with its control characters escaped (a newline as \\n): one event, one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def format_event(topic: str, event: Event, as_json: bool) -> str:
    if as_json:
        return json.dumps(
            {"topic": topic, "name": event.name, "message": event.message, "values": event.values}
        )
    return f"{topic} {one_line(event.name)}: {one_line(event.message)}"


def watch_events(domain_id: int | None, count: int = 0, timeout_s: float = 0.0, as_json: bool = False) -> int:
    """Print events until `count` were printed (0: no limit) or `timeout_s` passed (0: none).

    Returns how many were printed."""
    arrived: queue.Queue[tuple[str, Event]] = queue.Queue()
    printed = 0
    deadline = time.monotonic() + timeout_s if timeout_s > 0 else None
    with GraphClient("dpa_events", domain_id=domain_id) as client:
        for topic in WATCHED:
            client.node.create_subscription(
                topic.msg_type,
                topic.name,
                lambda msg, name=topic.name: [arrived.put((name, e)) for e in decode_events(msg)],
                topic.reader_qos,
            )
        while (count == 0 or printed < count) and (deadline is None or time.monotonic() < deadline):
            try:
                topic_name, event = arrived.get(timeout=0.1)
            except queue.Empty:
                continue
            print(format_event(topic_name, event, as_json), flush=True)
            printed += 1
    return printed
