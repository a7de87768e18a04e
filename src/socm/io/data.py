"""Reading YAML and JSON files into plain data, every problem one located error.

Only safe constructors are used (plain mappings, lists, strings, numbers,
booleans, null); a key given twice in one mapping is refused (YAML would keep
the last silently, and a repeated ``tasks:`` would drop the first list).
YAML numbers in exponent form without a dot (``5e-2``) are floats, as in JSON.

Hostile files are refused before they cost more than their size: a file
larger than :data:`MAX_FILE_BYTES`, data nested deeper than :data:`MAX_DEPTH`
levels, or more than :data:`MAX_NODES` values once YAML aliases are expanded
(a kilobyte of nested aliases can stand for billions). YAML is first read as
a stream of events, which costs its size, and only then built.
"""

from __future__ import annotations

import json
import re
from collections.abc import Hashable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from ..core.errors import InputError, ScenarioError, suggest
from ..core.scenario import BUILTIN

__all__ = ["MAX_DEPTH", "MAX_FILE_BYTES", "MAX_NODES", "SUFFIXES", "parse_json", "parse_yaml",
           "read_data"]

SUFFIXES = (".yaml", ".yml", ".json")
#: Largest file read, in bytes (the largest scenario ``socm generate`` makes is ~15 MB).
MAX_FILE_BYTES = 32 * 1024 * 1024
#: Deepest nesting of lists and mappings (a scenario needs 4 levels).
MAX_DEPTH = 32
#: Most values in one document, YAML aliases expanded (the largest generated scenario
#: holds ~1.7 million).
MAX_NODES = 5_000_000
#: Digits of an integer (Python refuses to convert more than 4,300 on its own).
MAX_DIGITS = 400


if TYPE_CHECKING:  # libyaml's has the same constructors and resolvers
    _SafeLoader = yaml.SafeLoader
else:
    _SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class _Loader(_SafeLoader):
    """The safe loader (libyaml's where PyYAML has it), refusing a key given twice."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False
                          ) -> dict[Hashable, Any]:
        if isinstance(node, yaml.MappingNode):
            first: dict[Any, int] = {}  # each key (any YAML value) and its line
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor`, not a key
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    if key in first:
                        raise yaml.constructor.ConstructorError(
                            None, None, f"duplicate key '{key}' (first on line {first[key]})",
                            key_node.start_mark)
                except TypeError:  # an unhashable key: the base class says so
                    break
                first[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        _check_digits(node.value)
        return super().construct_yaml_int(node)


_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)


def _check_digits(text: str) -> None:
    if len(text) > MAX_DIGITS:
        raise ScenarioError(f"an integer of {len(text):,} digits; at most {MAX_DIGITS} are read",
                            code="too_large")


def _json_int(text: str) -> int:
    _check_digits(text)
    return int(text)


# YAML 1.1 wants a dot in a float; 5e-2 and 1E3 are floats here too, as in JSON.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def _too_large(what: str) -> ScenarioError:
    return ScenarioError(what, code="too_large")


def _check_yaml_events(text: str) -> None:
    """Depth and expanded size of a YAML text, from its event stream (which libyaml
    produces a token at a time, whatever the nesting), before anything is built."""
    open_sizes: list[int] = [0]  # expanded values inside each open collection
    anchors: list[str | None] = []
    sizes: dict[str | None, int] = {}  # an anchor's expanded value count
    for event in yaml.parse(text, Loader=_Loader):
        if isinstance(event, yaml.CollectionStartEvent):
            if len(anchors) >= MAX_DEPTH:
                raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels", code="too_deep")
            anchors.append(event.anchor)
            open_sizes.append(0)
            continue
        if isinstance(event, yaml.CollectionEndEvent):
            n = 1 + open_sizes.pop()
            anchor = anchors.pop()
        elif isinstance(event, yaml.ScalarEvent):
            n, anchor = 1, event.anchor
        elif isinstance(event, yaml.AliasEvent):
            n, anchor = sizes.get(event.anchor, 1), None  # an unknown alias: build reports it
        else:
            continue
        if anchor is not None:
            sizes[anchor] = n
        open_sizes[-1] += n
        if open_sizes[-1] > MAX_NODES:
            raise _too_large(f"more than {MAX_NODES:,} values once its aliases are expanded")


def parse_yaml(text: str) -> Any:
    """Plain data from YAML text, within the bounds of this module: any of what the safe
    loader builds (mappings, lists, strings, numbers, booleans, null, dates)."""
    try:
        _check_yaml_events(text)
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        # PyYAML 6.0.5 and later have a nesting limit of their own, met while the
        # scanner looks ahead, before the events above reach ours: the same error
        if "nesting depth" in (getattr(exc, "problem", None) or str(exc)):
            raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels",
                                code="too_deep") from None
        raise


def parse_json(text: str) -> Any:
    """Plain data from JSON text, within the bounds of this module."""
    # Every value but the first follows a ',' or ':' or opens a container: counting them
    # bounds the values before any is built (text in strings can only overcount).
    if sum(text.count(c) for c in ",:[{") + 1 > MAX_NODES:
        raise _too_large(f"more than {MAX_NODES:,} values")
    try:
        data = json.loads(text, object_pairs_hook=_unique_pairs, parse_int=_json_int)
    except RecursionError:
        raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels", code="too_deep") from None
    stack = [(data, 1)]
    while stack:  # iteratively: the depth is not yet known to be small
        value, depth = stack.pop()
        if isinstance(value, dict | list):
            if depth > MAX_DEPTH:
                raise ScenarioError(f"nested deeper than {MAX_DEPTH} levels", code="too_deep")
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict)
                                                  else value))
    return data


def _unique_pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``json.loads`` hook: the same refusal of a repeated key for JSON."""
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ScenarioError(f"malformed JSON: duplicate key '{key}'", code="duplicate_key")
        out[key] = value
    return out


def read_data(path: Path, builtins: bool = True) -> Any:
    """Parse a YAML or JSON file, chosen by extension.

    Problems raise :class:`InputError` without a source (the caller adds it
    with :meth:`InputError.located`). ``builtins``: mention the built-in
    scenarios in the messages (for scenario files; off for other files).
    """
    suffix = path.suffix.lower()
    if path.is_dir():
        raise ScenarioError("is a directory, not a file", code="not_a_file")
    if path.exists() and not path.is_file():
        raise ScenarioError("not a regular file", code="not_a_file")
    if suffix not in SUFFIXES:
        names = ", ".join(sorted(BUILTIN))
        also = (f", or a built-in scenario: {names}{suggest(path.name.lower(), BUILTIN)}"
                if builtins else "")
        raise ScenarioError(f"unsupported file type '{suffix or path.name}': use .yaml, .yml "
                            f"or .json{also}", code="unsupported_file_type")
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise _too_large(f"{size:,} bytes; files of up to {MAX_FILE_BYTES:,} bytes are "
                             "read")
        text = path.read_text(encoding="utf-8-sig")  # a byte-order mark is not content
    except FileNotFoundError:
        hint = suggest(path.name, BUILTIN) if builtins else ""
        raise ScenarioError(f"no such file{hint}", code="file_not_found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read file ({exc.__class__.__name__}: {exc})",
                            code="unreadable_file") from None
    try:
        return parse_json(text) if suffix == ".json" else parse_yaml(text)
    except InputError:
        raise
    except json.JSONDecodeError as exc:
        raise ScenarioError(f"line {exc.lineno}, column {exc.colno}: malformed JSON: "
                            f"{exc.msg}", code="malformed_file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        code = "duplicate_key" if "duplicate key" in problem else "malformed_file"
        raise ScenarioError(f"{where}malformed YAML: {problem}", code=code) from None
