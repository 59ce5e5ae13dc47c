"""The YAML design file: pydantic models, one per section, and the loader.

SI units throughout (metres, radians inside); angles appear in degrees only in fields whose
names end in ``_deg``. Every model forbids unknown fields, and every error names the file,
the dotted field path and what is wrong, in one line.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from wscli.errors import ConfigError, clip, cut

BUNDLED_CONFIG = "paper.yaml"
#: How a sweep finds the workspace (``wscli sweep --method``, :class:`wscli.pipeline.Settings`):
#: here, so that the command line checks the flag without importing the pipeline.
METHODS = ("both", "paper", "dense")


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
LEGS = 3


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} (got {clip(value)})")
    if not math.isfinite(value):
        raise ValueError("must be a finite number")
    return float(value)


def _per_leg_length(value: Any) -> float | tuple[float, float, float]:
    """One positive length for all three legs, or a list of three (legs 1, 2, 3)."""
    if isinstance(value, (list, tuple)):
        if len(value) != LEGS:
            raise ValueError(f"expected one number or a list of {LEGS} (legs 1, 2, 3), got "
                             f"{len(value)} values")
        out = []
        for j, v in enumerate(value):
            try:
                x = _number(v, "must be a number")
            except ValueError as exc:
                raise _FieldError(str(j), str(exc)) from None
            if not x > 0.0:
                raise _FieldError(str(j), "Input should be greater than 0")
            out.append(x)
        return tuple(out)
    x = _number(value, "must be a number or a list of three numbers")
    if not x > 0.0:
        raise ValueError("Input should be greater than 0")
    return x


def _pair(value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"expected [min, max] (got {clip(value)})")
    lo, hi = (_number(v, "must be a number") for v in value)
    return _ordered((lo, hi))


def _per_leg_range(value: Any):
    """One [min, max] pair for all three legs, or a list of three pairs (legs 1, 2, 3)."""
    if isinstance(value, (list, tuple)) and len(value) == LEGS and all(
            isinstance(v, (list, tuple)) for v in value):
        out = []
        for j, v in enumerate(value):
            try:
                out.append(_pair(v))
            except ValueError as exc:
                raise _FieldError(str(j), str(exc)) from None
        return tuple(out)
    if isinstance(value, (list, tuple)) and any(isinstance(v, (list, tuple)) for v in value):
        raise ValueError(f"expected one [min, max] pair or a list of {LEGS} pairs (legs 1, 2, "
                         f"3), got {len(value)}")
    return _pair(value)


def per_leg(value) -> list:
    """A per-leg field's value (as validated) for each of the three legs: a length or a
    [min, max] pair given once stands for all three."""
    return list(value) if isinstance(value, tuple) and len(value) == LEGS else [value] * LEGS


PerLegLength = Annotated[Any, AfterValidator(_per_leg_length)]
PerLegRange = Annotated[Any, AfterValidator(_per_leg_range)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class InnerBase(_Section):
    """The fixed pose of the inner base {n20} in the outer platform {n11}: a translation along
    the z axis of {n11} and a turn about it (paper Eq. 4b is the identity)."""

    offset_z: Finite = 0.0  # [m]
    twist_deg: Finite = 0.0  # in (-180, 180]

    @field_validator("twist_deg")
    @classmethod
    def _twist(cls, v: float) -> float:
        if not -180.0 < v <= 180.0:
            raise ValueError(f"must lie in (-180, 180], got {v}")
        return v


class Geometry(_Section):
    """Circumradii of the four platform triangles and the RRS link lengths [m] (Eq. 3a, 3b).

    d1 and d2 take one length or three (legs 1, 2, 3)."""

    E1: Length  # outer base {n10}
    e1: Length  # outer platform {n11}
    E2: Length  # inner base {n20}, fixed to {n11}
    e2: Length  # inner platform {n21}, the terminal (chair) frame
    d1: PerLegLength  # lower RRS link A_1j -> C_1j
    d2: PerLegLength  # upper RRS link C_1j -> B_1j
    inner_base: InnerBase | None = None  # None: the paper's, {n20} = {n11}


class Limits(_Section):
    """Actuator limits: theta_j1 (Eq. 14) in degrees, r_2j (Eq. 15) in metres; each one
    [min, max] pair or three (legs 1, 2, 3)."""

    theta_deg: PerLegRange
    r: PerLegRange

    @model_validator(mode="after")
    def _physical(self) -> Limits:
        three = isinstance(self.theta_deg[0], tuple)
        for j, (lo, hi) in enumerate(per_leg(self.theta_deg)):
            if lo <= 0.0 or hi >= 180.0:
                where = f"theta_deg.{j}" if three else "theta_deg"
                raise _FieldError(where, f"limits must lie inside (0, 180), got [{lo}, {hi}]")
        three = isinstance(self.r[0], tuple)
        for j, (lo, _) in enumerate(per_leg(self.r)):
            if lo <= 0.0:
                raise _FieldError(f"r.{j}" if three else "r",
                                  f"lengths must be positive, got min {lo}")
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
    # The samples grow as the inverse square of these: below the lower bounds the sampling
    # alone would take hours and gigabytes for nothing the voxel resolves.
    # Defaults: the sub-voxel surface reaches 0.4 % on both bundled designs at a 2 cm voxel
    # with these (benchmarks/sweep.py); 1.0 and 2.0 cost 2 to 3 times the pairs for 0.1 %.
    point_spacing_voxels: Annotated[Finite, Field(ge=0.25, le=4.0)] = 1.5
    pose_spacing_voxels: Annotated[Finite, Field(ge=0.5, le=8.0)] = 3.0
    # Random 6-D check of the shell; it runs in chunks, at most a billion (about 5 min).
    interior_samples: Annotated[int, Field(ge=0, le=1_000_000_000)] = 100_000
    point_cloud: Annotated[int, Field(ge=1)] = 200_000  # dense points written to PLY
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


Positive = Annotated[float, AfterValidator(_finite), Field(gt=0.0)]
NonNegative = Annotated[float, AfterValidator(_finite), Field(ge=0.0)]


class BodyMass(_Section):
    """One rigid body: its mass [kg] and the diagonal of its inertia about the mass centre in
    its body frame [kg m^2] (DESIGN.md s.9). Positive definite: every entry > 0."""

    mass: NonNegative
    inertia: tuple[Positive, Positive, Positive]


class Workload(_Section):
    """A wrench the environment applies to the chair at o2, in {n10}: force [N], torque [N m]."""

    force: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    torque: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)


class PeakAcceleration(_Section):
    """The acceleration spec of actuator sizing: any direction, worst case over directions."""

    linear: NonNegative = 0.5 * 9.81  # [m/s^2] (0.5 g)
    angular_deg: NonNegative = 100.0  # [deg/s^2]


class Dynamics(_Section):
    """Masses and inertias of the bodies (paper Section 8), gravity and the sizing spec."""

    outer_platform: BodyMass  # with the inner base; mass centre o1, frame {n11}
    chair: BodyMass  # the chair platform; mass centre o2, frame {n21}
    rrs_lower: BodyMass  # each RRS lower link; mass centre at its midpoint
    rrs_upper: BodyMass  # each RRS upper link; mass centre at its midpoint
    spr_cylinder: BodyMass  # each SPR cylinder; mass centre spr_cylinder_com from A_2j
    spr_piston: BodyMass  # each SPR piston; mass centre spr_piston_com back from B_2j
    spr_cylinder_com: NonNegative  # r_l2 [m]
    spr_piston_com: NonNegative  # r_u2 [m]
    gravity: NonNegative = 9.81  # [m/s^2], along -z of {n10}
    workload: Workload = Workload()  # on the chair for actuator sizing (wscli loads)
    peak_acceleration: PeakAcceleration = PeakAcceleration()
    # Orientation of the sizing maps, XYX angles (Eq. 3c); None: maps.euler_xyx_deg.
    loads_euler_xyx_deg: tuple[Finite, Finite, Finite] | None = None
    # Grid points per axis; None: maps.volume_resolution (the maps' 3-D grid, solved once).
    loads_resolution: Annotated[int, Field(ge=5, le=201)] | None = None


TiltDeg = Annotated[float, AfterValidator(_finite), Field(gt=0.0, le=90.0)]


class Orientation(_Section):
    """A chair orientation relative to home: roll, pitch, yaw (DESIGN.md s.7) [deg]."""

    rpy_deg: tuple[Finite, Finite, Finite]


class Capability(_Section):
    """What the chair can do at limited orientations (wscli.sweep.capability): the
    tilt-limited workspaces (tilt <= each of tilt_deg, any yaw), the dexterous ones (every
    orientation with tilt <= each of tilt_deg and torsion |sigma| <= yaw_deg) and the
    constant-orientation ones."""

    tilt_deg: Annotated[list[TiltDeg], Field(min_length=1, max_length=8)] = [5.0, 10.0, 20.0]
    yaw_deg: Annotated[float, AfterValidator(_finite), Field(ge=0.0, le=180.0)] = 10.0
    constant_orientation: Annotated[list[Orientation], Field(max_length=8)] = [
        Orientation(rpy_deg=(0.0, 0.0, 0.0)), Orientation(rpy_deg=(0.0, 10.0, 0.0))]
    # Node spacing of the least-tilt field [m] (None: twice the dense voxel) and the random
    # actuator sets that seed it (None: 2,000,000 at 4 cm nodes, as many per cell otherwise).
    node_spacing: Annotated[Finite, Field(gt=0.0)] | None = None
    seed_samples: Annotated[int, Field(ge=10_000, le=100_000_000)] | None = None


AngleDeg = Annotated[float, AfterValidator(_finite), Field(gt=0.0, le=180.0)]


class LinkRadius(_Section):
    """Radii of the link capsules [m] (DESIGN.md s.8); a body without one is a bare segment
    (radius 0)."""

    rrs_lower: NonNegative = 0.0
    rrs_upper: NonNegative = 0.0
    spr_cylinder: NonNegative = 0.0
    spr_piston: NonNegative = 0.0


class Chair(_Section):
    """The chair, fixed in {n21}: a box (its edge lengths and its centre) or a closed mesh
    (a path relative to the design file, in metres in {n21})."""

    size: tuple[Positive, Positive, Positive] | None = None
    offset: tuple[Finite, Finite, Finite] = (0.0, 0.0, 0.0)
    mesh: Annotated[str, Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _one_shape(self) -> Chair:
        if (self.size is None) == (self.mesh is None):
            raise _FieldError("size", "give either size (a box) or mesh, not both or neither")
        return self


class Constraints(_Section):
    """The real machine's joint stops and solid bodies (DESIGN.md s.8). Every field is
    optional; a design without the section is the ideal machine."""

    rrs_spherical_max_deg: AngleDeg | None = None
    spr_spherical_max_deg: AngleDeg | None = None
    elbow_deg: Range | None = None
    spr_revolute_deg: Range | None = None
    link_radius: LinkRadius | None = None
    # The solid parts of each SPR leg [m]: the cylinder from A_2j, the piston back from
    # B_2j. None: a cylinder half the leg's shortest length, and the shortest piston that
    # stays in the cylinder at full stroke (r max less the cylinder).
    cylinder_length: Positive | None = None
    piston_length: Positive | None = None
    chair: Chair | None = None
    min_clearance: NonNegative = 0.0
    floor_z: Finite | None = None

    @model_validator(mode="after")
    def _elbow_within_range(self) -> Constraints:
        if self.elbow_deg is not None and not (0.0 <= self.elbow_deg[0]
                                               and self.elbow_deg[1] <= 180.0):
            raise _FieldError("elbow_deg", "the elbow angle lies in [0, 180] deg")
        return self

    @property
    def checks_bodies(self) -> bool:
        """Interference is checked: some body has a size or the chair is given."""
        return self.link_radius is not None or self.chair is not None or \
            self.min_clearance > 0.0


class Design(_Section):
    """A whole design file."""

    name: Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]*$")]
    geometry: Geometry
    limits: Limits
    home: Home
    mounting: Literal["below", "above"] = "below"
    sweep: Sweep = Sweep()
    maps: Maps = Maps()
    dynamics: Dynamics | None = None  # None: no masses (kinematics only)
    capability: Capability = Capability()
    constraints: Constraints | None = None  # None: the ideal machine

    @model_validator(mode="after")
    def _home_within_limits(self) -> Design:
        for field, limits in (("theta_deg", self.limits.theta_deg), ("r", self.limits.r)):
            values = getattr(self.home, field)
            for j, (v, (lo, hi)) in enumerate(zip(values, per_leg(limits), strict=True)):
                if not lo <= v <= hi:
                    raise _FieldError(
                        f"home.{field}.{j}", f"{v} is outside limits.{field} [{lo}, {hi}]"
                    )
        return self

    def as_dict(self) -> dict:
        """The design as plain JSON data (report.json's ``config``); an inner base left at
        the paper's is not written, so a design file that does not name it reads as before."""
        out = self.model_dump(mode="json")
        if out["geometry"]["inner_base"] is None:
            del out["geometry"]["inner_base"]
        if out["dynamics"] is None:
            del out["dynamics"]
        if out["constraints"] is None:
            del out["constraints"]
        return out


class _FieldError(ValueError):
    """A cross-field error that knows its dotted path relative to the model raising it."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field
        self.message = message


def _first_error(exc: ValidationError) -> tuple[str, str]:
    err = exc.errors()[0]
    loc = [cut(str(p)) for p in err["loc"]]  # a key is input too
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
        message = f"{message} (got {clip(err.get('input'))})"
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
        text = read_file(path, "a design file")
    design = parse_design(read_yaml(text, source), source)
    return _with_chair_mesh(design, source, None if path is None else Path(path).parent)


def _with_chair_mesh(design: Design, source: str, folder: Path | None) -> Design:
    """A chair mesh path resolved against the design file's folder, and the file checked:
    it must exist, load as a triangle mesh and be watertight (a closed solid)."""
    c = design.constraints
    if c is None or c.chair is None or c.chair.mesh is None:
        return design
    field = "constraints.chair.mesh"
    path = Path(c.chair.mesh).expanduser()
    if not path.is_absolute() and folder is not None:
        path = folder / path
    if not path.is_file():
        raise ConfigError(source, field, f"no such file: {cut(str(path))}")
    try:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # noqa: BLE001 - any reader failure is the file's fault
        raise ConfigError(source, field, f"cannot be read as a mesh ({cut(str(exc))})") from None
    if not isinstance(mesh, trimesh.Trimesh) or not len(mesh.faces):
        raise ConfigError(source, field, f"{cut(str(path))} holds no triangle mesh")
    if not mesh.is_watertight:
        raise ConfigError(source, field, f"{cut(str(path))} is not watertight (a chair must be "
                                         f"a closed solid)")
    chair = c.chair.model_copy(update={"mesh": str(path.resolve())})
    return design.model_copy(update={"constraints": c.model_copy(update={"chair": chair})})


def read_file(path: str | Path, what: str) -> str:
    """The text of a YAML input file (``what`` names the kind in messages), at most
    MAX_FILE_BYTES; a ConfigError naming the file otherwise."""
    source = str(path)
    try:
        size = Path(path).stat().st_size
        if size > MAX_FILE_BYTES and Path(path).is_file():
            raise ConfigError(source, "(file)", f"is {size / 2**20:.1f} MiB; {what} is at "
                              f"most {MAX_FILE_BYTES // 2**20} MiB")
        return Path(path).read_text()
    except FileNotFoundError:
        raise ConfigError(source, "(file)", "no such file") from None
    except IsADirectoryError:
        raise ConfigError(source, "(file)", f"is a directory, not {what}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, "(file)", f"cannot be read: {exc}") from None


#: A design file is at most this long, and its YAML at most this many nodes once every alias
#: is expanded (a chain of aliases can otherwise stand for billions of values).
MAX_FILE_BYTES = 1 << 20
MAX_NODES = 100_000


def read_model(model, path: str | Path, what: str):
    """A YAML file validated by a pydantic ``model``: its errors as one ConfigError naming
    the file and the dotted field (``what``: "a trajectory file", say)."""
    source = str(path)
    data = read_yaml(read_file(path, what), source)
    if not isinstance(data, dict):
        raise ConfigError(source, "(top level)", f"{what} is a YAML mapping")
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        field, message = _first_error(exc)
        raise ConfigError(source, field, message) from None


def read_yaml(text: str, source: str):
    """Parse YAML safely (no tags that construct objects) and within bounds: the node graph
    is composed first, its size with every alias expanded counted (shared nodes once each,
    so that is quick), and only a document within MAX_NODES is constructed."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else "(file)"
        raise ConfigError(source, where, "not valid YAML") from None
    except RecursionError:
        raise ConfigError(source, "(file)", "nested too deeply") from None
    if node is None:
        return None
    if _expanded(node, {}) > MAX_NODES:
        raise ConfigError(source, "(file)", f"expands to more than {MAX_NODES:,} YAML values "
                          f"through aliases; a design file needs a few hundred")
    loader = yaml.SafeLoader("")
    try:
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        raise ConfigError(source, "(file)", f"not valid YAML ({exc.problem})") from None
    finally:
        loader.dispose()


def _expanded(node, seen: dict) -> int:
    """Nodes under ``node`` with every alias expanded (each shared node counted once per use,
    computed once), capped just above MAX_NODES."""
    key = id(node)
    if key in seen:
        return seen[key]
    seen[key] = MAX_NODES + 1  # a node reached again while being counted: a cycle
    total = 1
    if isinstance(node, yaml.SequenceNode):
        children = node.value
    elif isinstance(node, yaml.MappingNode):
        children = [n for pair in node.value for n in pair]
    else:
        children = []
    for child in children:
        total += _expanded(child, seen)
        if total > MAX_NODES:
            break
    seen[key] = min(total, MAX_NODES + 1)
    return seen[key]
