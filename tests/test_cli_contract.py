"""The command's contract (docs/run-output.md): exit codes, outputs checked before the run
and written whole or not at all, `--json -`, interrupts, and `replay` on damaged input."""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from wbqp.cli import main
from wbqp.outputs import OutputError, write_atomic

from .conftest import ROOT, write_task

SHORT = """\
robot: talos
dt: 0.005
phases:
  - duration: 0.3
    targets:
      - {limb: left_hand, offset: [0.05, 0, 0]}
"""
# valid but impossible: the CoM 0.3 m up stretches the legs straight, where the support
# foot's leg Jacobian is singular and the contact can no longer be held
STRETCH = """\
robot: talos
dt: 0.005
phases:
  - duration: 1.0
    com: {offset: [0, 0, 0.3]}
"""
LONG = SHORT.replace("duration: 0.3", "duration: 600.0")  # 120 000 ticks: still running at 4 s


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip()


def strict_json(text: str) -> object:
    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


def no_partial_files(folder: Path) -> bool:
    return not [p for p in folder.iterdir() if p.name.endswith(".part")]


def test_an_aborted_run_exits_1_and_keeps_the_good_ticks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    npz, js = tmp_path / "r.npz", tmp_path / "r.json"
    code, _, err = cli(
        capsys, "run", str(write_task(tmp_path, STRETCH)), "--out", str(npz), "--json", str(js)
    )
    assert code == 1 and err.count("\n") == 0
    assert err.startswith("wbqp: the run stopped at tick ") and "singular" in err
    s = strict_json(js.read_text())
    assert isinstance(s, dict) and s["aborted"] and s["abort_reason"] in err
    with np.load(npz, allow_pickle=False) as d:
        assert bool(d["aborted"]) and str(d["abort_reason"]) == s["abort_reason"]
        assert len(d["t"]) == s["ticks"] + 1 < 201 and np.all(np.isfinite(d["q"]))


def test_an_internal_error_is_one_line_and_exit_1(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def broken(*args: object) -> None:
        raise RuntimeError("a bug\nover two lines")

    monkeypatch.setattr("wbqp.run.load_task", broken)
    code, _, err = cli(capsys, "run", str(write_task(tmp_path, SHORT)))
    assert code == 1 and err == (
        "wbqp: internal error: RuntimeError: a bug (WBQP_DEBUG=1 shows the traceback)"
    )


@pytest.mark.parametrize(
    "args, option",
    [
        (["run", "TASK", "--solver", "nope"], "--solver"),
        (["run", "TASK", "--speed", "0"], "--speed"),
        (["run"], "TASK"),
        (["compare", "TASK", "--frobnicate"], "--frobnicate"),
        (["nope"], "nope"),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], option: str
) -> None:
    task = str(write_task(tmp_path, SHORT))
    code, _, err = cli(capsys, *[task if a == "TASK" else a for a in args])
    assert code == 2 and err.startswith("wbqp: ") and "\n" not in err and option in err


def test_compare_rejects_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_task(tmp_path, SHORT.replace("left_hand", "left_hnd"))
    code, _, err = cli(capsys, "compare", str(path))
    assert code == 2 and "phases[0].targets[0].limb" in err and "\n" not in err


@pytest.mark.parametrize(
    "command, options, option",
    [
        ("run", ["--out", "{d}/nodir/x.npz"], "--out"),
        ("run", ["--out", "{d}"], "--out"),
        ("run", ["--json", "{d}"], "--json"),
        ("run", ["--json", "/dev/full"], "--json"),
        ("run", ["--plots", "{d}/task.yaml"], "--plots"),
        ("run", ["--html", "{d}/nodir/x.html"], "--html"),
        ("run", ["--out", "{d}/x.npz", "--json", "{d}/x.npz"], "--json"),
        ("run", ["--viz-url", "notaurl"], "--viz-url"),
        ("compare", ["--json", "{d}/nodir/x.json"], "--json"),
        ("compare", ["--plots", "{d}/task.yaml"], "--plots"),
    ],
)
def test_output_paths_are_checked_before_the_run(
    monkeypatch: pytest.MonkeyPatch,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    command: str,
    options: list[str],
    option: str,
) -> None:
    task = write_task(tmp_path, SHORT)
    started = []
    monkeypatch.setattr("wbqp.run.load_task", lambda *a: started.append(a))  # never reached
    args = [o.format(d=tmp_path) for o in options]
    code, _, err = cli(capsys, command, str(task), *args)
    assert code == 2 and option in err and "\n" not in err, err
    assert not started and sorted(p.name for p in tmp_path.iterdir()) == ["task.yaml"]


def test_gains_checks_its_outputs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["gains", "--kp", "1", "--kc", "6", "--cz", "0.9"]
    code, _, err = cli(capsys, *args, "--json", str(tmp_path / "n" / "x.json"))
    assert code == 2 and "--json" in err and not (tmp_path / "n").exists()


def test_paths_are_written_as_given_and_json_to_stdout_is_alone(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "myrun"  # no suffix added
    code, stdout, _ = cli(
        capsys, "run", str(write_task(tmp_path, SHORT)), "--out", str(out), "--json", "-"
    )
    assert code == 0 and out.is_file() and not (tmp_path / "myrun.npz").exists()
    s = strict_json(stdout)
    assert isinstance(s, dict) and s["ticks"] == 60
    with np.load(out, allow_pickle=False) as d:
        assert d["q"].shape == (61, 39) and not bool(d["aborted"])


def test_json_to_stdout_stays_alone_with_a_recording(tmp_path: Path) -> None:
    """meshcat's server prints its URL; with `--json -` that goes to stderr."""
    html, task = tmp_path / "r.html", str(write_task(tmp_path, SHORT))
    proc = subprocess.run(
        [sys.executable, "-m", "wbqp", "run", task, "--json", "-", "--html", str(html)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert isinstance(strict_json(proc.stdout), dict) and html.stat().st_size > 1_000_000
    assert "recording" in proc.stderr


def test_write_atomic_leaves_the_old_file_on_any_failure(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    path.write_bytes(b"the good run")

    def half_then(exc: BaseException):  # type: ignore[no-untyped-def]
        def write(f):  # type: ignore[no-untyped-def]
            f.write(b"half a ru")
            raise exc

        return write

    for exc in (KeyboardInterrupt(), OSError(28, "No space left on device")):
        with pytest.raises((KeyboardInterrupt, OutputError)):
            write_atomic(path, half_then(exc))
        assert path.read_bytes() == b"the good run" and no_partial_files(tmp_path)


def files_under(limit: int) -> Callable[[], None]:
    """A subprocess's preexec_fn standing in for a full disk: no file of its over `limit`
    bytes (a write past it fails with EFBIG instead of raising SIGXFSZ)."""

    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)

    return preexec


def test_a_full_disk_keeps_the_earlier_file(tmp_path: Path) -> None:
    """A file-size limit stands in for a full disk: the write fails with EFBIG."""
    task, npz = write_task(tmp_path, SHORT), tmp_path / "r.npz"
    assert main(["run", str(task), "--out", str(npz), "--quiet"]) == 0
    good = npz.read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "wbqp", "run", str(task), "--out", str(npz), "--quiet"],
        capture_output=True,
        text=True,
        preexec_fn=files_under(len(good) // 2),
        check=False,
    )
    assert proc.returncode == 1 and proc.stderr.startswith(f"wbqp: could not write {npz}")
    assert len(proc.stderr.strip().splitlines()) == 1
    assert npz.read_bytes() == good and no_partial_files(tmp_path)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_leaves_no_file(tmp_path: Path, signum: int) -> None:
    task, npz = write_task(tmp_path, LONG), tmp_path / "r.npz"
    proc = subprocess.Popen(
        [sys.executable, "-m", "wbqp", "run", str(task), "--out", str(npz), "--quiet"],
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)  # loading and the first ticks
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signum, err
    assert err.strip() == f"wbqp: interrupted ({signal.Signals(signum).name}); no partial file left"
    assert not npz.exists() and no_partial_files(tmp_path)


def test_a_full_disk_under_the_kernel_cache_says_where(tmp_path: Path) -> None:
    """The first run compiles the kernels into numba's cache: a full disk there (a file-size
    limit, as above, on a cache of its own) is one line naming the folder, not an internal
    error; numba writes through a temporary file, so no cache file is left half written."""
    task, npz = write_task(tmp_path, SHORT), tmp_path / "r.npz"
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    proc = subprocess.run(
        [sys.executable, "-m", "wbqp", "run", str(task), "--out", str(npz), "--quiet"],
        capture_output=True,
        text=True,
        env=env,
        preexec_fn=files_under(2000),
        check=False,
    )
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr.startswith(
        f"wbqp: could not write the compiled kernels' cache under {tmp_path / 'cache' / 'wbqp'}"
    )
    assert len(proc.stderr.strip().splitlines()) == 1 and "NUMBA_CACHE_DIR" in proc.stderr
    assert not npz.exists() and no_partial_files(tmp_path)
    cached = [p for p in (tmp_path / "cache").rglob("*") if p.is_file()]
    assert cached and not [p for p in cached if ".tmp." in p.name]


IN_A_CALLBACK = """
import os, signal, sys, time
from wbqp.signals import Interrupted, install, raise_if_interrupted, restore

class RaisesWhereNobodyCatches:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.1)  # the handler runs here, inside __del__: an unraisable exception

before = signal.getsignal(signal.SIGINT), sys.unraisablehook
installed = install()
try:
    RaisesWhereNobodyCatches()
    raise_if_interrupted()
except Interrupted:
    print("raised later")
finally:
    restore(installed)
print("restored" if (signal.getsignal(signal.SIGINT), sys.unraisablehook) == before else "")
"""


def test_a_signal_in_a_callback_is_kept_quiet_and_raised_later() -> None:
    """A signal whose raise Python can only print (as in numba's compiler's ctypes callback,
    met by CI while the kernels compiled): nothing on stderr, and the run's next check raises.
    In a process of its own: pytest replaces `sys.unraisablehook`."""
    proc = subprocess.run(
        [sys.executable, "-c", IN_A_CALLBACK], capture_output=True, text=True, check=False
    )
    assert (proc.returncode, proc.stderr) == (0, "")
    assert proc.stdout.split() == ["raised", "later", "restored"]


@pytest.fixture(scope="module")
def good_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("run")
    npz = folder / "good.npz"
    assert main(["run", str(write_task(folder, SHORT)), "--out", str(npz), "--quiet"]) == 0
    return npz


def _damaged(good: Path, folder: Path, how: str) -> Path:
    path = folder / f"{how}.npz"
    with np.load(good, allow_pickle=False) as d:
        arrays = {k: d[k] for k in d.files}
    if how == "truncated":
        path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
        return path
    if how == "random":
        path.write_bytes(np.random.default_rng(0).bytes(5000))
        return path
    if how == "other robot":
        arrays["robot"], arrays["robot_config"] = np.array("g1"), np.array("")
    elif how == "narrow q":
        arrays["q"] = arrays["q"][:, :30]
    elif how == "pickle":
        arrays["robot"] = np.array([{"evil": 1}], dtype=object)
    elif how == "nan q":
        arrays["q"][3, 9] = np.nan
    elif how == "missing com":
        del arrays["com"]
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    "how", ["truncated", "random", "other robot", "narrow q", "pickle", "nan q", "missing com"]
)
def test_replay_refuses_what_is_not_a_run_of_its_robot(
    good_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], how: str
) -> None:
    path = _damaged(good_run, tmp_path, how)
    code, _, err = cli(capsys, "replay", str(path), "--html", str(tmp_path / "r.html"))
    assert code == 2 and "\n" not in err and "a run written by `wbqp run --out`" in err, err
    assert not (tmp_path / "r.html").exists()


@pytest.mark.parametrize(
    "url, words", [("notaurl", "a zmq URL"), ("tcp://127.0.0.1:1", "no meshcat server answering")]
)
def test_replay_refuses_a_viewer_that_does_not_answer(
    good_run: Path, capsys: pytest.CaptureFixture[str], url: str, words: str
) -> None:
    code, _, err = cli(capsys, "replay", str(good_run), "--viz-url", url)
    assert code == 2 and words in err and "\n" not in err


def test_a_run_of_a_robot_config_given_by_path_replays(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "my_robot.yaml"
    config.write_text(
        (ROOT / "robots" / "talos.yaml").read_text().replace("name: talos", "name: my_talos")
    )
    task = write_task(tmp_path, SHORT.replace("robot: talos", f"robot: {config}"))
    npz, html = tmp_path / "r.npz", tmp_path / "r.html"
    assert main(["run", str(task), "--out", str(npz), "--quiet"]) == 0
    capsys.readouterr()
    os.chdir(tmp_path)  # the config's path is stored absolute
    code, _, err = cli(capsys, "replay", str(npz), "--html", str(html))
    assert code == 0 and html.stat().st_size > 1_000_000, err


def test_a_path_with_markup_is_printed_as_it_is(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "d[").mkdir()
    path = tmp_path / "d[" / "[bold]x.yaml"  # "[/[bold]" and "[bold]": markup to rich
    path.write_text(SHORT)
    code, stdout, err = cli(capsys, "run", str(path))
    assert code == 0 and "[bold]x.yaml" in stdout.replace("\n", ""), err


SPIN = SHORT.replace(
    "    targets:\n      - {limb: left_hand, offset: [0.05, 0, 0]}\n",
    "    body: {rotation: [0, 0, 6.0]}\n",
).replace("duration: 0.3", "duration: 1.0")


@pytest.mark.parametrize("name, text", [("spinning body", SPIN), ("legs stretched", STRETCH)])
def test_reruns_are_identical_bit_for_bit(tmp_path: Path, name: str, text: str) -> None:
    """Two processes (other memory addresses, other timings), one result: these two tasks
    differed between reruns with proxsuite as the cascade's backend."""
    task = write_task(tmp_path, text)
    runs = []
    for i in range(2):
        npz = tmp_path / f"{i}.npz"
        subprocess.run(
            [sys.executable, "-m", "wbqp", "run", str(task), "--out", str(npz), "--quiet"],
            capture_output=True,
            check=False,
        )
        with np.load(npz, allow_pickle=False) as d:
            runs.append((d["q"].copy(), d["zmp"].copy()))
    assert all(np.array_equal(a, b) for a, b in zip(runs[0], runs[1], strict=True))
