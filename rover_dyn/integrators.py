"""Time integrators on the configuration manifold (``pin.integrate``).

Contract for a method: a function ``step(system, q, v, t, dt) -> (q_next, v_next)`` that
calls ``system.acceleration(q, v, t, ...)`` (and, for implicit methods,
``system.linearize(q, v, t)``), never mutates q or v, and returns fresh arrays. The
system's controller integral is advanced by the rollout, once per step, after the step.
Register it in :data:`INTEGRATORS` with its order and whether it treats the stiff
contact implicitly.

Methods:

* ``semi_implicit`` (default, order 1): symplectic Euler with the stiff velocity
  dependence implicit, v⁺ = v + S dt a, S = (I − dt A_v^stiff)⁻¹, q⁺ = q ⊕ dt v⁺, where
  A_v^stiff = H⁻¹ (∂τ_motor/∂v + ∂Q_soil/∂v) holds the slip forces' velocity Jacobian (wheel
  spin, longitudinal and lateral slip: the stiff modes of the wheel-model notes,
  "Stiffness"), the vertical damper and the motor damping. S is a lagged Jacobian
  (refreshed every 20 ms of simulated time, and every step at low wheel speed): a W-method, first order
  whatever the Jacobian, and costing one (nv, nv) mat-vec per step between refreshes.
  The vertical soil *stiffness* stays explicit (ω_n dt ≈ 0.1 at 1 ms).
* ``rk4`` (order 4): classical Runge–Kutta in the Munthe-Kaas form (stages in the tangent
  space at q, with dexp⁻¹ from ``pin.dIntegrate``; a naive combination of stage
  velocities from different tangent spaces is only second order, measured).
  Explicit: stable only for dt well below the contact time constants (~0.1 ms on soil);
  for smooth problems (no soil) and convergence checks.
* ``implicit`` (order 1, L-stable): linearly implicit Euler with the full Jacobians
  A_q = ∂a/∂q, A_v = ∂a/∂v (Pinocchio's ``computeABADerivatives`` plus the contact law's
  ∂wrench/∂(v_x, v_y, ω, h) by finite differences per wheel and the motor gains):
  (I − dt A_v − dt² A_q) Δv = dt (a + dt A_q v), v⁺ = v + Δv, q⁺ = q ⊕ dt v⁺.
  Stable and accurate at dt = 10 ms on the seed's manoeuvre.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv
import pinocchio as pin

from .errors import UnknownNameError


def semi_implicit_euler(system, q, v, t, dt):
    a = system.acceleration(q, v, t)
    v_next = v + system.velocity_operator(q, v, t, dt) @ (dt * a)
    return pin.integrate(system.model, q, v_next * dt), v_next


def symplectic_euler(system, q, v, t, dt):
    """Plain symplectic Euler (no implicit damping): for tests and comparisons."""
    a = system.acceleration(q, v, t)
    v_next = v + dt * a
    return pin.integrate(system.model, q, v_next * dt), v_next


def _dexp_inv(model, q, theta, v):
    """θ̇ for q(t) = q ⊕ θ(t) moving with velocity v at q ⊕ θ: solve (∂(q ⊕ θ)/∂θ) θ̇ = v
    (Runge–Kutta–Munthe-Kaas: the stages live in the tangent space at q)."""
    if not theta.any():
        return v
    J = pin.dIntegrate(model, q, theta, pin.ArgumentPosition.ARG1)
    return np.linalg.solve(J, v)


def rk4(system, q, v, t, dt):
    """Classical RK4 on the manifold in the Munthe-Kaas form: θ ∈ T_q, q(t) = q ⊕ θ(t),
    θ̇ = dexp⁻¹_θ(v); stages and the update of θ are ordinary RK4 in T_q (order 4)."""
    model = system.model
    k1v = system.acceleration(q, v, t).copy()
    k1q = v
    th2 = 0.5 * dt * k1q
    v2 = v + 0.5 * dt * k1v
    k2v = system.acceleration(pin.integrate(model, q, th2), v2, t + 0.5 * dt).copy()
    k2q = _dexp_inv(model, q, th2, v2)
    th3 = 0.5 * dt * k2q
    v3 = v + 0.5 * dt * k2v
    k3v = system.acceleration(pin.integrate(model, q, th3), v3, t + 0.5 * dt).copy()
    k3q = _dexp_inv(model, q, th3, v3)
    th4 = dt * k3q
    v4 = v + dt * k3v
    k4v = system.acceleration(pin.integrate(model, q, th4), v4, t + dt).copy()
    k4q = _dexp_inv(model, q, th4, v4)
    dq = (dt / 6.0) * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
    v_next = v + (dt / 6.0) * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    return pin.integrate(model, q, dq), v_next


def linearly_implicit_euler(system, q, v, t, dt):
    a, A_q, A_v = system.linearize(q, v, t)
    lhs = -dt * A_v
    lhs -= (dt * dt) * A_q
    lhs.flat[:: lhs.shape[0] + 1] += 1.0  # I - dt A_v - dt^2 A_q
    _, _, dv, info = _dgesv(lhs, dt * (a + dt * (A_q @ v)), overwrite_a=1, overwrite_b=1)
    if info != 0:
        dv = np.full_like(v, np.nan)  # singular step operator: caught by the divergence check
    v_next = v + dv
    return pin.integrate(system.model, q, v_next * dt), v_next


@dataclass(frozen=True)
class Method:
    step: object
    order: int
    implicit_contact: bool
    description: str


INTEGRATORS = {
    "semi_implicit": Method(semi_implicit_euler, 1, False,
                            "symplectic Euler, stiff velocity Jacobian implicit (lagged), default"),
    "symplectic": Method(symplectic_euler, 1, False, "symplectic Euler, fully explicit forces"),
    "rk4": Method(rk4, 4, False, "classical Runge-Kutta 4 (explicit)"),
    "implicit": Method(linearly_implicit_euler, 1, True,
                       "linearly implicit Euler with ABA derivatives and contact-law Jacobians"),
}


def get_integrator(name: str) -> Method:
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise UnknownNameError("integrator", name, INTEGRATORS) from None
