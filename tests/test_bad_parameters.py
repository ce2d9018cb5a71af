"""Bad parameters at start: every node refuses them with one line (the reason), never a
traceback, never a crash later. Hypothesis draws any value for any parameter of each node's
configuration; reading and checking it may only say no as a node's start says no
(ConfigError, ValueError, OSError for a file or folder it names). Then each node, started
for real with a value of each kind of mistake, exits 1 saying why."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpa_detector.config import DetectorConfig
from dpa_evaluator.config import EvaluatorConfig
from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import from_flat, params_of
from dpa_recorder.recorder_config import RecorderConfig
from dpa_sim.config import SimConfig

CONFIGS = {
    contract.SIM_NODE: SimConfig,
    contract.LEARNER_NODE: LearnerConfig,
    contract.DETECTOR_NODE: DetectorConfig,
    contract.EVALUATOR_NODE: EvaluatorConfig,
    contract.RECORDER_NODE: RecorderConfig,
}
SCALARS = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=20),
    st.sampled_from(["", "vanilla", "../x", "/dpa/step", "\n", "nope"]),
)
VALUES = st.one_of(SCALARS, st.lists(SCALARS, max_size=4))


@pytest.mark.parametrize("cls", CONFIGS.values(), ids=[n.name for n in CONFIGS])
@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_any_value_of_any_parameter_is_taken_or_refused_with_a_reason(cls, data):
    name = data.draw(st.sampled_from([p.name for p in params_of(cls)]))
    value = data.draw(VALUES)
    try:
        from_flat(cls, {name: value}).validate()
    except (ValueError, OSError) as err:  # ConfigError is a ValueError
        assert str(err)


@pytest.mark.parametrize(
    "node, args, reason",
    [
        (contract.SIM_NODE, ["-p", "num_envs:=abc"], "expecting type 'INTEGER'"),
        (contract.SIM_NODE, ["-p", "diagnostics_period_s:=-1.0"], "diagnostics_period_s must be > 0"),
        (contract.SIM_NODE, ["-p", "seed:=-1"], "seed must be >= 0"),
        (contract.LEARNER_NODE, ["-p", "ppo.num_steps:=0"], "num_steps, update_epochs and num_minibatches"),
        (contract.DETECTOR_NODE, ["-p", "diagnostics_period_s:=.nan"], "'diagnostics_period_s' is NaN"),
        (contract.EVALUATOR_NODE, ["-p", "flip.head_contact_penalty:=.inf"], "must be finite numbers"),
        (contract.RECORDER_NODE, ["-p", "discovery_period_s:=abc"], "expecting type 'DOUBLE'"),
    ],
    ids=lambda v: v.name if isinstance(v, contract.NodeInfo) else None,
)
def test_each_node_refuses_a_bad_parameter_at_start_in_one_line(refuses_configuration, node, args, reason):
    refuses_configuration(node.module, args, reason)


def test_an_out_dir_that_is_a_file_is_refused_at_start(refuses_configuration, tmp_path):
    taken = tmp_path / "a_file"
    taken.write_text("")
    refuses_configuration(contract.LEARNER_NODE.module, ["-p", f"out_dir:={taken}"], "File exists")
