"""How the reports write numbers: one place, so that a table, an answer and a summary line
agree on digits, signs and what a missing value reads as."""

from __future__ import annotations

from dpa_analysis.over_runs import Estimate, Spread

MISSING = "-"


def plural(n: int, noun: str) -> str:
    return noun if n == 1 else f"{noun}s"


def count(n: int, noun: str) -> str:
    """'1 seed', '3 seeds'."""
    return f"{n} {plural(n, noun)}"


def number(value: float | int | None, digits: int = 1, sign: bool = False, missing: str = MISSING) -> str:
    """A float with `digits` decimals (and its sign, with `sign`), an int as it is, `missing` for None."""
    if value is None:
        return missing
    if isinstance(value, int):
        return f"{value:+d}" if sign else str(value)
    return f"{value:{'+' if sign else ''}.{digits}f}"


def percent(share: float | None, digits: int = 1) -> str:
    return MISSING if share is None else f"{share:.{digits}%}"


def estimate(
    e: Estimate | None, digits: int = 0, sign: bool = False, runs: bool = False, missing: str = "n/a"
) -> str:
    """'mean [ci_low, ci_high]', or 'mean (n=runs)' without a CI; with `runs`, '(n=runs)' after a
    CI too."""
    if e is None:
        return missing
    text = number(e.mean, digits, sign)
    if e.ci_low is not None:
        text += f" [{number(e.ci_low, digits, sign)}, {number(e.ci_high, digits, sign)}]"
        if not runs:
            return text
    return f"{text} (n={e.runs})"


def spread(s: Spread | None, digits: int = 1) -> str:
    """'mean ± std [min, max] (n=runs)'; no '± std' for one run."""
    if s is None:
        return MISSING
    std = "" if s.std is None else f" ± {number(s.std, digits)}"
    return f"{number(s.mean, digits)}{std} [{number(s.min, digits)}, {number(s.max, digits)}] (n={s.runs})"
