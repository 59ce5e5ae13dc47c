"""The YAML design file: pydantic models, one per section, and the loader.

SI units throughout (metres, radians inside); angles appear in degrees only in fields whose
names end in ``_deg``. Every model forbids unknown fields, and every error names the file,
the dotted field path and what is wrong, in one line.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from wscli.errors import ConfigError

BUNDLED_CONFIG = "paper.yaml"


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    return value


Finite = Annotated[float, AfterValidator(_finite)]
Length = Annotated[float, AfterValidator(_finite), Field(gt=0.0)]


def _ordered(pair: tuple[float, float]) -> tuple[float, float]:
    if not pair[0] < pair[1]:
        raise ValueError(f"min must be less than max, got [{pair[0]}, {pair[1]}]")
    return pair


Range = Annotated[tuple[Finite, Finite], AfterValidator(_ordered)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Geometry(_Section):
    """Circumradii of the four platform triangles and the RRS link lengths [m] (Eq. 3a, 3b)."""

    E1: Length  # outer base {n10}
    e1: Length  # outer platform {n11}
    E2: Length  # inner base {n20}, fixed to {n11}
    e2: Length  # inner platform {n21}, the terminal (chair) frame
    d1: Length  # lower RRS link A_1j -> C_1j
    d2: Length  # upper RRS link C_1j -> B_1j


class Limits(_Section):
    """Actuator limits: theta_j1 (Eq. 14) in degrees, r_2j (Eq. 15) in metres."""

    theta_deg: Range
    r: Range

    @model_validator(mode="after")
    def _physical(self) -> Limits:
        lo, hi = self.theta_deg
        if lo <= 0.0 or hi >= 180.0:
            raise _FieldError("theta_deg", f"limits must lie inside (0, 180), got [{lo}, {hi}]")
        if self.r[0] <= 0.0:
            raise _FieldError("r", f"lengths must be positive, got min {self.r[0]}")
        return self


class Home(_Section):
    """Home actuator values; the home branch is the assembly mode connected to this pose."""

    theta_deg: tuple[Finite, Finite, Finite]
    r: tuple[Finite, Finite, Finite]


class Sweep(_Section):
    """How ``wscli sweep`` samples: the paper's steps (Section 7) and the dense workspace."""

    theta_step_deg: Annotated[Finite, Field(gt=0.0)] = 5.0  # paper procedure
    r_step: Annotated[Finite, Field(gt=0.0)] = 0.05  # paper procedure [m]
    voxel: Annotated[Finite, Field(gt=0.0)] = 0.02  # dense voxel edge h [m]
    # Boundary sampling of the dense method, in voxels (see wscli.sweep.reachable.Density).
    point_spacing_voxels: Annotated[Finite, Field(gt=0.0, le=4.0)] = 1.0
    pose_spacing_voxels: Annotated[Finite, Field(gt=0.0, le=8.0)] = 2.0
    interior_samples: Annotated[int, Field(ge=0)] = 100_000  # random 6-D check of the shell
    point_cloud: Annotated[int, Field(ge=0)] = 200_000  # dense points written to PLY
    seed: Annotated[int, Field(ge=0)] = 0


class Maps(_Section):
    """Singularity maps of ``wscli sweep`` (see wscli.analysis.maps)."""

    # Terminal orientation of the task-space maps, XYX angles (Eq. 3c). Not the level chair:
    # on designs with E2 = e1 it reaches only the z axis (no area to map).
    euler_xyx_deg: tuple[Finite, Finite, Finite] = (0.0, 10.0, 0.0)
    # Length L that makes the Jacobian dimensionless (omega L is a speed) [m]; None: e2.
    characteristic_length: Annotated[Finite, Field(gt=0.0)] | None = None
    resolution: Annotated[int, Field(ge=9, le=401)] = 61  # points per axis of each slice
    heights: Annotated[int, Field(ge=1, le=12)] = 5  # horizontal slices
    volume_resolution: Annotated[int, Field(ge=5, le=101)] = 25  # 3-D grid, global index
    actuator_resolution: Annotated[int, Field(ge=9, le=401)] = 121  # theta_1 x theta_2 grid
    actuator_slices: Annotated[int, Field(ge=1, le=9)] = 3  # theta_3 values


class Design(_Section):
    """A whole design file."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")]
    geometry: Geometry
    limits: Limits
    home: Home
    mounting: Literal["below", "above"] = "below"
    sweep: Sweep = Sweep()
    maps: Maps = Maps()

    @model_validator(mode="after")
    def _home_within_limits(self) -> Design:
        for field, lo_hi in (("theta_deg", self.limits.theta_deg), ("r", self.limits.r)):
            lo, hi = lo_hi
            values = getattr(self.home, field)
            for j, v in enumerate(values):
                if not lo <= v <= hi:
                    raise _FieldError(
                        f"home.{field}.{j}", f"{v} is outside limits.{field} [{lo}, {hi}]"
                    )
        return self


class _FieldError(ValueError):
    """A cross-field error that knows its dotted path relative to the model raising it."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field
        self.message = message


def _first_error(exc: ValidationError) -> tuple[str, str]:
    err = exc.errors()[0]
    loc = [str(p) for p in err["loc"]]
    ctx_error = err.get("ctx", {}).get("error")
    if isinstance(ctx_error, _FieldError):
        return ".".join([*loc, ctx_error.field]), ctx_error.message
    field = ".".join(loc) or "(top level)"
    kind = err["type"]
    if kind in ("missing", "too_long") and err["loc"] and isinstance(err["loc"][-1], int):
        return ".".join(loc[:-1]), "wrong number of values"
    if kind == "too_long":
        return field, "wrong number of values"
    if kind == "missing":
        return field, "missing required field"
    if kind == "extra_forbidden":
        return field, "unknown field"
    message = err["msg"]
    for prefix in ("Value error, ", "Assertion failed, "):
        message = message.removeprefix(prefix)
    if kind in ("float_parsing", "float_type", "tuple_type", "string_type", "literal_error"):
        message = f"{message} (got {err.get('input')!r})"
    return field, message


def parse_design(data: object, source: str) -> Design:
    """Validate an already-parsed YAML document."""
    if not isinstance(data, dict):
        raise ConfigError(source, "(top level)", "the file must be a YAML mapping of sections")
    try:
        return Design.model_validate(data)
    except ValidationError as exc:
        field, message = _first_error(exc)
        raise ConfigError(source, field, message) from None


def load_design(path: str | Path | None = None) -> Design:
    """Read and validate a design file; ``None`` loads the bundled paper design."""
    if path is None:
        source = f"<bundled {BUNDLED_CONFIG}>"
        text = resources.files("wscli.data").joinpath(BUNDLED_CONFIG).read_text()
    else:
        source = str(path)
        try:
            text = Path(path).read_text()
        except FileNotFoundError:
            raise ConfigError(source, "(file)", "no such file") from None
        except IsADirectoryError:
            raise ConfigError(source, "(file)", "is a directory, not a design file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(source, "(file)", f"cannot be read: {exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        raise ConfigError(source, where, "not valid YAML") from None
    return parse_design(data, source)
