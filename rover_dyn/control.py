"""Motor models: per-wheel spin-rate and steering-angle commands tracked with gains and
torque limits (step 1 of the seed's procedure V.A: "input steering angles δ_wi and
angular velocities ω_wi to each wheel"). Passive joints get no torque except the
differential coupling declared in the URDF (penalty spring-damper, ``urdf/README.md``).

* Drive joints: PI on the spin rate, tau = k_p (ω_ref − ω) + k_i ∫(ω_ref − ω) dt, clipped to
  ± limit. The integral is a digital controller state updated once per step (zero-order
  hold at the simulation rate), frozen while the torque saturates (anti-windup).
* Steer joints: PD on the angle, tau = k_p (δ_ref − δ) − k_d δ̇, clipped to ± limit.
* ω is the joint rate times the wheel's spin sign (+1 when a positive joint rate rolls the
  wheel forward along the vehicle's +x at the reference pose; see ``Vehicle``).

Commands are :class:`Profile` objects: a constant, a callable of t [s], or a piecewise-linear
table ``Profile((times [s], values))``; a list gives one command per wheel / steer joint. Units: ω [rad/s], δ [rad], torques [N m].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from ._numba_cache import njit_no_runtime
from .errors import ParameterError

#: Torque limit [N m] of a motor whose URDF joint gives no effort limit (0).
DEFAULT_TORQUE_LIMIT = 1e3


class Profile:
    """A scalar command as a function of time t [s]."""

    def __init__(self, spec):
        self.constant = None
        self._fn = None
        self._table = None
        if isinstance(spec, Profile):
            self.constant, self._fn, self._table = spec.constant, spec._fn, spec._table
        elif isinstance(spec, (int, float)) and math.isfinite(spec):
            self.constant = float(spec)
        elif callable(spec):
            self._fn = spec
        else:
            try:
                t, val = (np.asarray(a, dtype=float) for a in spec)
            except (TypeError, ValueError):
                raise ParameterError(
                    "profile", spec, "a finite number, a callable f(t), or (times, values)", "Profile"
                ) from None
            if (
                t.ndim != 1
                or t.shape != val.shape
                or t.size < 1
                or np.any(np.diff(t) <= 0)
                or not np.isfinite(val).all()
            ):
                raise ParameterError(
                    "profile",
                    spec,
                    "(times, values): equal-length 1-D arrays, times increasing, values finite",
                    "Profile",
                )
            self._table = (t, val)

    def __call__(self, t: float) -> float:
        if self.constant is not None:
            return self.constant
        if self._fn is not None:
            return float(self._fn(t))
        tt, vv = self._table
        return float(np.interp(t, tt, vv))

    def peak(self) -> float:
        """max |command| over time (NaN for a callable: unknown)."""
        if self.constant is not None:
            return abs(self.constant)
        if self._table is not None:
            return float(np.abs(self._table[1]).max())
        return float("nan")

    def describe(self):
        if self.constant is not None:
            return self.constant
        if self._table is not None:
            return {"t": self._table[0].tolist(), "value": self._table[1].tolist()}
        return repr(self._fn)


@dataclass(frozen=True)
class MotorGains:
    """Gains and limits of the motor models.

    Attributes:
        drive_kp: spin-rate loop proportional gain [N m s/rad].
        drive_ki: spin-rate loop integral gain [N m/rad].
        steer_kp: steering angle stiffness [N m/rad].
        steer_kd: steering damping [N m s/rad].
        drive_limit, steer_limit: torque limits [N m]; None takes the URDF effort limit
            (or DEFAULT_TORQUE_LIMIT if the URDF gives 0).
    """

    drive_kp: float = 20.0
    drive_ki: float = 200.0
    steer_kp: float = 100.0
    steer_kd: float = 5.0
    drive_limit: float | None = None
    steer_limit: float | None = None

    def __post_init__(self):
        for name in ("drive_kp", "drive_ki", "steer_kp", "steer_kd"):
            val = getattr(self, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val >= 0):
                raise ParameterError(name, val, ">= 0 (finite)", "MotorGains")
        for name in ("drive_limit", "steer_limit"):
            val = getattr(self, name)
            if val is not None and not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise ParameterError(name, val, "None or > 0 [N m]", "MotorGains")


class Controller:
    """Motor models of one vehicle, vectorised over drive and steer joints.

    ``torque(q, v, t)`` returns tau (nv,); ``damping_diagonal()`` and ``jacobians()`` give the
    derivatives the implicit integrators use; ``update(dt)`` advances the integral state.
    """

    def __init__(self, vehicle, wheel_speed, steer, gains: MotorGains | None = None, active: bool = True):
        self.vehicle = vehicle
        self.gains = gains or MotorGains()
        model = vehicle.model
        self.nv = model.nv
        W = len(vehicle.wheels)
        self.drive_v = np.array([w.idx_v for w in vehicle.wheels], dtype=np.int64)
        self.spin_sign = np.array([w.spin_sign for w in vehicle.wheels])
        self.steer_names = vehicle.steer_joints
        self.steer_v = np.array([vehicle.joint_index_v(j) for j in self.steer_names], dtype=np.int64)
        self.steer_q = np.array([vehicle.joint_index_q(j) for j in self.steer_names], dtype=np.int64)
        self.wheel_speed = _per_item(wheel_speed, W, "wheel_speed_rad_s")
        self.steer = _per_item(steer, len(self.steer_names), "steer_rad")
        self.active = active
        effort = np.asarray(model.effortLimit)
        g = self.gains
        self.drive_limit = np.array(
            [g.drive_limit or (effort[i] if effort[i] > 0 else DEFAULT_TORQUE_LIMIT) for i in self.drive_v]
        )
        self.steer_limit = np.array(
            [g.steer_limit or (effort[i] if effort[i] > 0 else DEFAULT_TORQUE_LIMIT) for i in self.steer_v]
        )
        self.integral = np.zeros(W)
        self._err = np.zeros(W)
        self._drive_sat = np.zeros(W, dtype=bool)
        self._steer_sat = np.zeros(len(self.steer_names), dtype=bool)
        self.couplings = vehicle.couplings
        self._cpl_i = np.array(
            [[c.idx_q_follower, c.idx_q_leader, c.idx_v_follower, c.idx_v_leader] for c in self.couplings],
            dtype=np.int64,
        ).reshape(-1, 4)
        self._cpl_f = np.array(
            [[c.multiplier, c.offset, c.stiffness, c.damping] for c in self.couplings], dtype=float
        ).reshape(-1, 4)
        self.tau = np.zeros(self.nv)
        self._constant = all(p.constant is not None for p in self.wheel_speed + self.steer)
        self._w_ref, self._d_ref = self.references(0.0)
        self._Kv_free = None

    @property
    def wheel_speed(self):
        return self._wheel_speed

    @wheel_speed.setter
    def wheel_speed(self, profiles):
        self._wheel_speed = list(profiles)
        if hasattr(self, "_constant"):
            self._constant = all(p.constant is not None for p in self._wheel_speed + self.steer)
            self._w_ref, self._d_ref = self.references(0.0)

    def references(self, t: float):
        """(ω_ref (W,) [rad/s], δ_ref (S,) [rad]) at time t."""
        return (np.array([p(t) for p in self.wheel_speed]), np.array([p(t) for p in self.steer]))

    def torque(self, q, v, t: float, refs=None) -> np.ndarray:
        """Joint torques tau (nv,) [N m] at (q, v, t); passive joints get only coupling torques."""
        if self._constant and refs is None:
            w_ref, d_ref = self._w_ref, self._d_ref
        else:
            w_ref, d_ref = refs if refs is not None else self.references(t)
        g = self.gains
        _motor_torques(
            q,
            v,
            self.active,
            w_ref,
            d_ref,
            self.drive_v,
            self.spin_sign,
            g.drive_kp,
            g.drive_ki,
            self.integral,
            self.drive_limit,
            self.steer_v,
            self.steer_q,
            g.steer_kp,
            g.steer_kd,
            self.steer_limit,
            self._cpl_i,
            self._cpl_f,
            self.tau,
            self._err,
            self._drive_sat,
            self._steer_sat,
        )
        return self.tau

    def update(self, dt: float) -> None:
        """Advance the drive integral state by one step (anti-windup: frozen when saturated)."""
        if self.active:
            _integrate_error(self.integral, self._err, self._drive_sat, dt)

    def velocity_jacobian(self) -> np.ndarray:
        """∂tau/∂v (nv, nv) of the unsaturated motors, also while a torque saturates: the
        operator of the semi-implicit step (a W-method: any Jacobian keeps it consistent).
        With the saturated slope 0, a drive loop with k_p dt / I ~ 5 overshoots by the full
        limit torque in one step and chatters between ±limit (rocker_bogie6 at 5 rad/s);
        with the free gain the step lands inside the linear range. The exact Jacobian
        (:meth:`jacobians`) is what the implicit method uses. Cached at the first call, with
        the saturation flags cleared for it (a rover driven from rest without a settle phase
        makes that call with every drive torque at its limit)."""
        if self._Kv_free is None:
            sat = (self._drive_sat.copy(), self._steer_sat.copy())
            self._drive_sat[:] = False
            self._steer_sat[:] = False
            try:
                self._Kv_free = self.jacobians()[1]
            finally:
                self._drive_sat[:], self._steer_sat[:] = sat
        return self._Kv_free.copy()

    def damping_diagonal(self) -> np.ndarray:
        """-∂tau/∂v on the diagonal (nv,) [N m s/rad], >= 0: drive k_p, steer k_d, coupling c."""
        d = np.zeros(self.nv)
        if self.active:
            d[self.drive_v] = np.where(self._drive_sat, 0.0, self.gains.drive_kp)
            if len(self.steer_v):
                d[self.steer_v] = np.where(self._steer_sat, 0.0, self.gains.steer_kd)
        for c in self.couplings:
            d[c.idx_v_follower] += c.damping
            d[c.idx_v_leader] += c.multiplier**2 * c.damping
        return d

    def jacobians(self):
        """(∂tau/∂q, ∂tau/∂v), each (nv, nv), q in the tangent space (v layout)."""
        Kq = np.zeros((self.nv, self.nv))
        Kv = np.diag(-self.damping_diagonal())
        if self.active and len(self.steer_v):
            kp = np.where(self._steer_sat, 0.0, self.gains.steer_kp)
            Kq[self.steer_v, self.steer_v] = -kp
        for c in self.couplings:
            fv, lv, m = c.idx_v_follower, c.idx_v_leader, c.multiplier
            for i, j, s in ((fv, fv, -1.0), (fv, lv, m), (lv, fv, m), (lv, lv, -m * m)):
                Kq[i, j] += s * c.stiffness
                if i != j:
                    Kv[i, j] += s * c.damping
        return Kq, Kv


def _per_item(spec, n: int, field: str) -> list:
    """One Profile per item: a scalar, callable or Profile is broadcast to all n items; a
    list/tuple/array gives one spec per item (a time table must be wrapped in Profile)."""
    if isinstance(spec, (list, tuple, np.ndarray)):
        if len(spec) != n:
            raise ParameterError(
                field,
                spec,
                f"one value for all, or exactly {n} values (wrap a (times, values) table in Profile)",
                "Controller",
            )
        return [Profile(s) for s in spec]
    return [Profile(spec)] * n


@njit_no_runtime
def _motor_torques(
    q,
    v,
    active,
    w_ref,
    d_ref,
    drive_v,
    spin_sign,
    kp,
    ki,
    integral,
    drive_lim,
    steer_v,
    steer_q,
    skp,
    skd,
    steer_lim,
    cpl_i,
    cpl_f,
    tau,
    err,
    drive_sat,
    steer_sat,
):
    for i in range(tau.shape[0]):
        tau[i] = 0.0
    if active:
        for k in range(drive_v.shape[0]):
            j = drive_v[k]
            e = w_ref[k] - spin_sign[k] * v[j]
            err[k] = e
            td = kp * e + ki * integral[k]
            lim = drive_lim[k]
            drive_sat[k] = abs(td) >= lim
            td = min(max(td, -lim), lim)
            tau[j] = spin_sign[k] * td
        for k in range(steer_v.shape[0]):
            ts = skp * (d_ref[k] - q[steer_q[k]]) - skd * v[steer_v[k]]
            lim = steer_lim[k]
            steer_sat[k] = abs(ts) >= lim
            tau[steer_v[k]] = min(max(ts, -lim), lim)
    for c in range(cpl_i.shape[0]):
        m = cpl_f[c, 0]
        e = q[cpl_i[c, 0]] - (m * q[cpl_i[c, 1]] + cpl_f[c, 1])
        ed = v[cpl_i[c, 2]] - m * v[cpl_i[c, 3]]
        f = cpl_f[c, 2] * e + cpl_f[c, 3] * ed
        tau[cpl_i[c, 2]] -= f
        tau[cpl_i[c, 3]] += m * f


@numba.njit(cache=True)
def _integrate_error(integral, err, sat, dt):
    for k in range(integral.shape[0]):
        if not sat[k]:
            integral[k] += err[k] * dt
