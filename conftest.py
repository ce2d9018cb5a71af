"""Shared pytest set-up for every package's tests and the cross-package tests.

Two tiers: `make test` runs everything, `make test-fast` leaves out
the tests marked `nodes` or `slow`. A test is marked here from the fixtures it uses (also
through other fixtures), so a new test that starts nodes or trains joins its tier by itself;
one that starts them otherwise (a `dpa` command, say) and carries no marker fails, asking
for one.
"""

import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

import dpa_sim  # noqa: F401 (before any test imports mujoco: it chooses MuJoCo's GL backend)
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


TIERS = {
    "nodes": "starts ROS node processes, or `dpa` commands that start them",
    "slow": "trains, or otherwise takes seconds (fresh Pythons that import torch)",
}


def pytest_configure(config: pytest.Config) -> None:
    for marker, meaning in TIERS.items():
        config.addinivalue_line("markers", f"{marker}: {meaning}")


# The fixtures that put a test in a tier: every node-starting fixture of tests/conftest.py
# asks for a ROS domain; a fixture that trains asks for `slow`.
TIER_FIXTURES = {"domain_id": "nodes", "slow": "slow"}


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects by the markers
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        for fixture, marker in TIER_FIXTURES.items():
            if fixture in getattr(item, "fixturenames", ()):
                item.add_marker(marker)
    _long_files_first(items)


# The files whose tests take minutes (nodes, trainings, compiled graphs), in `make test`'s
# order of hand-out: longest first (`--durations`). A scheduling hint only, the results do not
# depend on it.
LONG_FILES = (
    "tests/test_sweep.py",
    "tests/test_sweep_ray.py",
    "tests/test_up.py",
    "tests/test_learner_node.py",
    "src/dpa_learner/test/test_update_backend.py",
    "tests/test_train_resume.py",
    "tests/test_damaged_files.py",
    "tests/test_recheck.py",
)


def _long_files_first(items: list[pytest.Item]) -> None:
    """LONG_FILES first, each file's tests kept together and in order. `make test` hands out
    a file at a time in this order (`--dist loadfile --no-loadscope-reorder`): a long file
    handed out last would leave the other workers idle at the end, while the many short files
    fill the gaps."""
    rank = {REPO_ROOT / name: k for k, name in enumerate(LONG_FILES)}
    missing = [name for name, path in zip(LONG_FILES, rank) if not path.exists()]
    if missing:
        raise pytest.UsageError(f"conftest.LONG_FILES names files that are not there: {missing}")
    items.sort(key=lambda item: rank.get(item.path, len(rank)))  # stable: the rest in collection order


def _starts_nodes_or_trains(args: Any) -> bool:
    """Whether a command line runs a node (`python -m dpa_*.*_node`) or a `dpa` command (they
    start nodes or train), other than `dpa --help`."""
    argv = [os.fspath(a) for a in ([args] if isinstance(args, (str, os.PathLike)) else args)]
    if argv and Path(argv[0]).name == "dpa":
        return argv[1:] != ["--help"]
    return "-m" in argv[:-1] and argv[argv.index("-m") + 1].endswith("_node")


@pytest.fixture(autouse=True)
def _fast_tests_start_no_nodes(request, monkeypatch):
    """A test marked neither `nodes` nor `slow` that starts a node or a `dpa` command fails,
    saying which marker it lacks: the fast tier stays fast without anyone watching it."""
    if request.node.get_closest_marker("nodes") or request.node.get_closest_marker("slow"):
        return
    start = subprocess.Popen.__init__

    def start_unless_tiered(popen: subprocess.Popen, args: Any, *more: Any, **options: Any) -> None:
        if _starts_nodes_or_trains(args):
            pytest.fail(
                f"this test runs {args!r}: mark it `@pytest.mark.nodes`, or `slow` for a `dpa` "
                "command that trains without nodes",
                pytrace=False,
            )
        start(popen, args, *more, **options)

    monkeypatch.setattr(subprocess.Popen, "__init__", start_unless_tiered)


@pytest.fixture(scope="session")
def slow() -> None:
    """Asked for by a fixture that trains or otherwise takes seconds: every test that uses
    that fixture is marked `slow` and left out of `make test-fast`."""


@pytest.fixture(autouse=True)
def _run_in_tmp_dir(tmp_path, monkeypatch):
    # Gymnasium's cheetah XML makes MuJoCo write MUJOCO_LOG.TXT into the working directory.
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT
