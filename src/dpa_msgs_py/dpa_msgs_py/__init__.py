"""DPA-ROS interface contract.

records   typed records (ROS-free)          params       typed config <-> ROS parameters
contract  topic/service names, types, QoS   batch_codec  StepBatch/ActionBatch <-> messages
event_codec  events/summaries <-> diagnostic_msgs/DiagnosticArray
record_log   flat records <-> JSON lines (metrics.jsonl, eval.jsonl)
policy_codec PolicyWeights <-> safetensors bytes <-> std_msgs/UInt8MultiArray
"""
