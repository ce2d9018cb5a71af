"""`dpa sweep` with in-process trials one after another: resuming an interrupted sweep, a trial
killed mid-run resumed by the sweep, not restarted, variants and references; and a sweep of
`dpa up` runs (every node, through ROS). The sweeps on Ray: test_sweep_ray.py."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from test_up import TINY as UP_TINY  # dpa up's tiny experiment

from dpa_msgs_py import contract

pytestmark = [pytest.mark.nodes, pytest.mark.slow]  # sweeps of trainings and of `dpa up` runs

TINY = {
    "dpa_sweep": {
        "ros__parameters": {"seeds": [2], "lambdas": [0.0], "kl_targets": [0.0001], "in_process": True}
    },
    "dpa_sim": {"ros__parameters": {"num_envs": 4, "max_episode_steps": 100, "switch_every": 512}},
    "dpa_learner": {
        "ros__parameters": {
            "total_env_steps": 1024,
            "eval_every": 256,
            "checkpoint_every_s": 0.0,
            # eager: what is tested here is the sweep; each trial process would otherwise build
            # its compiled graphs first (the compiled update's numbers: test_update_backend,
            # test_learner_node, test_main_job)
            "ppo": {"num_steps": 32, "num_minibatches": 4, "update_epochs": 2, "update_backend": "eager"},
            "anchor": {"tau": [-1.0e9, -1.0e9], "good_window": 2},
        }
    },
    "dpa_evaluator": {"ros__parameters": {"eval_episodes": 1, "max_episode_steps": 100}},
}
RUNS = ("lam-0/seed-2", "kl-0.0001/seed-2")  # two trials: side by side on Ray


def sweep(config, out, *flags, timeout=600):
    return subprocess.run(
        ["dpa", "sweep", "--config", str(config), "--out", str(out), *flags],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def start_sweep(config, out, *flags, **popen) -> subprocess.Popen:
    """`dpa sweep` in the background, its output in one pipe."""
    command = ["dpa", "sweep", "--config", str(config), "--out", str(out), *flags]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **popen)


def rows(path):
    untimed = (json.loads(line) for line in path.read_text().splitlines())
    return [{k: v for k, v in r.items() if k not in ("env_steps_per_s", "wall_s")} for r in untimed]


def write(tmp_path, doc):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _train_pid(run_dir: Path) -> int | None:
    """The pid of the `dpa train` process writing `run_dir`, if one runs."""
    for proc in Path("/proc").iterdir():
        try:
            args = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"train" in args and str(run_dir).encode() in args:
            return int(proc.name)
    return None


def test_a_trial_killed_mid_run_is_resumed_by_the_sweep(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_sweep"]["ros__parameters"].update(seeds=[3], kl_targets=[])
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 4096
    config = write(tmp_path, doc)
    out = tmp_path / "sweep"
    run_dir = out / "lam-0" / "seed-3"
    proc = start_sweep(config, out, "--serial")
    deadline = time.monotonic() + 300
    while not (run_dir / contract.RUN_CHECKPOINT_FILE).exists() or (pid := _train_pid(run_dir)) is None:
        assert time.monotonic() < deadline and proc.poll() is None, "no checkpoint came"
        time.sleep(0.05)
    # `dpa progress` names the process on the folder (the lock's holder, from the kernel)
    look = subprocess.run(["dpa", "progress", str(out)], capture_output=True, text=True, timeout=60)
    assert look.returncode == 0 and f"| lam-0/seed-3 | running (pid {pid}) |" in look.stdout, look
    os.kill(pid, signal.SIGKILL)
    output, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, output
    status = json.loads((run_dir / contract.RUN_FILE).read_text())
    assert (status["state"], status["resumes"]) == ("finished", 1)
    look = subprocess.run(["dpa", "progress", str(out)], capture_output=True, text=True, timeout=60)
    assert "| lam-0/seed-3 | finished | 4,096 / 4,096 | 100 % |" in look.stdout, look
    assert look.stdout.rstrip().endswith("1 run: 1 finished")
    log = (out / "lam-0" / "seed-3.trial.log").read_text()
    assert log.count("--- attempt") == 2 and "--resume" in log.split("--- attempt 2")[1]
    steps = [r["env_steps"] for r in rows(run_dir / contract.METRICS_FILE)]
    assert steps == list(range(128, 4097, 128))  # every update once


def test_variants_and_references_make_their_runs_and_a_bad_setting_is_refused_before_any_is_written(
    tmp_path, capsys
):
    from dpa_bringup.sweep import run_sweep
    from dpa_bringup.sweep_config import SweepRunner

    doc = yaml.safe_load(yaml.safe_dump(TINY))
    doc["dpa_sweep"]["ros__parameters"].update(
        seeds=[3],
        lambdas=[],
        kl_targets=[],
        variants=[
            "careful: {dpa_sim: {flip: {terminate_on_flip: true}}, dpa_learner: {ppo: {init_log_std: -1.0}}}",
        ],
        references=["bigleg"],
    )
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 1024
    result = sweep(write(tmp_path, doc), tmp_path / "out", "--serial", "--total-steps", "256")
    assert result.returncode == 0, result.stdout + result.stderr
    reference = json.loads((tmp_path / "out" / "ref-bigleg" / "seed-3" / "config.json").read_text())
    sim, learner = reference["dpa_sim"], reference["dpa_learner"]  # one block of bigleg alone
    assert (sim["initial_task"], sim["switch_every"], learner["total_env_steps"]) == ("bigleg", 0, 512)
    assert (sim["flip.terminate_on_flip"], learner["ppo.init_log_std"]) == (False, 0.0)  # the file's
    careful = json.loads((tmp_path / "out" / "careful" / "seed-3" / "config.json").read_text())
    sim, learner = careful["dpa_sim"], careful["dpa_learner"]
    assert (sim["flip.terminate_on_flip"], learner["ppo.init_log_std"]) == (True, -1.0)
    assert (sim["seed"], learner["ppo.seed"], learner["total_env_steps"]) == (3, 3, 256)
    # the report holds the runs against the experiment file's grid (settings x seeds)
    from dpa_bringup.cli import main
    from dpa_bringup.sweep_config import planned_runs

    doc["dpa_sweep"]["ros__parameters"]["seeds"] = [3, 4]
    wider = tmp_path / "wider.yaml"
    wider.write_text(yaml.safe_dump(doc))
    assert planned_runs(wider) == {"careful": [3, 4], "ref-bigleg": [3, 4]}
    assert main(["report", f"T={tmp_path / 'out'}={wider}", "--out", str(tmp_path / "report")]) == 0
    not_run = (
        "* Not run, of the experiment file's grid (or not finished): careful seed [4]; ref-bigleg seed [4]."
    )
    assert not_run in (tmp_path / "report" / "README.md").read_text()
    doc["dpa_sweep"]["ros__parameters"]["seeds"] = [3]

    for variant, says in (
        ("typo: {dpa_sim: {flip: {terminate_onflip: true}}}", "setting typo: unknown parameters"),
        ("lost: {dpa_simulator: {seed: 1}}", "unknown sections ['dpa_simulator']"),
        ("lam-0: {}", "a setting name is used twice"),
        ("bad/name: {}", "its name must be"),
        ("negative: {dpa_learner: {total_env_steps: -5}}", "total_env_steps must be >= 1"),
        ("mixed: {dpa_detector: {float_kernels: portable}}", "every node of a run runs the learner's"),
        ("fine: {dpa_sim: {switch_every: 0}}", "references need the experiment's switch_every"),
    ):
        doc["dpa_sweep"]["ros__parameters"].update(lambdas=[0.0], variants=[variant])
        if variant.startswith("fine"):
            doc["dpa_sim"]["ros__parameters"]["switch_every"] = 0
        assert run_sweep(write(tmp_path, doc), tmp_path / "refused", runner=SweepRunner(serial=True)) == 2, (
            variant
        )
        assert says in capsys.readouterr().err, variant
        assert not (tmp_path / "refused").exists(), variant

    # --variants picks settings of the file by name, in the file's order; an unknown one is refused
    from dpa_bringup.sweep_config import chosen_variants

    texts = ["none: {}", "terminate: {dpa_sim: {flip: {terminate_on_flip: true}}}", "low-std: {}"]
    assert chosen_variants(texts, ["low-std", "none"]) == [texts[0], texts[2]]
    assert chosen_variants(texts, None) == texts and chosen_variants(texts, []) == []
    doc["dpa_sweep"]["ros__parameters"].update(variants=texts)
    assert (
        run_sweep(
            write(tmp_path, doc),
            tmp_path / "refused",
            variants=["none", "lowstd"],
            runner=SweepRunner(serial=True),
        )
        == 2
    )
    assert "unknown variant(s) lowstd: the file has none, terminate, low-std" in capsys.readouterr().err
    assert not (tmp_path / "refused").exists()


@pytest.mark.timeout(600)  # two whole runs of every node; against a hang, as the sweep call's limit
def test_dpa_sweep_runs_each_setting_and_summarises_across_seeds(tmp_path):
    doc = yaml.safe_load(yaml.safe_dump(UP_TINY))
    doc["dpa_learner"]["ros__parameters"]["total_env_steps"] = 4096  # one block: what a sweep summarises
    # What the sweep adds is the runs and their summary: each run without the detector and the
    # evaluator (dpa up's own test runs them) starts two processes fewer on the two cores.
    doc["dpa_learner"]["ros__parameters"]["eval_every"] = 0
    doc["dpa_up"]["ros__parameters"]["detector"] = False
    doc["dpa_sweep"] = {"ros__parameters": {"seeds": [1, 2], "lambdas": [0.0, 1.0]}}
    out = tmp_path / "sweep"
    result = sweep(write(tmp_path, doc), out, "--lambdas", "1.0")  # dpa up runs: no in_process
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / "sweep.json").read_text())
    assert list(summary["settings"]) == ["lam-1"]  # the flag overrides the file's lambdas
    setting = summary["settings"]["lam-1"]
    assert setting["runs"] == 2 and [r["name"] for r in setting["runs_summary"]] == ["seed-1", "seed-2"]
    first_block = setting["across_runs"]["blocks"][0]
    assert first_block["task"] == "vanilla" and first_block["metrics"]["episodes"]["runs"] == 2
    derived = yaml.safe_load((out / "lam-1" / "seed-2.yaml").read_text())
    assert derived["dpa_learner"]["ros__parameters"]["ppo"]["seed"] == 2
    assert derived["dpa_learner"]["ros__parameters"]["anchor"]["lam"] == 1.0
    assert "lam-1" in (out / "sweep.md").read_text()
    from dpa_bringup.run_progress import FINISHED, sweep_progress  # `dpa progress` of `dpa up` trials

    runs = sweep_progress(out)
    assert [(r.run, r.state, r.env_steps, r.total_env_steps) for r in runs] == [
        (f"lam-1/seed-{n}", FINISHED, 4096, 4096) for n in (1, 2)
    ]
    assert all(r.env_steps_per_s for r in runs)  # read from the learner's own folder's metrics


def _learner_rows(run_dir: Path) -> int:
    path = run_dir / contract.UP_LEARNER_DIR / contract.METRICS_FILE
    return len(path.read_text().splitlines()) if path.exists() else 0


def test_ctrl_c_of_a_sweep_stops_its_trial_cleanly_and_the_sweep_goes_on_where_it_stopped(tmp_path):
    """`kill -INT` of a serial sweep of `dpa up` runs mid-trial: the trial is passed the signal
    and stops as on Ctrl-C (its nodes' exits clean, its bag closed), the run folder's lock is
    free and the sweep run again resumes it to the end, every update once."""
    from dpa_bringup.run_lock import hold_run_folder
    from dpa_recorder.bag_writer import completed_splits

    doc = yaml.safe_load(yaml.safe_dump(UP_TINY))
    doc["dpa_learner"]["ros__parameters"].update(total_env_steps=8192, eval_every=0)
    doc["dpa_up"]["ros__parameters"]["detector"] = False
    doc["dpa_sweep"] = {"ros__parameters": {"seeds": [1], "lambdas": [0.0]}}
    config, out = write(tmp_path, doc), tmp_path / "sweep"
    run_dir = out / "lam-0" / "seed-1"
    proc = start_sweep(config, out, "--serial")
    deadline = time.monotonic() + 240
    while _learner_rows(run_dir) < 2:
        assert time.monotonic() < deadline and proc.poll() is None, "the trial made no update"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "go on with the same command" in output, output
    trial_log = (out / "lam-0" / "seed-1.trial.log").read_text()
    stopped = trial_log.split("stopped: ")[1].splitlines()[0]
    assert "sim_node (0)" in stopped and "recorder_node (0)" in stopped, trial_log
    assert "Traceback" not in trial_log
    for split in completed_splits(run_dir / "bag"):  # closed: each opens
        assert (split / "metadata.yaml").is_file()
    with hold_run_folder(run_dir):  # nobody holds it any more
        pass
    again = sweep(config, out, "--serial")
    assert again.returncode == 0, again.stdout + again.stderr
    updates = [json.loads(line)["update"] for line in (run_dir / "learner" / contract.METRICS_FILE).open()]
    assert updates == list(range(1, 9))
