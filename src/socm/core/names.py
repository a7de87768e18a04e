"""Names and feature sets: one set of rules for files, Python calls, the CLI and the service.

A name (a feature, a task id, a robot) is a string, stripped of surrounding
whitespace and put in Unicode normal form C, so ``"é"`` typed either way is
one name; it may not be empty, longer than :data:`MAX_NAME` characters, or
hold a control character (NUL, newline, tab, ...) or an invisible format character
(Unicode category Cf: zero-width spaces and joiners, bidirectional overrides such
as U+202E, the byte-order mark), which would make two names look alike or one
read backwards. :func:`clean_name` is the rule, wherever a name is read (files,
Python calls, request bodies, URL paths, command-line options). A feature's name may also
not hold ``,`` or ``=``, which separate the items and weights of
``--requires "A,B=0.5"``.

A feature set (what a task requires, what a robot has, what a query states)
is a list of names (weight 1 each) or a mapping name -> weight in (0, 1].
"""

from __future__ import annotations

import unicodedata
from collections.abc import Mapping, Sequence
from numbers import Real

import numpy as np
from numpy.typing import NDArray

from .errors import InputError, Loc, describe_value, some, suggest

__all__ = ["MAX_NAME", "FeatureSetLike", "clean_feature_name", "clean_name", "feature_weights",
           "unknown", "weight_value"]

#: A feature set as a caller gives one: feature names, weight 1 each (a single string
#: is one name), or a mapping name -> weight. :func:`feature_weights` checks it.
FeatureSetLike = str | Sequence[str] | NDArray[np.str_] | Mapping[str, float]

#: Longest name accepted, in characters.
MAX_NAME = 200
_FEATURE_SET = "must be a list of feature names or a mapping feature -> weight"


def clean_name(value: object, what: str = "a name", loc: Loc = ()) -> str:
    """``value`` as a name (see the module docstring), or an :class:`InputError`."""
    if not isinstance(value, str):
        raise InputError(f"{what} must be a string, got {describe_value(value)}", loc,
                         code="wrong_type")
    name = value.strip()
    if not name.isascii():  # ASCII is already in normal form C
        name = unicodedata.normalize("NFC", name)
    if name and len(name) <= MAX_NAME and name.isprintable():  # the common case, at once
        return name
    if not name:
        raise InputError(f"{what} must not be empty", loc, code="invalid_name")
    if len(name) > MAX_NAME:
        raise InputError(f"{what} is {len(name)} characters long; the limit is {MAX_NAME}",
                         loc, code="invalid_name")
    bad = next((c for c in name if unicodedata.category(c) in _REFUSED), None)
    if bad is not None:
        kind = _REFUSED[unicodedata.category(bad)]
        said = unicodedata.name(bad, "")
        raise InputError(f"{what} {describe_value(name)} holds the {kind} "
                         f"U+{ord(bad):04X}{' ' + said if said else ''}", loc,
                         code="invalid_name")
    return name


#: Unicode general categories a name may not hold, each with how a message says it: the
#: controls and line breaks, and the invisible format characters (zero-width spaces and
#: joiners, bidirectional overrides and isolates, the byte-order mark, soft hyphens) that
#: make two names look the same on screen, or one read backwards.
_REFUSED = {"Cc": "control character", "Zl": "control character",
            "Zp": "control character", "Cf": "invisible format character",
            "Cs": "unpaired surrogate"}


def clean_feature_name(value: object, loc: Loc = ()) -> str:
    """A feature's name: a name with no ``,`` or ``=``."""
    name = clean_name(value, "a feature name", loc)
    if "," in name or "=" in name:
        raise InputError(f"feature name '{name}' holds ',' or '=', which separate "
                         "--requires items and weights; rename it", loc, code="invalid_name")
    return name


def weight_value(value: object, name: str, loc: Loc = ()) -> float:
    """A weight in (0, 1] as a float: Python and NumPy numbers, never booleans."""
    if type(value) is not float and type(value) is not int:  # the common cases skip this
        if isinstance(value, bool | np.bool_) or not isinstance(value, Real | np.number) \
                or isinstance(value, complex | np.complexfloating):
            raise InputError(f"weight of '{name}' must be a number in (0, 1], got "
                             f"{describe_value(value)}", loc, code="wrong_type")
        value = float(value)
    if 0 < value <= 1:  # also refuses NaN
        return float(value)
    try:
        shown = str(float(value))  # as the weights that pass are shown: 2 -> 2.0
    except OverflowError:  # an integer past any float
        shown = describe_value(value)
    raise InputError(f"weight of '{name}' must be in (0, 1], got {shown}", loc,
                     code="out_of_range")


def feature_weights(value: object, *, allow_empty: bool = False, loc: Loc = ()
                    ) -> dict[str, float]:
    """A feature set as ``{name: weight}``, in the order given.

    ``value`` is a list (or tuple, or 1-D array) of names, weight 1 each; a
    mapping name -> weight; or a single string, read as one feature (never
    split into letters). A name given twice (after normalisation) is refused.
    Errors carry ``loc`` plus the item: ``loc + (1,)`` for the second list
    item, ``loc + (name,)`` for a mapping's weight.
    """
    if isinstance(value, str):
        if "," in value:
            raise InputError(f"{describe_value(value)} is one string; give the features as "
                             "a list, e.g. ['A', 'B']", loc, code="wrong_type")
        value = [value]
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if isinstance(value, Mapping):
        items = list(value.items())
        keyed = True
    elif isinstance(value, list | tuple):
        items = [(v, 1.0) for v in value]
        keyed = False
    else:
        raise InputError(f"{_FEATURE_SET} (got {describe_value(value)})", loc,
                         code="wrong_type")
    out: dict[str, float] = {}
    for i, (raw, w) in enumerate(items):
        if (type(raw) is str and raw.isascii() and raw.isprintable() and raw
                and len(raw) <= MAX_NAME and raw[0] != " " and raw[-1] != " "):
            name = raw  # already a clean name: the common case, without the calls
        else:
            name = clean_name(raw, "a feature name", _item(loc, keyed, raw, i))
        if name in out:
            where = _item(loc, keyed, raw, i)
            firsts = [j for j, (r, _) in enumerate(items) if r == raw or (
                isinstance(r, str) and clean_name(r) == name)]
            then = (f"'{items[firsts[0]][0]}'" if keyed else f"items {firsts[0]} and {i}")
            raise InputError(f"feature '{name}' is listed twice ({then})", where,
                             code="duplicate_feature")
        out[name] = (w if type(w) is float and 0 < w <= 1 else
                     weight_value(w, name, _item(loc, keyed, raw, i))) if keyed else 1.0
    if not out and not allow_empty:
        raise InputError("must name at least one feature", loc, code="empty")
    return out


def _item(loc: Loc, keyed: bool, raw: object, i: int) -> Loc:
    """Where item ``i`` of a feature set is: its name in a mapping, its index in a list."""
    return loc + ((raw if keyed and isinstance(raw, str) else i),)


def unknown(kind: str, name: str, known: list[str], loc: Loc = (), listing: bool = True
            ) -> InputError:
    """The ``unknown_<kind>`` error for ``name``, with a suggestion and (``listing``) the
    known names."""
    listed = f"; known {kind}s: {some(known)}" if listing else ""
    return InputError(f"unknown {kind} '{name}'{suggest(name, known)}{listed}", loc,
                      code=f"unknown_{kind}")
