"""Sequential change tests on a stream of scalars: one-sided CUSUM and Page-Hinkley.

Both accumulate evidence that the stream's mean has gone *up* and fire when the evidence
passes a threshold; feed `-x` to watch for a decline. `update` takes the values of one batch
in order and returns the index of the value that made the test fire (or None); after
firing, the test starts from zero again.
"""

from __future__ import annotations

from collections.abc import Iterable


class Cusum:
    """One-sided CUSUM for standardised values z (mean 0, sd 1 while nothing changed).

    g <- max(0, g + z - k); fires when g > h. `k` is half the shift (in sd) it is tuned to
    catch; the mean delay for a shift d > k is about h / (d - k) samples, and false alarms
    come about every exp(2 k h) samples for Gaussian z (Siegmund's approximation).
    """

    def __init__(self, k: float, h: float) -> None:
        if k < 0 or h <= 0:
            raise ValueError(f"CUSUM needs k >= 0 and h > 0, got k={k}, h={h}")
        self.k, self.h = k, h
        self.statistic = 0.0

    def reset(self) -> None:
        self.statistic = 0.0

    def update(self, values: Iterable[float]) -> int | None:
        g, k, h = self.statistic, self.k, self.h
        for i, z in enumerate(values):
            g = max(0.0, g + float(z) - k)
            if g > h:
                self.statistic = 0.0
                return i
        self.statistic = g
        return None


class PageHinkley:
    """Page-Hinkley test for an increase of the mean, against the stream's own running mean.

    m_t = sum_{i<=t} (x_i - mean_t - delta), fires when m_t - min(m) > lam. `delta` is the
    change size to ignore, `lam` the evidence needed (both in the stream's units).
    """

    def __init__(self, delta: float, lam: float) -> None:
        if delta < 0 or lam <= 0:
            raise ValueError(f"Page-Hinkley needs delta >= 0 and lam > 0, got delta={delta}, lam={lam}")
        self.delta, self.lam = delta, lam
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self.mean = 0.0
        self.cumulative = 0.0
        self.minimum = 0.0

    @property
    def statistic(self) -> float:
        return self.cumulative - self.minimum

    def update(self, values: Iterable[float]) -> int | None:
        for i, x in enumerate(values):
            self.count += 1
            self.mean += (float(x) - self.mean) / self.count
            self.cumulative += float(x) - self.mean - self.delta
            self.minimum = min(self.minimum, self.cumulative)
            if self.statistic > self.lam:
                self.reset()
                return i
        return None
