"""SIGINT and SIGTERM as an exception, so that a command stops through its `finally`
clauses (temporary files removed, earlier files kept) and exits with 128 + the signal."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass
from types import FrameType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived (a BaseException: no `except Exception` swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def message(self) -> str:
        return f"wbqp: interrupted ({signal.Signals(self.signum).name}); no partial file left"


def interrupted_in(exc: BaseException) -> Interrupted | None:
    """The Interrupted behind `exc`, if any: raised while a compiled kernel ran, it comes
    out wrapped ("SystemError: ... returned a result with an exception set")."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, Interrupted):
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


_pending: list[int] = []  # signals received, for code that a raise did not reach


def _raise(signum: int, frame: FrameType | None) -> None:
    _pending.append(signum)
    raise Interrupted(signum)


def raise_if_interrupted() -> None:
    """Raise Interrupted for a signal whose raise was swallowed (a library's callback, such
    as numba's compiler's, ignores exceptions): long loops call this once per step."""
    if _pending:
        raise Interrupted(_pending[0])


@dataclass(frozen=True)
class Installed:
    """What `install` replaced, for `restore`."""

    handlers: dict[int, Callable[[int, FrameType | None], Any] | int | None]
    unraisablehook: Callable[[Any], object]


def _unraisable(previous: Callable[[Any], object]) -> Callable[[Any], object]:
    """`sys.unraisablehook` that stays silent on an Interrupted raised where Python can only
    print it (a ctypes callback, a `__del__`): `_pending` holds it for `raise_if_interrupted`.
    Anything else goes to `previous`."""

    def hook(unraisable: Any) -> object:
        if isinstance(unraisable.exc_value, Interrupted):
            return None
        return previous(unraisable)

    return hook


def install() -> Installed:
    """Raise Interrupted on SIGINT and SIGTERM; returns what to `restore`."""
    _pending.clear()
    previous = sys.unraisablehook
    sys.unraisablehook = _unraisable(previous)
    return Installed({sig: signal.signal(sig, _raise) for sig in SIGNALS}, previous)


def restore(installed: Installed) -> None:
    for sig, handler in installed.handlers.items():
        signal.signal(sig, handler)
    sys.unraisablehook = installed.unraisablehook
