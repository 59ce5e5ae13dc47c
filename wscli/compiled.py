"""The compiled (numba) kernels a sweep calls, by their argument types, and compiling the ones
numba's disk cache does not hold yet on every core at once.

numba compiles a kernel on its first call, in the calling process, under one lock for the whole
process: a fresh install's first sweep compiled its kernels one after another (about 10 s)
while the other core had nothing to do. Given each kernel's argument types, :func:`compile_cold`
compiles those missing from the cache in forked processes side by side, one process per core;
each writes its kernels into the disk cache, from which this process's first calls then load
them (as on any later run). The types below are the ones the sweeps pass; a test runs a sweep
after :func:`compile_cold` on an empty cache and checks that no kernel compiled again. A kernel
called with other types (or one not listed: the trajectory and chair kernels) compiles on its
first call, as before.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from wscli import forked


@dataclass(frozen=True)
class Kernel:
    """One compiled kernel: where it lives, its argument types (numba's signature syntax,
    with ``readonly(t)`` for an array numba received read-only), the seconds it takes to
    compile (CPU time alone in a process that has already compiled something, on an empty
    cache, the median of three; only for the order in which they are handed out) and which
    designs call it (``needed(machine, design)``)."""

    module: str
    name: str
    types: str
    seconds: float
    needed: Callable = lambda machine, design: True

    def dispatcher(self):
        return getattr(importlib.import_module(self.module), self.name)

    def signature(self) -> tuple:
        from numba import types as nt
        from numba.core import sigutils

        names = {**vars(nt), "readonly": lambda t: t.copy(readonly=True)}
        args, _ = sigutils.normalize_signature(eval(self.types, {}, names))  # noqa: S307
        return tuple(args)


_F, _F2, _F3 = "f8[::1]", "f8[:, ::1]", "f8[:, :, ::1]"

KERNELS = (
    Kernel("wscli.kinematics.batch", "_fk", "(i8, f8, f8[::1], f8[::1], f8, f8, f8[::1], "
           "f8[:, ::1], b1[::1], b1[::1], readonly(f8[::1]), readonly(f8[::1]), f8[::1], i8, "
           "f8, f8[:, ::1], f8, f8, f8, i8, i8, i8, f8, f8, f8, f8, f8, f8[::1], f8[::1], "
           "f8[::1], f8[::1], f8[:, ::1], f8[:, :, ::1], f8[::1], b1[::1], b1[::1])", 4.2),
    Kernel("wscli.kinematics.batch", "_compose", f"({_F2}, {_F3}, {_F2}, {_F3}, {_F2}, {_F3}, "
           "i8, i8)", 0.24),
    Kernel("wscli.kinematics.batch", "_carry", f"({_F2}, {_F3}, {_F}, {_F2}, {_F2}, {_F3}, "
           "i8, i8)", 0.21, lambda machine, design: not machine.inner_base_is_identity),
    Kernel("wscli.kinematics.batch", "_ik_roots", f"({_F2}, {_F}, {_F}, f8, {_F}, i8, {_F3}, "
           "i8[::1], i8, i8)", 1.1),
    Kernel("wscli.kinematics.batch", "_polish", f"({_F2}, {_F3}, {_F3}, f8, i8, {_F2}, i8, i8)",
           0.79, lambda machine, design: machine.shared_joints),
    Kernel("wscli.kinematics.batch", "_outer_roots", f"({_F3}, {_F3}, {_F}, {_F}, f8, i8, f8, "
           f"i8, f8, {_F3}, i8[::1])", 5.1, lambda machine, design: not machine.shared_joints),
    Kernel("wscli.kinematics.batch", "_best_heights", f"({_F2}, {_F2}, {_F3}, f8, {_F}, {_F}, f8, "
           f"f8, f8, {_F2}, {_F}, {_F}, {_F}, {_F2}, {_F2}, i8[::1], f8, {_F}, {_F}, i8, i8)",
           0.97),
    Kernel("wscli.sweep.marking", "_mark_points", f"({_F2}, {_F}, f8, b1[:, :, ::1], i8, i8)",
           0.26),
    Kernel("wscli.sweep.marking", "_mark_points_outermost", f"({_F2}, {_F}, f8, b1[:, :, ::1], "
           f"i4[:, :, ::1], {_F2}, {_F}, {_F2})", 0.36),
    Kernel("wscli.sweep.marking", "_cell_least", f"(i8[::1], {_F}, {_F2}, {_F}, {_F2})", 0.19),
    Kernel("wscli.sweep.marking", "_paired_points", f"({_F2}, {_F3}, {_F2}, {_F2}, i8[::1], "
           f"i8[::1], {_F}, f8, i8, i8, i8, i8[::1], {_F})", 0.74),
    Kernel("wscli.sweep.marking", "_mark_pairs", f"({_F2}, {_F3}, {_F2}, i8[::1], i8[::1], "
           f"i8[::1], i8[::1], i8[::1], {_F}, {_F}, {_F3}, {_F2}, {_F2}, i1[:, ::1], i8[::1], "
           f"{_F}, {_F3}, {_F}, {_F}, f8, {_F3}, {_F}, f8, f8, i4[:, :, ::1], {_F2}, {_F}, "
           f"{_F2}, i8, i8)", 2.2),
    Kernel("wscli.sweep.marking", "_pair_bounds", f"({_F2}, {_F3}, {_F2}, {_F2}, {_F2}, i8, "
           "i8)", 0.32),
    Kernel("wscli.sweep.marking", "_mark_triangles", f"({_F2}, i8[:, ::1], f8, {_F}, f8, "
           f"b1[:, :, ::1], i4[:, :, ::1], {_F2}, {_F}, {_F2})", 1.6),
    Kernel("wscli.distance", "_squared_lines", f"({_F2}, i8, i8)", 0.53),
    Kernel("wscli.surface_kernels", "_field_values", f"({_F2}, {_F2}, i8[:, ::1], {_F2}, {_F2}, "
           f"b1[::1], f8, f8, f8, {_F}, b1[::1], i8, i8)", 0.51),
    Kernel("wscli.surface_kernels", "_below", f"({_F2}, {_F2}, {_F2}, i8[:, ::1], f8, f8, {_F}, "
           "i8, i8)", 0.2),
    Kernel("wscli.surface_kernels", "_covariances", f"({_F2}, {_F2}, {_F2}, i8[:, ::1], f8, f8, "
           f"{_F3}, b1[::1], i8, i8)", 0.4),
    Kernel("wscli.analysis.symmetry_kernels", "_moved_hits", f"(i8[:, ::1], {_F2}, i8, {_F}, f8, "
           f"{_F3}, b1[:, :, ::1], i8[::1], i8, i8)", 0.59),
    Kernel("wscli.kinematics.fibre", "_fast_step", f"({_F3}, {_F3}, {_F2}, {_F2}, {_F}, {_F2}, "
           f"b1[::1], b1[::1], i8, i8, {_F2})", 2.8),
    Kernel("wscli.kinematics.constraints", "_fused", f"({_F2}, {_F2}, {_F3}, {_F2}, {_F3}, "
           f"{_F}, {_F2}, {_F}, {_F2}, {_F2}, {_F2}, {_F2}, {_F}, {_F}, {_F}, {_F}, {_F}, "
           f"i8[:, ::1], i8[::1], {_F}, {_F2}, b1[::1], f8, i8, {_F2}, i8, i8)", 4.6,
           lambda machine, design: design.constraints is not None),
)


def _cached(dispatcher, signature: tuple) -> bool:
    """Whether this process holds the kernel for ``signature`` or numba's disk cache does
    (numba's own index lookup: its key covers the signature, the CPU and the source)."""
    if signature in dispatcher.overloads:
        return True
    try:
        cache = dispatcher._cache
        key = cache._index_key(signature, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba's internals moved: leave it to the first call
        return True


def cold(machine, design) -> list[Kernel]:
    """The kernels ``design`` (on ``machine``) calls that neither this process nor the disk
    cache holds."""
    from wscli.kinematics import batch

    # WSCLI_KERNEL=numpy: the kinematics take NumPy; what still compiles does so on first use.
    if not batch.compiled():
        return []
    return [k for k in KERNELS if k.needed(machine, design)
            and not _cached(k.dispatcher(), k.signature())]


def _compile(kernels: list[Kernel]) -> list[str]:
    for k in kernels:
        k.dispatcher().compile(k.signature())
    return [k.name for k in kernels]


def compile_cold(machine, design, tell: Callable[[str], None] = lambda _: None,
                 workers: int | None = None) -> list[str]:
    """Compile the kernels of :func:`cold` into the disk cache on ``workers`` forked processes
    (:func:`wscli.forked.run`: one per core, at most two; here, one after another, where it
    cannot fork). Returns their names (none once the cache holds them all)."""
    todo = cold(machine, design)
    if not todo:
        return []
    tell(f"{len(todo)}, first run only (cached for the next)")
    # One call per kernel, the longest first: a worker takes the next as it finishes one (the
    # pool's queue), so the cores stay level however far this machine is from the seconds
    # above. As fast as fixed shares planned from those seconds (median 5.96 s against 6.07 s
    # over 8 paired first runs on the paper design), and nothing rests on the seconds.
    todo.sort(key=lambda k: -k.seconds)
    done = forked.run([(_compile, ([k],)) for k in todo], forked.worker_count(workers))
    return [name for names in done for name in names]
