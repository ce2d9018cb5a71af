"""save_json_in_place: the newest and the one before, in place, readable after a kill."""

import random
import signal
import subprocess
import sys
import time

from dpa_runtime.state_file import previous_of, read_json, save_json_in_place


def test_in_place_keeps_the_newest_and_the_one_before_in_the_same_files(tmp_path):
    path = tmp_path / "progress.json"
    save_json_in_place(path, {"n": 1, "task": "a much longer task name than the next one"})
    assert not previous_of(path).exists()  # nothing before the first
    inodes = None
    for n, task in ((2, "short"), (3, "mid-length"), (4, "s")):
        save_json_in_place(path, {"n": n, "task": task})
        # written over, not renamed over (a rename costs a write-back on ext4)
        now = (path.stat().st_ino, previous_of(path).stat().st_ino)
        assert inodes is None or now == inodes
        inodes = now
        assert read_json(path, "a test file") == {"n": n, "task": task}  # no tail of a longer one
    assert read_json(previous_of(path), "a test file") == {"n": 3, "task": "mid-length"}


WRITER = """
import json, sys
from pathlib import Path
from dpa_runtime.state_file import save_json_in_place
path = Path(sys.argv[1])
n = json.loads(path.read_bytes())["n"] if path.exists() else 0  # on from the last writer
print("ready", flush=True)
while True:
    n += 1
    save_json_in_place(path, {"n": n, "pad": "x" * (n % 97)})
"""


def test_a_writer_killed_at_any_moment_leaves_both_files_whole_and_one_write_apart(tmp_path):
    path, rng = tmp_path / "progress.json", random.Random(7)
    for _ in range(12):
        writer = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True
        )
        assert writer.stdout.readline() == "ready\n"
        time.sleep(rng.uniform(0.02, 0.15))
        writer.send_signal(signal.SIGKILL)
        writer.wait()
        newest = read_json(path, "a test file")
        before = read_json(previous_of(path), "a test file")
        assert newest["n"] - before["n"] in (0, 1), (newest, before)  # 0: killed between the two
        assert newest["pad"] == "x" * (newest["n"] % 97)
