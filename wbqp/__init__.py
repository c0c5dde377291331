"""wbqp: whole-body balance control of humanoid robots.

The CoM Jacobian with fully specified embedded motions (FSEM) of "On the balancing control
of humanoid robot", its posture/walking controller, and a strict-priority QP that adds joint
limits to it.
"""

import hashlib
import importlib
import os
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numba

__version__ = "0.1.0"
CACHE_UNUSED_DAYS = 30.0  # [days] another state's kernel cache unused this long is removed
CACHE_KEPT_STATES = 8  # other states' kernel caches kept at most: the most recently used


def _numba_cache_dir() -> str:
    """numba's cache keys a compiled kernel on its own source file only, so a kernel calling
    one of another module keeps the old callee after that module changes. One cache folder
    per state of wbqp's sources (a hash of them) rules that out."""
    digest = hashlib.sha1()
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        digest.update(path.read_bytes())
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "wbqp" / f"numba-{digest.hexdigest()[:16]}")


def _prune_kernel_caches(current: Path, now: float) -> None:
    """Mark `current`, the kernel cache folder of this state of wbqp's sources, used at `now`
    [s since the epoch] (its `used` file's time; numba makes the folder at its first
    compile), and remove its siblings (those of other states, tens of MB each) unused for
    CACHE_UNUSED_DAYS, and all but the CACHE_KEPT_STATES most recently used (a checkout
    edited often makes a state a day: 73 of them held 2.7 GB here). Used: by their own
    `used` file, or their folder's time where they have none. Best effort: a folder that
    cannot be read or removed is left as it is."""
    try:
        if current.is_dir():
            (current / "used").touch()
            os.utime(current / "used", (now, now))
        siblings = [p for p in current.parent.glob("numba-*") if p != current and p.is_dir()]
    except OSError:
        return
    used: list[tuple[float, Path]] = []
    for folder in siblings:
        try:
            marker = folder / "used"
            used.append(((marker if marker.exists() else folder).stat().st_mtime, folder))
        except OSError:
            continue
    for rank, (when, folder) in enumerate(sorted(used, reverse=True)):  # the latest first
        if rank >= CACHE_KEPT_STATES or now - when > CACHE_UNUSED_DAYS * 86400.0:
            shutil.rmtree(folder, ignore_errors=True)


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = _numba_cache_dir()  # type: ignore[attr-defined]
    _prune_kernel_caches(Path(numba.config.CACHE_DIR), time.time())  # type: ignore[attr-defined]

# The public API (docs/api.md), loaded on first use: `import wbqp` stays light (the
# command installs its signal handlers before pinocchio and the kernels load).
_PUBLIC = {
    "ArgumentError": "wbqp.errors",
    "Controller": "wbqp.controller",
    "ScenarioEndedError": "wbqp.errors",
    "Step": "wbqp.controller",
    "InputError": "wbqp.errors",
    "RobotConfigError": "wbqp.errors",
    "TaskFileError": "wbqp.errors",
    "WbqpError": "wbqp.errors",
    "Robot": "wbqp.robot",
    "load_robot": "wbqp.robot",
    "TaskFile": "wbqp.taskfile",
    "load_task": "wbqp.taskfile",
    "BodyOrientationTask": "wbqp.tasks",
    "ComTask": "wbqp.tasks",
    "ContactTask": "wbqp.tasks",
    "FrameTask": "wbqp.tasks",
    "JointHoldTask": "wbqp.tasks",
    "PostureTask": "wbqp.tasks",
    "AccelerationLimit": "wbqp.limits",
    "JerkLimit": "wbqp.limits",
    "PositionLimit": "wbqp.limits",
    "VelocityLimit": "wbqp.limits",
}
__all__ = [  # noqa: RUF022 (the order of _PUBLIC)
    "__version__",
    "ArgumentError",
    "Controller",
    "ScenarioEndedError",
    "Step",
    "InputError",
    "RobotConfigError",
    "TaskFileError",
    "WbqpError",
    "Robot",
    "load_robot",
    "TaskFile",
    "load_task",
    "BodyOrientationTask",
    "ComTask",
    "ContactTask",
    "FrameTask",
    "JointHoldTask",
    "PostureTask",
    "AccelerationLimit",
    "JerkLimit",
    "PositionLimit",
    "VelocityLimit",
]

if TYPE_CHECKING:
    from wbqp.controller import Controller, Step
    from wbqp.errors import (
        ArgumentError,
        InputError,
        RobotConfigError,
        ScenarioEndedError,
        TaskFileError,
        WbqpError,
    )
    from wbqp.limits import AccelerationLimit, JerkLimit, PositionLimit, VelocityLimit
    from wbqp.robot import Robot, load_robot
    from wbqp.taskfile import TaskFile, load_task
    from wbqp.tasks import (
        BodyOrientationTask,
        ComTask,
        ContactTask,
        FrameTask,
        JointHoldTask,
        PostureTask,
    )


def __getattr__(name: str) -> Any:
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'wbqp' has no attribute {name!r}")
