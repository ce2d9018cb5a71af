"""DPA-ROS bring-up: the `dpa` command, the demo, benchmarks, and node process handling."""
