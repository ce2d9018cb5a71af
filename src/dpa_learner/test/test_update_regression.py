"""The PPO update's numbers, bit for bit: a few updates per setting against recorded values.

The expected values were recorded from commit ed5ea30 (the update before its loss terms were
parts). Any change of the update's arithmetic, however small, shows here: the order of the
terms' sums, a minibatch gathered otherwise, one extra random draw.

The updates run in a fresh Python on portable float kernels and one torch thread, so the
numbers are those of every x86-64 CPU (dpa_runtime.float_kernels) and not of this one's own
vectorised kernels. Run this file as a script to print what the current code gives.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest

# Per setting: the last update's PPOStats (floats as float.hex()), a sha256 of every update's
# stats, and one of the final parameters (the policy with its normaliser, and the cascade).
EXPECTED: dict[str, dict] = {
    "plain": {
        "last_stats": {
            "policy_loss": "-0x1.7d05600000000p-13",
            "value_loss": "0x1.eda9750000000p+8",
            "entropy": "0x1.6b94da4000000p+1",
            "kl_anchor": "0x0.0p+0",
            "approx_kl": "0x1.60c4000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x0.0p+0",
            "kl_anchor_after": "0x0.0p+0",
            "num_anchors": 0,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.14a6000000000p-8",
            "kl_hidden": None,
        },
        "every_stats": "1a4915f4c9f73e5e9f7524c75fc2a3d5028b968d79094f1b6b55fd2a6ce0af2e",
        "parameters": "78f00ad88503719f147fbd3caa6b1fb64a38d668146da0560f1b86994346ee0d",
    },
    "plain-unclipped": {
        "last_stats": {
            "policy_loss": "0x1.8718a65555555p+4",
            "value_loss": "0x1.ed49880000000p+8",
            "entropy": "0x1.6b7080aaaaaabp+1",
            "kl_anchor": "0x0.0p+0",
            "approx_kl": "0x1.0f2c6a6000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x0.0p+0",
            "kl_anchor_after": "0x0.0p+0",
            "num_anchors": 0,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.10c4000000000p-8",
            "kl_hidden": None,
        },
        "every_stats": "cf2ba9ec4b4ef458f947ab2e8fffe2b5d6b7aa81b6daffdb48ea4353679fbe11",
        "parameters": "e9d6105e349b6037120330b2ed8d336234360802135b28e2c2afec4ad63013ff",
    },
    "anchor": {
        "last_stats": {
            "policy_loss": "-0x1.640fe00000000p-13",
            "value_loss": "0x1.edd7f8c000000p+8",
            "entropy": "0x1.6b0b30c000000p+1",
            "kl_anchor": "0x1.b87fecc000000p-1",
            "approx_kl": "0x1.5c94000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x1.b960f80000000p-1",
            "kl_anchor_after": "0x1.b768180000000p-1",
            "num_anchors": 1,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.1336000000000p-8",
            "kl_hidden": None,
        },
        "every_stats": "619e23bd6e1178f71a8098f61108927d63cddbd9cd62aba42354226471615826",
        "parameters": "2abc524e740183d85689f30bf3c0fc5bac3ea9822582658bd08e29bd780e4bb7",
    },
    "two-anchors-entropy": {
        "last_stats": {
            "policy_loss": "-0x1.64c6a00000000p-14",
            "value_loss": "0x1.ed04378000000p+8",
            "entropy": "0x1.6abfa0c000000p+1",
            "kl_anchor": "0x1.b7d1020000000p+0",
            "approx_kl": "0x1.0e68000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x1.b8da040000000p+0",
            "kl_anchor_after": "0x1.b66d3c0000000p+0",
            "num_anchors": 2,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.167a000000000p-8",
            "kl_hidden": None,
        },
        "every_stats": "198e125c31caa65f2d17830ef8b7808cc9b42c0bd59db6beadb8a18af67fc75a",
        "parameters": "87366eb576d8a32106e27334775ec5cf75bfcf6cdfcc93de4d0d21262b536a70",
    },
    "anchors-on-their-tasks": {
        "last_stats": {
            "policy_loss": "-0x1.3327a80000000p-11",
            "value_loss": "0x1.64efda0000000p+9",
            "entropy": "0x1.6c4e464000000p+1",
            "kl_anchor": "0x1.df77510000000p-3",
            "approx_kl": "0x1.7c98000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x1.e66f420000000p-3",
            "kl_anchor_after": "0x1.d682c00000000p-3",
            "num_anchors": 2,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "-0x1.46ad000000000p-7",
            "kl_hidden": None,
        },
        "every_stats": "a9b3f153d492ed7e32ce70bccf9709170881b6d9fb2efff41d51566a1ab9db48",
        "parameters": "8307bae4cc36810c1f0fbc82ae65af49afcbaf599afcac9f131db9e95ecc404d",
    },
    "consolidation": {
        "last_stats": {
            "policy_loss": "-0x1.e7dfa00000000p-14",
            "value_loss": "0x1.eda14d4000000p+8",
            "entropy": "0x1.6b840e8000000p+1",
            "kl_anchor": "0x0.0p+0",
            "approx_kl": "0x1.2908000000000p-19",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x0.0p+0",
            "kl_anchor_after": "0x0.0p+0",
            "num_anchors": 0,
            "learning_rate": "0x1.a36e2eb1c432dp-13",
            "explained_variance": "0x1.1252000000000p-8",
            "kl_hidden": "0x1.e560000000000p-15",
        },
        "every_stats": "af56095d4467d7ba79f2a1ecf881ff56f400ecc87426f845baebde3f606c3390",
        "parameters": "04737427d07ef4897e491ef055c4e64e66c70f2a68c836b2073fcc86853ca569",
    },
    "consolidation-after-a-switch": {
        "last_stats": {
            "policy_loss": "-0x1.6ed5200000000p-13",
            "value_loss": "0x1.edb29ac000000p+8",
            "entropy": "0x1.6b93728000000p+1",
            "kl_anchor": "0x1.bc62d14000000p-1",
            "approx_kl": "0x1.4dc8000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x1.bc86580000000p-1",
            "kl_anchor_after": "0x1.bc4ef60000000p-1",
            "num_anchors": 1,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.14b9000000000p-8",
            "kl_hidden": "0x1.2d10100000000p-14",
        },
        "every_stats": "0f7ea07815b7f40f7cb4e397c94030ded4cd3253bb36f8c1678a659c4e782446",
        "parameters": "a8c9cbb02887640552213c88271eb46c183c4ec7e50a7eb38a7473be5a22e40e",
    },
    "consolidation-anchored-entropy": {
        "last_stats": {
            "policy_loss": "-0x1.468ac00000000p-13",
            "value_loss": "0x1.edec48c000000p+8",
            "entropy": "0x1.6b19d1c000000p+1",
            "kl_anchor": "0x1.b886534000000p-1",
            "approx_kl": "0x1.5850000000000p-18",
            "clip_fraction": "0x0.0p+0",
            "kl_anchor_before": "0x1.b9656c0000000p-1",
            "kl_anchor_after": "0x1.b770ce0000000p-1",
            "num_anchors": 1,
            "learning_rate": "0x1.3a92a30553261p-12",
            "explained_variance": "0x1.1338000000000p-8",
            "kl_hidden": "0x1.815ee00000000p-14",
        },
        "every_stats": "1f28308811fbbf401682d930f3aabb45dfc0d72b2007a9778be6ad46d8c1eb45",
        "parameters": "d74447c88eddc719f64d0bdd1c99e76f882793aad78468068eaa14f6959614f0",
    },
}

UPDATES = 3


def _setting_runs() -> dict[str, dict]:
    """Every setting's updates (imports torch: call it after choosing the float kernels)."""
    import dataclasses

    import torch
    from test_ppo import ACT_DIM, OBS_DIM, an_anchor, rollout, small_config

    from dpa_learner.config import ConsolidationConfig
    from dpa_learner.ppo import PPO

    def run(ppo: PPO, anchors, lam: float, anchor_tasks=None, task: str = "") -> dict:
        stats = []
        for k in range(UPDATES):
            ppo.set_progress(k / (2 * UPDATES))
            buffer = rollout(ppo, seed=k, sign=1.0 if k % 2 else -1.0, task=task)
            stats.append(_hexed(dataclasses.asdict(ppo.update(buffer, anchors, lam, anchor_tasks))))
        every = hashlib.sha256(json.dumps(stats, sort_keys=True).encode()).hexdigest()
        return {"last_stats": stats[-1], "every_stats": every, "parameters": _parameters_hash(ppo)}

    task_blind_anchor = an_anchor()
    seeing = PPO(OBS_DIM, ACT_DIM, small_config(seed=3), task_names=("a", "b"))
    task_anchors = [seeing.snapshot()]
    with torch.no_grad():
        seeing.policy.actor_mean[-1].bias += 0.5
    task_anchors.append(seeing.snapshot())
    consolidation = ConsolidationConfig(enabled=True, depth=4)
    entropy = small_config(ent_coef=0.01)
    return {
        "plain": run(PPO(OBS_DIM, ACT_DIM, small_config()), [], 0.0),
        "plain-unclipped": run(
            PPO(
                OBS_DIM,
                ACT_DIM,
                small_config(clip_value_loss=False, norm_adv=False, ent_coef=0.01, num_minibatches=3),
            ),
            [],
            0.0,
        ),
        "anchor": run(PPO(OBS_DIM, ACT_DIM, small_config()), [task_blind_anchor], 0.5),
        "two-anchors-entropy": run(PPO(OBS_DIM, ACT_DIM, entropy), [task_blind_anchor, an_anchor(8)], 2.0),
        "anchors-on-their-tasks": run(seeing, task_anchors, 1.0, ["a", "b"], task="b"),
        "consolidation": run(
            PPO(OBS_DIM, ACT_DIM, small_config(anneal_lr=True), {"consolidation": consolidation}), [], 0.0
        ),
        # A Policy Consolidation run after a task switch: anchors given, with lambda 0.
        "consolidation-after-a-switch": run(
            PPO(OBS_DIM, ACT_DIM, small_config(), {"consolidation": consolidation}), [task_blind_anchor], 0.0
        ),
        "consolidation-anchored-entropy": run(
            PPO(
                OBS_DIM,
                ACT_DIM,
                entropy,
                {"consolidation": ConsolidationConfig(enabled=True, depth=3, beta=0.2)},
            ),
            [task_blind_anchor],
            0.5,
        ),
    }


# Stats fields added after the recording, None in every setting here (no EWC, no replay).
LATER_FIELDS = ("ewc_penalty", "kl_replay")


def _hexed(stats: dict) -> dict:
    assert all(stats[k] is None for k in LATER_FIELDS), stats
    return {k: v.hex() if isinstance(v, float) else v for k, v in stats.items() if k not in LATER_FIELDS}


def _parameters_hash(ppo) -> str:
    digest = hashlib.sha256()
    modules = [ppo.policy] + ([ppo.cascade] if ppo.cascade is not None else [])
    for module in modules:
        for name, tensor in module.state_dict().items():
            digest.update(name.encode())
            digest.update(tensor.detach().contiguous().numpy().tobytes())
    return digest.hexdigest()


@pytest.fixture(scope="module")
def runs() -> dict[str, dict]:
    """What this code gives, from a fresh Python on portable kernels (this process chose its own)."""
    done = subprocess.run(
        [sys.executable, str(Path(__file__))],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.parametrize("setting", sorted(EXPECTED))
def test_the_update_gives_the_recorded_numbers(runs, setting):
    assert runs[setting] == EXPECTED[setting]


def test_every_setting_is_checked(runs):
    assert sorted(runs) == sorted(EXPECTED)


if __name__ == "__main__":
    from dpa_runtime import float_kernels

    float_kernels.use(float_kernels.PORTABLE)  # before any torch operation
    import torch

    torch.set_num_threads(1)
    print(json.dumps(_setting_runs()))
