"""Value ranges declared beside the fields of the frozen config dataclasses, and the check that enforces them.

A field says its range where it is defined (``steps: int = checked(6000, POSITIVE_INT)``) and the class's
``__post_init__`` calls :func:`check_fields`, so no list of field names has to be kept in step with the fields,
and a library caller gets the same one-line error the CLI gives. Plain Python, no heavy imports: ``hands/`` uses
it too.
"""

from __future__ import annotations

import dataclasses
import math
import numbers


@dataclasses.dataclass(frozen=True)
class Range:
    """Finite real numbers between ``low`` and ``high`` (None: unbounded; each end closed unless ``*_open``),
    integers only when ``integer``, None too when ``optional``. Booleans are never numbers here."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    optional: bool = False
    rule: str | None = None  # the error message's words; None: written from the bounds

    def describe(self) -> str:
        if self.rule is not None:
            return self.rule
        kind = "an integer" if self.integer else "a number"
        if self.low is not None and self.high is not None:
            text = (f"{kind} in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}"
                    f"{')' if self.high_open else ']'}")
        elif self.low is not None:
            text = f"{kind} {'>' if self.low_open else '>='} {self.low:g}"
        elif self.high is not None:
            text = f"{kind} {'<' if self.high_open else '<='} {self.high:g}"
        else:
            text = "a finite integer" if self.integer else "a finite number"
        return text + (" or None" if self.optional else "")

    def allows(self, v) -> bool:
        if v is None:
            return self.optional
        if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)):
            return False
        if self.integer and int(v) != v:
            return False
        if self.low is not None and (v <= self.low if self.low_open else v < self.low):
            return False
        return self.high is None or (v < self.high if self.high_open else v <= self.high)

    def check(self, what: str, v) -> None:
        if not self.allows(v):
            raise ValueError(f"{what} must be {self.describe()}, got {v!r}")


POSITIVE_INT = Range(low=1, integer=True, rule="a positive integer")
NON_NEGATIVE_INT = Range(low=0, integer=True, rule="a non-negative integer")
POSITIVE = Range(low=0, low_open=True, rule="positive")
NON_NEGATIVE = Range(low=0, rule="non-negative")
POSITIVE_OR_NONE = Range(low=0, low_open=True, optional=True, rule="positive or None")
POSITIVE_INT_OR_NONE = Range(low=1, integer=True, optional=True, rule="a positive integer or None")
FRACTION = Range(low=0, high=1)  # [0, 1]
FRACTION_OR_NONE = Range(low=0, high=1, optional=True)
DECAY = Range(low=0, high=1, low_open=True)  # (0, 1]: a factor that shrinks, or 1 to keep


def checked(default, allowed: Range):
    """A dataclass field with this default whose values ``allowed`` admits (enforced by :func:`check_fields`)."""
    return dataclasses.field(default=default, metadata={"allowed": allowed})


def check_fields(instance) -> None:
    """Raise ValueError naming ``Class.field`` for the first field whose value its declared Range refuses."""
    for f in dataclasses.fields(instance):
        allowed = f.metadata.get("allowed")
        if allowed is not None:
            allowed.check(f"{type(instance).__name__}.{f.name}", getattr(instance, f.name))


def unchecked_numeric_fields(cls) -> list[str]:
    """The numeric fields of dataclass ``cls`` that declare no Range (a test keeps this empty)."""
    numeric = {"int", "float", "int | None", "float | None", int, float}
    return [f.name for f in dataclasses.fields(cls) if f.type in numeric and "allowed" not in f.metadata]
