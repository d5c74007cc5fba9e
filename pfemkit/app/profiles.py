"""Ground profiles: CSV polylines `x,y` (x strictly increasing), the ground surface of a run,
the polygon under a profile, and a scene's [profiles] drawn on a matplotlib Axes.
"""

from __future__ import annotations

import csv
import re
import xml.etree.ElementTree as ET
import zipfile
import zlib
from pathlib import Path

import numpy as np

from pfemkit.errors import SceneError
from pfemkit.fem.mesh import corner_boundary_edges


class ProfileError(ValueError):
    """A malformed profile file; the message names the file and the line."""


# --------------------------------------------------------------------------- CSV I/O


def read_profile(path: str | Path) -> np.ndarray:
    """An (n, 2) polyline from a CSV with the header `x,y`; raises ProfileError naming file and line."""
    path = Path(path)
    if path.is_dir():
        raise ProfileError(f"{path}: is a folder, not a profile file")
    if not path.is_file():
        raise ProfileError(f"{path}: profile file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")  # Excel writes a byte-order mark
    except UnicodeDecodeError:
        raise ProfileError(f"{path}: not a text file") from None
    except OSError as exc:
        raise ProfileError(f"{path}: cannot read the profile file ({exc.strerror or exc})") from None
    rows = list(csv.reader(text.splitlines()))
    lines = [(i + 1, r) for i, r in enumerate(rows) if r and any(c.strip() for c in r)]
    if not lines:
        raise ProfileError(f"{path}: empty file, expected a header 'x,y'")
    lineno, header = lines[0]
    if [c.strip().lower() for c in header] != ["x", "y"]:
        # the file's own text is not echoed: a mistyped path may name any file on the machine
        raise ProfileError(f"{path}, line {lineno}: expected the header 'x,y' (a CSV of x,y points)")
    pts: list[tuple[float, float]] = []
    for lineno, row in lines[1:]:
        if len(row) != 2:
            raise ProfileError(f"{path}, line {lineno}: expected 2 values 'x,y', got {len(row)}")
        try:
            x, y = float(row[0]), float(row[1])
        except ValueError:
            raise ProfileError(f"{path}, line {lineno}: not a number (x and y must be numbers)") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise ProfileError(f"{path}, line {lineno}: non-finite coordinate")
        if pts and x <= pts[-1][0]:
            raise ProfileError(f"{path}, line {lineno}: x = {x:g} does not increase (previous x = {pts[-1][0]:g})")
        pts.append((x, y))
    if len(pts) < 2:
        raise ProfileError(f"{path}: needs at least 2 points, got {len(pts)}")
    return np.array(pts, dtype=float)


def write_profile(path: str | Path, xy: np.ndarray) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    xy = np.asarray(xy, dtype=float)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("x,y\n" + "".join(f"{x:.10g},{y:.10g}\n" for x, y in xy))
    tmp.replace(path)
    return path


# --------------------------------------------------------------------------- polygons


def clip_profile(xy: np.ndarray, x0: float, x1: float) -> np.ndarray:
    """The polyline restricted to [x0, x1], with interpolated end points."""
    xy = np.asarray(xy, dtype=float)
    tol = 1e-12 * max(abs(xy[0, 0]), abs(xy[-1, 0]), 1.0)  # relative: survey x are ~1e6 m
    if x0 < xy[0, 0] - tol or x1 > xy[-1, 0] + tol or x1 <= x0:
        raise ValueError(f"x-range [{x0:g}, {x1:g}] is not inside the profile's [{xy[0, 0]:g}, {xy[-1, 0]:g}]")
    inner = xy[(xy[:, 0] > x0) & (xy[:, 0] < x1)]
    ends = np.array([[x0, np.interp(x0, xy[:, 0], xy[:, 1])], [x1, np.interp(x1, xy[:, 0], xy[:, 1])]])
    return np.vstack([ends[:1], inner, ends[1:]])


def polygon_under(xy: np.ndarray, base_y: float, x_range: tuple[float, float] | None = None) -> np.ndarray:
    """Vertices (CCW) of the area under a profile down to the horizontal line y = base_y."""
    xy = np.asarray(xy, dtype=float)
    if x_range is not None:
        xy = clip_profile(xy, *x_range)
    if base_y >= xy[:, 1].min():
        raise ValueError(f"base_y = {base_y:g} m must lie below the lowest profile point (y = {xy[:, 1].min():g} m)")
    # base from left to right, then the ground from right to left: counter-clockwise
    return np.vstack([[xy[0, 0], base_y], [xy[-1, 0], base_y], xy[::-1]])


# --------------------------------------------------------------------------- ground surface of a mesh


def upper_envelope(points: np.ndarray, edges: np.ndarray, x: np.ndarray | None = None) -> np.ndarray:
    """The top of a set of segments: for each x, the largest y of the segments spanning it.

    Evaluated at the segments' end x by default (a simple boundary's upper envelope is linear in
    between, except where it jumps at an overhang, which the polyline then bridges).
    """
    a, b = points[edges[:, 0]], points[edges[:, 1]]
    left = np.where((a[:, 0] <= b[:, 0])[:, None], a, b)
    right = np.where((a[:, 0] <= b[:, 0])[:, None], b, a)
    if x is None:
        x = np.unique(points[np.unique(edges), 0])
    x = np.asarray(x, dtype=float)
    dx = right[:, 0] - left[:, 0]
    sloped = dx > 0
    inv = np.where(sloped, 1.0 / np.where(sloped, dx, 1.0), 0.0)
    top = np.empty(len(x))
    for i in range(0, len(x), 256):  # chunks of x keep the (x, edge) table small
        xc = x[i : i + 256, None]
        span = (xc >= left[None, :, 0]) & (xc <= right[None, :, 0])
        y = left[None, :, 1] + (xc - left[None, :, 0]) * inv * (right[None, :, 1] - left[None, :, 1])
        y = np.where(sloped, y, np.maximum(left[:, 1], right[:, 1]))  # vertical edges: their top
        top[i : i + 256] = np.max(np.where(span, y, -np.inf), axis=1)
    return np.column_stack([x, top])


def ground_surface(nodes: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The ground surface (upper envelope of the boundary) of a triangle or T6 mesh, x increasing."""
    corners = np.asarray(triangles)[:, :3]
    return upper_envelope(np.asarray(nodes, dtype=float)[:, :2], corner_boundary_edges(corners))


# --------------------------------------------------------------------------- run output


def _natural_key(p: Path):
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]


def last_frame(run_dir: str | Path) -> tuple[Path, float | None]:
    """(the last ParaView frame of a run, its time or None): the latest DataSet of RUN_DIR/*.pvd,
    else the last *.vtu by name."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise SceneError(f"run folder not found: {run_dir}")
    for pvd in sorted(run_dir.glob("*.pvd")):
        try:
            sets = ET.parse(pvd).getroot().iter("DataSet")
            frames = [(float(d.get("timestep", "nan")), d.attrib["file"]) for d in sets if d.get("file")]
        except (ET.ParseError, ValueError):
            continue
        if frames:
            # the latest time; among equal times the later entry
            order = sorted(range(len(frames)), key=lambda i: (np.nan_to_num(frames[i][0], nan=-np.inf), i))
            t, f = frames[order[-1]]
            path = pvd.parent / f
            if path.is_file():
                return path, (t if np.isfinite(t) else None)
    vtus = sorted(run_dir.rglob("*.vtu"), key=lambda p: (_natural_key(p.parent), _natural_key(p)))
    vtus = [v for v in vtus if v.name != "mechanism.vtu"]
    if not vtus:
        raise SceneError(f"{run_dir}: no checkpoint.npz, .pvd or .vtu frame to read the ground surface from")
    return vtus[-1], None


def _checkpoint_mesh(run_dir: Path):
    """(nodes, triangles, t) of RUN_DIR/checkpoint.npz (the run loop's final or latest state), or None."""
    path = run_dir / "checkpoint.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            return (
                np.array(data["nodes"], float),
                np.array(data["triangles"]),
                float(data["t"]) if "t" in data else None,
            )
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):
        return None  # a truncated checkpoint: the frames are read instead


def run_surface(run_dir: str | Path) -> tuple[np.ndarray, Path]:
    """(ground surface polyline, file it came from) of a run: the top of the deformed domain in
    the later of RUN_DIR/checkpoint.npz and the last ParaView frame (the checkpoint on a tie)."""
    import meshio

    run_dir = Path(run_dir)
    ck = _checkpoint_mesh(run_dir) if run_dir.is_dir() else None
    frame: Path | None
    t_frame: float | None
    try:
        frame, t_frame = last_frame(run_dir)
    except SceneError:
        if ck is None:
            raise
        frame = t_frame = None
    if ck is not None and (frame is None or t_frame is None or ck[2] is None or ck[2] >= t_frame):
        return ground_surface(ck[0], ck[1]), run_dir / "checkpoint.npz"
    assert frame is not None  # last_frame found one (without, a checkpoint is read or the error raised)
    m = meshio.read(frame)
    tris = [c.data for c in m.cells if c.type in ("triangle6", "triangle")]
    if not tris:
        raise SceneError(f"{frame}: no triangles in this frame")
    return ground_surface(m.points[:, :2], np.vstack([t[:, :3] for t in tris])), frame


# --------------------------------------------------------------------------- scene [profiles]

STYLES = {  # the seed's figures: red dashed actual slope, black dashed slip surface
    "initial": dict(color="tab:red", ls="--", lw=1.0, label="initial profile"),
    "observed": dict(color="tab:blue", ls="-", lw=1.2, label="observed deposit"),
    "slip_surface": dict(color="k", ls="--", lw=1.0, label="observed slip surface"),
}


def scene_profiles(loaded) -> dict[str, np.ndarray]:
    """The [profiles] polylines of a loaded scene, paths relative to the scene file."""
    out = {}
    section = loaded.scene.profiles
    for key in ("initial", "observed", "slip_surface"):
        rel = getattr(section, key)
        if rel is None:
            continue
        try:
            out[key] = read_profile(Path(loaded.base_dir) / rel)
        except ProfileError as exc:
            raise SceneError(f"profiles.{key}: {exc}", key=f"profiles.{key}", file=loaded.file) from None
    return out


def plot_profiles(ax, profiles: dict[str, np.ndarray], legend: bool = True):
    """Overlay profiles (e.g. `scene_profiles(loaded)`) on a matplotlib Axes."""
    for key, xy in profiles.items():
        style = STYLES.get(key, dict(lw=1.0, label=key))
        ax.plot(xy[:, 0], xy[:, 1], **style)
    if legend and profiles:
        ax.legend(loc="lower left", fontsize=8)
    return ax


def polygon_top(vertices: np.ndarray) -> np.ndarray:
    """The ground surface (upper envelope) of a closed polygon given by its vertices."""
    v = np.asarray(vertices, dtype=float)
    n = len(v)
    edges = np.column_stack([np.arange(n), (np.arange(n) + 1) % n])
    return upper_envelope(v, edges)
