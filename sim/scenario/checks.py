"""Cross-field checks, run after validation: every table's problems, with full key paths.

Validation (pydantic) checks each value alone: type, bounds, allowed words, unknown keys. What
relates values to each other (unique ids, references that must exist, pins that exclude each
other, a lateral camera on the side of the turn, channel links forming a tree, ...) is checked
afterwards on the validated scenario: each model's ``issues()`` returns its own problems, and
:func:`cross_field_problems` walks the whole tree, children before their parents, returning
every problem at once.
"""

from __future__ import annotations

from typing import Any

from sim.scenario.base import SpecModel
from sim.scenario.problems import Problem, format_path


def cross_field_problems(model: SpecModel) -> list[Problem]:
    """Every cross-field problem of ``model`` and the tables in it (key paths from ``model``).

    Parameters
    ----------
    model : SpecModel
        A validated scenario (or any table of one).

    Returns
    -------
    list of Problem
        Empty when the scenario is consistent.
    """
    out: list[Problem] = []
    _walk(model, (), out)
    return out


def _walk(model: SpecModel, path: tuple[str | int, ...], out: list[Problem]) -> None:
    for name in type(model).model_fields:
        value: Any = getattr(model, name)
        if isinstance(value, SpecModel):
            _walk(value, (*path, name), out)
        elif isinstance(value, tuple):
            for i, item in enumerate(value):
                if isinstance(item, SpecModel):
                    _walk(item, (*path, name, i), out)
    for issue in model.issues():
        out.append(Problem(format_path([*path, *issue.rel]), issue.value,
                           f"expected {issue.expected}"))
