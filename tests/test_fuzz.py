"""Hostile task files, drawn by hypothesis from the schema: `wbqp run` exits 0, 1 or 2, never
with a traceback, within bounded time and memory, and every file it leaves is whole."""

from __future__ import annotations

import json
import math
import os
import resource
import time
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wbqp.cli import main

HOSTILE_NUMBERS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 1e-300, -1.0, 0.0, 2**70]
HOSTILE = st.one_of(
    st.sampled_from(HOSTILE_NUMBERS),
    st.sampled_from(["", "1.0", "left_hnd", "x" * 300, None, True, [], {}, [[[]]], {"a": 1}]),
    st.integers(-(2**80), 2**80),
)


def sometimes(good: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    """Mostly `good` (so that a run gets past this field), one time in eight hostile."""
    return st.integers(0, 7).flatmap(lambda i: HOSTILE if i == 0 else good)


def number(good: list[float]) -> st.SearchStrategy[Any]:
    return sometimes(st.sampled_from(good))


vec3 = sometimes(
    st.one_of(
        st.lists(number([0.0, 0.05, -0.1, 0.2, 0.6]), min_size=3, max_size=3),
        st.lists(number([0.0]), max_size=5),
    )
)
limb = sometimes(st.sampled_from(["left_hand", "right_hand", "left_foot", "right_foot"]))
target = st.fixed_dictionaries(
    {"limb": limb, "offset": vec3},
    optional={"rotation": vec3, "extra": st.integers(0, 7).flatmap(lambda i: HOSTILE)},
)
motion = st.fixed_dictionaries(
    {"duration": number([0.05, 0.3, 0.8])},
    optional={
        "support": sometimes(st.sampled_from(["double", "left", "right"])),
        "com": sometimes(
            st.one_of(
                st.fixed_dictionaries({"offset": vec3}), st.fixed_dictionaries({"over": limb})
            )
        ),
        "body": sometimes(st.fixed_dictionaries({"rotation": vec3})),
        "targets": sometimes(st.lists(target, max_size=3)),
    },
)
walk = st.fixed_dictionaries(
    {
        "walk": st.fixed_dictionaries(
            {"distance": number([0.0, 0.15, -0.2]), "step_length": number([0.1, 0.15])},
            optional={
                "step_height": number([0.02, 0.04]),
                "single_support_time": number([0.5, 0.7]),
                "double_support_time": number([0.1, 0.05]),
            },
        )
    }
)
task = st.fixed_dictionaries(
    {
        "robot": sometimes(st.sampled_from(["talos", "g1"])),
        "dt": number([0.005, 0.01, 0.004]),
        "phases": sometimes(st.lists(st.one_of(motion, walk), min_size=1, max_size=3)),
    },
    optional={
        "controller": st.fixed_dictionaries(
            {}, optional={"kp": number([0.0, 1.0, 2.0]), "kc": number([3.0, 6.0])}
        ),
        "limits": st.fixed_dictionaries({}, optional={"position": sometimes(st.booleans())}),
        "disturbance": st.fixed_dictionaries(
            {},
            optional={
                "amplitude": number([0.0, 0.01]),
                "rate": number([0.0, 0.1]),
                "seed": sometimes(st.integers(0, 10)),
            },
        ),
        "lock_joints": sometimes(
            st.lists(st.sampled_from(["arm_left_7_joint", "leg_left_4_joint", "nope"]), max_size=2)
        ),
        "base_limb": limb,
        "name": sometimes(st.text(max_size=20)),
    },
)
contents = st.one_of(
    task.map(lambda t: yaml.safe_dump(t).encode()),
    task.map(lambda t: yaml.safe_dump(t).encode()),
    task.map(lambda t: yaml.safe_dump(t).encode()),
    st.binary(max_size=400),
    st.text(max_size=300).map(str.encode),
    st.sampled_from(
        [
            "name: " + "[" * 5000 + "]" * 5000 + "\n",
            "a: &a [1,1,1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a,*a]\n"
            "c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c]\n"
            "e: [*d,*d,*d,*d,*d,*d,*d,*d,*d,*d]\n",
        ]
    ).map(str.encode),
)

WALL_S = 120.0  # a hang, not a slow run: the longest drawn task runs for a few seconds
RSS_KB = 4 << 20  # 4 GiB of peak memory for the whole test process


@settings(
    max_examples=60,
    deadline=None,
    derandomize=bool(os.environ.get("CI")),  # CI: the same 60 files each run; locally, new ones
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=contents)
def test_hostile_task_files(
    data: bytes, tmp_path_factory: pytest.TempPathFactory, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path_factory.mktemp("fuzz")
    path, npz, js = folder / "task.yaml", folder / "run.npz", folder / "run.json"
    path.write_bytes(data)
    start = time.monotonic()
    code = main(["run", str(path), "--solver", "fsem", "--out", str(npz), "--json", str(js)])
    wall = time.monotonic() - start
    err = capsys.readouterr().err
    assert code in (0, 1, 2), err
    assert "Traceback" not in err and "internal error" not in err, err
    if code == 2:
        assert err.count("wbqp: ") == 1 and not npz.exists() and not js.exists(), err
    assert wall < WALL_S and resource.getrusage(resource.RUSAGE_SELF).ru_maxrss < RSS_KB
    if npz.exists():
        with np.load(npz, allow_pickle=False) as d:
            assert np.all(np.isfinite(d["q"]))
    if js.exists():
        json.loads(js.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    assert not [p for p in folder.iterdir() if p.name.endswith(".part")]
