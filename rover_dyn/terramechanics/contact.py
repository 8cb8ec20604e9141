"""The rigid-wheel / loose-soil contact law of the seed paper, eqs. (5)–(18).

Given slip ratio s (eq. 3), slip angle beta (eq. 4) and sinkage h, computes per wheel:

* F_x, drawbar pull (eq. 11)            F_x = r b ∫ (tau_x cos th - sigma sin th) dth
* F_z, vertical force                   F_z = r b ∫ (tau_x sin th + sigma cos th) dth
* T, resistance torque about the axle   T   = r_s r b ∫ tau_x dth   (r_s = r without grousers)
* F_y = F_u + F_s, side force (eqs. 12–13): shear part F_u = r b ∫ tau_y dth and the
  Hegedus bulldozing part F_s = ∫ R_b(h(th)) (r - h(th) cos th) dth (eqs. 14–18)
* M_x, M_z, the moments of the side force about the wheel centre.

Conventions (paper, wheel frame: x heading, y lateral, z up; th measured from the bottom
dead centre, positive towards the front): F_x > 0 is thrust; F_z > 0 supports the wheel;
T > 0 opposes forward spin; F_y, F_u, F_s, M_x, M_z carry the sign of beta and *oppose*
the lateral slip (the force on the wheel along +y is -F_y). See :mod:`.slip` for the
mapping to a wrench on the wheel body for any direction of travel.

Choices made explicit:

* Stresses (5)–(8) with K = (k_c/b + k_phi) r^n, sigma = K (cos th - cos th_f)^n (front)
  and the rear mapping of eq. (6); shear (Janosi–Hanamoto) with the sign of the shear
  displacement: tau = (c + sigma tan phi) sign(j) (1 - exp(-|j|/k)).
* Shear displacement written with kappa = v_x / (r omega): driving kappa = 1 - s
  (eqs. 9–10 as published); braking kappa = 1/(1 + s) (the same kinematics, Wong & Reece
  part II): j_x = r_s [(th_f - th) - kappa (sin th_f - sin th)],
  j_y = r_s kappa (th_f - th) tan|beta|. At s = -1 (locked) kappa -> inf and the shear
  saturates at -(c + sigma tan phi): finite.
* Bulldozing: gamma = rho g (unit weight). As published |F_s| does not depend on beta,
  which makes F_y jump at beta = 0. We use the smooth sign tanh(beta / beta_b),
  beta_b = 2° (:data:`BULLDOZING_BETA_REF`): within 0.1 % of the published value for
  |beta| >= 8°, continuous through 0.
  Its moments put each side-wall element at x = r sin th, half-way down the submerged
  depth h(th) below the undisturbed surface.
* Quadrature: Gauss–Legendre on [th_r, th_m] and [th_m, th_f] separately (the stress
  has a kink at th_m), each with a quadratic change of variable that clusters nodes at
  the end where sigma -> 0 like (distance)^n, so n < 1 converges fast too.
  ``N_NODES`` per segment meets 0.1 % against a converged reference (tests).
* h <= 0: the wheel is off the ground and every output is 0. h >= r is an error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np

from ..errors import ParameterError
from ..soil import SoilParameters, WheelParameters, check_pair
from .effects import ALL_EFFECTS, parse_effects

#: Regularisation angle of the sign of the bulldozing force [rad].
BULLDOZING_BETA_REF = math.radians(2.0)
#: Gauss–Legendre nodes per segment (front and rear of th_m).
N_NODES = 12

# Packed parameter vector layout.
P_R, P_B, P_C, P_TANPHI, P_KC, P_KPHI, P_N, P_GAMMA = 0, 1, 2, 3, 4, 5, 6, 7
P_KX0, P_KX1, P_KY0, P_KY1, P_A0, P_A1, P_LAM, P_N1 = 8, 9, 10, 11, 12, 13, 14, 15
P_BULL, P_RS, P_BETAB, P_D1, P_D2 = 16, 17, 18, 19, 20
N_PARAMS = 21

# Output columns.
OUT_FX, OUT_FY, OUT_FU, OUT_FS, OUT_FZ, OUT_T, OUT_MX, OUT_MZ = range(8)
N_OUT = 8


def hegedus_coefficients(phi: float) -> tuple[float, float]:
    """D_1, D_2 of the Hegedus bulldozing resistance, eqs. (15)–(16) with X_c of eq. (18)."""
    x_c = math.pi / 4 - phi / 2
    cot_x = 1.0 / math.tan(x_c)
    d1 = cot_x + math.tan(x_c + phi)
    d2 = 0.5 * (cot_x + cot_x**2 / (1.0 / math.tan(phi)))
    return d1, d2


def pack_parameters(soil: SoilParameters, wheel: WheelParameters, effects=None) -> np.ndarray:
    """The contact law's parameter vector, with every effect that is off at its null value."""
    eff = parse_effects(effects)
    check_pair(soil, wheel)
    d1, d2 = hegedus_coefficients(soil.phi)
    p = np.zeros(N_PARAMS)
    p[P_R] = wheel.radius
    p[P_B] = wheel.width
    p[P_C] = soil.c
    p[P_TANPHI] = math.tan(soil.phi)
    p[P_KC] = soil.k_c
    p[P_KPHI] = soil.k_phi
    p[P_N] = soil.n
    p[P_GAMMA] = soil.unit_weight
    p[P_KX0] = soil.k_x0
    anisotropic = "shear_anisotropy" in eff
    p[P_KX1] = soil.k_x1 if anisotropic else 0.0
    p[P_KY0] = soil.k_y0 if anisotropic else soil.k_x0
    p[P_KY1] = soil.k_y1 if anisotropic else 0.0
    p[P_A0] = soil.a0
    p[P_A1] = soil.a1 if "stress_peak_shift" in eff else 0.0
    p[P_LAM] = soil.lam if "rear_contact" in eff else 0.0
    p[P_N1] = soil.n1 if "slip_sinkage" in eff else 0.0
    p[P_BULL] = soil.bulldozing_scale if "bulldozing" in eff else 0.0
    h_g = wheel.grouser_height if "grouser" in eff else 0.0
    p[P_RS] = wheel.radius + wheel.grouser_shear_factor * h_g
    p[P_BETAB] = BULLDOZING_BETA_REF
    p[P_D1] = d1
    p[P_D2] = d2
    return p


def gauss_nodes(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


@dataclass(frozen=True)
class ContactModel:
    """A soil, a wheel and the set of effects switched on; the packed parameters are cached.

    ``effects=None`` switches every effect on (their parameters then come from the soil
    and wheel: an effect whose parameter is at its null value changes nothing).
    """

    soil: SoilParameters
    wheel: WheelParameters
    effects: frozenset = ALL_EFFECTS
    n_nodes: int = N_NODES
    params: np.ndarray = field(init=False, repr=False, compare=False)
    nodes: np.ndarray = field(init=False, repr=False, compare=False)
    weights: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "effects", parse_effects(self.effects))
        if not (isinstance(self.n_nodes, int) and 2 <= self.n_nodes <= 4096):
            raise ParameterError("n_nodes", self.n_nodes, "an integer in [2, 4096]", "ContactModel")
        object.__setattr__(self, "params", pack_parameters(self.soil, self.wheel, self.effects))
        u, w = gauss_nodes(self.n_nodes)
        object.__setattr__(self, "nodes", u)
        object.__setattr__(self, "weights", w)

    def with_effects(self, effects) -> "ContactModel":
        return ContactModel(self.soil, self.wheel, parse_effects(effects), self.n_nodes)

    def replace(self, soil=None, wheel=None, effects=None, n_nodes=None) -> "ContactModel":
        return ContactModel(soil or self.soil, wheel or self.wheel,
                            self.effects if effects is None else parse_effects(effects),
                            n_nodes or self.n_nodes)


@dataclass(frozen=True)
class WheelForces:
    """Outputs of the contact law, arrays of shape (W,) in the paper's conventions [N, N m]."""

    Fx: np.ndarray
    Fy: np.ndarray
    Fy_shear: np.ndarray
    Fy_bulldozing: np.ndarray
    Fz: np.ndarray
    T: np.ndarray
    Mx: np.ndarray
    Mz: np.ndarray

    @classmethod
    def from_array(cls, out: np.ndarray) -> "WheelForces":
        return cls(*(out[:, k] for k in range(N_OUT)))

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("Fx", "Fy", "Fy_shear", "Fy_bulldozing", "Fz", "T", "Mx", "Mz")}


# --------------------------------------------------------------------------------------
# The kernel (numba). One wheel at a time; the wrappers loop over the batch.
# --------------------------------------------------------------------------------------

@numba.njit(cache=True, fastmath=False, inline="always")
def _one_wheel(p, s, beta, h, u, wq, out, k):
    for m in range(N_OUT):
        out[k, m] = 0.0
    if h <= 0.0:
        return
    r = p[P_R]
    b = p[P_B]
    r_s = p[P_RS]
    c = p[P_C]
    tanphi = p[P_TANPHI]
    abs_s = abs(s)
    n = p[P_N] + p[P_N1] * abs_s
    K = (p[P_KC] / b + p[P_KPHI]) * r**n            # [Pa] (eq. 7 with r^n)
    # contact angles
    th_f = math.acos(1.0 - h / r)                     # entry angle
    th_r = -math.acos(1.0 - p[P_LAM] * h / r)         # exit angle
    th_m = (p[P_A0] + p[P_A1] * s) * th_f             # angle of maximum stress
    cos_f = math.cos(th_f)
    sin_f = math.sin(th_f)
    # kinematics of shear: kappa = v_x / (r omega)
    if s >= 0.0:
        kappa = 1.0 - s
    elif s > -1.0 + 1e-12:
        kappa = 1.0 / (1.0 + s)
    else:
        kappa = 1e12
    abs_b = abs(beta)
    cb = math.cos(abs_b)
    tan_b = math.sin(abs_b) / cb if cb > 1e-12 else 1e12
    k_x = p[P_KX0] + p[P_KX1] * abs_b
    k_y = p[P_KY0] + p[P_KY1] * abs_b
    n_is_one = n == 1.0
    # bulldozing pieces
    D1 = p[P_D1]
    D2 = p[P_D2]
    gam = p[P_GAMMA]
    ix = 0.0   # ∫ tau_x cos - sigma sin
    iz = 0.0   # ∫ tau_x sin + sigma cos
    it = 0.0   # ∫ tau_x
    iu = 0.0   # ∫ tau_y
    imx = 0.0  # ∫ tau_y cos
    imz = 0.0  # ∫ tau_y sin
    isb = 0.0  # ∫ R_b (r - h cos)
    ismx = 0.0
    ismz = 0.0
    nq = u.shape[0]
    for seg in range(2):
        if seg == 0:   # front: th = th_f - (th_f - th_m) u^2
            a = th_f
            span = th_f - th_m
        else:          # rear:  th = th_r + (th_m - th_r) u^2
            a = th_r
            span = -(th_m - th_r)
        if span == 0.0:
            continue
        for q in range(nq):
            uu = u[q]
            th = a - span * uu * uu
            dth = 2.0 * abs(span) * uu * wq[q]
            cth = math.cos(th)
            sth = math.sin(th)
            if seg == 0:
                base = cth - cos_f
            else:
                th_eq = th_f - (th - th_r) / (th_m - th_r) * (th_f - th_m)
                base = math.cos(th_eq) - cos_f
            if base <= 0.0:
                sig = 0.0
            elif n_is_one:
                sig = K * base
            else:
                sig = K * base**n
            tmax = c + sig * tanphi
            jx = r_s * ((th_f - th) - kappa * (sin_f - sth))
            if jx >= 0.0:
                tx = tmax * (1.0 - math.exp(-jx / k_x))
            else:
                tx = -tmax * (1.0 - math.exp(jx / k_x))
            jy = r_s * kappa * (th_f - th) * tan_b
            ty = tmax * (1.0 - math.exp(-jy / k_y))
            ix += (tx * cth - sig * sth) * dth
            iz += (tx * sth + sig * cth) * dth
            it += tx * dth
            iu += ty * dth
            imx += ty * cth * dth
            imz += ty * sth * dth
            # Hegedus bulldozing on the side wall (eqs. 13, 14, 17)
            hth = r * (cth - cos_f)
            if hth > 0.0:
                rb = D1 * (c * hth + D2 * gam * hth * hth)
                dfs = rb * (r - hth * cth) * dth
                isb += dfs
                ismx += (r * cos_f + 0.5 * hth) * dfs
                ismz += r * sth * dfs
    rb_area = r * b
    sgn = 1.0 if beta >= 0.0 else -1.0
    bull = p[P_BULL] * math.tanh(beta / p[P_BETAB])
    fu = sgn * rb_area * iu
    fs = bull * isb
    out[k, OUT_FX] = rb_area * ix
    out[k, OUT_FZ] = rb_area * iz
    out[k, OUT_T] = r_s * rb_area * it
    out[k, OUT_FU] = fu
    out[k, OUT_FS] = fs
    out[k, OUT_FY] = fu + fs
    out[k, OUT_MX] = sgn * r * rb_area * imx + bull * ismx
    out[k, OUT_MZ] = sgn * r * rb_area * imz + bull * ismz


@numba.njit(cache=True)
def _check_inputs(p, s, beta, h):
    """Index of the first invalid entry and a code (1 s, 2 beta, 3 h, 4 non-finite), else (-1, 0)."""
    r = p[P_R]
    half_pi = 0.5 * math.pi + 1e-12
    for k in range(s.shape[0]):
        sk = s[k]
        bk = beta[k]
        hk = h[k]
        if not (math.isfinite(sk) and math.isfinite(bk) and math.isfinite(hk)):
            return k, 4
        if sk < -1.0 or sk > 1.0:
            return k, 1
        if bk < -half_pi or bk > half_pi:
            return k, 2
        if hk >= r:
            return k, 3
    return -1, 0


@numba.njit(cache=True)
def _forces_batch(p, s, beta, h, u, wq, out):
    for k in range(s.shape[0]):
        _one_wheel(p, s[k], beta[k], h[k], u, wq, out, k)


def _raise_bad_input(code, k, s, beta, h, r):
    if code == 4:
        raise ParameterError("s, beta, h", (float(s[k]), float(beta[k]), float(h[k])), "finite numbers", f"wheel {k}")
    if code == 1:
        raise ParameterError("s", float(s[k]), "-1 <= s <= 1 (eq. 3)", f"wheel {k}")
    if code == 2:
        raise ParameterError("beta", float(beta[k]), "-pi/2 <= beta <= pi/2 [rad] (eq. 4)", f"wheel {k}")
    raise ParameterError("h", float(h[k]), f"h < r = {r} [m] (sinkage deeper than the radius)", f"wheel {k}")


def _as_batch(s, beta, h):
    s = np.atleast_1d(np.asarray(s, dtype=np.float64))
    beta = np.atleast_1d(np.asarray(beta, dtype=np.float64))
    h = np.atleast_1d(np.asarray(h, dtype=np.float64))
    s, beta, h = np.broadcast_arrays(s, beta, h)
    return (np.ascontiguousarray(s.ravel()), np.ascontiguousarray(beta.ravel()),
            np.ascontiguousarray(h.ravel()))


def wheel_forces_array(model: ContactModel, s, beta, h, out=None) -> np.ndarray:
    """The contact law on a batch: an (W, 8) array with columns
    Fx, Fy, Fy_shear, Fy_bulldozing, Fz, T, Mx, Mz (see the module docstring).

    Inputs are validated (s in [-1, 1], beta in [-pi/2, pi/2], h < r, finite); a wheel with
    h <= 0 is off the ground and gets zeros. ``out`` may be a preallocated (W, 8) array.
    """
    s, beta, h = _as_batch(s, beta, h)
    k, code = _check_inputs(model.params, s, beta, h)
    if k >= 0:
        _raise_bad_input(code, k, s, beta, h, model.wheel.radius)
    if out is None:
        out = np.empty((s.shape[0], N_OUT))
    _forces_batch(model.params, s, beta, h, model.nodes, model.weights, out)
    return out


def wheel_forces(model: ContactModel, s, beta, h) -> WheelForces:
    """Eqs. (5)–(18): forces and torques of each wheel for slip ratio ``s`` [-], slip angle
    ``beta`` [rad] and sinkage ``h`` [m] (arrays broadcast together)."""
    return WheelForces.from_array(wheel_forces_array(model, s, beta, h))


# --------------------------------------------------------------------------------------
# Plain NumPy implementation of the same equations (baseline for the benchmark, and an
# independent transcription checked against the kernel in the tests).
# --------------------------------------------------------------------------------------

def wheel_forces_numpy(model: ContactModel, s, beta, h) -> np.ndarray:
    """Same equations and quadrature as :func:`wheel_forces_array`, written with NumPy
    broadcasting over (wheels, nodes). Returns the same (W, 8) array."""
    s, beta, h = _as_batch(s, beta, h)
    p = model.params
    u, wq = model.nodes, model.weights
    r, b, r_s, c, tanphi = p[P_R], p[P_B], p[P_RS], p[P_C], p[P_TANPHI]
    on = h > 0.0
    hh = np.where(on, h, 1e-9 * r)[:, None]
    ss = s[:, None]
    n = p[P_N] + p[P_N1] * np.abs(ss)
    K = (p[P_KC] / b + p[P_KPHI]) * r**n
    th_f = np.arccos(1.0 - hh / r)
    th_r = -np.arccos(1.0 - p[P_LAM] * hh / r)
    th_m = (p[P_A0] + p[P_A1] * ss) * th_f
    with np.errstate(divide="ignore"):
        kappa = np.where(ss >= 0.0, 1.0 - ss, 1.0 / np.maximum(1.0 + ss, 1e-12))
    ab = np.abs(beta)[:, None]
    tan_b = np.where(np.cos(ab) > 1e-12, np.tan(np.minimum(ab, np.pi / 2 - 1e-15)), 1e12)
    k_x = p[P_KX0] + p[P_KX1] * ab
    k_y = p[P_KY0] + p[P_KY1] * ab
    cos_f, sin_f = np.cos(th_f), np.sin(th_f)

    def integrate(th, dth, sig):
        tmax = c + sig * tanphi
        jx = r_s * ((th_f - th) - kappa * (sin_f - np.sin(th)))
        tx = np.sign(jx) * tmax * (1.0 - np.exp(-np.abs(jx) / k_x))
        jy = r_s * kappa * (th_f - th) * tan_b
        ty = tmax * (1.0 - np.exp(-jy / k_y))
        cth, sth = np.cos(th), np.sin(th)
        hth = r * (cth - cos_f)
        rb = np.where(hth > 0, p[P_D1] * (c * hth + p[P_D2] * p[P_GAMMA] * hth**2), 0.0)
        dfs = rb * (r - hth * cth)
        rows = [tx * cth - sig * sth, tx * sth + sig * cth, tx, ty, ty * cth, ty * sth,
                dfs, (r * cos_f + 0.5 * hth) * dfs, r * sth * dfs]
        return np.stack([np.sum(v * dth, axis=1) for v in rows], axis=1)

    # front segment
    span_f = th_f - th_m
    th = th_f - span_f * u**2
    dth = 2.0 * np.abs(span_f) * u * wq
    sig = K * np.clip(np.cos(th) - cos_f, 0.0, None) ** n
    acc = integrate(th, dth, sig)
    # rear segment
    span_r = th_m - th_r
    th = th_r + span_r * u**2
    dth = 2.0 * np.abs(span_r) * u * wq
    with np.errstate(invalid="ignore", divide="ignore"):
        th_eq = np.where(span_r > 0, th_f - (th - th_r) / np.where(span_r > 0, span_r, 1.0) * (th_f - th_m), th_f)
    sig = K * np.clip(np.cos(th_eq) - cos_f, 0.0, None) ** n
    acc = acc + integrate(th, dth, sig)
    ix, iz, it, iu, imx, imz, isb, ismx, ismz = acc.T
    area = r * b
    sgn = np.where(beta >= 0.0, 1.0, -1.0)
    bull = p[P_BULL] * np.tanh(beta / p[P_BETAB])
    out = np.empty((s.shape[0], N_OUT))
    out[:, OUT_FX] = area * ix
    out[:, OUT_FZ] = area * iz
    out[:, OUT_T] = r_s * area * it
    out[:, OUT_FU] = sgn * area * iu
    out[:, OUT_FS] = bull * isb
    out[:, OUT_FY] = out[:, OUT_FU] + out[:, OUT_FS]
    out[:, OUT_MX] = sgn * r * area * imx + bull * ismx
    out[:, OUT_MZ] = sgn * r * area * imz + bull * ismz
    out[~on] = 0.0
    return out
