"""float_kernels: each case in a fresh Python, because torch and MKL settle their kernels once
per process (this test process runs the native ones)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from dpa_learner.config import LearnerConfig
from dpa_runtime import float_kernels

pytestmark = pytest.mark.slow  # fresh Pythons that import torch, seconds each

# What a process reports: torch's kernels, MKL's path, and those of a Python it then starts.
REPORT = """
import json, subprocess, sys
from dpa_runtime import float_kernels
import torch
child = subprocess.run([sys.executable, "-c", "import torch; print(torch.backends.cpu.get_cpu_capability())"],
                       capture_output=True, text=True, check=True).stdout.strip()
print(json.dumps({"torch": torch.backends.cpu.get_cpu_capability(),
                  "mkl_compatible": float_kernels.mkl_compatible(), "child": child}))
"""


def python(code: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """`code` in a fresh Python, with `env` added to an environment that sets no kernels."""
    base = {k: v for k, v in os.environ.items() if k not in float_kernels.SETTINGS}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=base | (env or {})
    )


def report(prelude: str, env: dict | None = None) -> dict:
    done = python(prelude + REPORT, env)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def machine() -> dict:
    """What this machine picks with nothing set."""
    return report("")


def test_portable_runs_the_unvectorised_kernels_and_mkls_compatible_path_here_and_in_the_nodes_it_starts():
    got = report("from dpa_runtime import float_kernels; float_kernels.use('portable')\n")
    assert got == {"torch": "DEFAULT", "mkl_compatible": True, "child": "DEFAULT"}


def test_native_is_what_the_machine_picks_even_where_the_environment_asked_for_portable(machine):
    portable_env = dict(float_kernels.SETTINGS)
    assert report("", portable_env)["torch"] == "DEFAULT"  # the environment alone does change torch
    got = report("from dpa_runtime import float_kernels; float_kernels.use('native')\n", portable_env)
    assert got == {"torch": machine["torch"], "mkl_compatible": False, "child": machine["torch"]}


def test_portable_after_a_torch_operation_is_refused_with_what_to_do():
    done = python(
        "import torch; torch.ones(3).exp()\n"
        "from dpa_runtime import float_kernels; float_kernels.use('portable')"
    )
    assert done.returncode != 0
    assert (
        "FloatKernelsError" in done.stderr
        and "ATEN_CPU_CAPABILITY=default MKL_CBWR=COMPATIBLE" in done.stderr
    )


def test_a_process_cannot_switch_modes_once_chosen():
    done = python(
        "from dpa_runtime import float_kernels\n"
        "float_kernels.use('native'); float_kernels.use('native')\n"  # the same again: nothing
        "float_kernels.use('portable')"
    )
    assert done.returncode != 0 and "already runs native float kernels" in done.stderr


def test_an_unknown_mode_is_refused_by_the_config():
    with pytest.raises(
        ValueError, match=r"float_kernels must be one of \('native', 'portable'\), got 'fast'"
    ):
        LearnerConfig(float_kernels="fast").validate()
