"""The compiled update backend: the eager update's algorithm, with numbers of its own that
repeat (in one process, in a fresh one, on native and portable kernels, after a resume), and
eager's numbers where no C++ compiler is found."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from test_ppo import ACT_DIM, OBS_DIM, an_anchor, parameters, rollout, small_config

from dpa_learner.config import ConsolidationConfig, PPOConfig
from dpa_learner.ppo import PPO

MODES = ("ppo", "anchor", "consolidation")
UPDATES = 3


def _ppo(mode: str, backend: str) -> PPO:
    """With consolidation, the hidden policies start apart from the acting one (as they are after
    a first update): at their old selves, exactly equal, every KL gradient is 0 in eager and of
    rounding size in a compiled graph, which Adam scales to a step, so the two would part there
    by design, not by a fault."""
    consolidation = ConsolidationConfig(enabled=mode == "consolidation", depth=3)
    ppo = PPO(OBS_DIM, ACT_DIM, small_config(update_backend=backend), {"consolidation": consolidation})
    if ppo.cascade is not None:
        generator = torch.Generator().manual_seed(5)
        with torch.no_grad():
            for p in ppo.cascade.parameters():
                p += 0.05 * torch.randn(p.shape, generator=generator)
    return ppo


def _train(ppo: PPO, mode: str, updates: int = UPDATES, first: int = 0) -> list:
    anchors = [an_anchor()] if mode == "anchor" else []
    stats = []
    for k in range(first, first + updates):
        ppo.set_progress(k / (2 * UPDATES))  # a learning rate that changes between updates
        stats.append(ppo.update(rollout(ppo, seed=k, sign=1.0 if k % 2 else -1.0), anchors, lam=0.5))
    return stats


def _state(ppo: PPO) -> dict[str, torch.Tensor]:
    state = parameters(ppo)
    if ppo.cascade is not None:
        state.update({f"cascade.{k}": v.clone() for k, v in ppo.cascade.state_dict().items()})
    return state


def _digest(ppo: PPO, stats: list) -> str:
    digest = hashlib.sha256(json.dumps([repr(s) for s in stats]).encode())
    for name, tensor in sorted(_state(ppo).items()):
        digest.update(name.encode() + tensor.contiguous().numpy().tobytes())
    return digest.hexdigest()


def test_an_unknown_backend_is_refused():
    with pytest.raises(ValueError, match="update_backend must be one of eager, compiled"):
        PPOConfig(update_backend="jit").validate()


@pytest.mark.parametrize("mode", MODES)
def test_compiled_runs_the_eager_algorithm_to_within_rounding(mode):
    eager, compiled = _ppo(mode, "eager"), _ppo(mode, "compiled")
    assert compiled.compiled_step is not None and eager.compiled_step is None
    eager_stats, compiled_stats = _train(eager, mode), _train(compiled, mode)
    a, b = _state(eager), _state(compiled)
    assert a.keys() == b.keys()
    moved = [k for k in a if not torch.equal(a[k], _state(_ppo(mode, "eager"))[k])]
    assert any(k.startswith("actor_mean") for k in moved) and any(k.startswith("critic") for k in moved)
    if mode == "consolidation":
        assert any(k.startswith("cascade.means") for k in moved)  # the hidden policies learn too
    for k in a:
        assert torch.allclose(a[k], b[k], rtol=1e-4, atol=1e-6), k
    for e, c in zip(eager_stats, compiled_stats):
        for name in ("policy_loss", "value_loss", "entropy", "kl_anchor", "kl_anchor_after", "kl_hidden"):
            x, y = getattr(e, name), getattr(c, name)
            assert (x is None) == (y is None) and (x is None or abs(x - y) <= 1e-4 * max(1.0, abs(x))), name
        assert e.learning_rate == c.learning_rate


@pytest.mark.parametrize("mode", MODES)
def test_the_same_config_and_seed_give_the_same_numbers_in_one_process(mode):
    first, second = _ppo(mode, "compiled"), _ppo(mode, "compiled")
    assert _digest(first, _train(first, mode)) == _digest(second, _train(second, mode))


def test_a_resumed_compiled_update_repeats_the_unbroken_one():
    """The optimiser's state (what a checkpoint holds) carries the compiled step on."""
    unbroken = _ppo("anchor", "compiled")
    stats = _train(unbroken, "anchor", updates=2)
    before = _ppo("anchor", "compiled")
    _train(before, "anchor", updates=1)
    resumed = _ppo("anchor", "compiled")
    resumed.policy.load_state_dict(before.policy.state_dict())
    resumed.optimizer.load_state_dict(before.optimizer.state_dict())
    resumed.shuffle_generator.set_state(before.shuffle_generator.get_state())
    resumed_stats = _train(resumed, "anchor", updates=1, first=1)
    assert _digest(unbroken, stats[1:]) == _digest(resumed, resumed_stats)


def _fresh_process(
    kernels: str,
    backend: str,
    env: dict | None = None,
    preexec_fn=None,
    thread: str = "main",
    modes: tuple[str, ...] = MODES,
) -> dict:
    done = subprocess.run(
        [sys.executable, str(Path(__file__)), kernels, backend, thread, ",".join(modes)],
        capture_output=True,
        text=True,
        timeout=280,
        env={**os.environ, **(env or {})},
        preexec_fn=preexec_fn,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return {**json.loads(done.stdout.splitlines()[-1]), "stderr": done.stderr}


@pytest.mark.parametrize("kernels", ["native", "portable"])
def test_a_fresh_process_repeats_the_numbers(kernels):
    """The second trains in another thread than the one that built its PPOs: torch's compiler
    settings are per thread, and learner_node updates in two threads."""
    first, second = _fresh_process(kernels, "compiled"), _fresh_process(kernels, "compiled", thread="side")
    assert first["ran"] == "compiled" and first["digests"] == second["digests"]
    eager = _fresh_process(kernels, "eager")
    assert all(eager["digests"][m] != first["digests"][m] for m in MODES)  # its own last bits


# The fallbacks are one code path for every mode: plain PPO's update stands for them.
def test_without_a_compiler_compiled_runs_eager_with_eager_numbers_and_says_so():
    eager = _fresh_process("portable", "eager", modes=("ppo",))
    fallen_back = _fresh_process("portable", "compiled", env={"CXX": "/nonexistent/g++"}, modes=("ppo",))
    assert fallen_back["ran"] == "eager" and fallen_back["digests"] == eager["digests"]
    assert fallen_back["stderr"].count("needs a C++ compiler") == 1


def test_a_compiled_step_that_cannot_be_built_runs_eager_with_eager_numbers_and_says_why(tmp_path):
    """Inductor writes its C++ and objects to its cache: where it cannot (a full disk, here a
    file-size limit), the update goes on eager from its first step."""
    import resource

    def small_files() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (48 * 1024, 48 * 1024))

    eager = _fresh_process("portable", "eager", modes=("ppo",))
    cold_cache = {"TORCHINDUCTOR_CACHE_DIR": str(tmp_path / "inductor")}
    failed = _fresh_process("portable", "compiled", env=cold_cache, preexec_fn=small_files, modes=("ppo",))
    assert failed["ran"] == "eager" and failed["digests"] == eager["digests"]
    assert "the compiled update could not be built (OSError: [Errno 27] File too large)" in failed["stderr"]


if __name__ == "__main__":  # a fresh process: argv kernels, backend, thread, modes; prints what it gave
    import threading

    from dpa_runtime import float_kernels

    float_kernels.use(sys.argv[1])
    torch.set_num_threads(1)
    ppos = {mode: _ppo(mode, sys.argv[2]) for mode in sys.argv[4].split(",")}
    digests = {}

    def train_all() -> None:
        digests.update({mode: _digest(ppo, _train(ppo, mode)) for mode, ppo in ppos.items()})

    if sys.argv[3] == "side":
        side = threading.Thread(target=train_all)
        side.start()
        side.join()
    else:
        train_all()
    print(json.dumps({"ran": next(iter(ppos.values())).update_backend, "digests": digests}))
