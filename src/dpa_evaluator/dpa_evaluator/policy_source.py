"""A policy to watch or score, from wherever a run left one, with the run's sim settings.

SOURCE is one of:
* a run folder: its final policy, `policy.safetensors` (`dpa train`; `dpa up`'s in learner/);
* a policy file (`.safetensors`, what /dpa/policy carries and the archive keeps);
* a learner checkpoint (`checkpoint.pt` of learner_node, `run_checkpoint.pt` of `dpa train`);
* `RUN/anchors/<id>`: one anchor of a run's anchor store.

Everything is loaded as tensors only (`dpa_runtime.state_file`, safetensors): loading never
runs code. What cannot be used raises PolicySourceError, one line that names the file.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

from dpa_evaluator.evaluation import snapshot_of
from dpa_learner.anchor_store import AnchorStore, AnchorStoreError
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py import contract
from dpa_msgs_py.params import from_flat, params_of, read_params_doc, section_params
from dpa_msgs_py.policy_codec import policy_from_bytes
from dpa_msgs_py.records import MalformedRecord
from dpa_runtime.state_file import StateFileError, read_torch
from dpa_sim.config import SimConfig


class PolicySourceError(ValueError):
    """A SOURCE that holds no usable policy; the message names it and says why."""


@dataclass
class PolicySource:
    policy: PolicySnapshot
    sim: SimConfig  # the run's sim settings (reward shaping, episode length, bodies), or defaults


def load_policy(source: str | Path) -> PolicySource:
    source = Path(source)
    if source.is_dir():
        for candidate in (
            source / contract.POLICY_FILE,
            source / contract.UP_LEARNER_DIR / contract.POLICY_FILE,
        ):
            if candidate.is_file():
                return PolicySource(_from_safetensors(candidate), run_sim_config(source))
        raise PolicySourceError(f"{source}: no {contract.POLICY_FILE} (a run folder that finished has one)")
    if source.parent.name == "anchors" and (source.parent / "index.json").is_file():
        run = source.parent.parent
        try:
            return PolicySource(AnchorStore(source.parent).get(source.name), run_sim_config(run))
        except (AnchorStoreError, KeyError) as err:
            raise PolicySourceError(f"{source}: {err}") from None
    if not source.is_file():
        raise PolicySourceError(f"{source}: no such run folder, policy file, checkpoint or anchor")
    if source.suffix == ".safetensors":
        return PolicySource(_from_safetensors(source), run_sim_config(source.parent))
    return PolicySource(_from_checkpoint(source), run_sim_config(source.parent))


def _from_safetensors(path: Path) -> PolicySnapshot:
    try:
        return snapshot_of(policy_from_bytes(path.read_bytes()))
    except (MalformedRecord, ValueError, OSError) as err:
        raise PolicySourceError(f"{path}: not a policy file ({err})") from None


def _from_checkpoint(path: Path) -> PolicySnapshot:
    """The policy of a learner checkpoint (learner_node's) or a run checkpoint (`dpa train`'s)."""
    try:
        state = read_torch(path, "a checkpoint")
    except StateFileError as err:
        raise PolicySourceError(str(err)) from None
    learner = state.get("learner", state)
    policy = learner.get("policy") if isinstance(learner, dict) else None
    if not isinstance(policy, dict):
        raise PolicySourceError(f"{path}: a checkpoint without a policy")
    try:
        return PolicySnapshot.from_state_dict(policy)
    except (RuntimeError, KeyError, IndexError, ValueError) as err:
        raise PolicySourceError(f"{path}: its policy's tensors are not an actor-critic's ({err})") from None


def run_sim_config(folder: Path) -> SimConfig:
    """The sim settings of the run in `folder` (config.json of `dpa train`, params.yaml of
    `dpa up`); the defaults where it has neither."""
    config, params = folder / contract.CONFIG_FILE, folder / contract.PARAMS_FILE
    try:
        if config.is_file():
            flat = json.loads(config.read_text())[contract.SIM_NODE.name]
        elif params.is_file():
            flat = section_params(read_params_doc(params), contract.SIM_NODE.name, str(params))
        else:
            return SimConfig()
        known = {p.name for p in params_of(SimConfig)}  # an older run's may have had others
        sim = from_flat(SimConfig, {k: v for k, v in flat.items() if k in known})
    except (OSError, ValueError, KeyError, TypeError) as err:  # ConfigError too
        raise PolicySourceError(f"{folder}: the run's sim settings do not read ({err})") from None
    kept = folder / contract.MORPHOLOGY_COPY_FILE
    if kept.is_file():  # an archived run's: the bodies its sim read, wherever their file was
        sim = dataclasses.replace(sim, morphology_file=str(kept))
    return sim
