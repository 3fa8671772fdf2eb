"""Settings that declare their ranges once, on the dataclass field (issue #32).

A numeric setting of an analysis dataclass is declared with :func:`ranged`;
the command line's option check, the model file's state check
(:func:`gaitcli.model.validate_state`) and the dataclass itself
(:func:`check`, called in ``__post_init__``) all read the same
:class:`Range`, so a value the command line accepts is a value a model file
may hold, and the other way round.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any


def _num(x: float) -> str:
    return f"{x:g}"


@dataclass(frozen=True)
class Range:
    """The values a numeric setting may take: ``lo <= v <= hi`` (``lo < v`` with ``open_lo``), finite.

    Examples
    --------
    >>> r = Range(0.0, 1.0, open_lo=True, unit="s")
    >>> r.contains(0.5), r.contains(0.0), r.contains(float("nan"))
    (True, False, False)
    >>> r.expected()
    'a finite number more than 0 and at most 1 s'
    """

    lo: float | None = None
    hi: float | None = None
    open_lo: bool = False
    integer: bool = False
    unit: str = ""

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is a number (a whole one for an integer setting) inside the range."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not (isinstance(value, int) or float(value).is_integer()):
            return False
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value <= self.lo if self.open_lo else value < self.lo):
            return False
        return self.hi is None or value <= self.hi

    def expected(self) -> str:
        """What a valid value is, in words (for messages)."""
        low = "" if self.lo is None else f"{'more than' if self.open_lo else 'at least'} {_num(self.lo)}"
        high = "" if self.hi is None else f"at most {_num(self.hi)}"
        bounds = " and ".join(p for p in (low, high) if p)
        kind = "a whole number" if self.integer else "a finite number"
        return f"{kind} {bounds}" + (f" {self.unit}" if self.unit else "")


#: The analysis settings' ranges, each used by its dataclass field, the command line and the model check.
#: Savitzky-Golay derivative window (:class:`gaitcli.kinematics.DerivativeFilter`), seconds.
SG_WINDOW_S = Range(0.0, 1.0, open_lo=True, unit="s")
#: Savitzky-Golay polynomial order.
SG_ORDER = Range(1, 6, integer=True)
#: Accepted cycle duration bounds (:class:`gaitcli.cycles.CycleBounds`), seconds.
CYCLE_S = Range(0.0, 60.0, open_lo=True, unit="s")
#: Hand-set event offset (:class:`gaitcli.pipeline.Pipeline`), frames (8 s at 120 Hz: several cycles).
EVENT_OFFSET_FRAMES = Range(-1000, 1000, integer=True, unit="frames")

#: Fewest accepted cycles of a subject, side and phase, one rule for training and scoring: a Step-1 fit needs them
#: (the cross-validation of the number of RBFs needs whole cycles in every fold), and so does a leg to be scored.
MIN_PHASE_CYCLES = 3


def ranged(default: Any, rng: Range) -> Any:
    """A dataclass field with ``default`` whose values are declared by ``rng``."""
    return dataclasses.field(default=default, metadata={"range": rng})


def declared(cls: type) -> dict[str, Range]:
    """The declared ranges of a dataclass (or instance), by field name."""
    return {f.name: f.metadata["range"] for f in dataclasses.fields(cls) if "range" in f.metadata}


def range_of(cls: type, name: str) -> Range:
    """The declared range of one field (KeyError when it declares none)."""
    return declared(cls)[name]


def check(obj: Any) -> None:
    """Raise ValueError naming the first field of ``obj`` outside its declared range."""
    for name, rng in declared(obj).items():
        value = getattr(obj, name)
        if not rng.contains(value):
            raise ValueError(f"{type(obj).__name__}.{name} is {value!r}; expected {rng.expected()}")
