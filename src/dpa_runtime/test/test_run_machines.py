"""run.json names every machine a run ran on: a seed repeats its numbers only on its own kind."""

import json
import re
from pathlib import Path

from dpa_msgs_py import contract
from dpa_runtime.run_status import RunStatus, read_status, this_machine, write_status


def test_this_machine_names_the_cpu_torchs_kernels_and_the_numeric_libraries():
    import mujoco
    import torch

    here = this_machine()
    assert f"torch {torch.__version__} ({torch.backends.cpu.get_cpu_capability()})" in here
    assert f"mujoco {mujoco.__version__}" in here and "numpy " in here
    # A virtual machine's model name ("AMD EPYC") may be the same for CPUs whose kernels differ.
    family = re.search(r"^cpu family\s*:\s*(\d+)", Path("/proc/cpuinfo").read_text(), re.M)
    if family:  # x86-64 names its family; arm64's /proc/cpuinfo has no such line
        assert f"(cpu family {family.group(1)}, model " in here


def test_a_machine_is_added_once_and_a_run_resumed_elsewhere_names_both(tmp_path):
    status = RunStatus(contract.RUN_RUNNING, "abc")
    write_status(tmp_path, status)
    write_status(tmp_path, status)  # the same machine again: named once
    assert read_status(tmp_path).machines == [this_machine()]
    elsewhere = RunStatus(contract.RUN_RUNNING, "abc", machines=["Intel Xeon; torch 2.13.0+cpu (AVX512)"])
    write_status(tmp_path, elsewhere)
    doc = json.loads((tmp_path / contract.RUN_FILE).read_text())
    assert doc["machines"] == ["Intel Xeon; torch 2.13.0+cpu (AVX512)", this_machine()]
