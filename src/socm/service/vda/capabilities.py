"""Onboarding vehicles nobody registered: a rule file that turns a VDA 5050 factsheet
into the model's features (``socm serve --vda-capabilities FILE``)::

    rules:
      - when: {actionType: pick}             # protocolFeatures.agvActions[].actionType
        give: [Arm]
      - when: {agvClass: FORKLIFT}           # typeSpecification.agvClass
        give: {Lift: 1.0}
      - when: {navigationType: AUTONOMOUS}   # typeSpecification.navigationTypes[]
        give: [Mobile]
      - when: {loadType: EPAL}               # loadSpecification.loadSets[].loadType
        give: [Pallet]
      - when: {speedMax: {at_least: 1.5}}    # a number of physicalParameters, bounded
        give: [Fast]

A rule's ``when`` names one thing the factsheet says; ``give`` is a feature set (a
list, or feature -> weight in (0, 1]). A vehicle gets every feature of every rule
that holds, each at its largest weight. Without the file, a vehicle that is not
bound to a robot is only listed (``GET /robots?unbound=true``) and gets no work.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...core.errors import InputError, Loc
from ...core.names import feature_weights, unknown
from ...io.data import read_data

__all__ = ["MAX_RULES", "CapabilityRules"]

#: Rules a file may hold, at most.
MAX_RULES = 1000
#: What a rule's ``when`` may name: the factsheet's lists of names...
_NAMED = {"actionType": ("protocolFeatures", "agvActions", "actionType"),
          "agvClass": ("typeSpecification", "agvClass", None),
          "navigationType": ("typeSpecification", "navigationTypes", None),
          "loadType": ("loadSpecification", "loadSets", "loadType")}
#: ...and the numbers of physicalParameters.
_BOUNDED = ("speedMin", "speedMax", "accelerationMax", "decelerationMax", "heightMin",
            "heightMax", "width", "length")


@dataclass(frozen=True)
class _Rule:
    key: str
    value: str | None                   # a name to find, or
    bounds: tuple[float, float] | None  # a number's bounds (at_least, at_most)
    give: dict[str, float]

    def holds(self, factsheet: Mapping[str, Any]) -> bool:
        if self.bounds is not None:
            number = _get(factsheet, ("physicalParameters", self.key))
            return (isinstance(number, int | float) and not isinstance(number, bool)
                    and self.bounds[0] <= number <= self.bounds[1])
        return self.value in _names(factsheet, _NAMED[self.key])


class CapabilityRules:
    """Rules read from a file, checked against the model's features."""

    def __init__(self, rules: Sequence[_Rule]):
        self.rules = list(rules)

    @classmethod
    def load(cls, path: str | Path, feature_names: Sequence[str]) -> CapabilityRules:
        data = read_data(Path(path))
        return cls.parse(data, feature_names, str(path))

    @classmethod
    def parse(cls, data: object, feature_names: Sequence[str], source: str = "rules"
              ) -> CapabilityRules:
        def bad(message: str, loc: Loc, code: str = "invalid_input") -> InputError:
            return InputError(message, loc, source, code=code)

        if not isinstance(data, dict) or set(data) != {"rules"}:
            raise bad("a capabilities file holds one key, rules: a list of rules", ())
        items = data["rules"]
        if not isinstance(items, list):
            raise bad("rules is a list of {when, give}", ("rules",), "wrong_type")
        if len(items) > MAX_RULES:
            raise bad(f"at most {MAX_RULES} rules", ("rules",), "too_large")
        known = list(feature_names)
        rules = []
        for i, item in enumerate(items):
            loc: Loc = ("rules", i)
            if not isinstance(item, dict) or set(item) != {"when", "give"}:
                raise bad("a rule is {when, give}", loc)
            when = item["when"]
            if not isinstance(when, dict) or len(when) != 1:
                raise bad("when names one thing the factsheet says", (*loc, "when"))
            (key, value), = when.items()
            try:
                give = feature_weights(item["give"], loc=(*loc, "give"))
            except InputError as exc:
                raise exc.located(source) from None
            for j, feature in enumerate(give):
                if feature not in known:
                    raise unknown("feature", feature, known, (*loc, "give", j)).located(source)
            if key in _NAMED:
                if not isinstance(value, str) or not value:
                    raise bad(f"{key} is a name", (*loc, "when", key), "wrong_type")
                rules.append(_Rule(key, value, None, give))
            elif key in _BOUNDED:
                rules.append(_Rule(key, None, _bounds(value, (*loc, "when", key), bad), give))
            else:
                raise bad(f"unknown {key!r}: one of {', '.join([*_NAMED, *_BOUNDED])}",
                          (*loc, "when", key), "unknown_field")
        return cls(rules)

    def capabilities(self, factsheet: Mapping[str, Any]) -> dict[str, float]:
        """The features a vehicle with ``factsheet`` has: those of every rule that holds,
        each at its largest weight."""
        out: dict[str, float] = {}
        for rule in self.rules:
            if rule.holds(factsheet):
                for feature, weight in rule.give.items():
                    out[feature] = max(weight, out.get(feature, 0.0))
        return out


def _bounds(value: object, loc: Loc, bad: Any) -> tuple[float, float]:
    if not isinstance(value, dict) or not value or set(value) - {"at_least", "at_most"}:
        raise bad("a number's rule is {at_least: N} and/or {at_most: N}", loc)
    out = []
    for key, default in (("at_least", -math.inf), ("at_most", math.inf)):
        number = value.get(key, default)
        if isinstance(number, bool) or not isinstance(number, int | float) or \
                math.isnan(number):
            raise bad(f"{key} is a number", (*loc, key), "wrong_type")
        out.append(float(number))
    return out[0], out[1]


def _get(data: Any, path: Sequence[str]) -> Any:
    for key in path:
        if not isinstance(data, Mapping):
            return None
        data = data.get(key)
    return data


def _names(factsheet: Mapping[str, Any], where: tuple[str, str, str | None]) -> set[str]:
    """The names a factsheet gives at ``where``: a field, a list of names, or a field of
    each item of a list."""
    section, field, item_field = where
    found = _get(factsheet, (section, field))
    items = found if isinstance(found, list) else [found]
    if item_field is not None:
        items = [i.get(item_field) for i in items if isinstance(i, Mapping)]
    return {i for i in items if isinstance(i, str)}
