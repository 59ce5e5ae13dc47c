"""Compiling the kernels side by side on a fresh install (wscli.compiled): the listed argument
types are the ones the sweeps pass, so that after compile_cold on an empty cache a sweep
compiles nothing more, and the forked processes' kernels reach this one through the cache."""

import json
import os
import subprocess
import sys

import pytest
from helpers import CONFIGS, ROOT, SWEEP_VOXEL

from wscli import compiled

# Runs in a fresh interpreter on an empty numba cache: paper-built (the constraints kernel)
# and decoupled (raised inner base: the carry and the general root search) call every kernel
# listed between them.
_SCRIPT = """
import gc, json, sys
from numba.core.registry import CPUDispatcher
from wscli import compiled, pipeline
from wscli.config import load_design
from wscli.geometry import Machine

designs = [load_design(p) for p in sys.argv[2:]]
first = [compiled.compile_cold(Machine.from_design(d), d) for d in designs]
for d in designs:
    pipeline.sweep(d, voxel=float(sys.argv[1]), skip=frozenset({"pictures"}))
again = [compiled.compile_cold(Machine.from_design(d), d) for d in designs]
kernels = {}
for o in gc.get_objects():
    if isinstance(o, CPUDispatcher) and o.py_func.__module__.startswith("wscli"):
        kernels[o.py_func.__module__ + "." + o.py_func.__name__] = {
            "misses": sum(o._cache_misses.values()), "hits": sum(o._cache_hits.values())}
print(json.dumps({"first": first, "again": again, "kernels": kernels}))
"""


@pytest.mark.slow
def test_after_compile_cold_a_sweep_compiles_nothing(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "MPLBACKEND": "Agg"}
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(SWEEP_VOXEL), str(CONFIGS / "paper-built.yaml"),
         str(CONFIGS / "decoupled.yaml")], env=env, cwd=ROOT, capture_output=True, text=True,
        check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    listed = {f"{k.module}.{k.name}" for k in compiled.KERNELS}
    # The empty cache held none: every listed kernel compiled once, in the forked workers.
    first = [f"{k.module}.{k.name}" for k in compiled.KERNELS
             if k.name in {n for names in r["first"] for n in names}]
    assert sorted(first) == sorted(listed)
    assert sum(len(names) for names in r["first"]) == len(listed)
    assert r["again"] == [[], []]
    # This process compiled nothing: every kernel the sweeps called came from the cache
    # (a listed type that differs from the one passed would compile here and count a miss).
    assert {name: v for name, v in r["kernels"].items() if v["misses"]} == {}
    # And every listed kernel was called: the list holds no kernel the sweeps do not use.
    assert {name for name, v in r["kernels"].items() if v["hits"]} == listed


def test_the_cold_kernels_go_out_one_per_call_the_longest_first(monkeypatch):
    """A worker of the pool takes the next call as it finishes one: one kernel per call, the
    longest first, keeps the cores level (longest-processing-time list scheduling)."""
    from wscli import forked
    from wscli.config import load_design
    from wscli.geometry import Machine

    design = load_design(CONFIGS / "paper-built.yaml")
    machine = Machine.from_design(design)
    cold = [k for k in compiled.KERNELS if k.needed(machine, design)]
    monkeypatch.setattr(compiled, "cold", lambda machine, design: list(cold))
    handed = []

    def run(calls, workers):
        handed.extend(args for _, args in calls)
        return [[k.name for k in share] for share, in handed]

    monkeypatch.setattr(forked, "run", run)
    names = compiled.compile_cold(machine, design)
    assert all(len(share) == 1 for share, in handed)
    seconds = [share[0].seconds for share, in handed]
    assert seconds == sorted(seconds, reverse=True)
    assert sorted(names) == sorted(k.name for k in cold)
    assert len(names) == len(cold) > 2


def test_the_kernel_stage_forks_only_when_its_sweep_is_the_only_one(monkeypatch):
    """Another sweep in this process (a Dask worker's threads) may hold a lock that a forked
    child would wait on for ever: then the kernels compile here."""
    from wscli import pipeline
    from wscli.config import load_design

    asked = []
    monkeypatch.setattr(compiled, "compile_cold",
                        lambda machine, design, tell, workers=None: asked.append(workers))
    settings = pipeline.Settings(load_design(CONFIGS / "paper.yaml"))
    kin = pipeline.kinematics(settings, lambda _: None)
    for running, expected in ((1, None), (2, 1)):
        monkeypatch.setattr(pipeline, "_RUNNING", [running])
        pipeline.kernels(settings, lambda _: None, kin)
        assert asked.pop() == expected


def test_the_kernel_stage_runs_alone_right_after_the_kinematics(swept):
    """It forks: nothing may run beside it, and every other stage waits for it (none started
    before it, at the second place of the registration order)."""
    from wscli import pipeline

    names = list(swept["paper"].report["timings_s"])
    assert names[:2] == ["kinematics", "compiling kernels"]
    stage = next(s for s in pipeline.STAGES if s.key == "kernels")
    assert stage.forks and stage.first
