"""Continual evaluation: every policy the learner publishes, run on every task's body.

config          EvaluatorConfig, the node's typed parameters (the `dpa_evaluator` section)
evaluation      the ROS-free core: PolicyWeights -> one EvalResult per task (and mode)
evaluator_node  the node: /dpa/policy in, /dpa/eval out, TensorBoard scalars on the side

The core steps the sim's batch core (dpa_sim.RobotBatch) itself, with the learner's policy
class (dpa_learner.PolicySnapshot): an evaluation is a batch of whole episodes of a fixed
policy with no learner in the loop, so a second sim_node in lockstep over DDS would only add
a round trip per step. `dpa train` runs the same core in-process, so both give the same numbers.
"""
