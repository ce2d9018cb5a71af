"""`make test` runs pytest-xdist workers side by side: each must keep to its own ROS domains."""

import json
import os
import subprocess
import sys

from dpa_bringup.node_process import DOMAIN_IDS_ENV

# Each worker writes the domain ids it was given, and those a node it starts would pick from.
PROBE = """
import json, os, pathlib
from dpa_bringup.node_process import usable_domain_ids

def test_report(tmp_path_factory):
    ids = usable_domain_ids()
    out = pathlib.Path(os.environ["PROBE_OUT"]) / (os.environ["PYTEST_XDIST_WORKER"] + ".json")
    share = {"env": os.environ["DPA_DOMAIN_IDS"], "first": ids.start, "last": ids.stop - 1}
    out.write_text(json.dumps(share))
"""


def test_each_worker_gets_its_own_slice_of_the_domain_ids(tmp_path, repo_root):
    for k in range(4):  # one file per worker: loadfile puts each on a worker of its own
        (tmp_path / f"test_probe_{k}.py").write_text(PROBE)
    # (this test may run in a worker itself: the new run must not see that)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_XDIST")}
    env.update(PROBE_OUT=str(tmp_path), **{DOMAIN_IDS_ENV: "11-30"})
    # The probe files lie outside the repository: `-p conftest` loads its root conftest.py.
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "conftest",
         "-n", "4", "--dist", "loadfile", str(tmp_path)],
        cwd=repo_root, env=env, capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    shares = [json.loads((tmp_path / f"gw{k}.json").read_text()) for k in range(4)]
    assert [(s["first"], s["last"]) for s in shares] == [(11, 15), (16, 20), (21, 25), (26, 30)]
    assert all(s["env"] == f"{s['first']}-{s['last']}" for s in shares)  # what a node started would see
