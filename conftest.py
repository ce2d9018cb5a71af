"""Shared pytest set-up for every package's tests and the cross-package tests."""

import os
from pathlib import Path

import pytest

from dpa_bringup.node_process import DOMAIN_IDS_ENV, usable_domain_ids

REPO_ROOT = Path(__file__).resolve().parent


def _share_domain_ids_between_workers() -> None:
    """Under pytest-xdist, give each worker its own contiguous slice of the usable domain ids
    (DPA_DOMAIN_IDS=FIRST-LAST, or all) and export it: the nodes and `dpa` commands a test
    starts pick their domains from it too, so two workers never share a domain."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if workers <= 1:
        return
    ids = usable_domain_ids()
    worker = int(os.environ["PYTEST_XDIST_WORKER"].removeprefix("gw"))
    share = len(ids) // workers
    if share < 2:
        raise pytest.UsageError(f"{len(ids)} domain ids cannot be split between {workers} workers")
    mine = ids[worker * share : (worker + 1) * share]
    os.environ[DOMAIN_IDS_ENV] = f"{mine.start}-{mine.stop - 1}"


_share_domain_ids_between_workers()


@pytest.fixture(autouse=True)
def _run_in_tmp_dir(tmp_path, monkeypatch):
    # Gymnasium's cheetah XML makes MuJoCo write MUJOCO_LOG.TXT into the working directory.
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT
