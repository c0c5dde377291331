"""Shared pieces of the YAML schemas (task files, robot configs): strict models, YAML loading."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from wbqp.errors import InputError, from_validation

M = TypeVar("M", bound=BaseModel)


class StrictModel(BaseModel):
    """A frozen model that rejects unknown keys, naming the ones it knows."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            allowed = list(cls.model_fields)
            for key in data:
                if key not in allowed:
                    raise PydanticCustomError(
                        "unknown_key",
                        "unknown key {key}",
                        {"key": str(key), "allowed": "one of " + ", ".join(allowed)},
                    )
        return data


def read_yaml(path: Path, error: type[InputError]) -> Any:
    """Parse a YAML file; a missing file or a syntax error becomes `error` (one line)."""
    if not path.is_file():
        raise error(path, "", "no such file", "a readable YAML file")
    try:
        return yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "the file"
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise error(path, "", f"invalid YAML at {where} ({problem})", "a YAML mapping") from None


def validate(
    model: type[M],
    data: Any,
    path: Path,
    error: type[InputError],
    tags: frozenset[str] = frozenset(),
) -> M:
    """Validate parsed YAML against `model`, raising `error` with the first bad field's path."""
    if not isinstance(data, dict):
        raise error(path, "", f"a YAML {type(data).__name__}", "a mapping of keys to values")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise from_validation(error, path, exc, tags) from None
