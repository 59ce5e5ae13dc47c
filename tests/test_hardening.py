"""Bad input gets one clear line and exit code 2; results survive interruption.

(FK up to and past the fold: tests/test_kinematics.py::test_no_jump_across_the_fold.)"""

import json
import math
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import CONFIGS
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from wscli.cli import app
from wscli.sweep.reachable import VoxelTooSmall, check_voxel_memory

runner = CliRunner()
BASE = yaml.safe_load((CONFIGS / "paper.yaml").read_text())

LENGTHS = [("geometry", k) for k in ("E1", "e1", "E2", "e2", "d1", "d2")]
SWEEP_POSITIVE = [("sweep", k) for k in ("theta_step_deg", "r_step", "voxel",
                                         "point_spacing_voxels", "pose_spacing_voxels")]
SWEEP_COUNTS = [("sweep", k) for k in ("interior_samples", "point_cloud", "seed")]
REQUIRED = [("name",), ("geometry",), ("limits",), ("home",), *LENGTHS,
            ("limits", "theta_deg"), ("limits", "r"), ("home", "theta_deg"), ("home", "r")]
#: (field of maps, bad value, dotted field the error must name)
MAPS_BAD = [("euler_xyx_deg", [0.0, 10.0], "maps.euler_xyx_deg"),
            ("euler_xyx_deg", [0.0, math.nan, 0.0], "maps.euler_xyx_deg.1"),
            ("euler_xyx_deg", "level", "maps.euler_xyx_deg"),
            ("characteristic_length", -0.3, "maps.characteristic_length"),
            ("characteristic_length", 0.0, "maps.characteristic_length"),
            ("characteristic_length", math.inf, "maps.characteristic_length"),
            ("resolution", 3, "maps.resolution"), ("resolution", 10_000, "maps.resolution"),
            ("resolution", 2.5, "maps.resolution"), ("heights", 0, "maps.heights"),
            ("volume_resolution", 2, "maps.volume_resolution"),
            ("actuator_resolution", "many", "maps.actuator_resolution"),
            ("actuator_slices", 20, "maps.actuator_slices"), ("bogus", 1, "maps.bogus")]
NOT_A_NUMBER = st.sampled_from(["abc", None, [1.0, 2.0], {"a": 1}, "1,2"])
NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])


def _copy():
    return json.loads(json.dumps(BASE))


def _set(data, path, value):
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


@st.composite
def malformed(draw):
    """(document, dotted field the error must name). Every document is invalid."""
    data = _copy()
    kind = draw(st.sampled_from(["missing", "unknown", "type", "nonfinite", "nonpositive",
                                 "order", "theta_range", "home_outside", "home_length",
                                 "name", "mounting", "sweep_count", "sweep_spacing",
                                 "maps"]))
    if kind == "missing":
        path = draw(st.sampled_from(REQUIRED))
        node = data
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]
        return data, ".".join(path)
    if kind == "unknown":
        section = draw(st.sampled_from([None, "geometry", "limits", "home", "sweep"]))
        key = draw(st.text("abcdefghijklmnopqrstuvwxyz_", min_size=3, max_size=12)
                   .filter(lambda k: k not in BASE and k not in BASE["geometry"]
                           and k not in BASE["limits"] and k not in BASE["home"]
                           and k not in BASE["sweep"] and k not in ("mounting", "sweep")
                           and k not in ("voxel", "seed", "point_cloud", "interior_samples",
                                         "point_spacing_voxels", "pose_spacing_voxels")))
        if section is None:
            data[key] = 1.0
            return data, key
        data[section][key] = 1.0
        return data, f"{section}.{key}"
    if kind == "type":
        path = draw(st.sampled_from(LENGTHS + SWEEP_POSITIVE))
        _set(data, path, draw(NOT_A_NUMBER))
        return data, ".".join(path)
    if kind == "nonfinite":
        path = draw(st.sampled_from(LENGTHS + SWEEP_POSITIVE))
        _set(data, path, draw(NON_FINITE))
        return data, ".".join(path)
    if kind == "nonpositive":
        path = draw(st.sampled_from(LENGTHS + SWEEP_POSITIVE))
        _set(data, path, -draw(st.floats(0, 1e3)))
        return data, ".".join(path)
    if kind == "order":
        which = draw(st.sampled_from(["theta_deg", "r"]))
        lo, hi = data["limits"][which]
        data["limits"][which] = draw(st.sampled_from([[hi, lo], [lo, lo]]))
        return data, f"limits.{which}"
    if kind == "theta_range":
        data["limits"]["theta_deg"] = draw(st.sampled_from([[-10.0, 120.0], [95.0, 185.0],
                                                            [0.0, 90.0]]))
        return data, "limits.theta_deg"
    if kind == "home_outside":
        which = draw(st.sampled_from(["theta_deg", "r"]))
        j = draw(st.integers(0, 2))
        lo, hi = data["limits"][which]
        data["home"][which][j] = draw(st.sampled_from([lo - 1.0, hi + 1.0]))
        return data, f"home.{which}.{j}"
    if kind == "home_length":
        which = draw(st.sampled_from(["theta_deg", "r"]))
        data["home"][which] = data["home"][which][: draw(st.integers(0, 2))] + (
            [] if draw(st.booleans()) else data["home"][which] * 2)
        return data, f"home.{which}"
    if kind == "name":
        data["name"] = draw(st.sampled_from(["", "-x", "a b", "a/b", "ü"]))
        return data, "name"
    if kind == "mounting":
        data["mounting"] = draw(st.sampled_from(["sideways", "", 3]))
        return data, "mounting"
    if kind == "maps":
        field, value, where = draw(st.sampled_from(MAPS_BAD))
        data["maps"][field] = value
        return data, where
    if kind == "sweep_count":
        path = draw(st.sampled_from(SWEEP_COUNTS))
        _set(data, path, -draw(st.integers(1, 10**6)))
        return data, ".".join(path)
    path = draw(st.sampled_from([("sweep", "point_spacing_voxels"),
                                 ("sweep", "pose_spacing_voxels")]))
    _set(data, path, draw(st.floats(8.5, 1e6)))
    return data, ".".join(path)


@settings(max_examples=400, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(malformed())
def test_every_malformed_config_gets_one_line_naming_file_and_field(case):
    data, field = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bad design.yaml"
        path.write_text(yaml.safe_dump(data, allow_unicode=True))
        r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2, (field, r.output)
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.output, r.output
    assert r.stderr.startswith(f"error: {path}: {field}: "), (field, r.stderr)
    assert len(r.stderr.split(": ", 3)[-1].strip()) > 3  # says what is wrong


@pytest.mark.parametrize("text,field", [("a: [1, 2", "line 1"), ("- 1\n- 2\n", "(top level)"),
                                        ("42", "(top level)"), ("", "(top level)")])
def test_files_that_are_not_design_mappings(tmp_path, text, field):
    path = tmp_path / "x.yaml"
    path.write_text(text)
    r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {path}: {field}: ")
    assert r.stderr.count("\n") == 1


def test_missing_and_unreadable_files(tmp_path):
    for path, what in ((tmp_path / "nope.yaml", "no such file"), (tmp_path, "is a directory")):
        r = runner.invoke(app, ["sweep", str(path), "--quiet", "--out", str(tmp_path / "o")])
        assert r.exit_code == 2 and what in r.stderr and r.stderr.count("\n") == 1
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81")
    r = runner.invoke(app, ["check", str(binary)])
    assert r.exit_code == 2 and "cannot be read" in r.stderr


def test_legs_too_short_to_reach_the_platform(tmp_path):
    data = _copy()
    data["geometry"]["d1"], data["geometry"]["d2"] = 0.05, 0.05
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(data))
    for cmd in ("check", "sweep"):
        r = runner.invoke(app, [cmd, str(path), "--quiet", "--out", str(tmp_path / "o")]
                          if cmd == "sweep" else [cmd, str(path)])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {path}: home: does not")
    assert not (tmp_path / "o").exists()


def test_ik_solves_a_design_without_shared_joints(tmp_path):
    """E2 != e1 (the shared-joint reduction does not apply): the general solver answers on
    the command line, and its first solution is the actuator set the pose came from."""
    data = _copy()
    data["geometry"]["E2"] = 0.4
    path = tmp_path / "e2.yaml"
    path.write_text(yaml.safe_dump(data))
    fk = json.loads(runner.invoke(app, ["fk", str(path), "--theta-deg", "105,112,118", "--r",
                                        "1.2,1.3,1.25", "--json"]).stdout)
    r = runner.invoke(app, ["ik", str(path), "--position", ",".join(map(repr, fk["o2"])),
                            "--euler-xyx-deg", ",".join(map(repr, fk["euler_xyx_deg"])),
                            "--json"])
    assert r.exit_code == 0, r.output
    best = json.loads(r.stdout)["solutions"][0]
    np.testing.assert_allclose(best["theta_deg"], [105, 112, 118], atol=1e-7)
    np.testing.assert_allclose(best["r"], [1.2, 1.3, 1.25], atol=1e-9)


def test_a_voxel_that_would_not_fit_is_refused_with_the_estimate(tmp_path, sims):
    with pytest.raises(VoxelTooSmall, match=r"needs about .* GiB .* smallest voxel .* fits"):
        check_voxel_memory(sims["paper"], 0.005, available=2**30)
    check_voxel_memory(sims["paper"], 0.05, available=2**30)  # fits
    r = runner.invoke(app, ["sweep", "--voxel", "0.0005", "--quiet", "--out",
                            str(tmp_path / "o")])
    assert r.exit_code == 2 and r.stderr.startswith("error: --voxel: 0.0005 m needs about")
    data = _copy()
    data["sweep"]["voxel"] = 0.0005
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    r = runner.invoke(app, ["sweep", str(path), "--quiet", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and r.stderr.startswith(f"error: {path}: sweep.voxel: 0.0005 m")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [
    ["sweep", "--method", "fast"], ["sweep", "--voxel", "nan"], ["sweep", "--voxel", "abc"],
    ["fk", "--theta-deg", "1,2,3,4", "--r", "1,1,1"], ["fk", "--theta-deg", "", "--r", "1,1,1"],
    ["ik", "--position", "0,0,x", "--euler-xyx-deg", "0,0,0"],
    ["export", "missing.stl"], ["export", "missing.stl", "--format", "fbx"],
])
def test_bad_command_line_values(args, tmp_path):
    r = runner.invoke(app, [*args, "--out", str(tmp_path / "o")] if args[0] == "sweep" else args)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    assert r.stderr.strip(), r.output


def test_out_that_cannot_be_created(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = runner.invoke(app, ["sweep", "--quiet", "--out", str(blocker / "sub")])
    assert r.exit_code == 2 and "cannot create" in r.stderr and r.stderr.count("\n") == 1


def test_every_command_has_help_with_an_example():
    for cmd in ("check", "fk", "ik", "sweep", "export"):
        r = runner.invoke(app, [cmd, "--help"])
        assert r.exit_code == 0 and "Example: wscli" in r.stdout
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "Example: wscli" in r.stdout


def test_fk_and_ik_without_a_result_answer_clearly_in_json():
    r = runner.invoke(app, ["fk", str(CONFIGS / "long-links.yaml"), "--theta-deg", "95,95,125",
                            "--r", "1.2,1.2,1.2", "--json"])
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert out["assembled"] is False and "home branch" in out["reason"]
    r = runner.invoke(app, ["ik", "--position", "0.9,0,0.2", "--euler-xyx-deg", "0,30,0",
                            "--json"])
    assert r.exit_code == 1
    out = json.loads(r.stdout)
    assert "no solution" in out["reason"]


# -- nothing lost ---------------------------------------------------------------------------


def _sweep_cmd(out: Path, voxel: str) -> list[str]:
    return [sys.executable, "-m", "wscli", "sweep", str(CONFIGS / "paper.yaml"), "--quiet",
            "--voxel", voxel, "--out", str(out)]


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_an_interrupted_run_leaves_the_previous_result(tmp_path, sig):
    """Stop real runs part way. Afterwards the folder holds either the previous result, byte
    for byte, or the new run's complete result (the signal came after it had been written,
    or while a library swallowed it): never a mixture, never a partial file."""
    out = tmp_path / "res"
    first = subprocess.run(_sweep_cmd(out, "0.08"), capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    interrupted = 0
    for delay in (1.0, 4.0):  # while the libraries load; during the kinematics
        proc = subprocess.Popen(_sweep_cmd(out, "0.03"), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
        now = {p.name: p.read_bytes() for p in out.iterdir()}
        assert "Traceback" not in err
        if sig == signal.SIGINT and proc.returncode not in (0, -signal.SIGINT):
            assert proc.returncode == 130 and err.startswith("error: interrupted"), err
        if now != before:  # replaced: then by the new run's whole result
            assert set(now) == set(before)
            rep = json.loads(now["report.json"])
            assert rep["dense"]["voxel_m"] == 0.03
            stl = tmp_path / "check.stl"
            stl.write_bytes(now["workspace.stl"])
            from wscli import mesh as M
            assert abs(M.load(stl).volume - rep["mesh"]["volume_m3"]) < 1e-6 * rep["mesh"][
                "volume_m3"]
            stl.unlink()
            before = now
        elif proc.returncode != 0:
            interrupted += 1
        visible = [p.name for p in tmp_path.iterdir() if not p.name.startswith(".")]
        assert visible == ["res"]
        if sig == signal.SIGINT and proc.returncode == 130:
            assert [p.name for p in tmp_path.iterdir()] == ["res"]  # staging removed
    assert interrupted >= 1  # the test did stop a run before it could write


def test_fk_through_a_stretched_leg_stays_on_the_branch():
    """Leg 1 of the paper design stretches straight near theta_1 = 82 deg (a type I
    singularity, see test_jacobians). Walking theta_1 through it with the limits widened, FK
    returns a pose at every sample, each within the constraint tolerance, continuous from
    sample to sample, and equal to a fine continuation from home."""
    import dataclasses

    from conftest import machine

    from wscli.kinematics.mechanisms import outer_pose
    from wscli.kinematics.simulator import Simulator
    from wscli.kinematics.triangle import points, track

    m = dataclasses.replace(machine("paper"), theta_limits=(np.deg2rad(5.0), np.deg2rad(175.0)))
    sim = Simulator(m)
    th1 = np.deg2rad(np.linspace(95.0, 75.0, 2001))
    theta = np.column_stack([th1, np.full_like(th1, m.home_theta[1]),
                             np.full_like(th1, m.home_theta[2])])
    fk = sim.outer_fk(theta)
    assert fk.assembled.all() and np.max(fk.residual) < 1e-10
    step = np.linalg.norm(np.diff(fk.o, axis=0), axis=1)
    assert step.max() < 5 * np.median(step) + 1e-12  # no jump anywhere along the walk
    atlas = sim.outer_atlas
    n = len(th1)
    c, s, ok = track(sim.outer_family, np.repeat(atlas.home_q, n, axis=1),
                     (np.repeat(atlas.home_cs[0], n, axis=1), np.repeat(atlas.home_cs[1], n,
                                                                        axis=1)),
                     theta.T, atlas.sign, steps=400)
    assert ok.all()
    o, R = outer_pose(*points(c, s, sim.outer_family.circles(theta.T)), m.e1)
    np.testing.assert_allclose(o, fk.o, atol=1e-9)
    np.testing.assert_allclose(R, fk.R, atol=1e-9)


def test_mesh_steps_refuse_broken_input(tmp_path):
    import trimesh

    from wscli import mesh as M
    from wscli.grid import Grid

    grid = Grid(np.zeros(3), 0.1, (4, 4, 4))
    with pytest.raises(M.MeshError, match="empty"):
        M.from_solid(np.zeros(grid.shape, dtype=bool), grid, "test solid")
    open_mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    with pytest.raises(M.MeshError, match="not watertight"):
        M.check(open_mesh, "one triangle")
    inside_out = trimesh.creation.box()
    inside_out.invert()
    with pytest.raises(M.MeshError, match="not positive"):
        M.check(inside_out, "inverted box")
    path = tmp_path / "open.stl"
    path.write_bytes(M.encode(open_mesh, "stl"))
    r = runner.invoke(app, ["export", str(path), "--format", "ply"])
    assert r.exit_code == 1 and "not watertight" in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "open.ply").exists()


def test_an_interrupt_wrapped_by_python_still_exits_130():
    """A Ctrl-C that lands while a class is being built (during an import) reaches us as a
    RuntimeError whose cause is the KeyboardInterrupt: still an interrupt, exit 130."""
    import typer

    from wscli.cli import _guarded

    class Interrupts:
        def __set_name__(self, owner, name):
            raise KeyboardInterrupt

    @_guarded
    def command():
        class Built:  # noqa: F841 - building it is the point
            field = Interrupts()

    with pytest.raises(typer.Exit) as exit_:
        command()
    assert exit_.value.exit_code == 130


def test_a_failure_after_a_swallowed_interrupt_is_the_interrupt():
    """A library that swallows the Ctrl-C and fails later (a half-imported module): the run
    still ends as interrupted, exit 130, not as an internal failure."""
    import os
    import signal as sig

    import typer

    from wscli.cli import _guarded

    @_guarded
    def command():
        try:
            os.kill(os.getpid(), sig.SIGINT)
            time.sleep(0.5)  # the handler runs here and raises KeyboardInterrupt
        except KeyboardInterrupt:
            pass  # swallowed, as some libraries do during their imports
        raise NameError("name '_ndimage_api' is not defined")

    before = sig.getsignal(sig.SIGINT)
    with pytest.raises(typer.Exit) as exit_:
        command()
    assert exit_.value.exit_code == 130
    assert sig.getsignal(sig.SIGINT) is before  # the previous handler is back


def test_a_success_after_a_swallowed_interrupt_is_the_interrupt():
    """A Ctrl-C that lands where Python only prints it (a finalizer run during an import) and
    the command goes on to finish: the run still ends as interrupted, exit 130."""
    import os
    import signal as sig

    import typer

    from wscli.cli import _guarded

    @_guarded
    def command():
        try:
            os.kill(os.getpid(), sig.SIGINT)
            time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        return "done"

    with pytest.raises(typer.Exit) as exit_:
        command()
    assert exit_.value.exit_code == 130


def test_ctrl_c_while_starting_is_an_interrupt_not_a_traceback():
    """Loading the libraries takes a second or so before the command's guard exists; a Ctrl-C
    then still ends as 'error: interrupted', exit 130."""
    proc = subprocess.Popen([sys.executable, "-m", "wscli", "check"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.startswith("error: interrupted")


def test_ctrl_c_while_a_library_loads_is_the_interrupt_even_if_the_library_catches_it(tmp_path):
    """A Ctrl-C that lands while a library builds itself, in a library that catches the
    KeyboardInterrupt and raises its own error instead (as pydantic's Rust core does, with a
    SchemaError), still ends as 'error: interrupted', exit 130: the process ends in the signal
    handler, before the library can see the interrupt. The library here stands in for
    ``wscli.cli``'s imports and is interrupted at a known point, not after a guessed delay."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent("""
        import importlib.abc, importlib.util, os, signal, sys, time

        class Library(importlib.abc.Loader):
            def create_module(self, spec):
                return None

            def exec_module(self, module):
                try:
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(2)
                except KeyboardInterrupt as exc:
                    raise RuntimeError("Error building validator: KeyboardInterrupt") from exc
                raise AssertionError("the interrupt was not delivered")

        class Finder(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name == "wscli.cli":
                    return importlib.util.spec_from_loader(name, Library())
                return None

        sys.meta_path.insert(0, Finder())
        from wscli.__main__ import main
        main()
    """))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "error: interrupted (while starting; nothing was written)\n"
