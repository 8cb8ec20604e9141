"""Linearisation of the step: the soil generalized forces' Jacobians and the operators the
integrators build from them.

* :func:`_soil_jacobians`: ∂Q/∂q and ∂Q/∂v of Q = Σ_k J_kᵀ w_k (the soil wrenches of
  eq. 19 as generalized forces), with the chords near standstill the integrators use, by
  one batched call of the contact law (16 evaluations per wheel, those not needed off the
  ground) on a coarser quadrature
  (:data:`JACOBIAN_NODES`);
* :func:`_sym_upper_matmul`: H⁻¹ B from Pinocchio's upper-triangular ``Minv``;
  :func:`_assemble`: A_q, A_v of the linearisation from the ABA derivatives and H⁻¹ ∂Q;
* :func:`_implicit_euler_dv`: the linear solve of the linearly implicit Euler step
  (:func:`_implicit_euler_update`: with v⁺ and dt v⁺);
* :func:`_implicit_operator`: the velocity operator S = (I − dt A)⁻¹ of the semi-implicit
  step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np

from ._numba_cache import njit_no_runtime
from .errors import ParameterError
from .terramechanics.contact import P_BETAB, gauss_nodes
from .terramechanics.slip import (
    STICK_CAP,
    STICK_KX,
    STICK_KY,
    W_FACTOR,
    _patch_force,
    _standstill_weight,
    _wrench_batch,
)

#: Gauss–Legendre nodes per segment of the contact law's quadrature in the integrators'
#: Jacobian (the law itself: ContactModel.n_nodes, 11 by default). A Jacobian only has to be
#: close for a linearly implicit (W-)method to stay first order and stable; 5 nodes cost
#: ~60 % of 11 and moved the seed manoeuvre's end pose at dt = 50 ms by ~1 mm (against the
#: 0.1 ms reference: benchmarks/bench_accuracy.py). ``exact=True`` uses the law's own nodes.
JACOBIAN_NODES = 5


def jacobian_rule(nodes: np.ndarray, weights: np.ndarray, exact: bool, n: int = JACOBIAN_NODES):
    """(nodes, weights) of the quadrature for :func:`_soil_jacobians`: the law's own
    (``exact``, or when it has no more than n nodes), else n Gauss–Legendre nodes per
    segment."""
    if exact or nodes.shape[0] <= n:
        return nodes, weights
    rule = _RULES.get(n)
    if rule is None:
        rule = _RULES[n] = gauss_nodes(n)
    return rule[0].copy(), rule[1].copy()


#: {n: gauss_nodes(n)} of :func:`jacobian_rule` (NumPy's leggauss is ~0.3 ms a call)
_RULES: dict = {}


#: Window secants of :func:`_soil_jacobians`: for a wheel creeping near standstill (its largest
#: speed at least MOVING_FACTOR v_eps and below SLOW_FACTOR v_eps, the low-speed zone of
#: :data:`rover_dyn.system.LOW_SPEED_FACTOR`) each velocity column may also be the secant over
#: +-WINDOW_FACTOR v_eps (the standstill blend's speed scale).
SLOW_FACTOR = 20.0
WINDOW_FACTOR = W_FACTOR
MOVING_FACTOR = 0.05
#: The static patch force's fade enters the integrators' soil Jacobians for a wheel whose
#: patch carries at least this share 1 - w of the wrench (its speeds below ~11 mm/s).
PATCH_SHARE = 0.01


@numba.njit(cache=True, inline="always")
def _take_if_it_damps(dw, i, Fp, Mp, F0, M0, idx, k, st):
    """Velocity column i of ``dw`` <- the difference quotient of evaluation row ``idx`` over the
    step ``st`` (a chord or a window secant of :func:`_soil_jacobians`), where its self-damping
    (-dF_x/dv_x, -dF_y/dv_y, -dM_y/domega) exceeds that of the column there now."""
    if i == 2:
        w_self = (Mp[idx, 1] - M0[k, 1]) / st  # M_y against omega
        t_self = dw[4, 2]
    else:
        w_self = (Fp[idx, i] - F0[k, i]) / st  # F_x against v_x, F_y against v_y
        t_self = dw[i, i]
    if -w_self > -t_self:
        for e in range(3):
            dw[e, i] = (Fp[idx, e] - F0[k, e]) / st
            dw[3 + e, i] = (Mp[idx, e] - M0[k, e]) / st


@numba.njit(cache=True, inline="always")
def _inside_zone(i, step, radius, vy_zone, v_eps):
    """Whether chord i (0 v_x, 1 v_y, 2 omega; ``step`` its length, [rad/s] for omega) stays
    inside its regularisation zone (:func:`_soil_jacobians`), where the tangent is kept."""
    length = abs(step if i < 2 else step * radius)
    return length < (vy_zone if i == 1 else 2.0 * v_eps)


@numba.njit(cache=True)
def _soil_jacobians(
    J,
    support,
    P,
    C,
    p,
    VX,
    VY,
    OM,
    H,
    Fz_damped,
    radius,
    u,
    wq,
    v_eps,
    c_z,
    with_h,
    dQ_dq,
    dQ_dv,
    exact,
    patch,
    stick,
):
    """∂Q/∂q and ∂Q/∂v (nv, nv) of the soil generalized forces Q = Σ_k J_kᵀ w_k.

    w_k (contact frame, about the centre) depends on u_k = (v_x, v_y, ω, h); ∂w/∂u by
    forward differences of the contact law (one batch of 16W wheels: the base point, four
    tangent steps, three chords; on the quadrature (u, wq) of :func:`jacobian_rule`, both
    ends of every difference on the same rule); the damper −c_z v_n
    analytically. For v_x, v_y and ω the column used is the *chord* to zero velocity,
    (w(u) − w(u with u_i = 0)) / u_i, wherever its self-damping (−∂F_x/∂v_x, −∂F_y/∂v_y,
    −∂M_y/∂ω) exceeds the tangent's: the slip forces saturate like Coulomb friction near
    standstill (|s| = 1 once |r ω| or |v_x| exceeds the tiny regularisation scale), where the
    tangent is ~0 and a linearly implicit step chatters across zero; the chord makes the
    step land near rest instead (any Jacobian keeps a W-method consistent). Chords are
    only taken outside the regularisation zone (|u_i| > 2 v_eps). For v_y that zone is
    narrower where the wheel rolls or slides (max(|v_x|, |r ω|) >= 2 v_eps): there F_y
    saturates over the bulldozing force's smooth sign tanh(β / β_b) (β = atan2(v_y, max(v_x,
    v_eps)) in the frame of travel, β_b = 2°: :mod:`rover_dyn.terramechanics.contact`), i.e.
    over |v_y| ~ max(v_x, v_eps) tan β_b, below 2 v_eps for any v_x < 57 mm/s, and the v_y
    chord is taken past that width (along it neither the standstill blend, v_y not being the
    wheel's largest speed, nor the slip ratio moves). rover4 on a 5° Apollo_regolith_loose
    uphill, its wheels spinning at r ω = 84 mm/s, the centres at v_x = 9 mm/s: F_y reaches
    ∓5.7 N at |v_y| = 0.5 mm/s (slope ~2e4 N s/m at 0, ~1e3 N s/m past 1 mm/s; the lateral
    shear alone is linear there, 1.2 kN s/m), and with the tangent the implicit step at 5 ms
    swung v_y between +1.0 and −1.7 mm/s, a Coulomb chatter (9 of 20 neighbouring scenarios
    on that slope, steer −10 to 5°, tow −15 to 10 N, chattered at 5 ms, none with the chord;
    none of the same 20 on flat ground). Near standstill (every
    speed of the wheel below SLOW_FACTOR v_eps = 20 mm/s) a column may also be a *window
    secant*, (w(u_i ± δ) − w(u)) / ±δ with δ = WINDOW_FACTOR v_eps = 5 mm/s (δ / r for ω),
    where it damps more: there the standstill blend ramps the saturated slip forces in over a
    few mm/s (a regularised Coulomb law, slope up to F_cap / δ), so the tangent at a point of
    the ramp's flat foot is ~0 and the step lands on its steep part, whose tangent sends it
    back: a two-step cycle at the step frequency (rovers with locked wheels held at rest on
    40° slopes of Apollo_regolith_dense and KLS-1, the wheels' spin alternating between r ω =
    −0.2 and −2.5 mm/s at dt = 1 ms). The secant over the ramp damps that cycle; rest states
    are unchanged (a W-method's fixed points are the ODE's), and away from standstill those
    evaluations are made off the ground (free) and unused. A wheel at rest (every speed below
    MOVING_FACTOR v_eps = 0.05 mm/s) keeps the tangent: the static patch holds it and its
    damper is in the Jacobian; with the secants there too the first large implicit step from
    rest was damped a step's worth (the seed manoeuvre's end-pose error at 50 / 75 ms against
    0.1 ms went 2.19 / 3.50 -> 4.12 / 7.27 mm; with the bound 2.19 / 2.64 mm; 0.5 mm/s let the
    locked-wheel stick-slip on a 40° slope drift 0.36 mm from its dt = 0.25 ms creep in 3 s).
    Where a wheel spins against its travel (r ω and v_x of opposite signs, |v_x − r ω| >= 2
    v_eps) the v_x and ω columns may also be *slip chords*, to the rolling state along the
    column (v_x → r ω, ω → v_x / r: zero slip velocity), where they damp more: there the
    friction on the slip velocity u = v_x − r ω saturates, and neither chord to zero velocity
    crosses u = 0 (both keep its sign), so the columns saw the forward/reverse blend of the law
    (a slope in v_x + r ω) rather than the friction (Ding2011, 39.5 N tow, the wheels commanded
    from 1 rad/s to 0 at dt = 10 ms: u chattered between +30 and −40 mm/s, s = ∓1). A creeping
    wheel (its window secants evaluated) takes the slip chords too, wherever |u| >= MOVING_FACTOR
    v_eps: near standstill s = u / max(|r ω|, |v_x|, v_eps) makes F_x a regularised Coulomb
    friction on u of width ~v_eps, and narrower where the wheel slides sideways (the lateral
    ratio |v_y| / v_eps saturates the shear), inside the 2 v_eps zone of the chords to zero
    velocity and far inside the window secants' ±5 mm/s, so no column had the friction's slope
    across u = 0 (rover4 settling on a 25° Ding2011 cross slope, steer ±8°, the wheels sliding
    sideways at 5 mm/s: F_x goes from +35 to −15 N within |u| ~ 1 mm/s, and at implicit 2.5-5
    ms u swung between −1.2 and +1.4 mm/s on the front wheels until the monitor stopped the
    settle phase). Inside a friction's linear zone its chord to the zero is its tangent to
    first order, so no zone is needed beyond the at-rest bound. For the integrators'
    Jacobians (the implicit step's and, for its dissipative part, the semi-implicit
    operator's; unless ``exact``), each evaluation also carries the static patch force's fade
    with the blend, (g(u') − g(u)) F_stick(u), g = 1 − w, F_stick the patch force at u
    (:func:`rover_dyn.terramechanics.slip._stick_batch`; its damper is
    :func:`rover_dyn.system._stick_damping`), for a wheel whose patch carries a share g(u) >=
    PATCH_SHARE: for a wheel held by a load the patch force is large and fades over a few mm/s,
    and without that slope the window secants saw only the law ramping in (rocker_bogie6 on a
    25° slope, 33.8 N tow, a rear wheel creeping at 2 mm/s: its drive and steer chattered at
    1-10 ms). The slip dependence of
    F_z (through theta_m) is left out: it is no damping, and at standstill its slope is
    huge and would make the implicit step amplify rather than damp. ``exact=True`` keeps
    the plain tangent Jacobian on the law's own quadrature (for checks against finite
    differences). u_k = G_k v with G_k from the wheel-centre Jacobian
    J_lin,p = J_lin − [p]× J_ang (world Jacobian ``J`` about the origin) and the contact
    axes; ∂h/∂q = −n·J_lin,p (tangent space). ``patch`` (W, 2), ``stick`` (W, N_STICK): the
    patch state and coefficients of the last evaluation (read only for the fade)."""
    nw = VX.shape[0]
    nv = J.shape[1]
    # blocks 0-3: tangents, 4-6: chords, 7: the base point, 8-13: window secants, 14-15: slip chords
    m = 16 * nw
    X0 = np.empty(m)
    X1 = np.empty(m)
    X2 = np.empty(m)
    X3 = np.empty(m)
    steps = np.empty((15, nw))  # rows 0-3 tangents, 4-6 chords, 7-12 window secants (+, -), 13-14 slip chords
    vy_zone = np.empty(nw)  # the v_y chord's regularisation zone [m/s] (v_x's and r omega's: 2 v_eps)
    window = np.zeros(nw, dtype=np.bool_)  # the wheel creeps: its window secants are evaluated
    slipc = np.zeros(nw, dtype=np.bool_)  # r omega against v_x, or the wheel creeps: its slip chords are evaluated
    for k in range(nw):
        base = (VX[k], VY[k], OM[k], H[k])
        floor = (1e-3, 1e-3, 1e-2, 1e-3)
        for i in range(4):
            steps[i, k] = max(abs(base[i]), floor[i]) * 1e-5
        for i in range(16):
            idx = i * nw + k
            X0[idx] = VX[k]
            X1[idx] = VY[k]
            X2[idx] = OM[k]
            X3[idx] = H[k]
        X0[0 * nw + k] += steps[0, k]
        X1[1 * nw + k] += steps[1, k]
        X2[2 * nw + k] += steps[2, k]
        X3[3 * nw + k] = min(H[k] + steps[3, k], radius[k] * (1.0 - 1e-9))
        steps[3, k] = X3[3 * nw + k] - H[k]
        if not with_h:  # the h column feeds dQ_dq only: that evaluation off the ground is free
            X3[3 * nw + k] = 0.0
        X0[4 * nw + k] = 0.0  # chords to zero velocity
        steps[4, k] = -VX[k]
        X1[5 * nw + k] = 0.0
        steps[5, k] = -VY[k]
        X2[6 * nw + k] = 0.0
        steps[6, k] = -OM[k]
        # the chords' regularisation zones: 2 v_eps; for v_y of a wheel rolling or sliding, at
        # most the width of the bulldozing force's smooth sign (see the docstring)
        vy_zone[k] = 2.0 * v_eps
        if max(abs(VX[k]), abs(radius[k] * OM[k])) >= 2.0 * v_eps:
            d = 1.0 if radius[k] * OM[k] + VX[k] >= 0.0 else -1.0  # the law's direction of travel
            vy_zone[k] = min(2.0 * v_eps, max(d * VX[k], v_eps) * math.tan(p[P_BETAB]))
        for i in range(3):  # a chord that will not be used (see below) is evaluated off the ground (free)
            if exact or _inside_zone(i, steps[4 + i, k], radius[k], vy_zone[k], v_eps):
                X3[(4 + i) * nw + k] = 0.0
        # window secants over +-WINDOW v_eps near standstill (see the docstring)
        vmax = max(abs(VX[k]), abs(VY[k]), abs(radius[k] * OM[k]))
        window[k] = not exact and MOVING_FACTOR * v_eps <= vmax < SLOW_FACTOR * v_eps
        dvel = WINDOW_FACTOR * v_eps
        X0[8 * nw + k] += dvel
        X0[11 * nw + k] -= dvel
        X1[9 * nw + k] += dvel
        X1[12 * nw + k] -= dvel
        X2[10 * nw + k] += dvel / radius[k]
        X2[13 * nw + k] -= dvel / radius[k]
        for i in range(3):
            steps[7 + i, k] = dvel if i < 2 else dvel / radius[k]
            steps[10 + i, k] = -steps[7 + i, k]
        for i in range(6):
            if not window[k]:
                X3[(8 + i) * nw + k] = 0.0
        # slip chords where the wheel spins against its travel or creeps (see the docstring):
        # v_x to r omega, omega to v_x / r (the rolling state, zero slip velocity)
        rw = radius[k] * OM[k]
        slip_speed = abs(VX[k] - rw)
        against = VX[k] * rw < 0.0 and slip_speed >= 2.0 * v_eps
        slipc[k] = not exact and (against or (window[k] and slip_speed >= MOVING_FACTOR * v_eps))
        X0[14 * nw + k] = rw
        steps[13, k] = rw - VX[k]
        X2[15 * nw + k] = VX[k] / radius[k]
        steps[14, k] = VX[k] / radius[k] - OM[k]
        if not slipc[k]:
            X3[14 * nw + k] = 0.0
            X3[15 * nw + k] = 0.0
    Fp = np.empty((m, 3))
    Mp = np.empty((m, 3))
    Sp = np.empty(m)
    Bp = np.empty(m)
    _wrench_batch(p, X0, X1, X2, X3, u, wq, v_eps, Fp, Mp, Sp, Bp)
    if not exact:  # the static patch force's fade with the blend (see the docstring)
        for k in range(nw):
            cap = stick[k, STICK_CAP]
            rw = radius[k] * OM[k]
            g0 = 1.0 - _standstill_weight(rw, VX[k], VY[k], v_eps)
            if cap <= 0.0 or g0 < PATCH_SHARE:
                continue
            fx, fy, _ = _patch_force(
                stick[k, STICK_KX], stick[k, STICK_KY], cap, patch[k, 0], patch[k, 1], VX[k] - rw, VY[k]
            )
            for i in range(16):
                idx = i * nw + k
                if X3[idx] <= 0.0:
                    continue
                dg = (1.0 - _standstill_weight(radius[k] * X2[idx], X0[idx], X1[idx], v_eps)) - g0
                if dg != 0.0:
                    Fp[idx, 0] += dg * fx
                    Fp[idx, 1] += dg * fy
                    Mp[idx, 1] -= radius[k] * dg * fx
    F0 = Fp[7 * nw :]
    M0 = Mp[7 * nw :]
    for i in range(nv):
        for j in range(nv):
            dQ_dq[i, j] = 0.0
            dQ_dv[i, j] = 0.0
    Jl = np.zeros((3, nv))
    Ja = np.zeros((3, nv))
    G = np.zeros((4, nv))
    back = np.zeros((nv, 6))
    dw = np.zeros((6, 4))
    tmp = np.zeros((6, nv))
    for k in range(nw):
        px = P[k, 0]
        py = P[k, 1]
        pz = P[k, 2]
        for c in range(nv):
            if support[k, c]:
                a0 = J[3, c]
                a1 = J[4, c]
                a2 = J[5, c]
                Ja[0, c] = a0
                Ja[1, c] = a1
                Ja[2, c] = a2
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
            if _inside_zone(i, st, radius[k], vy_zone[k], v_eps):
                continue  # inside the regularisation zone the tangent is the right slope
            _take_if_it_damps(dw, i, Fp, Mp, F0, M0, (4 + i) * nw + k, k, st)
        for i in range(3 if window[k] else 0):  # window secants where they damp more
            for j in (7 + i, 10 + i):  # steps rows -> evaluation blocks 8 + i (+), 11 + i (-)
                _take_if_it_damps(dw, i, Fp, Mp, F0, M0, (j + 1) * nw + k, k, steps[j, k])
        if slipc[k]:  # slip chords of v_x and omega where they damp more
            _take_if_it_damps(dw, 0, Fp, Mp, F0, M0, 14 * nw + k, k, steps[13, k])
            _take_if_it_damps(dw, 2, Fp, Mp, F0, M0, 15 * nw + k, k, steps[14, k])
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
def _assemble(ddq_dq, ddq_dv, Minv, dQ_dq, dQ_dv, A_q, A_v):
    """A_q = ∂a/∂q + H⁻¹ ∂Q/∂q and A_v = ∂a/∂v + H⁻¹ ∂Q/∂v (nv, nv) in one compiled pass:
    ∂a/∂(q, v) and H⁻¹ (its upper triangle) as ``pin.computeABADerivatives`` leaves them in
    ``data.ddq_dq``, ``data.ddq_dv``, ``data.Minv``; ∂Q/∂(q, v) the generalized forces'
    Jacobians (motors, soil). No copies of Pinocchio's arrays, no mirrored H⁻¹."""
    n = Minv.shape[0]
    for i in range(n):
        for j in range(n):
            A_q[i, j] = ddq_dq[i, j]
            A_v[i, j] = ddq_dv[i, j]
    for i in range(n):
        for k in range(n):
            m = Minv[i, k] if k >= i else Minv[k, i]
            if m != 0.0:
                for j in range(n):
                    A_q[i, j] += m * dQ_dq[k, j]
                    A_v[i, j] += m * dQ_dv[k, j]


@numba.njit(cache=True)
def _implicit_euler_dv(a, A_q, A_v, v, dt, dv):
    """Δv of the linearly implicit Euler step: (I − dt A_v − dt² A_q) Δv = dt (a + dt A_q v),
    by Gaussian elimination with partial pivoting (LAPACK dgesv's algorithm, in one compiled
    call: :func:`_step_factor` then :func:`_step_solve`). Returns 0, or 1 if the step
    operator is singular (Δv is then NaN)."""
    n = v.shape[0]
    LU = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    singular = _step_factor(A_q, A_v, dt, LU, piv)
    _step_solve(LU, piv, singular, A_q, a, v, dt, dv)
    return singular


@numba.njit(cache=True)
def _implicit_euler_update(a, A_q, A_v, v, dt):
    """(v⁺, dt v⁺) of the linearly implicit Euler step (NaN where the step operator is
    singular), in one compiled call: :func:`_step_factor` then :func:`_step_solve`."""
    n = v.shape[0]
    LU = np.empty((n, n))
    piv = np.empty(n, dtype=np.int64)
    dv = np.empty(n)
    singular = _step_factor(A_q, A_v, dt, LU, piv)
    return _step_solve(LU, piv, singular, A_q, a, v, dt, dv)


@numba.njit(cache=True)
def _step_factor(A_q, A_v, dt, LU, piv):
    """LU ← the factors of the linearly implicit Euler step operator I − dt A_v − dt² A_q
    (partial pivoting, whole rows swapped, the multipliers below the diagonal; ``piv[c]``
    the row swapped with row c). Returns 0, or 1 if the operator is singular (the solve then
    gives NaN). The one elimination of the implicit step: :func:`_implicit_euler_dv` is this
    and :func:`_step_solve`; the kept linearisation of a W-step reuses the factors."""
    n = A_q.shape[0]
    for i in range(n):
        for j in range(n):
            LU[i, j] = -dt * A_v[i, j] - dt * dt * A_q[i, j]
        LU[i, i] += 1.0
    for c in range(n):
        piv[c] = c
    for c in range(n):
        p = c
        big = abs(LU[c, c])
        for r in range(c + 1, n):
            if abs(LU[r, c]) > big:
                big = abs(LU[r, c])
                p = r
        if big == 0.0 or not np.isfinite(big):
            return 1
        piv[c] = p
        if p != c:
            for j in range(n):
                LU[c, j], LU[p, j] = LU[p, j], LU[c, j]
        for r in range(c + 1, n):
            f = LU[r, c] / LU[c, c]
            LU[r, c] = f
            if f != 0.0:
                for j in range(c + 1, n):
                    LU[r, j] -= f * LU[c, j]
    return 0


@numba.njit(cache=True)
def _step_solve(LU, piv, singular, A_q, a, v, dt, dv):
    """(v⁺, dt v⁺) of the linearly implicit Euler step with the factors of
    :func:`_step_factor` (of this step's operator, or of an earlier one: a W-method):
    (I − dt A_v − dt² A_q) Δv = dt (a + dt A_q v), v⁺ = v + Δv; ``dv`` ← Δv. NaN where the
    factored operator was singular. The row swaps first, then the stored eliminations: each
    row sees the operations of an elimination that carries the right-hand side along, in
    the same order (the same numbers bit for bit)."""
    n = v.shape[0]
    v_next = np.empty(n)
    dq = np.empty(n)
    _step_solve_into(LU, piv, singular, A_q, a, v, dt, dv, np.empty(n), v_next, dq)
    return v_next, dq


@numba.njit(cache=True)
def _step_solve_into(LU, piv, singular, A_q, a, v, dt, dv, b, v_next, dq):
    """:func:`_step_solve` into v_next, dq (n,), with the right-hand side's work array b (n,)
    (it allocates nothing)."""
    n = v.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += A_q[i, j] * v[j]
        b[i] = dt * (a[i] + dt * acc)
    if singular:
        for i in range(n):
            dv[i] = np.nan
            v_next[i] = np.nan
            dq[i] = np.nan
        return
    for c in range(n):  # the swaps of the factorisation, then the eliminations
        p = piv[c]
        if p != c:
            b[c], b[p] = b[p], b[c]
    for c in range(n):
        for r in range(c + 1, n):
            f = LU[r, c]
            if f != 0.0:
                b[r] -= f * b[c]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= LU[i, j] * dv[j]
        dv[i] = acc / LU[i, i]
    for i in range(n):
        v_next[i] = v[i] + dv[i]
        dq[i] = v_next[i] * dt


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


def stiffness_frequency(A_q: np.ndarray) -> float:
    """ω_max = max sqrt|eig(A_q)| [rad/s]: the stiffest spring of a linearisation (steering
    PD, drive integral, vertical soil, differential). NaN if A_q is not finite."""
    if not np.isfinite(A_q).all():
        return float("nan")
    return float(np.sqrt(np.abs(np.linalg.eigvals(A_q))).max())


def explicit_dt_limit(A_q: np.ndarray, A_v: np.ndarray, amplification) -> float:
    """Largest dt [s] for which an explicit one-step method with stability function R
    (``amplification``, e.g. 1 + z for forward Euler) is linearly stable: |R(dt λ)| <= 1 for
    the eigenvalues λ of [[0, I], [A_q, A_v]]. Genuinely unstable modes (Re λ > 0: tipping...)
    are left out, as no dt fixes them. Bisection on [0, 1] s; NaN if A is not finite."""
    nv = A_q.shape[0]
    A = np.block([[np.zeros((nv, nv)), np.eye(nv)], [A_q, A_v]])
    if not np.isfinite(A).all():
        return float("nan")
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 1e-9]
    if lam.size == 0:
        return float("inf")

    def stable(h):
        return bool(np.all(np.abs(amplification(h * lam)) <= 1.0 + 1e-9))

    if np.any(lam.real > 1e-9):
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


#: Why :class:`JacobianReuse` refreshed the linearisation (``RoverSystem.refresh_reasons``
#: counts them in this order; codes 1.. of :func:`_stale_reason`).
REFRESH_REASONS = (
    "first",  # no linearisation yet, a new dt, or a state that does not continue the last step
    "contact",  # a wheel came into or left contact
    "sinkage",
    "speed",  # a wheel's v_x, v_y or r ω
    "slip",  # slip ratio or slip angle
    "residual",  # the last step's implicit-Euler residual
    "age",
    "low_speed",  # a loaded wheel in the contact law's low-speed zone
    "motors",  # the steering saturation changed (the motors' ∂τ/∂q)
    "patch",  # a static patch's damper engaged, released or changed
)


@dataclass(frozen=True)
class JacobianReuse:
    """When the linearly implicit Euler step (``integrator="implicit"``) may keep the
    linearisation of an earlier step: A_q, A_v and the factored step operator
    I − dt A_v − dt² A_q. The step stays consistent (first order) with any Jacobian: it is a
    W-method (Hairer & Wanner, *Solving ODEs II*, §IV.7, Rosenbrock methods with an inexact
    Jacobian), and keeping the Newton matrix over several steps and refreshing it on a test is
    what stiff solvers do (CVODE: the Newton matrix kept up to 20 steps, its Jacobian up to
    50, refreshed when γ = h β changes by more than 30 % or the Newton iteration fails;
    Hindmarsh et al., ACM TOMS 31 (2005), §2.1). A stale Jacobian costs accuracy only through
    the stiff modes it damps, so the rule watches what the contact Jacobians depend on.

    The linearisation is recomputed at a step (in this order of reasons, REFRESH_REASONS):
    there is none yet, dt changed, or the state does not continue the last step; a wheel
    came into or left contact (h > 0); a loaded wheel's sinkage h moved by more than
    ``rel_sinkage`` of max(h_ref, ``sinkage_floor``); its v_x, v_y or r ω by more than
    ``rel_speed`` of max(|v_ref|, r |ω_ref|, ``speed_floor``); its slip ratio by more than
    ``slip`` or its slip angle by more than ``slip_angle_deg``; the last step's residual
    as an implicit Euler step, ρ = Δv − dt a(q⁺, v⁺) (zero for the exact implicit step),
    grew more than ``residual_growth`` times over the step before and exceeds
    ``residual_floor`` [m/s, rad/s]; the linearisation is ``max_age`` steps old; a loaded
    wheel is in the contact law's low-speed zone (``low_speed``; as the semi-implicit
    operator, ``system.LOW_SPEED_FACTOR``) and some loaded wheel's v_x, v_y or r ω moved by
    more than ``low_speed_floor`` [m/s] (a rover at rest keeps it); a static patch's damper
    coefficient moved by more than ``rel_patch`` of the larger value (engaged or released:
    1); or the steering saturation changed. ``max_age = 1`` recomputes at every step (the
    same numbers as no reuse).

    The defaults were chosen on the seed manoeuvre (rover4, jfr2007, δ = 15-20°, 0.4 rad/s,
    13 s) and rocker_bogie6 at 50 and 75 ms, and 10°/15° slopes, against the every-step
    linearisation and a 0.1 ms reference (benchmarks/bench_accuracy.py): 25 linearisations
    in 280 steps at 50 ms (35 in 187 at 75 ms), the end pose within 0.01 mm of the every-step
    one; on 10° uphill slopes at 10-50 ms within 0.1 mm of it. A rover
    creeping downhill while it settles (15° slope) needed the low-speed test: without it the
    settle phase ended one 0.1 s chunk earlier and the end pose moved 23 mm.
    """

    max_age: int = 20
    rel_sinkage: float = 0.1
    sinkage_floor: float = 1e-3
    rel_speed: float = 0.1
    speed_floor: float = 2e-3
    slip: float = 0.02
    slip_angle_deg: float = 1.0
    rel_patch: float = 0.2
    residual_floor: float = 1e-3
    residual_growth: float = 2.0
    low_speed: bool = True
    low_speed_floor: float = 1e-6

    def __post_init__(self):
        if not (isinstance(self.max_age, int) and not isinstance(self.max_age, bool) and 1 <= self.max_age <= 10_000):
            raise ParameterError("max_age", self.max_age, "an integer in [1, 10000] steps", "JacobianReuse")
        for f in fields(self)[1:]:
            if f.name == "low_speed":
                continue
            val = getattr(self, f.name)
            lo = 1.0 if f.name == "residual_growth" else 0.0
            if not (isinstance(val, (int, float)) and not isinstance(val, bool) and math.isfinite(val) and val >= lo):
                raise ParameterError(f.name, val, f"a finite number >= {lo:g}", "JacobianReuse")
        if not isinstance(self.low_speed, bool):
            raise ParameterError("low_speed", self.low_speed, "True or False", "JacobianReuse")

    def thresholds(self) -> np.ndarray:
        """The thresholds as :func:`_stale_reason` takes them."""
        return np.array(
            [
                self.rel_sinkage,
                self.sinkage_floor,
                self.rel_speed,
                self.speed_floor,
                self.slip,
                math.radians(self.slip_angle_deg),
                self.residual_floor,
                self.residual_growth,
                self.max_age,
                self.rel_patch,
                self.low_speed_floor,
            ]
        )


#: The rule of the implicit step unless a system says otherwise (``RoverSystem.jacobian_reuse``).
DEFAULT_REUSE = JacobianReuse()


@numba.njit(cache=True)
def _store_reference(ref, VX, VY, OM, H, slip, slip_angle, radius, stick):
    """ref (W, 8) ← each wheel's (v_x, v_y, r ω, h, s, β, c_x, c_y) at the linearisation
    (c_x, c_y: the static patch's damper coefficients, the first columns of ``stick``)."""
    for k in range(VX.shape[0]):
        ref[k, 0] = VX[k]
        ref[k, 1] = VY[k]
        ref[k, 2] = radius[k] * OM[k]
        ref[k, 3] = H[k]
        ref[k, 4] = slip[k]
        ref[k, 5] = slip_angle[k]
        ref[k, 6] = stick[k, 0]
        ref[k, 7] = stick[k, 1]


@numba.njit(cache=True)
def _stale_reason(wheel, th, v, v_last, dv, a, dt, res):
    """0 if the linearisation taken at the wheel state ``wheel[0]`` (:func:`_store_reference`)
    may be kept at the current one, else the code (index + 1 into REFRESH_REASONS) of the
    first test of :class:`JacobianReuse` that fails: 1 the state does not continue the last
    step (v is not v_last + Δv), 2 contact, 3 sinkage, 4 speed, 5 slip, 6 residual (``th``:
    :meth:`JacobianReuse.thresholds`; ``wheel``: (ref, v_x, v_y, ω, h, s, β, r) arrays).
    ``res[0]``: the last step's residual max|Δv − dt a|, replaced by this one's (inf when the
    state does not continue the last step)."""
    ref, VX, VY, OM, H, slip, slip_angle, radius, stick = wheel
    for i in range(v.shape[0]):
        if v[i] != v_last[i] + dv[i]:
            res[0] = np.inf
            return 1
    r = 0.0
    for i in range(v.shape[0]):
        r = max(r, abs(dv[i] - dt * a[i]))
    last = res[0]
    res[0] = r
    for k in range(VX.shape[0]):
        if (H[k] > 0.0) != (ref[k, 3] > 0.0):
            return 2
    for k in range(VX.shape[0]):
        if H[k] <= 0.0:
            continue
        if abs(H[k] - ref[k, 3]) > th[0] * max(ref[k, 3], th[1]):
            return 3
        scale = th[2] * max(abs(ref[k, 0]), abs(ref[k, 1]), abs(ref[k, 2]), th[3])
        if (
            abs(VX[k] - ref[k, 0]) > scale
            or abs(VY[k] - ref[k, 1]) > scale
            or abs(radius[k] * OM[k] - ref[k, 2]) > scale
        ):
            return 4
        if abs(slip[k] - ref[k, 4]) > th[4] or abs(slip_angle[k] - ref[k, 5]) > th[5]:
            return 5
        for e in range(2):
            c = stick[k, e]
            if abs(c - ref[k, 6 + e]) > th[9] * max(c, ref[k, 6 + e]):
                return 10
    if r > th[6] and r > th[7] * last:
        return 6
    return 0


@njit_no_runtime
def _reused_step(wheel, work, th, v, a, dt, pre, v_next, dq):
    """One linearly implicit Euler step with the kept linearisation, when the rule allows it
    (:func:`_stale_reason`; ``pre``: the code of a test failed before, or 0; the age test
    ``th[8]``): returns 0, with v_next, dq (n,) ← v⁺, dt v⁺ (:func:`_step_solve_into`), or
    the code when the linearisation must be refreshed first (v_next, dq untouched).
    ``work``: (LU, piv, A_q, v_last, dv, res, counters, rhs), counters = [singular, age], rhs
    the solve's work array; v_last ← v and the age counted on a kept step."""
    LU, piv, A_q, v_last, dv, res, counters, rhs = work
    code = _stale_reason(wheel, th, v, v_last, dv, a, dt, res)
    if pre == 8 and code == 0:  # in the low-speed zone: kept only while no loaded wheel moves
        ref, VX, VY, OM, H, _, _, radius, _ = wheel
        moved = 0.0
        for k in range(VX.shape[0]):
            if H[k] > 0.0:
                moved = max(moved, abs(VX[k] - ref[k, 0]), abs(VY[k] - ref[k, 1]), abs(radius[k] * OM[k] - ref[k, 2]))
        if moved <= th[10]:
            pre = 0
    if pre != 0 and code != 1:
        code = pre
    if code == 0 and counters[1] >= th[8]:
        code = 7
    if code != 0:
        return code
    _step_solve_into(LU, piv, counters[0], A_q, a, v, dt, dv, rhs, v_next, dq)
    for i in range(v.shape[0]):
        v_last[i] = v[i]
    counters[1] += 1
    return 0
