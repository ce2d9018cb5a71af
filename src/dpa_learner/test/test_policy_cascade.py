"""Policy Consolidation's cascade on its own: its loss, its learning rates, its start."""

import pytest
import torch

from dpa_learner.config import ConsolidationConfig
from dpa_learner.loss_terms.consolidation import PolicyCascade
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import gaussian_kl


def gaussians(seed: int, count: int) -> list[tuple[torch.Tensor, torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    return [(torch.randn(8, 3, generator=g), torch.rand(8, 3, generator=g) + 0.2) for _ in range(count)]


def stacked(dists: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.stack([m for m, _ in dists]), torch.stack([s for _, s in dists])


def test_the_loss_is_the_papers_sum_of_kl_terms_with_their_weights_and_directions():
    beta, omega, omega_12 = 0.5, 4.0, 1.5
    cascade = PolicyCascade(
        ActorCritic(5, 3),
        ConsolidationConfig(enabled=True, depth=3, omega=omega, omega_12=omega_12, beta=beta),
        3e-4,
    )
    (c1, c2, c3), (o1, o2, o3) = gaussians(0, 3), gaussians(1, 3)

    def expected(kl):
        return (
            beta * kl(c1, o1) + omega_12 * kl(c1, o2)  # the acting policy
            + beta * omega * kl(c2, o2) + omega * kl(c2, o1) + kl(c2, o3)  # the middle one
            + beta * omega**2 * kl(c3, o3) + omega * kl(c3, o2)  # the deepest: no one after it
        ).item()  # fmt: skip

    loss = cascade.loss(c1, stacked([c2, c3]), stacked([o1, o2, o3])).item()
    assert loss == pytest.approx(expected(lambda new, old: gaussian_kl(*new, *old)), rel=1e-6)
    # The directions matter: KL(new || old), not KL(old || new).
    assert loss != pytest.approx(expected(lambda new, old: gaussian_kl(*old, *new)), rel=1e-2)


def test_hidden_policies_start_as_copies_of_the_acting_one():
    acting = ActorCritic(5, 3, seed=4)
    with torch.no_grad():
        acting.actor_log_std -= 0.7
    cascade = PolicyCascade(acting, ConsolidationConfig(enabled=True, depth=4), 3e-4)
    obs = torch.randn(16, 5)
    means, stds = cascade.distributions(obs)
    assert means.shape == stds.shape == (3, 16, 3)
    for mean, std in zip(means, stds):
        torch.testing.assert_close(mean, acting.actor_mean(obs))
        torch.testing.assert_close(std, acting.actor_log_std.exp().expand_as(mean))


def test_each_deeper_policy_steps_omega_times_slower_and_annealing_keeps_the_ratios():
    cascade = PolicyCascade(ActorCritic(5, 3), ConsolidationConfig(enabled=True, depth=4, omega=4.0), 1e-3)
    assert [g["lr"] for g in cascade.optimizer.param_groups] == pytest.approx(
        [1e-3 / 4, 1e-3 / 16, 1e-3 / 64]
    )
    cascade.set_learning_rate(5e-4)
    assert [g["lr"] for g in cascade.optimizer.param_groups] == pytest.approx(
        [5e-4 / 4, 5e-4 / 16, 5e-4 / 64]
    )


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(depth=1), "depth must be >= 2"),
        (dict(omega=0.0), "omega must be > 0"),
        (dict(beta=-1.0), "beta >= 0"),
    ],
)
def test_a_cascade_that_cannot_work_is_refused(change, message):
    with pytest.raises(ValueError, match=message):
        ConsolidationConfig(enabled=True, **change).validate()
