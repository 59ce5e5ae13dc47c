"""Design studies on Dask (issue 17): a small study on a LocalCluster, interrupted and
resumed, a worker killed mid-study, its metrics against wscli sweep, and bad study files."""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from helpers import CONFIGS
from typer.testing import CliRunner

from wscli.cli import app

runner = CliRunner()

#: Six variants: two with d2 = 0.4 m, whose legs cannot reach the platform at home.
STUDY = {
    "name": "tiny",
    "base": str(CONFIGS / "paper.yaml"),
    "sampler": "grid",
    "parameters": {"geometry.d1": {"min": 0.55, "max": 0.6, "points": 2},
                   "geometry.d2": {"min": 0.4, "max": 1.1, "points": 3}},
    "fidelity": {"voxel": 0.08},
    "metrics": ["volume", "gci", "assembled_fraction"],
    "pareto": ["volume", "gci"],
}


def _write(tmp_path, study=STUDY, name="study.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(study))
    return path


def _rows(out):
    import pyarrow.parquet as pq

    return pq.read_table(out / "study.parquet").to_pylist()


def _cmd(path, out, *more):
    return [sys.executable, "-m", "wscli", "study", str(path), "--out", str(out), "--quiet",
            "--workers", "2", *more]


def _kill_a_busy_worker(proc, after_s: float = 6.0, within_s: float = 120.0) -> int | None:
    """Kill (SIGKILL) a worker process of the study ``proc`` while it computes."""
    import psutil

    me = psutil.Process(proc.pid)
    start = time.time()
    while time.time() - start < within_s and proc.poll() is None:
        if time.time() - start < after_s:
            time.sleep(0.2)
            continue
        for c in me.children(recursive=True):
            try:
                if c.cpu_percent(interval=0.3) > 20:
                    c.kill()
                    return c.pid
            except psutil.NoSuchProcess:
                continue
    return None


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """The study interrupted by Ctrl-C after its first rows, then resumed to the end with
    one of its two workers killed while it ran a variant."""
    tmp = tmp_path_factory.mktemp("study")
    path, out = _write(tmp), tmp / "out"
    proc = subprocess.Popen(_cmd(path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if (out / "study.parquet").is_file() and len(_rows(out)) >= 2:
            break
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    interrupted = {"code": proc.returncode, "stderr": err, "rows": _rows(out)}
    proc = subprocess.Popen(_cmd(path, out), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    killed = _kill_a_busy_worker(proc)
    stdout, err = proc.communicate(timeout=600)
    resumed = {"code": proc.returncode, "stdout": stdout, "stderr": err, "killed": killed}
    return {"out": out, "interrupted": interrupted, "resumed": resumed}


@pytest.mark.slow
def test_ctrl_c_leaves_a_valid_parquet_and_a_rerun_completes_without_duplicates(finished):
    i = finished["interrupted"]
    assert i["code"] in (130, 0), i["stderr"]
    assert "Traceback" not in i["stderr"]
    assert 2 <= len(i["rows"]) <= 5
    r = finished["resumed"]
    assert r["code"] == 0, r["stderr"]
    rows = _rows(finished["out"])
    assert sorted(x["variant"] for x in rows) == list(range(6))
    assert len({x["hash"] for x in rows}) == 6
    # The rows finished before the interrupt are kept as they were.
    before = {x["hash"]: x for x in i["rows"]}
    for x in rows:
        if x["hash"] in before:
            assert x == before[x["hash"]]
    # A third run has nothing to do.
    again = subprocess.run(_cmd(_write(finished["out"].parent), finished["out"]),
                           capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and len(_rows(finished["out"])) == 6


@pytest.mark.slow
def test_a_variant_that_does_not_assemble_is_recorded_not_fatal(finished):
    rows = _rows(finished["out"])
    bad = [x for x in rows if x["geometry.d2"] == 0.4]
    assert len(bad) == 2
    for x in bad:
        assert x["status"] == "does_not_assemble" and "home" in x["reason"]
        assert x["volume"] is None
    ok = [x for x in rows if x["geometry.d2"] != 0.4]
    assert all(x["status"] == "ok" and x["volume"] > 0 for x in ok)


@pytest.mark.slow
def test_metrics_equal_wscli_sweep_on_two_variants(finished, tmp_path):
    from wscli.study.spec import load_study

    rows = {x["hash"]: x for x in _rows(finished["out"])}
    study = load_study(_write(tmp_path))
    variants = [v for v in study.variants() if rows[v.hash]["status"] == "ok"][:2]
    assert len(variants) == 2
    for v in variants:
        design = tmp_path / f"variant{v.index}.yaml"
        design.write_text(yaml.safe_dump(v.design))
        out = tmp_path / f"sweep{v.index}"
        r = runner.invoke(app, ["sweep", str(design), "--quiet", "--out", str(out)])
        assert r.exit_code == 0, r.output
        rep = json.loads((out / "report.json").read_text())
        row = rows[v.hash]
        assert row["volume"] == rep["volume_m3"]
        assert row["volume_error"] == rep["volume_error_m3"]
        assert row["gci"] == rep["singularity"]["task_space"]["global_conditioning_index"]
        assert row["assembled_fraction"] == rep["assembled_fraction"]["box"]


@pytest.mark.slow
def test_the_report_is_rewritten_from_the_parquet_alone(finished):
    out = finished["out"]
    page = (out / "report.md").read_text()
    assert "Pareto front of volume and gci" in page and "does_not_assemble" in page
    for png in ("pareto.png", "parameters.png"):
        assert (out / png).stat().st_size > 5000
    (out / "report.md").unlink()
    (out / "pareto.png").unlink()
    r = runner.invoke(app, ["study", "--report", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "report.md").read_text() == page
    assert (out / "pareto.png").is_file()
    assert "best volume" in r.output


@pytest.mark.slow
def test_a_worker_killed_mid_study_loses_nothing(finished):
    """One of the two workers was killed (SIGKILL) while it ran a variant of the resumed
    run: Dask gave its task to a worker again, and every variant ended with its row."""
    r = finished["resumed"]
    assert r["killed"] is not None, "no busy worker found to kill"
    assert r["code"] == 0, r["stderr"]
    rows = _rows(finished["out"])
    assert sorted(x["variant"] for x in rows) == list(range(6))
    assert {x["status"] for x in rows} == {"ok", "does_not_assemble"}


def _refused(tmp_path, study) -> str:
    r = runner.invoke(app, ["study", str(_write(tmp_path, study)), "--out",
                            str(tmp_path / "out"), "--quiet"])
    assert r.exit_code == 2, r.output
    assert r.output.count("\n") == 1 and "Traceback" not in r.output, r.output
    return r.output


#: Ctrl-C inside ``distributed.utils.sync`` while its event loop is still busy, so that the
#: coroutine it waits for has not started when its cancel callback runs.
_CTRL_C_IN_SYNC = """
import os, signal, sys, threading, time
from distributed.utils import LoopRunner, sync
from wscli.study.runner import quiet_sync_cancel
if sys.argv[1] == "filtered":
    quiet_sync_cancel()
runner = LoopRunner(asynchronous=False)
runner.start()
async def work():
    return 1
runner.loop.add_callback(time.sleep, 0.6)
threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
try:
    sync(runner.loop, work)
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
time.sleep(0.8)
runner.stop()
"""


def test_ctrl_c_inside_a_dask_call_prints_no_traceback():
    """The study's client drops the one traceback distributed's ``sync`` logs when Ctrl-C
    comes before the coroutine it waits for has started (a CI run of the study's Ctrl-C
    test printed it). Where that distributed still has the defect, the same script without
    the filter shows it: the scenario is real."""
    def run(mode):
        return subprocess.run([sys.executable, "-c", _CTRL_C_IN_SYNC, mode], text=True,
                              capture_output=True, timeout=60).stderr

    err = run("filtered")
    assert "interrupted" in err and "Traceback" not in err, err
    bare = run("bare")
    assert "interrupted" in bare
    if "Traceback" in bare:  # distributed still has the defect: it is exactly that one
        assert "NameError" in bare and "'future'" in bare, bare


#: A worker of the study's local cluster logs what its heartbeat logs when the scheduler has
#: closed the connection (CommClosedError), and the same message for a slow scheduler.
_HEARTBEAT_IN_WORKER = """
from wscli.study import runner

def emit():
    import logging
    from distributed.comm.core import CommClosedError
    log = logging.getLogger("distributed.worker")
    for exc in (CommClosedError("in <TCP (closed)>: Stream is closed"), TimeoutError("slow")):
        try:
            raise exc
        except OSError:
            log.exception("Failed to communicate with scheduler during heartbeat.")
    return True

if __name__ == "__main__":
    client, cluster = runner.start_client(None, 1)
    assert all(client.run(emit).values())
    client.close()
    cluster.close()
"""


def test_a_workers_heartbeat_to_a_closed_scheduler_prints_no_traceback(tmp_path):
    """At the end of a study and after Ctrl-C the local scheduler closes before its workers;
    a worker whose heartbeat falls in between logged a traceback (seen once in CI, after
    Ctrl-C). The workers drop exactly that record: the same message for a scheduler that
    is only slow still shows."""
    script = tmp_path / "heartbeat.py"
    script.write_text(_HEARTBEAT_IN_WORKER)
    err = subprocess.run([sys.executable, str(script)], text=True, capture_output=True,
                         timeout=120, cwd=tmp_path).stderr
    assert "CommClosedError" not in err, err
    assert err.count("Failed to communicate with scheduler") == 1 and "TimeoutError: slow" in err


@pytest.mark.slow
def test_ctrl_c_while_the_workers_start_stops_the_study(tmp_path):
    """Ctrl-C as the local cluster's first process appears (its workers then take a second
    or two to start): the study stops with the interrupt's exit code and no traceback, and
    leaves no worker behind. The workers start with Ctrl-C held, not ignored, in this
    process: ignored, it was lost and the study ran on."""
    import psutil

    proc = subprocess.Popen(_cmd(_write(tmp_path), tmp_path / "out"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    me = psutil.Process(proc.pid)
    deadline = time.time() + 60
    while time.time() < deadline and proc.poll() is None and not me.children():
        time.sleep(0.005)
    workers = me.children(recursive=True)
    assert workers, "the study started no process"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err, err
    _, alive = psutil.wait_procs(workers, timeout=10)
    assert not [p for p in alive if "resource_tracker" not in " ".join(p.cmdline())], alive


@pytest.mark.parametrize("change,field", [
    ({"parameters": {"geometry.nope": {"min": 0.5, "max": 0.8}}}, "parameters.geometry.nope"),
    ({"parameters": {"geometry.d1": {"min": 0.8, "max": 0.5}}}, "parameters.geometry.d1"),
    ({"metrics": ["volume", "beauty"]}, "metrics.1"),
    ({"sampler": "magic"}, "sampler"),
    ({"base": "no-such-design.yaml"}, "base"),
    ({"pareto": ["volume", "heave_range"]}, "pareto.1"),
    ({"fidelity": {"voxels": 0.04}}, "fidelity.voxels"),
    ({"sampler": "sobol"}, "samples"),
])
def test_bad_study_files_exit_2_naming_the_field(tmp_path, change, field):
    assert field in _refused(tmp_path, {**STUDY, **change})


def test_samplers_give_the_asked_count_within_the_ranges(tmp_path):
    from wscli.study.spec import load_study

    for sampler in ("random", "sobol", "lhs"):
        s = load_study(_write(tmp_path, {**STUDY, "sampler": sampler, "samples": 16,
                                         "seed": 3}))
        vs = s.variants()
        assert len(vs) == 16 and len({v.hash for v in vs}) == 16
        d1 = np.array([v.values["geometry.d1"] for v in vs])
        assert d1.min() >= 0.55 and d1.max() <= 0.6
        assert [v.hash for v in vs] == [v.hash for v in s.variants()]  # seeded


def test_per_leg_parameters_address_one_leg(tmp_path):
    from wscli.study.spec import load_study

    s = load_study(_write(tmp_path, {**STUDY, "parameters": {
        "limits.r.1": {"min": 1.4, "max": 1.5, "points": 2},
        "geometry.d1.2": {"min": 0.55, "max": 0.6, "points": 2}}}))
    v = s.variants()[0]
    assert v.design["limits"]["r"] == [1.0, 1.4]
    assert v.design["geometry"]["d1"] == [0.6, 0.6, 0.55]


def test_pareto_front_against_brute_force():
    from wscli.study.summary import pareto_front

    rng = np.random.default_rng(0)
    a, b = rng.normal(size=200), rng.normal(size=200)
    front = set(pareto_front(a, b).tolist())
    for i in range(200):
        dominated = np.any((a >= a[i]) & (b >= b[i]) & ((a > a[i]) | (b > b[i])))
        assert (i in front) == (not dominated)


@pytest.mark.parametrize("names", [["volume"], ["constrained_volume", "gci"],
                                   ["tilt_limited_10deg", "peak_force", "tilt_max"]])
def test_a_study_plans_the_sweep_of_a_constrained_design(names):
    """The stages a study leaves out leave no stage that runs without its inputs, on a design
    with a constraints section (its optional constrained workspace feeds another stage)."""
    from wscli import pipeline
    from wscli.config import load_design
    from wscli.study.metrics import skipped

    design = load_design(CONFIGS / "paper-built.yaml")
    keys = [s.key for s in pipeline.plan(pipeline.Settings(design, "both", None,
                                                           skipped(names)))]
    assert ("constrained" in keys) == ("constrained_volume" in names)
    assert "constrained_missed" not in keys and "pictures" not in keys
