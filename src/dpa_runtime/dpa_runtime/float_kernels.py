"""Which floating-point kernels torch runs: the machine's own, or the same on every x86-64 CPU.

A run's numbers depend on more than its code, config and seed. torch picks its vectorised
kernels for the CPU it finds (AVX2, AVX-512, ...) and MKL, its matrix library, picks a code
path for the CPU too; each pick adds and multiplies in another order. On one AMD EPYC, A's
plain PPO seed 1 evaluated 2660 after 100k env-steps with the machine's picks, 2401 with
torch's unvectorised kernels and 2695 with MKL's compatible path (the machine of 2026-12-17
gave 3192): each machine repeats its own runs, none another's.

`native` (the default, and what every run before this setting ran): the machine's picks,
the fastest. `portable`: torch's unvectorised kernels (ATEN_CPU_CAPABILITY=default) and
MKL's conditional-numerical-reproducibility path for every Intel and compatible CPU
(MKL_CBWR=COMPATIBLE), so that a run's numbers do not depend on which x86-64 CPU ran it
(checked on one kind of CPU only: docs/results/notes.md). Not covered: glibc's math, which
picks its FMA code on every CPU with AVX2 and FMA (those of the last decade), OpenBLAS
(NumPy's and SciPy's, so the state_gmm detector's scikit-learn: its Haswell and Sandybridge
kernels gave one matrix product another last bit here; it loads with NumPy, before any run
could choose), NumPy's own kernels per CPU (X86_V3, X86_V4: with X86_V3 switched off,
float64 tanh and float32 sin and exp gave other bits here; float64 sin, cos, exp, log, sums
and einsum did not. Training and evaluation use only exact NumPy arithmetic; the pitch's sin
and cos feed the flip events alone), other versions of the pinned libraries, and other CPU
families (arm64 has no MKL).

torch and MKL read their settings once, at the first operation that needs them, so `use`
must come before a process's first torch operation; it sets them in os.environ, which the
nodes a run starts inherit, and checks that they took. The learner's `float_kernels` is the
run's: `dpa train` and `dpa up` set it for every node they start. The evaluator and the
detector have a `float_kernels` too, for a node started on its own (`ros2 run`); left empty
it takes what its environment sets.
"""

from __future__ import annotations

import ctypes
import functools
import os
from pathlib import Path

from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError

NATIVE, PORTABLE = contract.FLOAT_KERNELS_NATIVE, contract.FLOAT_KERNELS_PORTABLE
MODES = (NATIVE, PORTABLE)
FROM_ENVIRONMENT = ""  # a node's float_kernels when it takes its environment's
NODE_HELP = (
    "'native' or 'portable' (dpa_runtime.float_kernels) for this node started on its own; "
    "'': as its environment sets them (dpa up and dpa train give every node the learner's)"
)
SETTINGS = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "COMPATIBLE"}  # what `portable` sets
_MKL_BRANCH_QUERY, _MKL_COMPATIBLE = 1, 3  # mkl_cbwr.h: MKL_CBWR_BRANCH, MKL_CBWR_COMPATIBLE
_chosen: str | None = None  # this process's mode, once `use` has set it


class FloatKernelsError(ConfigError):
    """The kernels asked for cannot be had in this process (a node exits with a configuration error)."""


@functools.cache
def _mkl():
    """MKL inside torch's CPU library (x86-64 builds link it statically)."""
    import torch

    library = Path(torch.__file__).parent / "lib" / "libtorch_cpu.so"
    try:
        mkl = ctypes.CDLL(str(library))
        return mkl.mkl_serv_cbwr_get
    except (OSError, AttributeError) as err:
        raise FloatKernelsError(
            f"torch's MKL is not in {library}: portable kernels need x86-64 torch"
        ) from err


def mkl_compatible() -> bool:
    """Whether MKL runs its compatible path in this process (settles MKL's choice)."""
    return _mkl()(_MKL_BRANCH_QUERY) == _MKL_COMPATIBLE


def use(mode: str) -> None:
    """Run this process's torch (and the nodes it starts) on `mode`'s kernels. Call it before
    the first torch operation; again with the same mode, it does nothing."""
    global _chosen
    if mode not in MODES:
        raise FloatKernelsError(f"float_kernels must be one of {MODES}, got {mode!r}")
    if _chosen is not None:
        if mode != _chosen:
            raise FloatKernelsError(
                f"this process already runs {_chosen} float kernels; torch cannot change them to {mode}"
            )
        return
    import torch

    if mode == PORTABLE:
        os.environ.update(SETTINGS)
        if torch.backends.cpu.get_cpu_capability() != "DEFAULT" or not mkl_compatible():
            raise FloatKernelsError(
                "torch chose its kernels before float_kernels: portable was set (a torch operation "
                "ran first in this process); start it with "
                + " ".join(f"{k}={v}" for k, v in SETTINGS.items())
                + " in its environment"
            )
    else:
        for name in SETTINGS:  # the nodes this process starts pick their own kernels too
            os.environ.pop(name, None)
    _chosen = mode


def check_node_mode(mode: str) -> None:
    """A node's float_kernels parameter: one of MODES, or FROM_ENVIRONMENT."""
    if mode not in (FROM_ENVIRONMENT, *MODES):
        raise FloatKernelsError(
            f"float_kernels must be one of {MODES} or '' (the environment's), got {mode!r}"
        )


def use_for_node(mode: str) -> None:
    """`use(mode)`, or with FROM_ENVIRONMENT the kernels the environment sets (nothing to do)."""
    if mode != FROM_ENVIRONMENT:
        use(mode)


def describe() -> str:
    """The kernels this process runs, for run.json's machines: torch's CPU capability, and MKL's
    path where it is the compatible one (settles both choices)."""
    import torch

    capability = torch.backends.cpu.get_cpu_capability()
    try:
        compatible = mkl_compatible()
    except FloatKernelsError:
        compatible = False
    return capability + (", MKL compatible" if compatible else "")
