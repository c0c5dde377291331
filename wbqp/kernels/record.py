"""The base of the numba records the compiled tick reads (wbqp.tick, wbqp.scenario)."""

from __future__ import annotations

from typing import Any

from numba.core import types


class Record(types.StructRef):
    """A numba structref type whose fields take their values' types (not literal ones): the
    base of the records the compiled tick reads (wbqp.tick, wbqp.scenario)."""

    def preprocess_fields(self, fields: Any) -> Any:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)  # type: ignore[no-untyped-call]
