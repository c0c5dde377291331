"""Shared pieces of the YAML schemas (task files, robot configs): strict models, YAML loading.

`read_yaml` is strict about what it accepts before anything is built from it: UTF-8 text of
at most MAX_FILE_BYTES, nesting at most MAX_DEPTH deep, at most MAX_NODES values once
every alias is expanded (a 700-byte "billion laughs" file expands to 9^9), no duplicate
keys, and numbers as YAML 1.2 reads them (`1e-3` is a float; YAML 1.1 read it as a string).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from wbqp.errors import InputError, from_validation

M = TypeVar("M", bound=BaseModel)

MAX_FILE_BYTES = 1 << 20  # a task file or a robot config is a few kB
MAX_DEPTH = 32  # nesting of lists and mappings
MAX_NODES = 100_000  # values, once every alias is expanded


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
                        {"key": str(key)[:40], "allowed": "one of " + ", ".join(allowed)},
                    )
        return data


# The YAML 1.2 core schema's scalars (yaml.org/spec/1.2.2, 10.3): `yes`, `on`, `010` and
# `1:20` read as what they say, not as YAML 1.1's booleans, octal or base-60 numbers.
CORE_SCALARS = {
    "null": (r"~|null|Null|NULL|", ["~", "n", "N", ""]),
    "bool": (r"true|True|TRUE|false|False|FALSE", list("tTfF")),
    "int": (r"[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+", list("-+0123456789")),
    "float": (
        r"[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
        r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN)",
        list("-+0123456789."),
    ),
}


class StrictLoader(yaml.SafeLoader):
    """SafeLoader with the YAML 1.2 core schema's scalars, refusing duplicate keys."""

    yaml_implicit_resolvers: dict[Any, list[tuple[str, re.Pattern[str]]]] = {}  # noqa: RUF012

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.tag.endswith(":merge"):
                continue
            key = self.construct_object(key_node)
            if isinstance(key, list | dict):
                raise yaml.constructor.ConstructorError(
                    None, None, "a list or mapping as a key", key_node.start_mark
                )
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {str(key)[:40]!r}", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep)

    def construct_core_int(self, node: yaml.ScalarNode) -> int:
        text = str(self.construct_scalar(node))
        base = {"0o": 8, "0x": 16}.get(text[:2], 10)
        return int(text[2:] if base != 10 else text, base)


# the merge key `<<` stays; the rest of SafeLoader's implicit scalars give way to the core's
for _first, _resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items():
    StrictLoader.yaml_implicit_resolvers[_first] = [
        (tag, regexp) for tag, regexp in _resolvers if tag.endswith(":merge")
    ]
for _name, (_pattern, _first) in CORE_SCALARS.items():
    StrictLoader.add_implicit_resolver(
        f"tag:yaml.org,2002:{_name}", re.compile(f"^(?:{_pattern})$"), _first
    )
StrictLoader.add_constructor("tag:yaml.org,2002:int", StrictLoader.construct_core_int)


def _check_size(text: str) -> None:
    """Depth and expanded size from the event stream, before any node is built (building
    recurses once per level and expands every alias)."""
    sizes: list[int] = [0]  # values in each open collection, the document's at the bottom
    anchors: dict[str, int] = {}
    opened: list[str | None] = []
    for event in yaml.parse(text, Loader=StrictLoader):
        if isinstance(event, yaml.CollectionStartEvent):
            if len(opened) >= MAX_DEPTH:
                raise _SizeError(f"nesting deeper than {MAX_DEPTH} levels", event.start_mark)
            opened.append(event.anchor)
            sizes.append(1)
            continue
        if isinstance(event, yaml.CollectionEndEvent):
            n = sizes.pop()
            anchor = opened.pop()
        elif isinstance(event, yaml.AliasEvent):
            n, anchor = anchors.get(event.anchor or "", 1), None
        elif isinstance(event, yaml.ScalarEvent):
            n, anchor = 1, event.anchor
        else:
            continue
        if anchor is not None:
            anchors[anchor] = n
        sizes[-1] += n
        if sizes[-1] > MAX_NODES:
            raise _SizeError(
                f"more than {MAX_NODES} values once its aliases are expanded", event.start_mark
            )


class _SizeError(yaml.YAMLError):
    def __init__(self, problem: str, mark: Any) -> None:
        super().__init__(problem)
        self.problem, self.problem_mark = problem, mark


def read_yaml(path: Path, error: type[InputError]) -> Any:
    """Parse a YAML file strictly (module docstring); anything else becomes `error`."""
    if not path.is_file():
        raise error(path, "", "no such file", "a readable YAML file")
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise error(path, "", f"a file of {size} bytes", f"at most {MAX_FILE_BYTES} bytes")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(
            path, "", f"bytes that are not UTF-8 (at byte {exc.start})", "UTF-8 text"
        ) from None
    except OSError as exc:
        raise error(
            path, "", f"an unreadable file ({exc.strerror})", "a readable YAML file"
        ) from None
    try:
        _check_size(text)
        return yaml.load(text, Loader=StrictLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "the file"
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise error(
            path, "", f"invalid YAML at {where} ({problem})", "a valid YAML mapping"
        ) from None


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
