"""The report's figure of final policies: frames of each archived seed-1 policy on each task,
and a line for the settings whose runs kept none."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from dpa_bringup.policy_figures import COLUMNS, policy_figures
from dpa_bringup.run_folder import config_doc
from dpa_evaluator.policy_source import PolicySourceError
from dpa_learner.config import LearnerConfig
from dpa_learner.policy import ActorCritic
from dpa_msgs_py import contract
from dpa_msgs_py.policy_codec import policy_to_bytes
from dpa_msgs_py.records import PolicyWeights
from dpa_sim.config import SimConfig


def archived_cell(folder, with_policy: bool, **sim_settings) -> None:
    folder.mkdir(parents=True)
    sim = SimConfig(max_episode_steps=30, **sim_settings)
    (folder / contract.CONFIG_FILE).write_text(json.dumps(config_doc(sim, LearnerConfig())))
    if with_policy:
        tensors = {k: v.detach().numpy() for k, v in ActorCritic(17, 6, seed=2).state_dict().items()}
        (folder / contract.POLICY_FILE).write_bytes(
            policy_to_bytes(PolicyWeights(0, 0, 0, "vanilla", 1, tensors))
        )


def test_a_row_per_setting_and_task_with_a_policy_and_a_line_for_those_without(tmp_path):
    archive, out = tmp_path / "archive", tmp_path / "report"
    out.mkdir()
    archived_cell(archive / "lam-0" / "seed-1", with_policy=True)
    archived_cell(archive / "pc" / "seed-1", with_policy=False)
    lines = policy_figures(out)("A", archive, ["lam-0", "pc"])
    text = "\n".join(lines)
    assert "![the final policies](A_policies.png)" in text
    assert "lam-0 on vanilla (return " in text and "lam-0 on bigleg (return " in text
    assert "pc: no final policy archived" in text
    strip = np.asarray(Image.open(out / "A_policies.png"))
    assert strip.shape == (2 * 120, COLUMNS * 160, 3) and strip.std() > 10
    rows = strip[:120], strip[120:]
    assert not np.array_equal(*rows)  # two bodies, two rows
    again = tmp_path / "again"
    again.mkdir()
    policy_figures(again)("A", archive, ["lam-0", "pc"])
    assert (again / "A_policies.png").read_bytes() == (out / "A_policies.png").read_bytes()  # reproducible


def test_without_any_archived_policy_no_figure_is_written_and_the_report_says_so(tmp_path):
    archived_cell(tmp_path / "lam-0" / "seed-1", with_policy=False)
    lines = policy_figures(tmp_path)("D", tmp_path, ["lam-0"])
    assert not list(tmp_path.glob("*.png"))
    assert any(line.startswith("lam-0: no final policy archived") for line in lines)


def test_with_no_setting_to_picture_there_is_no_line_and_no_file(tmp_path):
    assert policy_figures(tmp_path)("E", tmp_path, []) == []
    assert not list(tmp_path.iterdir())


BIGFOOT = "bodies:\n  halfcheetah:\n    bigfoot:\n      geoms:\n        bfoot: {length: 1.5}\n"


def test_a_cell_draws_its_bodies_from_the_archive_s_copy_where_the_run_s_file_is_gone(tmp_path):
    archive, out = tmp_path / "archive", tmp_path / "report"
    out.mkdir()
    cell = archive / "lam-0" / "seed-1"
    gone = tmp_path / "machine-that-ran-it" / "config" / "morphologies.yaml"  # never here
    archived_cell(cell, with_policy=True, tasks=["vanilla", "bigfoot"], morphology_file=str(gone))
    (cell / contract.MORPHOLOGY_COPY_FILE).write_text(BIGFOOT)
    text = "\n".join(policy_figures(out)("F", archive, ["lam-0"]))
    assert "lam-0 on vanilla (return " in text and "lam-0 on bigfoot (return " in text
    (cell / contract.MORPHOLOGY_COPY_FILE).unlink()  # without the copy: the run's path, gone
    unreadable = "bodies do not read .*morphologies.yaml: cannot be read as YAML"
    with pytest.raises(PolicySourceError, match=unreadable):  # one line: `dpa report` exits 2 with it
        policy_figures(out)("F", archive, ["lam-0"])
