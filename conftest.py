"""Shared pytest set-up for every package's tests and the cross-package tests."""

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _run_in_tmp_dir(tmp_path, monkeypatch):
    # Gymnasium's cheetah XML makes MuJoCo write MUJOCO_LOG.TXT into the working directory.
    monkeypatch.chdir(tmp_path)


@pytest.fixture
def repo_root() -> Path:
    return REPO_ROOT
