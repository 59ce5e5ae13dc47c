"""Design files that would exhaust the machine are refused at once (issue 16, first part):
files over 1 MiB, YAML that aliases expand past 100,000 values, and messages that would
echo a huge value."""

import pytest
import yaml
from helpers import CONFIGS
from typer.testing import CliRunner

from wscli.cli import app
from wscli.config import MAX_FILE_BYTES, MAX_NODES, load_design
from wscli.errors import ECHO_LIMIT, ConfigError

runner = CliRunner()
PAPER = (CONFIGS / "paper.yaml").read_text()


def _chain(levels: int, width: int = 9) -> str:
    """Anchors a0 .. a{levels-1}, each a list of ``width`` aliases of the one before: the last
    stands for width**levels values."""
    lines = ["a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]"
              for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def _refused(tmp_path, text: str) -> str:
    path = tmp_path / "design.yaml"
    path.write_text(text)
    r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2, r.output
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design.yaml"]
    return r.stderr


@pytest.mark.parametrize("where", ["mounting", "name", "geometry.d1", "sweep",
                                   "maps.euler_xyx_deg", "limits"])
def test_an_alias_chain_anywhere_is_refused(tmp_path, where):
    """Nine levels of nine (387 million values) in a field, a section or a nested mapping."""
    data = yaml.safe_load(PAPER)
    *head, last = where.split(".")
    node = data
    for key in head:
        node = node[key]
    node[last] = "BOMB"
    text = _chain(9) + yaml.safe_dump(data).replace("BOMB", "*a8")
    err = _refused(tmp_path, text)
    assert f"more than {MAX_NODES:,} YAML values" in err


def test_a_mapping_of_aliases_is_counted_too(tmp_path):
    text = ("m0: &m0 {a: 1, b: 2, c: 3, d: 4, e: 5, f: 6, g: 7, h: 8}\n"
            + "".join(f"m{i}: &m{i} {{" + ", ".join(f"k{k}: *m{i - 1}" for k in range(8))
                      + "}\n" for i in range(1, 8))
            + PAPER.replace("mounting: below", "mounting: *m7"))
    assert "YAML values" in _refused(tmp_path, text)


def test_a_chain_that_stays_small_is_read(tmp_path):
    """Aliases as such are fine: three levels of three is 40 values."""
    path = tmp_path / "design.yaml"
    path.write_text(_chain(3, 3) + PAPER)
    with pytest.raises(ConfigError, match="a0: unknown field"):
        load_design(path)


def test_a_file_over_the_size_limit_is_refused_unread(tmp_path):
    text = PAPER + "#" + "x" * MAX_FILE_BYTES + "\n"
    assert "a design file is at most 1 MiB" in _refused(tmp_path, text)


def test_no_message_echoes_more_than_sixty_characters_of_a_value(tmp_path):
    huge = "y" * 100_000
    for text in (PAPER.replace("mounting: below", f"mounting: {huge}"),
                 PAPER.replace("d1: 0.6 ", f"d1: {huge} "),
                 PAPER + f"\n? {huge}\n: 1\n"):  # an explicit key: YAML caps implicit ones
        err = _refused(tmp_path, text)
        assert len(err) < 250 + ECHO_LIMIT and "\u2026" in err, err[:300]
    r = runner.invoke(app, ["fk", "--theta-deg", huge, "--r", "1,1,1"])
    assert r.exit_code == 2 and len(r.stderr) < 200 and "\u2026" in r.stderr


def test_yaml_tags_that_construct_objects_are_not_constructed(tmp_path):
    text = PAPER.replace("mounting: below", "mounting: !!python/object/apply:os.getcwd []")
    assert "not valid YAML" in _refused(tmp_path, text)


def _sweep(tmp_path, change: dict, *flags) -> object:
    data = yaml.safe_load(PAPER)
    data["sweep"].update(change)
    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(data))
    return runner.invoke(app, ["sweep", str(path), "--quiet", "--out", str(tmp_path / "out"),
                               *flags])


@pytest.mark.parametrize("change,field", [
    ({"theta_step_deg": 1e-5}, "sweep.theta_step_deg"),
    ({"r_step": 1e-6}, "sweep.r_step"),
    ({"point_cloud": 10**12}, "sweep.point_cloud"),
    ({"interior_samples": 10**12}, "sweep.interior_samples"),
])
def test_sizes_that_cannot_fit_are_refused_before_any_work(tmp_path, change, field):
    """Exit 2 naming the field (with the estimate and what fits, where memory decides), not
    MemoryError or a kill; nothing written."""
    r = _sweep(tmp_path, change)
    assert r.exit_code == 2, r.output
    assert f": {field}: " in r.stderr and r.stderr.count("\n") == 1
    if field != "sweep.interior_samples":
        assert "budget" in r.stderr and "fit" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design.yaml"]


def test_the_memory_limit_flag_sets_the_budget(tmp_path):
    r = _sweep(tmp_path, {}, "--memory-limit", "0.01")
    assert r.exit_code == 2 and "budget 10.2 MiB" in r.stderr, r.stderr
    r = _sweep(tmp_path, {}, "--memory-limit", "-1")
    assert r.exit_code == 2 and "--memory-limit" in r.stderr


def test_the_interior_check_runs_in_chunks(monkeypatch, sims):
    """Any count runs in bounded memory: in chunks, every sample counted once."""
    from wscli.sweep import reachable

    monkeypatch.setattr(reachable, "INTERIOR_CHUNK", 7000)
    ws = reachable.compute(sims["paper"], 0.06, reachable.Density(), interior=20_000)
    check = ws.stats["interior_check"]
    assert check == {"samples": 20_000, "assembled": 20_000, "outside_shell": 0}


#: (section.field or --flag, value, expected): every size in the design file and the sweep's
#: flags, huge and tiny, that is refused naming the field. The sizes that are valid and run
#: are in RUNS below.
SIZES = [
    ("sweep.theta_step_deg", 1e-9, "sweep.theta_step_deg"),
    ("sweep.r_step", 1e-9, "sweep.r_step"),
    ("sweep.voxel", 1e-6, "sweep.voxel"),
    ("sweep.voxel", 50.0, "sweep.voxel"),
    ("sweep.point_spacing_voxels", 1e-9, "sweep.point_spacing_voxels"),
    ("sweep.point_spacing_voxels", 1e9, "sweep.point_spacing_voxels"),
    ("sweep.pose_spacing_voxels", 1e-9, "sweep.pose_spacing_voxels"),
    ("sweep.pose_spacing_voxels", 1e9, "sweep.pose_spacing_voxels"),
    ("sweep.interior_samples", 10**15, "sweep.interior_samples"),
    ("sweep.point_cloud", 0, "sweep.point_cloud"),
    ("sweep.point_cloud", 10**15, "sweep.point_cloud"),
    ("maps.characteristic_length", 0.0, "maps.characteristic_length"),
    *[(f"maps.{k}", v, f"maps.{k}") for k in ("resolution", "heights", "volume_resolution",
                                               "actuator_resolution", "actuator_slices")
      for v in (0, 10**9)],
    ("--voxel", 1e-9, "--voxel"),
    ("--voxel", 1e9, "--voxel"),
    ("--memory-limit", 1e-9, "sweep.theta_step_deg"),  # the first size checked
]


def _sweep_under_4_gib(tmp_path, data: dict, flags: list[str]):
    import resource
    import subprocess
    import sys

    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(data))

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 * 2**30, 4 * 2**30))

    proc = subprocess.run([sys.executable, "-m", "wscli", "sweep", str(path), "--quiet",
                           "--out", str(tmp_path / "out"), *flags], preexec_fn=limit,
                          capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr and "MemoryError" not in proc.stderr, proc.stderr
    return proc


@pytest.mark.slow
@pytest.mark.parametrize("where,value,expected", SIZES, ids=[f"{w}={v:g}" for w, v, _ in SIZES])
def test_every_size_runs_within_4_gib_or_is_refused_by_name(tmp_path, where, value, expected):
    """Under a 4 GiB address-space limit a sweep with an out-of-range size exits 2 naming the
    field: never MemoryError, a kill or a traceback."""
    data = yaml.safe_load(PAPER)
    flags = ["--voxel", "0.08"]
    if where.startswith("--"):
        flags = [where, repr(value)] + ([] if where == "--voxel" else flags)
    else:
        section, key = where.split(".")
        data[section][key] = value
        if where != "sweep.voxel":
            data["sweep"]["voxel"] = 0.08
        flags = []
    proc = _sweep_under_4_gib(tmp_path, data, flags)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert expected in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


#: Extreme sizes that are valid: the sweep completes under 4 GiB. Sizes that touch separate
#: stages share a run (each run is a whole sweep, ~25 s).
RUNS = {
    "coarse steps": ({"sweep.theta_step_deg": 1e3, "sweep.r_step": 1e3}, []),
    "no interior check, huge seed, tiny length": (
        {"sweep.interior_samples": 0, "sweep.seed": 2**62,
         "maps.characteristic_length": 1e-12}, []),
    "memory limit 1 GB": ({}, ["--memory-limit", "1e9"]),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(RUNS))
def test_extreme_valid_sizes_run_within_4_gib(tmp_path, name):
    fields, flags = RUNS[name]
    data = yaml.safe_load(PAPER)
    data["sweep"]["voxel"] = 0.08
    for where, value in fields.items():
        section, key = where.split(".")
        data[section][key] = value
    proc = _sweep_under_4_gib(tmp_path, data, flags + (["--voxel", "0.08"] if flags else []))
    assert proc.returncode == 0, proc.stderr
