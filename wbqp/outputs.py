"""Output files: checked before a run starts, written whole or not at all.

`check_outputs` is called before any work: every file's folder exists and takes a new
file, no path is a folder or a device, no two outputs name the same file, and a folder for
plots is a folder. `write_atomic` writes into a temporary file in the target's folder,
flushes it to disk and renames it over the target: an interrupted or failed write (Ctrl-C,
SIGTERM, a full disk) leaves the earlier file as it was and no partial one. Paths are
written exactly as given: no suffix is added.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from wbqp.errors import InputError, WbqpError

STDOUT = "-"


class OutputError(WbqpError):
    """An output file that could not be written (exit code 1); nothing partial is left."""


def is_stdout(path: Path | None) -> bool:
    return path is not None and str(path) == STDOUT


def check_outputs(files: Mapping[str, Path | None], folders: Mapping[str, Path | None]) -> None:
    """Refuse, before the run, outputs that could not be written. `files` and `folders` map
    an option name (`--out`) to its path or None; a file may be '-' (standard output)."""
    seen: dict[Path, str] = {}
    for option, path in files.items():
        if path is None or is_stdout(path):
            continue
        if path.is_dir():
            raise InputError(None, option, f"{str(path)!r}, a folder", "a file path")
        if path.exists() and not path.is_file():
            raise InputError(None, option, f"{str(path)!r}, not a regular file", "a file path")
        _check_folder(option, path.parent if str(path.parent) else Path("."))
        key = path.resolve()
        if key in seen:
            raise InputError(
                None, option, f"{str(path)!r}, the same file as {seen[key]}", "distinct outputs"
            )
        seen[key] = option
    for option, folder in folders.items():
        if folder is None:
            continue
        if folder.exists() and not folder.is_dir():
            raise InputError(None, option, f"{str(folder)!r}, an existing file", "a folder")
        _check_folder(option, folder if folder.is_dir() else folder.parent)


def _check_folder(option: str, folder: Path) -> None:
    """The folder exists and a file can be created in it (tried, then removed)."""
    if not folder.is_dir():
        raise InputError(None, option, f"no folder {str(folder)!r}", "an existing folder")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".wbqp-probe-"):
            pass
    except OSError as exc:
        raise InputError(
            None,
            option,
            f"a folder {str(folder)!r} that takes no new file ({exc.strerror})",
            "a writable folder",
        ) from None


def write_atomic(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Call `write` on a temporary file beside `path`, then rename it to `path`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"could not write {path}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_arrays(path: Path, arrays: Mapping[str, np.ndarray]) -> None:
    """Named arrays as an npz at exactly `path`, written whole or not at all."""
    savez: Any = np.savez  # numpy types its keywords as allow_pickle
    write_atomic(path, lambda f: savez(f, **arrays))


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def finite_json(data: Any) -> Any:
    """`data` with every NaN or infinite float as None (JSON has no NaN)."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {key: finite_json(value) for key, value in data.items()}
    if isinstance(data, list | tuple):
        return [finite_json(value) for value in data]
    return data


def write_json(path: Path | None, data: Any) -> None:
    """Write `data` as strict JSON (non-finite floats as null) to `path`, or to standard
    output when `path` is '-'; nothing when it is None."""
    if path is None:
        return
    text = json.dumps(finite_json(data), indent=2, allow_nan=False) + "\n"
    if is_stdout(path):
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        write_atomic(path, lambda f: f.write(text.encode()))


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send what is printed to standard output to standard error (for `--json -`): Python's
    prints and those of child processes started meanwhile (meshcat's server)."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
