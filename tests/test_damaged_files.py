"""Every file a resume reads, damaged: cut short, random bytes, empty, or a whole file of the
wrong kind. Each ends one of two ways: it recovers from the file before it (the numbers of a
run that was never broken from there on), or it stops with one line that names the file, with
no traceback and no library's advice, and the file is left as it was.

The cores come first (real files, real torch, the very functions the nodes call), then the
commands as a user runs them: `dpa train --resume`, `dpa up --resume`, a node started on its
own, `dpa report` and `dpa recheck` on an archive.
"""

from __future__ import annotations

import io
import json
import logging
import random
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from dpa_analysis.results import experiment_results
from dpa_analysis.run_archive import TRAINING_FILE, archive_sweep
from dpa_bringup.node_process import isolated_env
from dpa_detector.config import DetectorConfig
from dpa_detector.detection_session import DetectionSession, load_checkpoint, save_checkpoint
from dpa_learner.anchor_store import AnchorStore
from dpa_learner.config import AnchorConfig, LearnerConfig, PPOConfig
from dpa_learner.continual_learner import ContinualLearner, read_checkpoint, restore_learner
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py import contract
from dpa_msgs_py.policy_codec import policy_to_bytes
from dpa_msgs_py.record_log import RecordLogError
from dpa_msgs_py.records import PolicyWeights
from dpa_runtime.exit_codes import UNUSABLE_FILE
from dpa_runtime.state_file import StateFileError, previous_of
from dpa_sim.config import SimConfig
from dpa_sim.progress_file import restore_progress, write_progress
from dpa_sim.sim_session import SimSession

CORRUPTIONS = ("truncated", "random bytes", "empty", "wrong kind")
SIM_PROGRESS = "sim_progress.json"  # as `dpa up` names it (RunFolders.sim_progress)


def damaged(raw: bytes, corruption: str, wrong_kind: bytes) -> bytes:
    if corruption == "truncated":
        cut = raw[: len(raw) // 2]
        # (a log cut at a line's end is a shorter log of whole lines: no reader can tell)
        return cut[:-1] if cut.endswith(b"\n") else cut
    if corruption == "random bytes":
        return random.Random(len(raw)).randbytes(max(len(raw), 64))
    if corruption == "empty":
        return b""
    return wrong_kind


def damage(path: Path, corruption: str, wrong_kind: bytes) -> bytes:
    """`path` damaged in place; the bytes it now holds."""
    bad = damaged(path.read_bytes(), corruption, wrong_kind)
    path.write_bytes(bad)
    return bad


def said_in_one_line(text: str, path: Path) -> None:
    """Exactly one line names the file, and nothing of a traceback or of torch's advice."""
    assert "Traceback" not in text and "weights_only" not in text, text
    naming = [line for line in text.splitlines() if path.name in line]
    assert len(naming) == 1, text


def files_of(folder: Path) -> dict[str, bytes]:
    """Every file of `folder` (not the run lock, which names the last command that held it)."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and p.name != ".run.lock"}


# --- the cores: each file's reader on its own ------------------------------------------------


def learner_config() -> LearnerConfig:
    """An update every 16 env-steps of each env; every policy an anchor candidate."""
    return LearnerConfig(
        total_env_steps=10_000,
        eval_every=0,
        ppo=PPOConfig(num_steps=16, num_minibatches=2, update_epochs=1),
        anchor=AnchorConfig(tau=[-1e9, -1e9], good_window=1),
    )


def sim_config(num_envs: int = 2) -> SimConfig:
    return SimConfig(num_envs=num_envs, max_episode_steps=10, switch_every=64)


def learner_of(folder: Path, num_envs: int = 2) -> ContinualLearner:
    shape = SimSession(sim_config(num_envs)).current.batch.shape
    return ContinualLearner(
        learner_config(), shape, folder / "anchors", checkpoint_path=folder / contract.CHECKPOINT_FILE
    )


def train_learner(folder: Path, updates: int) -> ContinualLearner:
    """A learner node's out_dir after `updates` updates: its checkpoint after the last, the one
    before as checkpoint.prev.pt, and its anchors."""
    sim, learner = SimSession(sim_config()), learner_of(folder)
    batch = sim.current.batch
    while learner.updates < updates:
        batch = sim.step(learner.on_batch(batch)).batch
    return learner


def torch_bytes(state: dict) -> bytes:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    return buffer.getvalue()


def a_policy_file() -> bytes:
    """A valid safetensors file (a policy, as /dpa/policy carries it): the wrong kind for a checkpoint."""
    state = PolicySnapshot(ActorCritic(17, 6, seed=0)).state_dict()
    tensors = {name: t.numpy() for name, t in state.items()}
    return policy_to_bytes(PolicyWeights(0, 0, 0, "vanilla", 0, tensors))


@dataclass
class Case:
    """A file that a resume reads: `make(folder)` writes the real files (the newest and the one
    before) and gives the newest and the bytes of a whole file of the wrong kind; `resume(folder)`
    goes on from them as the run would, returning what says how far it got, or raising."""

    make: Callable[[Path], tuple[Path, bytes]]
    resume: Callable[[Path], object]
    previous: object  # what `resume` gives when it went back to the file before
    recovers: bool = True


def make_learner(folder: Path) -> tuple[Path, bytes]:
    train_learner(folder, updates=2)
    other = learner_of(folder / "other", num_envs=3)  # another run's: other shapes
    other.checkpoint(folder / "other.pt")
    return folder / contract.CHECKPOINT_FILE, (folder / "other.pt").read_bytes()


def resume_learner(folder: Path) -> object:
    restored = restore_learner(folder / contract.CHECKPOINT_FILE, lambda: learner_of(folder))
    learner = restored.value
    # what it holds is the checkpoint before's, tensor for tensor
    before = read_checkpoint(previous_of(folder / contract.CHECKPOINT_FILE))
    for name, tensor in before["policy"].items():
        torch.testing.assert_close(learner.ppo.policy.state_dict()[name], tensor, rtol=0, atol=0)
    return restored.path.name, learner.updates


def make_progress(folder: Path) -> tuple[Path, bytes]:
    session, path = SimSession(sim_config()), folder / SIM_PROGRESS
    write_progress(path, session.progress())  # step 0
    for _ in range(3):
        session.step(np.zeros((2, 6)))
        write_progress(path, session.progress())  # the newest: step 3; the one before: step 2
    return path, json.dumps({"version": 1, "anchors": [], "next_number": 0}).encode()


def resume_progress(folder: Path) -> object:
    session = SimSession(sim_config())
    restored = restore_progress(folder / SIM_PROGRESS, session)
    # the one before's env-steps, and a step id past the newest's (which the learner may have seen)
    return restored.path.name, session.env_steps, restored.value.batch.step_id


def detector_session(batches: int, methods: tuple[str, ...] = ("dynamics",)) -> DetectionSession:
    session, sim = DetectionSession(DetectorConfig(methods=list(methods))), SimSession(sim_config())
    for _ in range(batches):
        session.observe(sim.step(np.zeros((2, 6))).batch)
    return session


def make_detector_files(folder: Path) -> tuple[Path, bytes]:
    path = folder / "detector_checkpoint.pt"
    save_checkpoint(detector_session(3), path)
    save_checkpoint(detector_session(4), path)
    save_checkpoint(detector_session(4, ("dynamics", "reward")), folder / "other.pt")  # another config's
    return path, (folder / "other.pt").read_bytes()


def resume_detector(folder: Path) -> object:
    restored = load_checkpoint(DetectorConfig(methods=["dynamics"]), folder / "detector_checkpoint.pt")
    return restored.path.name, restored.value.counters.batches


def snapshot(seed: int) -> PolicySnapshot:
    return PolicySnapshot(ActorCritic(17, 6, seed=seed))


def make_index(folder: Path) -> tuple[Path, bytes]:
    store = AnchorStore(folder / "anchors")
    store.add(snapshot(0), "vanilla", 0, 1.0)
    store.add(snapshot(1), "vanilla", 10, 2.0)  # index.prev.json names the first alone
    progress = {"env_steps": 8, "step_id": 4, "task": "vanilla", "block": 0, "next_switch": 64}
    return folder / "anchors" / "index.json", json.dumps(progress).encode()


def resume_index(folder: Path) -> object:
    return [e.id for e in AnchorStore(folder / "anchors").list()]


def make_weight_file(folder: Path) -> tuple[Path, bytes]:
    learner = train_learner(folder, updates=2)
    (anchor, *_) = learner.store.list()
    wrong = torch_bytes({"policy": {}, "counters": [1, 2]})  # a torch file, not of named tensors
    return folder / "anchors" / anchor.file, wrong


CASES = {
    # learner_node's checkpoint.pt (`dpa up --resume`, a restarted learner): back to update 1
    "checkpoint.pt": Case(make_learner, resume_learner, ("checkpoint.prev.pt", 1)),
    # sim_node's progress: back one batch (2 env-steps), its step id and the next skipped
    "sim_progress.json": Case(make_progress, resume_progress, ("sim_progress.prev.json", 4, 4)),
    # detector_node's checkpoint: back to 3 batches
    "detector_checkpoint.pt": Case(make_detector_files, resume_detector, ("detector_checkpoint.prev.pt", 3)),
    # the anchor store's index: back to the one before the last anchor was added
    "anchors/index.json": Case(make_index, resume_index, ["vanilla-00000"]),
    # an anchor's weights (a learner node's resume): written once, no file before it to go back to
    "anchors/<id>.pt": Case(make_weight_file, resume_learner, None, recovers=False),
}


@pytest.mark.parametrize("corruption", CORRUPTIONS)
@pytest.mark.parametrize("kind", CASES)
def test_a_damaged_file_falls_back_to_the_one_before_or_is_refused_in_one_line(
    tmp_path, kind, corruption, caplog
):
    case = CASES[kind]
    newest, wrong_kind = case.make(tmp_path)
    bad = damage(newest, corruption, wrong_kind)
    others = {p: p.read_bytes() for p in tmp_path.rglob("*") if p.is_file() and p != newest}
    if case.recovers:
        with caplog.at_level(logging.WARNING):
            assert case.resume(tmp_path) == case.previous
        kept = newest.with_name(newest.name + ".unreadable")
        assert kept.read_bytes() == bad  # set aside as it was, for a human to look at
        if kind.startswith("anchors"):  # the store says it in its log (the nodes say it themselves)
            (line,) = [r.getMessage() for r in caplog.records if newest.name in r.getMessage()]
            assert "went back to index.prev.json" in line
    else:
        with pytest.raises(StateFileError) as refused:
            case.resume(tmp_path)
        assert refused.value.path == newest
        said_in_one_line(str(refused.value), newest)
        assert newest.read_bytes() == bad
    assert all(p.read_bytes() == raw for p, raw in others.items() if p.exists())


@pytest.mark.parametrize("kind", [k for k, case in CASES.items() if case.recovers])
def test_with_the_one_before_damaged_too_the_resume_is_refused_naming_both(tmp_path, kind):
    case = CASES[kind]
    newest, _ = case.make(tmp_path)
    damage(newest, "truncated", b"")
    damage(previous_of(newest), "empty", b"")
    before = files_of(newest.parent)
    with pytest.raises(StateFileError) as refused:
        case.resume(tmp_path)
    said_in_one_line(str(refused.value), newest)
    assert f"and {previous_of(newest).name} is empty" in str(refused.value)
    assert files_of(newest.parent) == before  # nothing set aside, nothing written


# --- `dpa train --resume` on a run folder ----------------------------------------------------

# The runs below ask for the eager update: what they test is the files, and a compiled graph
# costs seconds a process (a compiled run's resume: test_update_backend.py, test_train_resume.py).
TINY = {  # 4 envs, an update every 128 env-steps, a checkpoint after each, every policy an anchor
    "dpa_sim": {"ros__parameters": {"num_envs": 4, "max_episode_steps": 50, "switch_every": 256}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 1024,
            "eval_every": 0,
            "checkpoint_every_s": 0.0,
            "ppo": {"num_steps": 32, "num_minibatches": 2, "update_epochs": 1, "update_backend": "eager"},
            "anchor": {"tau": [-1.0e9, -1.0e9], "good_window": 1, "max_per_task": 2},
        }
    },
}


def dpa(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(["dpa", *args], capture_output=True, text=True, timeout=timeout)


def rows(path: Path) -> list[dict]:
    untimed = (json.loads(line) for line in path.read_text().splitlines())
    return [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_s")} for r in untimed]


@pytest.fixture(scope="module")
def runs(tmp_path_factory, slow):
    """(config, a whole run, a run killed after its 5th update: run_checkpoint.pt and .prev.pt)."""
    root = tmp_path_factory.mktemp("runs")
    config = root / "tiny.yaml"
    config.write_text(yaml.safe_dump(TINY))
    train = ["dpa", "train", "--config", str(config), "--quiet", "--out"]
    subprocess.run([*train, str(root / "whole")], check=True, capture_output=True, timeout=300)
    cut = root / "cut"
    proc = subprocess.Popen([*train, str(cut)], stderr=subprocess.DEVNULL)
    metrics = cut / contract.METRICS_FILE
    while proc.poll() is None and (not metrics.exists() or metrics.read_text().count("\n") < 5):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    assert proc.wait() == -signal.SIGKILL, "the run ended before its 5th update"
    assert previous_of(cut / contract.RUN_CHECKPOINT_FILE).exists()
    return config, root / "whole", cut


def resume(config: Path, run: Path) -> subprocess.CompletedProcess:
    return dpa("train", "--config", str(config), "--out", str(run), "--resume", "--quiet")


def another_runs_checkpoint(tmp_path: Path) -> bytes:
    """A run checkpoint of a run of 2 envs (this one has 4): a whole file of other shapes."""
    from dpa_bringup.run_checkpoint import save_run_checkpoint
    from dpa_bringup.run_plan import load_plan
    from dpa_bringup.task_labeller import TaskLabeller

    plan = load_plan(None)
    session = SimSession(sim_config(num_envs=2))
    learner = ContinualLearner(plan.learner, session.current.batch.shape, tmp_path / "other-anchors")
    save_run_checkpoint(tmp_path / "other.pt", session, learner, TaskLabeller(plan.learner, plan.detector))
    return (tmp_path / "other.pt").read_bytes()


def train(config: Path, run: Path, capsys, command: bool, *flags: str) -> tuple[int, str]:
    """`dpa train --config CONFIG --out RUN FLAGS`: as a command, or (seconds faster) its
    `train_in_process` here; the exit code and what it said on stderr."""
    if command:
        done = dpa("train", "--config", str(config), "--out", str(run), "--quiet", *flags)
        return done.returncode, done.stderr
    from dpa_bringup.run_plan import load_plan
    from dpa_bringup.train import train_in_process

    capsys.readouterr()
    code = train_in_process(load_plan(config), run, progress=False, resume="--resume" in flags)
    return code, capsys.readouterr().err


@pytest.mark.parametrize("corruption", CORRUPTIONS)
def test_dpa_train_resume_goes_back_to_the_checkpoint_before_and_ends_with_the_same_numbers(
    tmp_path, runs, corruption, capsys
):
    config, whole, cut = runs
    run = tmp_path / "run"
    shutil.copytree(cut, run)
    newest = run / contract.RUN_CHECKPOINT_FILE
    wrong = another_runs_checkpoint(tmp_path) if corruption == "wrong kind" else b""
    bad = damage(newest, corruption, wrong)

    code, said = train(config, run, capsys, corruption == "truncated", "--resume")
    assert code == 0, said
    said_in_one_line(said, newest)
    (line,) = [line for line in said.splitlines() if newest.name in line]
    assert "went back to run_checkpoint.prev.pt (env-step " in line and "done again" in line
    assert rows(run / contract.METRICS_FILE) == rows(whole / contract.METRICS_FILE)
    assert (run / "run_checkpoint.pt.unreadable").read_bytes() == bad  # kept for a human to look at


def test_dpa_train_resume_with_no_usable_checkpoint_stops_in_one_line_and_touches_nothing(tmp_path, runs):
    config, _, cut = runs
    run = tmp_path / "run"
    shutil.copytree(cut, run)
    newest = run / contract.RUN_CHECKPOINT_FILE
    damage(newest, "truncated", b"")
    previous_of(newest).write_bytes(a_policy_file())  # a whole file of the wrong kind
    before = files_of(run)
    done = resume(config, run)
    assert done.returncode == 2
    said_in_one_line(done.stderr, newest)
    assert done.stderr.strip().splitlines() == [
        f"dpa train: {newest} is not a run checkpoint: a torch file cut short or damaged (truncated?), "
        "and run_checkpoint.prev.pt is not a run checkpoint: a safetensors file (a policy's weights?): "
        "restore it from a copy, or start afresh with a new --out"
    ]
    assert files_of(run) == before


def test_dpa_train_resume_rewrites_damaged_anchors_from_its_checkpoint_and_their_index_from_the_one_before(
    tmp_path, runs
):
    config, whole, cut = runs
    run = tmp_path / "run"
    shutil.copytree(cut, run)
    anchors = run / "anchors"
    weight = next(p for p in sorted(anchors.glob("*.pt")))
    damage(weight, "random bytes", b"")
    damage(anchors / "index.json", "truncated", b"")
    done = resume(config, run)
    assert done.returncode == 0, done.stderr
    said_in_one_line(done.stderr, weight)
    assert f"{weight} is not an anchor weight file" in done.stderr
    assert "written again from the run checkpoint's copy" in done.stderr
    assert "index.json is not an anchor index" in done.stderr
    assert "went back to index.prev.json" in done.stderr
    assert rows(run / contract.METRICS_FILE) == rows(whole / contract.METRICS_FILE)
    index = lambda run: json.loads((run / "anchors" / "index.json").read_text())["anchors"]  # noqa: E731
    assert [(e["id"], e["score"]) for e in index(run)] == [(e["id"], e["score"]) for e in index(whole)]


@pytest.mark.parametrize("corruption", CORRUPTIONS)
def test_dpa_train_on_a_damaged_run_json_stops_in_one_line_and_touches_nothing(
    tmp_path, runs, corruption, capsys
):
    config, _, cut = runs
    run = tmp_path / "run"
    shutil.copytree(cut, run)
    status = run / contract.RUN_FILE
    damage(status, corruption, (run / contract.CONFIG_FILE).read_bytes())
    before = files_of(run)
    for again in (["--resume"], []):  # going on, or starting over (which would delete its logs)
        code, said = train(config, run, capsys, corruption == "truncated", *again)
        assert code == 2
        said_in_one_line(said, status)
        assert said.strip().endswith("restore it from a copy, or start afresh with a new --out")
    assert files_of(run) == before


# --- nodes: `dpa up --resume`, a sim started on its own -----------------------------------------

UP = {
    "dpa_up": {"ros__parameters": {"record": False, "detector": False, "timeout_s": 120.0}},
    "dpa_sim": {"ros__parameters": {"num_envs": 4, "max_episode_steps": 50}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 1024,
            "eval_every": 0,
            "ppo": {"num_steps": 32, "num_minibatches": 2, "update_epochs": 1, "update_backend": "eager"},
        }
    },
}


@pytest.mark.nodes
def test_dpa_up_resume_with_no_usable_learner_checkpoint_stops_at_once_without_a_report(tmp_path):
    """Not three restarts of a learner that cannot start, then exit 1 and a report as if the
    run were whole: the run stops at the learner's first death, saying why in one line."""
    out = tmp_path / "run"
    (out / "learner").mkdir(parents=True)
    (out / "experiment.yaml").write_text(yaml.safe_dump(UP))
    (out / contract.RUN_FILE).write_text(json.dumps({"state": "running", "commit": ""}))
    checkpoint = out / "learner" / contract.CHECKPOINT_FILE
    checkpoint.write_bytes(random.Random(0).randbytes(3000))
    done = dpa("up", "--resume", str(out), timeout=180)
    assert done.returncode == 2, done.stdout + done.stderr
    said_in_one_line(done.stdout + done.stderr, checkpoint)
    assert (
        f"[dpa up] stopping the nodes: learner_node: {checkpoint} is not a learner checkpoint: not a "
        "torch file (damaged, or another kind of file?), and checkpoint.prev.pt is missing: restore it "
        "from a copy, or start afresh with a new --out"
    ) in done.stdout
    assert "restart" not in done.stdout and "learner_node (3)" in done.stdout
    assert checkpoint.read_bytes() == random.Random(0).randbytes(3000)
    assert json.loads((out / contract.RUN_FILE).read_text())["state"] == "running"
    assert not (out / "report").exists()


@pytest.mark.nodes
def test_a_sim_started_on_a_progress_file_it_cannot_use_stops_in_one_line(tmp_path, domain_id):
    path = tmp_path / SIM_PROGRESS
    path.write_bytes(b'{"env_steps": 96, "step_id": 2')  # cut short, and no file before it
    started = subprocess.run(
        [sys.executable, "-m", "dpa_sim.sim_node", "--ros-args", "-p", f"progress_file:={path}"],
        env=isolated_env(domain_id), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert started.returncode == UNUSABLE_FILE, started.stderr
    said_in_one_line(started.stderr, path)
    assert f"sim_node: {path} is not a sim progress file: not JSON (truncated or damaged?)" in started.stderr
    assert path.read_bytes() == b'{"env_steps": 96, "step_id": 2'


# --- the archive: `dpa archive`, `dpa report`, `dpa recheck` ------------------------------------

TRIAL = {  # a finished run with evaluations, as a sweep's cell
    "dpa_sim": {"ros__parameters": {"num_envs": 4, "max_episode_steps": 40, "seed": 1}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 512,
            "eval_every": 256,
            "ppo": {
                "num_steps": 16,
                "num_minibatches": 2,
                "update_epochs": 1,
                "seed": 1,
                "update_backend": "eager",
            },
        }
    },
    "dpa_evaluator": {"ros__parameters": {"eval_episodes": 1}},
}


@pytest.fixture(scope="module")
def archived(tmp_path_factory, slow):
    """(a sweep folder with one finished cell, lam-0/seed-1, and the archive dpa archive made of it)."""
    root = tmp_path_factory.mktemp("archived")
    trial = root / "sweep" / "lam-0" / "seed-1.yaml"
    trial.parent.mkdir(parents=True)
    trial.write_text(yaml.safe_dump(TRIAL))
    done = dpa("train", "--config", str(trial), "--out", str(trial.with_suffix("")), "--quiet")
    assert done.returncode == 0, done.stderr
    assert archive_sweep(root / "sweep", root / "archive").added == ["lam-0/seed-1"]
    return root / "sweep", root / "archive"


# The files the report reads of an archived run, each with a whole file of the wrong kind.
ARCHIVED = {
    contract.RUN_FILE: contract.CONFIG_FILE,
    contract.CONFIG_FILE: contract.RUN_FILE,
    contract.EVAL_FILE: TRAINING_FILE,
    TRAINING_FILE: contract.RUN_FILE,
}


@pytest.mark.parametrize("corruption", CORRUPTIONS)
@pytest.mark.parametrize("name", ARCHIVED)
def test_an_archived_file_damaged_is_refused_by_the_report_naming_it(tmp_path, archived, name, corruption):
    archive = tmp_path / "archive"
    shutil.copytree(archived[1], archive)
    cell = archive / "lam-0" / "seed-1"
    damage(cell / name, corruption, (cell / ARCHIVED[name]).read_bytes())
    before = files_of(cell)
    with pytest.raises((StateFileError, RecordLogError)) as refused:
        experiment_results(archive)
    said_in_one_line(str(refused.value), cell / name)
    assert files_of(cell) == before


@pytest.mark.parametrize("name", [contract.RUN_FILE, contract.CONFIG_FILE, contract.EVAL_FILE])
def test_a_run_with_a_damaged_file_is_left_out_of_the_archive_naming_it(tmp_path, archived, name):
    sweep = tmp_path / "sweep"
    shutil.copytree(archived[0], sweep)
    damage(sweep / "lam-0" / "seed-1" / name, "truncated", b"")
    outcome = archive_sweep(sweep, tmp_path / "archive")
    (left_out,) = outcome.unreadable
    assert left_out.startswith("lam-0/seed-1 (") and not outcome.added
    said_in_one_line(left_out, sweep / "lam-0" / "seed-1" / name)
    assert not (tmp_path / "archive" / "lam-0" / "seed-1").exists()


def test_dpa_report_and_dpa_recheck_on_a_damaged_archive_stop_in_one_line(tmp_path, archived):
    archive = tmp_path / "archive"
    shutil.copytree(archived[1], archive)
    evaluations = archive / "lam-0" / "seed-1" / contract.EVAL_FILE
    bad = damage(evaluations, "truncated", b"")
    report = dpa("report", f"A={archive}", "--out", str(tmp_path / "report"))
    assert report.returncode == 2 and report.stderr.strip().splitlines() == [
        f"dpa report: {evaluations} is cut short: its last line has no end (truncated?): restore the "
        "file from the archive's history, or leave its run out"
    ]
    recheck = dpa("recheck", str(archive), "lam-0/seed-1", "--steps", "256")
    assert recheck.returncode == 2
    said_in_one_line(recheck.stderr, evaluations)
    assert evaluations.read_bytes() == bad and not (tmp_path / "report").exists()
