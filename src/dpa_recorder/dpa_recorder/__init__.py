"""The DPA recorder: `recorder_node` writes the configured topics to rosbag2 bags (MCAP or sqlite3).

recorder_config  RecorderConfig, the node's typed parameters (config/recorder.yaml)
bag_writer       SplitBagWriter, ROS-free: raw CDR messages -> one complete bag per split
recorder_node    the node: subscribes to topics as they appear, raw, and hands them to the writer
"""
