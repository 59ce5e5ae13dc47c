"""Every design of the family (issue 11): the design file's new fields, the chair's motions at
home, level surge and sway, the continuum IK on the command line, and symmetry decided from
the design."""

import json

import numpy as np
import pytest
import yaml
from helpers import CONFIGS, SWEEP_VOXEL
from typer.testing import CliRunner

from wscli.analysis.excursions import RESOLUTION, held_orientation_excursions
from wscli.analysis.symmetry import design_symmetries
from wscli.cli import app
from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics import ik
from wscli.kinematics.dofs import DOF_NAMES, dofs, pose_jacobian
from wscli.kinematics.jacobians import spm_jacobian
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_euler_xyx, matrix_from_rpy, rpy_from_matrix

runner = CliRunner()


def _sim(name: str) -> Simulator:
    return Simulator(Machine.from_design(load_design(CONFIGS / f"{name}.yaml")))


@pytest.fixture(scope="module")
def designs():
    return {name: _sim(name) for name in ("paper", "decoupled", "short-leg")}


# -- the design file -------------------------------------------------------------------------


def _write(tmp_path, change) -> str:
    data = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    change(data)
    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def _set(path, value):
    def change(data):
        *head, last = path.split(".")
        node = data
        for key in head:
            node = node.setdefault(key, {})
        node[last] = value
    return change


@pytest.mark.parametrize("path,value,field", [
    ("geometry.d1", [0.6, 0.7], "geometry.d1"),
    ("geometry.d2", [1.1, 1.1, 1.1, 1.1], "geometry.d2"),
    ("geometry.d1", [0.6, -0.7, 0.6], "geometry.d1.1"),
    ("limits.r", [[1.0, 1.5], [1.0, 1.4]], "limits.r"),
    ("limits.theta_deg", [[95, 125], [125, 95], [95, 125]], "limits.theta_deg.1"),
    ("limits.r", [[1.0, 1.5], [1.0, 1.5], [1.5, 1.5]], "limits.r.2"),
    ("geometry.inner_base.offset_z", float("nan"), "geometry.inner_base.offset_z"),
    ("geometry.inner_base.twist_deg", float("inf"), "geometry.inner_base.twist_deg"),
    ("geometry.inner_base.twist_deg", 200.0, "geometry.inner_base.twist_deg"),
    ("geometry.inner_base.twist_deg", -180.0, "geometry.inner_base.twist_deg"),
    ("geometry.inner_base.height", 0.1, "geometry.inner_base.height"),
    ("limits.r", [[1.0, 1.5], [1.0, 1.2], [1.0, 1.5]], "home.r.1"),  # home 1.25 beyond 1.2
])
def test_bad_general_design_fields_are_refused_by_name(tmp_path, path, value, field):
    """Exit 2, one line naming the file and the field, no traceback, nothing written."""
    design = _write(tmp_path, _set(path, value))
    r = runner.invoke(app, ["check", design])
    assert r.exit_code == 2, r.output
    assert r.stderr.count("\n") == 1 and f": {field}: " in r.stderr
    assert "Traceback" not in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design.yaml"]


def test_a_home_that_does_not_assemble_is_refused(tmp_path):
    design = _write(tmp_path, _set("geometry.d2", [1.1, 0.2, 1.1]))
    r = runner.invoke(app, ["check", design])
    assert r.exit_code == 2 and ": home: does not assemble" in r.stderr


def test_todays_files_read_as_before():
    """No inner base written where the file names none; one value where it gives one."""
    cfg = load_design(CONFIGS / "paper.yaml").as_dict()
    assert "inner_base" not in cfg["geometry"]
    assert cfg["geometry"]["d1"] == 0.6 and cfg["limits"]["r"] == [1.0, 1.5]
    m = Machine.from_design(load_design(CONFIGS / "paper.yaml"))
    assert m.shared_joints and m.equal_legs and m.mirror_legs and m.inner_base_is_identity


# -- motions at home -------------------------------------------------------------------------


def test_paper_home_has_rank_three_and_no_yaw(designs):
    """The level home of the paper design: heave alone, surge/sway/roll/pitch only together,
    no yaw (the issue's independent check: rank 3)."""
    d = dofs(designs["paper"], designs["paper"].machine.home, designs["paper"].machine.e2)
    assert d["rank"] == 3
    assert d["motions"]["heave"] == "alone" and d["motions"]["yaw"] == "none"
    assert {d["motions"][n] for n in ("surge", "sway", "roll", "pitch")} == {"coupled"}


def test_raised_inner_base_decouples_the_home(designs):
    """Inner base 0.3 m above the outer platform: rank 5, every motion but yaw alone."""
    sim = designs["decoupled"]
    d = dofs(sim, sim.machine.home, sim.machine.e2)
    assert d["rank"] == 5 and d["missing"] == ["yaw"]
    assert all(d["motions"][n] == "alone" for n in DOF_NAMES if n != "yaw")


def test_forward_jacobian_inverts_the_inverse_jacobian(designs):
    """Away from singularities the central-difference d(pose)/dq and the analytic J of Eq. 32
    (with the inner base pose) are inverses."""
    sim = designs["decoupled"]
    m = sim.machine
    q = m.home + np.array([0.05, -0.04, 0.03, 0.05, -0.02, 0.04])
    fk = sim.fk(q[None])
    J = spm_jacobian(m, q[None], fk.outer.o, fk.outer.R, fk.inner.o, fk.inner.R).J[0]
    np.testing.assert_allclose(J @ pose_jacobian(sim, q), np.eye(6), atol=1e-6)


def test_level_surge_and_sway(designs):
    """The paper design cannot move sideways level; the decoupled one can, and each end is
    the first pose it cannot reach (to the stated resolution)."""
    paper = held_orientation_excursions(designs["paper"])
    assert all(v["distance_m"] < 2 * RESOLUTION for v in paper.values())
    sim = designs["decoupled"]
    exc = held_orientation_excursions(sim)
    start, R = sim.home.o2[0], sim.home.R[0]
    for name, v in exc.items():
        assert v["distance_m"] > 0.05, name
        axis = 0 if "surge" in name else 1
        step = np.zeros(3)
        step[axis] = 1.0 if name[0] == "+" else -1.0
        inside = ik.home_ik(sim, (start + v["distance_m"] * step)[None], R)
        beyond = ik.home_ik(sim, (start + (v["distance_m"] + 2 * RESOLUTION) * step)[None], R)
        assert inside.status[0] == ik.REACHABLE and beyond.status[0] != ik.REACHABLE, name
        np.testing.assert_allclose(sim.fk(inside.q).o2[0], start + v["distance_m"] * step,
                                   atol=1e-9)


# -- the command line ------------------------------------------------------------------------


def test_ik_finds_a_level_pose_off_the_axis_on_the_decoupled_design(designs):
    """A continuum reaches a level chair: the listed actuators reach the pose, exit 0."""
    sim = designs["decoupled"]
    o2 = sim.home.o2[0] + [0.05, -0.03, 0.0]
    r = runner.invoke(app, ["ik", str(CONFIGS / "decoupled.yaml"), "--position",
                            ",".join(f"{x:.12g}" for x in o2), "--euler-xyx-deg", "0,0,0",
                            "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["continuum"] is True and "continuum" in out["note"]
    best = out["solutions"][0]
    assert best["home_branch"] and best["within_limits"]
    q = np.r_[np.deg2rad(best["theta_deg"]), best["r"]]
    fk = sim.fk(q[None])
    np.testing.assert_allclose(fk.o2[0], o2, atol=1e-9)
    np.testing.assert_allclose(fk.R[0], np.eye(3), atol=1e-9)


def test_ik_takes_roll_pitch_yaw(designs):
    """--euler-rpy-deg and --euler-xyx-deg of the same rotation give the same solutions."""
    R = matrix_from_euler_xyx(np.deg2rad([5.8, 10.2, 2.6]))
    rpy = np.rad2deg(rpy_from_matrix(R))
    np.testing.assert_allclose(matrix_from_rpy(np.deg2rad(rpy)), R, atol=1e-12)
    args = ["ik", "--position", "-0.19,0.16,0.45", "--json"]
    a = runner.invoke(app, [*args, "--euler-xyx-deg", "5.8,10.2,2.6"])
    b = runner.invoke(app, [*args, "--euler-rpy-deg", ",".join(f"{x:.15g}" for x in rpy)])
    assert a.exit_code == b.exit_code == 0
    for sa, sb in zip(json.loads(a.stdout)["solutions"], json.loads(b.stdout)["solutions"],
                      strict=True):
        np.testing.assert_allclose(sa["theta_deg"], sb["theta_deg"], atol=1e-8)
    for both in ([], ["--euler-xyx-deg", "0,1,0", "--euler-rpy-deg", "0,1,0"]):
        r = runner.invoke(app, [*args, *both])
        assert r.exit_code == 2 and "exactly one of" in r.stderr


def test_check_names_the_motions_at_home():
    r = runner.invoke(app, ["check", str(CONFIGS / "decoupled.yaml")])
    assert r.exit_code == 0
    assert "rank 5 of 6" in r.stdout and "not at all: yaw" in r.stdout
    assert "inner base {n20} in {n11}: offset z = +0.300000 m" in r.stdout


# -- symmetry --------------------------------------------------------------------------------


def test_symmetries_come_from_the_design(designs):
    assert all(design_symmetries(designs["paper"].machine).values())
    short = design_symmetries(designs["short-leg"].machine)
    assert short == {"rotate_120": False, "rotate_240": False, "mirror_x": True}
    import dataclasses
    twisted = dataclasses.replace(designs["paper"].machine, inner_twist=np.deg2rad(20.0))
    assert design_symmetries(twisted) == {"rotate_120": True, "rotate_240": True,
                                          "mirror_x": False}


@pytest.mark.slow
def test_short_leg_workspace_is_measurably_asymmetric(swept):
    """Leg 2 shortened by 20 %: the turned copies overlap measurably less than the paper
    design's, by more than the method's own error at h and 2h; the mirror still holds."""
    from wscli.pipeline import sweep

    # Only its symmetry is examined: the stages nothing here reads are left out (they change
    # no other number, tests/test_sweep.py).
    short = sweep(load_design(CONFIGS / "short-leg.yaml"), "both", SWEEP_VOXEL,
                  skip=frozenset({"pictures", "capability", "motion_envelope", "loads"})).report
    paper = swept["paper"].report["symmetry"]["dense"]
    sym = short["symmetry"]["dense"]
    assert short["symmetry"]["design_symmetric"]["mirror_x"]
    for t in ("rotate_120", "rotate_240"):
        method = max(1 - paper["voxel_iou"][t], 1 - paper["voxel_iou_at_2h"][t])
        assert paper["voxel_iou"][t] - sym["voxel_iou"][t] > method
        assert paper["voxel_iou_at_2h"][t] - sym["voxel_iou_at_2h"][t] > method
        a = sym["asymmetry"][t]
        assert a["not_mapping_m3"] > 5 * a["method_error_m3"]
    assert sym["voxel_iou"]["mirror_x"] > 0.95
    from wscli.report import reading

    assert any("not symmetric" in line for line in reading(short))


@pytest.mark.slow
def test_every_command_on_a_decoupled_design(tmp_path):
    """sweep (both methods), render and report on a design without shared joints: the page
    says how far the level chair surges and sways, and which motion is missing at home."""
    out = tmp_path / "run"
    r = runner.invoke(app, ["sweep", str(CONFIGS / "decoupled.yaml"), "--voxel", "0.05",
                            "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    assert rep["home"]["dofs"]["rank"] == 5
    assert min(v["distance_m"] for v in rep["home"]["excursions"].values()) > 0.05
    assert not rep["singularity"]["task_space"]["degenerate"]
    assert "design_symmetric" not in rep["symmetry"]  # raised, not twisted: still symmetric
    for args in (["render", str(out), "--views", "top", "--dpi", "40"], ["report", str(out)]):
        assert runner.invoke(app, args).exit_code == 0
    page = (out / "report.md").read_text()
    assert "With its home orientation held" in page and "cannot yaw at all" in page
    assert "sideways motion comes with tilt" not in page  # not on a design that moves level


@pytest.mark.parametrize("name", ["paper", "decoupled"])
def test_a_pose_turned_about_leg_2s_axis_is_a_continuum(designs, name):
    """Legs 1 and 3 alike and the chair turned about x (leg 2's revolute axis) on x = 0: a
    curve of actuator sets reaches the pose. solve_ik says so (it used to return one arbitrary
    point of it, or none), and what it lists reaches the pose."""
    sim = designs[name]
    q = np.r_[np.deg2rad([112.86478898, 110.0, 112.86478898]), 1.25, 1.3, 1.25]
    fk = sim.fk(q[None])
    assert abs(fk.o2[0, 0]) < 1e-12 and abs(fk.R[0, 0, 1]) < 1e-12  # x = 0, R = Rx(phi)
    with pytest.raises(ik.IKContinuum) as err:
        ik.solve_ik(sim, fk.o2[0], fk.R[0])
    assert err.value.solutions and all(s.residual < 1e-10 for s in err.value.solutions)
    for s in (s for s in err.value.solutions if s.home_branch):
        np.testing.assert_allclose(sim.fk(s.q[None]).o2[0], fk.o2[0], atol=1e-9)
    # A pose well away from that symmetry is an ordinary one.
    q[2] += 1e-3
    fk = sim.fk(q[None])
    sols = ik.solve_ik(sim, fk.o2[0], fk.R[0])
    assert min(np.abs(s.q - q).max() for s in sols) < 1e-9


def test_prose_for_designs_without_any_symmetry_and_unmeasured_excursions():
    from wscli.report import _home_reading, summary

    rep = json.loads(json.dumps({"name": "x", "assembled_fraction": {"outer": 1, "inner": 1},
                                 "volume_m3": None, "paper": None, "paper_missed_fraction": None,
                                 "sub_workspaces": {}, "timings_s": {},
                                 "singularity": {"task_space": {"degenerate": "none"}},
                                 "symmetry": {"design_symmetric": dict.fromkeys(
                                     ("rotate_120", "rotate_240", "mirror_x"), False)}}))
    assert not any("none of them" in line for line in summary(rep, CONFIGS, []))
    home = {"dofs": {"rank": None, "note": "n/a"},
            "excursions": {k: {"distance_m": None} for k in ("+surge", "-surge", "+sway",
                                                             "-sway")}}
    assert "were not measured" in " ".join(_home_reading(home))
    home["excursions"] = {k: {"distance_m": 0.0009, "resolution_m": 1e-4}
                          for k in home["excursions"]}
    assert "surges -0.001 .. +0.001 m" in " ".join(_home_reading(home))


def test_a_sub_workspace_below_its_error_is_not_printed_as_a_volume():
    """A thin set's extrapolated volume can turn negative: the page gives the bound."""
    from wscli.report import _sub_volume

    assert _sub_volume({"volume_m3": -7.3e-5, "volume": {"error_m3": 4.1e-4}}) == \
        "below 0.00041 m^3 (its error)"
    assert _sub_volume({"volume_m3": 0.3716, "volume": {"error_m3": 0.022}}) == \
        "0.3716 +- 0.022 m^3"
