"""SIGINT and SIGTERM as an exception, so that a command stops through its `finally`
clauses (temporary files removed, earlier files kept) and exits with 128 + the signal."""

from __future__ import annotations

import signal
from collections.abc import Callable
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


def _raise(signum: int, frame: FrameType | None) -> None:
    raise Interrupted(signum)


def install() -> dict[int, Callable[[int, FrameType | None], Any] | int | None]:
    """Raise Interrupted on SIGINT and SIGTERM; returns the handlers to `restore`."""
    return {sig: signal.signal(sig, _raise) for sig in SIGNALS}


def restore(handlers: dict[int, Any]) -> None:
    for sig, handler in handlers.items():
        signal.signal(sig, handler)
