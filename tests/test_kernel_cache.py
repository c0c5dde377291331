"""The compiled kernels' cache (wbqp/__init__.py): a folder per state of wbqp's sources under
$XDG_CACHE_HOME/wbqp, marked used at each import once numba has made it; the other states'
folders, tens of MB each, removed once unused for CACHE_UNUSED_DAYS, or beyond the
CACHE_KEPT_STATES most recently used."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from wbqp import CACHE_KEPT_STATES, CACHE_UNUSED_DAYS, _prune_kernel_caches

DAY = 86400.0  # [s]
NOW = 2.0e9  # [s since the epoch]


def aged(path: Path, days: float, now: float = NOW) -> Path:
    """`path`, its time set `days` before `now`."""
    os.utime(path, (now - days * DAY, now - days * DAY))
    return path


def state(root: Path, name: str, used_days: float | None, now: float = NOW) -> Path:
    """The cache folder of another state of the sources, a kernel file in it, last used
    `used_days` before `now` (None: no `used` file; the folder's own time is that old)."""
    folder = root / name
    (folder / "kernels").mkdir(parents=True)
    (folder / "kernels" / "a.nbc").write_bytes(b"\0" * 16)
    if used_days is None:
        aged(folder, CACHE_UNUSED_DAYS + 1, now)
    else:
        (folder / "used").touch()
        aged(folder / "used", used_days, now)
    return folder


def test_other_states_unused_for_the_limit_are_removed_and_the_rest_kept(tmp_path: Path) -> None:
    root = tmp_path / "wbqp"
    current = root / "numba-current"
    current.mkdir(parents=True)
    old = state(root, "numba-old", CACHE_UNUSED_DAYS + 0.5)
    unmarked = state(root, "numba-unmarked", None)
    recent = state(root, "numba-recent", CACHE_UNUSED_DAYS - 0.5)
    other = root / "notes"  # not a kernel cache: never touched
    other.mkdir()
    aged(other, 10 * CACHE_UNUSED_DAYS)
    lone = root / "numba-file"  # a file, not a folder
    lone.touch()
    aged(lone, 10 * CACHE_UNUSED_DAYS)
    _prune_kernel_caches(current, NOW)
    assert (current / "used").stat().st_mtime == NOW
    assert not old.exists() and not unmarked.exists()
    assert recent.exists() and (recent / "kernels" / "a.nbc").exists()
    assert other.exists() and lone.exists()


def test_only_the_most_recently_used_states_are_kept(tmp_path: Path) -> None:
    """Beyond CACHE_KEPT_STATES other states, the least recently used go, however recent."""
    root = tmp_path / "wbqp"
    current = root / "numba-current"
    current.mkdir(parents=True)
    ages = [0.1 * (i + 1) for i in range(CACHE_KEPT_STATES + 3)]  # [days], all under the limit
    folders = [state(root, f"numba-{i:02d}", days) for i, days in enumerate(ages)]
    _prune_kernel_caches(current, NOW)
    assert [f.exists() for f in folders] == [True] * CACHE_KEPT_STATES + [False] * 3
    assert current.exists() and (current / "used").exists()


def test_an_unreadable_cache_place_raises_nothing(tmp_path: Path) -> None:
    """Where the folder's place cannot be read (a file stands in its parent's place),
    nothing is raised and nothing touched: numba's first write there fails, and the
    command names the folder (tests/test_cli_contract.py)."""
    (tmp_path / "wbqp").write_text("not a folder")
    _prune_kernel_caches(tmp_path / "wbqp" / "numba-current", NOW)
    assert (tmp_path / "wbqp").read_text() == "not a folder"


def imported(cache: Path) -> Path:
    """`import wbqp` in a process of its own with XDG_CACHE_HOME = cache and no
    NUMBA_CACHE_DIR: the kernel cache folder it chose."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(cache)
    script = "import numba, wbqp; print(numba.config.CACHE_DIR)"
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, check=True
    )
    return Path(out.stdout.strip())


def test_import_marks_its_own_folder_and_removes_a_stale_one(tmp_path: Path) -> None:
    """An import that compiles nothing makes no folder; once numba has made it, an import
    marks it used, and a stale sibling goes at either."""
    now = time.time()
    stale = state(tmp_path / "wbqp", "numba-0000000000000000", CACHE_UNUSED_DAYS + 1, now)
    own = imported(tmp_path)
    assert own.parent == tmp_path / "wbqp" and own.name.startswith("numba-")
    assert not own.exists() and not stale.exists()
    own.mkdir()
    assert imported(tmp_path) == own
    assert abs((own / "used").stat().st_mtime - now) < 60.0
