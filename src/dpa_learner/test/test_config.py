import pytest

from dpa_learner.config import LearnerConfig
from dpa_msgs_py.params import load_params, params_of

ROS_TYPES = (int, float, bool, str, list[str], list[float])


def test_every_field_is_a_described_ros_parameter_with_a_supported_type():
    params = params_of(LearnerConfig)
    assert {"ppo.learning_rate", "anchor.tasks", "anchor.tau", "total_env_steps"} <= {p.name for p in params}
    for p in params:
        assert p.help, p.name
        assert p.kind in ROS_TYPES, (p.name, p.kind)
    defaults = LearnerConfig()
    assert defaults.anchor.tasks and defaults.anchor.tau  # ROS cannot type an empty list default
    defaults.validate()


def test_parameter_file_overrides_nested_fields(tmp_path):
    path = tmp_path / "learner.yaml"
    path.write_text(
        "dpa_learner:\n  ros__parameters:\n    ppo:\n      learning_rate: 0.001\n"
        "    anchor:\n      tasks: [vanilla]\n      tau: [1500]\n      schedule: linear\n"
    )
    config = load_params(LearnerConfig, path, "dpa_learner")
    config.validate()
    assert config.ppo.learning_rate == 0.001 and config.ppo.gamma == 0.99
    assert config.anchor.thresholds() == {"vanilla": 1500.0}


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(tau=[1.0]), "same length"),
        (dict(schedule="cosine"), "schedule must be one of"),
        (dict(combine="mean"), "combine must be one of"),
        (dict(lam=-1.0), "lam must be >= 0"),
    ],
)
def test_validate_names_the_problem(change, message):
    config = LearnerConfig()
    for name, value in change.items():
        setattr(config.anchor, name, value)
    with pytest.raises(ValueError, match=message):
        config.validate()
