"""The nodes' fuzz test for longer: N malformed messages per topic and node (not run by CI).

    python scripts/fuzz_soak.py --messages 1000

Runs tests/test_fuzz_nodes.py, the same fuzzing and the same checks (every message refused
and counted, exactly; the node still doing its job), with DPA_FUZZ_MESSAGES=N instead of the
suite's 40, and prints per node and topic the messages sent, what the node did meanwhile
(steps, updates, evaluations, batches, printed lines) and the kinds of breakage sent most.
Its exit code is pytest's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEST = ROOT / "tests" / "test_fuzz_nodes.py"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--messages", type=int, default=1000, help="malformed messages per topic and node")
    parser.add_argument("-k", default="", help="only the tests whose names match (pytest -k)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "report.jsonl"
        env = os.environ | {"DPA_FUZZ_MESSAGES": str(args.messages), "DPA_FUZZ_REPORT": str(report)}
        # the suite's 300 s per test are for its 40 messages; a node takes some ms per message
        timeout = 300 + args.messages
        command = [
            sys.executable,
            "-m",
            "pytest",
            str(TEST),
            "-q",
            "-p",
            "no:cacheprovider",
            f"--timeout={timeout}",
        ]
        done = subprocess.run([*command, *(["-k", args.k] if args.k else [])], cwd=ROOT, env=env)
        rows = [json.loads(line) for line in report.read_text().splitlines()] if report.exists() else []
    print(f"\n{'node':<14} {'topic':<18} {'sent':>6}  meanwhile; the kinds sent most")
    for row in rows:
        outcome = ", ".join(f"{k} {v}" for k, v in row.items() if k not in ("node", "topic", "sent", "kinds"))
        common = ", ".join(f"{k} {n}" for k, n in Counter(row["kinds"]).most_common(4))
        print(f"{row['node']:<14} {row['topic']:<18} {row['sent']:>6}  {outcome}; {common}")
    return done.returncode


if __name__ == "__main__":
    sys.exit(main())
