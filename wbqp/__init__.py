"""wbqp: whole-body balance control of humanoid robots.

The CoM Jacobian with fully specified embedded motions (FSEM) of "On the balancing control
of humanoid robot", its posture/walking controller, and a strict-priority QP that adds joint
limits to it.
"""

import hashlib
import os
from pathlib import Path

import numba

__version__ = "0.1.0"


def _numba_cache_dir() -> str:
    """numba's cache keys a compiled kernel on its own source file only, so a kernel calling
    one of another module keeps the old callee after that module changes. One cache folder
    per state of wbqp's sources (a hash of them) rules that out."""
    digest = hashlib.sha1()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "wbqp" / f"numba-{digest.hexdigest()[:16]}")


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = _numba_cache_dir()  # type: ignore[attr-defined]
