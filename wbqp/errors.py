"""Typed errors. Each message is one line a user can act on; the CLI prints it and exits 2."""

from __future__ import annotations

import reprlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pydantic import ValidationError
from pydantic_core import PydanticCustomError


class WbqpError(Exception):
    """Base class of every error wbqp raises on purpose."""


class InputError(WbqpError):
    """Bad user input (task file, robot config, command-line value): exit code 2."""

    def __init__(self, file: str | Path | None, path: str, found: str, expected: str) -> None:
        where = f"{file}: " if file is not None else ""
        field = f"{path}: " if path else ""
        super().__init__(f"{where}{field}found {found}; expected {expected}")
        self.file = file
        self.path = path
        self.found = found
        self.expected = expected


class ArgumentError(InputError):
    """A bad argument to the Python API (a configuration, a ZMP, a task, a solver name)."""

    def __init__(self, name: str, found: str, expected: str) -> None:
        super().__init__(None, name, found, expected)


class ScenarioEndedError(WbqpError):
    """`Controller.step` after the task's last tick: `reset()` starts again."""


class TaskFileError(InputError):
    """A task file that does not follow the contract (docs/task-files.md)."""


class RobotConfigError(InputError):
    """A robot config in robots/ that does not match its URDF."""


def field_error(where: str, found: str, expected: str) -> PydanticCustomError:
    """A validator's error about the field at `where` (a path such as `phases[0].walk`), not
    the model it runs on: `from_validation` reports it there."""
    return PydanticCustomError(
        "field", "{expected}", {"where": where, "found": found, "expected": expected}
    )


def field_path(loc: Sequence[int | str]) -> str:
    """`('phases', 1, 'targets', 0, 'limb')` -> `phases[1].targets[0].limb`."""
    out = ""
    for item in loc:
        if isinstance(item, int):
            out += f"[{item}]"
        else:
            out += f".{item}" if out else str(item)
    return out


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring = 2, 4, 4, 40


def _short(value: Any) -> str:
    """A bounded repr: never renders more than a few items of a (possibly huge) input."""
    text = _REPR.repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def from_validation(
    cls: type[InputError],
    file: str | Path,
    exc: ValidationError,
    tags: frozenset[str] = frozenset(),
) -> InputError:
    """Turn the first error of a pydantic ValidationError into a one-line InputError.

    `tags` are union tags pydantic puts in the location, after a list index; they are not
    field names (a walk phase's location is `phases, 0, walk, walk, ...`: tag, then field).
    """
    errors = exc.errors(include_url=False)
    err = errors[0]
    raw = err["loc"]
    loc = [
        p for i, p in enumerate(raw) if not (p in tags and i > 0 and isinstance(raw[i - 1], int))
    ]
    extra = len(errors) - 1
    more = f" (and {extra} more error{'s' if extra > 1 else ''})" if extra else ""
    ctx = err.get("ctx") or {}
    if err["type"] == "field":
        return cls(file, ctx["where"], ctx["found"], ctx["expected"] + more)
    if err["type"] == "unknown_key":
        return cls(file, field_path(loc), f"unknown key {ctx['key']!r}", ctx["allowed"] + more)
    if err["type"] == "missing":
        return cls(file, field_path(loc), "nothing", "this required field" + more)
    if err["type"] in ("too_short", "too_long"):
        n = ctx.get("min_length" if err["type"] == "too_short" else "max_length")
        msg = f"{'at least' if err['type'] == 'too_short' else 'at most'} {n} items"
    else:
        msg = err["msg"]
        for prefix in ("Input should be ", "Value error, ", "Assertion failed, "):
            msg = msg.removeprefix(prefix)
    return cls(file, field_path(loc), _short(err.get("input")), msg + more)
