"""The rover as a dynamical system: a(q, v, t) by the step of the seed's procedure V.A, and
its linearisation.

One evaluation (:meth:`RoverSystem.acceleration`), in the order of section V.A:

1. inputs: the motor models turn the commanded wheel rates ω_wi and steering angles δ_wi
   into joint torques τ (:mod:`rover_dyn.control`);
2. kinematics (:mod:`rover_dyn.kinematics`): Pinocchio joint placements and world Jacobian
   (``computeJointJacobians``); per wheel its centre, axle, contact frame, velocities
   v_x, v_y, ω, v_n and the geometric sinkage h;
3. contact law (:mod:`rover_dyn.terramechanics`): the soil wrench on each wheel about its
   centre in the contact frame, plus the vertical damper F_z ← max(F_z − c_z v_n, 0) while
   in contact (c_z = :data:`VERTICAL_DAMPING` by default, as the authors' own rover code),
   plus the static patch force below the standstill blend
   (:func:`rover_dyn.terramechanics.slip._stick_batch`): each wheel's elastic patch
   displacement j (``patch``, (W, 2) [m]) is a state of the system, advanced once per step
   by the run loop (:meth:`RoverSystem.advance_patch`) with the contact-point slip velocity
   of the new velocity (symplectic for the patch spring); its damper is in the Jacobians
   (:func:`_stick_damping`), so the semi-implicit step treats it implicitly;
4. F_e, N_e → Pinocchio ``fext`` in local joint frames (:func:`rover_dyn.dynamics._wrench_to_fext`);
5. eq. (19) by ABA (or the dense solve, ``solver="dense"``; :mod:`rover_dyn.dynamics`).

Steps 2–4 run in one compiled call over all wheels (:func:`_wheel_stage`), whose arguments
are grouped by stage: the vehicle's :class:`~rover_dyn.kinematics.WheelGeometry`, the
terrain kernel, the :class:`ContactLaw`, the state (q, v, J) and the work arrays
(:class:`~rover_dyn.kinematics.WheelKinematics`, :class:`WheelWrenches`). On rigid terrain
that call (:func:`_wheel_stage_direct`) also reads the wheel placements from and writes the
fext into Pinocchio's own memory (``data.oMi``, ``fext``: arrays over it, checked when the
system is built, :func:`_pinocchio_views`), so that a step makes two calls into Pinocchio
(``computeJointJacobians``, ABA) instead of ~2 + 3W. The integrators (:mod:`rover_dyn.integrators`)
use :meth:`RoverSystem.velocity_operator` and :meth:`RoverSystem.linearize`
(:mod:`rover_dyn.linearize`).
"""

from __future__ import annotations

import ctypes
import math
import threading
from typing import NamedTuple

import numba
import numpy as np
import pinocchio as pin

from ._numba_cache import njit_no_runtime
from .control import Controller, _integrate_error
from .deformable import Deformable
from .divergence import BURIED_SINKAGE_RATIO, Monitor, PhysicalLimitError
from .dynamics import _wrench_to_fext, solver_function
from .errors import DivergenceError, ParameterError, RoverDynError
from .kinematics import _low_speed, _stage_kinematics, empty_kinematics, wheel_geometry
from .linearize import (
    DEFAULT_REUSE,
    REFRESH_REASONS,
    JacobianReuse,
    _assemble,
    _implicit_operator,
    _reused_step,
    _soil_jacobians,
    _step_factor,
    _step_solve,
    _store_reference,
    _sym_upper_matmul,
    jacobian_rule,
)
from .rutting import SoilMemory
from .terrain import Terrain, from_description, kernel_spec
from .terramechanics import ContactModel
from .terramechanics.contact import N_OUT
from .terramechanics.slip import (
    N_STICK,
    STICK_CX,
    STICK_CY,
    V_EPS,
    _patch_update,
    _stick_batch,
    _wrench_batch_into,
)
from .vehicle import Vehicle

#: Vertical contact damping c_z [N s/m] (the authors' rover code, see the wheel-model notes).
VERTICAL_DAMPING = 2500.0
#: Simulated time between refreshes of the semi-implicit operator S = (I - dt A_v)^-1 [s]
#: (20 steps at dt = 1 ms; every step at low wheel speed).
REFRESH_INTERVAL_S = 0.02
#: A loaded wheel whose centre is slower than LOW_SPEED_FACTOR v_eps along its heading (|v_x|,
#: 20 mm/s) is in the contact law's low-speed zone (its rolling-resistance fade, slip.ADVANCE_FACTOR,
#: the standstill blend and the slip kink at v_x = 0), where its Jacobian changes fast: the
#: operator S is refreshed every step.
LOW_SPEED_FACTOR = 20.0


class ContactLaw(NamedTuple):
    """The contact law's compiled inputs (step 3)."""

    active: bool  #: False: no soil (every wrench 0)
    params: np.ndarray  #: packed soil/wheel parameters (``ContactModel.params``)
    nodes: np.ndarray  #: quadrature nodes
    weights: np.ndarray  #: quadrature weights
    v_eps: float  #: slip regularisation speed [m/s]
    c_z: float  #: vertical damping [N s/m]
    v_low: float  #: low-speed threshold [m/s] (LOW_SPEED_FACTOR v_eps)


class WheelWrenches(NamedTuple):
    """Work arrays of steps 3–4 (W wheels, P parents)."""

    Fc: np.ndarray  #: (W, 3) soil force, contact frame [N] (F_z damped)
    Mc: np.ndarray  #: (W, 3) soil moment about the centre, contact frame [N m]
    slip: np.ndarray  #: (W,) slip ratio s (eq. 3)
    slip_angle: np.ndarray  #: (W,) slip angle β [rad] (eq. 4)
    force_world: np.ndarray  #: (W, 3) [N]
    moment_world: np.ndarray  #: (W, 3) about the centre [N m]
    f_wheel: np.ndarray  #: (W, 6) fext of the wheel bodies (local frames)
    f_parent: np.ndarray  #: (P, 6) fext of the parent bodies (local frames)
    patch: np.ndarray  #: (W, 2) elastic patch displacement j [m] (a state, see advance_patch)
    stick: np.ndarray  #: (W, N_STICK) static-patch coefficients of the last evaluation
    scratch: np.ndarray  #: (2, N_OUT) the contact law's scratch (slip._wrench_batch_into)


@numba.njit(cache=True)
def _patch_rows(J, support, P, C, radius, k, gx, gy):
    """Rows g_x, g_y (nv,) with u_x = g_x v = v_x - r ω and u_y = g_y v = v_y of wheel k
    (the contact point's slip velocity; J the world Jacobian about the origin)."""
    px, py, pz = P[k, 0], P[k, 1], P[k, 2]
    r = radius[k]
    for c in range(J.shape[1]):
        if not support[k, c]:
            gx[c] = 0.0
            gy[c] = 0.0
            continue
        a0, a1, a2 = J[3, c], J[4, c], J[5, c]
        l0 = J[0, c] + a1 * pz - a2 * py
        l1 = J[1, c] + a2 * px - a0 * pz
        l2 = J[2, c] + a0 * py - a1 * px
        om = C[k, 0, 1] * a0 + C[k, 1, 1] * a1 + C[k, 2, 1] * a2
        gx[c] = C[k, 0, 0] * l0 + C[k, 1, 0] * l1 + C[k, 2, 0] * l2 - r * om
        gy[c] = C[k, 0, 1] * l0 + C[k, 1, 1] * l1 + C[k, 2, 1] * l2


@numba.njit(cache=True)
def _patch_velocity(J, support, P, C, radius, v, ux, uy):
    """(u_x, u_y) of every wheel at velocity v (kinematics of the last evaluation)."""
    nv = J.shape[1]
    _patch_velocity_rows(J, support, P, C, radius, v, ux, uy, np.empty(nv), np.empty(nv))


@numba.njit(cache=True)
def _patch_velocity_rows(J, support, P, C, radius, v, ux, uy, gx, gy):
    """:func:`_patch_velocity` with the work rows gx, gy (nv,) given."""
    for k in range(P.shape[0]):
        _patch_rows(J, support, P, C, radius, k, gx, gy)
        ux[k] = gx @ v
        uy[k] = gy @ v


@njit_no_runtime
def _after_step(
    J,
    support,
    P,
    C,
    radius,
    ux,
    uy,
    gx,
    gy,
    patch,
    h,
    stick,
    spin_idx,
    bound,
    integ,
    err,
    sat,
    v,
    patch_on,
    update_on,
    dt,
):
    """The run loop's after-step work in one compiled call (:meth:`RoverSystem.after_step`):
    the cheap checks of ``Monitor.check_step`` (finite v, no wheel beyond its spin bound;
    False, nothing done, when one fails), then :meth:`RoverSystem.advance_patch` where
    ``patch_on`` and the drive integral (``Controller.update``) where ``update_on``: the
    same kernels on the same arrays (gx, gy: work rows (nv,) of :func:`_patch_velocity_rows`)."""
    for x in v:
        if not np.isfinite(x):
            return False
    for k in range(spin_idx.shape[0]):
        if abs(v[spin_idx[k]]) > bound[k]:
            return False
    if patch_on:
        _patch_velocity_rows(J, support, P, C, radius, v, ux, uy, gx, gy)
        _patch_update(patch, ux, uy, h, stick, dt)
    if update_on:
        _integrate_error(integ, err, sat, dt)
    return True


@njit_no_runtime
def _same_state(q, v, q0, v0):
    """q == q0 and v == v0 element by element (NaN never equal)."""
    if q.shape[0] != q0.shape[0] or v.shape[0] != v0.shape[0]:
        return False
    for i in range(q.shape[0]):
        if q[i] != q0[i]:
            return False
    for i in range(v.shape[0]):
        if v[i] != v0[i]:
            return False
    return True


@njit_no_runtime
def _store_state(q, v, q0, v0):
    """q0, v0 <- q, v; True (the memo is valid) when the shapes match."""
    if q.shape[0] != q0.shape[0] or v.shape[0] != v0.shape[0]:
        return False
    for i in range(q.shape[0]):
        q0[i] = q[i]
    for i in range(v.shape[0]):
        v0[i] = v[i]
    return True


@numba.njit(cache=True)
def _stick_damping(J, support, P, C, radius, stick, dQ_dv):
    """dQ_dv -= Σ_k c_x g_xᵀ g_x + c_y g_yᵀ g_y: the static patch's damper (the force acts
    at the contact point, so its generalized force is gᵀ F: power-consistent)."""
    nv = J.shape[1]
    gx = np.empty(nv)
    gy = np.empty(nv)
    for k in range(P.shape[0]):
        cx = stick[k, STICK_CX]
        cy = stick[k, STICK_CY]
        if cx == 0.0 and cy == 0.0:
            continue
        _patch_rows(J, support, P, C, radius, k, gx, gy)
        for i in range(nv):
            for j in range(nv):
                dQ_dv[i, j] -= cx * gx[i] * gx[j] + cy * gy[i] * gy[j]


@numba.njit(cache=True)
def _implicit_linearization(
    J, support, P, C, p, VX, VY, OM, H, Fc, radius, u, wq, v_eps, c_z, stick, patch, Kq, Kv, aba, dQ_dq, dQ_dv, A_q, A_v
):
    """The integrators' linearisation after ``pin.computeABADerivatives`` in one compiled
    call (:meth:`RoverSystem._linearize_at` with a contact law and a plain Controller): the
    soil Jacobians (:func:`~rover_dyn.linearize._soil_jacobians` with the h column, and
    :func:`_stick_damping`) into the work arrays dQ_dq, dQ_dv, the motor Jacobians Kq, Kv
    added, then A_q, A_v (:func:`~rover_dyn.linearize._assemble`; ``aba``: ddq_dq, ddq_dv,
    Minv of the ABA derivatives). The same kernels in the same order as the Python calls."""
    _soil_jacobians(
        J,
        support,
        P,
        C,
        p,
        VX,
        VY,
        OM,
        H,
        Fc[:, 2].copy(),
        radius,
        u,
        wq,
        v_eps,
        c_z,
        True,
        dQ_dq,
        dQ_dv,
        False,
        patch,
        stick,
    )
    _stick_damping(J, support, P, C, radius, stick, dQ_dv)
    n = dQ_dq.shape[0]
    for i in range(n):
        for j in range(n):
            dQ_dq[i, j] += Kq[i, j]
            dQ_dv[i, j] += Kv[i, j]
    _assemble(aba[0], aba[1], aba[2], dQ_dq, dQ_dv, A_q, A_v)


@numba.njit(cache=True)
def _wheel_stage(geometry, terrain, law, q, v, J, kin, wr):
    """Steps 2–4 in one compiled call: :func:`~rover_dyn.kinematics._stage_kinematics`,
    the contact law, :func:`_wrench_to_fext`. The arguments are plain tuples in the field
    order of WheelGeometry, (kind, params, grid) of the terrain kernel, ContactLaw,
    WheelKinematics and WheelWrenches. Returns (code, low_speed): code 0, −1 (non-finite) or
    1 + k (wheel k buried); low_speed if a loaded wheel moves slower than ``law.v_low``."""
    parent_of = geometry[0]
    active, p, u, wq, v_eps, c_z, v_low = law
    Hs, Hp, P, C, AXLE, VX, VY, OM, VN, H = kin
    Fc, Mc, S, B, Fw, Mw, f_wheel, f_parent, patch, stick, scratch = wr
    code = _stage_kinematics(geometry, terrain, q, v, J, kin)
    if code != 0:
        return code, False
    if active:
        _wrench_batch_into(p, VX, VY, OM, H, u, wq, v_eps, Fc, Mc, S, B, scratch)
        _stick_batch(p, VX, VY, OM, H, v_eps, patch, Fc, Mc, stick)
    else:
        for k in range(VX.shape[0]):
            S[k] = 0.0
            B[k] = 0.0
            for e in range(3):
                Fc[k, e] = 0.0
                Mc[k, e] = 0.0
    _wrench_to_fext(Hs, Hp, parent_of, P, C, AXLE, Fc, Mc, VN, H, c_z if active else 0.0, Fw, Mw, f_wheel, f_parent)
    low = False
    if active:
        low = _low_speed(VX, H, v_low)
    return code, low


@numba.njit(cache=True)
def _placements_from_memory(oMi, wheel_ids, Hs):
    """Hs[k] (4, 4) ← the placement of joint wheel_ids[k] from ``oMi`` (an array over
    ``data.oMi``: per joint the rotation column-major, then the translation), the numbers
    of ``data.oMi[j].homogeneous``."""
    for k in range(wheel_ids.shape[0]):
        row = oMi[wheel_ids[k]]
        for r in range(3):
            for c in range(3):
                Hs[k, r, c] = row[3 * c + r]
            Hs[k, r, 3] = row[9 + r]
            Hs[k, 3, r] = 0.0
        Hs[k, 3, 3] = 1.0


@numba.njit(cache=True)
def _fext_to_memory(f_wheel, f_parent, wheel_ids, parent_ids, fext):
    """The fext rows of the wheels and their parents ← f_wheel, f_parent (``fext``: an
    array over Pinocchio's ``fext`` vector, per joint linear then angular)."""
    for k in range(wheel_ids.shape[0]):
        for e in range(6):
            fext[wheel_ids[k], e] = f_wheel[k, e]
    for i in range(parent_ids.shape[0]):
        for e in range(6):
            fext[parent_ids[i], e] = f_parent[i, e]


@njit_no_runtime
def _wheel_stage_direct(geometry, terrain, law, q, v, J, kin, wr, views):
    """:func:`_wheel_stage` reading the wheel placements from and writing the fext into
    Pinocchio's own memory (``views``: :func:`_pinocchio_views`), instead of one Python
    call per wheel and per fext entry on each side: the same numbers. ``Hs`` ← the wheel
    joints' rows of ``data.oMi``; after the stage, ``fext`` rows of the wheels and the
    parents ← f_wheel, f_parent (only when the stage succeeded, as in the Python path)."""
    oMi, wheel_ids, parent_ids, fext = views
    _placements_from_memory(oMi, wheel_ids, kin[0])
    code, low = _wheel_stage(geometry, terrain, law, q, v, J, kin, wr)
    if code == 0:
        _fext_to_memory(wr[6], wr[7], wheel_ids, parent_ids, fext)
    return code, low


def _memory_view(first: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """A (rows, cols) float64 array over the memory that starts at ``first``'s data (a view
    into a C++ vector of fixed-size elements, ``cols`` doubles each)."""
    addr = first.__array_interface__["data"][0]
    return np.frombuffer((ctypes.c_double * (rows * cols)).from_address(addr), dtype=np.float64).reshape(rows, cols)


#: Whether this process's Pinocchio build has shown in full the memory layout _pinocchio_views
#: assumes ("views": a property of its SE3 and Force types, the same for every model and data)
#: and that _aba_views' arrays stay data's own memory through computeABADerivatives ("aba").
_LAYOUT = {"views": False, "aba": False}


def _pinocchio_views(model, data, fext, wheel_ids, parent_ids):
    """(oMi (njoints, 12), wheel ids, parent ids, fext (njoints, 6)): arrays over the memory
    of ``data.oMi`` (per joint: rotation column-major, translation) and of ``fext`` (per
    joint: linear, angular), for :func:`_wheel_stage_direct`; None when that layout is not
    confirmed (then the Python calls are used). Checked here: the element addresses are
    evenly spaced as assumed (std::vector elements of 96 and 48 bytes, the rotation first,
    the translation 72 bytes in), the views read what Pinocchio writes (forward kinematics at
    a random configuration) and Pinocchio reads what is written into them. The layout is a
    property of the Pinocchio build: the first system of a process checks every joint and
    the reads and writes (~0.1 ms); later ones their own first and last joints' addresses."""
    nj = model.njoints
    full = not _LAYOUT["views"]
    joints = range(nj) if full else sorted({0, nj - 1})
    rot = {j: data.oMi[j].rotation for j in joints}
    vec = {j: fext[j].vector for j in joints}
    base = {j: a.__array_interface__["data"][0] for j, a in rot.items()}
    fbase = {j: a.__array_interface__["data"][0] for j, a in vec.items()}
    if any(base[j] - base[0] != 96 * j or fbase[j] - fbase[0] != 48 * j for j in joints):
        return None
    if any(data.oMi[j].translation.__array_interface__["data"][0] != base[j] + 72 for j in joints):
        return None
    oMi, fv = _memory_view(rot[0], nj, 12), _memory_view(vec[0], nj, 6)
    if full:
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        pin.forwardKinematics(model, data, q)
        written = np.array([np.concatenate((M.rotation.reshape(-1, order="F"), M.translation)) for M in data.oMi])
        if not np.array_equal(oMi, written):
            return None
        saved = fv.copy()
        probe = np.arange(1.0, 6.0 * nj + 1.0).reshape(nj, 6)
        fv[:] = probe
        ok = np.array_equal(np.array([fext[j].vector for j in range(nj)]), probe)
        fv[:] = saved
        if not ok:
            return None
        _LAYOUT["views"] = True
    return (oMi, np.asarray(wheel_ids, dtype=np.int64), np.asarray(parent_ids, dtype=np.int64), fv)


def _aba_views(model, data):
    """(data.ddq_dq, data.ddq_dv, data.Minv) as arrays kept across calls (each property read
    builds a new array over the same memory, ~0.2 us), or None when a read after
    ``computeABADerivatives`` does not return the same memory with the same numbers. Like
    :func:`_pinocchio_views`, the first system of a process runs computeABADerivatives for
    it; later ones check that a second read returns the same memory."""
    views = (data.ddq_dq, data.ddq_dv, data.Minv)
    if _LAYOUT["aba"]:
        fresh = (data.ddq_dq, data.ddq_dv, data.Minv)
        same = all(a.__array_interface__ == b.__array_interface__ for a, b in zip(views, fresh))
        return views if same else None
    q = pin.neutral(model)
    z = np.zeros(model.nv)
    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    pin.computeABADerivatives(model, data, q, z, z, fext)
    fresh = (data.ddq_dq, data.ddq_dv, data.Minv)
    for a, b in zip(views, fresh):
        if a.__array_interface__ != b.__array_interface__ or not np.array_equal(a, b):
            return None
    _LAYOUT["aba"] = True
    return views


def dissipative_part(B: np.ndarray) -> np.ndarray:
    """B with the positive eigenvalues of its symmetric part set to 0 (the skew part kept):
    the part of a generalized-force Jacobian ∂Q/∂v whose power vᵀ B v is <= 0. Near the
    slip law's normal operation ∂Q/∂v = −k gᵀ g (a force along the slip velocity g v) is
    negative semidefinite already and unchanged."""
    sym = 0.5 * (B + B.T)
    lam, V = np.linalg.eigh(sym)
    if lam[-1] <= 1e-9 * max(1.0, -lam[0]):
        return B
    lam = np.minimum(lam, 0.0)
    return (V * lam) @ V.T + 0.5 * (B - B.T)


#: Per thread: {(id(contact law), load): (contact law, h)} of :meth:`RoverSystem.static_sinkage`,
#: at most _SINKAGE_CACHE entries (a rollout's contact laws are shared: rollout._contact_model).
_SINKAGES = threading.local()
_SINKAGE_CACHE = 32


class _NoMotors:
    """The controller arrays :func:`_after_step` takes, for a system without motors (unused)."""

    integral = _err = np.zeros(0)
    _drive_sat = np.zeros(0, dtype=np.bool_)


_NO_MOTORS = _NoMotors()


class RoverSystem:
    """A vehicle on a terrain with a contact law and motor models: a(q, v, t) by eq. (19).

    Args:
        vehicle: the loaded vehicle; contact: the wheel contact law (None: no soil);
        terrain: a Terrain or its description (:func:`rover_dyn.terrain.from_description`);
        controller: the motor models (None: no torques); vertical_damping: c_z [N s/m];
        v_eps: slip regularisation speed [m/s]; gravity: False zeroes the model's gravity;
        solver: ``"aba"`` or ``"dense"`` for eq. (19) (:data:`rover_dyn.dynamics.SOLVERS`).

    Attributes after each :meth:`acceleration` (arrays of shape (W,), (W, 3)...):
    ``slip``, ``slip_angle``, ``sinkage``, ``centers``, ``force_world``, ``moment_world``
    (about the wheel centre), ``frames`` (contact axes), ``VX``, ``VY``, ``OM``, ``VN``,
    ``tau``; ``kinematics`` and ``wrenches`` hold the same arrays grouped by stage.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        contact: ContactModel | None,
        terrain: Terrain | str | dict | None = None,
        controller: Controller | None = None,
        vertical_damping: float = VERTICAL_DAMPING,
        v_eps: float = V_EPS,
        gravity: bool = True,
        solver: str = "aba",
    ):
        self.vehicle = vehicle
        self.model = vehicle.model.copy()
        if not gravity:
            self.model.gravity.linear[:] = 0.0
        self.data = self.model.createData()
        self.contact = contact
        self.terrain = from_description(terrain)
        self.controller = controller
        self._solve = solver_function(solver)
        self.solver = solver
        if not (math.isfinite(vertical_damping) and vertical_damping >= 0):
            raise ParameterError("vertical_damping", vertical_damping, ">= 0 [N s/m]", "RoverSystem")
        self.c_z = float(vertical_damping)
        self.v_eps = float(v_eps)
        wheels = vehicle.wheels
        self.W = W = len(wheels)
        self.nv = self.model.nv
        self.jids = [w.joint_id for w in wheels]
        self.drive_v = np.array([w.idx_v for w in wheels], dtype=np.int64)
        if contact is not None:
            bad = [
                w.name
                for w in wheels
                if abs(w.radius - contact.wheel.radius) > 1e-9 or abs(w.width - contact.wheel.width) > 1e-9
            ]
            if bad:
                raise ParameterError(
                    "wheel",
                    f"r={contact.wheel.radius}, b={contact.wheel.width}",
                    f"the URDF wheel dimensions (one size per vehicle); differing wheels: {bad}",
                    "RoverSystem",
                )
        self.geometry, self.parent_ids = wheel_geometry(vehicle, self.model)
        g = self.geometry
        self.parent_of, self.drive_q, self.drive_geo = g.parent_of, g.drive_q, g.drive_geo
        self.support, self.axle_l, self.center_l, self.radius = g.support, g.axle_l, g.center_l, g.radius
        self.t_kind, self.t_par, self.t_grid = kernel_spec(self.terrain)
        self.law = ContactLaw(
            contact is not None,
            contact.params if contact is not None else np.zeros(1),
            contact.nodes if contact is not None else np.zeros(1),
            contact.weights if contact is not None else np.zeros(1),
            self.v_eps,
            self.c_z,
            LOW_SPEED_FACTOR * self.v_eps,
        )
        self._p = self.law.params
        #: quadrature of the integrators' contact Jacobian (rover_dyn.linearize.jacobian_rule)
        self._jacobian_rule = jacobian_rule(self.law.nodes, self.law.weights, False)
        # work arrays, filled in place; the attributes below are the same arrays
        n_par = len(self.parent_ids)
        self.kinematics = k = empty_kinematics(W, n_par)
        self.Hs, self.Hp, self.centers, self.frames, self.axles = k.Hs, k.Hp, k.centers, k.frames, k.axles
        self.VX, self.VY, self.OM, self.VN, self.sinkage = k.VX, k.VY, k.OM, k.VN, k.sinkage
        z3 = lambda: np.zeros((W, 3))  # noqa: E731
        self.wrenches = w = WheelWrenches(
            z3(),
            z3(),
            np.zeros(W),
            np.zeros(W),
            z3(),
            z3(),
            np.zeros((W, 6)),
            np.zeros((n_par, 6)),
            np.zeros((W, 2)),
            np.zeros((W, N_STICK)),
            np.zeros((2, N_OUT)),
        )
        self.patch, self.stick = w.patch, w.stick
        self._u = (np.zeros(W), np.zeros(W))
        self._g_rows = (np.zeros(self.nv), np.zeros(self.nv))  # _after_step's work rows
        self.Fc, self.Mc, self.slip, self.slip_angle = w.Fc, w.Mc, w.slip, w.slip_angle
        self.force_world, self.moment_world, self.f_local, self.f_parent = (
            w.force_world,
            w.moment_world,
            w.f_wheel,
            w.f_parent,
        )
        # the compiled call takes plain tuples (a NamedTuple costs ~5 us more to dispatch)
        self._stage_args = (tuple(g), (self.t_kind, self.t_par, self.t_grid), tuple(self.law))
        self._work_args = (tuple(k), tuple(w))
        #: the soil memory of a deformable terrain (:mod:`rover_dyn.rutting`); None on rigid terrain
        self.soil_memory = SoilMemory(self) if contact is not None and isinstance(self.terrain, Deformable) else None
        self.fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            self.fext.append(pin.Force.Zero())
        self._fext_refs = [self.fext[j] for j in self.jids]
        self._fext_parent_refs = [self.fext[j] for j in self.parent_ids]
        self._placements = [self.data.oMi[j] for j in self.jids]  # references into data.oMi
        #: Pinocchio's memory of data.oMi and fext as arrays (_wheel_stage_direct), or None
        self._views = _pinocchio_views(self.model, self.data, self.fext, self.jids, self.parent_ids)
        self.tau = np.zeros(self.nv)
        self._base_joint = 1  # the root joint (free flyer) of the URDF model
        self.tow_force = np.zeros(3)
        self._tow = False
        self.low_speed = False
        self._S = None
        self._S_dt = None
        #: steps between refreshes of the semi-implicit operator (None: REFRESH_INTERVAL_S / dt)
        self.refresh_every = None
        self._S_age = 0
        self.jacobian_refreshes = 0
        self._Kq_cache: dict = {}  # _motor_position_jacobian
        self._dQ = (np.zeros((self.nv, self.nv)), np.zeros((self.nv, self.nv)))  # _implicit_linearization's work
        #: (ddq_dq, ddq_dv, Minv) of the ABA derivatives: arrays over data's memory, or None
        self._aba_views = _aba_views(self.model, self.data)
        #: when the implicit step keeps an earlier linearisation (JacobianReuse; None: every step)
        self.jacobian_reuse: JacobianReuse | None = DEFAULT_REUSE
        #: refreshes of the implicit step's linearisation by reason (REFRESH_REASONS order)
        self.refresh_reasons = np.zeros(len(REFRESH_REASONS), dtype=np.int64)
        nv = self.nv
        # the kept linearisation: (LU, piv, A_q, v of the last step, its dv, its residual,
        # [singular, age], the solve's work array) and the wheel state it was taken at (ref,
        # then the arrays it is compared with), as the compiled tuples of linearize._reused_step
        self._w_work = (
            np.zeros((nv, nv)),
            np.zeros(nv, dtype=np.int64),
            np.zeros((nv, nv)),
            np.full(nv, np.nan),
            np.zeros(nv),
            np.full(1, np.inf),
            np.zeros(2, dtype=np.int64),
            np.zeros(nv),
        )
        self._w_wheel = (
            np.zeros((W, 8)),
            self.VX,
            self.VY,
            self.OM,
            self.sinkage,
            self.slip,
            self.slip_angle,
            self.radius,
            self.stick,
        )
        self._w_dt = math.nan
        self._w_motors = None
        self._w_th = DEFAULT_REUSE.thresholds()
        # wheel_wrenches' memo: the (q, v) of the last evaluation, valid while _memo_ok
        self._memo_q, self._memo_v, self._memo_ok = np.zeros(self.model.nq), np.zeros(self.nv), False

    # ---------------- step 1: inputs
    def joint_torques(self, q, v, t):
        """τ (nv,) [N m] of the motor models at (q, v, t) (zero without a controller)."""
        if self.controller is None:
            self.tau[:] = 0.0
            return self.tau
        return self.controller.torque(q, v, t)

    # ---------------- steps 2-4
    def wheel_wrenches(self, q, v) -> None:
        """Kinematics, contact frames, contact law, fext (fills the work arrays).

        Memo: an evaluation at the (q, v) of the last one, with nothing else that it reads
        changed since (the static patch and a deformable terrain's memory change only in
        :meth:`advance_patch` / :meth:`after_step`, the tow force in :meth:`set_tow_force`;
        each clears the memo), is skipped: its work arrays and fext already hold the result.
        The run loop meets this after each recorded sample (the recorder evaluates the state
        that the next step starts from): at dt = 50 ms, recording every step, one evaluation
        of two."""
        memo = type(q) is np.ndarray and type(v) is np.ndarray
        if memo and self._memo_ok and _same_state(q, v, self._memo_q, self._memo_v):
            return
        self._memo_ok = False
        geometry, terrain, law = self._stage_args
        kin, wr = self._work_args
        if self.soil_memory is None and self._views is not None:  # placements and fext in one call
            pin.computeJointJacobians(self.model, self.data, q)
            J = self.J = np.array(self.data.J)  # world Jacobian (copy: later calls reuse data.J)
            code, self.low_speed = _wheel_stage_direct(geometry, terrain, law, q, v, J, kin, wr, self._views)
            self._apply_wheel_stage(code, fext_set=True)
        else:
            J = self._joint_kinematics(q)
            if self.soil_memory is None:
                code, self.low_speed = _wheel_stage(geometry, terrain, law, q, v, J, kin, wr)
            else:  # deformable terrain: each wheel's law on its own soil memory
                code, self.low_speed = self.soil_memory.stage(q, v, J)
            self._apply_wheel_stage(code)
        self._memo_ok = memo and _store_state(q, v, self._memo_q, self._memo_v)

    def _joint_kinematics(self, q, J=None) -> np.ndarray:
        """Step 2's Pinocchio part: joint placements and the world Jacobian at q, copied into
        ``J`` (a fresh array if None; :mod:`rover_dyn.batch` passes its own), and the wheel
        placements into ``Hs``. Returns J (also ``self.J``)."""
        data = self.data
        pin.computeJointJacobians(self.model, data, q)
        if J is None:
            J = np.array(data.J)  # world Jacobian (copy: later calls reuse data.J)
        else:
            J[:] = data.J
        self.J = J
        Hs = self.Hs
        for k, placement in enumerate(self._placements):
            Hs[k] = placement.homogeneous
        return J

    def _apply_wheel_stage(self, code: int, fext_set: bool = False) -> None:
        """After the compiled wheel stage: its error code raised, the fext set (unless
        ``fext_set``: :func:`_wheel_stage_direct` has written it)."""
        if code != 0:
            if code < 0:
                raise DivergenceError("non-finite wheel kinematics (state blew up)")
            k = code - 1
            note = self._soil_capacity_note()
            msg = f"wheel {self.vehicle.wheels[k].name} buried: sinkage h = {self.sinkage[k]:.4g} m >= r = {self.radius[k]} m"
            if note:  # the soil cannot carry the vehicle: a physical outcome
                raise PhysicalLimitError("buried", msg + note)
            raise DivergenceError(msg)
        if not fext_set:
            fl, fp = self.f_local, self.f_parent
            for k, f in enumerate(self._fext_refs):
                f.vector = fl[k]
            for k, f in enumerate(self._fext_parent_refs):
                f.vector = fp[k]
        if self._tow:
            self._apply_tow()

    def set_tow_force(self, force_world) -> None:
        """A constant world-frame force [N] on the base at its origin (a drawbar load, a
        tow rope); zero removes it. Added to the base's ``fext`` at every evaluation; it has
        no velocity or position dependence, so the Jacobians are unchanged."""
        self.tow_force = np.array(force_world, dtype=float).reshape(3)
        self._tow = bool(self.tow_force.any())
        self._memo_ok = False

    def _apply_tow(self) -> None:
        R = self.data.oMi[self._base_joint].rotation
        f = self.fext[self._base_joint]
        lin = (0.0 if self._base_joint not in self.parent_ids else f.linear) + R.T @ self.tow_force
        f.linear = lin

    def advance_patch(self, v, dt: float) -> None:
        """Advance the elastic patch displacement j by dt with the contact-point slip velocity
        of v (the kinematics of the last evaluation); called once per step by the run loop."""
        self._memo_ok = False
        if self.contact is None:
            return
        ux, uy = self._u
        _patch_velocity(self.J, self.support, self.centers, self.frames, self.radius, v, ux, uy)
        _patch_update(self.patch, ux, uy, self.sinkage, self.stick, dt)
        if self.soil_memory is not None:  # press the soil grid, sample the next memory
            self.soil_memory.update()

    def after_step(self, monitor, v, dt: float) -> bool:
        """After a step to velocity v: ``monitor.check_step(v)``, :meth:`advance_patch`, the
        controller's ``update(dt)``, in one compiled call (:func:`_after_step`, ~4 us instead
        of ~12 us). Returns False, having done nothing, where a check fails (the caller then
        runs the three itself, and the check raises its error) or where this system, its
        monitor or its controller is not the plain kind (a deformable terrain's grid update,
        a custom monitor or controller)."""
        ctrl = self.controller
        if (
            type(monitor) is not Monitor
            or self.soil_memory is not None
            or type(self) is not RoverSystem
            or not (ctrl is None or type(ctrl) is Controller)
        ):
            return False
        self._memo_ok = False  # the patch moves
        ux, uy = self._u
        c = ctrl if ctrl is not None else _NO_MOTORS
        gx, gy = self._g_rows
        return _after_step(
            self.J,
            self.support,
            self.centers,
            self.frames,
            self.radius,
            ux,
            uy,
            gx,
            gy,
            self.patch,
            self.sinkage,
            self.stick,
            monitor.spin_idx,
            monitor.spin_bound,
            c.integral,
            c._err,
            c._drive_sat,
            v,
            self.contact is not None,
            ctrl is not None and ctrl.active,
            dt,
        )

    def spin_probe(self, q, v, rim_speed: float) -> np.ndarray:
        """v with every drive joint turned so that the wheel rolls forward at r ω = rim_speed
        [m/s] (the rest of v kept): a start-up state, where the slip stiffness ~ 1 / (r ω)
        is largest, for a stability estimate (:mod:`rover_dyn.divergence`)."""
        probe = np.array(v, dtype=float)
        probe[self.drive_v] = 1.0
        self.wheel_wrenches(q, probe)
        sign = np.where(self.OM >= 0.0, 1.0, -1.0)
        probe[self.drive_v] = sign * rim_speed / self.radius
        return probe

    def mean_wheel_load(self) -> float:
        """The vehicle's weight shared equally by its wheels [N] (the URDF model's gravity)."""
        return self.vehicle.mass * float(np.linalg.norm(self.vehicle.model.gravity.linear)) / self.W

    def static_sinkage(self) -> float | None:
        """Sinkage h [m] at which the contact law carries the mean static wheel load
        (:func:`~rover_dyn.terramechanics.quasi_static_sinkage`; 0 without soil), None where the
        law refuses it (the wheel would be buried). Kept per thread for the contact law (the
        object) and load it was found for (:data:`_SINKAGES`; simulate asks twice per run: the
        start's placement and the soil's capacity, ~0.1 ms a solve)."""
        contact = self.contact
        if contact is None:
            return 0.0
        load = self.mean_wheel_load()
        cache = getattr(_SINKAGES, "found", None)
        if cache is None:
            cache = _SINKAGES.found = {}
        key = (id(contact), load)
        hit = cache.get(key)
        if hit is not None and hit[0] is contact:
            return hit[1]
        from .terramechanics import quasi_static_sinkage

        try:
            h: float | None = float(quasi_static_sinkage(contact, load)[0])
        except RoverDynError:  # the law refuses: the wheel would be buried
            h = None
        if len(cache) >= _SINKAGE_CACHE:
            cache.pop(next(iter(cache)))
        cache[key] = (contact, h)  # the model kept with its entry: its id is not reused meanwhile
        return h

    def _soil_capacity_note(self) -> str:
        """A hint when the soil cannot carry the mean static wheel load (then no dt helps)."""
        if self.contact is None:
            return ""
        load = self.mean_wheel_load()
        h = self.static_sinkage()
        if h is None:
            return f" (the soil cannot carry the mean static wheel load {load:.4g} N at all)"
        if h > BURIED_SINKAGE_RATIO * float(self.radius.min()):
            return (
                f" (the mean static wheel load {load:.4g} N already sinks {h:.3g} m: soil too soft for this vehicle?)"
            )
        return ""

    # ---------------- step 5 (eq. 19)
    def acceleration(self, q, v, t) -> np.ndarray:
        """a = H⁻¹ (τ + Jᵀ f_e − C) of eq. (19) by ABA (or the dense solve), steps 1–5."""
        tau = self.joint_torques(q, v, t)
        self.wheel_wrenches(q, v)
        return self._solve(self.model, self.data, q, v, tau, self.fext)

    # ---------------- linearisation (rover_dyn.linearize)
    def stiff_velocity_jacobian(self, q) -> np.ndarray:
        """A_v^stiff = H⁻¹ (∂τ_motor/∂v + ∂Q_soil/∂v) (nv, nv) at the state of the last
        :meth:`acceleration` call: the velocity dependence that makes the step stiff (slip
        forces, the damper, motor and differential damping). Coriolis terms are left out.

        Only the dissipative part of the soil's ∂Q/∂v is kept (:func:`dissipative_part`):
        where the law injects energy (the counter-spin blend, where the thrust grows with
        v_x) a linearly implicit step with that slope divides by 1 − dt λ ≈ 0 and blows up
        (a wheel spun up to 1e4 rad/s); that part is left explicit, as physics.

        The soil part carries the static patch force's fade with the wheel's speed, as the
        implicit step's Jacobian does (:func:`rover_dyn.linearize._soil_jacobians`):
        a wheel braked to rest against a load is held by its patch (rover4 on jfr2007 braked
        from 2 rad/s with the steering at 30-80° 'opposite': ~75 N on a front wheel), whose
        force fades over a few mm/s of the wheel's speed, a slope of ~1e4 N s/m on its spin.
        Left explicit, the step cycled between the patch holding (r ω ~ 0, F_x ~ 72 N) and
        the patch faded (r ω ~ −5 mm/s, F_x ~ 8 N) at dt = 5-10 ms, where the method's own
        stability estimate (the stiffest spring, dt ω_max < 2) accepted up to 12 ms."""
        model, data = self.model, self.data
        if self.contact is not None:
            dQ_dv = dissipative_part(self._contact_jacobians(q, with_h=False)[1])
        else:
            dQ_dv = np.zeros((self.nv, self.nv))
        if self.controller is not None:
            dQ_dv += self.controller.velocity_jacobian()
        pin.computeMinverse(model, data, q)
        return _sym_upper_matmul(data.Minv, dQ_dv)

    def velocity_operator(self, q, v, t, dt: float, refresh_every: int | None = None) -> np.ndarray:
        """S = (I − dt A_v^stiff)⁻¹, refreshed every ``refresh_every`` calls (default
        REFRESH_INTERVAL_S / dt) and every call while a wheel is in the low-speed
        regularisation zone, where the Jacobian changes fast. A lagged Jacobian keeps the
        step consistent (first order) and stable as long as it changes slowly (a W-method)."""
        if refresh_every is None:
            refresh_every = self.refresh_every or max(1, int(round(REFRESH_INTERVAL_S / dt)))
        if self._S is None or self._S_dt != dt or self._S_age >= (1 if self.low_speed else refresh_every):
            self._S = _implicit_operator(self.stiff_velocity_jacobian(q), dt)
            self._S_dt = dt
            self._S_age = 0
            self.jacobian_refreshes += 1
        self._S_age += 1
        return self._S

    def implicit_step(self, q, v, t, a, dt: float):
        """(v⁺, dt v⁺) of the linearly implicit Euler step from (q, v) with acceleration
        ``a`` (a copy: a refresh overwrites Pinocchio's), after ``acceleration(q, v, t)`` (the
        wheel state it reads), once per step: (I − dt A_v − dt² A_q) Δv = dt (a + dt A_q v),
        v⁺ = v + Δv. The linearisation (:meth:`_linearize_at`) and the factored operator are
        kept from an earlier step while :attr:`jacobian_reuse` allows it
        (:class:`~rover_dyn.linearize.JacobianReuse`; None: recomputed at every step);
        ``refresh_reasons`` counts the refreshes by reason. Kernels:
        :func:`~rover_dyn.linearize._reused_step` (test and solve in one call),
        :func:`~rover_dyn.linearize._step_factor`, :func:`~rover_dyn.linearize._step_solve`."""
        rule = self.jacobian_reuse
        ctrl = self.controller
        motors = (ctrl.active, ctrl._steer_sat.tobytes()) if type(ctrl) is Controller else None
        if rule is None or not dt == self._w_dt:
            pre = 1
        elif motors != self._w_motors:
            pre = 9
        elif rule.low_speed and self.low_speed:
            pre = 8
        else:
            pre = 0
        n = v.shape[0]
        v_next, dq = np.empty(n), np.empty(n)
        code = _reused_step(self._w_wheel, self._w_work, self._w_th, v, a, dt, pre, v_next, dq)
        if code == 0:
            return v_next, dq
        _, A_q, A_v = self._linearize_at(q, v, t, a)
        LU, piv, A_q_kept, v_last, dv, _, counters, _ = self._w_work
        A_q_kept[:] = A_q
        counters[0] = _step_factor(A_q, A_v, dt, LU, piv)
        counters[1] = 1
        _store_reference(*self._w_wheel)
        self._w_dt = dt
        self._w_motors = motors
        self._w_th = (rule or DEFAULT_REUSE).thresholds()
        self.refresh_reasons[code - 1] += 1
        v_next, dq = _step_solve(LU, piv, counters[0], A_q_kept, a, v, dt, dv)
        v_last[:] = v
        return v_next, dq

    def linearize(self, q, v, t, exact: bool = False):
        """(a, A_q, A_v): a of eq. (19) and its Jacobians in the tangent space.

        A = ∂ABA/∂(q, v) at fixed τ and fext (``pin.computeABADerivatives``)
          + H⁻¹ (∂τ_motor/∂(q, v) + ∂Q_soil/∂(q, v)),
        with Q_soil = Σ_k J_kᵀ w_k the soil wrenches as generalized forces; ∂w_k/∂(v_x, v_y,
        ω, h) by forward differences of the contact law (one batched call of 7W wheels) and
        the damper analytically; v_x, v_y, ω, v_n, h linear in v (q) through the contact-frame
        Jacobian of each wheel (the rotation of the frame itself is neglected). Unless
        ``exact``, the soil part is the integrators' Jacobian (chords near standstill, no
        slip dependence of F_z; see :func:`rover_dyn.linearize._soil_jacobians`) and the
        motors' velocity part keeps their free gains while saturated.
        """
        return self._linearize_at(q, v, t, self.acceleration(q, v, t).copy(), exact)

    def _linearize_at(self, q, v, t, a, exact: bool = False):
        """:meth:`linearize` after its :meth:`acceleration` call, whose result is ``a``."""
        model, data = self.model, self.data
        ctrl = self.controller
        if not exact and self.contact is not None and type(ctrl) is Controller:
            # the same numbers as below, the soil and motor parts and the assembly in one call
            pin.computeABADerivatives(model, data, q, v, ctrl.tau, self.fext)
            nv = self.nv
            Kv = ctrl._Kv_free
            if Kv is None:
                Kv = ctrl.velocity_jacobian()
            A_q, A_v = np.empty((nv, nv)), np.empty((nv, nv))
            u, wq = self._jacobian_rule
            _implicit_linearization(
                *self._soil_state(),
                self.Fc,
                self.radius,
                u,
                wq,
                self.v_eps,
                self.c_z,
                self.stick,
                self.patch,
                self._motor_position_jacobian(),
                Kv,
                self._aba_views or (data.ddq_dq, data.ddq_dv, data.Minv),
                self._dQ[0],
                self._dQ[1],
                A_q,
                A_v,
            )
            return a, A_q, A_v
        tau = self.tau if ctrl is None else ctrl.tau
        if self.contact is not None:
            dQ_dq_c, dQ_dv_c = self._contact_jacobians(q, with_h=True, exact=exact)
        pin.computeABADerivatives(model, data, q, v, tau, self.fext)
        nv = self.nv
        if self.contact is not None:
            dQ_dq, dQ_dv = dQ_dq_c, dQ_dv_c  # fresh arrays of _contact_jacobians
        else:
            dQ_dq, dQ_dv = np.zeros((nv, nv)), np.zeros((nv, nv))
        if self.controller is not None:
            # the free motor gains also while a torque saturates (a W-method choice, as in
            # stiff_velocity_jacobian): with the saturated slope 0 the implicit step let a
            # wheel commanded to 5 rad/s overshoot to 19-64 rad/s at dt = 2.5-10 ms
            if exact or type(self.controller) is not Controller:
                Kq, Kv = self.controller.jacobians()
                dQ_dq += Kq
                dQ_dv += Kv if exact else self.controller.velocity_jacobian()
            else:  # the same numbers, ∂τ/∂q cached (it changes only with the steer saturation)
                dQ_dq += self._motor_position_jacobian()
                dQ_dv += self.controller.velocity_jacobian()
        A_q, A_v = np.empty((nv, nv)), np.empty((nv, nv))
        _assemble(data.ddq_dq, data.ddq_dv, data.Minv, dQ_dq, dQ_dv, A_q, A_v)  # rover_dyn.linearize
        return a, A_q, A_v

    def _motor_position_jacobian(self) -> np.ndarray:
        """``controller.jacobians()[0]`` (∂τ_motor/∂q of a :class:`Controller`), cached per
        (active, steer saturation, gains): it depends on nothing else (read-only)."""
        ctrl = self.controller
        key = (ctrl.active, ctrl._steer_sat.tobytes(), id(ctrl.gains))
        Kq = self._Kq_cache.get(key)
        if Kq is None:
            Kq = self._Kq_cache[key] = ctrl.jacobians()[0]
            Kq.flags.writeable = False
        return Kq

    def _soil_state(self) -> tuple:
        """The wheel state of the last evaluation that the soil Jacobians read, in the order
        of :func:`~rover_dyn.linearize._soil_jacobians`: (J, support, P, C, p, VX, VY, OM, H)."""
        return (self.J, self.support, self.centers, self.frames, self._p, self.VX, self.VY, self.OM, self.sinkage)

    def _contact_jacobians(self, q, with_h: bool = True, exact: bool = False):
        """(∂Q/∂q, ∂Q/∂v) of the soil generalized forces at the last evaluated state
        (:func:`rover_dyn.linearize._soil_jacobians`, with the static patch force's fade
        unless ``exact``; uses ``J`` from that evaluation)."""
        nv = self.nv
        dQ_dq = np.zeros((nv, nv))
        dQ_dv = np.zeros((nv, nv))
        u, wq = self._jacobian_rule if not exact else (self.contact.nodes, self.contact.weights)
        _soil_jacobians(
            *self._soil_state(),
            self.Fc[:, 2].copy(),
            self.radius,
            u,
            wq,
            self.v_eps,
            self.c_z,
            with_h,
            dQ_dq,
            dQ_dv,
            exact,
            self.patch,
            self.stick,
        )
        _stick_damping(self.J, self.support, self.centers, self.frames, self.radius, self.stick, dQ_dv)
        return dQ_dq, dQ_dv

    # ---------------- diagnostics
    def kinetic_energy(self, q, v) -> float:
        """Kinetic energy [J] at (q, v)."""
        return float(pin.computeKineticEnergy(self.model, self.data, q, v))
