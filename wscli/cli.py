"""The ``wscli`` command line: parses, calls and prints; the work lives in the modules.

Exit codes: 0 success, 1 no result (a pose that does not assemble or is unreachable, a
numerical failure), 2 bad input (config file or command-line value).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer

from wscli import __version__
from wscli.config import METHODS, load_design
from wscli.errors import (
    EXIT_INTERRUPTED,
    EXIT_NO_RESULT,
    ConfigError,
    UsageError,
    WscliError,
    clip,
)
from wscli.report import dofs_line, per_leg, vector
from wscli.tolerances import TOL

if TYPE_CHECKING:  # the kinematics (and numba) load only in the commands that need them
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import Simulator

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Workspace analysis of the (3-RRS)+(3-SPR) serial-parallel motion simulator.\n\n"
    "Example: wscli check configs/paper.yaml",
)

ConfigArg = Annotated[
    Path | None,
    typer.Argument(help="Design file (YAML). Default: the bundled paper design.",
                   show_default=False),
]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print one JSON object and nothing else.")]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"wscli {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Show the version and exit.")] = False,
) -> None:
    """Workspace analysis of the (3-RRS)+(3-SPR) serial-parallel motion simulator."""


class _Sigint:
    """Ctrl-C as KeyboardInterrupt (as Python's default handler), and a note that it came.
    Some libraries swallow or wrap a KeyboardInterrupt that lands inside their imports and
    fail later in other ways; a failure after a Ctrl-C is reported as the interrupt, and a
    run that saw one writes no result."""

    seen = False

    @classmethod
    def handler(cls, signum, frame):
        cls.seen = True
        raise KeyboardInterrupt

    @classmethod
    @contextlib.contextmanager
    def installed(cls):
        cls.seen = False
        try:
            previous = signal.signal(signal.SIGINT, cls.handler)
        except ValueError:  # not the main thread (a test runner's worker): keep the default
            yield
            return
        try:
            yield
        finally:
            signal.signal(signal.SIGINT, previous)


def _interrupted() -> None:
    typer.echo("error: interrupted (a result folder is replaced only once a run has written "
               "all of it)", err=True)
    raise typer.Exit(EXIT_INTERRUPTED) from None


def _caused_by_interrupt(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt lies behind an exception: Python wraps one raised while a
    class is being built (a Ctrl-C during an import) in a RuntimeError, for instance."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _guarded(command):
    """Turn wscli errors into one line on stderr and an exit code; no traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        with _Sigint.installed():
            return _run(command, args, kwargs)

    return wrapper


def _run(command, args, kwargs):
    """One command with wscli's errors turned into a line and an exit code."""
    try:
        out = command(*args, **kwargs)
        if _Sigint.seen:  # the Ctrl-C landed where Python only prints it (a finalizer run
            _interrupted()  # by an import, say) and the command went on: still interrupted
        return out
    except WscliError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(exc.exit_code) from None
    except KeyboardInterrupt:
        _interrupted()
    except (typer.Exit, typer.Abort):
        raise
    except BrokenPipeError:  # the reader (say, head) stopped reading: not a failure
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise typer.Exit(0) from None
    except Exception as exc:  # an unexpected failure: still one line unless debugging
        if _Sigint.seen or _caused_by_interrupt(exc):
            _interrupted()
        if os.environ.get("WSCLI_DEBUG"):
            raise
        typer.echo(f"error: internal failure: {type(exc).__name__}: {exc} "
                   "(set WSCLI_DEBUG=1 for a traceback)", err=True)
        raise typer.Exit(EXIT_NO_RESULT) from None


def _source(config: Path | None) -> str:
    """How error messages name the design file."""
    return str(config) if config else "<bundled paper.yaml>"


def _simulator(config: Path | None, design=None) -> Simulator:
    """The design's simulator (``design``: the file already read, else it is read here)."""
    from wscli.geometry import Machine
    from wscli.kinematics.branch import HomeNotAssembled
    from wscli.kinematics.simulator import Simulator

    design = design if design is not None else load_design(config)
    try:
        sim = Simulator(Machine.from_design(design))
    except HomeNotAssembled as exc:
        raise ConfigError(_source(config), "home", f"does not assemble: {exc}") from None
    # The constraints, a home that violates one refused here too.
    sim.hardware = _hardware(config, design, sim)
    return sim


def _hardware(config: Path | None, design, sim: Simulator):
    """The design's constraints (None for the ideal machine), home checked against them."""
    if design.constraints is None:
        return None
    from wscli.analysis.constrained import HomeViolates, check_home
    from wscli.kinematics import constraints

    hw = constraints.from_design(design, sim)
    try:
        check_home(hw, sim)
    except HomeViolates as exc:
        raise ConfigError(_source(config), exc.field, str(exc)) from None
    return hw


def _numbers(text: str, option: str, count: int = 3) -> np.ndarray:
    parts = [p.strip() for p in text.split(",")]
    try:
        values = np.array([float(p) for p in parts])
    except ValueError:
        raise UsageError(f"{option}: expected {count} comma-separated numbers, got {clip(text)}"
                         ) from None
    if len(values) != count:
        raise UsageError(f"{option}: expected {count} comma-separated numbers, got {len(values)}")
    if not np.all(np.isfinite(values)):
        raise UsageError(f"{option}: values must be finite, got {clip(text)}")
    return values


def _within(values: np.ndarray, lo, hi, option: str, scale: float = 1.0) -> None:
    """lo, hi : (3,) limits of legs 1, 2, 3."""
    for j, (v, a, b) in enumerate(zip(values, lo, hi, strict=True)):
        if not a - TOL.limit_slack <= v <= b + TOL.limit_slack:
            raise UsageError(f"{option}: value {j + 1} = {v * scale:g} is outside the actuator "
                             f"limits [{a * scale:g}, {b * scale:g}]")


def _ranges(lo, hi) -> str:
    """[lo, hi], or one range per leg where they differ."""
    pairs = [f"[{a:g}, {b:g}]" for a, b in zip(lo, hi, strict=True)]
    return pairs[0] if len(set(pairs)) == 1 else " / ".join(pairs) + " (legs 1/2/3)"


def _emit_json(obj: dict) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")


@app.command()
@_guarded
def check(config: ConfigArg = None) -> None:
    """Validate a design and print its summary and home pose.

    Example: wscli check configs/long-links.yaml
    """
    design = load_design(config)
    sim = _simulator(config, design)  # the design is read and checked before the kinematics load
    from wscli.kinematics.dofs import dofs
    from wscli.rotations import euler_xyx_from_matrix

    m, home = sim.machine, sim.home
    deg = np.rad2deg
    typer.echo(f"design {m.name}: valid")
    typer.echo(f"  base E1 = {m.E1:.6f} m   outer platform e1 = {m.e1:.6f} m   "
               f"inner base E2 = {m.E2:.6f} m   inner platform e2 = {m.e2:.6f} m")
    typer.echo(f"  RRS links d1 = {per_leg(m.d1, '.6f')} m, d2 = {per_leg(m.d2, '.6f')} m   "
               f"inner mechanism mounted {m.mounting} the outer platform")
    if not m.inner_base_is_identity:
        typer.echo(f"  inner base {{n20}} in {{n11}}: offset z = {m.inner_offset:+.6f} m, "
                   f"twist {deg(m.inner_twist):+.6g} deg")
    (tlo, thi), (rlo, rhi) = m.theta_limits, m.r_limits
    typer.echo(f"  limits theta {_ranges(deg(tlo), deg(thi))} deg, r {_ranges(rlo, rhi)} m")
    typer.echo(f"  home actuators theta = {vector(deg(m.home_theta))} deg, "
               f"r = {vector(m.home_r)} m")
    typer.echo("home pose (XYX Euler angles in degrees):")
    typer.echo(f"  outer platform o1 = {vector(home.outer.o[0])} m   "
               f"angles {vector(deg(euler_xyx_from_matrix(home.outer.R[0])))}")
    typer.echo(f"  inner platform in {{n20}} = {vector(home.inner.o[0])} m   "
               f"angles {vector(deg(euler_xyx_from_matrix(home.inner.R[0])))}")
    typer.echo(f"  terminal o2 = {vector(home.o2[0])} m   "
               f"angles {vector(deg(euler_xyx_from_matrix(home.R[0])))}")
    typer.echo(f"  share of the branch atlas's nodes on the home branch: outer "
               f"{sim.outer_atlas.node_fraction:.1%}, inner "
               f"{sim.inner_atlas.node_fraction:.1%}")
    length = design.maps.characteristic_length or m.e2  # as the maps'
    typer.echo(f"  motions at home, to first order: {dofs_line(dofs(sim, m.home, length))}")


@app.command()
@_guarded
def fk(
    config: ConfigArg = None,
    theta_deg: Annotated[str, typer.Option("--theta-deg", help="T1,T2,T3 actuated angles [deg]")]
    = ...,
    r: Annotated[str, typer.Option("--r", help="R1,R2,R3 inner leg lengths [m]")] = ...,
    as_json: JsonOpt = False,
) -> None:
    """Forward kinematics on the home branch: terminal pose from the six actuators.

    Example: wscli fk configs/paper.yaml --theta-deg 100,110,120 --r 1.1,1.2,1.3 --json
    """
    from wscli.rotations import euler_xyx_from_matrix, rpy_from_matrix

    theta = np.deg2rad(_numbers(theta_deg, "--theta-deg"))
    lengths = _numbers(r, "--r")
    sim = _simulator(config)
    m = sim.machine
    _within(theta, *m.theta_limits, "--theta-deg", scale=180.0 / np.pi)
    _within(lengths, *m.r_limits, "--r")
    q = np.concatenate([theta, lengths])
    res = sim.fk(q[None])
    ok = bool(res.assembled[0])
    hw = sim.hardware
    reason = None
    if not ok:
        which = [name for name, p in (("outer 3-RRS", res.outer), ("inner 3-SPR", res.inner))
                 if not p.assembled[0]]
        reason = f"does not assemble on the home branch ({' and '.join(which)})"
    if as_json:
        def lst(x):
            return np.asarray(x).tolist() if ok else None

        out = {"assembled": ok, "o1": lst(res.outer.o[0]), "R1": lst(res.outer.R[0]),
               "o2": lst(res.o2[0]), "R": lst(res.R[0]),
               "euler_xyx_deg": lst(np.rad2deg(euler_xyx_from_matrix(res.R[0]))),
               "euler_rpy_deg": lst(np.rad2deg(rpy_from_matrix(res.R[0])))}
        if hw is not None and ok:
            out["constraints"] = _pose_constraints(hw, m, q, res.outer.o[0], res.outer.R[0],
                                                   res.o2[0], res.R[0])
        if reason:
            out["reason"] = reason
        _emit_json(out)
    elif ok:
        typer.echo(f"terminal o2 = {vector(res.o2[0])} m")
        typer.echo(f"terminal XYX angles = {vector(np.rad2deg(euler_xyx_from_matrix(res.R[0])))}"
                   " deg")
        typer.echo(f"terminal roll, pitch, yaw = "
                   f"{vector(np.rad2deg(rpy_from_matrix(res.R[0])))} deg")
        typer.echo(f"outer platform o1 = {vector(res.outer.o[0])} m")
        typer.echo(f"largest joint-constraint residual: "
                   f"{max(res.outer.residual[0], res.inner.residual[0]):.1e} m")
        if hw is not None:
            typer.echo(_constraints_line(_pose_constraints(
                hw, m, q, res.outer.o[0], res.outer.R[0], res.o2[0], res.R[0])))
    else:
        typer.echo(f"error: {reason}", err=True)
    if not ok:
        raise typer.Exit(EXIT_NO_RESULT)


@app.command()
@_guarded
def ik(
    config: ConfigArg = None,
    position: Annotated[str, typer.Option("--position", help="X,Y,Z of o2 in {n10} [m]")] = ...,
    euler_xyx_deg: Annotated[str | None, typer.Option(
        "--euler-xyx-deg", help="A,B,L XYX Euler angles [deg]", show_default=False)] = None,
    euler_rpy_deg: Annotated[str | None, typer.Option(
        "--euler-rpy-deg", help="ROLL,PITCH,YAW about the base axes [deg] (R = Rz Ry Rx)",
        show_default=False)] = None,
    as_json: JsonOpt = False,
) -> None:
    """Inverse kinematics: every actuator set that reaches a terminal pose, home branch first.

    The orientation is given by one of --euler-xyx-deg and --euler-rpy-deg. Where a continuum
    of actuator sets reaches the pose (a level chair), the set of it farthest inside the
    limits is listed. Exit code 1 when no solution is on the home branch within the limits.
    Example: wscli ik --position -0.19,0.16,0.45 --euler-xyx-deg 5.8,10.2,2.6
    """
    from wscli.rotations import matrix_from_euler_xyx, matrix_from_rpy

    o2 = _numbers(position, "--position")
    if (euler_xyx_deg is None) == (euler_rpy_deg is None):
        raise UsageError("give the orientation by exactly one of --euler-xyx-deg and "
                         "--euler-rpy-deg")
    if euler_xyx_deg is not None:
        R = matrix_from_euler_xyx(np.deg2rad(_numbers(euler_xyx_deg, "--euler-xyx-deg")))
    else:
        R = matrix_from_rpy(np.deg2rad(_numbers(euler_rpy_deg, "--euler-rpy-deg")))
    sim = _simulator(config)
    from wscli.kinematics.ik import IKContinuum, solve_ik

    m = sim.machine
    reason = note = None
    try:
        sols = solve_ik(sim, o2, R)
    except IKContinuum as exc:
        sols, note = exc.solutions, str(exc)
    usable = [s for s in sols if s.home_branch and s.within_limits]
    if note and usable:
        note += "; listed: the actuator sets of it farthest inside the limits"
    elif note:
        reason, note = (note + "; the points of it found lie outside the limits or off the home "
                        "branch (a continuum is only sampled: others of it may not)"), None
    if reason is None and not sols:
        reason = "no solution: no set of leg positions reaches this pose"
    elif reason is None and not usable:
        reason = "no solution on the home branch within the actuator limits"
        worst = _nearest_violation(m, sols[0])
        if worst:
            reason += f" (nearest: {worst})"
    hw = sim.hardware
    checks = [None if hw is None else _pose_constraints(hw, m, s.q, s.o1, s.R1, o2, R)
              for s in sols]
    if as_json:
        out = {"solutions": [
            {"theta_deg": np.rad2deg(s.theta).tolist(), "r": s.r.tolist(),
             "within_limits": s.within_limits, "home_branch": s.home_branch,
             "o1": s.o1.tolist(), "R1": s.R1.tolist(),
             **({} if c is None else {"constraints": c})}
            for s, c in zip(sols, checks, strict=True)]}
        if note:
            out["continuum"] = True
            out["note"] = note
        if reason:
            out["reason"] = reason
        _emit_json(out)
    else:
        if reason:
            typer.echo(f"error: {reason}", err=True)
        if note:
            typer.echo(f"note: {note}")
        for k, s in enumerate(sols):
            flags = ", ".join(f for f, on in (("home branch", s.home_branch),
                                              ("within limits", s.within_limits)) if on)
            typer.echo(f"solution {k + 1}: theta = {vector(np.rad2deg(s.theta))} deg, "
                       f"r = {vector(s.r)} m" + (f"  [{flags}]" if flags else ""))
            if checks[k] is not None:
                typer.echo("  " + _constraints_line(checks[k]))
    if reason:
        raise typer.Exit(EXIT_NO_RESULT)


def _pose_constraints(hw, m, q, o1, R1, o2, R) -> dict:
    from wscli.kinematics.constraints import pose_report

    return pose_report(hw, m, q, o1, R1, o2, R)


def _constraints_line(c: dict) -> str:
    clear = ("" if c["min_clearance_m"] is None
             else f"; least clearance {c['min_clearance_m'] * 1000:.1f} mm")
    if c["ok"]:
        return f"constraints: all hold{clear}"
    return f"constraints: violated: {', '.join(c['violated'])}{clear}"


def _nearest_violation(m: Machine, s) -> str | None:
    """The actuator of a solution that is farthest outside its limits, in words."""
    names = [f"theta_{j + 1}" for j in range(3)] + [f"r_{j + 1}" for j in range(3)]
    scale = np.array([180.0 / np.pi] * 3 + [1.0] * 3)
    over = np.maximum(m.lower - s.q, s.q - m.upper) * scale
    k = int(np.argmax(over))
    if over[k] <= 0:
        return None
    unit = "deg" if k < 3 else "m"
    lim = (m.lower if s.q[k] < m.lower[k] else m.upper)[k] * scale[k]
    return f"{names[k]} = {s.q[k] * scale[k]:.4g} {unit} beyond its limit {lim:g} {unit}"


@app.command()
@_guarded
def sweep(
    config: ConfigArg = None,
    method: Annotated[str, typer.Option("--method", help="paper | dense | both")] = "both",
    voxel: Annotated[float | None, typer.Option(
        "--voxel", help="Dense voxel edge [m] (default: sweep.voxel of the design).",
        show_default=False)] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Result folder (default: outputs/<name>).", show_default=False)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress display.")] = False,
    memory_limit: Annotated[float | None, typer.Option(
        "--memory-limit", help="Memory budget [GiB] (default: 80 % of the available memory).",
        show_default=False)] = None,
) -> None:
    """Compute the workspace of the terminal platform centre o2 and write the result folder.

    The paper's boundary-surface procedure (Section 7) and the true reachable workspace, each
    as a closed mesh with its volume; report.json, STL/PLY meshes and point clouds.
    Example: wscli sweep configs/long-links.yaml --voxel 0.015 --out outputs/ll
    """
    # The flags first: a bad one is named before the design is read (and before its atlases
    # are started ahead), whatever the design holds.
    if method not in METHODS:
        raise UsageError(f"--method: expected one of {', '.join(METHODS)}, got {clip(method)}")
    if voxel is not None and not (np.isfinite(voxel) and voxel > 0):
        raise UsageError(f"--voxel: expected a positive length in metres, got {voxel:g}")
    if memory_limit is not None and not (np.isfinite(memory_limit) and memory_limit > 0):
        raise UsageError(f"--memory-limit: expected a positive number of GiB, got "
                         f"{memory_limit:g}")
    design = load_design(config)
    atlases = _atlases_ahead(design)
    try:
        _sweep_command(config, design, method, voxel, out, quiet, memory_limit, atlases)
    finally:
        if atlases is not None:
            atlases.close()


def _atlases_ahead(design):
    """The design's home-branch atlases (0.4 to 1 s), started in a forked process before the
    sweep's modules are imported (0.8 s: trimesh, scipy.spatial), so that the two overlap
    (:func:`wscli.forked.ahead`); None where the design does not give a machine (the sweep
    then reports why) or the child cannot run."""
    from wscli import forked
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import home_atlases

    try:
        machine = Machine.from_design(design)
    except Exception:  # noqa: BLE001 - the kinematics stage raises it, with its message
        return None
    return forked.ahead(home_atlases, machine)


def _sweep_command(config, design, method, voxel, out, quiet, memory_limit, atlases) -> None:
    from wscli import memory, results
    from wscli.analysis.constrained import HomeViolates
    from wscli.kinematics.branch import HomeNotAssembled
    from wscli.pipeline import Settings, stage_names
    from wscli.pipeline import sweep as run_sweep
    from wscli.report import summary
    from wscli.sweep.reachable import VoxelTooSmall

    target = out if out is not None else Path("outputs") / design.name
    results.check_target(target)
    with _progress(quiet, stage_names(Settings(design, method, voxel))) as tell:
        source = _source(config)
        memory.set_limit(memory_limit)  # for this run only (the process may run others)
        try:
            res = run_sweep(design, method, voxel, tell, atlases=atlases)
        except HomeNotAssembled as exc:
            raise ConfigError(source, "home", f"does not assemble: {exc}") from None
        except HomeViolates as exc:
            raise ConfigError(source, exc.field, str(exc)) from None
        except VoxelTooSmall as exc:
            if voxel is not None:
                raise UsageError(f"--voxel: {exc}") from None
            raise ConfigError(source, "sweep.voxel", str(exc)) from None
        except memory.OverBudget as exc:
            raise ConfigError(source, exc.field, str(exc)) from None
        finally:
            memory.set_limit(None)
        tell("writing files")
        if _Sigint.seen:  # a library swallowed the Ctrl-C: still an interrupted run
            raise KeyboardInterrupt
        paths = results.write_folder(target, res.files, res.report)
    for line in summary(res.report, target, paths):
        typer.echo(line)


@app.command()
@_guarded
def envelope(
    config: ConfigArg = None,
    neutral: Annotated[str | None, typer.Option(
        "--neutral", help="X,Y,Z [m] of o2 and ROLL,PITCH,YAW [deg] from the home orientation: "
        "the pose the single-DOF excursions start from (default home).",
        show_default=False)] = None,
    at: Annotated[str | None, typer.Option(
        "--at", help="X,Y,Z [m]: also the orientation workspace there (every orientation the "
        "chair takes with o2 at that point).", show_default=False)] = None,
    as_json: JsonOpt = False,
) -> None:
    """What the chair can do: how far it surges, sways, heaves, rolls, pitches and yaws from a
    neutral pose with the other five held (continuation on the home branch within the
    limits), what stops each motion, and each DOF's extreme anywhere in the workspace; with
    --at, the orientations it takes at a point.

    Example: wscli envelope configs/decoupled.yaml --neutral 0,0,0.63,0,0,0 --at 0,0,0.63
    """
    from wscli.analysis import envelope as env
    from wscli.report import chair_can_do, envelope_lines, orientation_lines

    pose = _numbers(neutral, "--neutral", 6) if neutral is not None else None
    point = _numbers(at, "--at", 3) if at is not None else None
    design = load_design(config)
    sim = _simulator(config, design)
    length = design.maps.characteristic_length or sim.machine.e2
    try:
        start = (env.neutral_pose(sim, position=pose[:3], rpy=np.deg2rad(pose[3:]))
                 if pose is not None else env.neutral_pose(sim))
    except env.NotReachable as exc:
        raise WscliError(f"--neutral: {exc}") from None
    orientations = None
    if point is not None:
        from wscli.sweep.orientation import NothingReachable, orientation_workspace

        try:
            orientations = orientation_workspace(sim, point, design.sweep.seed).as_dict()
        except NothingReachable as exc:
            raise WscliError(f"--at: {exc}") from None
    out = env.envelope(sim, length, start, design.sweep.seed)
    if orientations is not None:
        out["orientation_workspace"] = orientations
    if as_json:
        from wscli.results import finite

        _emit_json(finite(out))
        return
    typer.echo(f"design {design.name}: motion envelope")
    for line in [*chair_can_do(out), "", *envelope_lines(out)]:
        typer.echo(line)
    if orientations is not None:
        for line in ["", *orientation_lines(orientations)]:
            typer.echo(line)


MOTION_MARKER = "motion.json"


@app.command()
@_guarded
def motion(
    config: Annotated[Path, typer.Argument(help="Design file (YAML).", show_default=False)],
    trajectory: Annotated[Path, typer.Argument(
        help="Trajectory file (YAML): duration, step and one of constant_acceleration, "
             "sinusoids, csv.", show_default=False)],
    out: Annotated[Path | None, typer.Option(
        "--out", help="Result folder (default: outputs/<design>-motion-<trajectory>).",
        show_default=False)] = None,
    min_inverse_kappa: Annotated[float, typer.Option(
        "--min-inverse-kappa", help="Stop where 1/kappa of the dimensionless inverse "
        "Jacobian falls below this.")] = 1e-3,
    as_json: JsonOpt = False,
) -> None:
    """Actuator positions, rates, accelerations, efforts and power along a trajectory of the
    chair (paper Sections 4-6, 8), stopped where the machine cannot follow it.

    Writes motion.csv (one row per step), motion.json (peaks, RMS, feasibility) and two PNGs.
    Exit code 0 even when the path leaves the workspace: where and why is the result.
    Example: wscli motion configs/paper.yaml configs/trajectories/paper-section8.yaml
    """
    from wscli import motion as motion_mod
    from wscli import results
    from wscli.dynamics import Bodies
    from wscli.trajectory import load_trajectory

    if not (np.isfinite(min_inverse_kappa) and 0.0 <= min_inverse_kappa < 1.0):
        raise UsageError(f"--min-inverse-kappa: expected a number in [0, 1), got "
                         f"{min_inverse_kappa:g}")
    design = load_design(config)
    sim = _simulator(config, design)
    home = sim.home
    traj = load_trajectory(trajectory, home.o2[0], home.R[0])
    target = out if out is not None else (Path("outputs")
                                          / f"{design.name}-motion-{Path(trajectory).stem}")
    results.check_target(target, MOTION_MARKER)
    bodies = Bodies.from_section(design.dynamics) if design.dynamics is not None else None
    length = design.maps.characteristic_length or sim.machine.e2
    try:
        res = motion_mod.run(sim, traj, bodies, length, min_inverse_kappa)
    except motion_mod.StartNotReachable as exc:
        raise ConfigError(str(trajectory), traj.start_field, f"the start pose is not "
                          f"reachable on the home branch: {exc}") from None
    info = motion_mod.summary(res)
    info["design"] = design.name
    from wscli import render

    files = {"motion.csv": motion_mod.csv_bytes(res.columns)}
    files.update(render.motion_figures(res.columns, info, design.name))
    paths = results.write_folder(target, files, results.finite(info), MOTION_MARKER)
    if as_json:
        _emit_json(results.finite(dict(info, out=str(target))))
        return
    from wscli.report import motion_lines

    for line in motion_lines(info, target, paths):
        typer.echo(line)


@app.command()
@_guarded
def loads(
    config: ConfigArg = None,
    as_json: JsonOpt = False,
) -> None:
    """Actuator sizing: the efforts that hold the chair (gravity and the design's workload)
    and the worst case of the design's acceleration spec, over the constant-orientation
    workspace at dynamics.loads_euler_xyx_deg (default maps.euler_xyx_deg).

    Example: wscli loads configs/paper.yaml --json
    """
    from wscli.analysis import loads as sizing
    from wscli.report import loads_lines

    design = load_design(config)
    if design.dynamics is None:
        raise ConfigError(_source(config), "dynamics", "missing: actuator sizing needs the "
                          "masses (see configs/paper.yaml)")
    sim = _simulator(config, design)
    out = sizing.of_design(sim, design)
    if isinstance(out, str):
        if as_json:
            _emit_json({"degenerate": out})
        else:
            typer.echo(f"error: {out}", err=True)
        raise typer.Exit(EXIT_NO_RESULT)
    if as_json:
        from wscli.results import finite

        _emit_json(finite(out.summary))
        return
    typer.echo(f"design {design.name}: actuator sizing")
    for line in loads_lines(out.summary):
        typer.echo(line)


def _bar(label: str, *columns, transient: bool = False):
    """A rich progress bar on stderr: ``label``, the bar, done of total, then ``columns``."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), *columns,
                    console=Console(stderr=True), transient=transient)


@contextlib.contextmanager
def _progress(quiet: bool, stages: list[str]):
    """A rich progress bar on stderr over ``stages``, with the current step; nothing when
    quiet. Messages are "stage" or "stage: detail"."""
    if quiet:
        yield lambda _msg: None
        return
    from rich.progress import TimeElapsedColumn

    with _bar("{task.description}", TimeElapsedColumn(), transient=True) as bar:
        task = bar.add_task("starting", total=len(stages))
        reached = [0]  # stages run side by side: the bar never goes back

        def tell(msg: str) -> None:
            stage = msg.split(":", 1)[0]
            if stage in stages:
                reached[0] = max(reached[0], stages.index(stage))
            bar.update(task, description=msg, completed=reached[0])

        yield tell
        bar.update(task, completed=len(stages))


@app.command()
@_guarded
def export(
    mesh_file: Annotated[Path, typer.Argument(help="A mesh from a result folder (STL, PLY, ...).",
                                              show_default=False)],
    fmt: Annotated[str, typer.Option("--format", help="stl | ply | obj | glb")] = "stl",
    ascii_: Annotated[bool, typer.Option("--ascii", help="Text STL or PLY.")] = False,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Output file (default: the mesh's name with the new suffix).",
        show_default=False)] = None,
) -> None:
    """Convert a result mesh to another format; the copy is checked to reload watertight.

    Example: wscli export outputs/paper/workspace.stl --format glb
    """
    from wscli import mesh as meshing
    from wscli.results import atomic_write

    if fmt not in meshing.FORMATS:
        raise UsageError(f"--format: expected one of {', '.join(meshing.FORMATS)}, got "
                         f"{clip(fmt)}")
    if ascii_ and fmt not in ("stl", "ply"):
        raise UsageError(f"--ascii: only for stl and ply, not {fmt}")
    if not mesh_file.is_file():
        raise UsageError(f"{mesh_file}: no such file")
    mesh = meshing.load(mesh_file)
    meshing.check(mesh, str(mesh_file))
    suffix = "." + fmt
    target = out if out is not None else mesh_file.with_suffix(suffix)
    if target.resolve() == mesh_file.resolve():
        target = mesh_file.with_name(mesh_file.stem + (".ascii" if ascii_ else ".copy") + suffix)
    atomic_write(target, meshing.encode(mesh, fmt, ascii_))
    back = meshing.load(target)
    meshing.check(back, str(target))
    typer.echo(f"{target}: {len(back.faces)} faces, volume {back.volume:.6f} m^3 "
               f"(source {mesh.volume:.6f} m^3), watertight {back.is_watertight}")


@app.command()
@_guarded
def render(
    run_dir: Annotated[Path, typer.Argument(help="A result folder of wscli sweep.",
                                            show_default=False)],
    views: Annotated[str, typer.Option("--views", help="Mesh views, comma-separated.")] = (
        "iso,top,front,side"),
    dpi: Annotated[int, typer.Option("--dpi", help="Resolution of the PNGs (30 to 600).")] = 110,
) -> None:
    """Redraw the pictures of a result folder from its files (no kinematics).

    Example: wscli render outputs/paper --views iso,front --dpi 200
    """
    from wscli import render as drawing
    from wscli import results

    chosen = [v.strip() for v in views.split(",") if v.strip()]
    bad = [v for v in chosen if v not in drawing.VIEWS]
    if not chosen or bad:
        raise UsageError(f"--views: expected some of {', '.join(drawing.VIEWS)}, got "
                         f"{clip(views)}")
    if not 30 <= dpi <= 600:
        raise UsageError(f"--dpi: expected 30 to 600, got {dpi}")
    results.read_report(run_dir)  # refuses a folder that is not a result, before any drawing
    pictures = drawing.render_folder(run_dir, chosen, dpi)
    for name, data in pictures.items():
        results.atomic_write(run_dir / name, data)
    typer.echo(f"{run_dir}/: {len(pictures)} pictures: {', '.join(pictures)}")


@app.command()
@_guarded
def report(
    run_dir: Annotated[Path, typer.Argument(help="A result folder of wscli sweep.",
                                            show_default=False)],
) -> None:
    """Write report.md of a result folder: the numbers, tables, pictures and a reading.

    Example: wscli report outputs/paper
    """
    from wscli import results
    from wscli.report import markdown

    rep = results.read_report(run_dir)
    pictures = sorted(p.name for p in run_dir.glob("*.png"))
    results.atomic_write(run_dir / results.REPORT_MD, markdown(rep, pictures).encode())
    typer.echo(f"{run_dir / results.REPORT_MD}: {len(pictures)} pictures linked")


@app.command()
@_guarded
def study(
    study_file: Annotated[Path | None, typer.Argument(
        help="A study file (YAML): base design, parameters, sampler, fidelity, metrics.",
        show_default=False)] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="A running Dask scheduler, e.g. tcp://HOST:8786 (default: a "
                            "local cluster started here).", show_default=False)] = None,
    workers: Annotated[int | None, typer.Option(
        "--workers", help="Worker processes of the local cluster (default: one per core).",
        show_default=False)] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="Output folder (default outputs/<study name>).", show_default=False)]
    = None,
    report_dir: Annotated[Path | None, typer.Option(
        "--report", help="Rewrite report.md and the pictures of a study folder from its "
                         "study.parquet alone.", show_default=False)] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress display.")] = False,
) -> None:
    """A design study: every variant of a base design swept as a Dask task, streamed into
    study.parquet (resumable), with the best variant per metric and the Pareto front.

    Example: wscli study configs/studies/links.yaml --workers 2
    """
    from wscli.study import runner, summary

    if report_dir is not None:
        if study_file is not None:
            raise UsageError("--report: give a study folder, not also a study file")
        if not (report_dir / runner.PARQUET).is_file() or not (report_dir / runner.SPEC).is_file():
            raise UsageError(f"--report: {report_dir} holds no {runner.PARQUET} and "
                             f"{runner.SPEC}")
        for line in summary.write_report(report_dir):
            typer.echo(line)
        return
    if study_file is None:
        raise UsageError("give a study file (or --report FOLDER)")
    if workers is not None and not 1 <= workers <= 256:
        raise UsageError(f"--workers: expected 1 to 256, got {workers}")
    from wscli.results import atomic_write
    from wscli.study.spec import load_study

    spec = load_study(study_file)
    target = out if out is not None else Path("outputs") / spec.name
    target.mkdir(parents=True, exist_ok=True)
    saved = target / runner.SPEC
    if saved.is_file():
        before = json.loads(saved.read_text())
        if before.get("name") != spec.name:
            raise UsageError(f"--out: {target} holds the study {before.get('name')!r}, not "
                             f"{spec.name!r}")
    atomic_write(saved, (json.dumps(spec.as_dict(), indent=2) + "\n").encode())
    try:
        with _study_progress(quiet) as advance:
            stats = runner.run(spec, target, scheduler, workers, advance)
    except KeyboardInterrupt:
        done = len(runner.read_rows(target))
        kept = f"the {done} finished variants" if done != 1 else "the 1 finished variant"
        typer.echo(f"error: interrupted; {target / runner.PARQUET} keeps {kept} (run the same "
                   f"command again to go on)", err=True)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    if not quiet and stats["already_done"]:
        typer.echo(f"{stats['already_done']} of {stats['variants']} variants were already in "
                   f"{target / runner.PARQUET}: skipped")
    for line in summary.write_report(target):
        typer.echo(line)


@contextlib.contextmanager
def _study_progress(quiet: bool):
    """A rich progress bar over completed variants, with the rate and an ETA."""
    if quiet:
        yield lambda done, total: None
        return
    from rich.progress import TextColumn, TimeElapsedColumn, TimeRemainingColumn

    class Rate(TextColumn):
        def render(self, task):
            from rich.text import Text

            rate = task.finished_speed or task.speed
            return Text("" if not rate else f"{60 * rate:.1f} variants/min")

    with _bar("variants", Rate(""), TimeElapsedColumn(), TextColumn("eta"),
              TimeRemainingColumn()) as bar:
        task = bar.add_task("study", total=None)

        def advance(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        yield advance


def main() -> None:
    app()
