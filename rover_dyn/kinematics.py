"""Wheel kinematics, step 2 of the seed's procedure V.A: for each wheel, from the joint
placements and the world Jacobian, its centre p, axle a and centre velocity; the terrain
height and normal n below it; the *contact frame* x = a × n / |a × n| (heading: turns with
the steering, not with the spin), y = n × x, z = n; the velocities v_x, v_y, v_n of the
centre in that frame, the spin rate ω about y (= ω_wheel · a on flat ground), and the
geometric sinkage h = r − (p_z − z_terrain) n_z (seed eqs. 3–4 take s and β from these).

Compiled kernels (numba, all wheels in one call), filled in place:

* :func:`_parents_from_wheels`: placements of the wheels' parent bodies from the wheel
  placements (one product per wheel instead of a Pinocchio access per parent);
* :func:`_wheel_kinematics`: centres, contact frames, velocities, sinkage;
* :func:`_low_speed`: whether a loaded wheel is inside the contact law's low-speed
  regularisation zone (the Jacobians change fast there).

The kernels take the per-vehicle constants as a :class:`WheelGeometry` and fill a
:class:`WheelKinematics` of work arrays (:func:`wheel_geometry`, :func:`empty_kinematics`).

Units: m, m/s, rad/s; arrays (W, ...) in the order of ``Vehicle.wheels``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import pinocchio as pin

from .terrain import height_normal_nb
from .vehicle import Vehicle


class WheelGeometry(NamedTuple):
    """Per-vehicle constants of the wheel kinematics (W wheels, P distinct parent bodies)."""

    #: (W,) int64: index of each wheel's parent body in the (P, ...) parent arrays
    parent_of: np.ndarray
    #: (W,) int64: index of each drive joint in q
    drive_q: np.ndarray
    #: (W, 16): drive axis (3), joint-placement rotation row-major (9) and translation (3), joint nq (1)
    drive_geo: np.ndarray
    #: (W, nv) bool: the velocity entries that move wheel k (its support in the tree)
    support: np.ndarray
    #: (W, 3): axle and centre in the wheel-joint frame; (W,) radius r [m]
    axle_l: np.ndarray
    center_l: np.ndarray
    radius: np.ndarray


class WheelKinematics(NamedTuple):
    """Work arrays the kernels fill at each evaluation (world frame)."""

    Hs: np.ndarray  #: (W, 4, 4) wheel-joint placements
    Hp: np.ndarray  #: (P, 4, 4) parent-joint placements
    centers: np.ndarray  #: (W, 3) wheel centres p [m]
    frames: np.ndarray  #: (W, 3, 3) contact axes, columns x, y, n
    axles: np.ndarray  #: (W, 3) axles a
    VX: np.ndarray  #: (W,) v_x [m/s]
    VY: np.ndarray  #: (W,) v_y [m/s]
    OM: np.ndarray  #: (W,) spin rate ω [rad/s]
    VN: np.ndarray  #: (W,) normal velocity v_n [m/s]
    sinkage: np.ndarray  #: (W,) geometric sinkage h [m] (<= 0: off the ground)


def wheel_geometry(vehicle: Vehicle, model: pin.Model) -> tuple[WheelGeometry, list[int]]:
    """The :class:`WheelGeometry` of ``vehicle`` (``model`` is its Pinocchio model, possibly
    a copy with other gravity) and the joint ids of the wheels' distinct parents."""
    wheels = vehicle.wheels
    jids = [w.joint_id for w in wheels]
    # the joints' index tables (model.joints[j] builds a joint object per access, ~1 us)
    idx_v, nv_of, parent_of = model.idx_vs, model.nvs, model.parents
    support = np.zeros((len(wheels), model.nv), dtype=np.bool_)
    for k, j in enumerate(jids):
        while j > 0:
            support[k, idx_v[j] : idx_v[j] + nv_of[j]] = True
            j = parent_of[j]
    parents = [parent_of[j] for j in jids]
    parent_ids = sorted(set(parents))
    geo = []
    for w, j in zip(wheels, jids):
        X0 = model.jointPlacements[j]
        geo.append(np.concatenate([w.axis_local, X0.rotation.reshape(-1), X0.translation, [float(model.nqs[j])]]))
    return WheelGeometry(
        parent_of=np.array([parent_ids.index(p) for p in parents], dtype=np.int64),
        drive_q=np.array([model.idx_qs[j] for j in jids], dtype=np.int64),
        drive_geo=np.array(geo),
        support=support,
        axle_l=np.array([w.axle_local for w in wheels]),
        center_l=np.array([w.center_local for w in wheels]),
        radius=np.array([w.radius for w in wheels]),
    ), parent_ids


def empty_kinematics(n_wheels: int, n_parents: int) -> WheelKinematics:
    """Zeroed work arrays for :func:`_parents_from_wheels` and :func:`_wheel_kinematics`."""
    W = n_wheels
    return WheelKinematics(
        np.zeros((W, 4, 4)),
        np.zeros((n_parents, 4, 4)),
        np.zeros((W, 3)),
        np.zeros((W, 3, 3)),
        np.zeros((W, 3)),
        np.zeros(W),
        np.zeros(W),
        np.zeros(W),
        np.zeros(W),
        np.zeros(W),
    )


@numba.njit(cache=True)
def _wheel_kinematics(
    Hs, J, v, support, axle_l, center_l, radius, t_kind, t_par, t_grid, P, C, VX, VY, OM, VN, H, AXLE
):
    """Per wheel: centre P (W,3), contact axes C (W,3,3) (columns x, y, n), velocities
    v_x, v_y, ω, v_n, sinkage h. Returns 0, or 1 + k if wheel k is buried (h >= r)."""
    nw = Hs.shape[0]
    nv = v.shape[0]
    code = 0
    for k in range(nw):
        # spatial velocity (about the world origin, world axes) of the wheel body: J_k v
        vo0 = 0.0
        vo1 = 0.0
        vo2 = 0.0
        w0 = 0.0
        w1 = 0.0
        w2 = 0.0
        for c in range(nv):
            if support[k, c]:
                vc = v[c]
                vo0 += J[0, c] * vc
                vo1 += J[1, c] * vc
                vo2 += J[2, c] * vc
                w0 += J[3, c] * vc
                w1 += J[4, c] * vc
                w2 += J[5, c] * vc
        # centre and axle in the world
        for i in range(3):
            P[k, i] = (
                Hs[k, i, 3] + Hs[k, i, 0] * center_l[k, 0] + Hs[k, i, 1] * center_l[k, 1] + Hs[k, i, 2] * center_l[k, 2]
            )
            AXLE[k, i] = Hs[k, i, 0] * axle_l[k, 0] + Hs[k, i, 1] * axle_l[k, 1] + Hs[k, i, 2] * axle_l[k, 2]
        px = P[k, 0]
        py = P[k, 1]
        pz = P[k, 2]
        # velocity of the centre: v_O + ω × p
        vp0 = vo0 + w1 * pz - w2 * py
        vp1 = vo1 + w2 * px - w0 * pz
        vp2 = vo2 + w0 * py - w1 * px
        hgt, n0, n1, n2 = height_normal_nb(t_kind, t_par, t_grid, px, py)
        a0 = AXLE[k, 0]
        a1 = AXLE[k, 1]
        a2 = AXLE[k, 2]
        # heading x = a × n (normalised), lateral y = n × x
        x0 = a1 * n2 - a2 * n1
        x1 = a2 * n0 - a0 * n2
        x2 = a0 * n1 - a1 * n0
        nx = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
        if nx < 1e-9:  # axle along the normal (wheel lying flat): any heading
            x0, x1, x2, nx = 1.0, 0.0, 0.0, 1.0
        x0 /= nx
        x1 /= nx
        x2 /= nx
        y0 = n1 * x2 - n2 * x1
        y1 = n2 * x0 - n0 * x2
        y2 = n0 * x1 - n1 * x0
        C[k, 0, 0] = x0
        C[k, 1, 0] = x1
        C[k, 2, 0] = x2
        C[k, 0, 1] = y0
        C[k, 1, 1] = y1
        C[k, 2, 1] = y2
        C[k, 0, 2] = n0
        C[k, 1, 2] = n1
        C[k, 2, 2] = n2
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
def _stage_kinematics(geometry, terrain, q, v, J, kin):
    """Step 2 of a wheel stage: :func:`_parents_from_wheels` then :func:`_wheel_kinematics`,
    from the tuples of WheelGeometry, the terrain kernel (kind, params, grid) and
    WheelKinematics. Returns the code of :func:`_wheel_kinematics` (0, −1 non-finite, 1 + k
    wheel k buried)."""
    parent_of, drive_q, drive_geo, support, axle_l, center_l, radius = geometry
    t_kind, t_par, t_grid = terrain
    Hs, Hp, P, C, AXLE, VX, VY, OM, VN, H = kin
    _parents_from_wheels(Hs, q, drive_q, drive_geo, parent_of, Hp)
    return _wheel_kinematics(
        Hs, J, v, support, axle_l, center_l, radius, t_kind, t_par, t_grid, P, C, VX, VY, OM, VN, H, AXLE
    )


@numba.njit(cache=True)
def _parents_from_wheels(Hs, q, drive_q, drive_geo, parent_of, Hp):
    """Parent-joint placements from the wheel-joint placements: oMi = oMp · X0 · Rot(a, θ), so
    oMp = oMi · Rot(a, θ)ᵀ · X0⁻¹ (one matrix product per wheel instead of a Pinocchio
    access per parent). drive_geo[k] = (axis a (3), X0 rotation row-major (9), X0 translation
    (3), nq of the joint (1)); θ from q (nq = 2: cos, sin)."""
    for k in range(Hs.shape[0]):
        g = drive_geo[k]
        a0 = g[0]
        a1 = g[1]
        a2 = g[2]
        iq = drive_q[k]
        if g[15] == 2.0:
            c = q[iq]
            sn = q[iq + 1]
        else:
            c = math.cos(q[iq])
            sn = math.sin(q[iq])
        t = 1.0 - c
        # Rot(a, θ) (Rodrigues)
        r00 = c + a0 * a0 * t
        r01 = a0 * a1 * t - a2 * sn
        r02 = a0 * a2 * t + a1 * sn
        r10 = a1 * a0 * t + a2 * sn
        r11 = c + a1 * a1 * t
        r12 = a1 * a2 * t - a0 * sn
        r20 = a2 * a0 * t - a1 * sn
        r21 = a2 * a1 * t + a0 * sn
        r22 = c + a2 * a2 * t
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
        Hp[ip, 3, 0] = 0.0
        Hp[ip, 3, 1] = 0.0
        Hp[ip, 3, 2] = 0.0
        Hp[ip, 3, 3] = 1.0


@numba.njit(cache=True)
def _low_speed(VX, H, v_low):
    """True if a loaded wheel (h > 0) has a centre slower than v_low along its heading (|v_x|):
    the zone of the contact law's standstill blends and of its rolling-resistance fade
    (:mod:`rover_dyn.terramechanics.slip`), where the law's Jacobian changes fast. (With
    |r ω| < v_low also required, a rover holding a slope with its wheels spinning kept its
    semi-implicit operator 20 ms across the slip kink at v_x = 0 and chattered.)"""
    for k in range(VX.shape[0]):
        if H[k] > 0.0 and abs(VX[k]) < v_low:
            return True
    return False
