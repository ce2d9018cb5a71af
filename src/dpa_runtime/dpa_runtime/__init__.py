"""What every DPA-ROS process runs on, below the nodes and above the contract.

node_main     a node's main(): init, spin, clean stop        sigint   stop signals, whatever was inherited
lockstep      the step/action hot path on a lean node        float_kernels  which CPU kernels torch runs
atomic_file   files wholly old or wholly new                 run_status     run.json: record, reader, writer
node_start    the nodes' console scripts: stop signals first, then the node's imports
state_file    the files a run goes on from: read or refused in one line, the one before kept
exit_codes    the exit codes a supervisor acts on

Only node_main and lockstep import rclpy; the rest is plain Python.
"""
