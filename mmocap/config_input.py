"""What config input must be: the YAML a config or sweep file (or a ``--set`` value) is written
in, and the rules every value of every config field keeps.

YAML: UTF-8 text (a UTF-16 file is told so), no key given twice in one mapping (PyYAML would keep
the last), nested at most :data:`MAX_YAML_DEPTH` deep, and at most :data:`MAX_YAML_VALUES` values
once its aliases are expanded (an alias bomb is refused before anything builds its text).

Values (:func:`plain_value_problem` on the raw value, :func:`magnitude_problem` on the validated
one; :class:`mmocap.config` applies both to every field of every section): a float is finite and
within +-:data:`MAX_FLOAT`, an integer within +-:data:`MAX_INT`; true/false is no number and a
YAML date no text; no text holds a control character and a path is not empty. A name that
becomes part of a path passes :func:`check_path_name`, whether it comes from a config or from data.
"""

from __future__ import annotations

import codecs
import datetime
import math
import re
import types
import typing
import unicodedata
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel

from mmocap.errors import MmocapError

MAX_FLOAT = 1e6
"""Largest magnitude of a float config value: above every quantity a config holds (metres, radians,
step-size factors, coefficients, thresholds), and far enough below overflow that the searches'
products of a few of them stay finite (``tracker.pso.c1: 1e308`` made NaN poses)."""
MAX_INT = 2**31 - 1
"""Largest magnitude of an integer config value (a 32-bit integer: seeds, counts, frame numbers)."""
MAX_YAML_DEPTH = 32
"""Deepest nesting of a YAML file or value (a config nests 4 deep; a deeper one is malformed)."""
MAX_YAML_VALUES = 100_000
"""Most values a YAML file or value may hold once its aliases are expanded (an alias bomb holds billions)."""


def check_path_name(value: str, key: str) -> str:
    """``value`` if it can name a file or folder inside another; ValueError naming ``key`` if it
    is empty, ``.``, holds a path separator or ``..`` (it would lead out of its folder) or a
    control character (a newline splits the lines of the files that hold the name).

    Names from data (a calibration's camera names) go through the same check as names from a config.
    """
    if (not isinstance(value, str) or value in ("", ".") or "/" in value or "\\" in value or ".." in value
            or control_character(value) is not None):
        raise ValueError(f"{key}: {value!r} becomes part of a path, so it may not be empty or '.' or hold '/', '\\', "
                         "'..' or a control character")
    return value


def control_character(text: str) -> str | None:
    """The first control character (a newline, a tab, NUL ...) of ``text``, else None."""
    return next((char for char in text if unicodedata.category(char) == "Cc"), None)


def _members(annotation: Any) -> tuple[Any, ...]:
    """The types an annotation allows: the members of a union, each with its Annotated metadata removed."""
    while typing.get_origin(annotation) is typing.Annotated:
        annotation = typing.get_args(annotation)[0]
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return tuple(member for arg in typing.get_args(annotation) for member in _members(arg))
    return (annotation,)


def _validates_itself(member: Any) -> bool:
    """Whether a type checks its own values (a model, a TypedDict), so that the rules stop at it."""
    return isinstance(member, type) and (issubclass(member, BaseModel) or typing.is_typeddict(member))


def _accepts(members: tuple[Any, ...], kind: type) -> bool:
    return Any in members or any(isinstance(member, type) and issubclass(member, kind) for member in members)


def plain_value_problem(value: Any, annotation: Any) -> str | None:
    """Why a raw config value may not be taken for a field of type ``annotation``, else None.

    A true/false value (YAML reads ``yes``, ``no``, ``on``, ``off`` so) is no number, a YAML date
    no text, no text (dict keys included) holds a control character and a path is not empty; lists
    and dicts are checked item by item, a message then starting with the item's dotted key
    (``C1.diff: ...``). Models and TypedDicts check their own values.
    """
    return _located(_plain_problem(value, annotation))


def magnitude_problem(value: Any) -> str | None:
    """Why a validated config value is out of range (a float beyond +-MAX_FLOAT, or not finite; an
    integer beyond +-MAX_INT), looking into lists and dicts but not into models; else None."""
    return _located(_magnitude_problem(value))


def _located(problem: tuple[tuple[str, ...], str] | None) -> str | None:
    if problem is None:
        return None
    keys, message = problem
    # a key that the error locator cannot read as one (``1``, ``C 1``) stays out of the message
    return f"{'.'.join(keys)}: {message}" if keys and all(re.fullmatch(r"[A-Za-z_][\w-]*", key) for key in keys) else message


def _in_items(items, check) -> tuple[tuple[str, ...], str] | None:
    """The first problem of ``(key or None, value, *check args)`` items, its key put in front."""
    for key, *args in items:
        problem = check(*args)
        if problem is not None:
            return ((str(key), *problem[0]) if key is not None else problem[0]), problem[1]
    return None


def _plain_problem(value: Any, annotation: Any) -> tuple[tuple[str, ...], str] | None:
    members = _members(annotation)
    if any(_validates_itself(member) for member in members):
        return None
    if isinstance(value, bool) and not _accepts(members, bool):
        if _accepts(members, int) or _accepts(members, float):
            return (), f"expects a number, got {str(value).lower()} (a true/false value)"
        if _accepts(members, str) or _accepts(members, Path):
            return (), f"was read as {str(value).lower()} (YAML reads yes, no, on and off so); quote it to mean the text"
        return None
    if isinstance(value, float) and _accepts(members, int) and not _accepts(members, float):
        if not math.isfinite(value) or abs(value) > MAX_INT:  # pydantic would say "exceeded maximum size"
            return (), f"must be an integer within -{MAX_INT}..{MAX_INT}, got {value!r}"
    if isinstance(value, datetime.date) and not _accepts(members, datetime.date):
        return (), f"was read as a date ({value.isoformat()}); quote it ('{value.isoformat()}') to mean the text"
    if isinstance(value, str | Path):
        char = control_character(str(value))
        if char is not None:
            return (), f"holds a control character ({char!r}), which no name or path may hold"
        if str(value) == "" and _accepts(members, Path):
            return (), "is empty; give a folder or file ('.' is the current folder)"
        return None
    containers = [member for member in members if typing.get_origin(member) in (dict, list, tuple)]
    if isinstance(value, dict) and containers:
        key_type, item_type = (typing.get_args(containers[0]) or (Any, Any))[:2]
        return _in_items([(None, key, key_type) for key in value] + [(key, item, item_type) for key, item in value.items()],
                         _plain_problem)
    if isinstance(value, list | tuple) and containers:
        item_type = (typing.get_args(containers[0]) or (Any,))[0]
        return _in_items([(None, item, item_type) for item in value], _plain_problem)
    return None


def _magnitude_problem(value: Any) -> tuple[tuple[str, ...], str] | None:
    if isinstance(value, bool) or isinstance(value, BaseModel):
        return None
    if isinstance(value, float):
        if not math.isfinite(value) or abs(value) > MAX_FLOAT:
            return (), f"must be a finite number within -{MAX_FLOAT:g}..{MAX_FLOAT:g}, got {value!r}"
        return None
    if isinstance(value, int):
        return ((), f"must be an integer within -{MAX_INT}..{MAX_INT}, got {value}") if abs(value) > MAX_INT else None
    if isinstance(value, dict):
        return _in_items([(key, item) for key, item in value.items()], _magnitude_problem)
    if isinstance(value, list | tuple):
        return _in_items([(None, item) for item in value], _magnitude_problem)
    return None


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping (PyYAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                duplicate = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: PyYAML refuses it itself
                continue
            if duplicate:
                raise yaml.constructor.ConstructorError(None, None, f"the key {key!r} is given twice", key_node.start_mark)
        return super().construct_mapping(node, deep)


def _yaml_problem(error: yaml.YAMLError) -> str:
    """PyYAML's error as one line: ``line 3, column 5: <what is wrong>``."""
    mark = getattr(error, "problem_mark", None)
    problem = getattr(error, "problem", None) or str(error).splitlines()[0]
    return f"line {mark.line + 1}, column {mark.column + 1}: {problem}" if mark is not None else problem


def _yaml_shape(data: Any) -> tuple[int, int]:
    """(values, depth) of loaded YAML, aliases expanded, counted without expanding them (a node
    met again is counted from memory); ValueError for a node that holds itself, or once the
    count passes :data:`MAX_YAML_VALUES` or the depth :data:`MAX_YAML_DEPTH`."""
    known: dict[int, tuple[int, int]] = {}
    open_nodes: set[int] = set()

    def visit(node: Any, level: int) -> tuple[int, int]:
        if not isinstance(node, dict | list):
            return 1, 0
        if id(node) in known:
            return known[id(node)]
        if id(node) in open_nodes:
            raise ValueError("holds itself (a recursive YAML alias)")
        if level > MAX_YAML_DEPTH:
            raise ValueError(f"nests deeper than {MAX_YAML_DEPTH} levels")
        open_nodes.add(id(node))
        values, depth = 1, 0
        for child in [*node.keys(), *node.values()] if isinstance(node, dict) else node:
            child_values, child_depth = visit(child, level + 1)
            values, depth = values + child_values, max(depth, child_depth + 1)
            if values > MAX_YAML_VALUES:
                raise ValueError(f"holds more than {MAX_YAML_VALUES:,} values once its aliases are expanded")
        open_nodes.discard(id(node))
        known[id(node)] = values, depth
        return values, depth

    return visit(data, 0)


def load_yaml_text(text: str, source: str | Path) -> Any:
    """Parse YAML text (a config file's, a ``--set`` value's) with the module's rules; MmocapError
    naming ``source``: invalid YAML, a key given twice, too deep a nesting, an alias bomb."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 - a SafeLoader
    except yaml.YAMLError as error:
        raise MmocapError(f"not valid YAML: {_yaml_problem(error)}", source=source) from None
    except RecursionError:
        raise MmocapError(f"not a usable YAML value: nests deeper than {MAX_YAML_DEPTH} levels", source=source) from None
    try:
        _yaml_shape(data)
    except ValueError as error:
        raise MmocapError(f"not a usable YAML value: {error}", source=source) from None
    except RecursionError:
        raise MmocapError(f"not a usable YAML value: nests deeper than {MAX_YAML_DEPTH} levels", source=source) from None
    return data


def _utf8_text(data: bytes, path: Path) -> str:
    """The text of a file that must be UTF-8 (a UTF-8 byte-order mark is skipped)."""
    for bom, encoding in ((codecs.BOM_UTF32_LE, "UTF-32"), (codecs.BOM_UTF32_BE, "UTF-32"),
                          (codecs.BOM_UTF16_LE, "UTF-16"), (codecs.BOM_UTF16_BE, "UTF-16")):
        if data.startswith(bom):
            raise MmocapError(f"is {encoding} text; save it as UTF-8", source=path)
    if b"\0" in data:  # UTF-16 or -32 without a byte-order mark: ASCII with NUL bytes between
        raise MmocapError("is UTF-16 or UTF-32 text (it holds NUL bytes); save it as UTF-8", source=path)
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise MmocapError(f"is not UTF-8 text (byte 0x{data[error.start]:02x} at offset {error.start}); save it as UTF-8",
                          source=path) from None


def read_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping (UTF-8, by :func:`load_yaml_text`'s rules), with MmocapError naming the
    file if it is missing, unreadable, malformed, empty (only blanks or comments) or no mapping."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise MmocapError("no such file", source=path) from None
    except IsADirectoryError:
        raise MmocapError("is a folder, not a YAML file", source=path) from None
    except OSError as error:
        raise MmocapError(f"cannot read: {error.strerror or error}", source=path) from None
    loaded = load_yaml_text(_utf8_text(data, path), path)
    if loaded is None:
        raise MmocapError("holds no settings (it is empty or only comments); give the sections to change, "
                          "as configs/default.yaml spells them out", source=path)
    if not isinstance(loaded, dict):
        raise MmocapError("must be a mapping of config sections", source=path)
    return loaded
