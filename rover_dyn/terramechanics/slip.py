"""Wheel kinematics -> slip ratio and slip angle (eqs. 3–4), and the soil wrench on the
wheel body for any direction of travel. This is the seam used by the dynamics.

Frame: the wheel *contact frame*, x along the wheel heading (turns with steering, does not
spin), y along the axle (left), z along the terrain normal. v_x, v_y: wheel-centre velocity
in that frame [m/s]; omega: spin rate about +y [rad/s], positive when rolling forward.

Choices (documented regularisations):

* Direction of travel d = sign(r omega + v_x) (0 counts as forward). For d = -1 the law is
  evaluated in the frame turned by 180° about z (x, y -> -x, -y; omega -> -omega) and the
  wrench turned back, so reversing is the exact mirror of driving forward.
* Slip ratio, one formula for both branches of eq. (3) and regularised at standstill:
  s = (r omega - v_x) / max(|r omega|, |v_x|, v_eps), saturated to [-1, 1] (counter-spin
  beyond a locked wheel is still a locked wheel; spinning while pushed back is still s = 1).
* Slip angle (eq. 4): beta = atan2(v_y, max(v_x, v_eps)), in [-90°, 90°], 0 at standstill.
* The lateral shear displacement (eq. 10) is driven by (1 - s) tan beta = v_y / (r omega)
  when driving; it is passed to the law from the velocities, |v_y| / max(r omega, |v_x|,
  v_eps), so a wheel moving sideways (v_x = 0, s = 1, beta = 90°) still shears the soil
  laterally. When braking (|v_x| > r omega) a soil element stays under the patch for the
  time the wheel centre takes to pass it, so the ratio is |v_y| / |v_x| = tan beta (a locked
  wheel shears the soil along its sliding direction, j_y / j_x = v_y / v_x); the two forms
  meet at s = 0. With |v_y| / max(r omega, v_eps) a locked wheel sliding at 3 cm/s had a
  lateral ratio 30x tan beta and a lateral stiffness dF_y/dv_y ~ 1e5 N s/m.
* Low-speed blend: the tangential wrench (F_x, F_y and all moments) is multiplied by
  w = 1 - exp(-(v_rel / (W_FACTOR v_eps))^2), v_rel = max(|r omega|, |v_x|, |v_y|), so that
  a wheel at rest carries no rolling resistance (the static patch below holds it instead)
  and the wrench is continuous through standstill. With v_eps = 1 mm/s and W_FACTOR = 5,
  w = 1 to machine precision above ~31 mm/s (1 - w = 1e-7 at 20 mm/s; the seed drives at
  36 mm/s). F_z is not blended: support does not need motion.
  The slip state that shapes the stress distribution (s and beta, e.g. the stress peak
  theta_m = (a0 + a1 s) theta_f, eq. 7) is faded by the same w: at standstill s = (r omega
  - v_x) / v_eps swings over [-1, 1] within +-1 mm/s of creep, which made F_z jump by ~13 %
  with the direction of the creep (a stiff, marginally stable rest). Above ~6 mm/s this
  changes nothing (w = 1 exactly).
* Spinning against the travel (r omega and v_x of opposite signs, so |s| = 1 in both
  frames): the forward and reverse evaluations are blended by the smoothstep of the share
  of the rim speed in r omega + v_x (:func:`_forward_weight`), so the law has no jump where
  r omega + v_x changes sign (it jumped by 45 N at v_x = -3 cm/s). Outside that quadrant
  the weight is exactly 0 or 1 (numbers unchanged) except near standstill, |r omega| +
  |v_x| < V_DIR_FACTOR v_eps, where it is linear in r omega + v_x (continuity at the
  origin when the wheel slides sideways). The reported s and beta are those of
  the direction d above.
* Static patch (:func:`_stick_batch`, used by the rollouts; the single-wheel functions
  below have no memory and leave it out): below the blend the soil holds the wheel through
  its elastic shear displacement (Janosi, eq. 9: tau = tau_max (1 - exp(-j/K)), stiffness
  tau_max / K at j = 0). Each wheel carries the elastic displacement j = (j_x, j_y) [m] of
  its patch (contact-point slip velocity u = (v_x - r omega, v_y) integrated by the
  rollout, plastically capped); the patch force F_stick = -k (j + T_STICK u), k = F_cap / K
  per direction (K = k_x0, k_y0 of the soil), |F_stick| <= F_cap = c b l + F_z tan(phi)
  (Mohr-Coulomb over the patch, l = r theta_f), acts at the rim (M_y = -r F_x) and enters
  with weight (1 - w). Static friction: a rover at rest on a slope it can hold stays at
  rest (j settles at m g sin(slope) / k, mm), instead of creeping at ~v_eps with a kinked,
  step-frequency-chattering law; the spring k / m = g tan(phi) / K (3-5 Hz) is resolved at
  any dt the rollouts use.
* Rolling resistance needs the centre to advance: the drawbar pull of eq. (11) is the gross
  thrust less the rolling resistance R_r = -F_x(s = 0) (Bekker's H - R: at zero slip the
  compaction resistance, -r b ∫ sigma sin(theta) dtheta, less the rolling shear of the
  Wong-Reece displacement), a resistance of the soil ahead to the advancing rim, mobilised by
  the travel of the wheel centre, not by the spin. The quasi-static law puts the stress on the
  leading side for any slip, so a wheel spinning in place (v_x = 0, s = 1) was pushed
  backwards by a resistance to an advance it does not make: on soils whose drawbar pull at
  s = 1 is negative (Apollo_regolith_loose without the rear contact) a rover with its wheels
  spinning backed away (-28 mm for 0.18 m of rim travel), and a locked wheel creeping across
  v_x = 0 met a resistance that flipped with the creep (the frames of travel differ by it),
  which made rovers at rest on 30-40° slopes chatter at the step frequency. So
  F_x = F_x(s) - g F_x(0) (the law at the same beta, h and lateral ratio),
  g = 1 - smoothstep(|v_x| / v_adv) (:func:`_unadvanced_share`), v_adv = ADVANCE_FACTOR v_eps
  = 2 mm/s: at |v_x| >= 2 mm/s the law is exactly the published one (one evaluation); a
  centre at rest meets no rolling resistance, and F_z, F_y, the torque and the moments are
  the law's. The speed is measured: the CMU smooth wheel (travel speed 10 mm/s) meets the
  full rolling resistance at beta = 75° (v_x = 2.6 mm/s; F_x 2.6 N at r omega = 99 mm/s) and
  none sliding sideways (beta = 90°, v_x = 0: F_x 20.8 N at r omega = 94 mm/s).
  Calibrated with the fade (:func:`advance_faded`, leave one slip angle out, the fidelity
  bench's fitted row) the held-out F_x RMSE is 5.48 N at v_adv = 2 mm/s, 6.43 N without the
  fade and 8.04 N at the 20 mm/s used before 2026-12-15, which took half of the rolling
  resistance off every wheel at 10 mm/s and let a bogged rover (no slip with a positive
  drawbar pull) creep forward on the fade (rover4 on Apollo_regolith_loose: 11 mm in 1 s;
  now -0.1 mm). The rollouts' low-speed zone (operator refresh, soil Jacobian windows)
  stays at 20 mm/s (:data:`rover_dyn.system.LOW_SPEED_FACTOR`). Taking out the compaction
  term alone left the rolling shear at the faded slip s ~ 0 pushing along a creep (rovers
  at rest on 10° slopes crept at mm/s); the difference F_x(s) - F_x(0) vanishes with the
  slip, so near standstill the law resists the creep. The rollouts refresh their
  semi-implicit operator every step while a loaded wheel's |v_x| is below 20 mm/s
  (:func:`rover_dyn.kinematics._low_speed`).
* h <= 0: no contact, zero wrench.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..errors import ParameterError
from .contact import (
    N_OUT,
    OUT_FX,
    OUT_FY,
    OUT_FZ,
    OUT_MX,
    OUT_MZ,
    OUT_T,
    P_B,
    P_C,
    P_KX0,
    P_KY0,
    P_R,
    P_TANPHI,
    ContactModel,
    _one_wheel,
    wheel_forces_array,
)

#: Velocity scale of the standstill regularisation [m/s].
V_EPS = 1e-3
#: Speed scale of the standstill blend w, in units of v_eps (module docstring).
W_FACTOR = 5.0
#: Travel speed below which the rolling resistance fades, in units of v_eps (module
#: docstring: 2 mm/s, the speed the CMU wheel data support; 20 mm/s before 2026-12-15).
ADVANCE_FACTOR = 2.0
#: Speed scale of the direction blend near standstill, in units of v_eps (:func:`_forward_weight`).
V_DIR_FACTOR = 2.0
#: Time constant of the static patch's damper [s]: F_stick = -k (j + T_STICK u). With
#: k / m = g tan(phi) / K (16-26 rad/s for K = 1-2.5 cm) the damping ratio is 0.5-0.8.
T_STICK = 0.06
#: Columns of the static-patch work array (W, N_STICK) filled by :func:`_stick_batch`.
STICK_CX, STICK_CY, STICK_KX, STICK_KY, STICK_CAP = range(5)
N_STICK = 5


@numba.njit(cache=True, inline="always")
def _slip_state_in(r, v_x, v_y, omega, v_eps, d):
    """(s, beta, w, lat) evaluated in the frame of travel direction ``d`` (+1 or -1)."""
    rw = r * omega
    vx = d * v_x
    vy = d * v_y
    rwd = d * rw
    den = max(abs(rwd), abs(vx), v_eps)
    s = (rwd - vx) / den
    if s > 1.0:
        s = 1.0
    elif s < -1.0:
        s = -1.0
    beta = math.atan2(vy, max(vx, v_eps))
    w = _standstill_weight(rw, v_x, v_y, v_eps)
    # (1 - s) tan(beta) of eq. (10): |v_y| over the faster of rim and travel speed
    lat = abs(vy) / max(rwd, abs(vx), v_eps)
    if lat > 1e12:
        lat = 1e12
    return s, beta, w, lat


@numba.njit(cache=True, inline="always")
def _standstill_weight(rw, v_x, v_y, v_eps):
    """w = 1 - exp(-(v_rel / (W_FACTOR v_eps))^2), v_rel = max(|r omega|, |v_x|, |v_y|)."""
    v_rel = max(abs(rw), abs(v_x), abs(v_y)) / (W_FACTOR * v_eps)
    return 1.0 - math.exp(-v_rel * v_rel)


@numba.njit(cache=True, inline="always")
def _slip_state(r, v_x, v_y, omega, v_eps):
    rw = r * omega
    d = 1.0 if rw + v_x >= 0.0 else -1.0
    s, beta, w, lat = _slip_state_in(r, v_x, v_y, omega, v_eps, d)
    return d, s, beta, w, lat


@numba.njit(cache=True, inline="always")
def _forward_weight(rw, v_x, v_dir):
    """Weight of the forward (d = +1) evaluation; 1 - weight goes to the reverse one.

    The smoothstep of t = (1 + (r omega + v_x) / max(|r omega| + |v_x|, v_dir)) / 2, clipped
    to [0, 1]. Where r omega and v_x have the same sign and |r omega| + |v_x| >= v_dir the
    direction of travel is unambiguous and the weight is exactly 1 or 0 (numbers unchanged).
    Where they have opposite signs (a wheel spinning forward while pushed back, or spinning
    back while rolling forward) the wheel is at saturated slip in both frames (|s| = 1) and
    the two evaluations differ, so the law would jump where r omega + v_x changes sign; there
    t is the share of the rim speed, 1 at v_x = 0 and 0 at r omega = 0. Near standstill
    (|r omega| + |v_x| < v_dir, inside the standstill blend) t is linear in r omega + v_x, so
    the law is also continuous at r omega = v_x = 0 when the wheel slides sideways (there the
    rolling resistance and its torque flipped with the sign of the creep, a Coulomb kink that
    made the wheels chatter at the step frequency on a cross slope); the weight's slope is
    bounded by 0.75 / v_dir per m/s.
    """
    t = 0.5 * (1.0 + (rw + v_x) / max(abs(rw) + abs(v_x), v_dir))
    if t >= 1.0:
        return 1.0
    if t <= 0.0:
        return 0.0
    return t * t * (3.0 - 2.0 * t)


@numba.njit(cache=True, inline="always")
def _unadvanced_share(v_x, v_adv):
    """g = 1 - smoothstep(|v_x| / v_adv): 1 for a centre at rest, exactly 0 from v_adv on."""
    t = abs(v_x) / v_adv
    if t >= 1.0:
        return 0.0
    return 1.0 - t * t * (3.0 - 2.0 * t)


@numba.njit(cache=True, inline="always")
def _add_wrench(p, d, weight, v_x, v_y, omega, h, v_eps, u, wq, buf, F, M, k):
    """Add ``weight`` times the wrench evaluated in the frame of travel direction ``d``
    (``buf``: (2, N_OUT) scratch, row 1 for the zero-slip evaluation)."""
    s, beta, w, lat = _slip_state_in(p[P_R], v_x, v_y, omega, v_eps, d)
    # near standstill the slip state fades with the blend w (see the module docstring)
    _one_wheel(p, w * s, w * beta, h, lat, u, wq, buf, 0)
    fx = buf[0, OUT_FX]
    g = _unadvanced_share(v_x, ADVANCE_FACTOR * v_eps)
    if g > 0.0:  # a centre that does not advance meets no rolling resistance (module docstring)
        _one_wheel(p, 0.0, w * beta, h, lat, u, wq, buf, 1)  # F_x(0) into the second row
        fx -= g * buf[1, OUT_FX]
    # wrench on the wheel in the travel-aligned frame, then turned back by d
    F[k, 0] += weight * d * w * fx
    F[k, 1] += -weight * d * w * buf[0, OUT_FY]
    F[k, 2] += weight * buf[0, OUT_FZ]
    M[k, 0] += -weight * d * w * buf[0, OUT_MX]
    M[k, 1] += -weight * d * w * buf[0, OUT_T]
    M[k, 2] += -weight * w * buf[0, OUT_MZ]


@numba.njit(cache=True)
def _wrench_batch(p, v_x, v_y, omega, h, u, wq, v_eps, F, M, S, B):
    _wrench_batch_into(p, v_x, v_y, omega, h, u, wq, v_eps, F, M, S, B, np.empty((2, N_OUT)))


@numba.njit(cache=True)
def _wrench_batch_into(p, v_x, v_y, omega, h, u, wq, v_eps, F, M, S, B, buf):
    """:func:`_wrench_batch` with its scratch ``buf`` (2, N_OUT) given (it allocates nothing)."""
    r = p[P_R]
    for k in range(v_x.shape[0]):
        d, s, beta, w, lat = _slip_state(r, v_x[k], v_y[k], omega[k], v_eps)
        S[k] = s
        B[k] = beta
        for m in range(3):
            F[k, m] = 0.0
            M[k, m] = 0.0
        if h[k] <= 0.0:
            continue
        a = _forward_weight(r * omega[k], v_x[k], V_DIR_FACTOR * v_eps)
        if a > 0.0:
            _add_wrench(p, 1.0, a, v_x[k], v_y[k], omega[k], h[k], v_eps, u, wq, buf, F, M, k)
        if a < 1.0:
            _add_wrench(p, -1.0, 1.0 - a, v_x[k], v_y[k], omega[k], h[k], v_eps, u, wq, buf, F, M, k)


@numba.njit(cache=True, inline="always")
def _patch_force(kx, ky, cap, j_x, j_y, u_x, u_y):
    """(F_x, F_y, sliding) of the static patch: the elastic force -k (j + T_STICK u) of the
    patch displacement j and slip velocity u, capped at |F| <= F_cap (sliding: the cap acts)."""
    fx = -kx * (j_x + T_STICK * u_x)
    fy = -ky * (j_y + T_STICK * u_y)
    mag = math.hypot(fx, fy)
    if mag > cap:
        return fx * (cap / mag), fy * (cap / mag), True
    return fx, fy, False


@numba.njit(cache=True)
def _stick_batch(p, v_x, v_y, omega, h, v_eps, patch, F, M, stick):
    """Add the static patch force (1 - w) F_stick (module docstring) to the law's wrench.

    ``patch`` (W, 2): the elastic patch displacement j [m]; F[:, 2] must hold the law's
    F_z. Fills ``stick`` (W, N_STICK): the damper coefficients (1 - w) k T_STICK [N s/m]
    of u_x, u_y (0 where the patch slides at its cap, or w = 1), k_x, k_y [N/m], F_cap [N].
    """
    r = p[P_R]
    for k in range(v_x.shape[0]):
        for m in range(N_STICK):
            stick[k, m] = 0.0
        fz = F[k, 2]
        if h[k] <= 0.0 or fz <= 0.0:
            continue
        rw = r * omega[k]
        g = 1.0 - _standstill_weight(rw, v_x[k], v_y[k], v_eps)
        cth = 1.0 - h[k] / r
        theta_f = math.acos(max(-1.0, min(1.0, cth)))
        cap = p[P_C] * p[P_B] * r * theta_f + fz * p[P_TANPHI]
        kx = cap / p[P_KX0]
        ky = cap / p[P_KY0]
        stick[k, STICK_KX] = kx
        stick[k, STICK_KY] = ky
        stick[k, STICK_CAP] = cap
        if g <= 0.0:
            continue
        fx, fy, sliding = _patch_force(kx, ky, cap, patch[k, 0], patch[k, 1], v_x[k] - rw, v_y[k])
        if not sliding:
            stick[k, STICK_CX] = g * kx * T_STICK
            stick[k, STICK_CY] = g * ky * T_STICK
        F[k, 0] += g * fx
        F[k, 1] += g * fy
        M[k, 1] -= r * g * fx


@numba.njit(cache=True)
def _patch_update(patch, u_x, u_y, h, stick, dt):
    """j <- j + dt u, capped plastically at |(k_x j_x, k_y j_y)| <= F_cap; 0 out of contact."""
    for k in range(patch.shape[0]):
        cap = stick[k, STICK_CAP]
        if h[k] <= 0.0 or cap <= 0.0:
            patch[k, 0] = 0.0
            patch[k, 1] = 0.0
            continue
        jx = patch[k, 0] + dt * u_x[k]
        jy = patch[k, 1] + dt * u_y[k]
        mag = math.hypot(stick[k, STICK_KX] * jx, stick[k, STICK_KY] * jy)
        if mag > cap:
            jx *= cap / mag
            jy *= cap / mag
        patch[k, 0] = jx
        patch[k, 1] = jy


def slip_state(r, v_x, v_y, omega, v_eps: float = V_EPS):
    """(direction, s, beta, blend) arrays for wheel radius r [m] and the velocities above.
    (The lateral ratio |v_y| / (r omega) that the law also receives: :func:`lateral_ratio`.)"""
    v_x, v_y, omega = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (v_x, v_y, omega))
    v_x, v_y, omega = np.broadcast_arrays(v_x, v_y, omega)
    out = np.array([_slip_state(r, a, b, c, v_eps) for a, b, c in zip(v_x.ravel(), v_y.ravel(), omega.ravel())])
    return out[:, 0], out[:, 1], out[:, 2], out[:, 3]


def lateral_ratio(r, v_x, v_y, omega, v_eps: float = V_EPS) -> np.ndarray:
    """|v_y| / max(r omega, v_eps) in the travel-aligned frame: the (1 - s) tan beta of eq. (10)."""
    v_x, v_y, omega = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (v_x, v_y, omega))
    v_x, v_y, omega = np.broadcast_arrays(v_x, v_y, omega)
    return np.array([_slip_state(r, a, b, c, v_eps)[4] for a, b, c in zip(v_x.ravel(), v_y.ravel(), omega.ravel())])


def wheel_contact(model: ContactModel, v_x, v_y, omega, h, v_eps: float = V_EPS, out=None):
    """Soil wrench on each wheel about its centre in the contact frame, with the slip state.

    Returns (F (W,3) [N], M (W,3) [N m], s (W,), beta (W,) [rad]). ``out`` may be a tuple of
    preallocated arrays of those shapes (the dynamics step reuses them).
    Raises if a wheel is buried (h >= r) or an input is not finite.
    """
    v_x = np.ascontiguousarray(v_x, dtype=np.float64)
    v_y = np.ascontiguousarray(v_y, dtype=np.float64)
    omega = np.ascontiguousarray(omega, dtype=np.float64)
    h = np.ascontiguousarray(h, dtype=np.float64)
    n = v_x.shape[0]
    r = model.wheel.radius
    if not (np.isfinite(v_x).all() and np.isfinite(v_y).all() and np.isfinite(omega).all() and np.isfinite(h).all()):
        raise ParameterError("v_x, v_y, omega, h", "non-finite", "finite numbers", "wheel_contact")
    if (h >= r).any():
        k = int(np.argmax(h >= r))
        raise ParameterError("h", float(h[k]), f"h < r = {r} [m] (wheel buried)", f"wheel {k}")
    if out is None:
        out = (np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n))
    F, M, S, B = out
    _wrench_batch(model.params, v_x, v_y, omega, h, model.nodes, model.weights, v_eps, F, M, S, B)
    return F, M, S, B


def advance_faded(model: ContactModel, f, beta, h, advance_speed, lateral_ratio=None):
    """The quasi-static law's forces ``f`` (a (W, 8) :func:`~.contact.wheel_forces_array` of
    ``model`` at some slip and ``beta``, ``h``, ``lateral_ratio``, 1-D of length W) with the rolling resistance faded as
    the rollouts fade it (module docstring): F_x -> F_x(s) - g F_x(0), g = 1 -
    smoothstep(|v_x| / v_adv), v_adv = ADVANCE_FACTOR V_EPS, for a wheel centre moving at
    ``advance_speed`` = |v_x| [m/s] along its heading (None: advancing, ``f`` unchanged).
    Single-wheel predictions of measured rows whose speeds are known (the CMU test bed's
    carriage speed) use it, so a calibrated law is the simulated one. Returns ``f`` (modified
    in place; rows with g = 0 bit for bit unchanged)."""
    if advance_speed is None:
        return f
    v_adv = ADVANCE_FACTOR * V_EPS
    g = np.array([_unadvanced_share(x, v_adv) for x in np.asarray(advance_speed, dtype=float).reshape(-1)])
    k = np.flatnonzero(g > 0.0)
    if k.size:
        b = np.broadcast_to(np.asarray(beta, dtype=float), g.shape)[k]
        hk = np.broadcast_to(np.asarray(h, dtype=float), g.shape)[k]
        lat = None if lateral_ratio is None else np.broadcast_to(np.asarray(lateral_ratio, dtype=float), g.shape)[k]
        f0 = wheel_forces_array(model, np.zeros(k.size), b, hk, lateral_ratio=lat)
        f[k, OUT_FX] -= g[k] * f0[:, OUT_FX]
    return f


def contact_wrench(model: ContactModel, v_x, v_y, omega, h, v_eps: float = V_EPS):
    """(F, M): the soil wrench on each wheel about its centre, contact frame. See :func:`wheel_contact`."""
    F, M, _, _ = wheel_contact(model, v_x, v_y, omega, h, v_eps)
    return F, M
