"""The continual learner on the real sim core, in lockstep as the nodes run it."""

import shutil

import numpy as np
import pytest
import torch

from dpa_learner.config import (
    AnchorConfig,
    BCReplayConfig,
    ConsolidationConfig,
    EWCConfig,
    LearnerConfig,
    PPOConfig,
)
from dpa_learner.continual_learner import ContinualLearner
from dpa_msgs_py.records import TIMING_FIELDS, BatchShape
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession


def config(
    total=1536,
    lam=1.0,
    tau=-1e9,
    eval_every=0,
    consolidation=False,
    task_input=False,
    ewc=False,
    bc_replay=False,
    **anchor,
) -> LearnerConfig:
    """eval_every 0: candidates scored by their training returns (the evaluated path is below).
    consolidation: a Policy Consolidation cascade of 3 policies. task_input: the policy sees
    the task (vanilla or bigleg) beside the state. ewc, bc_replay: those baselines on."""
    return LearnerConfig(
        total_env_steps=total,
        eval_every=eval_every,
        task_input=task_input,
        # eager: these scenarios (which candidate is saved when) are laid out on eager's numbers;
        # the compiled update has its tests in test_update_backend.py
        ppo=PPOConfig(num_steps=64, num_minibatches=4, update_epochs=2, update_backend="eager"),
        anchor=AnchorConfig(lam=lam, tau=[tau, tau], good_window=2, **anchor),
        consolidation=ConsolidationConfig(enabled=consolidation, depth=3),
        ewc=EWCConfig(enabled=ewc, lam=100.0),
        bc_replay=BCReplayConfig(enabled=bc_replay, buffer_size=500),
    )


def shape(num_envs: int) -> BatchShape:
    """The shape of the sim's batches of `num_envs` cheetahs (obs and action widths from the sim)."""
    return SimSession(SimConfig(num_envs=num_envs)).current.batch.shape


def run(
    tmp_path, name, seed=0, lam=1.0, tau=-1e9, reset_at=None, drive="on_batch", task_input=False, **anchor
):
    """drive: 'on_batch', 'act+digest' (learner_node's way: digest after the actions are out)
    or 'act' (digest left to the next act). `anchor`: more of the anchor's config."""
    rows = []
    sim = SimSession(SimConfig(num_envs=4, seed=seed, max_episode_steps=50, switch_every=768))
    learner = ContinualLearner(
        config(lam=lam, tau=tau, task_input=task_input, **anchor),
        shape(4),
        tmp_path / name,
        on_metrics=rows.append,
    )
    batch, k = sim.current.batch, 0
    while not learner.done:
        actions = learner.on_batch(batch) if drive == "on_batch" else learner.act(batch)
        if drive == "act+digest":
            learner.digest()
        k += 1
        batch = sim.reset()[0].batch if k == reset_at else sim.step(actions).batch
    return rows, learner


def strip(rows):
    return [{k: v for k, v in r.as_row().items() if k not in TIMING_FIELDS} for r in rows]


def test_same_seed_same_metrics_other_seed_other_metrics(tmp_path):
    a, _ = run(tmp_path, "a")
    b, _ = run(tmp_path, "b")
    c, _ = run(tmp_path, "c", seed=1)
    assert strip(a) == strip(b)
    assert strip(a) != strip(c)


@pytest.mark.parametrize("drive", ["act+digest", "act"])
def test_digesting_after_the_actions_are_out_gives_the_same_numbers(tmp_path, drive):
    # Switch at 768, reset at batch 100: the deferred bookkeeping meets both kinds of cut.
    expected, a = run(tmp_path, "whole", reset_at=100)
    rows, b = run(tmp_path, drive, reset_at=100, drive=drive)
    assert strip(rows) == strip(expected) and len(rows) == 6
    assert [r.task for r in rows] == ["vanilla"] * 3 + ["bigleg"] * 3
    assert b.env_steps == a.env_steps and b.task == a.task
    assert [e.id for e in b.store.list()] == [e.id for e in a.store.list()]


def test_anchor_of_the_previous_task_penalises_after_the_switch(tmp_path):
    rows, learner = run(tmp_path, "dpa")
    assert [r.task for r in rows] == ["vanilla"] * 3 + ["bigleg"] * 3
    before, after = rows[:3], rows[3:]
    assert all(r.anchor_lambda == 0.0 and r.anchors == "" for r in before)  # nothing to anchor to yet
    assert any(r.saved_anchor for r in before)  # good (tau very low): saved
    assert all(r.anchor_lambda == 1.0 and r.anchors.startswith("vanilla") for r in after)
    assert all(r.kl_anchor > 0 for r in after)
    assert learner.store.best("vanilla") is not None


def test_kl_target_adapts_lambda_to_the_measured_kl_after_each_update(tmp_path):
    rows, _ = run(tmp_path, "kl", lam=0.5, schedule="kl_target", kl_target=1e-4, kl_step=50.0)
    after = [r for r in rows if r.task == "bigleg"]
    assert after[0].anchor_lambda == 0.5  # lambda0 at the switch
    for now, following in zip(after, after[1:]):
        expected = max(0.0, now.anchor_lambda + 50.0 * (now.kl_anchor_after - 1e-4))
        assert following.anchor_lambda == pytest.approx(expected)
    assert len({r.anchor_lambda for r in after}) == len(after)  # it moved at every update


def test_the_policy_that_ends_a_block_is_evaluated_as_the_task_left(tmp_path):
    """Between two regular evaluations, a switch sends out the policy trained on the old task
    only: the evaluation at the end of that task's block."""
    published = []
    learner = ContinualLearner(
        config(eval_every=1000), shape(4), tmp_path / "end", on_policy=lambda w: published.append(w) or True
    )
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=50, switch_every=768))
    batch = sim.current.batch
    while not learner.done:
        batch = sim.step(learner.on_batch(batch)).batch
    # update 3 (768 env-steps) is the last on vanilla; it goes out when bigleg's first batch comes
    assert [(w.update, w.task) for w in published] == [(3, "vanilla"), (4, "bigleg"), (6, "bigleg")]
    assert published[0].env_steps == 768 and published[1].env_steps == 1024


def test_lambda_zero_is_plain_ppo_and_a_high_tau_saves_nothing(tmp_path):
    rows, learner = run(tmp_path, "ppo", lam=0.0, tau=1e9)
    assert all(r.anchor_lambda == 0.0 and r.saved_anchor == "" for r in rows)
    assert learner.store.list() == []


def test_a_reset_batch_is_not_taken_for_a_transition(tmp_path):
    rows, learner = run(tmp_path, "reset", reset_at=10)
    assert learner.env_steps == 1536 and len(rows) == 6
    assert all(np.isfinite(r.value_loss) for r in rows)


def test_wrong_batch_size_is_refused(tmp_path):
    learner = ContinualLearner(config(), shape(3), tmp_path / "x")
    with pytest.raises(ValueError, match="num_envs=4"):
        learner.on_batch(SimSession(SimConfig(num_envs=4)).current.batch)


@pytest.mark.parametrize(
    "options",
    [{}, {"consolidation": True}, {"task_input": True}, {"ewc": True}, {"bc_replay": True}],
    ids=["ppo", "policy-consolidation", "task-input", "ewc", "bc-replay"],
)
def test_resuming_a_checkpoint_continues_the_same_learning(tmp_path, options):
    """A learner rebuilt from the checkpoint of update 3 acts and learns as the original goes on
    (with Policy Consolidation, its hidden policies and their optimiser too; with the task in
    the policy's input, through the switch to bigleg and its anchor; with EWC, the vanilla
    rollout its Fisher is taken on at the switch; with replay, its reservoir of vanilla states)."""
    losses = {"orig": [], "resumed": []}
    original = ContinualLearner(
        config(**options),
        shape(4),
        tmp_path / "store",
        checkpoint_path=tmp_path / "ckpt.pt",
        on_metrics=lambda r: losses["orig"].append((r.update, r.policy_loss, r.ewc_penalty, r.kl_replay)),
    )
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=50, switch_every=768))
    batch = sim.current.batch
    while original.updates < 3:
        actions = original.on_batch(batch)  # update 3 (and its checkpoint) happens in here
        if original.updates < 3:
            batch = sim.step(actions).batch
    # The checkpoint was written right before `original` acted on `batch`; the copy starts there,
    # with the anchor store as it was on disk then (as a node restarted after a kill finds it).
    shutil.copytree(tmp_path / "store", tmp_path / "store_at_kill")
    resumed = ContinualLearner(
        config(**options),
        shape(4),
        tmp_path / "store_at_kill",
        on_metrics=lambda r: losses["resumed"].append((r.update, r.policy_loss, r.ewc_penalty, r.kl_replay)),
    )
    resumed.resume(tmp_path / "ckpt.pt")
    assert (resumed.updates, resumed.env_steps, resumed.task) == (3, 768, "vanilla")
    np.testing.assert_array_equal(resumed.on_batch(batch), actions)
    for _ in range(2 * 64):  # two more updates, both fed the same stream
        batch = sim.step(actions).batch
        actions = original.on_batch(batch)
        np.testing.assert_array_equal(resumed.on_batch(batch), actions)
    assert losses["resumed"] == losses["orig"][3:] and len(losses["resumed"]) == 2
    # EWC's penalty and replay's KL come in after the switch (the resumed run's updates are bigleg's)
    engaged = [(ewc is not None, replay is not None) for _, _, ewc, replay in losses["resumed"]]
    assert engaged == [(options.get("ewc", False), options.get("bc_replay", False))] * 2


def test_a_policy_that_sees_the_task_is_told_the_batch_task_and_anchored_on_the_old_one(tmp_path):
    rows, learner = run(tmp_path, "task-input", task_input=True)
    blind, _ = run(tmp_path, "task-blind")
    assert [r.task for r in rows] == ["vanilla"] * 3 + ["bigleg"] * 3
    policy = learner.ppo.policy
    assert policy.task_names == ("vanilla", "bigleg") and policy.input_dim == policy.obs_dim + 2
    # The last rollouts were bigleg's: every stored input carries bigleg's one-hot.
    stored = learner.buffer.obs.reshape(-1, policy.input_dim)
    torch.testing.assert_close(stored[:, -2:], torch.tensor([0.0, 1.0]).expand(len(stored), 2))
    # The anchor is vanilla's, a copy that knows the tasks too, and it penalises on bigleg.
    assert learner.anchor_tasks == ["vanilla"] and learner.anchors[0].policy.task_names == policy.task_names
    assert all(r.kl_anchor > 0 for r in rows[4:])
    assert strip(rows) != strip(blind)  # the input is not ignored


def test_a_checkpoint_for_other_envs_is_refused(tmp_path):
    learner = ContinualLearner(config(), shape(4), tmp_path / "a", checkpoint_path=tmp_path / "ckpt.pt")
    learner.checkpoint(tmp_path / "ckpt.pt")
    other = ContinualLearner(config(), shape(2), tmp_path / "b")
    with pytest.raises(ValueError, match="for 4 envs"):
        other.resume(tmp_path / "ckpt.pt")


def test_a_checkpoint_with_or_without_a_cascade_is_refused_by_the_other_config(tmp_path):
    for saved, loaded in ((False, True), (True, False)):
        learner = ContinualLearner(config(consolidation=saved), shape(4), tmp_path / "a")
        learner.checkpoint(tmp_path / "ckpt.pt")
        other = ContinualLearner(config(consolidation=loaded), shape(4), tmp_path / "b")
        with pytest.raises(ValueError, match="consolidation cascade"):
            other.resume(tmp_path / "ckpt.pt")


@pytest.mark.parametrize("consolidation", [False, True], ids=["ppo", "with-policy-consolidation"])
def test_warm_start_restores_the_last_policy_before_a_flip(tmp_path, consolidation):
    """The policy restored is the one whose rollout ran upright (before the update that
    made the policy that flipped), the hidden policies of a cascade with it."""
    cfg = config(total=256 * 4, consolidation=consolidation)
    cfg.warm_start.enabled, cfg.warm_start.rate_limit = True, 0.2
    rows = []
    learner = ContinualLearner(cfg, shape(4), tmp_path / "w", on_metrics=rows.append)
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=1000))
    batch, k = sim.current.batch, 0

    def learning_state():
        cascade = learner.ppo.cascade
        hidden = {} if cascade is None else {f"cascade.{n}": v for n, v in cascade.means.state_dict().items()}
        return {n: v.clone() for n, v in (learner.ppo.policy.state_dict() | hidden).items()}

    while not learner.done:
        actions = learner.on_batch(batch)
        k += 1
        if learner.updates == 1 and k == 64 + 1:  # the policy that will gather the upright 2nd rollout
            kept = learning_state()
        if learner.updates == 2 and k == 2 * 64 + 1:  # after the 2nd update: flip every env over
            flipped = learning_state()
            for i in range(4):
                q = sim.core.data(i).qpos.copy()
                q[1], q[2] = -0.6, np.pi
                sim.core.set_state(i, q, np.zeros(9))
        batch = sim.step(actions).batch
    assert [r.warm_started for r in rows[:2]] == [False, False] and rows[1].flip_rate <= 0.2
    assert rows[2].flip_rate > 0.2 and rows[2].warm_started and rows[2].policy_loss is None
    assert rows[3].flip_rate > 0.2 and rows[3].warm_started  # still on its back: still flipping
    restored = learning_state()
    weights = [n for n in kept if n.startswith(("actor", "critic", "cascade"))]
    assert any(n.startswith("cascade") for n in weights) == consolidation
    for name in weights:
        assert torch.equal(restored[name], kept[name]), name
    assert not all(torch.equal(flipped[n], kept[n]) for n in weights)  # the 2nd update moved it


def test_a_corrupt_anchor_file_is_skipped_and_learning_goes_on(tmp_path, caplog):
    store = tmp_path / "store"
    rows = []
    learner = ContinualLearner(config(), shape(4), store, on_metrics=rows.append)
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=50, switch_every=768))
    batch = sim.current.batch
    while learner.env_steps < 768 - 4:  # the next batch the learner sees is the switch
        batch = sim.step(learner.on_batch(batch)).batch
    assert batch.task == "bigleg" and learner.store.list()
    for entry in learner.store.list():  # break every weight file right before the switch
        (store / entry.file).write_bytes(b"not a torch file")
    with caplog.at_level("WARNING"):
        while not learner.done:
            batch = sim.step(learner.on_batch(batch)).batch
    assert "cannot be used" in caplog.text
    after = [r for r in rows if r.task == "bigleg"]
    assert after and all(r.anchors == "" and r.anchor_lambda == 0.0 for r in after)


def test_published_policies_are_scored_by_their_own_evaluation_on_the_trained_task(tmp_path):
    """Policies go out every eval_every env-steps and at the end; a candidate is stored only
    when its deterministic evaluation on the task being trained comes back and reaches tau,
    and the switch's anchor is chosen after those evaluations (must_wait until then)."""
    from dpa_msgs_py.records import EvalResult

    published, rows = [], []
    learner = ContinualLearner(
        config(tau=100.0, eval_every=256),
        shape(4),
        tmp_path / "ev",
        on_metrics=rows.append,
        on_policy=lambda w: published.append(w) or True,
    )
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=50, switch_every=768))
    batch = sim.current.batch

    def result(w, task, ret, deterministic=True):
        return EvalResult(
            w.eval_index,
            w.env_steps,
            w.update,
            w.task,
            task,
            deterministic,
            8,
            ret,
            1.0,
            ret - 1,
            ret + 1,
            ret,
            0.0,
        )

    waited = False
    while not learner.done:
        if learner.must_wait(batch):
            waited = True
            for w in published:  # the evaluations come back: other body and stochastic ignored
                assert learner.on_eval(result(w, "bigleg", 1e6)) == ""
                assert learner.on_eval(result(w, w.task, 1e6, deterministic=False)) == ""
                learner.on_eval(result(w, w.task, 50.0 + w.eval_index * 100))
            published.clear()
            assert not learner.must_wait(batch)
        batch = sim.step(learner.on_batch(batch)).batch
    # published after every update (256, 512, ...); vanilla's three were evaluated at the switch
    assert [w.env_steps for w in published] == [
        1024,
        1280,
        1536,
    ] and waited  # the first update on bigleg needed vanilla's evaluations
    assert all(r.saved_anchor == "" for r in rows)  # no training-scored candidates
    stored = sorted((e.score, e.task, e.id) for e in learner.store.list())
    assert [(score, task) for score, task, _ in stored] == [
        (150.0, "vanilla"),
        (250.0, "vanilla"),
    ]  # 50 < tau
    assert all(r.anchors == stored[-1][2] for r in rows if r.task == "bigleg")  # the best one


def test_without_evaluation_an_unchanged_score_is_not_stored_again(tmp_path):
    rows = []
    learner = ContinualLearner(config(tau=-1e9), shape(4), tmp_path / "same", on_metrics=rows.append)
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=1000))  # no episode ends
    batch = sim.current.batch
    while not learner.done:
        batch = sim.step(learner.on_batch(batch)).batch
    assert learner.store.list() == []  # no return estimate at all: nothing to score

    rows.clear()
    learner = ContinualLearner(config(tau=-1e9), shape(4), tmp_path / "few", on_metrics=rows.append)
    sim = SimSession(SimConfig(num_envs=4, seed=0, max_episode_steps=200))  # ends once per 800 env-steps
    batch = sim.current.batch
    while not learner.done:
        batch = sim.step(learner.on_batch(batch)).batch
    scores = [r.good_return_mean for r in rows]
    saved = [r.saved_anchor for r in rows]
    assert len(set(s for s in scores if s is not None)) < len([s for s in scores if s is not None])  # repeats
    assert sum(bool(x) for x in saved) == len({s for s in scores if s is not None})
