"""What a run folder's config.json says of options its code did not have yet."""

from dpa_bringup.run_folder import behaved_as, config_doc, differences
from dpa_bringup.sweep import derive_experiment
from dpa_bringup.sweep_config import Setting
from dpa_learner.config import LearnerConfig, PPOConfig
from dpa_msgs_py import contract
from dpa_sim.config import SimConfig

LEARNER = contract.LEARNER_NODE.name


def _without(doc: dict, key: str) -> dict:
    return {section: {k: v for k, v in values.items() if k != key} for section, values in doc.items()}


def test_a_run_made_before_the_update_backend_existed_ran_eager_whatever_the_default():
    compiled = config_doc(SimConfig(), LearnerConfig(ppo=PPOConfig(update_backend="compiled")))
    old_run = _without(compiled, "ppo.update_backend")
    assert behaved_as(old_run)[LEARNER]["ppo.update_backend"] == "eager"
    assert differences(old_run, compiled) == [
        "dpa_learner.ppo.update_backend: 'eager' there, 'compiled' here"
    ]
    eager = config_doc(SimConfig(), LearnerConfig(ppo=PPOConfig(update_backend="eager")))
    assert differences(old_run, eager) == []
    # an option without a `before` reads as its default
    assert differences(_without(compiled, "ppo.clip_coef"), compiled) == []


def test_a_sweeps_trial_file_names_its_update_backend():
    named = derive_experiment({}, Setting("lam-0", {}), seed=3)
    assert named[LEARNER]["ros__parameters"]["ppo"]["update_backend"] == PPOConfig().update_backend
    compiled = {LEARNER: {"ros__parameters": {"ppo": {"update_backend": "compiled"}}}}
    assert derive_experiment(compiled, Setting("lam-0", {}), seed=3)[LEARNER]["ros__parameters"]["ppo"] == {
        "update_backend": "compiled",
        "seed": 3,
    }
