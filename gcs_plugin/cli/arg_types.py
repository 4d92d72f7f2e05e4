"""Range-checked argparse `type=` functions: the one way every `dronepaint` command reads a
number from its command line.

`float_in(lo, hi)` accepts a finite float in [lo, hi] (ends open on request); `int_in(lo, hi)`
an integer in [lo, hi]. A value outside is refused by argparse itself, before any work, with
exit code 2 and a message naming the option, the value and the range::

    dronepaint plan: error: argument --speed: 1e9 is not a finite number in (0, 5] m/s

Nothing is clamped: a value the planner would silently cap (a speed above the safety limit)
is refused instead. NaN and ±inf never pass `float_in` unless `allow_inf` (e.g. `sim
--speedup inf`). Argparse applies `type=` only to strings, so non-string defaults are kept as
written; they must lie in the range (tests check the defaults through the parser).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

#: The largest seed numpy's SeedSequence and `random.Random` both take as one 32-bit word.
SEED_MAX = 2**32 - 1
PORT_MAX = 65535


def _interval(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def float_in(lo: float, hi: float, *, unit: str = "", lo_open: bool = False,
             hi_open: bool = False, allow_inf: bool = False) -> Callable[[str], float]:
    """An argparse type: a float in [lo, hi] (or open ends); `allow_inf` also takes +inf."""
    rng = _interval(lo, hi, lo_open, hi_open) + (f" {unit}" if unit else "")
    what = "a number" if allow_inf else "a finite number"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if allow_inf and v == math.inf:
            return v
        ok = (math.isfinite(v) and (lo < v if lo_open else lo <= v)
              and (v < hi if hi_open else v <= hi))
        if not ok:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what} in {rng}"
                                             + (" (or inf)" if allow_inf else ""))
        return v

    parse.__name__ = "float_in"
    return parse


def int_in(lo: int, hi: int, *, unit: str = "") -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi] (decimal digits, optional sign)."""
    rng = f"[{lo}, {hi}]" + (f" {unit}" if unit else "")

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer in {rng}") from None
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer in {rng}")
        return v

    parse.__name__ = "int_in"
    return parse


def int_list_in(lo: int, hi: int, count: int, *, metavar: str) -> Callable[[str], tuple[int, ...]]:
    """An argparse type: exactly `count` comma-separated integers, each in [lo, hi]."""
    one = int_in(lo, hi)

    def parse(text: str) -> tuple[int, ...]:
        parts = text.split(",")
        if len(parts) != count:
            raise argparse.ArgumentTypeError(f"{text!r} is not {metavar} ({count} integers in "
                                             f"[{lo}, {hi}], comma-separated)")
        return tuple(one(p.strip()) for p in parts)

    parse.__name__ = "int_list_in"
    return parse


#: Common argparse types.
SEED = int_in(0, SEED_MAX)
PORT = int_in(1, PORT_MAX)
