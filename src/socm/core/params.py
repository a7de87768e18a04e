"""Parameter constraints, declared once per estimator and checked at the boundary.

As in scikit-learn's ``_parameter_constraints``: each estimator class maps
every parameter of its constructor to the list of things it may be (an
:class:`Interval`, an :class:`Options`, a type, or ``None``). ``fit`` checks
the parameters against the table; model files are checked against it on
load; the command line reuses it for its options. Constructors store their
arguments untouched, so ``get_params``/``set_params`` round-trip.
"""

from __future__ import annotations

import functools
import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from numbers import Integral, Real
from typing import Any, ClassVar, Self, TypeGuard

import numpy as np

from .errors import ParameterError, describe_value

__all__ = ["Constraint", "Interval", "Options", "ParamsMixin", "check_choice", "check_param",
           "constraints_of", "describe"]

#: Sizes past these are typing slips, not runs a machine could hold.
MAX_ITERATIONS = 100_000_000
MAX_SIDE = 1_000
MAX_MAPS = 10_000


@dataclass(frozen=True)
class Interval:
    """Numbers of ``kind`` (``Integral`` or ``Real``) between ``low`` and ``high``
    (``None``: unbounded); ``closed`` is ``"both"``, ``"left"``, ``"right"`` or
    ``"neither"``. Real intervals hold finite numbers only; booleans are never numbers."""

    kind: type
    low: float | None
    high: float | None
    closed: str = "both"

    def holds_type(self, value: object) -> TypeGuard[Real]:
        if isinstance(value, bool | np.bool_):
            return False
        if self.kind is Integral:
            return isinstance(value, Integral)
        return isinstance(value, Real) and not isinstance(value, complex)

    def __contains__(self, value: object) -> bool:
        if not self.holds_type(value) or (self.kind is Real and not math.isfinite(value)):
            return False
        # A real number of any kind (int, float, NumPy's, Fraction...); numbers.Real
        # declares only < and <= for the type checker.
        number: Any = value
        low_ok = self.low is None or (number >= self.low if self.closed in ("both", "left")
                                      else number > self.low)
        high_ok = self.high is None or (number <= self.high if self.closed in ("both", "right")
                                        else number < self.high)
        return low_ok and high_ok

    def describe(self) -> str:
        noun = "an integer" if self.kind is Integral else "a number"

        def num(v: float) -> str:
            return str(int(v)) if self.kind is Integral else f"{v:g}"

        low, high = self.low, self.high
        if high is None:
            if low is None:  # (no interval of socm's is unbounded on both sides)
                return noun
            return f"{noun} {'>=' if self.closed in ('both', 'left') else '>'} {num(low)}"
        if low is None:
            return f"{noun} {'<=' if self.closed in ('both', 'right') else '<'} {num(high)}"
        left = "[" if self.closed in ("both", "left") else "("
        right = "]" if self.closed in ("both", "right") else ")"
        return f"{noun} in {left}{num(low)}, {num(high)}{right}"


@dataclass(frozen=True)
class Options:
    """One of a fixed set of values (strings)."""

    values: tuple[str, ...]

    def __contains__(self, value: object) -> bool:
        return isinstance(value, str) and value in self.values

    def describe(self) -> str:
        return f"one of {', '.join(self.values)}"


#: One thing a parameter may be: in an interval, one of some options, an instance of a
#: type (``bool``: a Python or NumPy boolean), or ``None``.
Constraint = Interval | Options | type | None


def _satisfies(value: object, constraint: Constraint) -> bool:
    if constraint is None:
        return value is None
    if isinstance(constraint, Interval | Options):
        return value in constraint
    if constraint is bool:
        return isinstance(value, bool | np.bool_)
    return isinstance(value, constraint)


def describe(constraints: Sequence[Constraint]) -> str:
    """The allowed values, in words: ``an integer >= 1 or None``."""
    words = []
    for c in constraints:
        if c is None:
            words.append("None")
        elif isinstance(c, Interval | Options):
            words.append(c.describe())
        elif c is bool:
            words.append("a boolean")
        else:
            words.append(f"a {c.__name__}")
    return " or ".join(words)


def problem(value: object, constraints: Sequence[Constraint]) -> tuple[str, str] | None:
    """``None`` when ``value`` satisfies one of ``constraints``; else the error code and
    the words after ``must be``."""
    if any(_satisfies(value, c) for c in constraints):
        return None
    numeric = [c for c in constraints if isinstance(c, Interval)]
    if any(c.holds_type(value) for c in numeric):
        if isinstance(value, Real) and not math.isfinite(value):
            return "out_of_range", f"a finite number, got {value}"
        return "out_of_range", f"{describe(constraints)}, got {value!r}"
    if any(isinstance(c, Options) for c in constraints) and isinstance(value, str):
        return "invalid_choice", f"{describe(constraints)}, got {value!r}"
    return "wrong_type", f"{describe(constraints)}, got {describe_value(value)}"


def check_param(name: str, value: object, constraints: Sequence[Constraint]) -> None:
    """Raise :class:`ParameterError` (located at ``name``) unless ``value`` is allowed."""
    if any(_satisfies(value, c) for c in constraints):
        return
    found = problem(value, constraints)
    if found is not None:
        code, words = found
        raise ParameterError(f"must be {words}", (name,), code=code)


def constraints_of(estimator: type[ParamsMixin], name: str) -> list[Constraint]:
    """What parameter ``name`` of ``estimator`` may be (its ``_parameter_constraints``
    entry), for other layers that check the same values (the command line)."""
    return estimator._parameter_constraints[name]


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    """:func:`check_param` for a value from ``choices``."""
    if not (isinstance(value, str) and value in choices):  # the common case costs one test
        check_param(name, value, [Options(tuple(choices))])


class ParamsMixin:
    """``get_params``/``set_params`` from the constructor's signature, ``repr`` from
    them, and ``_validate_params`` against the class's ``_parameter_constraints``."""

    _parameter_constraints: ClassVar[dict[str, list[Constraint]]] = {}

    @classmethod
    def _param_names(cls) -> list[str]:
        return list(_signature_names(cls.__init__))

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> Self:
        valid = self._param_names()
        for name, value in params.items():
            if name not in valid:
                raise ParameterError(f"invalid parameter {name!r} for {type(self).__name__}; "
                                     f"valid parameters: {', '.join(valid)}", (name,),
                                     code="invalid_parameter")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    def _validate_params(self) -> None:
        for name in _signature_names(type(self).__init__):
            check_param(name, getattr(self, name), self._parameter_constraints[name])


@functools.cache
def _signature_names(init: Callable[..., None]) -> tuple[str, ...]:
    """A constructor's parameter names (``inspect.signature`` is slow to ask each time)."""
    return tuple(p for p in inspect.signature(init).parameters if p != "self")
