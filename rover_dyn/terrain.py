"""Terrain: the undisturbed soil surface z = height(x, y) and its unit normal.

Three surfaces, each vectorised over points (arrays of any matching shape in, arrays of
that shape out; ``normal`` adds a trailing axis of 3):

* :class:`Flat`: z = z0.
* :class:`Slope`: an inclined plane through (0, 0, z0), rising along the heading
  ``uphill_yaw`` with slope angle ``angle`` (the classic planetary traverse case).
* :class:`HeightMap`: a regular grid of heights, bilinear between nodes, normals from the
  bilinear surface's own gradient (so height and normal are consistent); outside the grid
  the border value is held (flat continuation).

The dynamics uses them through :func:`contact_geometry`: for a wheel centre p and radius r
the sinkage is h = r - d, with d = (p_z - height(p_x, p_y)) n_z the distance from the centre
to the local tangent plane (exact for Flat and Slope); the contact-frame z axis is the
normal n. All lengths in [m], angles in [rad].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numba
import numpy as np

from .errors import DataError, ParameterError, UnknownNameError


def _finite(name: str, value, context: str) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ParameterError(name, value, "a finite number", context)
    return float(value)


class Terrain:
    """Base class: a surface z = height(x, y) with unit normal (pointing up)."""

    def height(self, x, y) -> np.ndarray:
        raise NotImplementedError

    def normal(self, x, y) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict:
        return {"kind": type(self).__name__}


def _shape(x, y) -> tuple:
    """The broadcast shape of x and y (their own when equal: broadcast_shapes is ~3 us)."""
    sx, sy = np.shape(x), np.shape(y)
    return sx if sx == sy else np.broadcast_shapes(sx, sy)


@dataclass(frozen=True)
class Flat(Terrain):
    """Horizontal ground at height z0 [m]."""

    z0: float = 0.0

    def __post_init__(self):
        _finite("z0", self.z0, "Flat")

    def height(self, x, y):
        return np.full(_shape(np.asarray(x, dtype=float), y), self.z0)

    def normal(self, x, y):
        n = np.zeros(_shape(x, y) + (3,))
        n[..., 2] = 1.0
        return n

    def describe(self):
        return {"kind": "flat", "z0": self.z0}


@dataclass(frozen=True)
class Slope(Terrain):
    """Inclined plane: z = z0 + tan(angle) (x cos(uphill_yaw) + y sin(uphill_yaw)).

    Attributes:
        angle: slope angle [rad], |angle| < pi/2 (the seed's regolith has phi = 37.2°;
            a rover cannot climb beyond it, but the surface itself accepts any angle).
        uphill_yaw: heading of steepest ascent in the world x–y plane [rad].
        z0: height at the origin [m].
    """

    angle: float
    uphill_yaw: float = 0.0
    z0: float = 0.0

    def __post_init__(self):
        a = _finite("angle", self.angle, "Slope")
        _finite("uphill_yaw", self.uphill_yaw, "Slope")
        _finite("z0", self.z0, "Slope")
        if not abs(a) < math.pi / 2:
            raise ParameterError("angle", self.angle, "|angle| < pi/2 [rad]", "Slope")

    @property
    def gradient(self) -> tuple[float, float]:
        t = math.tan(self.angle)
        return t * math.cos(self.uphill_yaw), t * math.sin(self.uphill_yaw)

    def height(self, x, y):
        gx, gy = self.gradient
        return self.z0 + gx * np.asarray(x, dtype=float) + gy * np.asarray(y, dtype=float)

    def normal(self, x, y):
        gx, gy = self.gradient
        n = np.empty(_shape(x, y) + (3,))
        inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
        n[..., 0] = -gx * inv
        n[..., 1] = -gy * inv
        n[..., 2] = inv
        return n

    def describe(self):
        return {
            "kind": "slope",
            "angle_deg": math.degrees(self.angle),
            "uphill_yaw_deg": math.degrees(self.uphill_yaw),
            "z0": self.z0,
        }


@dataclass(frozen=True)
class HeightMap(Terrain):
    """Heights on a regular grid, bilinear in between.

    Attributes:
        heights: (nx, ny) array, heights[i, j] at (x0 + i dx, y0 + j dy) [m].
        dx, dy: grid spacing [m], > 0.
        x0, y0: position of node (0, 0) [m].
    """

    heights: np.ndarray
    dx: float
    dy: float
    x0: float = 0.0
    y0: float = 0.0
    _h: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        h = np.array(self.heights, dtype=float)
        if h.ndim != 2 or h.shape[0] < 2 or h.shape[1] < 2:
            raise ParameterError("heights", f"shape {h.shape}", "a 2-D array of at least 2 x 2 nodes", "HeightMap")
        if not np.isfinite(h).all():
            raise ParameterError("heights", "non-finite entries", "finite heights [m]", "HeightMap")
        for name in ("dx", "dy"):
            if not _finite(name, getattr(self, name), "HeightMap") > 0.0:
                raise ParameterError(name, getattr(self, name), "> 0 [m]", "HeightMap")
        _finite("x0", self.x0, "HeightMap")
        _finite("y0", self.y0, "HeightMap")
        h.setflags(write=False)
        object.__setattr__(self, "_h", h)

    def _cell(self, x, y):
        nx, ny = self._h.shape
        u = np.clip((np.asarray(x, dtype=float) - self.x0) / self.dx, 0.0, nx - 1.0)
        w = np.clip((np.asarray(y, dtype=float) - self.y0) / self.dy, 0.0, ny - 1.0)
        i = np.minimum(np.floor(u).astype(int), nx - 2)
        j = np.minimum(np.floor(w).astype(int), ny - 2)
        return i, j, u - i, w - j

    def height(self, x, y):
        i, j, fu, fw = self._cell(x, y)
        h = self._h
        return (
            (1 - fu) * (1 - fw) * h[i, j]
            + fu * (1 - fw) * h[i + 1, j]
            + (1 - fu) * fw * h[i, j + 1]
            + fu * fw * h[i + 1, j + 1]
        )

    def normal(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        i, j, fu, fw = self._cell(x, y)
        h = self._h
        nx, ny = h.shape
        # gradient of the bilinear patch; zero along an axis where the point is clamped
        inside_x = ((x - self.x0) >= 0.0) & ((x - self.x0) <= (nx - 1) * self.dx)
        inside_y = ((y - self.y0) >= 0.0) & ((y - self.y0) <= (ny - 1) * self.dy)
        gx = ((1 - fw) * (h[i + 1, j] - h[i, j]) + fw * (h[i + 1, j + 1] - h[i, j + 1])) / self.dx * inside_x
        gy = ((1 - fu) * (h[i, j + 1] - h[i, j]) + fu * (h[i + 1, j + 1] - h[i + 1, j])) / self.dy * inside_y
        inv = 1.0 / np.sqrt(1.0 + gx * gx + gy * gy)
        return np.stack([-gx * inv, -gy * inv, inv], axis=-1)

    def describe(self):
        # the heights themselves, so that a saved trajectory can redraw its terrain
        return {
            "kind": "heightmap",
            "shape": list(self._h.shape),
            "dx": self.dx,
            "dy": self.dy,
            "x0": self.x0,
            "y0": self.y0,
            "min": float(self._h.min()),
            "max": float(self._h.max()),
            "heights": self._h.tolist(),
        }


def contact_geometry(terrain: Terrain, centers: np.ndarray, radius) -> tuple[np.ndarray, np.ndarray]:
    """Sinkage h (W,) [m] and unit normals n (W, 3) for wheel centres (W, 3) [m].

    h = r - (p_z - height(p_x, p_y)) n_z: r minus the distance from the centre to the
    tangent plane at the point below it (h <= 0: off the ground).
    """
    centers = np.asarray(centers, dtype=float)
    n = terrain.normal(centers[:, 0], centers[:, 1])
    d = (centers[:, 2] - terrain.height(centers[:, 0], centers[:, 1])) * n[:, 2]
    return np.asarray(radius, dtype=float) - d, n


TERRAIN_KINDS = ("flat", "slope", "heightmap", "deformable")
SPEC_FORMS = (
    "'flat[:z0]', 'slope:<deg>[:<uphill_yaw_deg>]', 'dem:FILE' (.npz or GeoTIFF) or 'deformable[:BASE]' "
    "(BASE one of the others, default flat)"
)


def from_description(desc) -> Terrain:
    """The Terrain a description stands for; the inverse of :meth:`Terrain.describe`.

    ``desc`` may be:

    - a :class:`Terrain` (returned as it is) or None (flat ground at z = 0);
    - a spec string, as the command line takes it: ``"flat[:z0]"`` (z0 [m]),
      ``"slope:<deg>[:<uphill_yaw_deg>]"`` (slope angle and heading of steepest ascent, 0 = +x),
      ``"dem:FILE"`` (a DEM, ``.npz`` or GeoTIFF: :func:`rover_dyn.dem.load_dem`),
      ``"deformable[:BASE]"`` (BASE one of those, default flat, with soil memory on a grid
      of :data:`rover_dyn.deformable.DEFAULT_CELL_M`: :class:`rover_dyn.deformable.Deformable`);
    - a description dict, as ``Terrain.describe()`` writes it into ``Trajectory.meta``:
      ``{"kind": "flat", "z0": m}``;
      ``{"kind": "slope", "angle_deg" | "angle": ..., "uphill_yaw_deg" | "uphill_yaw": ..., "z0": m}``
      (angles in [deg] or [rad]);
      ``{"kind": "heightmap", "heights": (nx, ny), "dx": m, "dy": m, "x0": m, "y0": m}``
      (the fields of :class:`HeightMap`; other keys, e.g. ``shape``, ``min``, ``max``, are ignored);
      ``{"kind": "deformable", "base": <description>, "cell_m": m}``.
    A dict without ``kind`` is flat ground.
    """
    if desc is None:
        return Flat()
    if isinstance(desc, Terrain):
        return desc
    if isinstance(desc, str):
        return _from_spec(desc)
    if isinstance(desc, Mapping):
        return _from_dict(desc)
    raise ParameterError(
        "terrain", repr(desc), f"a Terrain, None, {SPEC_FORMS} or a Terrain.describe() dict", "from_description"
    )


def parse_terrain(spec) -> Terrain:
    """A Terrain from a Terrain, None (flat), "flat[:z0]", "slope:<deg>[:<uphill_yaw_deg>]"
    (or a description dict): :func:`from_description`, under the name the command-line
    and scenario code use for the spec-string case."""
    return from_description(spec)


def _from_spec(spec: str) -> Terrain:
    if spec == "deformable" or spec.startswith("deformable:"):
        from .deformable import Deformable  # same layer; the soil memory of a base terrain

        return Deformable(_from_spec(spec[len("deformable:") :]) if ":" in spec else Flat())
    if spec.startswith("dem:"):
        from .dem import load_dem  # same layer; dem builds on HeightMap

        return load_dem(spec[len("dem:") :])
    parts = spec.split(":")
    try:
        if parts[0] == "flat" and len(parts) <= 2:
            return Flat(float(parts[1]) if len(parts) == 2 else 0.0)
        if parts[0] == "slope" and 2 <= len(parts) <= 3:
            yaw = math.radians(float(parts[2])) if len(parts) == 3 else 0.0
            return Slope(math.radians(float(parts[1])), yaw)
    except ValueError:
        pass
    raise ParameterError("terrain", spec, f"a Terrain, None, {SPEC_FORMS}", "parse_terrain")


def _number(desc: Mapping, key: str, kind: str, default: float | None = None) -> float:
    if key not in desc:
        if default is None:
            raise DataError(f"the {kind} terrain description needs {key!r} [m]; it has {sorted(desc)}")
        return default
    try:
        return float(desc[key])
    except (TypeError, ValueError):
        raise DataError(f"the {kind} terrain description has {key} = {desc[key]!r}, not a number") from None


def _angle(desc: Mapping, name: str, kind: str, required: bool) -> float:
    """Angle ``name`` [rad] from a description holding ``name`` [rad] or ``name_deg`` [deg]."""
    if name in desc:
        return _number(desc, name, kind)
    if f"{name}_deg" in desc:
        return math.radians(_number(desc, f"{name}_deg", kind))
    if required:
        raise DataError(f"the {kind} terrain description needs '{name}' [rad] or '{name}_deg' [deg]")
    return 0.0


def _from_dict(desc: Mapping) -> Terrain:
    kind = str(desc.get("kind", "flat")).lower()
    z0 = _number(desc, "z0", kind, default=0.0)
    if kind == "flat":
        return Flat(z0)
    if kind == "slope":
        return Slope(_angle(desc, "angle", kind, required=True), _angle(desc, "uphill_yaw", kind, required=False), z0)
    if kind == "deformable":
        from .deformable import DEFAULT_CELL_M, Deformable

        return Deformable(from_description(desc.get("base")), _number(desc, "cell_m", kind, DEFAULT_CELL_M))
    if kind == "heightmap":
        if "heights" not in desc:
            raise DataError(
                "the heightmap description has no 'heights' (only its shape), so the "
                "surface cannot be rebuilt; pass the HeightMap itself: terrain=HeightMap(...)"
            )
        return HeightMap(
            np.asarray(desc["heights"], dtype=float),
            _number(desc, "dx", kind),
            _number(desc, "dy", kind),
            _number(desc, "x0", kind, default=0.0),
            _number(desc, "y0", kind, default=0.0),
        )
    raise UnknownNameError("terrain kind", kind, TERRAIN_KINDS)


# --------------------------------------------------------------------------------------
# Compiled twin used inside the dynamics step (one wheel centre at a time).
# --------------------------------------------------------------------------------------
KIND_PLANE, KIND_GRID = 0, 1


def kernel_spec(terrain: Terrain) -> tuple[int, np.ndarray, np.ndarray]:
    """(kind, params, grid) for :func:`height_normal_nb`.

    Plane (Flat, Slope): params = (g_x, g_y, z0), z = z0 + g_x x + g_y y.
    Grid (HeightMap): params = (x0, y0, dx, dy), grid = heights.
    A Deformable terrain is compiled as its base (the soil memory acts in the contact law).
    Other Terrain subclasses are not compiled: raise.
    """
    from .deformable import Deformable

    if isinstance(terrain, Deformable):
        return kernel_spec(terrain.base)
    if isinstance(terrain, Flat):
        return KIND_PLANE, np.array([0.0, 0.0, terrain.z0]), np.zeros((2, 2))
    if isinstance(terrain, Slope):
        gx, gy = terrain.gradient
        return KIND_PLANE, np.array([gx, gy, terrain.z0]), np.zeros((2, 2))
    if isinstance(terrain, HeightMap):
        return KIND_GRID, np.array([terrain.x0, terrain.y0, terrain.dx, terrain.dy]), np.ascontiguousarray(terrain._h)
    raise ParameterError("terrain", type(terrain).__name__, "Flat, Slope or HeightMap (compiled kinds)", "kernel_spec")


@numba.njit(cache=True)
def height_normal_nb(kind, par, grid, x, y):
    """(height, n_x, n_y, n_z) at (x, y); same maths as the Python classes."""
    if kind == 0:
        gx = par[0]
        gy = par[1]
        hgt = par[2] + gx * x + gy * y
    else:
        nx = grid.shape[0]
        ny = grid.shape[1]
        ux = (x - par[0]) / par[2]
        wy = (y - par[1]) / par[3]
        inx = 1.0 if (ux >= 0.0 and ux <= nx - 1.0) else 0.0
        iny = 1.0 if (wy >= 0.0 and wy <= ny - 1.0) else 0.0
        u = min(max(ux, 0.0), nx - 1.0)
        w = min(max(wy, 0.0), ny - 1.0)
        i = min(int(math.floor(u)), nx - 2)
        j = min(int(math.floor(w)), ny - 2)
        fu = u - i
        fw = w - j
        h00 = grid[i, j]
        h10 = grid[i + 1, j]
        h01 = grid[i, j + 1]
        h11 = grid[i + 1, j + 1]
        hgt = (1 - fu) * (1 - fw) * h00 + fu * (1 - fw) * h10 + (1 - fu) * fw * h01 + fu * fw * h11
        gx = ((1 - fw) * (h10 - h00) + fw * (h11 - h01)) / par[2] * inx
        gy = ((1 - fu) * (h01 - h00) + fu * (h11 - h10)) / par[3] * iny
    inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
    return hgt, -gx * inv, -gy * inv, inv
