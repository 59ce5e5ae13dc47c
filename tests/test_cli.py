"""The command line through typer's CliRunner: exit codes, JSON shape, one-line errors."""

import json

import numpy as np
import pytest
import yaml
from helpers import CONFIGS, reference
from typer.testing import CliRunner

from wscli.cli import app
from wscli.rotations import matrix_from_euler_xyx, matrix_from_rpy

runner = CliRunner()


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_version_and_help():
    r = run("--version")
    assert r.exit_code == 0 and r.stdout.startswith("wscli ")
    for cmd in ("check", "fk", "ik"):
        r = run(cmd, "--help")
        assert r.exit_code == 0 and "Example: wscli" in r.stdout


@pytest.mark.parametrize("name", ["paper", "long-links"])
def test_check(name):
    r = run("check", CONFIGS / f"{name}.yaml")
    assert r.exit_code == 0, r.output
    assert f"design {name}: valid" in r.stdout and "terminal o2" in r.stdout


def test_check_defaults_to_the_bundled_design():
    r = run("check")
    assert r.exit_code == 0 and "design paper: valid" in r.stdout


def test_fk_json_shape_and_values():
    r = run("fk", CONFIGS / "paper.yaml", "--theta-deg", "100,110,120", "--r", "1.1,1.2,1.3",
            "--json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert set(out) == {"assembled", "o1", "R1", "o2", "R", "euler_xyx_deg", "euler_rpy_deg"}
    assert out["assembled"] is True
    assert np.shape(out["o1"]) == (3,) and np.shape(out["R1"]) == (3, 3)
    assert np.shape(out["o2"]) == (3,) and np.shape(out["R"]) == (3, 3)
    R = np.array(out["R"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    # Both angle sets describe R: XYX (Eq. 3c) and roll, pitch, yaw (DESIGN.md s.7).
    np.testing.assert_allclose(matrix_from_euler_xyx(np.deg2rad(out["euler_xyx_deg"])), R,
                               atol=1e-12)
    np.testing.assert_allclose(matrix_from_rpy(np.deg2rad(out["euler_rpy_deg"])), R,
                               atol=1e-12)


def test_fk_home_is_level():
    r = run("fk", "--theta-deg", "110,110,110", "--r", "1.25,1.25,1.25", "--json")
    out = json.loads(r.stdout)
    np.testing.assert_allclose(out["R"], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(out["o2"][:2], 0.0, atol=1e-12)


def test_fk_that_does_not_assemble():
    r = run("fk", CONFIGS / "long-links.yaml", "--theta-deg", "95,95,125", "--r", "1.2,1.2,1.2",
            "--json")
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert out["assembled"] is False and out["o2"] is None
    assert "does not assemble on the home branch" in out["reason"]


def test_ik_round_trip_through_the_cli():
    fk = json.loads(run("fk", "--theta-deg", "104,114,116", "--r", "1.3,1.06,1.07",
                        "--json").stdout)
    pos = ",".join(f"{v:.15g}" for v in fk["o2"])
    ang = ",".join(f"{v:.15g}" for v in fk["euler_xyx_deg"])
    r = run("ik", "--position", pos, "--euler-xyx-deg", ang, "--json")
    assert r.exit_code == 0, r.output
    sols = json.loads(r.stdout)["solutions"]
    first = sols[0]
    assert set(first) == {"theta_deg", "r", "within_limits", "home_branch", "o1", "R1"}
    assert first["home_branch"] and first["within_limits"]
    np.testing.assert_allclose(first["theta_deg"], [104, 114, 116], atol=1e-7)
    np.testing.assert_allclose(first["r"], [1.3, 1.06, 1.07], atol=1e-9)


def test_ik_paper_example():
    pose = reference("paper")["section_8"]
    r = run("ik", "--position", ",".join(map(str, pose["start_position_m"])),
            "--euler-xyx-deg", ",".join(map(str, pose["start_euler_xyx_deg"])))
    assert r.exit_code == 0 and "home branch, within limits" in r.stdout


def test_ik_unreachable():
    r = run("ik", "--position", "3,0,0.4", "--euler-xyx-deg", "5,10,2", "--json")
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert out["solutions"] == [] and "no solution" in out["reason"]


@pytest.mark.parametrize("args", [
    ("fk", "--theta-deg", "1,2", "--r", "1,1,1"),
    ("fk", "--theta-deg", "a,b,c", "--r", "1,1,1"),
    ("fk", "--theta-deg", "130,110,110", "--r", "1.2,1.2,1.2"),
    ("fk", "--theta-deg", "110,110,110", "--r", "1.2,1.2,nan"),
    ("ik", "--position", "0,0", "--euler-xyx-deg", "0,0,0"),
])
def test_bad_values_exit_2_with_one_line(args):
    r = run(*args)
    assert r.exit_code == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: ")
    assert "Traceback" not in r.output


def test_bad_config_exit_2_naming_file_and_field(tmp_path):
    data = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    data["geometry"]["d2"] = -1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    r = run("check", bad)
    assert r.exit_code == 2
    assert r.stderr == f"error: {bad}: geometry.d2: Input should be greater than 0\n"


def test_home_that_does_not_assemble(tmp_path):
    data = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    data["geometry"]["d1"] = 0.1
    data["geometry"]["d2"] = 0.2  # legs far too short to reach the platform
    bad = tmp_path / "short.yaml"
    bad.write_text(yaml.safe_dump(data))
    r = run("check", bad)
    assert r.exit_code == 2
    assert r.stderr.startswith(f"error: {bad}: home: does not assemble")
    assert r.stderr.count("\n") == 1


@pytest.mark.parametrize(("args", "code"), [(["--version"], 0), (["check", "nowhere.yaml"], 2)])
def test_the_command_leaves_its_objects_frozen_for_the_exit_and_keeps_its_code(
        args, code, monkeypatch, capsys):
    """The ``wscli`` entry point freezes what lives before the process ends, so that the
    interpreter's teardown does not scan every object again in each of its collections (0.5
    to 0.8 s after a sweep, 0.1 s so); the exit code is the command's, success or not."""
    import gc

    from wscli.__main__ import main

    monkeypatch.setattr("sys.argv", ["wscli", *args])
    assert gc.get_freeze_count() == 0
    try:
        with pytest.raises(SystemExit) as exit_:
            main()
        assert exit_.value.code == code
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()
