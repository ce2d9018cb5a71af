import numpy as np
import torch

from dpa_learner.obs_normalizer import ObsNormalizer


def test_batched_updates_give_the_mean_and_variance_of_all_data():
    data = np.random.default_rng(0).normal(loc=[3.0, -2.0, 0.0], scale=[0.5, 4.0, 1e-3], size=(1000, 3))
    normalizer = ObsNormalizer(3)
    for chunk in (data[:1], data[1:7], data[7:500], data[500:]):  # uneven, including one row
        normalizer.update(torch.as_tensor(chunk))
    np.testing.assert_allclose(normalizer.mean.numpy(), data.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(normalizer.var.numpy(), data.var(axis=0), rtol=1e-9)
    assert normalizer.count.item() == 1000


def test_normalised_observations_are_standard_and_clipped():
    data = torch.as_tensor(np.random.default_rng(1).normal(5.0, 2.0, size=(5000, 2)))
    normalizer = ObsNormalizer(2, clip=10.0)
    normalizer.update(data)
    out = normalizer(data)
    assert out.dtype == torch.float32
    np.testing.assert_allclose(out.mean(0).numpy(), 0.0, atol=1e-5)
    np.testing.assert_allclose(out.std(0, unbiased=False).numpy(), 1.0, atol=1e-4)
    far = normalizer(torch.tensor([[1e6, -1e6]]))
    assert far.tolist() == [[10.0, -10.0]]


def test_state_dict_round_trip_is_plain_tensors():
    source = ObsNormalizer(4, clip=5.0)
    source.update(torch.randn(50, 4, generator=torch.Generator().manual_seed(0)))
    state = source.state_dict()
    assert set(state) == {"mean", "var", "count", "clip"}
    assert all(type(v) is torch.Tensor for v in state.values())
    copy = ObsNormalizer(4)
    copy.load_state_dict(state)
    x = torch.randn(8, 4, generator=torch.Generator().manual_seed(1)) * 20
    assert torch.equal(copy(x), source(x))
