"""Scenario problems and how pydantic's validation errors become them.

A :class:`Problem` names the key path (``vehicles[0].mission.radius``), the value received and
what was expected; :class:`ScenarioValidationError` carries every problem of one file.
:func:`problems_from_pydantic` translates pydantic's errors: the key path is followed through
the file's data (dropping discriminated-union tags), unknown keys get a "did you mean" (a close
key of the same table, or a key of that name elsewhere in the tree).
"""

from __future__ import annotations

import functools
import json
import math
import re
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, Any, Union, get_args, get_origin

from pydantic import BaseModel, ValidationError

from sim.errors import ScenarioError
from sim.scenario.base import MISSING, suggest

_MISSING = MISSING


@dataclass(frozen=True)
class Problem:
    """One problem in a scenario file.

    Parameters
    ----------
    path : str
        Key path, e.g. ``vehicles[0].mission.radius``; empty for the whole file.
    value : Any
        The value received (``Problem.MISSING`` when the key is absent).
    expected : str
        What was expected (or what is wrong).
    """

    path: str
    value: Any
    expected: str

    MISSING = _MISSING

    def __str__(self) -> str:
        where = self.path or "(top level)"
        if self.value is _MISSING:
            return f"{where}: {self.expected}" if self.path else self.expected
        return f"{where} = {_show(self.value)}: {self.expected}"


class ScenarioValidationError(ScenarioError):
    """A scenario is invalid: ``source`` names the file, ``problems`` lists every problem."""

    def __init__(self, source: str, problems: Sequence[Problem]) -> None:
        self.source = source
        self.problems = tuple(problems)
        if len(self.problems) == 1:
            text = f"{source}: {self.problems[0]}"
        else:
            lines = "\n".join(f"  - {p}" for p in self.problems)
            text = f"{source}: {len(self.problems)} problems:\n{lines}"
        super().__init__(text)

    def __reduce__(self) -> tuple:
        return (type(self), (self.source, self.problems))


def _show(value: Any) -> str:
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, datetime):
        text = value.isoformat()
    elif isinstance(value, float) and not math.isfinite(value):
        text = "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    elif isinstance(value, list | tuple):
        text = "[" + ", ".join(_show(v) for v in value) + "]"
    elif isinstance(value, Mapping):
        text = "{" + ", ".join(f"{k} = {_show(v)}" for k, v in value.items()) + "}"
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def format_path(parts: Sequence[str | int]) -> str:
    """A key path as the README writes it: ``vehicles[0].mission.radius``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            key = part if re.fullmatch(r"[A-Za-z0-9_\-]+", part) else json.dumps(part)
            out += f".{key}" if out else key
    return out


def _walk(loc: Sequence[str | int], data: Any, keep_last: bool) -> tuple[list[str | int], Any]:
    """Follow a pydantic ``loc`` through the input, dropping union tags that are not keys."""
    parts: list[str | int] = []
    cur = data
    for n, el in enumerate(loc):
        if isinstance(el, int) and isinstance(cur, list | tuple) and 0 <= el < len(cur):
            parts.append(el)
            cur = cur[el]
        elif isinstance(el, str) and isinstance(cur, Mapping) and el in cur:
            parts.append(el)
            cur = cur[el]
        elif keep_last and n == len(loc) - 1:
            parts.append(el)
            cur = _MISSING
        # else: a discriminated-union tag (e.g. 'uav', 'orbit'): not part of the file's path
    return parts, cur


_TYPE_WORDS = {
    "float_type": "a number",
    "float_parsing": "a number",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "bool_type": "true or false",
    "bool_parsing": "true or false",
    "string_type": "a string",
    "tuple_type": "an array",
    "list_type": "an array",
    "model_type": "a table",
    "model_attributes_type": "a table",
    "dict_type": "a table",
    "finite_number": "a finite number (nan and inf are refused)",
    "string_too_short": "a non-empty string",
    "datetime_type": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
    "datetime_parsing": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
    "datetime_from_date_parsing": "an ISO 8601 UTC date-time such as 2006-03-15T01:00:00Z",
}
_BOUNDS = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
           "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}  # fmt: skip


def problems_from_pydantic(exc: ValidationError, data: Any) -> list[Problem]:
    """Every problem of a pydantic ``ValidationError`` of the scenario ``data``."""
    out: list[Problem] = []
    short: dict[str, int] = {}  # arrays missing items: path -> items needed
    arrays: dict[str, Any] = {}
    errors = exc.errors(include_url=False)
    for err in errors:
        kind, loc, ctx = err["type"], err["loc"], err.get("ctx") or {}
        if kind == "too_short" and any(
            len(e["loc"]) > len(loc) and e["loc"][: len(loc)] == loc for e in errors
        ):
            continue  # pydantic counts only the valid items: the item errors say it all
        if kind == "extra_forbidden":
            parts, value = _walk(loc, data, keep_last=True)
            key = str(loc[-1])
            allowed = _allowed_keys(loc[:-1])
            hint = suggest(key, allowed)
            elsewhere = _key_elsewhere(key) if not hint else None
            if hint:
                text = f"unknown key; did you mean '{hint}'?"
            elif elsewhere:
                text = f"unknown key here; did you mean '{elsewhere}'?"
            else:
                text = f"unknown key; expected one of {allowed}"
            out.append(Problem(format_path(parts), err.get("input", value), text))
            continue
        if kind in ("union_tag_invalid", "union_tag_not_found"):
            parts, _ = _walk(loc, data, keep_last=False)
            key = str(ctx.get("discriminator", "'kind'")).strip("'")
            if kind == "union_tag_invalid":
                tags = re.findall(r"'([^']*)'", str(ctx.get("expected_tags", "")))
                hint = suggest(str(ctx.get("tag")), tags)
                text = f"expected one of {tags}" + (f" (did you mean '{hint}'?)" if hint else "")
                out.append(Problem(format_path([*parts, key]), ctx.get("tag"), text))
            else:
                out.append(
                    Problem(
                        format_path([*parts, key]),
                        _MISSING,
                        f"missing required key '{key}' (the table's kind)",
                    )
                )
            continue
        parts, value = _walk(loc, data, keep_last=True)
        if kind == "missing":
            if parts and isinstance(parts[-1], int):
                short[format_path(parts[:-1])] = max(
                    short.get(format_path(parts[:-1]), 0), parts[-1] + 1
                )
                arrays[format_path(parts[:-1])] = _walk(loc[:-1], data, keep_last=False)[1]
            else:
                out.append(Problem(format_path(parts), _MISSING, "missing required key"))
            continue
        out.append(Problem(format_path(parts), err.get("input", value), _expected(kind, ctx, err)))
    for path, need in short.items():
        got = arrays[path]
        out.append(Problem(path, got, f"expected {need} items, got {len(got)}"))
    return out


def _members(annotation: Any) -> list[Any]:
    """The alternatives of an annotation: ``Annotated`` and unions unwrapped, None dropped."""
    origin = get_origin(annotation)
    if origin is Annotated:
        return _members(get_args(annotation)[0])
    if origin in (Union, types.UnionType):
        return [m for a in get_args(annotation) for m in _members(a)]
    return [] if annotation is type(None) else [annotation]


def _is_model(t: Any) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)


def _allowed_keys(loc: Sequence[str | int]) -> list[str]:
    """The keys of the table at pydantic location ``loc`` (union tags such as ``'uav'`` in
    ``loc`` pick the member model)."""
    from sim.scenario.model import Scenario

    cands: list[Any] = [Scenario]
    for el in loc:
        nxt: list[Any] = []
        for c in cands:
            if isinstance(el, int):
                if get_origin(c) in (tuple, list):
                    nxt += _members(get_args(c)[0])
            elif _is_model(c) and el in c.model_fields:
                nxt += _members(c.model_fields[el].annotation)
            elif _is_model(c) and any(
                el in get_args(c.model_fields[tag].annotation)
                for tag in ("type", "kind") if tag in c.model_fields
            ):
                nxt.append(c)  # a discriminated union's member, named by its tag
        cands = nxt
    models = [c for c in cands if _is_model(c)]
    return list(models[0].model_fields) if len(models) == 1 else []


def _key_paths(model: type[BaseModel], prefix: str, out: dict[str, str], depth: int = 0) -> None:
    """Every key of the scenario tree under ``model``: key name -> first path using it."""
    for name, info in model.model_fields.items():
        path = f"{prefix}.{name}" if prefix else name
        out.setdefault(name, path)
        if depth < 6:
            for sub in _models_in(info.annotation):
                _key_paths(sub, path + ("[]" if _is_array(info.annotation) else ""), out, depth + 1)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in get_args(annotation) for m in _models_in(arg)]


def _is_array(annotation: Any) -> bool:
    return get_origin(annotation) is tuple or any(
        _is_array(a) for a in get_args(annotation) if get_origin(a) is not None
    )


@functools.cache
def _all_keys() -> dict[str, str]:
    from sim.scenario.model import Scenario

    out: dict[str, str] = {}
    _key_paths(Scenario, "", out)
    return out


def _key_elsewhere(key: str) -> str | None:
    """Where a key that is unknown at its level exists in the scenario tree (close spelling)."""
    keys = _all_keys()
    hint = suggest(key, list(keys))
    return keys[hint] if hint else None


def _expected(kind: str, ctx: Mapping[str, Any], err: Mapping[str, Any]) -> str:
    if kind in _TYPE_WORDS:
        return f"expected {_TYPE_WORDS[kind]}"
    if kind in _BOUNDS:
        key, sym = _BOUNDS[kind]
        return f"expected a number {sym} {ctx[key]}"
    if kind == "literal_error":
        options = re.findall(r"'([^']*)'", str(ctx.get("expected", "")))
        text = f"expected {ctx.get('expected')}"
        value = err.get("input")
        hint = suggest(value, options) if isinstance(value, str) and options else None
        return text + (f" (did you mean '{hint}'?)" if hint else "")
    if kind == "too_short":
        return f"expected at least {ctx.get('min_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "too_long":
        return f"expected at most {ctx.get('max_length')} item(s), got {ctx.get('actual_length')}"
    if kind == "string_pattern_mismatch":
        if str(ctx.get("pattern", "")).startswith("^[A-Za-z0-9]"):
            return ("expected a name that can name a folder: a letter or digit, then letters, "
                    "digits, '_', '.' or '-'")
        return "expected an id: a letter, then letters, digits, '_', '.' or '-'"
    if kind == "string_too_long":
        return f"expected at most {ctx.get('max_length')} characters"
    msg = str(err.get("msg", kind))
    msg = msg.removeprefix("Value error, ")
    if msg.startswith("Input should be "):
        return "expected " + msg.removeprefix("Input should be ")
    return msg


