"""``wscli sweep`` as a pipeline of stages.

A stage is one function registered with :func:`stage`. Its first two parameters are the run's
:class:`Settings` and ``tell`` (a progress callback for details); every further parameter names
an earlier stage whose result it needs (``kinematics: Kinematics``), or, with a default of
None, one it uses when that stage ran (``paper: Paper | None = None``). A stage runs when its
``when`` holds for the settings; it returns one result object. The progress display and
``timings_s`` come from the list of stages that run, in order. A stage starts as soon as its
inputs exist, two at a time (:data:`THREADS`; :func:`sweep` with ``threads=1`` runs them one
after another, with the same numbers).

The stages, in order: kinematics (home branches, memory check, assembled fractions); the
motion envelope; the motions at home; reachable workspace and its mesh (method dense); the
paper procedure (method paper); their comparison (both); extremes; sub-workspaces; symmetry;
singularity maps; actuator loads (with a dynamics section); the orientation workspaces and
capability; the constrained workspace (with a constraints section); the report; the picture
warm-up (beside the last long stage); pictures.
The CLI then writes the result folder (:mod:`wscli.results`).

To add a stage: write its function and result dataclass here, calling into the module that
does the work (``wscli/sweep`` for sampling the machine, ``wscli/analysis`` for measures of a
workspace), register it at its place in the order, and add its section in
:func:`report_sections` (and its prose in :mod:`wscli.report`).
"""

from __future__ import annotations

import gc
import inspect
import threading
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field

import numpy as np
import trimesh

from wscli import __version__, compiled, memory, results
from wscli import mesh as meshing
from wscli.analysis import maps as singularity_maps
from wscli.analysis.assembly import assembled_fraction
from wscli.analysis.comparison import compare, missed
from wscli.analysis.excursions import held_orientation_excursions
from wscli.analysis.extremes import beyond_mesh, extreme_points
from wscli.analysis.sub_workspaces import measure_sub_workspaces
from wscli.analysis.symmetry import design_symmetries, symmetry_report
from wscli.config import METHODS, Design
from wscli.geometry import Machine
from wscli.grid import Grid
from wscli.kinematics.dofs import dofs
from wscli.kinematics.simulator import Simulator
from wscli.report import markdown, notes
from wscli.sweep import paper as paper_method
from wscli.sweep import reachable as reachable_method

Tell = Callable[[str], None]


@dataclass(frozen=True)
class Settings:
    """What one sweep is asked to do. voxel : the dense voxel edge h [m]."""

    design: Design
    method: str = "both"
    voxel: float | None = None
    #: Stages (by key) left out: only those no running stage needs (a design study leaves out
    #: the pictures and the parts its metrics do not read; nothing else changes).
    skip: frozenset = frozenset()
    #: The design's home-branch atlases being built ahead (a :class:`wscli.forked.Ahead` of
    #: :func:`wscli.kinematics.simulator.home_atlases`), or None: built in the kinematics
    #: stage. The same atlases either way, bit for bit.
    atlases: object = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.voxel is None:
            object.__setattr__(self, "voxel", float(self.design.sweep.voxel))

    @property
    def dense(self) -> bool:
        return self.method in ("both", "dense")

    @property
    def paper(self) -> bool:
        return self.method in ("both", "paper")

    def characteristic_length(self, machine: Machine) -> float:
        """L that makes Jacobians dimensionless (omega L is a speed) [m]: maps and the motions
        at home use the same."""
        return self.design.maps.characteristic_length or machine.e2


# -- the registry ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Stage:
    """One registered stage. key : the name later stages give its result (the function's
    name); needs / wants : the results it requires / uses when present; shown : in the
    progress display and in timings_s; quiet : its details are not shown (it runs beside
    the stage the display follows); forks : it forks processes and runs alone;
    first : started before the other ready stages (it heads a long chain); last : started
    only once at most one other stage but the forking ones waits to start (the report): it
    fills a thread that would otherwise idle in the run's tail."""

    name: str
    key: str
    fn: Callable
    needs: tuple[str, ...]
    wants: tuple[str, ...]
    when: Callable[[Settings], bool]
    shown: bool
    quiet: bool = False
    forks: bool = False
    first: bool = False
    last: bool = False


STAGES: list[Stage] = []


def _always(_: Settings) -> bool:
    return True


def stage(name: str, when: Callable[[Settings], bool] = _always, shown: bool = True,
          quiet: bool = False, forks: bool = False, first: bool = False, last: bool = False):
    """Register the decorated function as the next stage (see the module docstring).

    Every stage starts as soon as its inputs exist, two at a time (:data:`THREADS`), the
    ``first`` ones, then the others in registration order (a ``last`` one only in the run's tail,
    once at most one other non-forking stage waits); its numbers do not depend on what runs beside
    it (it must not share mutable state). quiet : its progress details are not shown.
    forks : it forks worker processes (:mod:`wscli.forked`) and runs alone, so that no
    thread is inside a compiled parallel kernel when the process forks."""

    def register(fn: Callable) -> Callable:
        params = list(inspect.signature(fn).parameters.values())[2:]
        needs = tuple(p.name for p in params if p.default is inspect.Parameter.empty)
        wants = tuple(p.name for p in params if p.default is None)
        known = {s.key for s in STAGES}
        unknown = [k for k in needs + wants if k not in known]
        if unknown:
            raise TypeError(f"stage {name!r} depends on {unknown}, which no earlier stage makes")
        STAGES.append(Stage(name, fn.__name__, fn, needs, wants, when, shown, quiet,
                            forks, first, last))
        return fn

    return register


def plan(settings: Settings) -> list[Stage]:
    """The stages that run for these settings, in order."""
    out = [s for s in STAGES if s.when(settings) and s.key not in settings.skip]
    needed = {k for s in out for k in s.needs}
    left = needed & set(settings.skip)
    if left:
        raise ValueError(f"cannot leave out {sorted(left)}: a stage that runs needs them")
    return out


def stage_names(settings: Settings) -> list[str]:
    """The stages the progress display shows, then the CLI's file writing."""
    return [s.name for s in plan(settings) if s.shown] + ["writing files"]


@dataclass
class Result:
    """What a sweep produced: the report, the files' contents by name, and every stage's
    result by key."""

    report: dict
    files: dict[str, bytes]
    stages: dict[str, object]

    @property
    def workspace(self) -> reachable_method.Workspace | None:
        r = self.stages.get("reachable")
        return r.workspace if r is not None else None

    @property
    def paper(self) -> Paper | None:
        return self.stages.get("paper")


#: Stages that run at once. The compiled kernels release the interpreter lock and most
#: stages spend their time in them or in manifold3d, so two threads keep both cores busy
#: through a stage's NumPy parts.
THREADS = 2

#: Sweeps running in this process: a Dask worker may run several side by side, in threads,
#: and a process must not fork while another sweep's threads may hold a lock.
_RUNNING = [0]
_RUNNING_LOCK = threading.Lock()


def sweep(design: Design, method: str = "both", voxel: float | None = None,
          progress: Tell = lambda _: None, skip: frozenset = frozenset(),
          threads: int = THREADS, atlases=None) -> Result:
    """Run every stage of one sweep and return the report and the files to write
    (``threads=1``: one after another, in registration order; the same numbers).
    ``atlases``: as :attr:`Settings.atlases`."""
    with _RUNNING_LOCK:
        _RUNNING[0] += 1
        if _RUNNING[0] == 1:
            # What lives before the sweep (the imported modules: about 130,000 objects) out of
            # the cyclic collector's reach while it runs: its full collections scanned them
            # each time, 0.2 to 0.5 s of a paper sweep holding the interpreter lock (0.02 to
            # 0.05 s so). The sweep's own objects stay collectable; a frozen one that becomes
            # part of a garbage cycle meanwhile is freed after the sweep.
            gc.freeze()
    try:
        return _sweep(Settings(design, method, voxel, frozenset(skip), atlases), progress,
                      threads)
    finally:
        with _RUNNING_LOCK:
            _RUNNING[0] -= 1
            if _RUNNING[0] == 0:
                gc.unfreeze()


def _sweep(settings: Settings, progress: Tell, threads: int) -> Result:
    stages = plan(settings)
    keys = {s.key for s in stages}
    done: dict[str, object] = {}
    timings: dict[str, float] = {}
    running: dict[Future, Stage] = {}
    order = {s.key: i for i, s in enumerate(stages)}
    waiting = sorted(stages, key=lambda s: (not s.first, order[s.key])) if threads > 1 \
        else list(stages)

    def ready(s: Stage) -> bool:
        if s.last and sum(not (w.last or w.forks) for w in waiting) > 1:
            return False
        return all(k in done for k in s.needs) and all(
            k in done or k not in keys for k in s.wants)

    def inputs_of(s: Stage) -> dict:
        return {k: done[k] for k in s.needs} | {k: done.get(k) for k in s.wants}

    def timed(s: Stage, tell: Tell, inputs: dict):
        start = time.perf_counter()
        out = s.fn(settings, tell, **inputs)
        if s.shown:
            timings[s.name] = round(time.perf_counter() - start, 3)
        return out

    def start(s: Stage) -> tuple[Tell, dict]:
        waiting.remove(s)
        if s.shown and not s.quiet:
            progress(s.name)
        return (lambda _: None) if s.quiet else _detail(progress, s.name), inputs_of(s)

    pool = ThreadPoolExecutor(threads, thread_name_prefix="wscli-stage")
    try:
        while waiting or running:
            started = False
            for s in [s for s in waiting if ready(s)]:
                if s.forks:  # alone, here, once the others are done; nothing jumps it
                    if not running:
                        done[s.key] = timed(s, *start(s))
                        started = True
                    break
                if len(running) >= threads:
                    break
                running[pool.submit(timed, s, *start(s))] = s
                started = True
            if not running:
                if started:
                    continue
                # a registration error: a stage's when is wider than its inputs'
                raise RuntimeError(f"stages {[s.name for s in waiting]} cannot run")
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for f in finished:
                done[running.pop(f).key] = f.result()
    except KeyboardInterrupt:
        # Leave at once: a Ctrl-C should not wait for the stage beside it (the command line
        # then ends the process, and what still runs with it).
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    except BaseException:
        pool.shutdown(cancel_futures=True)  # a design study's next variant must not share
        raise
    pool.shutdown()
    timings = {s.name: timings[s.name] for s in stages if s.name in timings}
    report = dict(done["report"].report, timings_s=timings)
    files = {**done["report"].files,
             **(done["pictures"].files if "pictures" in done else {})}
    pictures = [f for f in files if f.endswith(".png")]
    files[results.REPORT_MD] = markdown(report, pictures).encode()
    return Result(report, files, done)


def _detail(progress: Tell, name: str) -> Tell:
    return lambda detail: progress(f"{name}: {detail}")


# -- the stages -----------------------------------------------------------------------------


@dataclass
class Kinematics:
    """The simulator (home branches of both mechanisms) and the voxel grid's memory
    estimate."""

    sim: Simulator
    memory: dict
    hardware: object = None  # wscli.kinematics.constraints.Hardware, None for the ideal machine


#: Peak bytes per point of the paper's 2-face grid (its FK, poses, triangles) and per point of
#: the dense point cloud (the pairs, the points, the PLY bytes), with some slack.
BYTES_PER_PAPER_POINT = 2048
BYTES_PER_CLOUD_POINT = 400


def check_sizes(settings: Settings, machine: Machine) -> None:
    """Refuse, before any work, the sizes whose work would not fit the memory budget: the
    paper's steps and the point cloud (the voxel grid has its own check; the interior check
    runs in chunks). Each refusal names the field, the estimate and the largest value that
    fits."""
    cfg, have = settings.design.sweep, memory.budget()
    if settings.paper:
        def points(theta_step_deg: float, r_step: float) -> int:
            step = np.r_[np.full(3, np.deg2rad(theta_step_deg)), np.full(3, r_step)]
            return paper_method.two_face_points(machine.lower, machine.upper, step)

        t, r = cfg.theta_step_deg, cfg.r_step
        coarse_t = float(np.rad2deg(np.max(machine.upper[:3] - machine.lower[:3])))
        coarse_r = float(np.max(machine.upper[3:] - machine.lower[3:]))
        if points(t, r) * BYTES_PER_PAPER_POINT > have:
            # Blame the step that is too fine by itself (the other one at its coarsest).
            theta = points(t, coarse_r) * BYTES_PER_PAPER_POINT > have or \
                points(coarse_t, r) * BYTES_PER_PAPER_POINT <= have
            name, unit, value = (("theta_step_deg", "deg", t) if theta else ("r_step", "m", r))
            count = (lambda x: points(x, r)) if theta else (lambda x: points(t, x))
            lo, hi = value, (coarse_t if theta else coarse_r)
            for _ in range(60):  # the smallest step that fits: the points fall with it
                mid = float(np.sqrt(lo * hi))
                lo, hi = (lo, mid) if count(mid) * BYTES_PER_PAPER_POINT <= have else (mid, hi)
            need = points(t, r) * BYTES_PER_PAPER_POINT
            raise memory.OverBudget(
                f"sweep.{name}", f"{value:g} {unit} gives {points(t, r):,} points on the "
                f"paper's 2-faces, about {memory.gib(need)} (budget {memory.gib(have)}); the "
                f"smallest step that fits is about {hi:.3g} {unit}")
    if settings.dense and cfg.point_cloud * BYTES_PER_CLOUD_POINT > have:
        raise memory.OverBudget(
            "sweep.point_cloud", f"{cfg.point_cloud:,} points need about "
            f"{memory.gib(cfg.point_cloud * BYTES_PER_CLOUD_POINT)} (budget "
            f"{memory.gib(have)}); the most that fit are about "
            f"{have // BYTES_PER_CLOUD_POINT:,}")


@stage("kinematics")
def kinematics(settings: Settings, tell: Tell) -> Kinematics:
    machine = Machine.from_design(settings.design)
    check_sizes(settings, machine)  # before the simulator: a refusal comes at once
    built = settings.atlases.result() if settings.atlases is not None else None
    sim = Simulator(machine, built)
    hardware = None
    if settings.design.constraints is not None:
        from wscli.analysis.constrained import check_home
        from wscli.kinematics import constraints

        hardware = constraints.from_design(settings.design, sim)
        check_home(hardware, sim)  # a machine that cannot stand at home: refused at once
    voxel_memory = reachable_method.check_voxel_memory(sim, settings.voxel)
    return Kinematics(sim, voxel_memory, hardware)


@stage("compiling kernels", forks=True, first=True)
def kernels(settings: Settings, tell: Tell, kinematics: Kinematics) -> list[str]:
    """On a fresh install, the kernels this design calls that numba's disk cache does not hold
    yet, compiled on both cores (:func:`wscli.compiled.compile_cold`); nothing, in a few
    milliseconds, once they are cached. After the kinematics stage, so that every refusal of
    bad input comes first; alone, as a stage that forks. Forked workers only when this sweep
    is the only one in the process: another sweep's thread may hold a lock."""
    return compiled.compile_cold(kinematics.sim.machine, settings.design, tell,
                                 None if _RUNNING[0] <= 1 else 1)


@stage("assembly")
def assembly(settings: Settings, tell: Tell, kinematics: Kinematics, kernels: list[str]) -> dict:
    """The share of each actuator box on the home branch (by FK on a lattice: the first
    compiled FK, so after the kernels)."""
    return assembled_fraction(kinematics.sim)


@stage("motion envelope", quiet=True)
def motion_envelope(settings: Settings, tell: Tell, kinematics: Kinematics) -> dict:
    """The chair's single-DOF excursions from home and its ranges anywhere."""
    from wscli.analysis.envelope import envelope

    sim = kinematics.sim
    return envelope(sim, settings.characteristic_length(sim.machine),
                    seed=settings.design.sweep.seed)


@stage("home motions", quiet=True)
def home_motions(settings: Settings, tell: Tell, kinematics: Kinematics) -> dict:
    """The chair's first-order motions at home and how far it surges and sways level."""
    sim = kinematics.sim
    tell("degrees of freedom")
    length = settings.characteristic_length(sim.machine)
    out = {"dofs": dofs(sim, sim.machine.home, length)}
    tell("surge and sway with the orientation held")
    out["excursions"] = held_orientation_excursions(sim)
    return out


@dataclass
class Reachable:
    """The reachable (dense) workspace and the sampling density it was computed with."""

    workspace: reachable_method.Workspace
    density: reachable_method.Density


@stage("dense workspace", when=lambda s: s.dense, first=True)
def reachable(settings: Settings, tell: Tell, kinematics: Kinematics) -> Reachable:
    cfg = settings.design.sweep
    density = reachable_method.Density(cfg.point_spacing_voxels, cfg.pose_spacing_voxels)
    ws = reachable_method.compute(kinematics.sim, settings.voxel, density,
                                  cfg.interior_samples, cfg.seed, tell)
    return Reachable(ws, density)


@dataclass
class Mesh:
    """A closed boundary mesh of a voxel solid, its description and its files."""

    mesh: trimesh.Trimesh
    entry: dict
    files: dict[str, bytes] = field(default_factory=dict)


@stage("dense mesh", when=lambda s: s.dense, first=True)
def dense_mesh(settings: Settings, tell: Tell, reachable: Reachable) -> Mesh:
    ws = reachable.workspace
    mesh = ws.surface.mesh
    points, _ = reachable_method.image_points(ws, settings.design.sweep.point_cloud,
                                              settings.design.sweep.seed)
    return Mesh(mesh, meshing.describe_surface(ws.surface, ws.solid, ws.grid, ws.volume), {
        results.WORKSPACE_STL: meshing.encode(mesh, "stl"),
        results.WORKSPACE_PLY: meshing.encode(mesh, "ply"),
        results.WORKSPACE_POINTS: meshing.points_ply(points)})


@dataclass
class Paper:
    """The paper procedure's points and envelope, on the reachable workspace's grid when there
    is one (so that the two solids compare voxel by voxel), and the envelope's mesh."""

    points: paper_method.PaperPoints
    envelope: paper_method.Envelope
    grid: Grid
    mesh: Mesh


@stage("paper procedure", when=lambda s: s.paper)
def paper(settings: Settings, tell: Tell, kinematics: Kinematics,
          reachable: Reachable | None = None) -> Paper:
    cfg = settings.design.sweep
    tell("forward kinematics of the 2-faces")
    pp = paper_method.points(kinematics.sim, np.deg2rad(cfg.theta_step_deg), cfg.r_step)
    good = pp.o2[pp.assembled]
    if not len(good):
        raise meshing.MeshError("paper procedure: no 2-face point assembles")
    h = settings.voxel
    grid = (reachable.workspace.grid if reachable is not None
            else Grid.around(good.min(axis=0), good.max(axis=0), h, 3.0 * h))
    tell("envelope")
    env = paper_method.envelope(pp, grid)
    mesh = env.surface.mesh
    return Paper(pp, env, grid, Mesh(mesh, meshing.describe_surface(env.surface, env.solid,
                                                                    grid, env.volume), {
        results.PAPER_ENVELOPE_STL: meshing.encode(mesh, "stl"),
        results.PAPER_POINTS: meshing.points_ply(good)}))


@dataclass
class Comparison:
    """How far the paper procedure is from the reachable workspace."""

    missed_fraction: float
    distances: dict


@stage("comparison", when=lambda s: s.dense and s.paper)
def comparison(settings: Settings, tell: Tell, reachable: Reachable, dense_mesh: Mesh,
               paper: Paper) -> Comparison:
    ws = reachable.workspace
    m = missed(dense_mesh.mesh, paper.mesh.mesh)
    pp = paper.points
    out = compare(dense_mesh.mesh, np.nan_to_num(pp.o2)[pp.triangles], ws.grid,
                  m["paper_envelope_outside_dense_fraction"])
    out["dense_outside_paper_m3"] = m["dense_outside_paper_m3"]
    out["paper_outside_dense_m3"] = m["paper_outside_dense_m3"]
    out["method"] = ("volumes outside the other solid by a manifold3d intersection of the two "
                     "sub-voxel surfaces")
    return Comparison(m["missed_fraction"], out)


@stage("extremes", when=lambda s: s.dense)
def extremes(settings: Settings, tell: Tell, kinematics: Kinematics,
             reachable: Reachable, dense_mesh: Mesh | None = None) -> dict:
    out = extreme_points(reachable.workspace, kinematics.sim.machine)
    if dense_mesh is not None:
        for name, d in beyond_mesh(out, dense_mesh.mesh.vertices).items():
            out[name]["beyond_mesh_m"] = d
    return out


@stage("sub-workspaces")
def sub_workspaces(settings: Settings, tell: Tell, kinematics: Kinematics) -> dict:
    return measure_sub_workspaces(kinematics.sim, settings.design.sweep.seed)


@stage("symmetry")
def symmetry(settings: Settings, tell: Tell, kinematics: Kinematics,
             reachable: Reachable | None = None,
              dense_mesh: Mesh | None = None, paper: Paper | None = None) -> dict:
    parts = []
    if reachable is not None:
        ws = reachable.workspace
        parts.append(("dense", "workspace", dense_mesh.mesh, ws.solid, ws.grid,
                      ws.volume.value_m3))
    if paper is not None:
        env = paper.envelope
        parts.append(("paper", "paper envelope", paper.mesh.mesh, env.solid, paper.grid,
                      env.volume.value_m3))
    symmetric = design_symmetries(kinematics.sim.machine)
    return symmetry_report(parts, symmetric, settings.design.sweep.seed, tell)


@dataclass
class Maps:
    """The singularity maps' section of the report and their arrays (``maps.npz``)."""

    section: dict
    arrays: dict[str, np.ndarray]
    task: singularity_maps.TaskMaps | None = None


@stage("singularity maps", quiet=True)
def maps(settings: Settings, tell: Tell, kinematics: Kinematics) -> Maps:
    sim, mc = kinematics.sim, settings.design.maps
    length = settings.characteristic_length(sim.machine)
    task = singularity_maps.task_maps(sim, mc.euler_xyx_deg, length, mc.resolution, mc.heights,
                          mc.volume_resolution, settings.design.sweep.seed, tell)
    act = singularity_maps.actuator_maps(sim, mc.actuator_resolution, mc.actuator_slices, length)
    arrays = singularity_maps.to_arrays(task, act, singularity_maps.home_joints(sim))
    return Maps(singularity_maps.summary(task, act), arrays, task)


@dataclass
class ActuatorLoads:
    """The sizing section of the report and its arrays (kept in maps.npz as ``loads_*``)."""

    section: dict
    arrays: dict[str, np.ndarray]


@stage("actuator loads", when=lambda s: s.design.dynamics is not None, quiet=True)
def loads(settings: Settings, tell: Tell, kinematics: Kinematics, maps: Maps) -> ActuatorLoads:
    from wscli.analysis import loads as sizing

    out = sizing.of_design(kinematics.sim, settings.design, tell, maps.task)
    if isinstance(out, str):
        return ActuatorLoads({"degenerate": out}, {})
    return ActuatorLoads(out.summary, out.arrays())


@stage("orientations", when=lambda s: s.dense, quiet=True, first=True)
def orientations(settings: Settings, tell: Tell, kinematics: Kinematics):
    """The constant-orientation and dexterous workspaces and the orientation workspace at
    home: the capability section's part that needs no reachable workspace."""
    from wscli.analysis import capability as capability_method

    return capability_method.orientations(kinematics.sim, settings.design, settings.voxel,
                                          tell)


@stage("capability", when=lambda s: s.dense, quiet=True, first=True)
def capability(settings: Settings, tell: Tell, kinematics: Kinematics,
               reachable: Reachable, dense_mesh: Mesh, orientations):
    """The tilt-limited workspaces, joined with the orientation part into the capability
    section."""
    from scipy import ndimage

    from wscli.analysis import capability as capability_method

    ws = reachable.workspace
    deep = ndimage.binary_erosion(ws.solid, np.ones((3, 3, 3), bool))
    tilt = capability_method.tilt_limited(kinematics.sim, settings.design, dense_mesh.mesh,
                                          ws.volume, settings.voxel,
                                          lambda p: ws.grid.contains(deep, p), tell)
    return capability_method.combined(tilt, orientations)


@stage("constrained workspace", when=lambda s: s.dense and s.design.constraints is not None,
       quiet=True, first=True)
def constrained(settings: Settings, tell: Tell, kinematics: Kinematics,
                reachable: Reachable, dense_mesh: Mesh):
    """The real machine's workspace: joint limits, interference and the floor."""
    from scipy import ndimage

    from wscli.analysis import constrained as constrained_method

    ws = reachable.workspace
    deep = ndimage.binary_erosion(ws.solid, np.ones((3, 3, 3), bool))
    return constrained_method.of_design(
        kinematics.sim, kinematics.hardware, settings.design, dense_mesh.mesh, ws.volume,
        settings.voxel, lambda p: ws.grid.contains(deep, p), tell)


@stage("constrained vs paper", when=lambda s: s.dense and s.paper
       and s.design.constraints is not None, quiet=True)
def constrained_missed(settings: Settings, tell: Tell, constrained, paper: Paper
                       ) -> float | None:
    """The share of the constrained workspace outside the paper envelope."""
    from wscli.analysis import constrained as constrained_method

    return constrained_method.paper_missed(constrained.mesh, paper.mesh.mesh)


@dataclass
class Contents:
    """The report (without timings) and every file but the pictures and report.md."""

    report: dict
    files: dict[str, bytes]


@stage("report", shown=False)
def report(settings: Settings, tell: Tell, kinematics: Kinematics, assembly: dict,
           home_motions: dict, maps: Maps, sub_workspaces: dict, symmetry: dict,
           reachable: Reachable | None = None,
           dense_mesh: Mesh | None = None, paper: Paper | None = None,
           comparison: Comparison | None = None, extremes: dict | None = None,
           loads: ActuatorLoads | None = None, motion_envelope: dict | None = None,
           capability=None, constrained=None, constrained_missed: float | None = None
           ) -> Contents:
    """The report in the order of :data:`results.TOP_KEYS`, then the details."""
    rep: dict = dict.fromkeys(results.TOP_KEYS)
    rep["name"] = settings.design.name
    files: dict[str, bytes] = {}
    if reachable is not None:
        ws, density, entry = reachable.workspace, reachable.density, dense_mesh.entry
        rep.update(volume_m3=ws.volume.value_m3, volume_error_m3=ws.volume.error_m3, mesh=entry,
                   bbox_min=entry["bbox_min"], bbox_max=entry["bbox_max"],
                   centroid=entry["centroid"])
        rep["dense"] = {
            "volume": ws.volume.as_dict(),
            "voxel_m": ws.grid.h,
            "grid_shape": list(ws.grid.shape),
            "outer_samples": _samples_entry(ws.outer),
            "inner_samples": _samples_entry(ws.inner),
            "density": {"point_spacing_voxels": density.point_spacing,
                        "pose_spacing_voxels": density.pose_spacing,
                        "edge_factor": density.edge_factor,
                        "pose_edge_factor": density.pose_edge_factor},
            **ws.stats,
            "extremes": extremes,
        }
        files.update(dense_mesh.files)
    if paper is not None:
        cfg, env = settings.design.sweep, paper.envelope
        rep["paper"] = {
            **paper.points.summary(),
            "theta_step_deg": cfg.theta_step_deg,
            "r_step_m": cfg.r_step,
            "volume_m3": env.volume.value_m3,
            "volume_error_m3": env.volume.error_m3,
            "volume": env.volume.as_dict(),
            "surfaces_close": bool(env.enclosed_fraction >= paper_method.ENCLOSES),
            "enclosed_fraction": env.enclosed_fraction,
            "outside_grid": env.outside_grid,
            "mesh": paper.mesh.entry,
        }
        if rep["bbox_min"] is None:
            entry = paper.mesh.entry
            rep.update(bbox_min=entry["bbox_min"], bbox_max=entry["bbox_max"],
                       centroid=entry["centroid"])
        files.update(paper.mesh.files)
    if comparison is not None:
        rep["paper_missed_fraction"] = comparison.missed_fraction
        rep["paper"]["comparison"] = comparison.distances
    rep["assembled_fraction"] = assembly
    rep["envelope"] = motion_envelope
    if motion_envelope is not None and extremes:
        from wscli.analysis.envelope import with_extremes

        rep["envelope"] = with_extremes(motion_envelope, extremes,
                                        kinematics.sim.home.o2[0])
    if capability is not None:
        rep.update({k: capability.section[k] for k in results.CAPABILITY_KEYS})
        rep["capability"] = {"tilt_field": capability.section["tilt_field"],
                             "note": capability.section["note"]}
        files.update(capability.files)
    if constrained is not None:
        rep["constrained"] = dict(constrained.section, paper_missed_fraction=constrained_missed)
        files.update(constrained.files)
    rep["home"] = home_motions
    rep["sub_workspaces"] = sub_workspaces
    rep["symmetry"] = symmetry
    rep["singularity"] = maps.section
    rep["loads"] = loads.section if loads is not None else None
    rep["config"] = settings.design.as_dict()
    rep["method"] = settings.method
    rep["memory_estimate"] = kinematics.memory
    rep["version"] = __version__
    rep["notes"] = notes(rep)
    files[results.MAPS] = results.encode_npz(
        {**maps.arrays, **(loads.arrays if loads is not None else {}),
         **({f"capability_{k}": v for k, v in capability.arrays.items()}
            if capability is not None else {}),
         **({f"constrained_{k}": v for k, v in constrained.arrays.items()}
            if constrained is not None else {})})
    grid = reachable.workspace.grid if reachable is not None else paper.grid
    solids = {}
    if reachable is not None:
        solids["dense"] = reachable.workspace.solid
    if paper is not None:
        solids["paper"] = paper.envelope.solid
    files[results.GRIDS] = results.encode_grids(grid.origin, grid.h, solids)
    return Contents(results.finite(rep), files)


def _stl(data: bytes):
    """A mesh from STL bytes, faces in file order (as :func:`wscli.mesh.load` reads it)."""
    import io

    import trimesh

    return trimesh.load(io.BytesIO(data), file_type="stl", force="mesh", process=True)


def _samples_entry(mapped: reachable_method.Mapping) -> dict:
    return {"lattice_per_axis": mapped.n, "samples": len(mapped.q),
            "fold_samples": int(mapped.on_fold.sum()),
            "surface_points_not_assembled": mapped.lost}


@dataclass
class Pictures:
    files: dict[str, bytes]


def _drawn(settings: Settings) -> bool:
    return "pictures" not in settings.skip


@stage("picture warm-up", when=_drawn, shown=False, quiet=True, last=True)
def picture_warm_up(settings: Settings, tell: Tell) -> bool:
    """matplotlib imported and its first figure drawn (:func:`wscli.render.warm_up`, 0.6 s)
    beside the last stage, instead of before the pictures, where nothing else runs."""
    from wscli import render  # matplotlib: imported when the pictures are near

    render.warm_up()
    return True


@stage("pictures", forks=True)
def pictures(settings: Settings, tell: Tell, report: Contents, dense_mesh: Mesh | None = None,
             paper: Paper | None = None, picture_warm_up: bool | None = None) -> Pictures:
    # picture_warm_up is not read: wanting it keeps this stage (which forks) from starting
    # while the warm-up still runs in its thread.
    from wscli import render

    meshes = {}
    if dense_mesh is not None:
        meshes["workspace"] = dense_mesh.mesh
    if paper is not None:
        meshes["paper_envelope"] = paper.mesh.mesh
    if results.CONSTRAINED_STL in report.files:
        meshes["constrained"] = _stl(report.files[results.CONSTRAINED_STL])
    # The grids and maps are drawn from exactly the bytes the folder keeps (as wscli render
    # does), so a picture cannot show what the folder does not hold.
    grids = results.decode_npz(report.files[results.GRIDS])
    arrays = results.decode_npz(report.files[results.MAPS])
    return Pictures(render.pictures(report.report, meshes, grids, arrays))
