"""run_status: run.json read back as its record; no file is no status, anything else refused."""

import json

import pytest

from dpa_msgs_py import contract
from dpa_runtime.run_status import RunStatus, read_status
from dpa_runtime.state_file import StateFileError


def test_a_status_is_read_back_and_fields_of_a_newer_writer_are_left_out(tmp_path):
    doc = {"state": contract.RUN_FINISHED, "commit": "abc", "env_steps": 7, "wall_s": 1.5, "newer": 1}
    (tmp_path / contract.RUN_FILE).write_text(json.dumps(doc))
    status = read_status(tmp_path)
    assert status == RunStatus(contract.RUN_FINISHED, "abc", env_steps=7, wall_s=1.5)
    assert status.finished


def test_no_file_is_no_status_and_a_corrupt_one_or_one_without_a_state_is_refused(tmp_path):
    assert read_status(tmp_path) is None
    for text, why in (
        ("{not json", "not JSON"),
        ("[1, 2]", "JSON holding a list"),
        (json.dumps({"commit": "abc"}), "JSON without 'state'"),
    ):
        (tmp_path / contract.RUN_FILE).write_text(text)
        with pytest.raises(StateFileError, match=f"run.json is not a run status: {why}"):
            read_status(tmp_path)
    (tmp_path / contract.RUN_FILE).write_text(json.dumps({"state": contract.RUN_RUNNING, "commit": ""}))
    assert not read_status(tmp_path).finished
