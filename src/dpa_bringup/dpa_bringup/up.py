"""`dpa up`: the whole system as processes, for machines without `ros2 launch`.

    dpa up --config config/experiments/default.yaml --out runs/demo

One experiment file holds every node's ROS parameters (sections dpa_sim, dpa_learner,
dpa_detector, dpa_recorder) and this runner's own (dpa_up). The nodes run on a ROS domain
of their own with localhost-only discovery. The run ends when the learner has done its
env-steps (or on Ctrl-C); the nodes are stopped, the recorder last, and the bag is analysed
into a report. The output folder:

    OUT/params.yaml   the parameters every node got     OUT/logs/   one log per node
    OUT/learner/      metrics.jsonl, anchors/, checkpoint OUT/bag/    the rosbag2 splits
    OUT/report/       returns.png, flips.png, summary.md, summary.json
"""

from __future__ import annotations

import shutil
import sys
import time
from collections import Counter
from pathlib import Path

from dpa_bringup.graph_client import GraphClient
from dpa_bringup.node_group import NodeDied, NodeGroup, NodeRefused, Respawn, start_plan
from dpa_bringup.run_lock import run_holding
from dpa_bringup.run_plan import RunFolders, RunPlan, up_plan
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events, update_stats_from_event
from dpa_msgs_py.params import ConfigError
from dpa_msgs_py.record_log import read_metrics
from dpa_msgs_py.records import MalformedRecord, UpdateStats
from dpa_recorder.recorder_config import RecorderConfig
from dpa_runtime import float_kernels
from dpa_runtime.exit_codes import NO_SPACE_ERRNOS
from dpa_runtime.run_status import FINISHED, RUNNING, RunStatus, read_status, source_commit, write_status
from dpa_runtime.state_file import RESTORE_OR_START_AFRESH, StateFileError

RECORDER_WAIT_S = 60.0  # a recorder's start on a busy machine takes seconds, not this


def _update_stats(msg) -> UpdateStats | None:
    """The last update of a /dpa/learner/stats message (None when it does not decode)."""
    try:
        return update_stats_from_event(decode_events(msg)[-1])
    except (MalformedRecord, IndexError):
        return None


class Progress:
    """The live line: env-steps, the sim's task, the last mean return, events so far."""

    def __init__(self, client: GraphClient, total_steps: int) -> None:
        self.total = total_steps
        self.task = client.collect(contract.TASK, lambda m: m.data)
        self.updates = client.collect(contract.LEARNER_STATS, _update_stats)
        self.changes = client.collect(contract.TASK_CHANGE, decode_events)
        self.flips = client.collect(contract.FLIP, decode_events)
        self._shown = ""

    def show(self) -> None:
        """Rewrite the line in place, only when it changed (so a log file stays short)."""
        line = self.line()
        if line != self._shown:
            print(f"\r[dpa up] {line}", end="", file=sys.stderr, flush=True)
            self._shown = line

    def line(self) -> str:
        updates = [u for u in list(self.updates) if u is not None]
        steps = updates[-1].env_steps if updates else 0
        # Most updates finish no episode; show the last one that did.
        ret = next(
            (u.episode_return_mean for u in reversed(updates) if u.episode_return_mean is not None), None
        )
        per_method = Counter(e.name for group in list(self.changes) for e in group)
        flips = sum(e.name == "flip" for group in list(self.flips) for e in group)
        changes = " ".join(f"{m}:{n}" for m, n in sorted(per_method.items())) or "none"
        return (
            f"{steps:>9}/{self.total} env-steps | task {self.task[-1] if self.task else '?'} "
            f"| return {'n/a' if ret is None else f'{float(ret):.1f}'} | changes {changes} | flips {flips}"
        )


def _say(text: str) -> None:
    print(f"[dpa up] {text}", flush=True)


def run_up(config: str | Path | None, out: str | Path, resume: bool = False) -> int:
    """One experiment's nodes until the learner is done. With `resume`, the stopped or crashed
    run in `out` goes on (its experiment file, its learner checkpoint, the sim's progress
    file, more splits in its bag) and `config` is not used. The run holds `out`'s lock
    (`run_lock`) from its first check to its report."""
    return run_holding(Path(out), "dpa up", lambda: _run_up(config, Path(out), resume))


def _run_up(config: str | Path | None, out: Path, resume: bool) -> int:
    folders = RunFolders(out)
    try:
        status = read_status(folders.root)
    except StateFileError as err:
        return _refuse(f"{err}: {RESTORE_OR_START_AFRESH}")
    if resume:
        if status is None or not folders.experiment.exists():
            return _refuse(
                f"{folders.root} is not a run of dpa up (no {contract.RUN_FILE} and experiment.yaml)"
            )
        if status.state == FINISHED:
            print(f"dpa up: {folders.root} is finished; nothing to resume", file=sys.stderr)
            return 0
        config = folders.experiment
    config = Path(config)
    try:
        plan = up_plan(config, folders)
    except (ConfigError, ValueError) as err:
        return _refuse(err)
    if not resume and (folders.learner.exists() or folders.bag.exists()):
        return _refuse(f"{folders.root} holds an earlier run; choose another --out (or --resume it)")
    try:
        float_kernels.use(plan.learner.float_kernels)  # every node inherits it
    except float_kernels.FloatKernelsError as err:
        return _refuse(err)
    folders.root.mkdir(parents=True, exist_ok=True)
    if resume:
        status.resumes += 1
    else:
        shutil.copyfile(config, folders.experiment)
        status = RunStatus(RUNNING, source_commit(), total_env_steps=plan.learner.total_env_steps)
    status.commit = status.commit or source_commit()
    write_status(folders.root, status)
    plan.write_params(folders.params)
    t0 = time.monotonic()
    code = _supervise(plan, folders, resume)
    status.wall_s += time.monotonic() - t0
    status.env_steps = _learned_env_steps(folders)
    rollout = plan.learner.ppo.num_steps * plan.sim.num_envs
    if code == 0 and status.env_steps + rollout > plan.learner.total_env_steps:
        status.state = FINISHED  # the learner stops once no whole rollout fits any more
    write_status(folders.root, status)
    if code == REFUSED:  # a node could not go on from its files: nothing new to analyse
        return code
    if plan.up.record and plan.up.analyse and folders.bag.exists():
        if code:
            _say("the run did not finish: its report covers the part that ran")
        analysed = _analyse(folders)  # an empty bag (a node died at once) cannot be analysed
        code = code or analysed  # the first failure is the run's exit code
    _say(f"bag: {folders.bag}" if plan.up.record else "no bag (record: false)")
    if (folders.report / "summary.md").exists():
        _say(f"plots: {folders.report / 'returns.png'}, {folders.report / 'flips.png'}")
        _say(f"table: {folders.report / 'summary.md'} (and summary.json)")
    if folders.videos.is_dir():
        videos = sorted(folders.videos.glob("*.mp4"))
        _say(f"videos: {folders.videos} ({', '.join(v.name for v in videos) or 'none yet'})")
    return code


REFUSED = 2  # the exit code of a run refused, before or at its start


def _refuse(reason: object) -> int:
    print(f"dpa up: {reason}", file=sys.stderr)
    return REFUSED


def _supervise(plan: RunPlan, folders: RunFolders, resume: bool) -> int:
    """The nodes from their start to the learner's end (or a stop); 0, 1 (failed), REFUSED (a
    node could not use a file it goes on from) or 130 (Ctrl-C)."""
    up = plan.up
    respawn = Respawn(up.max_restarts, up.restart_backoff_s) if up.max_restarts else None
    code, t0 = 0, time.monotonic()
    with NodeGroup(folders.logs, respawn=respawn, on_restart=lambda line: _say(f"\n{line}")) as nodes:
        _say(f"ROS domain {nodes.domain_id} (localhost only); output in {folders.root}")
        with GraphClient("dpa_up", domain_id=nodes.domain_id) as client:
            try:
                recording = lambda: _wait_for_recorder(client, plan.recorder)  # noqa: E731
                learner = start_plan(nodes, plan, folders.params, resume, recording)[contract.LEARNER_NODE]
                _say(
                    ("resumed: " if resume else "started ")
                    + ", ".join(f"{n.name} (pid {n.proc.pid})" for n in nodes.nodes)
                    + f"; logs in {folders.logs}"
                )
                progress = Progress(client, plan.learner.total_env_steps)
                nodes.wait(learner, progress.show, up.timeout_s or None, period_s=0.5)
                print(file=sys.stderr)
                _say(f"run complete in {time.monotonic() - t0:.0f} s")
            except KeyboardInterrupt:
                print(file=sys.stderr)
                _say(f"interrupted: stopping the nodes (go on with: dpa up --resume {folders.root})")
                code = 130
            except NodeRefused as err:  # starting it again cannot help: the run stops now
                print(file=sys.stderr)
                _say(f"stopping the nodes: {err}")
                code = REFUSED
            except (TimeoutError, NodeDied) as err:
                print(file=sys.stderr)
                _say(
                    f"a node died for good: {err}"
                    if isinstance(err, NodeDied)
                    else f"{err}: stopping the nodes"
                )
                code = 1
        stopped = nodes.stop()
        _say("stopped: " + ", ".join(f"{name} ({rc})" for name, rc in stopped.items()))
        restarted = {name: n for name, n in nodes.restarts().items() if n}
        if restarted:
            _say("restarts: " + ", ".join(f"{name} {n}" for name, n in restarted.items()))
    return code


def _wait_for_recorder(client: GraphClient, recorder: RecorderConfig) -> None:
    """Until the recorder has subscribed to the DPA topics it records, which it does at its
    start (see recorder_node): the nodes started after it then lose no message to the bag.
    A recorder that is not there in RECORDER_WAIT_S is said, and the run goes on."""
    topics = [t for t in recorder.topics if t in contract.TOPICS]
    try:
        client.wait_for(
            lambda: all(client.node.count_subscribers(t) for t in topics),
            RECORDER_WAIT_S,
            f"the recorder's subscriptions to {topics}",
        )
    except TimeoutError as err:
        _say(f"{err}: going on, but the bag may miss the first messages")


def _learned_env_steps(folders: RunFolders) -> int:
    """The env-steps of the learner's last logged update (0 before the first)."""
    rows = read_metrics(folders.learner / contract.METRICS_FILE) if folders.learner.exists() else []
    return rows[-1].env_steps if rows else 0


def _analyse(folders: RunFolders) -> int:
    """OUT/report from OUT/bag: 0 written, 1 no episode in it, 2 no readable bag."""
    from dpa_analysis import NotABag, analyse_bags, write_report
    from dpa_analysis.report import closing_lines

    if folders.report.exists():
        shutil.rmtree(folders.report)
    try:
        analysis = analyse_bags([folders.bag])
    except NotABag as err:
        _say(f"no report: {err}")
        return 2
    for warning in analysis.data[0].warnings:
        _say(f"analysis warning: {warning}")
    try:
        files = write_report(analysis, folders.report)
    except OSError as err:
        if err.errno not in NO_SPACE_ERRNOS:
            raise
        _say(f"no report: cannot write {err.filename or folders.report}: {err.strerror}")
        return 2
    for line in closing_lines(analysis):
        _say(line)
    if files.eval_plot is not None:
        _say(f"evaluation plot: {files.eval_plot}")
    return 0 if analysis.data[0].episodes else 1
