"""Rollouts of the all-wheel dynamics model: the step of the seed's procedure V.A and the
``rover-dyn simulate`` command.

One step (:meth:`RoverSystem.acceleration`), in the order of section V.A:

1. inputs: the motor models turn the commanded wheel rates ω_wi and steering angles δ_wi
   into joint torques τ (:mod:`rover_dyn.control`);
2. kinematics: Pinocchio joint placements and world Jacobian (``computeJointJacobians``);
   for each wheel, its centre p, axle a and centre velocity; the terrain's height and
   normal n below it; the *contact frame* x = a × n / |a × n| (heading: turns with the
   steering, not with the spin), y = n × x, z = n; v_x, v_y, spin rate ω = ω_wheel · y (the axle on flat ground), and
   the sinkage from geometry h = r − (p_z − z_terrain) n_z;
3. contact law (``rover_dyn.terramechanics``): the soil wrench on each wheel about its
   centre in the contact frame (F_x, F_y, F_z, the resistance torque −T about the axle on
   the wheel body, the moments of the side force), plus a vertical damper
   F_z ← max(F_z − c_z v_n, 0) while in contact (c_z = 2500 N s/m by default, as the
   authors' own rover code);
4. F_e, N_e: the wrench is rotated to the world and moved to local joint frames
   (Pinocchio ``fext``): the moment about the axle on the wheel body, the force and the
   other moment components on its non-spinning parent (identical generalized forces,
   see :func:`_wrench_to_fext`);
5. eq. (19) by ABA (:func:`pinocchio.aba` with fext), then the integrator
   (:mod:`rover_dyn.integrators`) updates q, v on the manifold; slip ratio and slip angle
   are recomputed at the next step.

Steps 2–4 run in one compiled kernel over all wheels; per step the Python side makes
~3 + 3W calls into Pinocchio. Divergence (non-finite state, a wheel buried h >= r, kinetic
energy beyond a bound) raises :class:`rover_dyn.errors.DivergenceError` with a suggested dt.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numba
import numpy as np
import pinocchio as pin

from . import integrators
from .control import Controller, MotorGains
from .errors import DivergenceError, ParameterError
from .fileio import write_text_atomic
from .soil import SoilParameters, WheelParameters, soil_preset
from .terrain import Terrain, height_normal_nb, kernel_spec, parse_terrain
from .trajectory import Trajectory
from .vehicle import Vehicle, load_vehicle

#: Vertical contact damping [N s/m] (the authors' rover code, see the wheel-model notes).
VERTICAL_DAMPING = 2500.0
#: Simulated time between refreshes of the semi-implicit operator S = (I - dt A_v)^-1 [s]
#: (20 steps at dt = 1 ms; every step at low wheel speed).
REFRESH_INTERVAL_S = 0.02

try:  # the contact law's compiled batch (fast path: no per-call validation)
    from .terramechanics.slip import V_EPS, _wrench_batch
except ImportError:  # pragma: no cover - the seam moved: fall back to the public API
    _wrench_batch = None
    from .terramechanics import V_EPS
from .terramechanics import ContactModel, wheel_contact


# --------------------------------------------------------------------------------------
# Steps 2-4: kinematics -> contact frames -> contact law -> fext (compiled, all wheels)
# --------------------------------------------------------------------------------------

@numba.njit(cache=True)
def _wheel_kinematics(Hs, J, v, support, axle_l, center_l, radius, t_kind, t_par, t_grid,
                      P, C, VX, VY, OM, VN, H, AXLE):
    """Per wheel: centre P (W,3), contact axes C (W,3,3) (columns x, y, n), velocities
    v_x, v_y, ω, v_n, sinkage h. Returns 0, or 1 + k if wheel k is buried (h >= r)."""
    nw = Hs.shape[0]
    nv = v.shape[0]
    code = 0
    for k in range(nw):
        # spatial velocity (about the world origin, world axes) of the wheel body: J_k v
        vo0 = 0.0; vo1 = 0.0; vo2 = 0.0; w0 = 0.0; w1 = 0.0; w2 = 0.0
        for c in range(nv):
            if support[k, c]:
                vc = v[c]
                vo0 += J[0, c] * vc; vo1 += J[1, c] * vc; vo2 += J[2, c] * vc
                w0 += J[3, c] * vc; w1 += J[4, c] * vc; w2 += J[5, c] * vc
        # centre and axle in the world
        for i in range(3):
            P[k, i] = Hs[k, i, 3] + Hs[k, i, 0] * center_l[k, 0] + Hs[k, i, 1] * center_l[k, 1] + Hs[k, i, 2] * center_l[k, 2]
            AXLE[k, i] = Hs[k, i, 0] * axle_l[k, 0] + Hs[k, i, 1] * axle_l[k, 1] + Hs[k, i, 2] * axle_l[k, 2]
        px = P[k, 0]; py = P[k, 1]; pz = P[k, 2]
        # velocity of the centre: v_O + ω × p
        vp0 = vo0 + w1 * pz - w2 * py
        vp1 = vo1 + w2 * px - w0 * pz
        vp2 = vo2 + w0 * py - w1 * px
        hgt, n0, n1, n2 = height_normal_nb(t_kind, t_par, t_grid, px, py)
        a0 = AXLE[k, 0]; a1 = AXLE[k, 1]; a2 = AXLE[k, 2]
        # heading x = a × n (normalised), lateral y = n × x
        x0 = a1 * n2 - a2 * n1; x1 = a2 * n0 - a0 * n2; x2 = a0 * n1 - a1 * n0
        nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if nx < 1e-9:  # axle along the normal (wheel lying flat): any heading
            x0, x1, x2, nx = 1.0, 0.0, 0.0, 1.0
        x0 /= nx; x1 /= nx; x2 /= nx
        y0 = n1 * x2 - n2 * x1; y1 = n2 * x0 - n0 * x2; y2 = n0 * x1 - n1 * x0
        C[k, 0, 0] = x0; C[k, 1, 0] = x1; C[k, 2, 0] = x2
        C[k, 0, 1] = y0; C[k, 1, 1] = y1; C[k, 2, 1] = y2
        C[k, 0, 2] = n0; C[k, 1, 2] = n1; C[k, 2, 2] = n2
        VX[k] = vp0 * x0 + vp1 * x1 + vp2 * x2
        VY[k] = vp0 * y0 + vp1 * y1 + vp2 * y2
        VN[k] = vp0 * n0 + vp1 * n1 + vp2 * n2
        # spin about the contact-frame y (= the axle projected; equal to ω·a on flat ground)
        OM[k] = w0 * y0 + w1 * y1 + w2 * y2
        hk = radius[k] - (pz - hgt) * n2
        if not math.isfinite(hk):
            return -1
        H[k] = hk
        if hk >= radius[k] and code == 0:
            code = 1 + k
    return code


@numba.njit(cache=True)
def _wrench_to_fext(Hs, Hp, parent_of, P, C, AXLE, Fc, Mc, VN, H, c_z, Fw, Mw, f_wheel, f_parent):
    """Vertical damping; contact frame -> world (Fw, Mw about the centre); split into
    Pinocchio ``fext`` 6-vectors in local frames:

    * f_wheel (W,6), on the wheel body: only the moment about the axle, (M·a) a
      (the resistance torque −T and the axle part of the side-force moments);
    * f_parent (P,6), on the non-spinning parent body (the steer strut, bogie...): the
      force F at the centre and the moment's other components, accumulated per parent.

    The centre lies on the spin axis, so this split gives exactly the generalized forces of
    the whole wrench on the wheel body (the joint transmits them), while a wrench stored in
    the parent's frame does not rotate with the spin (which keeps ``computeABADerivatives``
    free of a spurious spin-angle dependence)."""
    nw = Hs.shape[0]
    for i in range(f_parent.shape[0]):
        for e in range(6):
            f_parent[i, e] = 0.0
    for k in range(nw):
        if H[k] > 0.0:
            fz = Fc[k, 2] - c_z * VN[k]
            Fc[k, 2] = fz if fz > 0.0 else 0.0
        for i in range(3):
            Fw[k, i] = C[k, i, 0] * Fc[k, 0] + C[k, i, 1] * Fc[k, 1] + C[k, i, 2] * Fc[k, 2]
            Mw[k, i] = C[k, i, 0] * Mc[k, 0] + C[k, i, 1] * Mc[k, 1] + C[k, i, 2] * Mc[k, 2]
        # axle component -> wheel body (local frame: R^T a = axle_local)
        m_ax = Mw[k, 0] * AXLE[k, 0] + Mw[k, 1] * AXLE[k, 1] + Mw[k, 2] * AXLE[k, 2]
        for i in range(3):
            f_wheel[k, i] = 0.0
            f_wheel[k, 3 + i] = m_ax * (Hs[k, 0, i] * AXLE[k, 0] + Hs[k, 1, i] * AXLE[k, 1] + Hs[k, 2, i] * AXLE[k, 2])
        mp0 = Mw[k, 0] - m_ax * AXLE[k, 0]
        mp1 = Mw[k, 1] - m_ax * AXLE[k, 1]
        mp2 = Mw[k, 2] - m_ax * AXLE[k, 2]
        ip = parent_of[k]
        r0 = P[k, 0] - Hp[ip, 0, 3]; r1 = P[k, 1] - Hp[ip, 1, 3]; r2 = P[k, 2] - Hp[ip, 2, 3]
        m0 = mp0 + r1 * Fw[k, 2] - r2 * Fw[k, 1]
        m1 = mp1 + r2 * Fw[k, 0] - r0 * Fw[k, 2]
        m2 = mp2 + r0 * Fw[k, 1] - r1 * Fw[k, 0]
        for i in range(3):
            f_parent[ip, i] += Hp[ip, 0, i] * Fw[k, 0] + Hp[ip, 1, i] * Fw[k, 1] + Hp[ip, 2, i] * Fw[k, 2]
            f_parent[ip, 3 + i] += Hp[ip, 0, i] * m0 + Hp[ip, 1, i] * m1 + Hp[ip, 2, i] * m2


@numba.njit(cache=True)
def _soil_jacobians(J, support, P, C, p, VX, VY, OM, H, Fz_damped, radius, u, wq, v_eps, c_z, with_h,
                    dQ_dq, dQ_dv, exact):
    """∂Q/∂q and ∂Q/∂v (nv, nv) of the soil generalized forces Q = Σ_k J_kᵀ w_k.

    w_k (contact frame, about the centre) depends on u_k = (v_x, v_y, ω, h); ∂w/∂u by
    forward differences of the contact law (one batch of 7W wheels); the damper −c_z v_n
    analytically. For v_x, v_y and ω the column used is the *chord* to zero velocity,
    (w(u) − w(u with u_i = 0)) / u_i, wherever its self-damping (−∂F_x/∂v_x, −∂F_y/∂v_y,
    −∂M_y/∂ω) exceeds the tangent's: the slip forces saturate like Coulomb friction near
    standstill (|s| = 1 once |r ω| or |v_x| exceeds the tiny regularisation scale), where the
    tangent is ~0 and a linearly implicit step chatters across zero; the chord makes the
    step land near rest instead (any Jacobian keeps a W-method consistent). Chords are
    only taken outside the regularisation zone (|u_i| > 2 v_eps). The slip dependence of
    F_z (through theta_m) is left out: it is no damping, and at standstill its slope is
    huge and would make the implicit step amplify rather than damp. ``exact=True`` keeps
    the plain tangent Jacobian (for checks against finite differences). u_k = G_k v with G_k from the wheel-centre Jacobian
    J_lin,p = J_lin − [p]× J_ang (world Jacobian ``J`` about the origin) and the contact
    axes; ∂h/∂q = −n·J_lin,p (tangent space)."""
    nw = VX.shape[0]
    nv = J.shape[1]
    m = 7 * nw
    X0 = np.empty(m); X1 = np.empty(m); X2 = np.empty(m); X3 = np.empty(m)
    steps = np.empty((7, nw))
    for k in range(nw):
        base = (VX[k], VY[k], OM[k], H[k])
        floor = (1e-3, 1e-3, 1e-2, 1e-3)
        for i in range(4):
            steps[i, k] = max(abs(base[i]), floor[i]) * 1e-5
        for i in range(7):
            idx = i * nw + k
            X0[idx] = VX[k]; X1[idx] = VY[k]; X2[idx] = OM[k]; X3[idx] = H[k]
        X0[0 * nw + k] += steps[0, k]
        X1[1 * nw + k] += steps[1, k]
        X2[2 * nw + k] += steps[2, k]
        X3[3 * nw + k] = min(H[k] + steps[3, k], radius[k] * (1.0 - 1e-9))
        steps[3, k] = X3[3 * nw + k] - H[k]
        X0[4 * nw + k] = 0.0  # chords to zero velocity
        steps[4, k] = -VX[k]
        X1[5 * nw + k] = 0.0
        steps[5, k] = -VY[k]
        X2[6 * nw + k] = 0.0
        steps[6, k] = -OM[k]
    Fp = np.empty((m, 3)); Mp = np.empty((m, 3)); Sp = np.empty(m); Bp = np.empty(m)
    _wrench_batch(p, X0, X1, X2, X3, u, wq, v_eps, Fp, Mp, Sp, Bp)
    F0 = np.empty((nw, 3)); M0 = np.empty((nw, 3)); S0 = np.empty(nw); B0 = np.empty(nw)
    _wrench_batch(p, VX.copy(), VY.copy(), OM.copy(), H.copy(), u, wq, v_eps, F0, M0, S0, B0)
    for i in range(nv):
        for j in range(nv):
            dQ_dq[i, j] = 0.0
            dQ_dv[i, j] = 0.0
    Jl = np.zeros((3, nv)); Ja = np.zeros((3, nv)); G = np.zeros((4, nv)); back = np.zeros((nv, 6))
    dw = np.zeros((6, 4)); tmp = np.zeros((6, nv))
    for k in range(nw):
        px = P[k, 0]; py = P[k, 1]; pz = P[k, 2]
        for c in range(nv):
            if support[k, c]:
                a0 = J[3, c]; a1 = J[4, c]; a2 = J[5, c]
                Ja[0, c] = a0; Ja[1, c] = a1; Ja[2, c] = a2
                # J_lin - [p]x J_ang  (v_p = v_O + w x p)
                Jl[0, c] = J[0, c] + a1 * pz - a2 * py
                Jl[1, c] = J[1, c] + a2 * px - a0 * pz
                Jl[2, c] = J[2, c] + a0 * py - a1 * px
            else:
                for i in range(3):
                    Ja[i, c] = 0.0
                    Jl[i, c] = 0.0
        for c in range(nv):
            G[0, c] = C[k, 0, 0] * Jl[0, c] + C[k, 1, 0] * Jl[1, c] + C[k, 2, 0] * Jl[2, c]
            G[1, c] = C[k, 0, 1] * Jl[0, c] + C[k, 1, 1] * Jl[1, c] + C[k, 2, 1] * Jl[2, c]
            G[2, c] = C[k, 0, 1] * Ja[0, c] + C[k, 1, 1] * Ja[1, c] + C[k, 2, 1] * Ja[2, c]
            G[3, c] = C[k, 0, 2] * Jl[0, c] + C[k, 1, 2] * Jl[1, c] + C[k, 2, 2] * Jl[2, c]
            for e in range(3):  # back: Q = Jl^T C F + Ja^T C M
                back[c, e] = Jl[0, c] * C[k, 0, e] + Jl[1, c] * C[k, 1, e] + Jl[2, c] * C[k, 2, e]
                back[c, 3 + e] = Ja[0, c] * C[k, 0, e] + Ja[1, c] * C[k, 1, e] + Ja[2, c] * C[k, 2, e]
        for i in range(4):
            idx = i * nw + k
            for e in range(3):
                dw[e, i] = (Fp[idx, e] - F0[k, e]) / steps[i, k] if steps[i, k] > 0 else 0.0
                dw[3 + e, i] = (Mp[idx, e] - M0[k, e]) / steps[i, k] if steps[i, k] > 0 else 0.0
        for i in range(3 if not exact else 0):  # chord columns where they damp more (see the docstring)
            st = steps[4 + i, k]
            if abs(st if i < 2 else st * radius[k]) < 2.0 * v_eps:
                continue  # inside the regularisation zone the tangent is the right slope
            idx = (4 + i) * nw + k
            if i == 2:
                w_self = (Mp[idx, 1] - M0[k, 1]) / st   # M_y against omega
                t_self = dw[4, 2]
            else:
                w_self = (Fp[idx, i] - F0[k, i]) / st   # F_x against v_x, F_y against v_y
                t_self = dw[i, i]
            if -w_self > -t_self:
                for e in range(3):
                    dw[e, i] = (Fp[idx, e] - F0[k, e]) / st
                    dw[3 + e, i] = (Mp[idx, e] - M0[k, e]) / st
        # F_z depends on the slip through theta_m (not a damping; at standstill that slope
        # is huge and non-dissipative): kept explicit, only the damper acts on F_z
        if not exact:
            for i in range(3):
                dw[2, i] = 0.0
        # column 3 of the velocity map is v_n (the damper), not h
        dh = np.empty(6)
        for e in range(6):
            dh[e] = dw[e, 3]
            dw[e, 3] = 0.0
        if H[k] > 0.0 and Fz_damped[k] > 0.0:
            dw[2, 3] = -c_z
        # dQ_dv += back @ dw @ G
        for e in range(6):
            for c in range(nv):
                acc = 0.0
                for i in range(4):
                    acc += dw[e, i] * G[i, c]
                tmp[e, c] = acc
        for r in range(nv):
            for c in range(nv):
                acc = 0.0
                for e in range(6):
                    acc += back[r, e] * tmp[e, c]
                dQ_dv[r, c] += acc
        if with_h:
            for r in range(nv):
                bq = 0.0
                for e in range(6):
                    bq += back[r, e] * dh[e]
                for c in range(nv):
                    dQ_dq[r, c] -= bq * G[3, c]


@numba.njit(cache=True)
def _parents_from_wheels(Hs, q, drive_q, drive_geo, parent_of, Hp):
    """Parent-joint placements from the wheel-joint placements: oMi = oMp · X0 · Rot(a, θ), so
    oMp = oMi · Rot(a, θ)ᵀ · X0⁻¹ (one matrix product per wheel instead of a Pinocchio
    access per parent). drive_geo[k] = (axis a (3), X0 rotation row-major (9), X0 translation
    (3), nq of the joint (1)); θ from q (nq = 2: cos, sin)."""
    for k in range(Hs.shape[0]):
        g = drive_geo[k]
        a0 = g[0]; a1 = g[1]; a2 = g[2]
        iq = drive_q[k]
        if g[15] == 2.0:
            c = q[iq]; sn = q[iq + 1]
        else:
            c = math.cos(q[iq]); sn = math.sin(q[iq])
        t = 1.0 - c
        # Rot(a, θ) (Rodrigues)
        r00 = c + a0 * a0 * t; r01 = a0 * a1 * t - a2 * sn; r02 = a0 * a2 * t + a1 * sn
        r10 = a1 * a0 * t + a2 * sn; r11 = c + a1 * a1 * t; r12 = a1 * a2 * t - a0 * sn
        r20 = a2 * a0 * t - a1 * sn; r21 = a2 * a1 * t + a0 * sn; r22 = c + a2 * a2 * t
        ip = parent_of[k]
        for i in range(3):
            # row i of R_wheel · Rot^T
            m0 = Hs[k, i, 0] * r00 + Hs[k, i, 1] * r01 + Hs[k, i, 2] * r02
            m1 = Hs[k, i, 0] * r10 + Hs[k, i, 1] * r11 + Hs[k, i, 2] * r12
            m2 = Hs[k, i, 0] * r20 + Hs[k, i, 1] * r21 + Hs[k, i, 2] * r22
            # times X0 rotation transposed: (M R0^T)[i, j] = sum_l M[i, l] R0[j, l]
            for j in range(3):
                Hp[ip, i, j] = m0 * g[3 + 3 * j] + m1 * g[4 + 3 * j] + m2 * g[5 + 3 * j]
        for i in range(3):
            Hp[ip, i, 3] = Hs[k, i, 3] - (Hp[ip, i, 0] * g[12] + Hp[ip, i, 1] * g[13] + Hp[ip, i, 2] * g[14])
        Hp[ip, 3, 0] = 0.0; Hp[ip, 3, 1] = 0.0; Hp[ip, 3, 2] = 0.0; Hp[ip, 3, 3] = 1.0


@numba.njit(cache=True)
def _wheel_stage(Hs, Hp, parent_of, q, drive_q, drive_geo, J, v, support, axle_l, center_l, radius,
                 t_kind, t_par, t_grid, has_contact, p, u, wq, v_eps, c_z, v_low,
                 P, C, VX, VY, OM, VN, H, AXLE, Fc, Mc, S, B, Fw, Mw, f_wheel, f_parent):
    """Steps 2-4 in one compiled call: :func:`_wheel_kinematics`, the contact law,
    :func:`_wrench_to_fext`. Returns (code, low_speed): code 0, −1 (non-finite) or 1 + k
    (wheel k buried); low_speed if a loaded wheel moves slower than v_low."""
    _parents_from_wheels(Hs, q, drive_q, drive_geo, parent_of, Hp)
    code = _wheel_kinematics(Hs, J, v, support, axle_l, center_l, radius, t_kind, t_par, t_grid,
                             P, C, VX, VY, OM, VN, H, AXLE)
    if code != 0:
        return code, False
    if has_contact:
        _wrench_batch(p, VX, VY, OM, H, u, wq, v_eps, Fc, Mc, S, B)
    else:
        for k in range(VX.shape[0]):
            S[k] = 0.0
            B[k] = 0.0
            for e in range(3):
                Fc[k, e] = 0.0
                Mc[k, e] = 0.0
    _wrench_to_fext(Hs, Hp, parent_of, P, C, AXLE, Fc, Mc, VN, H, c_z if has_contact else 0.0,
                    Fw, Mw, f_wheel, f_parent)
    low = False
    if has_contact:
        low = _low_speed(VX, OM, radius, H, v_low)
    return code, low


# --------------------------------------------------------------------------------------
# The system: q, v, t -> a (and its linearisation)
# --------------------------------------------------------------------------------------

class RoverSystem:
    """A vehicle on a terrain with a contact law and motor models: a(q, v, t) by eq. (19).

    Attributes after each :meth:`acceleration` (arrays of shape (W,), (W, 3)...):
    ``slip``, ``slip_angle``, ``sinkage``, ``centers``, ``force_world``, ``moment_world``
    (about the wheel centre), ``frames`` (contact axes), ``tau``.
    """

    def __init__(self, vehicle: Vehicle, contact: ContactModel | None, terrain: Terrain | None = None,
                 controller: Controller | None = None, vertical_damping: float = VERTICAL_DAMPING,
                 v_eps: float = V_EPS, gravity: bool = True):
        self.vehicle = vehicle
        self.model = vehicle.model.copy()
        if not gravity:
            self.model.gravity.linear[:] = 0.0
        self.data = self.model.createData()
        self.contact = contact
        self.terrain = parse_terrain(terrain)
        self.controller = controller
        if not (math.isfinite(vertical_damping) and vertical_damping >= 0):
            raise ParameterError("vertical_damping", vertical_damping, ">= 0 [N s/m]", "RoverSystem")
        self.c_z = float(vertical_damping)
        self.v_eps = float(v_eps)
        wheels = vehicle.wheels
        W = len(wheels)
        self.W = W
        self.nv = self.model.nv
        self.jids = [w.joint_id for w in wheels]
        self.drive_v = np.array([w.idx_v for w in wheels], dtype=np.int64)
        self.radius = np.array([w.radius for w in wheels])
        if contact is not None:
            bad = [w.name for w in wheels if abs(w.radius - contact.wheel.radius) > 1e-9 or abs(w.width - contact.wheel.width) > 1e-9]
            if bad:
                raise ParameterError("wheel", f"r={contact.wheel.radius}, b={contact.wheel.width}",
                                     f"the URDF wheel dimensions (one size per vehicle); differing wheels: {bad}", "RoverSystem")
        self.axle_l = np.array([w.axle_local for w in wheels])
        self.center_l = np.array([w.center_local for w in wheels])
        support = np.zeros((W, self.nv), dtype=np.bool_)
        for k, j in enumerate(self.jids):
            jj = j
            while jj > 0:
                jm = self.model.joints[jj]
                support[k, jm.idx_v:jm.idx_v + jm.nv] = True
                jj = self.model.parents[jj]
        self.support = support
        self.t_kind, self.t_par, self.t_grid = kernel_spec(self.terrain)
        self._S = None
        self._S_dt = None
        #: steps between refreshes of the semi-implicit operator (None: REFRESH_INTERVAL_S / dt)
        self.refresh_every = None
        self._S_age = 0
        self.jacobian_refreshes = 0
        # preallocated work arrays
        z3 = lambda: np.zeros((W, 3))  # noqa: E731
        z1 = lambda: np.zeros(W)  # noqa: E731
        self.Hs = np.zeros((W, 4, 4))
        self.centers, self.axles, self.frames = z3(), z3(), np.zeros((W, 3, 3))
        self.VX, self.VY, self.OM, self.VN, self.sinkage = z1(), z1(), z1(), z1(), z1()
        self.Fc, self.Mc, self.slip, self.slip_angle = z3(), z3(), z1(), z1()
        self.force_world, self.moment_world, self.f_local = z3(), z3(), np.zeros((W, 6))
        parents = [self.model.parents[j] for j in self.jids]
        self.parent_ids = sorted(set(parents))
        self.parent_of = np.array([self.parent_ids.index(p) for p in parents], dtype=np.int64)
        self.Hp = np.zeros((len(self.parent_ids), 4, 4))
        self.drive_q = np.array([self.model.joints[j].idx_q for j in self.jids], dtype=np.int64)
        geo = []
        for w, j in zip(wheels, self.jids):
            X0 = self.model.jointPlacements[j]
            geo.append(np.concatenate([w.axis_local, X0.rotation.reshape(-1), X0.translation,
                                       [float(self.model.joints[j].nq)]]))
        self.drive_geo = np.array(geo)
        self.f_parent = np.zeros((len(self.parent_ids), 6))
        self.fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            self.fext.append(pin.Force.Zero())
        self._fext_refs = [self.fext[j] for j in self.jids]
        self._fext_parent_refs = [self.fext[j] for j in self.parent_ids]
        self.tau = np.zeros(self.nv)
        self._placements = [self.data.oMi[j] for j in self.jids]
        self._parent_placements = [self.data.oMi[j] for j in self.parent_ids]
        self._has_contact = contact is not None
        self._p = contact.params if contact is not None else np.zeros(1)
        self._nodes = contact.nodes if contact is not None else np.zeros(1)
        self._weights = contact.weights if contact is not None else np.zeros(1)
        self.low_speed = False

    # ---------------- step 1: inputs
    def joint_torques(self, q, v, t):
        if self.controller is None:
            self.tau[:] = 0.0
            return self.tau
        return self.controller.torque(q, v, t)

    # ---------------- steps 2-4
    def wheel_wrenches(self, q, v) -> None:
        """Kinematics, contact frames, contact law, fext (fills the work arrays)."""
        data = self.data
        pin.computeJointJacobians(self.model, data, q)
        self.J = J = np.array(data.J)  # world Jacobian (copy: later calls reuse data.J)
        Hs, Hp = self.Hs, self.Hp
        for k, placement in enumerate(self._placements):  # references into data.oMi
            Hs[k] = placement.homogeneous
        if _wrench_batch is not None:  # parents' placements derived inside the kernel
            code, self.low_speed = _wheel_stage(
                Hs, Hp, self.parent_of, q, self.drive_q, self.drive_geo, J, v, self.support, self.axle_l, self.center_l, self.radius,
                self.t_kind, self.t_par, self.t_grid, self._has_contact, self._p, self._nodes, self._weights,
                self.v_eps, self.c_z, 20.0 * self.v_eps, self.centers, self.frames, self.VX, self.VY, self.OM,
                self.VN, self.sinkage, self.axles, self.Fc, self.Mc, self.slip, self.slip_angle,
                self.force_world, self.moment_world, self.f_local, self.f_parent)
        else:  # pragma: no cover - the contact law's compiled batch moved: public API, slower
            for k, placement in enumerate(self._parent_placements):
                Hp[k] = placement.homogeneous
            code = _wheel_kinematics(Hs, J, v, self.support, self.axle_l, self.center_l, self.radius,
                                     self.t_kind, self.t_par, self.t_grid, self.centers, self.frames,
                                     self.VX, self.VY, self.OM, self.VN, self.sinkage, self.axles)
            if code == 0 and self._has_contact:
                wheel_contact(self.contact, self.VX, self.VY, self.OM, self.sinkage, self.v_eps,
                              out=(self.Fc, self.Mc, self.slip, self.slip_angle))
            elif code == 0:
                self.Fc[:] = self.Mc[:] = 0.0
                self.slip[:] = self.slip_angle[:] = 0.0
            if code == 0:
                _wrench_to_fext(Hs, Hp, self.parent_of, self.centers, self.frames, self.axles, self.Fc, self.Mc,
                                self.VN, self.sinkage, self.c_z if self._has_contact else 0.0, self.force_world,
                                self.moment_world, self.f_local, self.f_parent)
                self.low_speed = self._has_contact and _low_speed(self.VX, self.OM, self.radius, self.sinkage,
                                                                  20.0 * self.v_eps)
        if code != 0:
            if code < 0:
                raise DivergenceError("non-finite wheel kinematics (state blew up)")
            k = code - 1
            raise DivergenceError(f"wheel {self.vehicle.wheels[k].name} buried: sinkage h = {self.sinkage[k]:.4g} m "
                                  f">= r = {self.radius[k]} m{self._soil_capacity_note()}")
        fl, fp = self.f_local, self.f_parent
        for k, f in enumerate(self._fext_refs):
            f.vector = fl[k]
        for k, f in enumerate(self._fext_parent_refs):
            f.vector = fp[k]

    def _soil_capacity_note(self) -> str:
        """A hint when the soil cannot carry the mean static wheel load (then no dt helps)."""
        if self.contact is None:
            return ""
        from .terramechanics import quasi_static_sinkage

        load = self.vehicle.mass * 9.81 / self.W
        try:
            h = float(quasi_static_sinkage(self.contact, load)[0])
        except Exception:  # noqa: BLE001 - the law refuses: the wheel would be buried
            return f" (the soil cannot carry the mean static wheel load {load:.4g} N at all)"
        if h > 0.5 * float(self.radius.min()):
            return f" (the mean static wheel load {load:.4g} N already sinks {h:.3g} m: soil too soft for this vehicle?)"
        return ""

    # ---------------- step 5 (eq. 19 by ABA)
    def acceleration(self, q, v, t) -> np.ndarray:
        """a = ABA(q, v, τ, fext), eq. (19) (steps 1-5 of the procedure)."""
        tau = self.joint_torques(q, v, t)
        self.wheel_wrenches(q, v)
        return pin.aba(self.model, self.data, q, v, tau, self.fext)

    def stiff_velocity_jacobian(self, q) -> np.ndarray:
        """A_v^stiff = H⁻¹ (∂τ_motor/∂v + ∂Q_soil/∂v) (nv, nv) at the state of the last
        :meth:`acceleration` call: the velocity dependence that makes the step stiff (slip
        forces, the damper, motor and differential damping). Coriolis terms are left out."""
        model, data = self.model, self.data
        if self.contact is not None:
            dQ_dv = self._contact_jacobians(q, with_h=False)[1]
        else:
            dQ_dv = np.zeros((self.nv, self.nv))
        if self.controller is not None:
            dQ_dv += self.controller.velocity_jacobian()
        pin.computeMinverse(model, data, q)
        return _sym_upper_matmul(data.Minv, dQ_dv)

    def velocity_operator(self, q, v, t, dt: float, refresh_every: int | None = None) -> np.ndarray:
        """S = (I − dt A_v^stiff)⁻¹, refreshed every ``refresh_every`` calls (default
        REFRESH_INTERVAL_S / dt) and every call
        while a wheel is in the low-speed regularisation zone, where the Jacobian changes
        fast). A lagged Jacobian keeps the step consistent (first order) and stable as long
        as it changes slowly (a W-method)."""
        low_speed = self.low_speed
        if refresh_every is None:
            refresh_every = self.refresh_every or max(1, int(round(REFRESH_INTERVAL_S / dt)))
        if self._S is None or self._S_dt != dt or self._S_age >= (1 if low_speed else refresh_every):
            self._S = _implicit_operator(self.stiff_velocity_jacobian(q), dt)
            self._S_dt = dt
            self._S_age = 0
            self.jacobian_refreshes += 1
        self._S_age += 1
        return self._S

    def linearize(self, q, v, t, exact: bool = False):
        """(a, A_q, A_v): a of eq. (19) and its Jacobians in the tangent space.

        A = ∂ABA/∂(q, v) at fixed τ and fext (``pin.computeABADerivatives``)
          + H⁻¹ (∂τ_motor/∂(q, v) + ∂Q_soil/∂(q, v)),
        with Q_soil = Σ_k J_kᵀ w_k the soil wrenches as generalized forces; ∂w_k/∂(v_x, v_y,
        ω, h) by forward differences of the contact law (one batched call of 4W wheels) and
        the damper analytically; v_x, v_y, ω, v_n, h linear in v (q) through the contact-frame
        Jacobian of each wheel (the rotation of the frame itself is neglected). Unless
        ``exact``, the soil part is the integrators' Jacobian (chords near standstill, no
        slip dependence of F_z; see :func:`_soil_jacobians`).
        """
        model, data = self.model, self.data
        a = self.acceleration(q, v, t).copy()
        tau = self.tau if self.controller is None else self.controller.tau
        if self.contact is not None:
            dQ_dq_c, dQ_dv_c = self._contact_jacobians(q, with_h=True, exact=exact)
        pin.computeABADerivatives(model, data, q, v, tau, self.fext)
        A_q = np.array(data.ddq_dq)
        A_v = np.array(data.ddq_dv)
        nv = self.nv
        Minv = np.array(data.Minv)  # upper triangle filled by Pinocchio: mirror it
        lower = getattr(self, "_lower_indices", None)
        if lower is None:
            lower = self._lower_indices = np.tril_indices(nv, -1)
        Minv[lower] = Minv.T[lower]
        dQ_dq = np.zeros((nv, nv))
        dQ_dv = np.zeros((nv, nv))
        if self.controller is not None:
            Kq, Kv = self.controller.jacobians()
            dQ_dq += Kq
            dQ_dv += Kv
        if self.contact is not None:
            dQ_dq += dQ_dq_c
            dQ_dv += dQ_dv_c
        A_q += Minv @ dQ_dq
        A_v += Minv @ dQ_dv
        return a, A_q, A_v

    def _contact_jacobians(self, q, with_h: bool = True, exact: bool = False):
        """(∂Q/∂q, ∂Q/∂v) of the soil generalized forces at the last evaluated state
        (:func:`_soil_jacobians`; uses ``data.J`` from that evaluation)."""
        nv = self.nv
        dQ_dq = np.zeros((nv, nv))
        dQ_dv = np.zeros((nv, nv))
        _soil_jacobians(self.J, self.support, self.centers, self.frames, self._p, self.VX, self.VY, self.OM,
                        self.sinkage, self.Fc[:, 2].copy(), self.radius, self.contact.nodes, self.contact.weights,
                        self.v_eps, self.c_z, with_h, dQ_dq, dQ_dv, exact)
        return dQ_dq, dQ_dv

    # ---------------- diagnostics
    def kinetic_energy(self, q, v) -> float:
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))

    def explicit_stiffness_frequency(self, q, v, t) -> float:
        """ω_max = max sqrt|eig(A_q)| [rad/s]: the stiffest spring of the linearisation
        (steering PD, drive integral, vertical soil, differential), which the semi-implicit
        step integrates explicitly. NaN if unavailable."""
        try:
            _, A_q, _ = self.linearize(q, v, t)
            return float(np.sqrt(np.abs(np.linalg.eigvals(A_q))).max())
        except Exception:  # noqa: BLE001 - a diagnostic
            return float("nan")

    def stability_limit(self, q, v, t, method: str = "symplectic") -> float:
        """Largest dt [s] for which an explicit method is linearly stable at (q, v): the
        eigenvalues λ of [[0, I], [A_q, A_v]] (:meth:`linearize`) must satisfy
        |R(dt λ)| <= 1 with R the method's stability function (forward Euler 1 + z for
        ``symplectic``, the degree-4 Taylor polynomial for ``rk4``). NaN if unavailable."""
        try:
            _, A_q, A_v = self.linearize(q, v, t)
        except Exception:  # noqa: BLE001 - a diagnostic must not mask the original error
            return float("nan")
        nv = self.nv
        A = np.block([[np.zeros((nv, nv)), np.eye(nv)], [A_q, A_v]])
        if not np.isfinite(A).all():
            return float("nan")
        lam = np.linalg.eigvals(A)
        lam = lam[np.abs(lam) > 1e-9]
        if lam.size == 0:
            return float("inf")
        if method == "rk4":
            R = lambda z: 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24  # noqa: E731
        else:
            R = lambda z: 1 + z  # noqa: E731
        stable = lambda h: bool(np.all(np.abs(R(h * lam)) <= 1.0 + 1e-9))  # noqa: E731
        if np.any(lam.real > 1e-9):  # a genuinely unstable mode (tipping...): no dt fixes it
            lam = lam[lam.real <= 1e-9]
            if lam.size == 0:
                return float("inf")
        hi = 1.0
        if stable(hi):
            return hi
        lo = 0.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if stable(mid):
                lo = mid
            else:
                hi = mid
        return lo


@numba.njit(cache=True)
def _sym_upper_matmul(U, B):
    """(U_sym) @ B where U holds a symmetric matrix in its upper triangle (Pinocchio's Minv)."""
    n = U.shape[0]
    out = np.zeros((n, B.shape[1]))
    for i in range(n):
        for k in range(n):
            uik = U[i, k] if k >= i else U[k, i]
            if uik != 0.0:
                for j in range(B.shape[1]):
                    out[i, j] += uik * B[k, j]
    return out


@numba.njit(cache=True)
def _implicit_operator(A, dt):
    """(I - dt A)^-1."""
    n = A.shape[0]
    L = -dt * A
    for i in range(n):
        L[i, i] += 1.0
    return np.linalg.inv(L)


@numba.njit(cache=True)
def _low_speed(VX, OM, radius, H, v_low):
    for k in range(VX.shape[0]):
        if H[k] > 0.0 and max(abs(VX[k]), abs(radius[k] * OM[k])) < v_low:
            return True
    return False


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


# --------------------------------------------------------------------------------------
# Scenario and rollout
# --------------------------------------------------------------------------------------

STEER_PATTERNS = ("front", "opposite", "all")


@dataclass(frozen=True)
class Scenario:
    """One rollout. All fields SI (angles in degrees where the name says so).

    Attributes:
        urdf: URDF path (or a loaded :class:`~rover_dyn.vehicle.Vehicle`).
        soil: preset name (``rover_dyn.soil.soil_preset_names()``) or SoilParameters.
        wheel: WheelParameters overriding the URDF wheel (grousers...), or None (URDF r, b).
        effects: contact-law effects (None: all on), see ``rover_dyn.terramechanics.EFFECTS``.
        terrain: Terrain, None (flat), "flat[:z0]" or "slope:<deg>[:<uphill_yaw_deg>]".
        steer_deg: steering angle δ [deg], a scalar (applied by ``steer_pattern``) or one per
            steer joint (``Vehicle.steer_joints`` order).
        steer_pattern: "front" (steer joints ahead of the base origin get δ, the others 0),
            "opposite" (front δ, rear −δ), "all" (every steer joint δ: crab).
        wheel_speed_rad_s: commanded wheel spin rate ω [rad/s], scalar, per wheel, or Profile.
        duration_s: manoeuvre time [s]; dt: step [s]; integrator: ``integrators.INTEGRATORS`` key.
        settle_s: time [s] at rest (ω = 0, steering at δ) before t = 0, to reach the static sinkage.
        record_dt: sampling interval of the trajectory [s] (rounded to a multiple of dt).
        gains: MotorGains; vertical_damping: c_z [N s/m].
        start_xy_yaw: initial base (x [m], y [m], yaw [rad]).
        roles, wheel_dims: passed to :func:`~rover_dyn.vehicle.load_vehicle`.
    """

    urdf: object = "urdf/rover4.urdf"
    soil: object = "jfr2007"
    wheel: WheelParameters | None = None
    effects: object = None
    terrain: object = None
    steer_deg: object = 0.0
    steer_pattern: str = "front"
    wheel_speed_rad_s: object = 0.4
    duration_s: float = 13.0
    dt: float = 1e-3
    integrator: str = "semi_implicit"
    settle_s: float = 1.0
    record_dt: float = 0.01
    gains: MotorGains = field(default_factory=MotorGains)
    vertical_damping: float = VERTICAL_DAMPING
    start_xy_yaw: tuple = (0.0, 0.0, 0.0)
    roles: dict | None = None
    wheel_dims: dict | None = None

    def __post_init__(self):
        ctx = "Scenario"
        for name, lo, hi in (("duration_s", 0.0, 1e6), ("dt", 1e-6, 0.1), ("settle_s", 0.0, 1e4),
                             ("record_dt", 0.0, 1e4), ("vertical_damping", 0.0, 1e7)):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and lo <= val <= hi):
                raise ParameterError(name, val, f"a finite number in [{lo:g}, {hi:g}]", ctx)
        if self.steer_pattern not in STEER_PATTERNS:
            raise ParameterError("steer_pattern", self.steer_pattern, " | ".join(STEER_PATTERNS), ctx)
        integrators.get_integrator(self.integrator)

    def replace(self, **changes) -> "Scenario":
        return replace(self, **changes)

    def describe(self) -> dict:
        soil = self.soil if isinstance(self.soil, str) else getattr(self.soil, "name", "custom")
        terrain = parse_terrain(self.terrain).describe()
        return {"urdf": str(getattr(self.urdf, "urdf_path", self.urdf)), "soil": soil,
                "effects": None if self.effects is None else sorted(self.effects) if not isinstance(self.effects, str) else self.effects,
                "terrain": terrain, "steer_deg": _jsonable(self.steer_deg), "steer_pattern": self.steer_pattern,
                "wheel_speed_rad_s": _jsonable(self.wheel_speed_rad_s), "duration_s": self.duration_s,
                "dt": self.dt, "integrator": self.integrator, "settle_s": self.settle_s,
                "vertical_damping": self.vertical_damping}


def _jsonable(x):
    if isinstance(x, (int, float, str)) or x is None:
        return x
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_jsonable(y) for y in x]
    return repr(x)


def build_system(scenario: Scenario) -> tuple[RoverSystem, np.ndarray]:
    """The RoverSystem of a scenario and the steer references [rad] (one per steer joint)."""
    vehicle = scenario.urdf if isinstance(scenario.urdf, Vehicle) else load_vehicle(
        scenario.urdf, roles=scenario.roles, wheel_dims=scenario.wheel_dims)
    soil = soil_preset(scenario.soil) if isinstance(scenario.soil, str) else scenario.soil
    if not isinstance(soil, SoilParameters):
        raise ParameterError("soil", scenario.soil, "a soil preset name or SoilParameters", "Scenario")
    w0 = vehicle.wheels[0]
    wheel = scenario.wheel or WheelParameters(radius=w0.radius, width=w0.width, name=f"{vehicle.name} wheel")
    contact = ContactModel(soil, wheel, scenario.effects)
    steer = steer_references(vehicle, scenario.steer_deg, scenario.steer_pattern)
    controller = Controller(vehicle, scenario.wheel_speed_rad_s, list(steer), scenario.gains)
    system = RoverSystem(vehicle, contact, scenario.terrain, controller, scenario.vertical_damping)
    return system, steer


def steer_references(vehicle: Vehicle, steer_deg, pattern: str) -> np.ndarray:
    """Steer angle per steer joint [rad] from δ [deg] and a pattern (see :class:`Scenario`)."""
    names = vehicle.steer_joints
    if isinstance(steer_deg, (list, tuple, np.ndarray)):
        if len(steer_deg) != len(names):
            raise ParameterError("steer_deg", steer_deg, f"a scalar or {len(names)} values ({', '.join(names)})", "Scenario")
        return np.radians(np.asarray(steer_deg, dtype=float))
    if not (isinstance(steer_deg, (int, float)) and math.isfinite(steer_deg) and abs(steer_deg) <= 90):
        raise ParameterError("steer_deg", steer_deg, "a finite angle in [-90, 90] deg", "Scenario")
    data = vehicle.model.createData()
    pin.forwardKinematics(vehicle.model, data, vehicle.q_reference)
    x = np.array([data.oMi[vehicle.model.getJointId(j)].translation[0] for j in names])
    d = math.radians(steer_deg)
    if pattern == "all":
        return np.full(len(names), d)
    if pattern == "opposite":
        return np.where(x >= 0.0, d, -d)
    return np.where(x > 1e-9, d, 0.0)


def initial_state(system: RoverSystem, scenario: Scenario, steer: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Base placed with the lowest wheel at the quasi-static sinkage of its mean load,
    steering joints at their references, everything at rest."""
    from .terramechanics import quasi_static_sinkage

    vehicle = system.vehicle
    q = vehicle.q_reference.copy()
    for j, d in zip(vehicle.steer_joints, steer):
        q[vehicle.joint_index_q(j)] = d
    load = vehicle.mass * 9.81 / system.W
    try:
        h0 = float(quasi_static_sinkage(system.contact, load)[0]) if system.contact is not None else 0.0
    except Exception:  # noqa: BLE001 - a start guess only
        h0 = 0.0
    x, y, yaw = scenario.start_xy_yaw
    q = vehicle.q_on_ground(system.terrain, sinkage=h0, q=q, xy=(x, y), yaw=yaw)
    return q, np.zeros(system.nv)


class _Recorder:
    def __init__(self, system: RoverSystem, n: int):
        W, nq, nv = system.W, system.model.nq, system.nv
        self.t = np.zeros(n)
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.slip = np.zeros((n, W))
        self.slip_angle = np.zeros((n, W))
        self.sinkage = np.zeros((n, W))
        self.wrench = np.zeros((n, W, 6))
        self.center = np.zeros((n, W, 3))
        self.k = 0

    def record(self, system, t, q, v):
        k = self.k
        if k >= self.t.shape[0]:
            return
        # the wheel state of *this* (q, v): the work arrays hold the last evaluation, which an
        # implicit or multi-stage step made elsewhere (the next step starts from it anyway)
        system.wheel_wrenches(q, v)
        self.t[k] = t
        self.q[k] = q
        self.v[k] = v
        self.slip[k] = system.slip
        self.slip_angle[k] = system.slip_angle
        self.sinkage[k] = system.sinkage
        self.wrench[k, :, :3] = system.force_world
        self.wrench[k, :, 3:] = system.moment_world
        self.center[k] = system.centers
        self.k = k + 1


def energy_bound(system: RoverSystem, scenario_speed: float) -> float:
    """Kinetic energy [J] above which a rollout is declared diverged: 100 times the larger
    of m g r and the kinetic energy of the vehicle at its commanded rim speed."""
    m = system.vehicle.mass
    r = float(np.max(system.radius))
    ke_cmd = 0.5 * m * (r * scenario_speed) ** 2
    return 100.0 * max(m * 9.81 * r, ke_cmd, 1.0)


#: Chatter detection: velocity increments that reverse at every step and exceed both
#: CHATTER_ACCEL dt [m/s², rad/s²] and CHATTER_REL (|v| + 0.01) (so that a bounded jitter of
#: a fraction of a mm/s at rest is not called a divergence).
CHATTER_ACCEL = 0.05
CHATTER_REL = 0.02
#: Number of consecutive checks showing chatter before a rollout is declared diverged.
CHATTER_CHECKS = 3


def _chatter(v2, v1, v0, dt) -> float:
    """The amplitude |Δv| if the last two velocity increments reverse (cos < -0.5) and exceed
    the floor (CHATTER_ACCEL dt, CHATTER_REL (|v| + 0.01)), else 0: a mode oscillating at the
    step frequency, which no resolved solution does."""
    d1 = v0 - v1
    d0 = v1 - v2
    n1 = float(np.linalg.norm(d1))
    n0 = float(np.linalg.norm(d0))
    floor = max(CHATTER_ACCEL * dt, CHATTER_REL * (float(np.linalg.norm(v0)) + 0.01))
    if n1 < floor or n0 < floor:
        return 0.0
    return n1 if float(d1 @ d0) < -0.5 * n1 * n0 else 0.0


def run(system: RoverSystem, q0, v0, t0: float, duration: float, dt: float, integrator: str = "semi_implicit",
        record_every: int = 0, recorder: _Recorder | None = None, energy_limit: float = float("inf"),
        check_every: int = 50):
    """Integrate from (q0, v0) at t0 for ``duration`` [s]; returns (q, v, steps).

    Every ``check_every`` steps: the state must be finite, the kinetic energy below
    ``energy_limit``, every drive joint within 3x its URDF velocity limit, and the velocity free of step-frequency chatter (a numerically unstable
    mode that saturates instead of blowing up: two consecutive increments of opposite
    direction, not decaying, for CHATTER_CHECKS checks in a row). Linear checks every simulated
    second: explicit methods against their stability region (:meth:`RoverSystem.stability_limit`);
    ``semi_implicit``, whose position dependence is explicit, against dt ω_max < 2 (the
    symplectic-Euler limit of the stiffest spring, :meth:`RoverSystem.explicit_stiffness_frequency`). Otherwise, and when a wheel is buried
    (h >= r), raises DivergenceError with a suggested dt (``err.suggested_dt``).
    """
    method = integrators.get_integrator(integrator)
    step = method.step
    explicit = integrator in ("symplectic", "rk4")
    stability_every = max(1, int(round(1.0 / dt)))  # explicit methods: linear check every second
    n = int(round(duration / dt))
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    ctrl = system.controller
    q_prev, v_prev, v_prev2, t = q, v, v, t0
    chatter_count = 0
    chatter_amp = 0.0
    dt_max = float("nan")
    # runaway wheels: a drive joint spinning beyond 3x its URDF velocity limit is a numerical
    # mode (its kinetic energy is too small for the energy bound to notice)
    spin_idx = np.array([w.idx_v for w in system.vehicle.wheels], dtype=np.int64)
    spin_lim = np.asarray(system.model.velocityLimit)[spin_idx] if spin_idx.size else np.zeros(0)
    spin_bound = np.where(np.isfinite(spin_lim) & (spin_lim > 0), 3.0 * spin_lim, np.inf)
    try:
        for i in range(n):
            t = t0 + i * dt
            q_prev, v_prev2, v_prev = q, v_prev, v
            q, v = step(system, q, v, t, dt)
            if ctrl is not None:
                ctrl.update(dt)
            if recorder is not None and record_every and (i + 1) % record_every == 0:
                recorder.record(system, t + dt, q, v)
            if (i + 1) % check_every == 0 or i == n - 1:
                if not (np.isfinite(v).all() and np.isfinite(q).all()):
                    raise DivergenceError("non-finite state")
                runaway = np.abs(v[spin_idx]) > spin_bound
                if runaway.any():
                    k = int(np.argmax(runaway))
                    raise DivergenceError(f"wheel {system.vehicle.wheels[k].name} spins at {v[spin_idx[k]]:.4g} rad/s, "
                                          f"beyond 3x its velocity limit {spin_lim[k]:.4g} rad/s")
                ke = system.kinetic_energy(q, v)
                if ke > energy_limit:
                    raise DivergenceError(f"kinetic energy {ke:.4g} J exceeds the bound {energy_limit:.4g} J")
                amp = _chatter(v_prev2, v_prev, v, dt) if i >= 2 else 0.0
                if amp > 0.0 and amp >= 0.97 * chatter_amp:  # sustained or growing, not decaying
                    chatter_count += 1
                    if chatter_count >= CHATTER_CHECKS:
                        raise DivergenceError("the velocity oscillates at the step frequency (unresolved stiff mode)")
                elif amp == 0.0:
                    chatter_count = 0
                chatter_amp = amp
            if (integrator == "semi_implicit" and system.contact is not None
                    and i % stability_every == min(99, stability_every - 1)):
                omega_max = system.explicit_stiffness_frequency(q, v, t + dt)
                if omega_max * dt >= 2.0:
                    dt_max = 1.5 / omega_max
                    raise DivergenceError(f"dt is beyond the explicit stiffness limit of semi_implicit: "
                                          f"omega_max dt = {omega_max * dt:.3g} >= 2 (omega_max = {omega_max:.4g} rad/s)")
            if explicit and system.contact is not None and i % stability_every == stability_every - 1:
                dt_max = system.stability_limit(q, v, t + dt, integrator)
                if math.isfinite(dt_max) and dt > dt_max:
                    raise DivergenceError(f"dt is beyond the linear stability limit {dt_max:.3g} s of {integrator} "
                                          "at the current state (the result would be a bounded but wrong solution)")
    except DivergenceError as exc:
        if explicit:
            if not math.isfinite(dt_max) and np.isfinite(v_prev).all():
                dt_max = system.stability_limit(q_prev, v_prev, t, integrator)
            suggested = 0.8 * dt_max if math.isfinite(dt_max) and dt_max < dt else dt / 4.0
        elif integrator == "semi_implicit" and math.isfinite(dt_max) and dt_max < dt:
            suggested = dt_max
        else:
            suggested = dt / 2.0 if integrator == "implicit" else dt / 4.0
        msg = (f"rollout diverged at t = {t:.4g} s with dt = {dt:g} s ({integrator}): {exc}. "
               f"Suggested dt <= {suggested:.3g} s"
               + ("" if integrator == "implicit" else ", or integrator='implicit' (stable at dt = 10 ms)"))
        err = DivergenceError(msg)
        err.suggested_dt = suggested
        err.t = t
        raise err from None
    return q, v, n


def simulate(scenario: Scenario) -> Trajectory:
    """Roll out a :class:`Scenario` and return the :class:`~rover_dyn.trajectory.Trajectory`
    (samples every ``record_dt`` from t = 0, after the settle phase)."""
    system, steer = build_system(scenario)
    q, v = initial_state(system, scenario, steer)
    dt = scenario.dt
    ctrl = system.controller
    speed = max(abs(p(0.0)) for p in ctrl.wheel_speed) if ctrl.wheel_speed else 0.0
    limit = energy_bound(system, max(speed, 1.0))
    wall0 = time.perf_counter()
    if scenario.settle_s > 0:
        saved = ctrl.wheel_speed
        ctrl.wheel_speed = [type(p)(0.0) for p in saved]
        q, v, _ = run(system, q, v, -scenario.settle_s, scenario.settle_s, dt, scenario.integrator, energy_limit=limit)
        ctrl.wheel_speed = saved
        ctrl.integral[:] = 0.0
    every = max(1, int(round(scenario.record_dt / dt))) if scenario.record_dt > 0 else 1
    n_steps = int(round(scenario.duration_s / dt))
    rec = _Recorder(system, n_steps // every + 1)
    system.acceleration(q, v, 0.0)  # wheel state at t = 0
    rec.record(system, 0.0, q, v)
    q, v, steps = run(system, q, v, 0.0, scenario.duration_s, dt, scenario.integrator,
                      record_every=every, recorder=rec, energy_limit=limit)
    wall = time.perf_counter() - wall0
    k = rec.k
    meta = {"scenario": scenario.describe(), "vehicle": system.vehicle.name, "mass_kg": system.vehicle.mass,
            "steer_joints": list(system.vehicle.steer_joints), "steer_rad": steer.tolist(),
            "steps": steps, "wall_s": wall, "real_time_factor": (scenario.duration_s + scenario.settle_s) / wall if wall > 0 else None}
    return Trajectory(t=rec.t[:k], q=rec.q[:k], v=rec.v[:k], wheel_names=system.vehicle.wheel_names,
                      slip=rec.slip[:k], slip_angle=rec.slip_angle[:k], sinkage=rec.sinkage[:k],
                      wrench=rec.wrench[:k], wheel_center=rec.center[:k], meta=meta)


# --------------------------------------------------------------------------------------
# CLI: rover-dyn simulate
# --------------------------------------------------------------------------------------

def register_cli(subparsers) -> None:
    p = subparsers.add_parser("simulate", help="roll out the all-wheel dynamics model (seed section V)",
                              description="Roll out a URDF rover on loose soil; writes trajectory CSV+NPZ, plots, summary.json.")
    p.add_argument("--urdf", default="urdf/rover4.urdf", help="URDF file (default: urdf/rover4.urdf)")
    p.add_argument("--soil", default="jfr2007", help="soil preset name (default: jfr2007)")
    p.add_argument("--effects", default=None, help="comma-separated contact-law effects (default: all)")
    p.add_argument("--terrain", default=None, help="flat[:z0] or slope:<deg>[:<uphill_yaw_deg>] (default: flat)")
    p.add_argument("--steer-deg", type=float, default=0.0, help="steering angle δ [deg]")
    p.add_argument("--steer-pattern", default="front", choices=STEER_PATTERNS)
    p.add_argument("--wheel-speed-rad-s", type=float, default=0.4, help="wheel spin rate ω [rad/s]")
    p.add_argument("--duration-s", type=float, default=13.0)
    p.add_argument("--dt", type=float, default=1e-3, help="time step [s]")
    p.add_argument("--integrator", default="semi_implicit", choices=sorted(integrators.INTEGRATORS))
    p.add_argument("--settle-s", type=float, default=1.0)
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=_run_cli)


def _run_cli(args) -> int:
    scenario = Scenario(urdf=args.urdf, soil=args.soil, effects=args.effects, terrain=args.terrain,
                        steer_deg=args.steer_deg, steer_pattern=args.steer_pattern,
                        wheel_speed_rad_s=args.wheel_speed_rad_s, duration_s=args.duration_s, dt=args.dt,
                        integrator=args.integrator, settle_s=args.settle_s)
    traj = simulate(scenario)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    traj.save_csv(out / "trajectory.csv")
    traj.save_npz(out / "trajectory.npz")
    summary = summarize(traj)
    write_text_atomic(out / "summary.json", json.dumps(summary, indent=2, default=str))
    plot_trajectory(traj, out)
    print(f"simulate: {traj.n_samples} samples, end pose x = {summary['end_pose']['x_m']:.4f} m, "
          f"y = {summary['end_pose']['y_m']:.4f} m, yaw = {summary['end_pose']['yaw_deg']:.3f} deg; "
          f"real-time factor {summary['real_time_factor']:.1f}; wrote {out}")
    return 0


def summarize(traj: Trajectory) -> dict:
    """End pose, path length, turning radius estimate and per-wheel means over the last half."""
    pose = traj.base_pose_planar()
    half = traj.t >= traj.t[-1] / 2
    dxy = np.diff(pose[:, :2], axis=0)
    path = float(np.sum(np.hypot(dxy[:, 0], dxy[:, 1])))
    dyaw = float(pose[-1, 2] - pose[0, 2])
    return {
        "meta": traj.meta,
        "end_pose": {"t_s": float(traj.t[-1]), "x_m": float(pose[-1, 0]), "y_m": float(pose[-1, 1]),
                     "yaw_deg": math.degrees(pose[-1, 2])},
        "path_length_m": path,
        "turning_radius_m": (path / abs(dyaw)) if abs(dyaw) > 1e-6 else None,
        "wheels": {w: {"slip_mean": float(traj.slip[half, i].mean()),
                       "slip_angle_deg_mean": float(np.degrees(traj.slip_angle[half, i]).mean()),
                       "sinkage_m_mean": float(traj.sinkage[half, i].mean())}
                   for i, w in enumerate(traj.wheel_names)},
        "real_time_factor": traj.meta.get("real_time_factor"),
    }


def plot_trajectory(traj: Trajectory, out: Path) -> None:
    """path.png (x–y of the base and wheel tracks) and wheels.png (slip, slip angle, sinkage)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pose = traj.base_pose_planar()
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(pose[:, 0], pose[:, 1], "k-", lw=2, label="base")
    for i, w in enumerate(traj.wheel_names):
        ax.plot(traj.wheel_center[:, i, 0], traj.wheel_center[:, i, 1], lw=0.8, label=w)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.set_title(f"path ({traj.meta.get('vehicle', '')})")
    fig.tight_layout()
    fig.savefig(out / "path.png", dpi=120)
    plt.close(fig)
    fig, axs = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for i, w in enumerate(traj.wheel_names):
        axs[0].plot(traj.t, traj.slip[:, i], label=w)
        axs[1].plot(traj.t, np.degrees(traj.slip_angle[:, i]))
        axs[2].plot(traj.t, 1e3 * traj.sinkage[:, i])
    axs[0].set_ylabel("slip ratio s [-]")
    axs[1].set_ylabel("slip angle β [deg]")
    axs[2].set_ylabel("sinkage h [mm]")
    axs[2].set_xlabel("t [s]")
    axs[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "wheels.png", dpi=120)
    plt.close(fig)
