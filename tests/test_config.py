"""Design files: the bundled designs load; bad ones fail naming the field."""

import math
from pathlib import Path

import pytest
import yaml
from helpers import CONFIGS, ROOT, reference

from wscli.config import load_design, parse_design
from wscli.errors import ConfigError


def _paper() -> dict:
    return yaml.safe_load((CONFIGS / "paper.yaml").read_text())


def test_bundled_design_is_configs_paper_yaml():
    bundled = (ROOT / "wscli" / "data" / "paper.yaml").read_bytes()
    assert bundled == (CONFIGS / "paper.yaml").read_bytes()
    assert load_design(None) == load_design(CONFIGS / "paper.yaml")


def test_paper_values():
    """The bundled design holds the paper's Section 7 values (triangle sides are sqrt3 times
    the circumradii)."""
    d = load_design(CONFIGS / "paper.yaml")
    g, paper = d.geometry, reference("paper")["section_7"]
    for name, side in paper["triangle_sides_m"].items():
        assert math.isclose(getattr(g, name) * math.sqrt(3), side), name
    assert d.limits.theta_deg == tuple(paper["theta_limits_deg"])
    assert d.limits.r == tuple(paper["r_limits_m"])
    assert d.sweep.theta_step_deg == paper["theta_step_deg"]
    assert d.sweep.r_step == paper["r_step_m"]
    assert (g.d1, g.d2) == (0.6, 1.1) and d.mounting == "below"
    ll = load_design(CONFIGS / "long-links.yaml")
    assert (ll.geometry.d1, ll.geometry.d2) == (1.0, 1.0)


def _set(data: dict, path: str, value):
    *head, last = path.split(".")
    node = data
    for key in head:
        node = node[key]
    if value is _DELETE:
        del node[last]
    else:
        node[last] = value


_DELETE = object()

BAD = [
    ("geometry.d1", -0.6, "geometry.d1"),
    ("geometry.E1", 0.0, "geometry.E1"),
    ("geometry.e2", float("nan"), "geometry.e2"),
    ("geometry.d2", float("inf"), "geometry.d2"),
    ("geometry.d1", "long", "geometry.d1"),
    ("geometry.d2", _DELETE, "geometry.d2"),
    ("geometry.bogus", 1.0, "geometry.bogus"),
    ("limits.theta_deg", [125.0, 95.0], "limits.theta_deg"),
    ("limits.r", [1.5, 1.5], "limits.r"),
    ("limits.r", [-1.0, 1.5], "limits.r"),
    ("limits.theta_deg", [95.0, 200.0], "limits.theta_deg"),
    ("home.theta_deg", [110.0, 130.0, 110.0], "home.theta_deg.1"),
    ("home.r", [1.25, 1.25], "home.r"),
    ("mounting", "sideways", "mounting"),
    ("name", "", "name"),
    ("name", "../escape", "name"),
    ("sweep.theta_step_deg", 0.0, "sweep.theta_step_deg"),
    # Tilts out of (0, 90], a torsion that is negative or not finite (DESIGN.md s.7).
    ("capability", {"tilt_deg": [0.0]}, "capability.tilt_deg.0"),
    ("capability", {"tilt_deg": [5.0, 95.0]}, "capability.tilt_deg.1"),
    ("capability", {"tilt_deg": [float("nan")]}, "capability.tilt_deg.0"),
    ("capability", {"yaw_deg": -1.0}, "capability.yaw_deg"),
    ("capability", {"yaw_deg": float("inf")}, "capability.yaw_deg"),
]


@pytest.mark.parametrize(("path", "value", "field"), BAD)
def test_bad_field_is_named(path, value, field):
    data = _paper()
    _set(data, path, value)
    with pytest.raises(ConfigError) as err:
        parse_design(data, "test.yaml")
    assert err.value.field == field
    assert str(err.value).startswith(f"test.yaml: {field}: ")
    assert "\n" not in str(err.value)


def test_not_a_mapping_and_not_yaml(tmp_path: Path):
    f = tmp_path / "list.yaml"
    f.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_design(f)
    f.write_text("geometry: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_design(f)
    with pytest.raises(ConfigError, match="no such file"):
        load_design(tmp_path / "missing.yaml")
