"""Browser visualisation of rollouts with meshcat: a live view and self-contained HTML replays.

What the scene shows (world frame, z up, SI units):

| node (under ``/meshcat``)        | what                                                        |
|----------------------------------|-------------------------------------------------------------|
| ``terrain``                      | the terrain surface (flat, slope or height map)             |
| ``rover/visuals/<geometry>``     | the rover's URDF visuals, placed by Pinocchio from ``q``    |
| ``trail``                        | the base path, a black ribbon just above the terrain        |
| ``forces/<wheel>``               | soil force on the wheel: arrow from the wheel centre, length  |
|                                  | ``force_scale`` [m/N] times its magnitude, colour = slip    |
|                                  | (green 0, yellow 0.5, red >= 1 in absolute value)           |
| ``sinkage/<wheel>``              | disc under the wheel, radius ``sinkage_scale`` [m/m] times h |
| ``compare/trail``, ``compare/body`` | optional second path (e.g. the bicycle model's x, y, yaw) |

Two ways to look:

- :func:`write_html` writes one HTML file holding the viewer's JavaScript and the whole
  scene with its animation (meshcat's static export). It plays offline, no server.
  No server is started to write it either: :class:`SceneRecorder` stands in for
  meshcat's server and keeps the scene tree exactly as ``meshcat.servers.zmqserver`` does,
  so ``meshcat.Visualizer(window=recorder).static_html()`` is meshcat's own export.
- :class:`LiveView` starts a meshcat server bound to 127.0.0.1 only (never another
  interface), draws the same scene through Pinocchio's ``MeshcatVisualizer``, and either
  plays the replay in the browser or streams states from Python (``show``, ``stream``).

Replays keep one keyframe per 1/fps of trajectory time (60 fps by default), whatever the
rollout's time step, so a 13 s rollout becomes 781 keyframes; tracks are stored as typed
arrays, so writing one takes ~0.1 s. The camera follows the rover: meshcat 0.3.2's orbit
camera always looks at the world origin, so the scene (``/meshcat``) is shifted instead.

The URDF and the terrain come from ``Trajectory.meta`` (``meta["urdf"]`` or, as
:func:`rover_dyn.rollout.simulate` writes them, ``meta["scenario"]["urdf"]`` and
``["terrain"]``) unless given.

meshcat and Pinocchio's visualiser are imported inside the functions that need them;
when missing, :class:`ViewerUnavailableError` says how to install them.
"""
from __future__ import annotations

import base64
import math
import os
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import DataError, ParameterError, RoverDynError, UnknownNameError
from .trajectory import Trajectory

DEFAULT_FPS = 60.0  # [1/s] keyframe rate of replays
LOCALHOST = "127.0.0.1"

INSTALL_HINT = ("install the viewer with `pip install 'meshcat>=0.3.2,<0.4' 'pin>=3'` "
                "(both are dependencies of rover_dyn: `pip install -e .`)")


class ViewerUnavailableError(RoverDynError, ImportError):
    """An optional viewer piece (meshcat, Pinocchio's visualiser) is missing."""

    def __init__(self, piece: str, exc: Exception | None = None):
        why = f" ({exc})" if exc else ""
        super().__init__(f"the browser viewer needs {piece}{why}; {INSTALL_HINT}")


class ViewerServerError(RoverDynError, RuntimeError):
    """The meshcat server could not start or answer."""


def _require_meshcat():
    try:
        import warnings
        with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated ioloop
            warnings.simplefilter("ignore", DeprecationWarning)
            import meshcat  # noqa: F401
            import meshcat.animation  # noqa: F401
            import meshcat.geometry  # noqa: F401
            import meshcat.servers.zmqserver  # noqa: F401  (tornado, pyzmq)
    except ImportError as exc:
        raise ViewerUnavailableError("meshcat (with tornado and pyzmq)", exc) from exc
    return meshcat


def _require_pin_visualizer():
    try:
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer
    except ImportError as exc:
        raise ViewerUnavailableError("Pinocchio (pin) with pinocchio.visualize.MeshcatVisualizer",
                                     exc) from exc
    return pin, MeshcatVisualizer


# --------------------------------------------------------------------------------------
# Scene style and the second (comparison) path
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SceneStyle:
    """How the scene is drawn. Lengths in [m].

    ``force_scale`` [m/N] and ``sinkage_scale`` [m/m]: None means automatic, the largest
    force drawn ``force_length`` long and the largest sinkage a disc ``sinkage_radius`` wide.
    """
    force_scale: float | None = None
    force_length: float = 0.35          # [m] arrow length of the largest force (automatic scale)
    sinkage_scale: float | None = None
    sinkage_radius: float = 0.12        # [m] disc radius of the largest sinkage (automatic scale)
    arrow_radius: float = 0.012         # [m] shaft radius
    trail_width: float = 0.03           # [m]
    terrain_margin: float = 4.0         # [m] terrain drawn this far beyond the path
    terrain_cells: int = 60             # grid cells along the longer side of the terrain
    follow: bool = True                 # camera target follows the rover
    camera_offset: tuple = (-1.2, -1.6, 0.95)  # [m] camera position relative to its target

    def __post_init__(self):
        for name in ("force_length", "sinkage_radius", "arrow_radius", "trail_width",
                     "terrain_margin"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ParameterError(name, value, "> 0, finite", "SceneStyle")
        for name in ("force_scale", "sinkage_scale"):
            value = getattr(self, name)
            if value is not None and not (value > 0 and math.isfinite(value)):
                raise ParameterError(name, value, "> 0, finite, or None (automatic)", "SceneStyle")
        if not (isinstance(self.terrain_cells, int) and 2 <= self.terrain_cells <= 400):
            raise ParameterError("terrain_cells", self.terrain_cells, "integer in [2, 400]",
                                 "SceneStyle")


@dataclass(frozen=True)
class ComparisonPath:
    """A second path drawn beside the rover, e.g. the bicycle model's prediction.

    pose: (M, 3) array of x [m], y [m], yaw [rad]; t: (M,) times [s], or None for the
    trajectory's own times (then M must equal its number of samples).
    """
    pose: np.ndarray
    t: np.ndarray | None = None
    name: str = "bicycle"
    color: int = 0x1f77b4

    def __post_init__(self):
        pose = np.asarray(self.pose, dtype=float)
        if pose.ndim != 2 or pose.shape[1] != 3 or pose.shape[0] < 2:
            raise DataError(f"ComparisonPath.pose must be an (M, 3) array of x, y, yaw with "
                            f"M >= 2; got shape {pose.shape}")
        if not np.all(np.isfinite(pose)):
            raise DataError("ComparisonPath.pose has non-finite values (row "
                            f"{int(np.argwhere(~np.isfinite(pose))[0, 0])})")
        object.__setattr__(self, "pose", pose)
        if self.t is not None:
            t = np.asarray(self.t, dtype=float)
            if t.shape != (pose.shape[0],):
                raise DataError(f"ComparisonPath.t must have shape ({pose.shape[0]},); got {t.shape}")
            object.__setattr__(self, "t", t)


def load_comparison_path(path) -> ComparisonPath:
    """Read a second path: a Trajectory .npz (its base pose), a .npy (M, 3|4) array, or a
    .csv with columns x, y, yaw (or t, x, y, yaw) -- with a header, the columns are found by
    name (``t``/``t_s``, ``x``/``x_m``, ``y``/``y_m``, ``yaw``/``yaw_rad``), so the CSV of a
    :class:`rover_dyn.bicycle.BicycleTrajectory` reads as it is."""
    path = Path(path)
    if not path.exists():
        raise DataError(f"comparison path file {path} does not exist")
    if path.suffix == ".npz":
        other = Trajectory.load_npz(path)
        return ComparisonPath(other.base_pose_planar(), other.t, name=path.stem)
    if path.suffix == ".npy":
        arr = np.load(path)
    elif path.suffix == ".csv":
        with open(path) as fh:
            first = fh.readline()
        if _is_number_row(first):
            arr = np.loadtxt(path, delimiter=",", ndmin=2)
        else:
            names = [h.strip().lower() for h in first.strip().split(",")]
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
            cols = []
            for options in (("t", "t_s"), ("x", "x_m"), ("y", "y_m"), ("yaw", "yaw_rad")):
                found = [names.index(o) for o in options if o in names]
                cols.append(found[0] if found else None)
            if any(c is None for c in cols[1:]):
                raise DataError(f"{path}: header {names} lacks x, y or yaw (x/x_m, y/y_m, yaw/yaw_rad)")
            arr = table[:, [c for c in cols if c is not None]]
    else:
        raise UnknownNameError("comparison path format", path.suffix, [".npz", ".npy", ".csv"])
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise DataError(f"{path}: expected columns x, y, yaw or t, x, y, yaw; got shape {arr.shape}")
    if arr.shape[1] == 4:
        return ComparisonPath(arr[:, 1:], arr[:, 0], name=path.stem)
    return ComparisonPath(arr, None, name=path.stem)


def comparison_path(obj, name: str | None = None) -> ComparisonPath:
    """A ComparisonPath from a Trajectory, anything with ``t`` and ``pose()`` (a
    :class:`rover_dyn.bicycle.BicycleTrajectory`), an (M, 3) pose array, or a file path."""
    if isinstance(obj, ComparisonPath):
        return obj
    if isinstance(obj, Trajectory):
        return ComparisonPath(obj.base_pose_planar(), obj.t, name=name or "trajectory")
    if callable(getattr(obj, "pose", None)):
        return ComparisonPath(obj.pose(), getattr(obj, "t", None),
                              name=name or type(obj).__name__.replace("Trajectory", "").lower() or "path")
    if isinstance(obj, (str, Path)):
        return load_comparison_path(obj)
    return ComparisonPath(np.asarray(obj, dtype=float), None, name=name or "path")


def _is_number_row(line: str) -> bool:
    try:
        [float(x) for x in line.strip().split(",")]
        return True
    except ValueError:
        return False


# --------------------------------------------------------------------------------------
# Terrain: an object with height(x, y), or a description (dict) as found in Trajectory.meta
# --------------------------------------------------------------------------------------

TERRAIN_KINDS = ("flat", "slope", "heightmap")


def terrain_height_function(terrain):
    """Return ``h(x, y) -> z`` [m] (NumPy arrays in and out) for a terrain.

    ``terrain`` may be:

    - None (flat, z = 0), or an object with a ``height(x, y)`` method
      (:class:`rover_dyn.terrain.Terrain`: Flat, Slope, HeightMap);
    - a spec string as :func:`rover_dyn.terrain.parse_terrain` reads it:
      ``"flat[:z0]"``, ``"slope:<deg>[:<uphill_yaw_deg>]"``;
    - a description dict, as ``Terrain.describe()`` writes into ``Trajectory.meta``:
      ``{"kind": "flat", "z0": m}``;
      ``{"kind": "slope", "angle_deg" | "angle": ..., "uphill_yaw_deg" | "uphill_yaw": ..., "z0": m}``
      (a plane rising at the slope angle towards the azimuth uphill_yaw, 0 = +x);
      ``{"kind": "heightmap", "heights": (nx, ny), "dx": m, "dy": m, "x0": m, "y0": m}``
      (the fields of ``HeightMap``; a description without ``heights`` cannot be drawn).
    """
    if terrain is None:
        return lambda x, y: np.zeros(np.broadcast(x, y).shape)
    height = getattr(terrain, "height", None)
    if callable(height):
        def h(x, y):
            z = np.asarray(height(np.asarray(x, float), np.asarray(y, float)), dtype=float)
            if z.shape != np.broadcast(x, y).shape:  # a scalar-only height function
                z = np.vectorize(lambda a, b: float(height(a, b)))(x, y)
            return z
        return h
    if isinstance(terrain, str):
        if ":" in terrain:
            try:
                from .terrain import parse_terrain
            except ImportError as exc:
                raise DataError(f"terrain spec {terrain!r} needs rover_dyn.terrain ({exc})") from exc
            return terrain_height_function(parse_terrain(terrain))
        terrain = {"kind": terrain}
    if not isinstance(terrain, dict):
        raise DataError(f"terrain must be None, a spec string, a description dict or an object "
                        f"with height(x, y); got {type(terrain).__name__}")
    kind = str(terrain.get("kind", terrain.get("type", "flat"))).lower()
    z0 = float(terrain.get("z0", 0.0))
    if kind == "flat":
        return lambda x, y: np.full(np.broadcast(x, y).shape, z0)
    if kind == "slope":
        angle = _angle(terrain, "angle", "slope terrain", required=True)
        if not abs(angle) < math.pi / 2:
            raise ParameterError("angle", angle, "(-pi/2, pi/2) rad", "slope terrain")
        yaw = _angle(terrain, "uphill_yaw", "slope terrain", required=False)
        gx, gy = math.tan(angle) * math.cos(yaw), math.tan(angle) * math.sin(yaw)
        return lambda x, y: z0 + gx * np.asarray(x, float) + gy * np.asarray(y, float)
    if kind == "heightmap":
        if "heights" not in terrain:
            raise DataError("the heightmap description has no 'heights' (Terrain.describe() "
                            "keeps only its shape), so it cannot be drawn; pass the HeightMap "
                            "itself: terrain=HeightMap(...)")
        heights = np.asarray(terrain["heights"], dtype=float)
        try:
            dx, dy = float(terrain["dx"]), float(terrain["dy"])
        except KeyError as exc:
            raise DataError(f"heightmap description needs 'dx' and 'dy' [m]; missing {exc}") from None
        if heights.ndim != 2 or min(heights.shape) < 2 or not (dx > 0 and dy > 0):
            raise DataError(f"heightmap needs heights (nx, ny) with nx, ny >= 2 and dx, dy > 0; "
                            f"got shape {heights.shape}, dx={dx}, dy={dy}")
        gx = float(terrain.get("x0", 0.0)) + dx * np.arange(heights.shape[0])
        gy = float(terrain.get("y0", 0.0)) + dy * np.arange(heights.shape[1])
        return lambda x, y: _bilinear(gx, gy, heights.T, np.asarray(x, float), np.asarray(y, float))
    raise UnknownNameError("terrain kind", kind, TERRAIN_KINDS)


def _angle(desc: dict, name: str, context: str, required: bool) -> float:
    """Angle ``name`` [rad] from a description holding ``name`` [rad] or ``name_deg`` [deg]."""
    if name in desc:
        return float(desc[name])
    if f"{name}_deg" in desc:
        return math.radians(float(desc[f"{name}_deg"]))
    if required:
        raise DataError(f"{context} needs '{name}' [rad] or '{name}_deg' [deg]")
    return 0.0


def _bilinear(gx, gy, gz, x, y):
    x = np.clip(x, gx[0], gx[-1])
    y = np.clip(y, gy[0], gy[-1])
    i = np.clip(np.searchsorted(gx, x) - 1, 0, gx.size - 2)
    j = np.clip(np.searchsorted(gy, y) - 1, 0, gy.size - 2)
    tx = (x - gx[i]) / (gx[i + 1] - gx[i])
    ty = (y - gy[j]) / (gy[j + 1] - gy[j])
    return ((1 - tx) * (1 - ty) * gz[j, i] + tx * (1 - ty) * gz[j, i + 1]
            + (1 - tx) * ty * gz[j + 1, i] + tx * ty * gz[j + 1, i + 1])


def meta_value(meta: dict, key: str):
    """``meta[key]``, or ``meta["scenario"][key]`` as :func:`rover_dyn.rollout.simulate`
    writes it (``Scenario.describe()``); None when absent."""
    if not isinstance(meta, dict):
        return None
    if meta.get(key) is not None:
        return meta[key]
    scenario = meta.get("scenario")
    return scenario.get(key) if isinstance(scenario, dict) else None


def terrain_from_meta(meta: dict):
    """The terrain a trajectory was computed on, from its meta (absent: flat)."""
    return meta_value(meta, "terrain")


def _grid_mesh(h, x_bounds, y_bounds, cells: int):
    """Vertices (K, 3), faces (F, 3) and vertex colours (K, 3) of the surface z = h(x, y)."""
    (x0, x1), (y0, y1) = x_bounds, y_bounds
    longer = max(x1 - x0, y1 - y0)
    nx = max(2, int(round(cells * (x1 - x0) / longer)) + 1)
    ny = max(2, int(round(cells * (y1 - y0) / longer)) + 1)
    X, Y = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny))
    Z = np.asarray(h(X, Y), dtype=float)
    if not np.all(np.isfinite(Z)):
        raise DataError("terrain height is not finite over the drawn area")
    vertices = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    # sand colour, a checker of two tones so that motion over flat ground is visible
    checker = ((np.floor(X.ravel() / 0.5) + np.floor(Y.ravel() / 0.5)) % 2)[:, None]
    sand = np.array([0.83, 0.72, 0.53]) * (1 - checker) + np.array([0.76, 0.64, 0.46]) * checker
    span = Z.max() - Z.min()
    if span > 1e-9:  # shade by height so that relief is visible
        sand = sand * (0.85 + 0.15 * ((Z.ravel() - Z.min()) / span)[:, None])
    return vertices, faces, sand


# --------------------------------------------------------------------------------------
# Geometry helpers (primitive meshes built here, so that they scale along one axis)
# --------------------------------------------------------------------------------------

def _arrow_mesh(shaft_radius: float, sides: int = 12):
    """Unit-length arrow along +z from the origin: shaft to z = 0.75, cone to z = 1.
    Radii in [m] (not scaled by the length)."""
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    r_s, r_h = shaft_radius, 2.5 * shaft_radius
    verts = [np.column_stack([r_s * ring, np.zeros(sides)]),         # 0: shaft bottom
             np.column_stack([r_s * ring, np.full(sides, 0.75)]),    # 1: shaft top
             np.column_stack([r_h * ring, np.full(sides, 0.75)]),    # 2: head base
             np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.75]])]
    vertices = np.vstack(verts)
    tip, bottom, head_c = 3 * sides, 3 * sides + 1, 3 * sides + 2
    faces = []
    for k in range(sides):
        n = (k + 1) % sides
        faces += [[k, n, sides + n], [k, sides + n, sides + k]]          # shaft side
        faces += [[bottom, n, k]]                                        # bottom cap
        faces += [[2 * sides + k, 2 * sides + n, tip]]                   # cone
        faces += [[head_c, 2 * sides + n, 2 * sides + k]]                # head base
    return vertices, np.array(faces)


def _disc_mesh(sides: int = 24):
    """Unit-radius disc in the x-y plane, 2 mm thick (z in [0, 0.002] m)."""
    ang = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    ring = np.column_stack([np.cos(ang), np.sin(ang)])
    vertices = np.vstack([np.column_stack([ring, np.zeros(sides)]),
                          np.column_stack([ring, np.full(sides, 0.002)]),
                          [[0, 0, 0], [0, 0, 0.002]]])
    c0, c1 = 2 * sides, 2 * sides + 1
    faces = []
    for k in range(sides):
        n = (k + 1) % sides
        faces += [[c1, sides + k, sides + n], [c0, n, k], [k, n, sides + n], [k, sides + n, sides + k]]
    return vertices, np.array(faces)


def _ribbon_mesh(xy, z, width):
    """A flat strip of ``width`` [m] along the polyline ``xy`` (M, 2) at heights ``z`` (M,)."""
    d = np.gradient(xy, axis=0)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    norm[norm < 1e-12] = 1.0
    side = np.column_stack([-d[:, 1], d[:, 0]]) / norm * (width / 2)
    left = np.column_stack([xy + side, z])
    right = np.column_stack([xy - side, z])
    vertices = np.vstack([left, right])
    m = xy.shape[0]
    k = np.arange(m - 1)
    faces = np.concatenate([np.column_stack([k, m + k, m + k + 1]),
                            np.column_stack([k, m + k + 1, k + 1])])
    return vertices, faces


def _quat_z_to(direction):
    """(K, 4) quaternions (x, y, z, w) rotating +z onto each row of ``direction`` (K, 3)."""
    d = np.asarray(direction, dtype=float)
    n = np.linalg.norm(d, axis=1, keepdims=True)
    u = np.divide(d, n, out=np.tile([0.0, 0.0, 1.0], (d.shape[0], 1)), where=n > 1e-12)
    q = np.column_stack([-u[:, 1], u[:, 0], np.zeros(len(u)), 1.0 + u[:, 2]])
    qn = np.linalg.norm(q, axis=1, keepdims=True)
    flip = qn[:, 0] < 1e-9  # direction = -z: half turn about x
    q[flip] = [1.0, 0.0, 0.0, 0.0]
    qn[flip] = 1.0
    return q / qn


def _slip_colors(slip):
    """RGB in [0, 1] for |slip|: green (0) -> yellow (0.5) -> red (>= 1)."""
    a = np.clip(np.abs(np.nan_to_num(slip)), 0.0, 1.0)
    r = np.clip(2 * a, 0, 1)
    g = np.clip(2 * (1 - a), 0, 1) * 0.8
    return np.stack([r, g, np.full_like(a, 0.1)], axis=-1)


def _yaw_quat(yaw):
    """(K, 4) quaternions (x, y, z, w) of a rotation by ``yaw`` [rad] about +z."""
    yaw = np.asarray(yaw, dtype=float)
    return np.column_stack([np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2), np.cos(yaw / 2)])


def keyframe_indices(t, fps: float = DEFAULT_FPS) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices and keyframe times [s] of a replay at ``fps`` [1/s]: one keyframe per
    1/fps of trajectory time (nearest sample), from t[0] to t[-1]."""
    t = np.asarray(t, dtype=float)
    if not (fps > 0 and math.isfinite(fps)):
        raise ParameterError("fps", fps, "> 0, finite", "replay")
    if t.ndim != 1 or t.size == 0:
        raise DataError(f"trajectory times must be a non-empty (N,) array; got shape {t.shape}")
    if np.any(np.diff(t) < 0):
        raise DataError(f"trajectory times decrease at row {int(np.argmax(np.diff(t) < 0)) + 1}")
    n_frames = int(math.floor((t[-1] - t[0]) * fps + 1e-9)) + 1
    tk = t[0] + np.arange(n_frames) / fps
    i = np.clip(np.searchsorted(t, tk), 1, max(t.size - 1, 1))
    if t.size > 1:
        i = np.where(np.abs(t[i - 1] - tk) <= np.abs(t[i] - tk), i - 1, i)
    else:
        i = np.zeros(n_frames, dtype=int)
    return i.astype(int), tk


# --------------------------------------------------------------------------------------
# Scene recorder: meshcat's server-side scene tree, in-process (no sockets)
# --------------------------------------------------------------------------------------

class SceneRecorder:
    """A drop-in for ``meshcat.visualizer.ViewerWindow`` that records commands in a scene
    tree with the same semantics as ``meshcat.servers.zmqserver.ZMQWebSocketBridge`` and
    exports it with :meth:`get_scene` as the same self-contained HTML (viewer JavaScript
    inlined, every command embedded), without starting a server. One difference, on
    purpose: animations are replayed last (see :meth:`commands`)."""

    def __init__(self):
        _require_meshcat()
        from meshcat.servers.tree import SceneTree
        self.tree = SceneTree()
        self.web_url = None
        self.zmq_url = None
        self.n_commands = 0

    def send(self, command):
        from meshcat.servers.tree import SceneTree, find_node

        data = command.lower()
        packed = _packb(data)
        cmd = data["type"]
        path = [p for p in data["path"].split("/") if p]
        node = find_node(self.tree, path)
        self.n_commands += 1
        if cmd == "set_transform":
            node.transform = packed
        elif cmd == "set_object":
            node.object = packed
            node.properties = []
        elif cmd == "set_property":
            node.properties.append(packed)
        elif cmd == "set_animation":
            node.animation = packed
        elif cmd == "delete":
            if path:
                parent = find_node(self.tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self.tree = SceneTree()
        else:
            raise ViewerServerError(f"SceneRecorder cannot record a {cmd!r} command")

    def commands(self) -> list[bytes]:
        """The recorded commands (msgpack bytes) in the order meshcat's server replays them,
        except that animations come last: meshcat's server sends the root's animation
        first, which binds its tracks before the objects exist, so tracks on an object's
        own properties (the force arrows' ``material.color``) would bind to a placeholder."""
        from meshcat.servers.tree import walk
        out, animations = [], []
        for node in walk(self.tree):
            if node.object is not None:
                out.append(node.object)
            out.extend(node.properties)
            if node.transform is not None:
                out.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return out + animations

    def get_scene(self) -> str:
        """The HTML of meshcat's static export (``ZMQWebSocketBridge.handle_zmq('get_scene')``)."""
        from meshcat.servers.zmqserver import VIEWER_ROOT, create_command
        drawing_commands = "".join(create_command(c) for c in self.commands())
        with open(os.path.join(VIEWER_ROOT, "main.min.js")) as fh:
            mainminjs = fh.read()
        return _STATIC_HTML.format(mainminjs=mainminjs, commands=drawing_commands)

    def wait(self):
        return "ok"

    def close(self):
        pass


def _packb(data) -> bytes:
    """msgpack bytes of a lowered meshcat command, as meshcat's ``umsgpack.packb`` writes
    them; with the C ``msgpack`` package when present (30x faster on long animations)."""
    import umsgpack
    try:
        import msgpack
    except ImportError:
        return umsgpack.packb(data)

    def default(obj):
        if isinstance(obj, umsgpack.Ext):  # meshcat's typed arrays
            return msgpack.ExtType(obj.type, obj.data)
        if isinstance(obj, np.generic):
            return obj.item()
        raise TypeError(f"cannot pack {type(obj).__name__}")

    return msgpack.packb(data, default=default, use_bin_type=True)


# Copied from meshcat 0.3.2 meshcat/servers/zmqserver.py (get_scene), so that the export
# matches meshcat's own; a test checks it against a live server's static_html().
_STATIC_HTML = """
                <!DOCTYPE html>
                <html>
                    <head> <meta charset=utf-8> <title>MeshCat</title> </head>
                    <body>
                        <div id="meshcat-pane">
                        </div>
                        <script>
                            {mainminjs}
                        </script>
                        <script>
                            var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
                            {commands}
                        </script>
                         <style>
                            body {{margin: 0; }}
                            #meshcat-pane {{
                                width: 100vw;
                                height: 100vh;
                                overflow: hidden;
                            }}
                        </style>
                        <script id="embedded-json"></script>
                    </body>
                </html>
            """


def scene_paths(html: str) -> list[str]:
    """The meshcat paths of every command embedded in a static export (for inspection)."""
    import re
    import umsgpack
    paths = []
    for b64 in re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html):
        data = umsgpack.unpackb(base64.b64decode(b64))
        if data.get("type") == "set_animation":
            paths.extend(a["path"] for a in data["animations"])
        else:
            paths.append(data.get("path", ""))
    return paths


# --------------------------------------------------------------------------------------
# The robot and the scene
# --------------------------------------------------------------------------------------

def load_rover_visuals(urdf, nq: int | None = None):
    """Pinocchio model (free-flyer root, as in a Trajectory's ``q``) and visual model of a URDF.

    nq: the configuration size of the trajectory. When the full model differs (the rollout
    used a model with locked joints, see :func:`rover_dyn.vehicle.load_vehicle`), the joints
    that :mod:`rover_dyn.vehicle` locks are locked here too, at their neutral value.
    """
    pin, _ = _require_pin_visualizer()
    urdf = Path(urdf)
    if not urdf.exists():
        raise DataError(f"URDF file {urdf} does not exist")
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    visual_model = pin.buildGeomFromUrdf(model, str(urdf), pin.GeometryType.VISUAL,
                                         package_dirs=[str(urdf.parent)])
    if nq is not None and nq != model.nq:
        try:
            from .vehicle import load_vehicle
            locked = list(load_vehicle(urdf).locked_joints)
        except (ImportError, RoverDynError):
            locked = []
        if locked:
            ids = [model.getJointId(j) for j in locked]
            model, visual_model = pin.buildReducedModel(model, visual_model, ids, pin.neutral(model))
    return model, visual_model


def _check_trajectory(traj: Trajectory, model):
    n, w = traj.n_samples, len(traj.wheel_names)
    expected = {"q": (n, model.nq), "wheel_center": (n, w, 3), "wrench": (n, w, 6),
                "sinkage": (n, w), "slip": (n, w)}
    for name, shape in expected.items():
        got = np.shape(getattr(traj, name))
        if got != shape:
            hint = " (is the URDF the one the rollout used?)" if name == "q" else ""
            raise DataError(f"Trajectory.{name} has shape {got}; expected {shape}{hint}")
    if not np.all(np.isfinite(traj.q)):
        raise DataError(f"Trajectory.q is not finite (row {int(np.argwhere(~np.isfinite(traj.q))[0, 0])})")


@dataclass
class _Scales:
    force: float     # [m/N]
    sinkage: float   # [m/m]


def _scales(traj: Trajectory, style: SceneStyle) -> _Scales:
    fmag = np.linalg.norm(np.nan_to_num(traj.wrench[..., :3]), axis=-1)
    fmax = float(np.percentile(fmag, 99)) if fmag.size else 0.0
    hmax = float(np.nanmax(np.clip(traj.sinkage, 0, None))) if traj.sinkage.size else 0.0
    force = style.force_scale or (style.force_length / fmax if fmax > 1e-9 else 0.0)
    sink = style.sinkage_scale or (style.sinkage_radius / hmax if hmax > 1e-9 else 0.0)
    return _Scales(force, sink)


class _Scene:
    """Draws the static scene into a meshcat Visualizer and builds the replay animation."""

    def __init__(self, vis, urdf, traj: Trajectory, terrain=None, style: SceneStyle | None = None,
                 compare: ComparisonPath | None = None):
        self.pin, MeshcatVisualizer = _require_pin_visualizer()
        self.vis = vis
        self.traj = traj
        self.style = style or SceneStyle()
        self.compare = None if compare is None else comparison_path(compare)
        self.model, self.visual_model = load_rover_visuals(urdf, nq=int(np.shape(traj.q)[1]))
        _check_trajectory(traj, self.model)
        self.height = terrain_height_function(terrain)
        self.scales = _scales(traj, self.style)
        self.robot = MeshcatVisualizer(self.model, None, self.visual_model)
        self.robot.initViewer(viewer=vis)
        self.wheels = [w.replace("/", "_") for w in traj.wheel_names]

    # static content --------------------------------------------------------------------
    def draw(self):
        import meshcat.geometry as mg
        import meshcat.transformations as tf
        vis, traj, style = self.vis, self.traj, self.style
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)

        pose = traj.base_pose_planar()
        xy = [pose[:, :2], traj.wheel_center.reshape(-1, 3)[:, :2]]
        if self.compare is not None:
            xy.append(self.compare.pose[:, :2])
        xy = np.vstack(xy)
        lo, hi = xy.min(axis=0) - style.terrain_margin, xy.max(axis=0) + style.terrain_margin
        verts, faces, colors = _grid_mesh(self.height, (lo[0], hi[0]), (lo[1], hi[1]),
                                          style.terrain_cells)
        vis["terrain"].set_object(mg.TriangularMeshGeometry(verts, faces, color=colors),
                                  mg.MeshLambertMaterial(vertexColors=True))

        z_trail = self.height(pose[:, 0], pose[:, 1]) + 0.004
        verts, faces = _ribbon_mesh(pose[:, :2], z_trail, style.trail_width)
        vis["trail"].set_object(mg.TriangularMeshGeometry(verts, faces),
                                mg.MeshBasicMaterial(color=0x202020))

        self.robot.loadViewerModel(rootNodeName="rover")
        self.robot.display(traj.q[0])

        arrow_v, arrow_f = _arrow_mesh(style.arrow_radius)
        disc_v, disc_f = _disc_mesh()
        for w in self.wheels:
            vis[f"forces/{w}"].set_object(mg.TriangularMeshGeometry(arrow_v, arrow_f),
                                          mg.MeshLambertMaterial(color=0x2ca02c))
            vis[f"sinkage/{w}"].set_object(
                mg.TriangularMeshGeometry(disc_v, disc_f),
                mg.MeshBasicMaterial(color=0x7b3294, transparent=True, opacity=0.7))

        if self.compare is not None:
            c = self.compare
            z = self.height(c.pose[:, 0], c.pose[:, 1]) + 0.006
            verts, faces = _ribbon_mesh(c.pose[:, :2], z, style.trail_width)
            vis["compare/trail"].set_object(mg.TriangularMeshGeometry(verts, faces),
                                            mg.MeshBasicMaterial(color=c.color))
            # footprint of the compared vehicle: the rover's body box, translucent
            vis["compare/body"].set_object(
                mg.Box([0.6, 0.36, 0.05]),
                mg.MeshLambertMaterial(color=c.color, transparent=True, opacity=0.45))

        self._place(0)
        # meshcat 0.3.2's orbit camera always looks at the world origin, so the scene
        # (everything under /meshcat) is shifted to put the camera target there.
        if style.follow:
            target, scale = self._camera_target(np.array([0]))[0], 1.0
        else:
            target = np.append((lo + hi) / 2, float(self.height(*((lo + hi) / 2))))
            scale = max(1.0, 0.4 * float(np.max(hi - lo - 2 * style.terrain_margin)))
        vis.set_transform(tf.translation_matrix(-target))
        dx, dy, dz = scale * np.asarray(style.camera_offset, dtype=float)
        vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(dx), float(dz), float(-dy)])  # the camera node is y-up

    def _camera_target(self, idx):
        """(K, 3) points [m] the camera looks at: the base position on the terrain."""
        x, y = self.traj.q[idx, 0], self.traj.q[idx, 1]
        return np.column_stack([x, y, self.height(x, y)])

    # per-sample content -----------------------------------------------------------------
    def _wheel_state(self, idx):
        """Arrow and disc transforms of samples ``idx`` (K,): dict of (K, W, ...) arrays."""
        traj = self.traj
        return self._markers(traj.wheel_center[idx], traj.wrench[idx, :, :3], traj.slip[idx],
                             traj.sinkage[idx])

    def _markers(self, centre, force, slip, sinkage):
        """Arrow and disc transforms from wheel centres (K, W, 3) [m], soil forces (K, W, 3)
        [N] (world), slip ratios (K, W) and sinkages (K, W) [m]."""
        s = self.scales
        centre = np.asarray(centre, dtype=float)
        force = np.nan_to_num(np.asarray(force, dtype=float))
        length = np.linalg.norm(force, axis=-1) * s.force       # (K, W) [m]
        quat = _quat_z_to(force.reshape(-1, 3)).reshape(*force.shape[:2], 4)
        h = np.clip(np.nan_to_num(np.asarray(sinkage, dtype=float)), 0.0, None)
        ground = self.height(centre[..., 0], centre[..., 1]) + 0.008
        disc_pos = np.concatenate([centre[..., :2], ground[..., None]], axis=-1)
        radius = np.maximum(h * s.sinkage, 1e-4)
        return dict(centre=centre, quat=quat, length=np.maximum(length, 1e-4),
                    color=_slip_colors(slip), disc_pos=disc_pos, radius=radius)

    def _compare_pose(self, times):
        c = self.compare
        t = c.t if c.t is not None else self.traj.t
        if t.shape[0] != c.pose.shape[0]:
            raise DataError(f"ComparisonPath has {c.pose.shape[0]} rows but {t.shape[0]} times; "
                            "pass ComparisonPath(pose, t)")
        x = np.interp(times, t, c.pose[:, 0])
        y = np.interp(times, t, c.pose[:, 1])
        yaw = np.interp(times, t, np.unwrap(c.pose[:, 2]))
        z = self.height(x, y) + 0.15
        return np.column_stack([x, y, z]), _yaw_quat(yaw)

    def _place(self, k: int, st=None):
        """Set every animated node to sample ``k`` (static scene, live view); ``st``:
        marker state from :meth:`_markers` instead of the sample's."""
        import meshcat.transformations as tf
        st = st if st is not None else self._wheel_state(np.array([k]))
        for j, w in enumerate(self.wheels):
            T = tf.translation_matrix(st["centre"][0, j]) @ _quat_matrix(st["quat"][0, j])
            T = T @ np.diag([1.0, 1.0, st["length"][0, j], 1.0])
            self.vis[f"forces/{w}"].set_transform(T)
            self.vis[f"forces/{w}"].set_property("color", [*map(float, st["color"][0, j]), 1.0])
            r = st["radius"][0, j]
            self.vis[f"sinkage/{w}"].set_transform(
                tf.translation_matrix(st["disc_pos"][0, j]) @ np.diag([r, r, 1.0, 1.0]))
        if self.compare is not None and k is not None:
            pos, quat = self._compare_pose(np.array([self.traj.t[k]]))
            self.vis["compare/body"].set_transform(tf.translation_matrix(pos[0]) @ _quat_matrix(quat[0]))

    def show(self, k: int):
        self.show_state(self.traj.q[k], k=k)

    def show_state(self, q, wheel_center=None, force=None, slip=None, sinkage=None, k=None):
        """Draw configuration ``q``; with wheel centres (W, 3) [m], soil forces (W, 3) [N],
        slips (W,) and sinkages (W,) [m], the wheel markers too (``k``: a sample index)."""
        import meshcat.transformations as tf
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise DataError(f"q must be a finite ({self.model.nq},) configuration; got shape {q.shape}")
        self.robot.display(q)
        if k is not None:
            self._place(k)
        elif wheel_center is not None and force is not None:
            w = len(self.wheels)
            zeros = np.zeros((1, w))
            st = self._markers(np.reshape(wheel_center, (1, w, 3)), np.reshape(force, (1, w, 3)),
                               zeros if slip is None else np.reshape(slip, (1, w)),
                               zeros if sinkage is None else np.reshape(sinkage, (1, w)))
            self._place(None, st)
        if self.style.follow:
            x, y = q[0], q[1]
            target = np.array([x, y, float(self.height(np.array([x]), np.array([y]))[0])])
            self.vis.set_transform(tf.translation_matrix(-target))

    # animation --------------------------------------------------------------------------
    def animation(self, fps: float = DEFAULT_FPS):
        """meshcat Animation of the whole trajectory, one keyframe per 1/fps [s]."""
        from meshcat.animation import Animation, AnimationClip
        pin, traj = self.pin, self.traj
        idx, tk = keyframe_indices(traj.t, fps)
        frames = np.arange(len(idx), dtype=np.float32)
        anim = Animation(default_framerate=fps)
        root = self.vis.path

        def clip(path, tracks):
            key = root.append(path) if path else root
            anim.clips[key] = AnimationClip(
                tracks={name: _ArrayTrack(name, jstype, frames, values)
                        for name, jstype, values in tracks}, fps=fps)

        # rover visuals: Pinocchio's joint placements, times each geometry's fixed placement
        pos, quat = self._visual_placements(idx)
        for g, obj in enumerate(self.visual_model.geometryObjects):
            clip(self.robot.getViewerNodeName(obj, pin.GeometryType.VISUAL),
                 [("position", "vector3", pos[:, g]), ("quaternion", "quaternion", quat[:, g])])

        st = self._wheel_state(idx)
        ones = np.ones(len(idx))
        for j, w in enumerate(self.wheels):
            clip(f"forces/{w}", [("position", "vector3", st["centre"][:, j]),
                                 ("quaternion", "quaternion", st["quat"][:, j]),
                                 ("scale", "vector3", np.column_stack([ones, ones, st["length"][:, j]]))])
            # the mesh itself (child "<object>") carries the material: colour = slip
            clip(f"forces/{w}/<object>", [("material.color", "color", st["color"][:, j])])
            r = st["radius"][:, j]
            clip(f"sinkage/{w}", [("position", "vector3", st["disc_pos"][:, j]),
                                  ("scale", "vector3", np.column_stack([r, r, ones]))])
        if self.compare is not None:
            cpos, cquat = self._compare_pose(tk)
            clip("compare/body", [("position", "vector3", cpos), ("quaternion", "quaternion", cquat)])
        if self.style.follow:  # shift the scene so that the rover stays at the origin
            clip("", [("position", "vector3", -self._camera_target(idx))])
        return anim

    def _visual_placements(self, idx):
        """World positions (K, G, 3) [m] and quaternions (K, G, 4) (x, y, z, w) of every
        visual geometry at samples ``idx``: oMg = oMi(q) * iMg, oMi by forward kinematics."""
        pin, model, data = self.pin, self.model, self.robot.data
        geoms = self.visual_model.geometryObjects
        joints = sorted({g.parentJoint for g in geoms})
        col = {j: c for c, j in enumerate(joints)}
        R = np.empty((len(idx), len(joints), 3, 3))
        p = np.empty((len(idx), len(joints), 3))
        for f, i in enumerate(idx):
            pin.forwardKinematics(model, data, self.traj.q[i])
            for c, j in enumerate(joints):
                R[f, c] = data.oMi[j].rotation
                p[f, c] = data.oMi[j].translation
        parent = np.array([col[g.parentJoint] for g in geoms])
        R_ig = np.array([g.placement.rotation for g in geoms])          # (G, 3, 3)
        p_ig = np.array([g.placement.translation for g in geoms])       # (G, 3)
        R_og = np.einsum("kgab,gbc->kgac", R[:, parent], R_ig)
        p_og = np.einsum("kgab,gb->kga", R[:, parent], p_ig) + p[:, parent]
        return p_og, _quat_from_matrices(R_og)


class _ArrayTrack:
    """A meshcat animation track lowered as typed arrays (``times``, ``values``) instead of
    meshcat's list of ``{time, value}`` keys: three.js reads both forms, this one packs
    ~20x faster and ~3x smaller. ``values``: (K, n) array, one row per key [SI units]."""

    __slots__ = ["name", "jstype", "frames", "values"]

    def __init__(self, name, jstype, frames, values):
        self.name, self.jstype = name, jstype
        self.frames = np.asarray(frames, dtype=np.float32)
        self.values = np.asarray(values, dtype=float).reshape(len(self.frames), -1)

    def lower(self):
        import umsgpack
        return {"name": "." + self.name, "type": self.jstype,
                "times": umsgpack.Ext(0x17, self.frames.tobytes()),  # Float32Array
                "values": umsgpack.Ext(0x17, self.values.astype(np.float32).tobytes())}


def _quat_from_matrices(R):
    """Unit quaternions (..., 4) as (x, y, z, w) of rotation matrices (..., 3, 3)
    (Shepperd's method: divide by the largest of 4w², 4x², 4y², 4z², so any angle works)."""
    R = np.asarray(R, dtype=float)
    shape = R.shape[:-2]
    R = R.reshape(-1, 3, 3)
    m = lambda a, b: R[:, a, b]  # noqa: E731
    trace = m(0, 0) + m(1, 1) + m(2, 2)
    pick = np.argmax(np.stack([trace, m(0, 0), m(1, 1), m(2, 2)], axis=1), axis=1)
    q = np.empty((R.shape[0], 4))
    for case, (a, b, c) in enumerate([(None, None, None), (0, 1, 2), (1, 2, 0), (2, 0, 1)]):
        sel = pick == case
        if not sel.any():
            continue
        Rs = R[sel]
        if case == 0:
            s = 2.0 * np.sqrt(1.0 + trace[sel])                                   # 4w
            q[sel] = np.column_stack([(Rs[:, 2, 1] - Rs[:, 1, 2]) / s, (Rs[:, 0, 2] - Rs[:, 2, 0]) / s,
                                      (Rs[:, 1, 0] - Rs[:, 0, 1]) / s, s / 4])
        else:  # axis a dominant; (a, b, c) a cyclic permutation of (x, y, z)
            s = 2.0 * np.sqrt(np.maximum(1.0 + Rs[:, a, a] - Rs[:, b, b] - Rs[:, c, c], 1e-300))
            out = np.empty((sel.sum(), 4))
            out[:, a] = s / 4
            out[:, b] = (Rs[:, b, a] + Rs[:, a, b]) / s
            out[:, c] = (Rs[:, c, a] + Rs[:, a, c]) / s
            out[:, 3] = (Rs[:, c, b] - Rs[:, b, c]) / s
            q[sel] = out
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q.reshape(*shape, 4)


def _quat_matrix(q):
    """4x4 rotation matrix of a quaternion (x, y, z, w)."""
    import meshcat.transformations as tf
    x, y, z, w = q
    return tf.quaternion_matrix([w, x, y, z])


# --------------------------------------------------------------------------------------
# Self-contained HTML replay
# --------------------------------------------------------------------------------------

def replay_html(traj: Trajectory, urdf=None, terrain="meta", style: SceneStyle | None = None,
                compare=None, fps: float = DEFAULT_FPS,
                show_rover: bool = True) -> str:
    """HTML text of a self-contained replay (see :func:`write_html`)."""
    meshcat = _require_meshcat()
    urdf = _resolve_urdf(traj, urdf)
    if isinstance(terrain, str) and terrain == "meta":
        terrain = terrain_from_meta(traj.meta)
    recorder = SceneRecorder()
    vis = meshcat.Visualizer(window=recorder)
    scene = _Scene(vis, urdf, traj, terrain, style, compare)
    scene.draw()
    vis.set_animation(scene.animation(fps), play=True, repetitions=math.inf)  # loop (three.js: Infinity)
    if not show_rover:  # an empty-scene reference for tests: same scene, rover hidden
        vis["rover"].set_property("visible", False)
    html = vis.static_html()
    return html.replace('<script id="embedded-json">',
                        _legend_html(traj, scene.scales, scene.compare) + '<script id="embedded-json">', 1)


def _legend_html(traj: Trajectory, scales: _Scales, compare) -> str:
    """A small fixed caption: what the arrows, discs and trails mean, with their scales."""
    import html as _html
    name = traj.meta.get("name") or f"{traj.meta.get('vehicle', 'rover')} rollout"
    rows = [f"{_html.escape(str(name))}: {traj.t[-1] - traj.t[0]:.1f} s, {len(traj.wheel_names)} wheels"]
    if scales.force > 0:
        rows.append(f"arrow: soil force on the wheel, 0.1 m = {0.1 / scales.force:.0f} N; "
                    "colour = |slip| (green 0, yellow 0.5, red 1)")
    if scales.sinkage > 0:
        rows.append(f"purple disc: sinkage, radius 0.1 m = {1000 * 0.1 / scales.sinkage:.0f} mm")
    rows.append("black ribbon: base path")
    if compare is not None:
        rows.append(f"blue ribbon and box: {_html.escape(compare.name)}")
    return ('<div id="rover-dyn-legend" style="position:fixed;left:8px;bottom:8px;padding:4px 8px;'
            'background:rgba(255,255,255,0.8);font:12px sans-serif;border-radius:4px;'
            'pointer-events:none">' + "<br>".join(rows) + "</div>")


def write_html(traj: Trajectory, path, urdf=None, terrain="meta", style: SceneStyle | None = None,
               compare=None, fps: float = DEFAULT_FPS,
               show_rover: bool = True) -> Path:
    """Write a self-contained HTML replay of ``traj`` to ``path`` (atomically); return it.

    The file holds meshcat's viewer and the whole scene with its animation (one keyframe
    per 1/fps [s], looping); it plays offline in any WebGL browser, no server.

    urdf: the rover's URDF; None reads ``traj.meta["urdf"]`` (or ``meta["scenario"]["urdf"]``,
    as written by :func:`rover_dyn.rollout.simulate`; relative paths are tried against the
    repository too). terrain: "meta" reads the terrain description from the meta the same
    way; otherwise see :func:`terrain_height_function`.
    show_rover=False draws the same scene without the rover (a reference for tests).
    compare: an optional second path, drawn as a blue ribbon with a box moving along it:
    a :class:`ComparisonPath`, a BicycleTrajectory, a Trajectory, an (M, 3) x, y, yaw array
    or a file (see :func:`comparison_path`).
    """
    html = replay_html(traj, urdf, terrain, style, compare, fps, show_rover)
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(html, encoding="utf-8")
    tmp.replace(path)
    return path


def _resolve_urdf(traj: Trajectory, urdf):
    if urdf is None:
        urdf = meta_value(traj.meta, "urdf")
        if urdf is None:
            raise DataError("no URDF given and Trajectory.meta has no 'urdf' (nor "
                            "meta['scenario']['urdf']); pass urdf=... (--urdf)")
    urdf = Path(urdf)
    if not urdf.exists() and not urdf.is_absolute():
        repo_root = Path(__file__).resolve().parent.parent
        if (repo_root / urdf).exists():
            urdf = repo_root / urdf
    if not urdf.exists():
        raise DataError(f"URDF file {urdf} does not exist")
    return urdf


# --------------------------------------------------------------------------------------
# Live view: a meshcat server on 127.0.0.1
# --------------------------------------------------------------------------------------

# Run in a child process: meshcat's server, with its HTTP server bound to 127.0.0.1 only
# (meshcat 0.3.2 itself listens on every interface) and ZeroMQ on a 127.0.0.1 port chosen
# by the OS. Prints "ready <zmq_url> <web_url>" or "port-in-use <port>". It exits when the
# Python process that started it is gone, even if that one was killed.
_SERVER_SCRIPT = r"""
import os, sys, threading, time, zmq
from meshcat.servers.zmqserver import ZMQWebSocketBridge

class LocalBridge(ZMQWebSocketBridge):
    def make_app(self):
        app = super().make_app()
        listen = app.listen
        app.listen = lambda port, **kw: listen(port, address="127.0.0.1", **kw)
        return app

    def send_scene(self, websocket):
        # as meshcat's, but animations last, so that tracks bind to the real objects
        from meshcat.servers.tree import walk
        animations = []
        for node in walk(self.tree):
            if node.object is not None:
                websocket.write_message(node.object, binary=True)
            for p in node.properties:
                websocket.write_message(p, binary=True)
            if node.transform is not None:
                websocket.write_message(node.transform, binary=True)
            if node.animation is not None:
                animations.append(node.animation)
        for a in animations:
            websocket.write_message(a, binary=True)

def exit_with_parent(parent=os.getppid()):
    while os.getppid() == parent:  # reparented: the Python that started us is gone
        time.sleep(0.5)
    os._exit(0)

threading.Thread(target=exit_with_parent, daemon=True).start()
port = int(sys.argv[1])
try:
    bridge = LocalBridge(zmq_url="tcp://127.0.0.1:*", host="127.0.0.1", port=port)
except OSError as exc:
    print("port-in-use", port, exc, flush=True)
    sys.exit(3)
zmq_url = bridge.zmq_socket.getsockopt(zmq.LAST_ENDPOINT).decode()
print("ready", zmq_url, bridge.web_url, flush=True)
bridge.run()
"""


def free_port(host: str = LOCALHOST) -> int:
    """A TCP port free on ``host`` right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _port_is_free(port: int, host: str = LOCALHOST) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


class MeshcatServer:
    """A meshcat server (child process) on 127.0.0.1.

    port: the HTTP port of the viewer page; None picks a free one (and another if that
    one is taken meanwhile, saying so); a given port that is taken raises ParameterError.
    """

    def __init__(self, port: int | None = None, timeout: float = 20.0, log=sys.stderr):
        _require_meshcat()
        if port is not None and not (isinstance(port, int) and 1 <= port <= 65535):
            raise ParameterError("port", port, "integer in [1, 65535]", "meshcat server")
        self.proc = None
        attempts = 1 if port is not None else 5
        for _ in range(attempts):
            chosen = port if port is not None else free_port()
            if port is not None and not _port_is_free(port):
                raise ParameterError("port", port, f"a free TCP port on {LOCALHOST} (port {port} "
                                     "is taken; pass another --port, or omit it to pick a free one)",
                                     "meshcat server")
            status = self._start(chosen, timeout)
            if status == "ready":
                import atexit
                atexit.register(self.close)
                return
            if port is not None:
                raise ParameterError("port", port, f"a free TCP port on {LOCALHOST} (port {port} "
                                     "is taken; pass another --port, or omit it to pick a free one)",
                                     "meshcat server")
            print(f"rover-dyn view: port {chosen} on {LOCALHOST} is taken, trying another",
                  file=log)
        raise ViewerServerError(f"no free port found on {LOCALHOST} after {attempts} attempts")

    def _start(self, port: int, timeout: float) -> str:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen([sys.executable, "-u", "-c", _SERVER_SCRIPT, str(port)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                     text=True, start_new_session=True)
        deadline = time.monotonic() + timeout
        import selectors
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if not sel.select(timeout=0.2):
                if self.proc.poll() is not None:
                    break
                continue
            line = self.proc.stdout.readline()
            if not line:
                break
            words = line.split()
            if words and words[0] == "ready":
                self.zmq_url, self.web_url = words[1], words[2]
                self.port = port
                return "ready"
            if words and words[0] == "port-in-use":
                self.proc.wait(timeout=5)
                return "port-in-use"
        err = ""
        if self.proc.poll() is not None:
            err = self.proc.stderr.read()
        self.close()
        raise ViewerServerError(f"the meshcat server did not start within {timeout} s:\n{err[-2000:]}")

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc is not None:
            for stream in (self.proc.stdout, self.proc.stderr):
                if stream:
                    stream.close()


class LiveView:
    """The rover in a browser, live: a meshcat server on 127.0.0.1 and Pinocchio's
    MeshcatVisualizer drawing into it. Open :attr:`url` in a browser.

    >>> with LiveView(traj, "urdf/rover4.urdf") as view:   # doctest: +SKIP
    ...     view.replay()            # the browser plays the trajectory (60 fps keyframes)
    ...     view.stream(speed=1.0)   # or: Python sends each state in real time
    """

    def __init__(self, traj: Trajectory, urdf=None, terrain="meta", port: int | None = None,
                 style: SceneStyle | None = None, compare=None):
        meshcat = _require_meshcat()
        urdf = _resolve_urdf(traj, urdf)
        if isinstance(terrain, str) and terrain == "meta":
            terrain = terrain_from_meta(traj.meta)
        self.server = MeshcatServer(port)
        try:
            import contextlib
            import io
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
                self.vis = meshcat.Visualizer(zmq_url=self.server.zmq_url)
            self.scene = _Scene(self.vis, urdf, traj, terrain, style, compare)
            self.scene.draw()
        except BaseException:
            self.server.close()
            raise
        self.traj = traj

    @property
    def url(self) -> str:
        """Address of the viewer page, http://127.0.0.1:PORT/static/."""
        return self.server.web_url

    @property
    def robot(self):
        """Pinocchio's MeshcatVisualizer of the rover."""
        return self.scene.robot

    def show(self, k: int):
        """Show sample ``k`` of the trajectory (rover, force arrows, sinkage discs)."""
        if not -self.traj.n_samples <= k < self.traj.n_samples:
            raise ParameterError("k", k, f"[0, {self.traj.n_samples})", "LiveView.show")
        self.scene.show(k)

    def show_state(self, q, wheel_center=None, force=None, slip=None, sinkage=None):
        """Draw any state, e.g. from inside a running rollout: configuration ``q`` (nq,),
        and optionally wheel centres (W, 3) [m], soil forces on the wheels (W, 3) [N, world],
        slip ratios (W,), sinkages (W,) [m]."""
        self.scene.show_state(q, wheel_center, force, slip, sinkage)

    def replay(self, fps: float = DEFAULT_FPS, repetitions: float = math.inf):
        """Send the replay animation; the browser plays it (``repetitions``: how many times; inf loops)."""
        self.vis.set_animation(self.scene.animation(fps), play=True, repetitions=repetitions)

    def stream(self, speed: float = 1.0, fps: float = 30.0):
        """Send the states from Python at ``speed`` times real time, ``fps`` [1/s] frames."""
        if not speed > 0:
            raise ParameterError("speed", speed, "> 0", "LiveView.stream")
        idx, tk = keyframe_indices(self.traj.t, fps)
        start = time.monotonic()
        for i, t in zip(idx, tk):
            delay = (t - tk[0]) / speed - (time.monotonic() - start)
            if delay > 0:
                time.sleep(delay)
            self.scene.show(int(i))

    def static_html(self) -> str:
        """meshcat's own static export of the live scene, asked from the server. (Unlike
        :func:`write_html`, meshcat puts the animation first, so the arrows keep the colour
        they had when the replay was sent.)"""
        return self.vis.static_html()

    def close(self):
        self.server.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def view(traj, urdf=None, terrain="meta", port: int | None = None, **kwargs) -> LiveView:
    """Open a live view of ``traj`` (a Trajectory or a path to its .npz) with the replay
    loaded and playing; return the LiveView (close it when done)."""
    if not isinstance(traj, Trajectory):
        traj = Trajectory.load_npz(traj)
    live = LiveView(traj, urdf, terrain, port, **kwargs)
    live.replay()
    return live


# --------------------------------------------------------------------------------------
# CLI: rover-dyn view
# --------------------------------------------------------------------------------------

def register_cli(subparsers):
    p = subparsers.add_parser(
        "view", help="show a saved trajectory in the browser (live) or write an HTML replay",
        description="Show a saved rollout (Trajectory .npz) in the browser with meshcat, or "
                    "write a self-contained HTML replay with --html.")
    p.add_argument("trajectory", metavar="TRAJ.npz", help="trajectory written by Trajectory.save_npz")
    p.add_argument("--urdf", help="rover URDF (default: the trajectory's meta['urdf'])")
    p.add_argument("--html", metavar="FILE", help="write a self-contained HTML replay and exit")
    p.add_argument("--port", type=int, help="HTTP port of the live viewer on 127.0.0.1 "
                   "(default: a free one)")
    p.add_argument("--fps", type=float, default=DEFAULT_FPS, help="replay keyframes per second")
    p.add_argument("--compare", metavar="FILE", help="second path to draw: trajectory .npz, "
                   ".npy (x, y, yaw or t, x, y, yaw), or .csv (e.g. a bicycle-model trajectory CSV)")
    p.add_argument("--terrain", metavar="SPEC", help="terrain to draw: flat[:z0] or "
                   "slope:<deg>[:<uphill_yaw_deg>] (default: the trajectory's meta)")
    p.add_argument("--stream", action="store_true", help="live: send states from Python in "
                   "real time instead of playing the replay in the browser")
    p.add_argument("--hold", type=float, default=None, metavar="SECONDS",
                   help="live: keep the server up this long, then exit (default: until Ctrl-C)")
    p.set_defaults(func=run)


def run(args) -> int:
    path = Path(args.trajectory)
    if not path.exists():
        raise DataError(f"trajectory file {path} does not exist")
    traj = Trajectory.load_npz(path)
    compare = load_comparison_path(args.compare) if args.compare else None
    terrain = args.terrain if args.terrain else "meta"
    if args.html:
        t0 = time.perf_counter()
        _require_meshcat()
        _require_pin_visualizer()
        t1 = time.perf_counter()
        out = write_html(traj, args.html, urdf=args.urdf, terrain=terrain, compare=compare, fps=args.fps)
        t2 = time.perf_counter()
        n_frames = len(keyframe_indices(traj.t, args.fps)[0])
        rollout = traj.meta.get("wall_s") if isinstance(traj.meta, dict) else None
        versus = f"; the rollout stepped for {rollout:.2f} s" if isinstance(rollout, (int, float)) else ""
        print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB, {n_frames} keyframes at "
              f"{args.fps:g} fps) in {t2 - t1:.2f} s (+{t1 - t0:.2f} s importing meshcat and "
              f"Pinocchio's visualiser){versus}")
        return 0
    live = LiveView(traj, args.urdf, terrain=terrain, port=args.port, compare=compare)
    try:
        print(f"meshcat viewer: {live.url}  (Ctrl-C to stop)", flush=True)
        if args.stream:
            live.stream()
        else:
            live.replay(args.fps)
        if args.hold is not None:
            time.sleep(args.hold)
        else:
            while True:
                time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        live.close()
    return 0
