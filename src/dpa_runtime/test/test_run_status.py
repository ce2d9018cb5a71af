"""run_status: run.json read back as its record; anything else is no status."""

import json

from dpa_msgs_py import contract
from dpa_runtime.run_status import RunStatus, read_status


def test_a_status_is_read_back_and_fields_of_a_newer_writer_are_left_out(tmp_path):
    doc = {"state": contract.RUN_FINISHED, "commit": "abc", "env_steps": 7, "wall_s": 1.5, "newer": 1}
    (tmp_path / contract.RUN_FILE).write_text(json.dumps(doc))
    status = read_status(tmp_path)
    assert status == RunStatus(contract.RUN_FINISHED, "abc", env_steps=7, wall_s=1.5)
    assert status.finished


def test_no_file_a_corrupt_one_or_one_without_a_state_is_no_status(tmp_path):
    assert read_status(tmp_path) is None
    for text in ("{not json", "[1, 2]", json.dumps({"commit": "abc"})):
        (tmp_path / contract.RUN_FILE).write_text(text)
        assert read_status(tmp_path) is None, text
    (tmp_path / contract.RUN_FILE).write_text(json.dumps({"state": contract.RUN_RUNNING, "commit": ""}))
    assert not read_status(tmp_path).finished
