import numpy as np
import pytest

from dpa_detector.sequential_test import Cusum, PageHinkley


def stream(n_before, n_after, shift, seed=0):
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.standard_normal(n_before), shift + rng.standard_normal(n_after)])


@pytest.mark.parametrize("make", [lambda: Cusum(k=0.5, h=12.0), lambda: PageHinkley(delta=0.5, lam=12.0)])
def test_fires_soon_after_an_upward_shift_and_not_before(make):
    test = make()
    x = stream(20_000, 2_000, shift=1.5)
    fired = [i for i in range(0, len(x), 16) if test.update(x[i : i + 16]) is not None]
    assert fired, "no detection"
    assert fired[0] >= 20_000 - 16 and fired[0] < 20_000 + 100


@pytest.mark.parametrize("make", [lambda: Cusum(k=0.5, h=12.0), lambda: PageHinkley(delta=0.5, lam=12.0)])
def test_a_downward_shift_is_not_an_increase(make):
    test = make()
    x = stream(5_000, 5_000, shift=-2.0, seed=1)
    assert all(test.update(x[i : i + 16]) is None for i in range(0, len(x), 16))


def test_update_returns_the_index_of_the_value_that_fired_and_restarts():
    test = Cusum(k=0.0, h=2.5)
    assert test.update([1.0, 1.0, 1.0, 1.0]) == 2
    assert test.statistic == 0.0
    assert test.update([1.0, 1.0]) is None and test.statistic == 2.0


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="h > 0"):
        Cusum(k=0.5, h=0.0)
    with pytest.raises(ValueError, match="lam > 0"):
        PageHinkley(delta=0.1, lam=-1.0)
