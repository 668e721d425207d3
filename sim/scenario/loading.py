"""Reading scenario files: TOML -> validated :class:`~sim.scenario.model.Scenario`."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from fusion.files import read_regular_file
from sim.scenario.base import slugify
from sim.scenario.checks import cross_field_problems
from sim.scenario.model import FORMAT_VERSION, Scenario
from sim.scenario.problems import Problem, ScenarioValidationError, problems_from_pydantic

_MISSING = Problem.MISSING
#: Largest scenario file read (bytes).
MAX_SCENARIO_BYTES = 1 << 20
#: Deepest nesting of tables and arrays in a scenario file (the schema needs 7).
MAX_DEPTH = 16


def validate_scenario(data: Mapping[str, Any], *, source: str = "<scenario>") -> Scenario:
    """Validate already-parsed scenario data (a dict as TOML gives it), then run the
    cross-field checks (:func:`sim.scenario.checks.cross_field_problems`).

    Parameters
    ----------
    data : mapping
        The scenario's tables and keys.
    source : str
        Name used in error messages (the file's path).

    Raises
    ------
    ScenarioValidationError
        Listing every problem found.
    """
    if not isinstance(data, Mapping):
        raise ScenarioValidationError(
            source, [Problem("", data, "expected a table of scenario keys")]
        )
    if _depth(data) > MAX_DEPTH:
        raise ScenarioValidationError(
            source, [Problem("", _MISSING, f"tables or arrays nested deeper than {MAX_DEPTH} "
                             "levels")])
    try:
        scenario = Scenario.model_validate(dict(data))
    except ValidationError as exc:
        raise ScenarioValidationError(source, problems_from_pydantic(exc, data)) from None
    problems = cross_field_problems(scenario)
    if problems:
        raise ScenarioValidationError(source, problems)
    return scenario


def load_scenario(
    path: str | Path,
) -> Scenario:
    """Read, parse and validate a scenario TOML file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    Scenario
        Frozen, validated; ``name`` defaults to the file's stem.

    Raises
    ------
    ScenarioValidationError
        The file is missing, unreadable, not TOML, or invalid (every problem listed).
    """
    path = Path(path)
    source = str(path)

    def refuse(text: str) -> ScenarioValidationError:
        return ScenarioValidationError(source, [Problem("", _MISSING, text)])

    raw = read_regular_file(path, MAX_SCENARIO_BYTES, refuse)
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise refuse(f"not UTF-8 text (byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise refuse(_toml_message(exc)) from None
    except RecursionError:
        raise refuse(f"tables or arrays nested deeper than {MAX_DEPTH} levels") from None
    data.setdefault("name", slugify(path.stem))
    scenario = validate_scenario(data, source=source)
    scenario._source = path
    return scenario


def _depth(data: Any, level: int = 0) -> int:
    """Nesting depth of parsed TOML data (stops counting past MAX_DEPTH)."""
    if level > MAX_DEPTH:
        return level
    if isinstance(data, Mapping):
        return max((_depth(v, level + 1) for v in data.values()), default=level + 1)
    if isinstance(data, list | tuple):
        return max((_depth(v, level + 1) for v in data), default=level + 1)
    return level


def _toml_message(exc: tomllib.TOMLDecodeError) -> str:
    text = str(exc)
    m = re.search(r"\(at line (\d+), column (\d+)\)", text)
    if m:
        what = text[: m.start()].strip()
        return f"invalid TOML at line {m.group(1)}, column {m.group(2)}: {what}"
    m = re.search(r"\(at end of document\)", text)
    if m:
        return f"invalid TOML at the end of the file: {text[: m.start()].strip()}"
    return f"invalid TOML: {text}"


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of scenario files, as a dict."""
    schema = Scenario.model_json_schema(mode="validation")
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "angprof scenario",
        "description": (
            f"angprof scenario file, format version {FORMAT_VERSION} (TOML). Units SI; keys "
            "ending in _deg are degrees. See the README, section 'Scenario files'."
        ),
        **{k: v for k, v in schema.items() if k not in ("title", "description")},
    }

