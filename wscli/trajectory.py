"""Trajectory files of ``wscli motion``: the terminal pose, twist and acceleration in time.

A trajectory file has ``duration`` and ``step`` [s] and exactly one of three forms:

* ``constant_acceleration`` (paper Section 8): ``start`` (``position`` [m] and
  ``euler_xyx_deg``, Eq. 3c), ``velocity`` (``linear`` [m/s], ``euler_xyx_deg`` [deg/s]; default
  rest) and ``acceleration`` (``linear`` [m/s^2], ``euler_xyx_deg`` [deg/s^2]): every one of the
  six coordinates moves at its own constant acceleration.
* ``sinusoids``: per DOF of DESIGN.md s.7 (surge, sway, heave [m]; roll, pitch, yaw [deg]) an
  amplitude, a frequency [Hz] and a phase [deg], x(t) = A sin(2 pi f t + phase), about a
  ``neutral`` pose (offset [m] and rpy_deg from home; default home itself).
* ``csv``: a file of ``t, x, y, z, roll_deg, pitch_deg, yaw_deg`` (or ``roll, pitch, yaw`` in
  radians): o2 in {n10} and the rotation from home. Each column is fitted by a not-a-knot
  cubic spline (scipy CubicSpline) through its samples, angles unwrapped first; the spline and
  its first two derivatives give the pose, rates and accelerations at the tool's steps.

An optional ``workload`` (``force`` [N], ``torque`` [N m], in {n10}, on the chair at o2) is
constant along the path (default none).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from wscli.config import (
    MAX_FILE_BYTES,
    Finite,
    Workload,
    _Section,
    read_model,
)
from wscli.errors import ConfigError, clip
from wscli.rotations import euler_motion

#: At most this many steps (duration / step + 1): a trajectory's arrays stay near 100 MB.
MAX_STEPS = 200_000
Vector = tuple[Finite, Finite, Finite]
DOFS = ("surge", "sway", "heave", "roll", "pitch", "yaw")


class PoseXYX(_Section):
    position: Vector
    euler_xyx_deg: Vector = (0.0, 0.0, 0.0)


class RatesXYX(_Section):
    linear: Vector = (0.0, 0.0, 0.0)
    euler_xyx_deg: Vector = (0.0, 0.0, 0.0)


class ConstantAcceleration(_Section):
    start: PoseXYX
    velocity: RatesXYX = RatesXYX()
    acceleration: RatesXYX = RatesXYX()


class Translation(_Section):
    amplitude: Finite = 0.0  # [m]
    frequency: Annotated[Finite, Field(ge=0.0)] = 0.0  # [Hz]
    phase_deg: Finite = 0.0


class Turn(_Section):
    amplitude_deg: Finite = 0.0
    frequency: Annotated[Finite, Field(ge=0.0)] = 0.0  # [Hz]
    phase_deg: Finite = 0.0


class Neutral(_Section):
    offset: Vector = (0.0, 0.0, 0.0)  # from the home position [m]
    rpy_deg: Vector = (0.0, 0.0, 0.0)  # roll, pitch, yaw from the home orientation


class Sinusoids(_Section):
    neutral: Neutral = Neutral()
    surge: Translation = Translation()
    sway: Translation = Translation()
    heave: Translation = Translation()
    roll: Turn = Turn()
    pitch: Turn = Turn()
    yaw: Turn = Turn()


class CsvForm(_Section):
    file: Annotated[str, Field(min_length=1)]  # relative to the trajectory file


class TrajectoryFile(_Section):
    duration: Annotated[Finite, Field(gt=0.0)]
    step: Annotated[Finite, Field(gt=0.0)]
    constant_acceleration: ConstantAcceleration | None = None
    sinusoids: Sinusoids | None = None
    csv: CsvForm | None = None
    workload: Workload = Workload()

    @model_validator(mode="after")
    def _one_form(self) -> TrajectoryFile:
        forms = [f for f in FORMS if getattr(self, f) is not None]
        if not forms:
            raise ValueError(f"no form: give one of {', '.join(FORMS)}")
        if len(forms) > 1:
            raise ValueError(f"give one form, got {' and '.join(forms)}")
        if self.step > self.duration:
            raise ValueError(f"step {self.step} s is longer than duration {self.duration} s")
        steps = math.floor(self.duration / self.step + 1e-9) + 1
        if steps > MAX_STEPS:
            raise ValueError(f"duration / step gives {steps:,} steps; at most {MAX_STEPS:,}")
        return self

    @property
    def form(self) -> str:
        return next(f for f in FORMS if getattr(self, f) is not None)


FORMS = ("constant_acceleration", "sinusoids", "csv")


@dataclass(frozen=True)
class Trajectory:
    """The terminal motion at K steps, every vector in {n10}.

    t (K,) [s]; o2 (K, 3) [m]; R (K, 3, 3); twist (K, 6) = (v_o2, omega_2); acceleration
    (K, 6) = (a_o2, epsilon_2); workload (6,) = (F_o2, T_o2); form and source name them.
    """

    t: np.ndarray
    o2: np.ndarray
    R: np.ndarray
    twist: np.ndarray
    acceleration: np.ndarray
    workload: np.ndarray
    form: str
    source: str
    start_field: str  # the field a start pose that cannot be reached is blamed on


def load_trajectory(path: str | Path, home_o2: np.ndarray, home_R: np.ndarray) -> Trajectory:
    """Read, validate and sample a trajectory file. home_o2 (3,), home_R (3, 3): the design's
    home pose (sinusoids and CSV rotations are relative to it)."""
    source = str(path)
    path = Path(path)
    spec = read_model(TrajectoryFile, path, "a trajectory file")
    K = math.floor(spec.duration / spec.step + 1e-9) + 1
    t = np.arange(K) * spec.step
    w = np.concatenate([spec.workload.force, spec.workload.torque]).astype(float)
    form = spec.form
    if form == "constant_acceleration":
        o2, R, tw, acc = _constant(spec.constant_acceleration, t)
        start = "constant_acceleration.start"
    elif form == "sinusoids":
        o2, R, tw, acc = _sinusoids(spec.sinusoids, t, home_o2, home_R)
        start = "sinusoids.neutral"
    else:
        csv_path = (path.parent / spec.csv.file)
        o2, R, tw, acc, t = _from_csv(csv_path, source, t, home_R)
        start = "csv.file (its first row)"
    return Trajectory(t, o2, R, tw, acc, w, form, source, start)


def _constant(c: ConstantAcceleration, t: np.ndarray):
    """Each of X, Y, Z and the XYX angles at constant acceleration (paper Section 8)."""
    tt = t[:, None]
    p0, v0, a = (np.array(x, dtype=float) for x in
                 (c.start.position, c.velocity.linear, c.acceleration.linear))
    e0, ed, edd = (np.deg2rad(np.array(x, dtype=float)) for x in
                   (c.start.euler_xyx_deg, c.velocity.euler_xyx_deg,
                    c.acceleration.euler_xyx_deg))
    o2 = p0 + v0 * tt + 0.5 * a * tt ** 2
    v = v0 + a * tt
    angles = e0 + ed * tt + 0.5 * edd * tt ** 2
    R, omega, eps = euler_motion("xyx", angles, ed + edd * tt, np.broadcast_to(edd, angles.shape))
    return (o2, R, np.concatenate([v, omega], axis=1),
            np.concatenate([np.broadcast_to(a, v.shape), eps], axis=1))


def _rpy_motion(rpy, rpy_d, rpy_dd, home_R):
    """R = Rz(yaw) Ry(pitch) Rx(roll) @ R_home (DESIGN.md s.7) and its rates. (K, 3) each."""
    R, omega, eps = euler_motion("zyx", rpy[:, ::-1], rpy_d[:, ::-1], rpy_dd[:, ::-1])
    return R @ home_R, omega, eps


def _sinusoids(s: Sinusoids, t: np.ndarray, home_o2, home_R):
    amp = np.array([s.surge.amplitude, s.sway.amplitude, s.heave.amplitude,
                    *np.deg2rad([s.roll.amplitude_deg, s.pitch.amplitude_deg,
                                 s.yaw.amplitude_deg])])
    freq = np.array([getattr(s, d).frequency for d in DOFS]) * 2.0 * np.pi
    phase = np.deg2rad([getattr(s, d).phase_deg for d in DOFS])
    arg = freq * t[:, None] + phase
    x = amp * np.sin(arg)
    xd = amp * freq * np.cos(arg)
    xdd = -amp * freq ** 2 * np.sin(arg)
    centre = np.concatenate([np.asarray(home_o2, float) + np.array(s.neutral.offset),
                             np.deg2rad(s.neutral.rpy_deg)])
    x = x + centre
    R, omega, eps = _rpy_motion(x[:, 3:], xd[:, 3:], xdd[:, 3:], home_R)
    return (x[:, :3], R, np.concatenate([xd[:, :3], omega], axis=1),
            np.concatenate([xdd[:, :3], eps], axis=1))


CSV_COLUMNS = ("t", "x", "y", "z")


def _from_csv(path: Path, source: str, t: np.ndarray, home_R):
    from scipy.interpolate import CubicSpline

    field = "csv.file"
    try:
        if path.stat().st_size > 64 * MAX_FILE_BYTES:
            raise ConfigError(source, field, f"{path} is over {64 * MAX_FILE_BYTES // 2**20} MiB")
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise ConfigError(source, field, f"no such file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(source, field, f"{path} cannot be read: {exc}") from None
    if not rows:
        raise ConfigError(source, field, f"{path} is empty")
    header = [h.strip() for h in rows[0]]
    degrees = header == [*CSV_COLUMNS, "roll_deg", "pitch_deg", "yaw_deg"]
    if not degrees and header != [*CSV_COLUMNS, "roll", "pitch", "yaw"]:
        raise ConfigError(source, field, f"{path}: columns must be t,x,y,z,roll_deg,pitch_deg,"
                          f"yaw_deg (or roll,pitch,yaw in radians), got {clip(','.join(header))}")
    try:
        data = np.array([[float(v) for v in row] for row in rows[1:] if row], dtype=float)
    except ValueError:
        raise ConfigError(source, field, f"{path}: every value must be a number") from None
    if data.ndim != 2 or data.shape[1] != 7:
        raise ConfigError(source, field, f"{path}: every row needs 7 values")
    if len(data) < 4:
        raise ConfigError(source, field, f"{path}: needs at least 4 rows for the spline, got "
                          f"{len(data)}")
    if not np.isfinite(data).all():
        raise ConfigError(source, field, f"{path}: every value must be finite")
    ts = data[:, 0]
    bad = np.flatnonzero(np.diff(ts) <= 0.0)
    if bad.size:
        raise ConfigError(source, field, f"{path}: time must increase, but row {bad[0] + 3} "
                          f"has t = {ts[bad[0] + 1]:g} after {ts[bad[0]]:g}")
    span = ts[-1] - ts[0]
    if t[-1] > span + 1e-9:
        raise ConfigError(source, "duration", f"{t[-1]:g} s is longer than the CSV's "
                          f"{span:g} s")
    angles = data[:, 4:]
    if degrees:
        angles = np.deg2rad(angles)
    values = np.concatenate([data[:, 1:4], np.unwrap(angles, axis=0)], axis=1)
    spline = CubicSpline(ts, values, axis=0, bc_type="not-a-knot")
    tt = ts[0] + t
    x, xd, xdd = spline(tt), spline(tt, 1), spline(tt, 2)
    R, omega, eps = _rpy_motion(x[:, 3:], xd[:, 3:], xdd[:, 3:], home_R)
    return (x[:, :3], R, np.concatenate([xd[:, :3], omega], axis=1),
            np.concatenate([xdd[:, :3], eps], axis=1), tt)
