"""How a PPO update runs its minibatch loss: op by op (`eager`), or as one compiled graph.

An update's arithmetic is tiny (a 2x64 actor-critic on minibatches of a few hundred
states); what costs is the few hundred small torch operations of each minibatch's forward
and backward pass, each paying torch's dispatch. `compiled` hands the minibatch's whole
loss (the policy's forward pass and every loss term) to `torch.compile`, whose Inductor
backend fuses the elementwise work into a few C++ kernels, forward and backward, and leaves
the matrix products to MKL as eager does. The optimiser steps stay torch's own (fused Adam).

The two give other last bits (the fused kernels add in another order), so a run's
`ppo.update_backend` is part of its numbers: runs made before the option existed ran
`eager` (their trial files say nothing, and read as eager); a new run runs `compiled` unless
it asks for `eager`.

Each compiled graph is one shape and one structure of the loss (number of anchors, which
terms): `dynamic=False` and no fallback to eager after many recompilations, so a given update
runs the same kernels whatever the process ran before it, and a resumed run repeats an
unbroken one. With `portable` float kernels (`dpa_runtime.float_kernels`) Inductor emits
unvectorised code for the baseline x86-64 (no `-march=native`), as torch's own kernels are
then unvectorised too.

Inductor needs a C++ compiler. Without one, `compiled` runs eager, and says so in one line.
"""

from __future__ import annotations

import functools
import logging
import os
import threading
from collections.abc import Callable
from typing import TypeVar

EAGER, COMPILED = "eager", "compiled"
BACKENDS = (EAGER, COMPILED)
BEFORE_THE_OPTION = EAGER  # what runs made before `ppo.update_backend` existed ran
DEFAULT = COMPILED  # for new runs (what it saves: docs/speed.md, `dpa bench update`)

log = logging.getLogger(__name__)
Fn = TypeVar("Fn", bound=Callable)


class UpdateBackendError(ValueError):
    """An update backend that does not exist."""


class CompileFailed(RuntimeError):
    """The compiled step could not be built (its C++ compiler failed, or could not write its
    files): raised at the first call, before the step changed anything."""


def check(name: str) -> None:
    if name not in BACKENDS:
        raise UpdateBackendError(f"ppo.update_backend must be one of {', '.join(BACKENDS)}, got {name!r}")


def compiler() -> str | None:
    """The C++ compiler Inductor would call (`CXX`, else g++), or None where it finds none."""
    from torch._inductor import cpp_builder, exc

    try:
        return cpp_builder.get_cpp_compiler()
    except exc.InvalidCxxCompiler:
        return None


def runs(name: str) -> str:
    """The backend that `name` runs as on this machine: `compiled` falls back to eager
    (one warning line) where there is no C++ compiler."""
    check(name)
    if name == COMPILED and compiler() is None:
        _warn_no_compiler()
        return EAGER
    return name


@functools.cache
def _warn_no_compiler() -> None:
    log.warning(
        "ppo.update_backend 'compiled' needs a C++ compiler (none found: set CXX or install g++); "
        "the update runs eager, with eager's numbers"
    )


def prepare(name: str, fn: Fn) -> Fn:
    """`fn` (a minibatch's loss) as backend `name` runs it: itself for eager, compiled otherwise."""
    if runs(name) == EAGER:
        return fn
    import torch

    compiled = torch.compile(fn, dynamic=False, fullgraph=True)

    def call(*args, **kwargs):
        _use_compiler_settings()
        try:
            return compiled(*args, **kwargs)
        except torch._dynamo.exc.BackendCompilerFailed as err:
            raise CompileFailed(f"the compiled update could not be built ({_reason(err)})") from err

    return call  # type: ignore[return-value]


_threads_set = threading.local()


def _use_compiler_settings() -> None:
    """Set torch's compiler settings in the calling thread, once. They are per thread (a
    setting made in one thread is the default in another), and a node may build a graph in
    another thread than the one that prepared the step: learner_node updates in its lockstep
    thread, and in its executor's thread a batch it held at a task switch."""
    if getattr(_threads_set, "done", False):
        return
    from torch._dynamo import config as dynamo_config
    from torch._inductor import config as inductor_config

    # A graph per shape and loss structure, never eager after too many (see the docstring).
    dynamo_config.automatic_dynamic_shapes = False
    dynamo_config.recompile_limit = max(dynamo_config.recompile_limit, 64)
    dynamo_config.fail_on_recompile_limit_hit = True
    # tanh as 2 / (1 + exp(-2x)) - 1: Inductor's vectorised exp costs a fraction of its tanh.
    inductor_config.cpp.use_decompose_tanh = True
    inductor_config.cpp.march = "x86-64" if _portable() else None
    _threads_set.done = True


def _reason(err: BaseException) -> str:
    """The innermost error's type and message, on one line."""
    while (err.__cause__ or err.__context__) is not None:
        err = err.__cause__ or err.__context__
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


def _portable() -> bool:
    from dpa_runtime import float_kernels

    return os.environ.get("ATEN_CPU_CAPABILITY") == float_kernels.SETTINGS["ATEN_CPU_CAPABILITY"]
