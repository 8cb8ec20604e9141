"""Divergence policy of a rollout: which states count as diverged, and which dt to suggest.

A rollout (:func:`rover_dyn.rollout.run`) is declared diverged, with a
:class:`~rover_dyn.errors.DivergenceError` carrying ``suggested_dt`` and ``t``, when

* the state is not finite, or a wheel is buried (h >= r, raised by the step itself);
* a drive joint spins beyond SPIN_LIMIT_FACTOR times its URDF velocity limit (a numerical
  mode whose kinetic energy is too small for the energy bound to notice);
* the kinetic energy exceeds :func:`energy_bound`;
* the velocity chatters at the step frequency (:func:`chatter_amplitude`) for CHATTER_CHECKS
  checks in a row: a numerically unstable mode that saturates instead of blowing up;
* dt is beyond the integrator's linear stability estimate at the current state
  (:class:`rover_dyn.integrators.Stability`, checked once per simulated second in contact);
  for a method that declares ``probe_start``, the first check of a run also takes the
  estimate at the start-up state (:meth:`~rover_dyn.system.RoverSystem.spin_probe`: the
  wheels rolling at r ω = PROBE_RIM_SPEED, where the slip stiffness is largest), so that the
  suggested dt holds when the rover starts driving, not only where it stands.

The suggested dt follows the integrator's declared contract (``Stability.safety``,
``Method.fallback_dt_factor``), never its name.

A run that stops for a physical reason raises :class:`PhysicalLimitError` (a
DivergenceError, so the command line exits 1) with ``reason`` one of PHYSICAL_REASONS and
no dt suggestion (no dt helps):

* ``"buried"``: the soil cannot carry the vehicle (the mean static wheel load sinks the
  wheel beyond BURIED_SINKAGE_RATIO of its radius, outside the wheel model's range, or a
  wheel is buried, h >= r, on such a soil);
* ``"cannot hold the slope"``: the rover slides downhill, a physical outcome rather than a
  numerical divergence. Its kinetic energy is accounted for by the potential energy it lost
  since the run (or the settle phase before it) began, at most SLIDE_ENERGY_FACTOR times it,
  and either the kinetic energy passed the bound or the base moves across gravity faster than
  :attr:`Monitor.slide_speed` (SLIDE_SPEED_FACTOR times the commanded rim speed, at least
  SLIDE_SPEED_MIN): a rover gaining speed from the slope beyond what its wheels drive cannot
  hold it, and the run stops there rather than following the slide until the fast skid
  becomes a stiff numerical problem (Centauro on a 30° Ding2011 cross slope reached 5 m/s and
  chattered at the step frequency 0.75 s into driving).
* ``"tipped over"``: the centre of mass, projected along gravity, left the support polygon
  of the wheels' contact points (the convex hull of all wheels, in contact or not: a
  negative static stability margin, Papadopoulos & Rey 1996), or the base is upside down
  (its z axis points below the horizontal). There is no body-terrain contact in the model,
  so a rover that tips over would otherwise fall through the ground and could come to
  "rest" upside down (Centauro on a 10° cmu-sand cross slope: the downhill wheels sink to
  0.09 m, the uphill ones lift out, and it rolls over 1.5 s after placement).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pinocchio as pin

from ._numba_cache import njit_no_runtime
from .dynamics import quaternion_rotation
from .errors import DivergenceError
from .integrators import STIFF_METHOD, Method
from .terrain import HeightMap

#: Chatter detection: velocity increments that reverse at every step and exceed both
#: CHATTER_ACCEL dt [m/s², rad/s²] and CHATTER_REL (|v| + CHATTER_V0) (so that a bounded
#: jitter of a fraction of a mm/s at rest is not called a divergence).
CHATTER_ACCEL = 0.05
CHATTER_REL = 0.02
CHATTER_V0 = 0.01
#: Number of consecutive checks showing chatter before a rollout is declared diverged.
CHATTER_CHECKS = 3
#: A chatter amplitude at least this fraction of the previous one is sustained (not decaying).
CHATTER_SUSTAINED = 0.97
#: A drive joint beyond this multiple of its URDF velocity limit (or of its commanded peak
#: speed, if higher) is a runaway wheel.
SPIN_LIMIT_FACTOR = 3.0
#: Rim speed [m/s] of the start-up probe of the stability estimate (10 v_eps: the slip
#: stiffness dF/ds / (r ω) peaks at 1-2 cm/s, measured on rover4, jfr2007).
PROBE_RIM_SPEED = 0.01
#: The energy bound is this multiple of the vehicle's reference energy (see energy_bound).
ENERGY_FACTOR = 100.0


def energy_bound(system, scenario_speed: float) -> float:
    """Kinetic energy [J] above which a rollout is declared diverged: ENERGY_FACTOR times the
    larger of m g r and the kinetic energy of the vehicle at its commanded rim speed."""
    m = system.vehicle.mass
    r = float(np.max(system.radius))
    ke_cmd = 0.5 * m * (r * scenario_speed) ** 2
    g = float(np.linalg.norm(system.vehicle.model.gravity.linear))
    return ENERGY_FACTOR * max(m * g * r, ke_cmd, 1.0)


def chatter_amplitude(v2, v1, v0, dt) -> float:
    """The amplitude |Δv| if the last two velocity increments reverse (cos < -0.5) and exceed
    the floor (CHATTER_ACCEL dt, CHATTER_REL (|v| + CHATTER_V0)), else 0: a mode oscillating
    at the step frequency, which no resolved solution does."""
    d1 = v0 - v1
    d0 = v1 - v2
    n1 = float(np.linalg.norm(d1))
    n0 = float(np.linalg.norm(d0))
    floor = max(CHATTER_ACCEL * dt, CHATTER_REL * (float(np.linalg.norm(v0)) + CHATTER_V0))
    if n1 < floor or n0 < floor:
        return 0.0
    return n1 if float(d1 @ d0) < -0.5 * n1 * n0 else 0.0


#: Static sinkage / wheel radius beyond which the soil is said not to carry the vehicle.
BURIED_SINKAGE_RATIO = 0.5
#: A kinetic energy up to this multiple of the potential energy lost is a physical slide.
SLIDE_ENERGY_FACTOR = 1.05
#: A base speed [m/s] beyond SLIDE_SPEED_FACTOR times the commanded rim speed (and at least
#: SLIDE_SPEED_MIN), with the kinetic energy accounted for by the descent, is a slide.
SLIDE_SPEED_FACTOR = 3.0
SLIDE_SPEED_MIN = 1.0
#: The documented physical reasons of a PhysicalLimitError.
PHYSICAL_REASONS = ("buried", "cannot hold the slope", "tipped over", "off the map")


class PhysicalLimitError(DivergenceError):
    """A run stopped for a physical reason (``reason`` in PHYSICAL_REASONS), not a numerical
    divergence: no dt would help. ``t`` is set by the run loop."""

    suggested_dt: float | None
    t: float | None

    def __init__(self, reason: str, message: str):
        if reason not in PHYSICAL_REASONS:
            raise ValueError(reason)
        self.reason = reason
        self.suggested_dt = None
        self.t = None
        super().__init__(f"{reason}: {message}")


def _potential_energy(system, q) -> float:
    return float(pin.computePotentialEnergy(system.model, system.data, q))


@numba.njit(cache=True)
def _hull_margin(px, py, cx, cy) -> float:
    """Signed distance of (cx, cy) inside the convex hull of the points (px, py): positive
    inside, negative outside; NaN when the points span no polygon. Andrew's monotone chain
    (a compiled 2D hull of the few wheel contacts: scipy's Qhull costs ~0.5 ms a call, which
    was most of a 50 ms implicit rollout's wall time)."""
    return _hull_margin_area(px, py, cx, cy)[0]


@numba.njit(cache=True)
def _hull_margin_area(px, py, cx, cy):
    """(:func:`_hull_margin`, twice the hull's signed area; NaN, NaN for fewer than three
    hull points)."""
    n = px.size
    order = np.argsort(px + 1e-12 * py)  # x, then y
    return _hull_chain(px, py, cx, cy, order, np.empty(2 * n + 1, dtype=np.int64))


@numba.njit(cache=True)
def _hull_chain(px, py, cx, cy, order, hull):
    """:func:`_hull_margin_area` of the points taken in ``order`` (sorted by x, then y),
    ``hull`` a work array of 2 n + 1 indices."""
    n = px.size
    k = 0
    for rep in range(2):  # lower chain, then upper chain
        start = k
        for m in range(n):
            i = order[m] if rep == 0 else order[n - 1 - m]
            while k >= start + 2:
                a, b = hull[k - 2], hull[k - 1]
                cross = (px[b] - px[a]) * (py[i] - py[a]) - (py[b] - py[a]) * (px[i] - px[a])
                if cross > 0.0:
                    break
                k -= 1
            hull[k] = i
            k += 1
        k -= 1  # the last point starts the other chain
    if k < 3:
        return np.nan, np.nan
    margin = np.inf
    area = 0.0
    for e in range(k):
        a, b = hull[e], hull[(e + 1) % k]
        ex, ey = px[b] - px[a], py[b] - py[a]
        length = math.sqrt(ex * ex + ey * ey)
        if length == 0.0:
            continue
        area += px[a] * py[b] - px[b] * py[a]
        d = (ex * (cy - py[a]) - ey * (cx - px[a])) / length  # counter-clockwise: left is inside
        margin = min(margin, d)
    if abs(area) < 1e-12:
        return np.nan, area
    return margin, area


#: The compiled state check (:func:`_clear_state`) passes a state only where every check
#: passes by more than this relative margin of the quantities' scale (their rounding differs
#: from the Python checks' by ~1e-15 relative); a failed check, or a state closer to a
#: threshold, goes to the Python checks (:meth:`Monitor.check_state_reference`), which decide
#: and word the error: the same outcome at the same step as the Python checks alone.
CLEAR_MARGIN = 1e-9
#: Fields of the constants array of :func:`_clear_state` (Monitor._consts).
_C_MAP, _C_X0, _C_X1, _C_Y0, _C_Y1, _C_CONTACT, _C_E1, _C_E2, _C_G = 0, 1, 2, 3, 4, 5, 6, 9, 12
_N_CONSTS = 15


@njit_no_runtime
def _clear_state(
    q,
    v,
    vp,
    vp2,
    chatter_on,
    spin_idx,
    spin_bound,
    points_on,
    centers,
    radius,
    frames,
    com,
    ke,
    e_lim,
    slide,
    dt,
    c,
    pts,
    idx,
):
    """True when the state checks of :meth:`Monitor.check_state` all pass with room to spare
    (CLEAR_MARGIN): finite q and v, the base on the map, no wheel beyond its spin bound, the
    base not upside down, the centre of mass inside the support polygon, the kinetic energy
    ``ke`` within ``e_lim``, the horizontal base speed below ``slide`` (so no slide test is
    due), and a chatter amplitude of exactly 0 (``chatter_on``: step >= 2; vp, vp2 the two
    previous velocities). False: the Python checks decide. The base rotation is Eigen's
    ``toRotationMatrix`` of q[3:7] (x, y, z, w); ``com`` the centre of mass at q (used where
    ``points_on``: gravity, contact points of >= 3 wheels); ``c``: Monitor._consts; ``pts``
    (3, W) and ``idx`` (3 W + 1) work arrays of the support polygon (its points and sort
    keys; their order and the hull)."""
    for x in v:
        if not np.isfinite(x):
            return False
    for x in q:
        if not np.isfinite(x):
            return False
    if c[_C_MAP] != 0.0 and not (c[_C_X0] <= q[0] <= c[_C_X1] and c[_C_Y0] <= q[1] <= c[_C_Y1]):
        return False
    for k in range(spin_idx.shape[0]):
        if abs(v[spin_idx[k]]) > spin_bound[k]:
            return False
    g0, g1, g2 = c[_C_G], c[_C_G + 1], c[_C_G + 2]
    gg = g0 * g0 + g1 * g1 + g2 * g2
    if c[_C_CONTACT] != 0.0:
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quaternion_rotation(q[3], q[4], q[5], q[6])
        # upside down: the base's z axis against gravity
        if gg > 0.0:
            ug = r02 * g0 + r12 * g1 + r22 * g2
            if not (ug < -CLEAR_MARGIN * math.sqrt((r02 * r02 + r12 * r12 + r22 * r22) * gg)):
                return False
        if points_on:
            n = centers.shape[0]
            if pts.shape[1] < n or idx.shape[0] < 3 * n + 1:
                return False
            px, py, key = pts[0], pts[1], pts[2]
            e1, e2 = c[_C_E1 : _C_E1 + 3], c[_C_E2 : _C_E2 + 3]
            scale = 0.0
            for k in range(n):
                a = 0.0
                b = 0.0
                for j in range(3):
                    pt = centers[k, j] - radius[k] * frames[k, j, 2]
                    a += pt * e1[j]
                    b += pt * e2[j]
                px[k] = a
                py[k] = b
                scale = max(scale, abs(a), abs(b))
            cx = com[0] * e1[0] + com[1] * e1[1] + com[2] * e1[2]
            cy = com[0] * e2[0] + com[1] * e2[1] + com[2] * e2[2]
            scale = max(scale, abs(cx), abs(cy))
            # np.argsort's order of _hull_margin_area by insertion (a tie or a NaN: the Python checks)
            order = idx[:n]
            for m in range(n):
                key[m] = px[m] + 1e-12 * py[m]
                j = m
                while j > 0 and key[m] < key[order[j - 1]]:
                    order[j] = order[j - 1]
                    j -= 1
                order[j] = m
            for m in range(1, n):
                if not key[order[m - 1]] < key[order[m]]:
                    return False
            margin, area = _hull_chain(px, py, cx, cy, order, idx[n:])
            if not (abs(area) > 2e-12 and margin > CLEAR_MARGIN * (1.0 + scale)):
                return False
        # the horizontal speed of the base origin (Monitor._horizontal_speed)
        w0 = r00 * v[0] + r01 * v[1] + r02 * v[2]
        w1 = r10 * v[0] + r11 * v[1] + r12 * v[2]
        w2 = r20 * v[0] + r21 * v[1] + r22 * v[2]
        vmag = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if gg > 0.0:
            f = (w0 * g0 + w1 * g1 + w2 * g2) / gg
            w0 -= f * g0
            w1 -= f * g1
            w2 -= f * g2
        speed = math.sqrt(w0 * w0 + w1 * w1 + w2 * w2)
        if not (speed < slide - CLEAR_MARGIN * (slide + vmag)):
            return False
    if not (ke <= e_lim):
        return False
    if chatter_on:  # chatter_amplitude(vp2, vp, v, dt) must be 0 with room to spare
        n1 = 0.0
        n0 = 0.0
        nv0 = 0.0
        dot = 0.0
        for j in range(v.shape[0]):
            d1 = v[j] - vp[j]
            d0 = vp[j] - vp2[j]
            n1 += d1 * d1
            n0 += d0 * d0
            nv0 += v[j] * v[j]
            dot += d1 * d0
        n1 = math.sqrt(n1)
        n0 = math.sqrt(n0)
        floor = max(CHATTER_ACCEL * dt, CHATTER_REL * (math.sqrt(nv0) + CHATTER_V0)) * (1.0 - CLEAR_MARGIN)
        if not (n1 < floor or n0 < floor or dot > -0.5 * n1 * n0 + CLEAR_MARGIN * n1 * n0):
            return False
    return True


def gravity_basis(system):
    """(e1, e2): an orthonormal basis of the plane across gravity (None without gravity)."""
    g = np.asarray(system.model.gravity.linear, dtype=float)
    gn = float(np.linalg.norm(g))
    if gn == 0.0:
        return None
    down = g / gn
    e1 = _cross(down, (1.0, 0.0, 0.0) if abs(down[0]) < 0.9 else (0.0, 1.0, 0.0))
    e1 /= np.linalg.norm(e1)
    return e1, _cross(down, e1)


def _cross(a, b) -> np.ndarray:
    """a x b of two 3-vectors: np.cross's products and differences (~1 us instead of ~8 us)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def stability_margin(system, q, basis=None) -> float:
    """Static stability margin [m]: the distance of the centre of mass, projected along
    gravity, inside the convex hull of the wheels' contact points (centre - r n, with the
    wheel centres and contact normals n of the last step); negative outside. NaN when the
    points span no polygon (fewer than three wheels, or collinear). ``basis``: of
    :func:`gravity_basis` (computed when not given)."""
    basis = gravity_basis(system) if basis is None else basis
    centers = getattr(system, "centers", None)
    if basis is None or centers is None or centers.shape[0] < 3:
        return float("nan")
    e1, e2 = basis
    points = centers - system.radius[:, None] * system.frames[:, :, 2]
    com = pin.centerOfMass(system.model, system.data, q)
    return float(_hull_margin(points @ e1, points @ e2, float(com @ e1), float(com @ e2)))


#: (centers, radius, frames) of no wheels: :func:`_clear_state`'s arguments when no points are used.
_NO_POINTS = (np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3, 3)))


class Monitor:
    """The divergence checks of one run of ``method`` (named ``name``) at step ``dt``."""

    def __init__(self, system, method: Method, name: str, dt: float, energy_limit: float = float("inf")):
        self.system = system
        self.method = method
        self.name = name
        self.dt = dt
        self.energy_limit = energy_limit
        self.chatter_count = 0
        self.chatter_amp = 0.0
        self._probed = False
        self.pe0 = float("nan")  # potential energy at the start (set by start())
        #: the last stability estimate [s] (NaN: none yet)
        self.dt_max = float("nan")
        self.spin_idx = np.array([w.idx_v for w in system.vehicle.wheels], dtype=np.int64)
        lim = np.asarray(system.model.velocityLimit)[self.spin_idx] if self.spin_idx.size else np.zeros(0)
        self.spin_lim = lim
        # a wheel commanded beyond its URDF limit is bounded by its command instead
        ctrl = getattr(system, "controller", None)
        speeds = getattr(ctrl, "wheel_speed", None) or []
        cmd = np.array([p.peak() for p in speeds]) if len(speeds) == lim.size else np.zeros(lim.size)
        ref = np.where(np.isfinite(cmd), np.maximum(lim, cmd), np.inf)
        self.spin_bound = np.where(np.isfinite(lim) & (lim > 0), SPIN_LIMIT_FACTOR * ref, np.inf)
        #: base speed [m/s] beyond which a descent that accounts for the kinetic energy is a slide
        finite = np.abs(cmd[np.isfinite(cmd)])
        rim = float(np.max(system.radius)) * float(finite.max()) if finite.size else 0.0
        self.slide_speed = max(SLIDE_SPEED_MIN, SLIDE_SPEED_FACTOR * rim)
        self._basis = gravity_basis(system)  # the plane of the support polygon
        self._g = np.array(system.model.gravity.linear, dtype=float)
        # a DEM ends where its grid ends (HeightMap keeps the edge height beyond it): the base
        # leaving the grid stops the run (checked with the state checks)
        self._map = None
        terrain = getattr(system, "terrain", None)
        if isinstance(terrain, HeightMap):
            nx, ny = np.asarray(terrain.heights).shape
            self._map = (terrain.x0, terrain.x0 + (nx - 1) * terrain.dx, terrain.y0, terrain.y0 + (ny - 1) * terrain.dy)
        self._consts = self._clear_consts()
        # the support polygon's test in _clear_state: possible with contact and gravity, and its work arrays
        self._points_possible = system.contact is not None and self._basis is not None
        centers = getattr(system, "centers", None)
        n = centers.shape[0] if centers is not None else 0
        self._pts, self._idx = np.zeros((3, n)), np.zeros(3 * n + 1, dtype=np.int64)
        stab = method.stability
        self._every = max(1, int(round(1.0 / dt)))  # the stability check: once per simulated second
        if stab is None or system.contact is None:
            self._offset = -1
        elif stab.first_check_steps is None:
            self._offset = self._every - 1
        else:
            self._offset = min(stab.first_check_steps, self._every) - 1

    def start(self, q) -> None:
        """Record the state the run starts from (potential energy, for the slide check)."""
        self.pe0 = _potential_energy(self.system, q)

    def check_step(self, v) -> None:
        """After every step (cheap): finite velocity, no runaway wheel. A wheel that spins up
        and back down between two sampled checks was returned as a result before (implicit
        at 10 ms, 5 rad/s: -799 rad/s for a few steps, then x 1.4x the rim distance)."""
        if not np.isfinite(v).all():
            raise DivergenceError("non-finite state")
        if (np.abs(v[self.spin_idx]) > self.spin_bound).any():
            self._spin(v)

    def _spin(self, v) -> None:
        runaway = np.abs(v[self.spin_idx]) > self.spin_bound
        k = int(np.argmax(runaway))
        raise DivergenceError(
            f"wheel {self.system.vehicle.wheels[k].name} spins at {v[self.spin_idx[k]]:.4g} rad/s, "
            f"beyond {SPIN_LIMIT_FACTOR:g}x its velocity limit {self.spin_lim[k]:.4g} rad/s"
            + (" (or its command)" if self.spin_bound[k] > SPIN_LIMIT_FACTOR * self.spin_lim[k] else "")
        )

    def _clear_consts(self) -> np.ndarray:
        """The constants of :func:`_clear_state` (the map, contact, basis, gravity)."""
        c = np.zeros(_N_CONSTS)
        if self._map is not None:
            c[_C_MAP] = 1.0
            c[_C_X0 : _C_X0 + 4] = self._map
        c[_C_CONTACT] = 1.0 if self.system.contact is not None else 0.0
        if self._basis is not None:
            c[_C_E1 : _C_E1 + 3], c[_C_E2 : _C_E2 + 3] = self._basis
        c[_C_G : _C_G + 3] = self._g
        return c

    def check_state(self, i: int, q, v, v_prev, v_prev2) -> None:
        """After step i: finite state, no runaway wheel, not tipped over, energy below the
        bound, no slide, no chatter (:meth:`check_state_reference`). A state that passes
        every check with room to spare is passed by one compiled call (:func:`_clear_state`,
        with the centre of mass and the kinetic energy from Pinocchio as before, from one
        forward pass where both are used); any other
        goes to :meth:`check_state_reference`, which decides and words the error."""
        system = self.system
        if (
            type(q) is np.ndarray
            and type(v) is np.ndarray
            and type(v_prev) is np.ndarray
            and type(v_prev2) is np.ndarray
        ):
            centers = getattr(system, "centers", None)
            if self._points_possible and centers is not None and centers.shape[0] >= 3:
                # one forward pass with v for both: the numbers of centerOfMass(q) and kinetic_energy(q, v)
                com = pin.centerOfMass(system.model, system.data, q, v)
                ke = float(pin.computeKineticEnergy(system.model, system.data))
                points_on, radius, frames = True, system.radius, system.frames
            else:
                com, ke = self._g, system.kinetic_energy(q, v)
                points_on, (centers, radius, frames) = False, _NO_POINTS
            if _clear_state(
                q,
                v,
                v_prev,
                v_prev2,
                i >= 2,
                self.spin_idx,
                self.spin_bound,
                points_on,
                centers,
                radius,
                frames,
                com,
                ke,
                self.energy_limit,
                self.slide_speed,
                self.dt,
                self._consts,
                self._pts,
                self._idx,
            ):
                self.chatter_count = 0  # the amplitude is 0 (chatter_amplitude)
                self.chatter_amp = 0.0
                return
        self.check_state_reference(i, q, v, v_prev, v_prev2)

    def check_state_reference(self, i: int, q, v, v_prev, v_prev2) -> None:
        """The state checks after step i in Python: finite state, no runaway wheel, not
        tipped over, energy below the bound, no slide, no chatter (raises the error)."""
        if not (np.isfinite(v).all() and np.isfinite(q).all()):
            raise DivergenceError("non-finite state")
        if self._map is not None:
            x0, x1, y0, y1 = self._map
            if not (x0 <= q[0] <= x1 and y0 <= q[1] <= y1):
                raise PhysicalLimitError(
                    "off the map",
                    f"the base reached ({q[0]:.3f}, {q[1]:.3f}) m, outside the DEM "
                    f"(x {x0:.3f} .. {x1:.3f}, y {y0:.3f} .. {y1:.3f} m)",
                )
        if (np.abs(v[self.spin_idx]) > self.spin_bound).any():
            self._spin(v)
        self._check_tip_over(q)
        ke = self.system.kinetic_energy(q, v)
        speed = self._horizontal_speed(q, v)
        if ke > self.energy_limit or speed > self.slide_speed:
            drop = self.pe0 - _potential_energy(self.system, q)
            if ke <= SLIDE_ENERGY_FACTOR * drop:
                raise PhysicalLimitError(
                    "cannot hold the slope",
                    f"the rover slides downhill (horizontal base speed {speed:.3g} m/s, slide threshold "
                    f"{self.slide_speed:.3g} m/s; kinetic energy {ke:.4g} J, potential energy lost {drop:.4g} J)",
                )
        if ke > self.energy_limit:
            raise DivergenceError(f"kinetic energy {ke:.4g} J exceeds the bound {self.energy_limit:.4g} J")
        amp = chatter_amplitude(v_prev2, v_prev, v, self.dt) if i >= 2 else 0.0
        if amp > 0.0 and amp >= CHATTER_SUSTAINED * self.chatter_amp:  # sustained or growing, not decaying
            self.chatter_count += 1
            if self.chatter_count >= CHATTER_CHECKS:
                raise DivergenceError("the velocity oscillates at the step frequency (unresolved stiff mode)")
        elif amp == 0.0:
            self.chatter_count = 0
        self.chatter_amp = amp

    def _horizontal_speed(self, q, v) -> float:
        """Speed [m/s] of the base origin across gravity (0 without contact: a free fall or a
        throw is not a slide; a drop onto the ground is mostly along gravity)."""
        if self.system.contact is None:
            return 0.0
        R = pin.Quaternion(np.asarray(q[3:7], dtype=float)).toRotationMatrix()
        world = R @ np.asarray(v[:3], dtype=float)
        g = self._g
        gg = float(g @ g)
        if gg > 0.0:
            world = world - (world @ g) / gg * g
        return float(np.linalg.norm(world))

    def _check_tip_over(self, q) -> None:
        if self.system.contact is None:
            return
        up = pin.Quaternion(np.asarray(q[3:7], dtype=float)).toRotationMatrix()[:, 2]
        g = self._g
        upside_down = float(up @ g) > 0.0
        margin = stability_margin(self.system, q, self._basis)
        if upside_down or margin < 0.0:
            tilt = math.degrees(math.acos(float(np.clip(-(up @ g) / max(float(np.linalg.norm(g)), 1e-300), -1, 1))))
            raise PhysicalLimitError(
                "tipped over",
                f"the centre of mass left the wheels' support polygon (static stability margin "
                f"{margin:.3g} m; the base is tilted {tilt:.1f}° from the vertical)",
            )

    def check_stability(self, i: int, q, v, t: float) -> None:
        """After step i (state at t): dt within the method's stability estimate, when due."""
        if i % self._every != self._offset:
            return
        stab = self.method.stability
        if stab is None:
            return
        self.dt_max = stab.max_dt(self.system, q, v, t)
        if stab.probe_start and not self._probed:
            self._probed = True
            probe = stab.max_dt(self.system, q, self.system.spin_probe(q, v, PROBE_RIM_SPEED), t)
            self.system.wheel_wrenches(q, v)  # the work arrays back at the state
            if math.isfinite(probe) and not probe >= self.dt_max:
                self.dt_max = probe
        if math.isfinite(self.dt_max) and self.dt > self.dt_max:
            raise DivergenceError(
                f"dt is beyond {stab.criterion} of {self.name}: largest stable dt "
                f"{self.dt_max:.3g} s at the current state" + (" (or as it starts driving)" if stab.probe_start else "")
            )

    def failure(self, exc: DivergenceError, t: float, q_prev, v_prev) -> DivergenceError:
        """The error to raise for ``exc`` at t, with ``suggested_dt`` by the method's contract."""
        if isinstance(exc, PhysicalLimitError):
            exc.t = t
            exc.args = (f"rollout stopped at t = {t:.4g} s: {exc.args[0]}",)
            return exc
        method, dt, dt_max = self.method, self.dt, self.dt_max
        stab = method.stability
        if stab is not None and stab.at_failure and not math.isfinite(dt_max) and np.isfinite(v_prev).all():
            dt_max = stab.max_dt(self.system, q_prev, v_prev, t)
        if stab is not None and math.isfinite(dt_max) and dt_max < dt:
            suggested = stab.safety * dt_max
        else:
            suggested = method.fallback_dt_factor * dt
        msg = (
            f"rollout diverged at t = {t:.4g} s with dt = {dt:g} s ({self.name}): {exc}. "
            f"Suggested dt <= {suggested:.3g} s"
            + ("" if method.implicit_contact else f", or integrator='{STIFF_METHOD}' at the same dt")
        )
        err = DivergenceError(msg)
        err.suggested_dt = suggested
        err.t = t
        return err
