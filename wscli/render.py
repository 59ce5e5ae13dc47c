"""Pictures of a result folder, off-screen (matplotlib Agg; never needs a display).

Every figure is drawn from what the result folder keeps (meshes, ``grids.npz``, ``maps.npz``,
``report.json``, read through :mod:`wscli.results`), so ``wscli render`` redraws them without
any kinematics. Meshes are decimated for drawing only (vertex clustering), never for
measuring.
"""

from __future__ import annotations

import io
import textwrap
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.colors import ListedColormap, LogNorm  # noqa: E402
from matplotlib.patches import Patch, PathPatch  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from wscli import forked, results  # noqa: E402

VIEWS = ("iso", "top", "front", "side")
DPI = 110
#: Faces drawn at most per mesh picture (the mesh is clustered down to about this many).
DRAW_FACES = 16_000
#: Orthographic views: (right, up, towards the viewer) unit vectors, and the axis names.
_ORTHO = {
    "top": (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), "x", "y"),
    "front": (np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0]), "x", "z"),
    "side": (np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), "y", "z"),
}
_LIGHT = np.array([0.35, -0.5, 0.8]) / np.linalg.norm([0.35, -0.5, 0.8])
_BASE = np.array([0.30, 0.50, 0.78])
#: Greys for the statuses of points that are not reachable (ik status codes 0, 1, 2).
_STATUS_GREYS = ("#d9d9d9", "#a6a6a6", "#f2c6a0")

# -- meshes ---------------------------------------------------------------------------------


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int = DRAW_FACES,
             normals: np.ndarray | None = None):
    """Vertex clustering down to about ``target`` faces: vertices merge per cubic cell, faces
    that collapse are dropped. With vertex ``normals``, only vertices that face the same way
    along the cell's main axis (the axis of the largest summed |normal| over its vertices)
    merge: the two sheets of a rim thinner than a cell stay apart instead of folding into
    spikes. The axis is the cell's, not each vertex's own: where a surface faces between two
    axes its vertices' own main axes alternate, and splitting by them kept three and a half
    times the target of faces of long-links' paper envelope (its picture took twice as
    long). For drawing only. returns (V (n, 3), F (m, 3))."""
    if len(faces) <= target:
        return vertices, faces
    edge = np.mean(np.linalg.norm(vertices[faces[:, 0]] - vertices[faces[:, 1]], axis=1))
    cell = edge * np.sqrt(len(faces) / target)
    ijk = np.floor((vertices - vertices.min(axis=0)) / cell).astype(np.int64)
    # One integer a cell (in the cells' lexicographic order): np.unique of rows sorts them as
    # structured records, six times slower for the same result.
    key = np.ravel_multi_index(tuple(ijk.T), tuple(ijk.max(axis=0) + 1))
    if normals is not None:
        _, cells = np.unique(key, return_inverse=True)
        spread = np.column_stack([np.bincount(cells, np.abs(normals[:, k]), cells.max() + 1)
                                  for k in range(3)])
        axis = np.argmax(spread, axis=1)[cells]
        key = 2 * cells + (normals[np.arange(len(normals)), axis] > 0)
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    V = np.column_stack([np.bincount(inverse, vertices[:, k], len(counts)) for k in range(3)])
    V /= counts[:, None]
    F = inverse[faces]
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0])
    return V, F[keep]


def _shade(V, F, light=_LIGHT, base=_BASE) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals and Lambert-shaded RGB face colours."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    lum = 0.35 + 0.65 * np.clip(n @ light, 0.0, 1.0)
    return n, np.clip(lum[:, None] * base, 0.0, 1.0)


def _ortho(ax, V, F, view: str, bounds, base=_BASE) -> None:
    right, up, towards, a, b = _ORTHO[view]
    n, colours = _shade(V, F, light=0.6 * towards + 0.4 * _LIGHT, base=base)
    front = n @ towards > 0.0  # a closed surface: back faces are hidden anyway
    depth = (V[F] @ towards).mean(axis=1)
    order = np.flatnonzero(front)[np.argsort(depth[front])]
    poly = np.stack([V[F[order]] @ right, V[F[order]] @ up], axis=-1)
    # Edges in the face colour close the hairline seams antialiasing leaves between faces.
    # The limits are set below: no data limits from the polygons (a pass over all of them).
    ax.add_collection(PolyCollection(poly, facecolors=colours[order], edgecolors=colours[order],
                                     linewidths=0.25), autolim=False)
    lo, hi = bounds
    ia, ib = "xyz".index(a), "xyz".index(b)
    pad = 0.05 * np.max(hi - lo)
    ax.set_xlim(lo[ia] - pad, hi[ia] + pad)
    ax.set_ylim(lo[ib] - pad, hi[ib] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{a} [m]")
    ax.set_ylabel(f"{b} [m]")
    ax.set_title(f"{view} (looking along {'-' if towards.sum() > 0 else '+'}"
                 f"{'xyz'[int(np.argmax(np.abs(towards)))]})")
    ax.grid(True, lw=0.3, alpha=0.5)


def _iso(ax, V, F, bounds, base=_BASE) -> None:
    _, colours = _shade(V, F, base=base)
    ax.add_collection3d(Poly3DCollection(V[F], facecolors=colours, edgecolors=colours,
                                         linewidths=0.25), autolim=False)
    lo, hi = bounds
    for setter, k in ((ax.set_xlim, 0), (ax.set_ylim, 1), (ax.set_zlim, 2)):
        setter(lo[k], hi[k])
    ax.set_box_aspect(hi - lo)  # equal scales on all three axes
    ax.view_init(elev=25, azim=-60)
    ax.set_proj_type("ortho")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.set_title("isometric")


def workspace_views(mesh, title: str, views=VIEWS, dpi: int = DPI) -> bytes:
    """The mesh shaded in the chosen views (iso, top, front, side), equal axis scales."""
    V, F = decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                    normals=np.asarray(mesh.vertex_normals))
    bounds = (np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1]))
    cols = 2 if len(views) > 1 else 1
    rows = int(np.ceil(len(views) / cols))
    width, height = 6.0 * cols, 5.2 * rows
    fig = plt.figure(figsize=(width, height))
    # Fixed margins in inches (title above, a quarter inch more for each further line of it,
    # axis labels below and left), not constrained layout: it lays the figure out in a whole
    # extra drawing pass, a third of its time.
    top = 0.7 + 0.25 * title.count("\n")
    fig.subplots_adjust(left=0.8 / width, right=1.0 - 0.25 / width, bottom=0.5 / height,
                        top=1.0 - top / height, wspace=0.2, hspace=0.2)
    for k, view in enumerate(views):
        if view == "iso":
            _iso(fig.add_subplot(rows, cols, k + 1, projection="3d"), V, F, bounds)
        else:
            _ortho(fig.add_subplot(rows, cols, k + 1), V, F, view, bounds)
    fig.suptitle(title)
    if len(F) < len(mesh.faces):
        fig.text(0.01, 0.005, f"drawn with {len(F)} of {len(mesh.faces)} faces (clustered "
                 f"for drawing; measures use the full mesh)", fontsize=7, color="0.4")
    return _png(fig, dpi)


#: zlib level of the PNGs: 2 encodes in half the time of PIL's default 6, for 9 % more bytes.
PNG_COMPRESSION = 2


def _png(fig, dpi: int, close: bool = True) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESSION})
    if close:
        plt.close(fig)
    return buf.getvalue()


# -- cross-sections -----------------------------------------------------------------------


def _section(solid, origin, h, axis: int, at: float):
    """The layer of a voxel solid containing the plane coordinate ``at`` along ``axis``:
    (u centres, v centres, (nu, nv) layer), or None if the plane misses the grid."""
    k = int(np.floor((at - origin[axis]) / h))
    if not 0 <= k < solid.shape[axis]:
        return None
    layer = np.take(solid, k, axis=axis)
    free = [i for i in range(3) if i != axis]
    u = origin[free[0]] + (np.arange(solid.shape[free[0]]) + 0.5) * h
    v = origin[free[1]] + (np.arange(solid.shape[free[1]]) + 0.5) * h
    return u, v, layer


def section_planes(report: dict) -> list[tuple[int, float]]:
    """Three horizontal planes (at 1/4, 1/2, 3/4 of the height) and x = 0, y = 0."""
    lo, hi = np.asarray(report["bbox_min"]), np.asarray(report["bbox_max"])
    return [(2, lo[2] + f * (hi[2] - lo[2])) for f in (0.25, 0.5, 0.75)] + [(0, 0.0), (1, 0.0)]


def mesh_section(mesh, axis: int, at: float) -> list[np.ndarray]:
    """The closed loops where the plane (coordinate ``at`` along ``axis``) cuts a mesh, as
    (n, 2) arrays in the plane's two free coordinates, each oriented for a nonzero fill:
    outer loops counter-clockwise, holes (inside an odd number of others) clockwise."""
    normal = np.zeros(3)
    normal[axis] = 1.0
    cut = mesh.section(plane_origin=normal * at, plane_normal=normal)
    if cut is None:
        return []
    free = [i for i in range(3) if i != axis]
    loops = [np.asarray(d)[:, free] for d in cut.discrete if len(d) >= 3]
    out = []
    for k, loop in enumerate(loops):
        x, y = loop[:, 0], loop[:, 1]
        area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        depth = sum(MplPath(other).contains_point(loop[0]) for j, other in enumerate(loops)
                    if j != k)
        want_ccw = depth % 2 == 0
        out.append(loop if (area > 0) == want_ccw else loop[::-1])
    return out


def _filled(ax, loops: list[np.ndarray], **kw) -> None:
    codes, verts = [], []
    for loop in loops:
        verts += [*loop, loop[0]]
        codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(loop) - 1) + [MplPath.CLOSEPOLY]
    ax.add_patch(PathPatch(MplPath(np.asarray(verts), codes), **kw))


def sections(grids: dict, report: dict, dpi: int = DPI, meshes: dict | None = None) -> bytes:
    """Cross-sections of the dense workspace (filled, outlined) and the paper envelope
    (dashed): cuts through their sub-voxel meshes where the folder has them, else the voxel
    solids' layers."""
    planes = section_planes(report)
    meshes = meshes or {}
    fig, axes = plt.subplots(1, len(planes), figsize=(4.2 * len(planes), 4.6))
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.2, top=0.84, wspace=0.3)
    origin, h = grids["origin"], float(grids["h"])
    lo, hi = np.asarray(report["bbox_min"]), np.asarray(report["bbox_max"])
    for ax, (axis, at) in zip(axes, planes, strict=True):
        free = [a for a in "xyz" if a != "xyz"[axis]]
        drawn = []
        for key, mesh_key, style, label in (
                ("dense", "workspace", "-", "dense (true workspace)"),
                ("paper", "paper_envelope", "--", "paper method envelope")):
            colour = "#08519c" if key == "dense" else "#d95f0e"
            if mesh_key in meshes:
                loops = mesh_section(meshes[mesh_key], axis, at)
                if not loops:
                    continue
                if key == "dense":
                    _filled(ax, loops, facecolor="#9ecae1", edgecolor="none")
                for loop in loops:
                    closed = np.vstack([loop, loop[:1]])
                    ax.plot(closed[:, 0], closed[:, 1], style, color=colour, lw=1.2)
                drawn.append(label)
                continue
            if key not in grids:
                continue
            sec = _section(grids[key], origin, h, axis, at)
            if sec is None or not sec[2].any():
                continue
            u, v, layer = sec
            if key == "dense":
                ax.contourf(u, v, layer.T.astype(float), levels=[0.5, 1.5], colors=["#9ecae1"])
            ax.contour(u, v, layer.T.astype(float), levels=[0.5], colors=[colour],
                       linestyles=style, linewidths=1.2)
            drawn.append(label)
        ia, ib = ("xyz".index(free[0]), "xyz".index(free[1]))
        pad = 0.05 * float(np.max(hi - lo))
        ax.set_xlim(lo[ia] - pad, hi[ia] + pad)
        ax.set_ylim(lo[ib] - pad, hi[ib] + pad)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{free[0]} [m]")
        ax.set_ylabel(f"{free[1]} [m]")
        ax.set_title(f"{'xyz'[axis]} = {at:.3f} m")
        ax.grid(True, lw=0.3, alpha=0.5)
        if not drawn:
            ax.text(0.5, 0.5, "plane misses the workspace", ha="center", transform=ax.transAxes)
    handles = []
    if "dense" in grids or "workspace" in meshes:
        handles.append(Patch(facecolor="#9ecae1", edgecolor="#08519c",
                             label="dense (true workspace)"))
    if "paper" in grids or "paper_envelope" in meshes:
        handles.append(plt.Line2D([], [], color="#d95f0e", ls="--", label="paper method"))
    fig.legend(handles=handles, loc="lower center", fontsize=8, ncol=2)
    how = "cuts through the sub-voxel meshes" if meshes else f"voxel layers, {h:g} m"
    fig.suptitle(f"{report['name']}: cross-sections of the workspace ({how})")
    return _png(fig, dpi)


# -- singularity maps ---------------------------------------------------------------------


def _extent(u, v) -> tuple[float, float, float, float]:
    """imshow extent of a regular grid of cell centres u, v."""
    du = (u[-1] - u[0]) / max(len(u) - 1, 1)
    dv = (v[-1] - v[0]) / max(len(v) - 1, 1)
    return (u[0] - du / 2, u[-1] + du / 2, v[0] - dv / 2, v[-1] + dv / 2)


def _image(ax, u, v, values, **kw):
    """values (nu, nv) on cell centres u, v as an image (rows = v), not to the same scale."""
    return ax.imshow(np.asarray(values, dtype=float).T, origin="lower", extent=_extent(u, v),
                     aspect="auto", interpolation="nearest", **kw)


def _status_image(ax, u, v, status):
    """Unreachable points in greys by their reason (never as a value of zero)."""
    _image(ax, u, v, np.where(status < 3, status, np.nan),
           cmap=ListedColormap(_STATUS_GREYS), vmin=-0.5, vmax=2.5)


def singularity_maps(maps: dict, indicators: list[str], report: dict, dpi: int = DPI,
                     redraw_all: bool = False) -> dict[str, bytes]:
    """Each indicator on every task-space slice, one colour bar, unreachable points in grey:
    one picture per indicator (by file name). The pictures share one figure, whose images,
    colour scale and titles change between them: its axes, ticks and texts are built once,
    and drawn once (without what changes); each picture then draws only what changes over
    that (see :func:`_over_background`). ``redraw_all`` draws each whole figure instead, as
    a figure of its own would: a test checks that the pixels are the same."""
    n = int(maps["slices"])
    cols = min(n, 4)
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 3.6 * rows), squeeze=False)
    # Fixed margins, not constrained layout: it costs seconds with this many axes.
    fig.subplots_adjust(left=0.06, right=0.86, bottom=0.16, top=0.86, wspace=0.38, hspace=0.5)
    images = []
    for k in range(n):
        ax = axes.flat[k]
        u, v, status = maps[f"slice{k}_u"], maps[f"slice{k}_v"], maps[f"slice{k}_status"]
        plane, at = str(maps[f"slice{k}_plane"]), float(maps[f"slice{k}_at"])
        _status_image(ax, u, v, status)
        images.append(_image(ax, u, v, np.full((len(u), len(v)), np.nan), cmap="viridis",
                             vmin=0.0, vmax=1.0))
        a, b = {"z": ("x", "y"), "x": ("y", "z"), "y": ("x", "z")}[plane]
        ax.set_xlabel(f"{a} [m]")
        ax.set_ylabel(f"{b} [m]")
        ax.set_title(f"{plane} = {at:.3f} m", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.flat[n:]:
        ax.axis("off")
    cbar = fig.colorbar(images[-1], cax=fig.add_axes((0.89, 0.16, 0.015, 0.7)))
    euler = ", ".join(f"{x:g}" for x in maps["euler_xyx_deg"])
    greys = zip(_STATUS_GREYS, [str(name) for name in maps["status_names"][:3]], strict=True)
    fig.legend(handles=[Patch(color=c, label=s) for c, s in greys], loc="lower center",
               fontsize=8, ncol=3)
    title = fig.suptitle("", fontsize=10)
    # What changes between the pictures, in the order a whole draw draws it: each axes' value
    # image, then its spines (over the image's edge), the colour bar and the title.
    changing = [*images, *(sp for ax in axes.flat[:n] for sp in ax.spines.values()), cbar.ax,
                title]
    draw = (lambda: _png(fig, dpi, close=False)) if redraw_all else \
        _over_background(fig, dpi, changing)
    out = {}
    for indicator in indicators:
        values = [maps[f"slice{k}_{indicator}"] for k in range(n)]
        finite = [v[np.isfinite(v)] for v in values]
        vmax = max([float(f.max()) for f in finite if f.size] or [1.0])
        for image, value in zip(images, values, strict=True):
            image.set_data(np.asarray(value, dtype=float).T)
            image.set_clim(0.0, vmax)
        cbar.set_label(f"{indicator} (0 = singular)")
        title.set_text(f"{report['name']}: {report['singularity']['indicators'][indicator]}\n"
                       f"terminal orientation XYX ({euler}) deg, L = "
                       f"{float(maps['length_m']):.3f} m; axes not to the same scale")
        out[results.singularity_map(indicator)] = draw()
    plt.close(fig)
    return out


def _over_background(fig, dpi: int, changing: list):
    """A function drawing ``fig`` as PNG bytes, given that only the artists ``changing``
    (in drawing order, each drawn last among what it overlaps) differ between its calls: the
    rest is drawn once, here, without them, and each call restores those pixels and draws
    ``changing`` over them. What is unchanged is most of the time of a draw (ticks, labels,
    the legend); the pixels equal a whole draw's, since each pixel sees the same draws in the
    same order (the value images lie inside their axes, the spines and colour bar over
    them, and nothing else is drawn over either)."""
    fig.set_dpi(dpi)  # as savefig(dpi=...) draws
    canvas = fig.canvas
    for artist in changing:
        artist.set_visible(False)
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    for artist in changing:
        artist.set_visible(True)

    def draw() -> bytes:
        renderer = canvas.get_renderer()
        canvas.restore_region(background)
        for artist in changing:
            artist.draw(renderer)
        buf = io.BytesIO()
        # As FigureCanvasAgg.print_png writes the canvas (savefig does the same).
        matplotlib.image.imsave(buf, canvas.buffer_rgba(), format="png", origin="upper",
                                dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESSION})
        return buf.getvalue()

    return draw


def degenerate_map(reason: str, report: dict, dpi: int = DPI) -> bytes:
    """A picture that says why there is no task-space map."""
    fig = plt.figure(figsize=(8, 3))
    fig.text(0.5, 0.6, f"{report['name']}: no constant-orientation singularity map",
             ha="center", fontsize=12)
    fig.text(0.5, 0.35, _wrap(reason, 90), ha="center", va="center", fontsize=9)
    return _png(fig, dpi)


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width))


def actuator_map(maps: dict, report: dict, dpi: int = DPI) -> bytes:
    """Slices of the outer theta box: assembled on the home branch, fold closeness, legs."""
    t, t2, t3 = maps["act_theta_deg"], maps["act_theta2_deg"], maps["act_theta3_deg"]
    k = len(t3)
    fig, axes = plt.subplots(2, k, figsize=(4.2 * k, 7.6), squeeze=False)
    fig.subplots_adjust(left=0.07, right=0.84, bottom=0.08, top=0.9, wspace=0.35, hspace=0.35)
    home = np.asarray(report["config"]["home"]["theta_deg"])
    for row, (key, label, cmap) in enumerate((("act_fold", "1/kappa of the 3-RRS Phi_x "
                                               "(0 at the fold)", "magma"),
                                              ("act_type_1", "type I: RRS leg |sin| "
                                               "(0 stretched/folded)", "cividis"))):
        data = maps[key]
        vmax = float(np.nanmax(data)) if np.isfinite(data).any() else 1.0
        im = None
        for j in range(k):
            ax = axes[row, j]
            # rows of data[j] are theta_2, columns theta_1: transpose for _image
            _image(ax, t, t2, np.where(maps["act_assembled"][j], np.nan, 0.0).T,
                   cmap=ListedColormap(["#d9d9d9"]))
            im = _image(ax, t, t2, data[j].T, cmap=cmap, vmin=0.0, vmax=vmax)
            if not maps["act_assembled"][j].all():
                ax.contour(t, t2, maps["act_assembled"][j].astype(float), levels=[0.5],
                           colors="k", linewidths=0.8)
            if j == int(np.argmin(np.abs(t3 - home[2]))):  # the slice nearest home
                ax.plot(home[0], home[1], "w+", ms=8, mew=1.5)
            ax.set_xlabel("theta_1 [deg]")
            ax.set_ylabel("theta_2 [deg]")
            ax.set_title(f"theta_3 = {t3[j]:.1f} deg", fontsize=9)
            ax.set_aspect("equal")
        bottom = 0.08 + (1 - row) * 0.43
        fig.colorbar(im, cax=fig.add_axes((0.87, bottom + 0.02, 0.015, 0.35))).set_label(
            label, fontsize=8)
    share = float(np.mean(maps["act_assembled"]))
    fig.suptitle(f"{report['name']}: outer actuator box; grey = does not assemble on the home "
                 f"branch ({100 * (1 - share):.1f} % of these slices); + = home, on the "
                 f"slice nearest its theta_3 = {home[2]:g} deg", fontsize=10)
    return _png(fig, dpi)


# -- the built machine -----------------------------------------------------------------------

#: Colours of the constraint kinds (wscli.kinematics.constraints.KINDS order), the actuator
#: limits (the ideal boundary), and of "clears every constraint" / "does not assemble".
_KIND_COLOURS = ("#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#e6ab02", "#a6761d", "#666666")
_KIND_NAMES = ("rrs_spherical", "spr_spherical", "elbow", "spr_revolute", "interference",
               "chair", "floor")
_LIMITS_COLOUR = "#4c78a8"
_CLEAR_COLOUR = "#f7f7f7"
_NOT_ASSEMBLED = "#bdbdbd"


def _kind_label(k: str) -> str:
    from wscli.report import CONSTRAINT_LABELS

    return CONSTRAINT_LABELS[k]


def constrained_binding(mesh, face_kind: np.ndarray | None, report: dict, dpi: int = DPI
                        ) -> bytes:
    """The constrained workspace in four views, each face coloured by what bounds it there:
    a constraint kind, or the actuator limits (the ideal workspace's own boundary)."""
    from matplotlib.colors import to_rgb
    from scipy.spatial import cKDTree

    c = report["constrained"]
    V, F = decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces),
                    normals=np.asarray(mesh.vertex_normals))
    palette = np.array([to_rgb(x) for x in (*_KIND_COLOURS, _LIMITS_COLOUR)])
    if face_kind is not None and len(face_kind) == len(mesh.faces):
        # Each drawn face takes the label of the nearest face of the full mesh.
        near = cKDTree(mesh.triangles_center).query(V[F].mean(axis=1))[1]
        label = np.asarray(face_kind)[near]
        base = palette[np.where(label < 0, len(_KIND_COLOURS), label)]
    else:
        base = np.tile(_BASE, (len(F), 1))
    bounds = (np.asarray(mesh.bounds[0]), np.asarray(mesh.bounds[1]))
    fig = plt.figure(figsize=(12.0, 10.4), layout="constrained")
    for k, view in enumerate(VIEWS):
        if view == "iso":
            _iso(fig.add_subplot(2, 2, k + 1, projection="3d"), V, F, bounds, base)
        else:
            _ortho(fig.add_subplot(2, 2, k + 1), V, F, view, bounds, base)
    shares = c["binding"]
    handles = [Patch(color=_LIMITS_COLOUR, label=f"actuator limits (the ideal boundary): "
                                                 f"{100 * shares.get('actuator_limits', 0):.0f}%")]
    handles += [Patch(color=_KIND_COLOURS[_KIND_NAMES.index(k)],
                      label=f"{_kind_label(k)}: {100 * shares.get(k, 0):.0f}%")
                for k in c["kinds"]]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8,
               title="what bounds the workspace there (share of its boundary area)",
               title_fontsize=8)
    fig.suptitle(f"{report['name']}: the built machine's workspace, {c['volume_m3']:.4f} +- "
                 f"{c['volume_error_m3']:.4f} m^3 = {100 * c['share_of_ideal']:.1f}% of the "
                 f"ideal {c['ideal_volume_m3']:.4f} m^3")
    return _png(fig, dpi)


def constrained_actuator_map(maps: dict, report: dict, dpi: int = DPI) -> bytes:
    """Two slices of the actuator box (theta_1 x theta_2 and r_1 x r_2, the rest at home)
    coloured by the first violated constraint."""
    c = report["constrained"]
    kinds = [k for k in _KIND_NAMES if k in c["kinds"]]
    colours = [_NOT_ASSEMBLED, _CLEAR_COLOUR] + [_KIND_COLOURS[_KIND_NAMES.index(k)]
                                                 for k in kinds]
    code = {-2: 0, -1: 1, **{_KIND_NAMES.index(k): 2 + i for i, k in enumerate(kinds)}}
    cmap = ListedColormap(colours)
    home = report["config"]["home"]
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 5.4), layout="constrained")
    for ax, name, unit, (ha, hb), labels in (
            (axes[0], "theta", "deg", home["theta_deg"][:2], ("theta_1", "theta_2")),
            (axes[1], "r", "m", home["r"][:2], ("r_1", "r_2"))):
        a, b = maps[f"constrained_{name}_a"], maps[f"constrained_{name}_b"]
        first = np.vectorize(lambda v: code.get(int(v), 1))(maps[f"constrained_{name}_first"])
        ax.imshow(first.T, origin="lower", extent=_extent(a, b), aspect="auto", cmap=cmap,
                  vmin=-0.5, vmax=len(colours) - 0.5, interpolation="nearest")
        ax.plot(ha, hb, "k+", ms=9, mew=1.5)
        if (first == 1).all():
            ax.text(0.5, 0.35, "every actuator set of this slice\nclears every constraint",
                    ha="center", va="center", fontsize=9, color="0.35",
                    transform=ax.transAxes)
        ax.set_xlabel(f"{labels[0]} [{unit}]")
        ax.set_ylabel(f"{labels[1]} [{unit}]")
        rest = "theta_3 and r at home" if name == "theta" else "theta and r_3 at home"
        ax.set_title(f"{labels[0]} x {labels[1]}, {rest}", fontsize=9)
    handles = [Patch(color=_CLEAR_COLOUR, ec="0.6", label="clears every constraint"),
               Patch(color=_NOT_ASSEMBLED, label="does not assemble on the home branch")]
    handles += [Patch(color=colours[2 + i], label=f"first violated: {_kind_label(k)}")
                for i, k in enumerate(kinds)]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    fig.suptitle(f"{report['name']}: the actuator box by the first violated constraint "
                 f"(+ = home)", fontsize=10)
    return _png(fig, dpi)


# -- the mechanism ------------------------------------------------------------------------


def mechanism(maps: dict, grids: dict, report: dict, dpi: int = DPI, mesh=None) -> bytes:
    """The mechanism at home (legs, platforms, joints) in front and side view, inside the
    dense workspace's silhouette and its section through the z axis: from its sub-voxel
    ``mesh`` where given (the section cut through it, the silhouette its faces projected,
    clustered for drawing as in the views), else from the voxel solid."""
    pts = {k[len("home_"):]: maps[k] for k in maps if k.startswith("home_")}
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.6), layout="constrained")
    solid = grids.get("dense")
    if solid is not None:
        origin, h = grids["origin"], float(grids["h"])
    if mesh is not None:
        drawn_V, drawn_F = decimate(mesh.vertices, mesh.faces)  # as the views draw it
    for ax, (view, depth_axis) in zip(axes, (("front", 1), ("side", 0)), strict=True):
        a, b = (0, 2) if view == "front" else (1, 2)
        if mesh is not None:
            # Not antialiased: the triangles then tile without hairline seams, and need no
            # edges drawn over them to close those (a third less drawing time).
            ax.add_collection(PolyCollection(drawn_V[drawn_F][:, :, [a, b]],
                                             facecolors="#deebf7", edgecolors="none",
                                             linewidths=0.0, antialiased=False))
            for loop in mesh_section(mesh, depth_axis, 0.0):
                closed = np.vstack([loop, loop[:1]])
                ax.plot(closed[:, 0], closed[:, 1], color="#6baed6", lw=1.0)
        elif solid is not None:
            sil = solid.any(axis=depth_axis)
            u = origin[a] + (np.arange(sil.shape[0]) + 0.5) * h
            v = origin[b] + (np.arange(sil.shape[1]) + 0.5) * h
            ax.contourf(u, v, sil.T.astype(float), levels=[0.5, 1.5], colors=["#deebf7"])
            sec = _section(solid, origin, h, depth_axis, 0.0)
            if sec is not None and sec[2].any():
                ax.contour(sec[0], sec[1], sec[2].T.astype(float), levels=[0.5],
                           colors="#6baed6", linewidths=1.0)
        A1, C1, B1, A2, B2 = (pts[k] for k in ("A1", "C1", "B1", "A2", "B2"))
        for j in range(3):
            ax.plot(*np.stack([A1[j], C1[j]])[:, [a, b]].T, color="#333333", lw=3)
            ax.plot(*np.stack([C1[j], B1[j]])[:, [a, b]].T, color="#636363", lw=2)
            ax.plot(*np.stack([A2[j], B2[j]])[:, [a, b]].T, color="#e6550d", lw=2)
        for P, colour, label in ((A1, "#252525", "base {n10}"), (B1, "#636363",
                                 "outer platform {n11}"), (B2, "#e6550d", "chair {n21}")):
            ring = np.vstack([P, P[:1]])
            ax.plot(ring[:, a], ring[:, b], color=colour, lw=1, ls=":")
            ax.plot(P[:, a], P[:, b], "o", color=colour, ms=5, label=label)
        if np.abs(A2 - B1).max() > 1e-9:  # the inner base is not the outer platform's joints
            o1, o20 = pts["o1"], A2.mean(axis=0)  # {n20}'s origin: its joints' centroid
            if np.linalg.norm(o20 - o1) > 1e-9:
                ax.plot(*np.stack([o1, o20])[:, [a, b]].T, color="#756bb1", lw=3,
                        label="inner base column")
            ring = np.vstack([A2, A2[:1]])
            ax.plot(ring[:, a], ring[:, b], color="#756bb1", lw=1, ls=":")
            ax.plot(A2[:, a], A2[:, b], "o", color="#756bb1", ms=5, label="inner base {n20}")
        ax.plot(C1[:, a], C1[:, b], "s", color="#969696", ms=4, label="elbows C_1j")
        ax.plot(*pts["o2"][[a, b]], "*", color="#a50f15", ms=11, label="terminal o2")
        ax.set_aspect("equal")
        ax.set_xlabel(f"{'xyz'[a]} [m]")
        ax.set_ylabel("z [m]")
        ax.set_title(f"{view} view")
        ax.grid(True, lw=0.3, alpha=0.5)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncol=len(labels))
    fig.suptitle(f"{report['name']}: the mechanism at its home pose; light blue: the dense "
                 f"workspace of o2 (silhouette, and its section through the z axis)",
                 fontsize=10)
    return _png(fig, dpi)


# -- a whole folder -----------------------------------------------------------------------


_TILT_COLOURS = ("#b30000", "#e34a33", "#fc8d59", "#fdbb84", "#fdd49e", "#fef0d9", "#999999",
                 "#666666")


def capability_sections(maps: dict, workspace, report: dict, dpi: int = DPI) -> bytes:
    """The nested tilt-limited workspaces (tilt <= phi at any yaw) as contours of the least
    tilt, inside the reachable workspace (filled), on a vertical cut through the z axis and a
    horizontal cut at home height; the dexterous and constant-orientation volumes beside."""
    tau = np.rad2deg(maps["capability_tau_rad"].astype(float))
    origin, h = maps["capability_tau_origin"], float(maps["capability_tau_h"])
    tilts = [x["tilt_deg"] for x in report["tilt_limited"]]
    home = maps["capability_home_o2"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), gridspec_kw={"width_ratios": [1, 1, 0.8]})
    fig.subplots_adjust(left=0.05, right=0.99, bottom=0.12, top=0.86, wspace=0.28)
    centres = [origin[k] + (np.arange(tau.shape[k]) + 0.5) * h for k in range(3)]
    for ax, (axis, at) in zip(axes[:2], ((1, float(home[1])), (2, float(home[2]))),
                              strict=True):
        free = [k for k in range(3) if k != axis]
        loops = mesh_section(workspace, axis, at)
        if loops:
            _filled(ax, loops, facecolor="#deebf7", edgecolor="none")
            for loop in loops:
                closed = np.vstack([loop, loop[:1]])
                ax.plot(closed[:, 0], closed[:, 1], "-", color="#08519c", lw=1.2)
        i = int(np.clip(np.round((at - origin[axis]) / h - 0.5), 0, tau.shape[axis] - 1))
        layer = np.take(tau, i, axis=axis)
        u, v = centres[free[0]], centres[free[1]]
        cs = ax.contour(u, v, layer.T, levels=sorted(tilts),
                        colors=list(_TILT_COLOURS[:len(tilts)]), linewidths=1.4)
        if loops:  # tau is extended beyond the workspace: its contours end at the boundary
            verts, codes = [], []
            for loop in loops:
                verts += [*loop, loop[0]]
                codes += [MplPath.MOVETO] + [MplPath.LINETO] * (len(loop) - 1) + \
                    [MplPath.CLOSEPOLY]
            clip = PathPatch(MplPath(np.asarray(verts), codes), transform=ax.transData,
                             facecolor="none", edgecolor="none")
            ax.add_patch(clip)
            cs.set_clip_path(clip)
        ax.set_aspect("equal")
        names = "xyz"
        ax.set_xlabel(f"{names[free[0]]} [m]", fontsize=8)
        ax.set_ylabel(f"{names[free[1]]} [m]", fontsize=8)
        ax.set_title(f"{names[axis]} = {at:.3f} m", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], color=_TILT_COLOURS[k], lw=1.4,
                          label=f"tilt <= {t:g} deg") for k, t in enumerate(tilts)]
    handles.append(plt.Line2D([], [], color="#08519c", lw=1.2, label="any orientation"))
    axes[0].legend(handles=handles, fontsize=7, loc="lower left")
    text = ["Volumes [m^3]", ""]
    total = report.get("volume_m3")
    if total:
        text.append(f"any orientation     {total:.4f}")
    for x in report["tilt_limited"]:
        text.append(f"tilt <= {x['tilt_deg']:<4g} deg    {x['volume_m3']:.4f} +- "
                    f"{x['volume_error_m3']:.4f}")
    text += ["", "Dexterous (every tilt <= phi, torsion within +-psi)"]
    for x in report.get("dexterous") or []:
        what = (f"{x['volume_m3']:.2e} +- {x['volume_error_m3']:.1e}" if not x["empty"]
                else "empty")
        text.append(f"phi {x['tilt_deg']:g}, psi {x['yaw_deg']:g} deg: {what}")
    text += ["", "Constant orientation (roll, pitch, yaw)"]
    for x in report.get("constant_orientation") or []:
        what = ("no volume" if x.get("degenerate") else
                f"{x['volume_m3']:.2e} +- {x['volume_error_m3']:.1e}")
        text.append(f"{tuple(x['rpy_deg'])} deg: {what}")
    axes[2].axis("off")
    axes[2].text(0.0, 1.0, "\n".join(text), va="top", ha="left", family="monospace",
                 fontsize=8, transform=axes[2].transAxes, wrap=True)
    fig.suptitle(f"{report['name']}: where the chair goes at limited tilt (contours of the "
                 f"least tilt reachable at each point)", fontsize=10)
    return _png(fig, dpi)


def orientation_chart(report: dict, dpi: int = DPI) -> bytes:
    """The orientation workspace at home: the largest tilt reached towards each azimuth (a
    polar plot) and the torsion range at each tilt."""
    ow = report["orientation_workspace"]
    by_az, by_tilt = ow["largest_tilt_by_azimuth"], ow["torsion_by_tilt"]
    if ow["single_orientation"]:
        from wscli.report import orientation_lines

        fig = plt.figure(figsize=(11, 4.8))
        fig.subplots_adjust(left=0.04, right=0.97, bottom=0.13, top=0.82, wspace=0.3)
        ax = fig.add_subplot(1, 2, 1, projection="polar")
        ax.plot([0.0], [0.0], "o", color="#08519c", ms=8)
        ax.set_rmax(5.0)
        ax.set_title("largest tilt reached towards each azimuth [deg]: none (level only)",
                     fontsize=9, pad=14)
        ax.tick_params(labelsize=7)
        tx = fig.add_subplot(1, 2, 2)
        tx.axis("off")
        tx.text(0.0, 0.5, "\n".join(textwrap.wrap(orientation_lines(ow)[0], 52)),
                ha="left", va="center", fontsize=11, transform=tx.transAxes,
                bbox={"boxstyle": "round,pad=0.8", "facecolor": "#deebf7",
                      "edgecolor": "#08519c"})
        fig.suptitle(f"{report['name']}: orientations with o2 at home", fontsize=10)
        return _png(fig, dpi)
    fig = plt.figure(figsize=(11, 4.8))
    fig.subplots_adjust(left=0.04, right=0.97, bottom=0.13, top=0.82, wspace=0.3)
    ax = fig.add_subplot(1, 2, 1, projection="polar")
    az = np.deg2rad(np.asarray(by_az["azimuth_deg"], float))
    tilt = np.array([np.nan if t is None else t for t in by_az["tilt_deg"]], float)
    ok = np.isfinite(tilt)
    if ok.any():
        ring = np.r_[az[ok], az[ok][:1]]
        ax.fill(ring, np.r_[tilt[ok], tilt[ok][:1]], color="#9ecae1", alpha=0.6)
        ax.plot(ring, np.r_[tilt[ok], tilt[ok][:1]], "-o", color="#08519c", ms=2.5, lw=1.2)
    ax.set_title("largest tilt reached towards each azimuth [deg]", fontsize=9, pad=14)
    ax.tick_params(labelsize=7)
    bx = fig.add_subplot(1, 2, 2)
    t = np.asarray(by_tilt["tilt_deg"], float)
    lo = np.array([np.nan if v is None else v for v in by_tilt["min_deg"]], float)
    hi = np.array([np.nan if v is None else v for v in by_tilt["max_deg"]], float)
    bx.fill_between(t, lo, hi, color="#c7e9c0", step="mid")
    bx.plot(t, lo, "-", color="#238b45", lw=1.2, drawstyle="steps-mid")
    bx.plot(t, hi, "-", color="#238b45", lw=1.2, drawstyle="steps-mid")
    bx.set_xlabel("tilt [deg]", fontsize=8)
    bx.set_ylabel("torsion (Bonev) [deg]", fontsize=8)
    bx.set_title("torsion range reached at each tilt", fontsize=9)
    bx.tick_params(labelsize=7)
    bx.grid(alpha=0.3)
    at = ", ".join(f"{v:.3f}" for v in ow["at_m"])
    fig.suptitle(f"{report['name']}: orientations with o2 at home ({at}) m; volume "
                 f"{ow['volume_deg3']:.3g} +- {ow['volume_error_deg3']:.2g} deg^3 in "
                 f"(roll, pitch, yaw)", fontsize=10)
    return _png(fig, dpi)


def paper_envelope_title(report: dict) -> str:
    """The paper envelope's title: its volume and, where some of the paper's two-face points
    do not assemble (a fold cuts the actuator box), how many, since its surfaces are open
    there and its pictures show the holes."""
    p = report["paper"]
    title = (f"{report['name']}: paper-method envelope, volume {p['volume_m3']:.4f} +- "
             f"{p['volume_error_m3']:.4f} m^3")
    if p.get("not_assembled"):
        title += (f"\n{p['not_assembled']:,} of its {p['points']:,} two-face points do not "
                  "assemble (a fold cuts the actuator box): its surfaces are open there")
    return title


def _jobs(report: dict, meshes: dict, grids: dict, maps: dict, views, dpi: int) -> list:
    """Every picture of one result as (file name, function, arguments); a function that draws
    several pictures has their file names as a list and returns their bytes by name."""
    jobs = []
    dense = report.get("dense")
    if "workspace" in meshes:
        v = report["volume_m3"]
        title = (f"{report['name']}: dense workspace of o2, volume {v:.4f} +- "
                 f"{report['volume_error_m3']:.4f} m^3" if dense else report["name"])
        jobs.append((results.WORKSPACE_VIEWS, workspace_views,
                     (meshes["workspace"], title, views, dpi)))
    if "paper_envelope" in meshes and report.get("paper"):
        jobs.append((results.PAPER_ENVELOPE_VIEWS, workspace_views,
                     (meshes["paper_envelope"], paper_envelope_title(report), views, dpi)))
    if grids:
        jobs.append((results.SECTIONS, sections, (grids, report, dpi, meshes)))
    if maps:
        if "degenerate" in maps:
            jobs.append((results.DEGENERATE_MAP, degenerate_map,
                         (str(maps["degenerate"]), report, dpi)))
        else:
            names = [str(ind) for ind in maps["indicators"]]
            jobs.append(([results.singularity_map(ind) for ind in names], singularity_maps,
                         (maps, names, report, dpi)))
        jobs.append((results.ACTUATOR_MAP, actuator_map, (maps, report, dpi)))
        jobs.append((results.MECHANISM_HOME, mechanism,
                     (maps, grids, report, dpi, meshes.get("workspace"))))
        if report.get("envelope"):
            jobs.append((results.ENVELOPE, envelope_chart, (report, dpi)))
        if "capability_tau_rad" in maps and "workspace" in meshes and report.get("tilt_limited"):
            jobs.append((results.CAPABILITY, capability_sections,
                         (maps, meshes["workspace"], report, dpi)))
        if (report.get("orientation_workspace") or {}).get("largest_tilt_by_azimuth"):
            jobs.append((results.ORIENTATIONS, orientation_chart, (report, dpi)))
        if report.get("constrained") and "constrained" in meshes:
            jobs.append((results.CONSTRAINED_BINDING, constrained_binding,
                         (meshes["constrained"], maps.get("constrained_face_kind"), report,
                          dpi)))
        if report.get("constrained") and "constrained_theta_first" in maps:
            jobs.append((results.CONSTRAINED_ACTUATORS, constrained_actuator_map,
                         (maps, report, dpi)))
        if "loads_x" in maps and report.get("loads"):
            jobs.append((results.LOADS_MAP, loads_map, (maps, report, dpi)))
    return jobs


def pictures(report: dict, meshes: dict, grids: dict, maps: dict, views=VIEWS,
             dpi: int = DPI, workers: int | None = None) -> dict[str, bytes]:
    """Every picture of one result, by file name, drawn by ``workers`` forked processes
    (:mod:`wscli.forked`; matplotlib holds the interpreter lock)."""
    jobs = _jobs(report, meshes, grids, maps, views, dpi)
    warm_up()
    # The most expensive first, so that the workers end together (the files keep the order
    # of _jobs).
    order = sorted(range(len(jobs)), key=lambda i: -_COST.get(jobs[i][1].__name__, 0.3))
    drawn = forked.run([(jobs[i][1], jobs[i][2]) for i in order], workers)
    by_job = dict(zip(order, drawn, strict=True))
    out = {}
    for i, (name, _, _) in enumerate(jobs):
        out.update({n: by_job[i][n] for n in name} if isinstance(name, list) else
                   {name: by_job[i]})
    return out


_WARM = []

#: Seconds each picture took for the paper design (paper-built's for the constrained ones),
#: only to hand the longest out first.
_COST = {"loads_map": 0.8, "workspace_views": 0.6, "constrained_binding": 0.6,
         "singularity_maps": 0.6, "sections": 0.3, "actuator_map": 0.3,
         "constrained_actuator_map": 0.3, "mechanism": 0.6, "capability_sections": 0.2,
         "envelope_chart": 0.1, "orientation_chart": 0.1, "degenerate_map": 0.1}


def warm_up() -> None:
    """One small figure of each kind drawn here, once: matplotlib's first figure in a process
    loads fonts and builds caches (about 0.2 s), which forked workers then inherit instead
    of each doing it again. Not thread-safe: one thread calls it (a sweep's warm-up stage,
    beside its last stage), and the pictures after it."""
    if _WARM:
        return
    fig = plt.figure(figsize=(3.0, 2.0), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    ax.plot([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])
    ax.set_title("warm-up")
    ax = fig.add_subplot(1, 2, 2)
    fig.colorbar(ax.imshow([[0.0, 1.0], [1.0, 0.0]]), ax=ax)
    ax.set_xlabel("x")
    fig.suptitle("warm-up")
    _png(fig, DPI)
    _WARM.append(True)


def render_folder(run: Path, views=VIEWS, dpi: int = DPI) -> dict[str, bytes]:
    """The pictures of a result folder, from its files alone."""
    folder = results.read_folder(run)
    return pictures(folder.report, folder.meshes, folder.grids, folder.maps, views, dpi)


# -- motion and loads ------------------------------------------------------------------------

_LEG_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def _stop_marks(ax, t, feasible, stop) -> None:
    """Shade the infeasible part of a time axis and mark where the path stops."""
    if feasible.all():
        return
    k = int(np.argmin(feasible))
    start = t[k - 1] if k else t[0]
    ax.axvspan(start, t[-1], color="0.92", zorder=0)
    ax.text(0.5 * (start + t[-1]), 0.5, "infeasible: not computed", ha="center",
            va="center", fontsize=8, color="0.45", transform=ax.get_xaxis_transform())
    if stop and stop.get("crossing_s") is not None:
        ax.axvline(stop["crossing_s"], color="tab:red", lw=0.8, ls="--")


def _panel(ax, t, cols, names, ylabel, title, feasible, stop, legend="leg") -> None:
    for j, name in enumerate(names):
        ax.plot(t, cols[name], color=_LEG_COLOURS[j % 3], lw=1.3, label=f"{legend} {j + 1}")
    _stop_marks(ax, t, feasible, stop)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("t [s]", fontsize=8)
    ax.set_ylabel(ylabel, fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")


def _motion_title(summary: dict, name: str) -> str:
    stop = summary["stopped_by"]
    if stop is None:
        how = "feasible over the whole path"
    elif summary["feasible_until_s"] is None:
        how = f"not feasible from the start: {stop['detail']}"
    else:
        how = f"feasible until {summary['feasible_until_s']:.3g} s: {stop['detail']}"
    return f"{name}: {summary['form'].replace('_', ' ')} path, {summary['steps']} steps\n{how}"


def motion_figures(columns: dict, summary: dict, name: str, dpi: int = DPI) -> dict[str, bytes]:
    """motion.png laid out as the paper's Fig. 5 (a) outer and (b) inner actuator positions,
    (c) outer torques, (d) inner forces; motion-rates.png the rates, accelerations, power and
    1/kappa. The grey part of each axis is infeasible (nothing is drawn there); the red line
    is the estimated crossing of a limit."""
    t = columns["t_s"]
    feasible = columns["feasible"] > 0.5
    stop = summary["stopped_by"]
    out = {}
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.2))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.08, top=0.86, wspace=0.28,
                        hspace=0.42)
    th = [f"theta_{j}_deg" for j in (1, 2, 3)]
    rr = [f"r_{j}_m" for j in (1, 2, 3)]
    _panel(axes[0, 0], t, columns, th, "theta [deg]", "(a) outer 3-RRS: crank angles",
           feasible, stop)
    _panel(axes[0, 1], t, columns, rr, "r [m]", "(b) inner 3-SPR: leg lengths", feasible,
           stop)
    for ax, key in ((axes[0, 0], "theta_deg"), (axes[0, 1], "r_m")):
        for lo, hi in {tuple(x) for x in summary["limits"][key]}:
            for y in (lo, hi):
                ax.axhline(y, color="0.3", lw=0.8, ls=":")
        ax.plot([], [], color="0.3", lw=0.8, ls=":", label="limits")
        ax.legend(fontsize=7, loc="best")
    if "torque_1_Nm" in columns:
        _panel(axes[1, 0], t, columns, [f"torque_{j}_Nm" for j in (1, 2, 3)], "torque [N m]",
               "(c) outer 3-RRS: crank torques", feasible, stop)
        _panel(axes[1, 1], t, columns, [f"force_{j}_N" for j in (1, 2, 3)], "force [N]",
               "(d) inner 3-SPR: leg forces", feasible, stop)
    else:
        for ax in axes[1]:
            ax.axis("off")
            ax.text(0.5, 0.5, "no efforts: the design has no dynamics section", ha="center",
                    fontsize=9, transform=ax.transAxes)
    fig.suptitle(_motion_title(summary, name), fontsize=10)
    out["motion.png"] = _png(fig, dpi)

    fig, axes = plt.subplots(3, 2, figsize=(10, 9.6))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.06, top=0.9, wspace=0.28, hspace=0.5)
    _panel(axes[0, 0], t, columns, [f"theta_dot_{j}_deg_s" for j in (1, 2, 3)],
           "[deg/s]", "crank rates", feasible, stop)
    _panel(axes[0, 1], t, columns, [f"r_dot_{j}_m_s" for j in (1, 2, 3)], "[m/s]",
           "leg rates", feasible, stop)
    _panel(axes[1, 0], t, columns, [f"theta_ddot_{j}_deg_s2" for j in (1, 2, 3)],
           "[deg/s^2]", "crank accelerations", feasible, stop)
    _panel(axes[1, 1], t, columns, [f"r_ddot_{j}_m_s2" for j in (1, 2, 3)], "[m/s^2]",
           "leg accelerations", feasible, stop)
    if "power_theta_1_W" in columns:
        both = [f"power_theta_{j}_W" for j in (1, 2, 3)] + [f"power_r_{j}_W" for j in (1, 2, 3)]
        ax = axes[2, 0]
        for j, nm in enumerate(both):
            ax.plot(t, columns[nm], color=_LEG_COLOURS[j % 3], ls="-" if j < 3 else "--",
                    lw=1.2, label=("crank " if j < 3 else "leg ") + str(j % 3 + 1))
        _stop_marks(ax, t, feasible, stop)
        ax.set_title("actuator power (solid: cranks, dashed: legs)", fontsize=9)
        ax.set_xlabel("t [s]", fontsize=8)
        ax.set_ylabel("[W]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    else:
        axes[2, 0].axis("off")
    ax = axes[2, 1]
    ax.semilogy(t, columns["inverse_condition"], color="k", lw=1.2)
    ax.axhline(summary["inverse_condition_threshold"], color="tab:red", lw=0.8, ls=":",
               label="threshold")
    _stop_marks(ax, t, feasible, stop)
    ax.set_title("1/kappa of the dimensionless inverse Jacobian", fontsize=9)
    ax.set_xlabel("t [s]", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    fig.suptitle(_motion_title(summary, name), fontsize=10)
    out["motion-rates.png"] = _png(fig, dpi)
    return out


#: A loads panel whose largest effort is more than this many times its median is coloured on
#: a log scale.
LOADS_LOG = 5.0


def loads_map(maps: dict, report: dict, dpi: int = DPI) -> bytes:
    """Per actuator, the static effort and the peak effort of the acceleration spec, each the
    largest |value| along the constant-orientation set's thinnest axis (a projection)."""
    axes_xyz = [maps["loads_x"], maps["loads_y"], maps["loads_z"]]
    status = maps["loads_status"]
    reach = status == 3
    ext = [np.ptp(a[np.any(reach, axis=tuple(i for i in range(3) if i != k))])
           if reach.any() else 1.0 for k, a in enumerate(axes_xyz)]
    thin = int(np.argmin(ext))
    keep = [k for k in range(3) if k != thin]
    names = "xyz"
    section = report["loads"]
    fig, axes = plt.subplots(2, 6, figsize=(19, 6.6), squeeze=False)
    fig.subplots_adjust(left=0.035, right=0.975, bottom=0.1, top=0.84, wspace=0.5, hspace=0.45)
    u, v = axes_xyz[keep[0]], axes_xyz[keep[1]]
    with warnings.catch_warnings():  # columns with no reachable point: NaN, drawn grey
        warnings.simplefilter("ignore", RuntimeWarning)
        proj = {key: np.nanmax(np.where(reach[..., None], np.abs(maps[key]), np.nan), axis=thin)
                for key in ("loads_static", "loads_peak")}
    names_of = list(section["actuators"])  # theta_1 .. r_3, as the report keeps them
    for j in range(6):
        unit = section["actuators"][names_of[j]]["unit"]
        for row, key, what in ((0, "loads_static", "static"), (1, "loads_peak", "peak")):
            ax = axes[row, j]
            values = proj[key][..., j]
            _status_image(ax, u, v, np.where(np.isfinite(values), 3, 0))
            # Efforts grow without bound towards a singularity: where they span more than
            # LOADS_LOG times their median, a linear scale shows the cells next to one and
            # leaves the rest black, so the colours go by the logarithm.
            positive = values[np.isfinite(values) & (values > 0)]
            log = positive.size > 1 and positive.max() > LOADS_LOG * np.median(positive)
            im = _image(ax, u, v, values, cmap="magma",
                        norm=LogNorm(positive.min(), positive.max()) if log else None)
            ax.set_title(f"{what} |{names_of[j]}| [{unit}]" + (", log" if log else ""),
                         fontsize=8)
            ax.set_xlabel(f"{names[keep[0]]} [m]", fontsize=7)
            ax.set_ylabel(f"{names[keep[1]]} [m]", fontsize=7)
            ax.tick_params(labelsize=6)
            # Four ticks an axis: twelve small panels, and ticks are most of their drawing.
            ax.xaxis.set_major_locator(MaxNLocator(4))
            ax.yaxis.set_major_locator(MaxNLocator(4))
            cb = fig.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
            cb.ax.tick_params(labelsize=6)
            if not log:  # (a log scale keeps its own decades)
                cb.locator = MaxNLocator(5)
                cb.update_ticks()
    e = ", ".join(f"{x:g}" for x in section["orientation_euler_xyx_deg"])
    pa = section["peak_acceleration"]
    fig.suptitle(f"{report['name']}: actuator efforts over the constant-orientation workspace "
                 f"at XYX ({e}) deg, largest along {names[thin]} (its thinnest axis)\n"
                 f"static: gravity and the workload; peak: plus {pa['linear_m_s2']:g} m/s^2 and "
                 f"{pa['angular_deg_s2']:g} deg/s^2 in the worst directions; grey: not "
                 f"reachable", fontsize=10)
    return _png(fig, dpi)



def envelope_chart(report: dict, dpi: int = DPI) -> bytes:
    """A datasheet chart: each DOF's single-DOF excursion from the neutral pose (bars, with
    what stops it) beside its combined range anywhere (a thin outline), translations and
    rotations on their own axes."""
    env = report["envelope"]
    single, comb = env["single_dof"], env["combined"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.0))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.2, top=0.84, wspace=0.25)
    for ax, names, unit in ((axes[0], ("surge", "sway", "heave"), "m"),
                            (axes[1], ("roll", "pitch", "yaw"), "deg")):
        y = np.arange(len(names))[::-1]
        for k, name in zip(y, names, strict=True):
            c, e = comb[name], single[name]
            ax.barh(k, c["max"] - c["min"], left=c["min"], height=0.6, color="none",
                    edgecolor="0.45", lw=1.0)
            lo, hi = (0.0 if abs(x) < e["resolution"] else x for x in (e["min"], e["max"]))
            if hi - lo > 2 * e["resolution"]:
                ax.barh(k, hi - lo, left=lo, height=0.36, color=_BASE)
            else:
                ax.plot([0.0], [k], marker="|", ms=14, color="tab:red")
            stops = e["stopped_by"]
            text = (stops["min"] if stops["min"] == stops["max"] else
                    f"min: {stops['min']}; max: {stops['max']}")
            label = _wrap(f"alone {lo:+.3g} .. {hi:+.3g} {unit} ({text})", 95)
            ax.text(0.01, k + 0.32, label, transform=ax.get_yaxis_transform(), ha="left",
                    va="bottom", fontsize=6, color="0.25", linespacing=1.0)
        ax.set_yticks(y, names)
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.set_xlabel(f"[{unit}] from home")
        ax.grid(axis="x", alpha=0.3)
        ax.set_ylim(-0.5, len(names) - 0.3)
        # Bars stick the axis to their ends: the widest outline's end then lay on the spine.
        ax.use_sticky_edges = False
        ax.autoscale_view(scaley=False)
    fig.legend(handles=[Patch(facecolor="none", edgecolor="0.45",
                              label="anywhere (the others free)"),
                        Patch(color=_BASE, label="alone from home (the others held)")],
               fontsize=8, loc="lower center", ncol=2)
    tilt = comb["tilt"]["max"]
    fig.suptitle(f"{report['name']}: what the chair can do (rank {env['neutral']['rank']} of 6 "
                 f"at home; tilt anywhere up to {tilt:.1f} deg)\nbars: one DOF alone from home, "
                 f"the others held; outlines: its range anywhere in the workspace; red tick: "
                 f"0 (cannot move alone)", fontsize=10)
    return _png(fig, dpi)
