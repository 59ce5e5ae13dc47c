"""``wscli motion`` and ``wscli loads`` from the command line: files, keys, exit codes and the
one-line refusals of bad input."""

import csv
import json

import numpy as np
import pytest
import yaml
from helpers import CONFIGS
from typer.testing import CliRunner

from wscli.cli import app
from wscli.config import load_design
from wscli.dynamics import Bodies
from wscli.geometry import Machine
from wscli.kinematics.simulator import Simulator

runner = CliRunner()
PAPER = CONFIGS / "paper.yaml"
SECTION8 = CONFIGS / "trajectories" / "paper-section8.yaml"


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def _one_line_error(r, code=2):
    assert r.exit_code == code, r.output
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
    assert "Traceback" not in r.output
    return r.stderr


def test_section8_files_and_keys(tmp_path):
    out = tmp_path / "m"
    r = run("motion", PAPER, SECTION8, "--out", out, "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    assert info == json.loads((out / "motion.json").read_text()) | {"out": str(out)}
    assert {"feasible_until_s", "stopped_by", "columns", "limits"} <= set(info)
    assert info["stopped_by"]["what"] == "actuator limit"
    assert info["stopped_by"]["actuator"] == "theta_1"
    for name in ("theta_1_deg", "r_2_m", "torque_3_Nm", "force_1_N", "power_r_2_W",
                 "theta_dot_1_deg_s", "r_ddot_3_m_s2", "inverse_condition"):
        assert {"peak", "rms", "min", "max", "peak_at_s"} <= set(info["columns"][name])
    rows = list(csv.DictReader((out / "motion.csv").open()))
    assert len(rows) == info["steps"] == 401
    feasible = [r["feasible"] == "1" for r in rows]
    assert sum(feasible) == info["feasible_steps"]
    k = info["stopped_by"]["at_step"]
    assert all(feasible[:k]) and not any(feasible[k:])
    assert rows[k]["torque_1_Nm"] == "nan" and rows[k]["x_m"] != "nan"
    # The RMS is of what the CSV holds at the feasible steps.
    torque = np.array([float(r["torque_2_Nm"]) for r in rows[:k]])
    assert info["columns"]["torque_2_Nm"]["rms"] == pytest.approx(np.sqrt(np.mean(torque ** 2)),
                                                                   rel=1e-6)
    for png in ("motion.png", "motion-rates.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_text_summary_says_where_it_stops(tmp_path):
    r = run("motion", PAPER, SECTION8, "--out", tmp_path / "m")
    assert r.exit_code == 0
    assert "NOT feasible after 0.84 s" in r.stdout and "theta_1" in r.stdout


def _traj(tmp_path, text, name="t.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD = ("duration: 1.0\nstep: 0.01\nconstant_acceleration:\n  start: {position: [-0.19, 0.16, "
        "0.45], euler_xyx_deg: [5.8, 10.2, 2.6]}\n")


@pytest.mark.parametrize("text, field", [
    ("duration: 1.0\nstep: 0.01\n", "(top level)"),
    ("duration: 1.0\nstep: 0.01\nspiral: {}\n", "spiral"),
    (GOOD.replace("duration: 1.0", "duration: 0"), "duration"),
    (GOOD.replace("step: 0.01", "step: -0.1"), "step"),
    (GOOD + "sinusoids: {}\n", "(top level)"),
    (GOOD.replace("0.45]", "2.45]"), "constant_acceleration.start"),
])
def test_bad_trajectory_files(tmp_path, text, field):
    err = _one_line_error(run("motion", PAPER, _traj(tmp_path, text), "--out", tmp_path / "o"))
    assert f": {field}: " in err
    assert not (tmp_path / "o").exists()


def test_unreachable_start_says_why(tmp_path):
    err = _one_line_error(run("motion", PAPER, _traj(tmp_path, GOOD.replace("0.45]", "2.45]")),
                              "--out", tmp_path / "o"))
    assert "not reachable" in err and "legs' reach" in err


def _csv(tmp_path, rows, header="t,x,y,z,roll_deg,pitch_deg,yaw_deg"):
    (tmp_path / "p.csv").write_text(header + "\n" + "\n".join(",".join(map(str, r))
                                                              for r in rows) + "\n")
    return _traj(tmp_path, "duration: 0.3\nstep: 0.01\ncsv: {file: p.csv}\n")


def test_csv_form_matches_the_analytic_path(tmp_path):
    """A CSV sampled from the Section 8 path gives (nearly) the same actuators and efforts."""
    t = np.arange(0.0, 0.5001, 0.01)
    a = np.array([-0.015, 0.015, -0.02])
    xyz = np.array([-0.19, 0.16, 0.45]) + 0.5 * a * t[:, None] ** 2
    from wscli.rotations import matrix_from_euler_xyx, rpy_from_matrix
    rpy = np.rad2deg(rpy_from_matrix(matrix_from_euler_xyx(np.deg2rad([5.8, 10.2, 2.6]))))
    rows = [[ti, *p, *rpy] for ti, p in zip(t, xyz, strict=True)]
    path = _csv(tmp_path, rows)
    r = run("motion", PAPER, path, "--out", tmp_path / "c", "--json")
    assert r.exit_code == 0, r.output
    r8 = run("motion", PAPER, _traj(tmp_path, GOOD.replace("duration: 1.0", "duration: 0.3")
                                    + "  acceleration: {linear: [-0.015, 0.015, -0.02]}\n",
                                    "s8.yaml"),
             "--out", tmp_path / "a", "--json")
    got, want = json.loads(r.stdout)["columns"], json.loads(r8.stdout)["columns"]
    for name in ("theta_1_deg", "r_3_m", "torque_2_Nm", "force_3_N", "theta_dot_1_deg_s"):
        assert got[name]["rms"] == pytest.approx(want[name]["rms"], rel=1e-6), name


@pytest.mark.parametrize("rows, header, words", [
    ([[0, 0, 0, 0.4, 0, 0, 0], [0.2, 0, 0, 0.4, 0, 0, 0], [0.1, 0, 0, 0.4, 0, 0, 0],
      [0.4, 0, 0, 0.4, 0, 0, 0]], None, "time must increase"),
    ([[0, 0, 0, 0.4, 0, 0]] * 4, "t,x,y,z,roll,pitch", "columns must be"),
    ([[k * 0.1, 0, 0, 0.4, 0, 0, 0] for k in range(4)], "t,x,y,z,a,b,c", "columns must be"),
])
def test_bad_csv(tmp_path, rows, header, words):
    path = _csv(tmp_path, rows, *(() if header is None else (header,)))
    err = _one_line_error(run("motion", PAPER, path, "--out", tmp_path / "o"))
    assert "csv.file" in err and words in err


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["dynamics"]["chair"].update(mass=-1.0), "dynamics.chair.mass"),
    (lambda d: d["dynamics"]["rrs_upper"].update(inertia=[1.0, 0.0, 1.0]),
     "dynamics.rrs_upper.inertia.1"),
    (lambda d: d["dynamics"]["spr_piston"].update(inertia=[1.0, -2.0, 1.0]),
     "dynamics.spr_piston.inertia.1"),
])
def test_bad_masses(tmp_path, edit, field):
    data = yaml.safe_load(PAPER.read_text())
    edit(data)
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    err = _one_line_error(run("motion", bad, SECTION8, "--out", tmp_path / "o"))
    assert f"{bad}: {field}: " in err


def test_design_without_masses_gives_kinematics_only(tmp_path):
    data = yaml.safe_load(PAPER.read_text())
    del data["dynamics"]
    p = tmp_path / "massless.yaml"
    p.write_text(yaml.safe_dump(data))
    r = run("motion", p, SECTION8, "--out", tmp_path / "o", "--json")
    assert r.exit_code == 0
    info = json.loads(r.stdout)
    assert "torque_1_Nm" not in info["columns"] and "theta_dot_1_deg_s" in info["columns"]
    assert info["efforts"].startswith("not computed")
    _one_line_error(run("loads", p))


def test_loads_json_and_the_worst_case_is_exact():
    r = run("loads", PAPER, "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert set(out["actuators"]) == {"theta_1", "theta_2", "theta_3", "r_1", "r_2", "r_3"}
    # The worst case over directions, by brute force at the pose of theta_3's peak.
    from wscli.dynamics import acceleration_map
    from wscli.kinematics.ik import home_ik
    from wscli.kinematics.rates import Configuration
    from wscli.rotations import matrix_from_euler_xyx

    design = load_design(PAPER)
    sim = Simulator(Machine.from_design(design))
    m = sim.machine
    at = np.array(out["actuators"]["theta_3"]["peak_max_at"])
    q = home_ik(sim, at[None], matrix_from_euler_xyx(np.deg2rad([0.0, 10.0, 0.0]))).q
    c = Configuration.of(m, q, sim.fk(q))
    w = np.array([-20.0, -30.0, -60.0, -30.0, -30.0, 100.0])
    G, M = acceleration_map(m, Bodies.from_section(design.dynamics), c, w)
    rng = np.random.default_rng(0)
    # The linear and angular accelerations are free of each other: sample each sphere.
    a = rng.normal(size=(200_000, 3))
    a *= 4.905 / np.linalg.norm(a, axis=1, keepdims=True)
    e = rng.normal(size=(200_000, 3))
    e *= np.deg2rad(100.0) / np.linalg.norm(e, axis=1, keepdims=True)
    lin, ang = a @ M[0, 2, :3], e @ M[0, 2, 3:]
    brute = max(G[0, 2] + lin.max() + ang.max(), -(G[0, 2] + lin.min() + ang.min()))
    peak = out["actuators"]["theta_3"]["peak_max"]
    assert brute <= peak * (1 + 1e-12) and brute > 0.9999 * peak


def test_sweep_reports_the_sizing(swept):
    from wscli import results

    for name, res in swept.items():
        ld = res.report["loads"]
        arrays = results.decode_npz(res.files[results.MAPS])
        static = arrays["loads_static"]
        reach = arrays["loads_status"] == 3
        for j, act in enumerate(("theta_1", "theta_2", "theta_3", "r_1", "r_2", "r_3")):
            assert ld["actuators"][act]["static_max"] == pytest.approx(
                np.nanmax(np.abs(static[..., j][reach])), rel=1e-12), (name, act)
            assert ld["actuators"][act]["peak_max"] >= ld["actuators"][act]["static_max"]
        assert results.LOADS_MAP in res.files
        assert "## Actuator sizing" in res.files[results.REPORT_MD].decode()


def _wide(tmp_path):
    """The paper design with wide actuator limits: the path meets the machine's own folds and
    singularities before any limit."""
    data = yaml.safe_load(PAPER.read_text())
    data["limits"] = {"theta_deg": [60.0, 170.0], "r": [0.6, 2.0]}
    p = tmp_path / "wide.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


TURN = GOOD.replace("duration: 1.0", "duration: 2.0") + (
    "  acceleration: {euler_xyx_deg: [-5.0, 0.0, 0.0]}\n")


def test_never_continues_past_a_singularity_or_a_lost_branch(tmp_path):
    design, path = _wide(tmp_path), _traj(tmp_path, TURN)
    r = run("motion", design, path, "--out", tmp_path / "a", "--json")
    info = json.loads(r.stdout)
    stop = info["stopped_by"]
    assert r.exit_code == 0 and stop["what"] == "singularity" and stop["kind"] == "coupling"
    k = stop["at_step"]
    rows = list(csv.DictReader((tmp_path / "a" / "motion.csv").open()))
    assert float(rows[k - 1]["inverse_condition"]) >= 1e-3 > stop["inverse_condition"]
    # Without the threshold the same path is stopped a step later, where the solution it
    # follows ends and the nearest one is elsewhere: never a silent jump.
    r = run("motion", design, path, "--out", tmp_path / "b", "--json",
            "--min-inverse-kappa", "0")
    later = json.loads(r.stdout)["stopped_by"]
    assert later["what"] == "home branch lost" and later["at_step"] >= k
    theta = np.array([float(x["theta_1_deg"]) for x in
                      csv.DictReader((tmp_path / "b" / "motion.csv").open())][:later["at_step"]])
    assert np.all(np.abs(np.diff(theta)) < 5.0)  # smooth up to the stop


def test_a_path_that_starts_at_a_singular_pose(tmp_path):
    """About the paper design's level home (a coupling singularity) nothing is computed: the
    answer is that, with exit 0, not a crash or a number."""
    path = _traj(tmp_path, "duration: 1.0\nstep: 0.1\nsinusoids:\n  heave: {amplitude: 0.01, "
                 "frequency: 1.0}\n")
    r = run("motion", PAPER, path, "--out", tmp_path / "o", "--json")
    assert r.exit_code == 0, r.output
    info = json.loads(r.stdout)
    assert info["feasible_until_s"] is None and info["feasible_steps"] == 0
    assert info["stopped_by"]["what"] == "singularity" and info["stopped_by"]["at_step"] == 0
    rows = list(csv.DictReader((tmp_path / "o" / "motion.csv").open()))
    assert all(x["feasible"] == "0" and x["theta_1_deg"] == "nan" for x in rows)
    r = run("motion", PAPER, path, "--out", tmp_path / "o")
    assert "NOT feasible from the start" in r.stdout
