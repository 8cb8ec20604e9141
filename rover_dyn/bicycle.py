"""The bicycle (single-track) model of the seed paper, section II, eqs. (1)–(2), with its
cornering stiffnesses derived from the terramechanics contact law.

What is computed
----------------
* Geometry from the same rover as the all-wheel model (:func:`geometry_from_vehicle`:
  mass, yaw inertia about the CoM, CoM-to-axle distances L_f, L_r, tread, wheel r and b,
  steering limits), or :data:`ROVER4_DOCUMENTED` (the numbers of ``urdf/README.md``).
* Operating slip s_0 (:func:`operating_slip`): the common slip ratio of all wheels driving
  straight at one commanded spin rate ω, where the drawbar pulls balance,
  Σ_wheels F_x(s_0; W_i) = 0 (eq. 11 at the quasi-static sinkage of each static load W_i).
* Cornering stiffness per *wheel* (:func:`cornering_stiffness`):
  C = ∂F_y/∂β at β = 0, by the central difference [F_y(+β_0) − F_y(−β_0)] / (2 β_0),
  β_0 = 0.25°, at the axle's static wheel load W = m g L_r / (2 L) (front) or
  m g L_f / (2 L) (rear), the quasi-static sinkage F_z(h; s_0, ±β_0) = W and the operating
  slip s_0. Split into the shear part F_u (eq. 12) and the bulldozing part F_s (eq. 13).
  Note: the contact law regularises the sign of F_s as tanh(β/β_b), β_b = 2°
  (``terramechanics.BULLDOZING_BETA_REF``); at β → 0 the bulldozing part of C is therefore
  F_s,max / β_b, a property of that regularisation (about 40 % of C on jfr2007).
* Stability factor, eq. (2): K_s = −m (L_f/C_r − L_r/C_f) / (2 L²) [s²/m²].
* Steady-state turn (:meth:`BicycleModel.steady_state`) and the dynamic single-track
  models (:func:`simulate_linear`, :func:`simulate_nonlinear`).

Sign conventions (checked against the classical definition)
-----------------------------------------------------------
x forward, y left, z up; yaw ψ and yaw rate r positive counter-clockwise; steering angle
δ > 0 turns the wheel to the left; a positive radius is a left turn. C_f, C_r > 0 are the
stiffnesses of ONE wheel (the 2 in eq. (2) counts the two wheels of an axle).

Eq. (2) is the classical stability factor A of the linear two-wheel model (e.g. Abe,
*Vehicle Handling Dynamics*, 2009, ch. 3: A = −m (l_f K_f − l_r K_r) / (2 l² K_f K_r)
with K per tyre), which is the same expression: K_s > 0 is *understeer* (the radius grows
with speed), K_s < 0 oversteer (critical speed v_c = sqrt(−1/K_s)), K_s = 0 neutral.
With C_i = c_i W_i (c_i [1/rad] the load-normalised stiffness) eq. (2) becomes
K_s = (1/c_f − 1/c_r) / (g L): the axle loads set the sign only through how C grows with
load. With the seed's contact law on jfr2007 C grows *faster* than W (the bulldozing force
grows like h², and h with W), e.g. C/W = 6.13 /rad at W = 114 N and 5.19 /rad at 57 N: a
forward CoM (front axle heavier, c_f > c_r) gives K_s < 0 (oversteer: L_f = 0.2 m,
L_r = 0.4 m gives K_s = −0.0050 s²/m², critical speed 14 m/s), a rearward CoM K_s > 0. A
pneumatic tyre does the opposite (C saturates with load). The symmetric rover4 is neutral.
(Tested: ``tests/test_bicycle.py::test_stability_factor_has_the_sign_the_axle_loads_imply``.)

The classical steady-state radius is ρ = L (1 + K_s v²) / δ (:func:`turning_radius`).
The seed's eq. (1) as printed, ρ = L / {δ (1 + K_s v²)}, puts the factor in the
denominator; to first order in K_s v² that is ρ = L (1 − K_s v²)/δ, which contradicts the
sign of eq. (2) (it would make K_s > 0 oversteer). We take it as a typesetting slip and use
the classical form; :func:`turning_radius_eq1_as_printed` evaluates the printed form. At
the seed's speed (0.036 m/s) K_s v² ~ 1e-5 and the two agree to that order anyway.

Four-wheel steering on the single track
---------------------------------------
Both wheels of an axle get the same angle (no Ackermann), so an axle is one wheel:

* ``front``: δ_f = δ, δ_r = 0;
* ``opposite`` (opposite phase): δ_f = δ, δ_r = −δ: the same formulas with δ_f − δ_r = 2δ,
  ρ = L (1 + K_s v²) / (2 δ), and zero body slip angle at low speed when L_f = L_r;
* ``all`` (crab, in phase): δ_f = δ_r = δ: no yaw (ρ = ∞), the body slides sideways at the
  body slip angle β = δ (minus the small tyre slip needed for no lateral acceleration: 0).

The general linear steady state with δ_f, δ_r (small angles):
ρ = L (1 + K_s v²) / (δ_f − δ_r), r = v / ρ,
β_body = δ_r + L_r/ρ − m v² L_f / (2 C_r L ρ).
The exact low-speed (kinematic) limit is the intersection of the two axle normals:
y_c = L / (tan δ_f − tan δ_r), x_c = L_f − y_c tan δ_f (instantaneous centre, body frame,
origin at the CoM); radius of the CoM sqrt(x_c² + y_c²) (:func:`kinematic_turn`). L/δ is
its small-angle form (4 % larger at δ = 20°).

Beyond the seed: one spin rate for every wheel
----------------------------------------------
The single track cannot see that the inner and outer wheels of an axle, spinning at one
rate, must slip differently. :attr:`BicycleModel.differential_slip_factor` K_d is the
first-order correction, ρ = L (1 + K_s v² + K_d)/(δ_f − δ_r), with K_x = ∂F_x/∂s from the
contact law (:func:`longitudinal_stiffness`). rover4 on jfr2007: K_x = 86 N, C = 488 N/rad,
K_d = 0.148; the all-wheel model gives ρ/ρ_kin = 1.153 at δ = 5° (0.4 % off), 1.169 at 10°,
1.233 at 20°, 1.319 at 30° (the first-order theory misses the growth with δ).

Dynamic single-track models
---------------------------
Both integrate (X, Y, ψ, u, v, r): position of the CoM [m], yaw [rad], body-frame velocity
of the CoM u (forward), v (left) [m/s], yaw rate r [rad/s]; axle i at x_i = +L_f or −L_r:

    m (v̇ + u r) = Σ_i n_i (F_x,i sin δ_i + F_y,i cos δ_i)
    I_z ṙ       = Σ_i n_i x_i (F_x,i sin δ_i + F_y,i cos δ_i) + n_i M_z,i
    m (u̇ − v r) = Σ_i n_i (F_x,i cos δ_i − F_y,i sin δ_i)      (nonlinear model only)

n_i = 2 wheels per axle; F_x,i, F_y,i the force ON the wheel in its frame (y left).

* :func:`simulate_linear`, the seed's bicycle model: constant forward speed u from
  :meth:`BicycleModel.vehicle_speed` (the CoM speed at which the two axles, both spinning
  at ω, roll on average at the free-rolling speed r ω (1 − s_0)), linear tyres
  F_y,i = −C_i α_i with the slip angle α_i = atan2(v + x_i r, u) − δ_i, no F_x, no M_z.
* :func:`simulate_nonlinear`: the contact law per axle (F_x, F_y, M_z from
  ``terramechanics.contact_wrench`` at the commanded spin rate ω and the quasi-static
  sinkage of the axle's static wheel load at the wheel's current s and β), and the
  longitudinal dynamics. It isolates what lumping the left and right wheels costs
  (all-wheel vs nonlinear) from what linearising the tyre costs (nonlinear vs linear).

Both start at the CoM (0, 0), ψ = 0, that u, v = r = 0: the all-wheel
rollout starts from rest after settling, and its spin-up takes ~0.1 s (a few mm).
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import integrate, optimize

from .errors import ParameterError, RoverDynError
from .soil import SoilParameters, WheelParameters, soil_preset

#: Half-width of the central difference of the cornering stiffness [rad].
CORNERING_BETA_REF = math.radians(0.25)
#: Standard gravity used for the static loads [m/s^2] (the URDF models are on Earth).
GRAVITY = 9.81
#: The steering patterns (same names as ``rover_dyn.rollout.Scenario.steer_pattern``).
STEER_PATTERNS = ("front", "opposite", "all")


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class BicycleGeometry:
    """The vehicle as the bicycle model sees it. SI units.

    Attributes:
        mass: total mass m [kg].
        yaw_inertia: I_z about the vertical axis through the CoM [kg m^2].
        front_axle_to_com: L_f, CoM to front axle [m] (> 0).
        com_to_rear_axle: L_r, CoM to rear axle [m] (> 0).
        tread: distance between left and right wheel centres [m].
        com_height: CoM height above the ground at zero sinkage [m] (informational).
        wheel: the wheel's radius and width.
        wheels_per_axle: 2 (the "2" of eq. 2).
        steer_limit: largest |δ| the steering joints allow [rad].
        wheel_speed_limit: largest |ω| the drive joints allow [rad/s] (inf: none).
        name, source: provenance.
    """

    mass: float
    yaw_inertia: float
    front_axle_to_com: float
    com_to_rear_axle: float
    tread: float
    com_height: float
    wheel: WheelParameters
    wheels_per_axle: int = 2
    steer_limit: float = math.pi / 2
    wheel_speed_limit: float = math.inf
    name: str = "custom"
    source: str = ""

    def __post_init__(self):
        ctx = f"BicycleGeometry({self.name})"
        for fname, valid in (("mass", "> 0 [kg]"), ("yaw_inertia", "> 0 [kg m^2]"),
                             ("front_axle_to_com", "> 0 [m] (CoM behind the front axle)"),
                             ("com_to_rear_axle", "> 0 [m] (CoM ahead of the rear axle)"),
                             ("tread", "> 0 [m]"), ("steer_limit", "in (0, pi/2] [rad]"),
                             ("wheel_speed_limit", "> 0 [rad/s]")):
            val = getattr(self, fname)
            if not (isinstance(val, (int, float)) and val > 0 and (math.isfinite(val) or fname == "wheel_speed_limit")):
                raise ParameterError(fname, val, valid, ctx)
        if self.steer_limit > math.pi / 2 + 1e-12:
            raise ParameterError("steer_limit", self.steer_limit, "in (0, pi/2] [rad]", ctx)
        if not (isinstance(self.wheels_per_axle, int) and self.wheels_per_axle >= 1):
            raise ParameterError("wheels_per_axle", self.wheels_per_axle, "an integer >= 1", ctx)

    @property
    def wheelbase(self) -> float:
        """L = L_f + L_r [m]."""
        return self.front_axle_to_com + self.com_to_rear_axle

    def static_wheel_loads(self, g: float = GRAVITY) -> tuple[float, float]:
        """(W_f, W_r): static load of one front and one rear wheel [N] on flat ground,
        W_f = m g L_r / (n L), W_r = m g L_f / (n L), n = wheels per axle."""
        m, n, L = self.mass, self.wheels_per_axle, self.wheelbase
        return (m * g * self.com_to_rear_axle / (n * L), m * g * self.front_axle_to_com / (n * L))

    def replace(self, **changes) -> "BicycleGeometry":
        return replace(self, **changes)


# urdf/README.md (rover4): 35 kg, wheel centres at x = ±0.30 m, y = ±0.275 m, CoM on the
# body centre 0.21 m above the ground; I_z = 2.29 kg m^2 is Pinocchio's centroidal
# inertia of the URDF (body box + wheels + struts), r = 0.09 m, b = 0.11 m, steer ±90°,
# drive 2 rad/s.
ROVER4_DOCUMENTED = BicycleGeometry(
    mass=35.0, yaw_inertia=2.292, front_axle_to_com=0.30, com_to_rear_axle=0.30, tread=0.55,
    com_height=0.21, wheel=WheelParameters(radius=0.09, width=0.11, name="rover4"),
    steer_limit=math.pi / 2, wheel_speed_limit=2.0, name="rover4 (documented)",
    source="urdf/README.md, rover4 table")


def geometry_from_vehicle(vehicle="urdf/rover4.urdf") -> BicycleGeometry:
    """The bicycle geometry of a URDF rover (path or :class:`rover_dyn.vehicle.Vehicle`),
    read at its reference configuration with Pinocchio: total mass, centroidal yaw inertia,
    CoM, wheel centres grouped into two axles by their x (front: ahead of the CoM), tread,
    wheel size, and the tightest steering and drive-rate limits.

    Raises :class:`ParameterError` if the wheels do not form two axles of equal wheel counts.
    """
    import pinocchio as pin

    from .vehicle import Vehicle, load_vehicle

    veh = vehicle if isinstance(vehicle, Vehicle) else load_vehicle(vehicle)
    model = veh.model
    data = model.createData()
    q = veh.q_reference
    com = np.array(pin.centerOfMass(model, data, q))
    pin.ccrba(model, data, q, np.zeros(model.nv))
    i_z = float(np.array(data.Ig.inertia)[2, 2])
    centres = veh.wheel_centers(q)
    x = centres[:, 0] - com[0]
    front, rear = x > 1e-6, x < -1e-6
    ctx = f"geometry_from_vehicle({veh.name})"
    if front.sum() == 0 or rear.sum() == 0 or front.sum() + rear.sum() != len(x) or front.sum() != rear.sum():
        raise ParameterError("wheels", [f"{w}: x = {xi:+.3f} m" for w, xi in zip(veh.wheel_names, x)],
                             "two axles, one ahead of and one behind the CoM, with equal wheel counts "
                             "(the bicycle model lumps each axle into one wheel)", ctx)
    l_f, l_r = float(x[front].mean()), float(-x[rear].mean())
    tread = float(centres[front, 1].max() - centres[front, 1].min())
    z_ground = float(np.mean(centres[:, 2])) - veh.wheels[0].radius
    steer_lim = math.pi / 2
    for j in veh.steer_joints:
        jm = model.joints[model.getJointId(j)]
        lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
        if np.isfinite(lo) and np.isfinite(hi):
            steer_lim = min(steer_lim, float(abs(lo)), float(abs(hi)))
    vlim = [float(model.velocityLimit[w.idx_v]) for w in veh.wheels]
    vlim = [v for v in vlim if np.isfinite(v) and v > 0]
    w0 = veh.wheels[0]
    return BicycleGeometry(
        mass=veh.mass, yaw_inertia=i_z, front_axle_to_com=l_f, com_to_rear_axle=l_r, tread=tread,
        com_height=float(com[2] - z_ground), wheel=WheelParameters(radius=w0.radius, width=w0.width, name=veh.name),
        wheels_per_axle=int(front.sum()), steer_limit=steer_lim,
        wheel_speed_limit=min(vlim) if vlim else math.inf, name=veh.name, source=str(veh.urdf_path))


# --------------------------------------------------------------------------------------
# Steering patterns and kinematics
# --------------------------------------------------------------------------------------

def check_steer(delta: float, geometry: BicycleGeometry, field_name: str = "steer angle") -> float:
    """Raise unless |δ| [rad] is finite and within the steering joints' limit."""
    lim = geometry.steer_limit
    if not (isinstance(delta, (int, float, np.floating)) and math.isfinite(delta)):
        raise ParameterError(field_name, delta, "a finite angle [rad]", geometry.name)
    # the kinematic formulas need tan δ finite: strictly inside ±90°
    if abs(delta) > lim + 1e-12 or abs(delta) >= math.pi / 2:
        raise ParameterError(field_name, f"{math.degrees(delta):.6g} deg",
                             f"|delta| <= {math.degrees(lim):.4g} deg (steering joint limit) and < 90 deg",
                             geometry.name)
    return float(delta)


def axle_steer(delta: float, pattern: str = "front") -> tuple[float, float]:
    """(δ_f, δ_r) [rad] of the single track for a four-wheel-steer pattern (see module doc)."""
    if pattern == "front":
        return delta, 0.0
    if pattern == "opposite":
        return delta, -delta
    if pattern == "all":
        return delta, delta
    raise ParameterError("steer_pattern", pattern, " | ".join(STEER_PATTERNS), "axle_steer")


@dataclass(frozen=True)
class KinematicTurn:
    """The no-slip turn of the single track.

    Attributes:
        radius: signed radius of the CoM path [m] (inf: straight, crab).
        body_slip: body slip angle β = atan(v/u) of the CoM [rad].
        centre: instantaneous centre (x_c, y_c) in the body frame, CoM origin [m] (inf: none).
        small_angle_radius: L / (δ_f − δ_r) [m], the low-speed limit of eq. (1).
    """

    radius: float
    body_slip: float
    centre: tuple
    small_angle_radius: float


def kinematic_turn(geometry: BicycleGeometry, delta_f: float, delta_r: float = 0.0) -> KinematicTurn:
    """The exact kinematic (zero-slip) turn of the single track: intersection of the axle
    normals, y_c = L / (tan δ_f − tan δ_r), x_c = L_f − y_c tan δ_f."""
    check_steer(delta_f, geometry, "delta_f")
    check_steer(delta_r, geometry, "delta_r")
    L, l_f = geometry.wheelbase, geometry.front_axle_to_com
    dt = math.tan(delta_f) - math.tan(delta_r)
    ds = delta_f - delta_r
    small = L / ds if ds != 0.0 else math.inf
    if abs(dt) < 1e-15:
        return KinematicTurn(math.inf, float(delta_f), (math.inf, math.inf), small)
    y_c = L / dt
    x_c = l_f - y_c * math.tan(delta_f)
    radius = math.copysign(math.hypot(x_c, y_c), y_c)
    # CoM velocity is r ẑ × (0 − c) = r (y_c, −x_c): β = atan2(−x_c, y_c) for r y_c > 0
    beta = math.atan2(-x_c * math.copysign(1.0, y_c), abs(y_c))
    return KinematicTurn(radius, beta, (x_c, y_c), small)


def kinematic_wheel_commands(geometry: BicycleGeometry, delta_f: float, delta_r: float, speed: float):
    """Ackermann steering angles and rolling wheel rates of the kinematic turn.

    Returns (steer [rad], omega [rad/s]) for the wheels (front left, front right, rear left,
    rear right) so that every wheel rolls without slip about the single track's
    instantaneous centre and the CoM moves at ``speed`` [m/s]. Crab (δ_f = δ_r): every
    wheel at δ and ω = speed / r. Only for two-wheel axles.
    """
    if geometry.wheels_per_axle != 2:
        raise ParameterError("wheels_per_axle", geometry.wheels_per_axle, "2 (left and right)", "kinematic_wheel_commands")
    turn = kinematic_turn(geometry, delta_f, delta_r)
    r = geometry.wheel.radius
    pos = [(geometry.front_axle_to_com, 0.5 * geometry.tread), (geometry.front_axle_to_com, -0.5 * geometry.tread),
           (-geometry.com_to_rear_axle, 0.5 * geometry.tread), (-geometry.com_to_rear_axle, -0.5 * geometry.tread)]
    if not math.isfinite(turn.radius):
        return np.full(4, float(delta_f)), np.full(4, speed / r)
    x_c, y_c = turn.centre
    yaw_rate = speed / turn.radius
    steer, omega = [], []
    for x, y in pos:
        vx, vy = yaw_rate * (y_c - y), yaw_rate * (x - x_c)   # r ẑ × (p − c)
        steer.append(math.atan2(vy, vx) if vx > 0 else math.atan2(-vy, -vx))
        omega.append(math.hypot(vx, vy) / r * (1.0 if vx >= 0 else -1.0))
    return np.array(steer), np.array(omega)


# --------------------------------------------------------------------------------------
# Contact law -> operating slip and cornering stiffness
# --------------------------------------------------------------------------------------

def _contact_model(soil, wheel: WheelParameters, effects=None):
    from .terramechanics import ContactModel

    if isinstance(soil, str):
        soil = soil_preset(soil)
    if not isinstance(soil, SoilParameters):
        raise ParameterError("soil", soil, "a soil preset name or SoilParameters", "bicycle model")
    return ContactModel(soil, wheel, effects)


def _fx_at(model, load: float, s: float) -> float:
    from .terramechanics import quasi_static_sinkage, wheel_forces

    h = float(quasi_static_sinkage(model, load, s, 0.0)[0])
    return float(wheel_forces(model, s, 0.0, h).Fx[0])


def operating_slip(model, loads, counts=None) -> float:
    """The slip ratio s_0 at which wheels driven at one spin rate, straight, carry no net
    drawbar pull: Σ_i n_i F_x(s_0; W_i) = 0 (eq. 11 at the quasi-static sinkage of W_i).

    loads: wheel loads W_i [N]; counts: wheels with that load (default 1 each).
    Solved on s in [−0.9, 0.9] (braking allowed: some soils give thrust at s = 0).
    """
    loads = np.atleast_1d(np.asarray(loads, dtype=float))
    counts = np.ones_like(loads) if counts is None else np.atleast_1d(np.asarray(counts, dtype=float))

    def net(s):
        return sum(n * _fx_at(model, w, s) for w, n in zip(loads, counts))

    lo, hi = -0.9, 0.9
    f_lo, f_hi = net(lo), net(hi)
    if not (f_lo < 0.0 < f_hi):
        raise RoverDynError(f"operating_slip: no free-rolling slip in [{lo}, {hi}] (net drawbar pull "
                            f"{f_lo:.3g} N at s = {lo}, {f_hi:.3g} N at s = {hi}) for soil {model.soil.name}")
    return float(optimize.brentq(net, lo, hi, xtol=1e-10))


@dataclass(frozen=True)
class CorneringStiffness:
    """C = ∂F_y/∂β of one wheel at β = 0 [N/rad], with its parts and operating point.

    Attributes:
        C: total, C_shear + C_bulldozing [N/rad].
        C_shear: from the shear force F_u (eq. 12) [N/rad].
        C_bulldozing: from the bulldozing force F_s (eq. 13) [N/rad].
        load: wheel load W [N]; slip: slip ratio s; sinkage: quasi-static h at (s, β_0) [m];
        beta_ref: half-width of the central difference [rad].
    """

    C: float
    C_shear: float
    C_bulldozing: float
    load: float
    slip: float
    sinkage: float
    beta_ref: float

    def as_dict(self) -> dict:
        return {"C_N_per_rad": self.C, "C_shear_N_per_rad": self.C_shear,
                "C_bulldozing_N_per_rad": self.C_bulldozing, "load_N": self.load, "slip": self.slip,
                "sinkage_m": self.sinkage, "beta_ref_deg": math.degrees(self.beta_ref)}


def cornering_stiffness(model, load: float, slip: float = 0.0, beta_ref: float = CORNERING_BETA_REF) -> CorneringStiffness:
    """Cornering stiffness of one wheel from the contact law (eqs. 12–18):
    C = [F_y(s, +β_0) − F_y(s, −β_0)] / (2 β_0), each at the quasi-static sinkage
    F_z(h; s, ±β_0) = W. ``model`` is a ``terramechanics.ContactModel``."""
    from .terramechanics import quasi_static_sinkage, wheel_forces

    if not (math.isfinite(load) and load > 0):
        raise ParameterError("load", load, "a finite load > 0 [N]", "cornering_stiffness")
    if not (math.isfinite(beta_ref) and 0 < beta_ref <= math.radians(5)):
        raise ParameterError("beta_ref", beta_ref, "0 < beta_ref <= 5 deg (a small angle) [rad]", "cornering_stiffness")
    betas = np.array([beta_ref, -beta_ref])
    s = np.full(2, float(slip))
    h = quasi_static_sinkage(model, np.full(2, float(load)), s, betas)
    f = wheel_forces(model, s, betas, h)
    den = 2.0 * beta_ref
    c_u = float(f.Fy_shear[0] - f.Fy_shear[1]) / den
    c_s = float(f.Fy_bulldozing[0] - f.Fy_bulldozing[1]) / den
    return CorneringStiffness(C=c_u + c_s, C_shear=c_u, C_bulldozing=c_s, load=float(load), slip=float(slip),
                              sinkage=float(h[0]), beta_ref=beta_ref)


def longitudinal_stiffness(model, load: float, slip: float = 0.0, ds: float = 0.01) -> float:
    """K_x = ∂F_x/∂s of one wheel [N per unit slip] at β = 0: central difference
    [F_x(s + ds) − F_x(s − ds)] / (2 ds), each at its quasi-static sinkage (eq. 11)."""
    if not (math.isfinite(load) and load > 0):
        raise ParameterError("load", load, "a finite load > 0 [N]", "longitudinal_stiffness")
    if not (0 < ds <= 0.05 and -1 + ds <= slip <= 1 - ds):
        raise ParameterError("slip", slip, f"-1 + ds <= s <= 1 - ds with 0 < ds = {ds} <= 0.05", "longitudinal_stiffness")
    return (_fx_at(model, load, slip + ds) - _fx_at(model, load, slip - ds)) / (2.0 * ds)


# --------------------------------------------------------------------------------------
# Eqs. (1)-(2)
# --------------------------------------------------------------------------------------

def stability_factor(mass: float, l_f: float, l_r: float, c_f: float, c_r: float) -> float:
    """Eq. (2): K_s = −m (L_f/C_r − L_r/C_f) / (2 L²) [s²/m²]; C per wheel [N/rad].
    K_s > 0 understeer, < 0 oversteer (see the module docstring)."""
    L = l_f + l_r
    return -mass * (l_f / c_r - l_r / c_f) / (2.0 * L * L) + 0.0  # + 0.0: no "-0


def turning_radius(wheelbase: float, delta: float, speed: float, k_s: float) -> float:
    """Classical steady-state radius ρ = L (1 + K_s v²) / δ [m] (eq. 1 with the factor where
    the classical derivation puts it; δ [rad] is δ_f − δ_r for four-wheel steering)."""
    if delta == 0.0:
        return math.inf
    return wheelbase * (1.0 + k_s * speed * speed) / delta


def turning_radius_eq1_as_printed(wheelbase: float, delta: float, speed: float, k_s: float) -> float:
    """Eq. (1) exactly as printed in the seed: ρ = L / {δ (1 + K_s v²)} [m] (see the module
    docstring for why :func:`turning_radius` is used instead)."""
    if delta == 0.0:
        return math.inf
    return wheelbase / (delta * (1.0 + k_s * speed * speed))


@dataclass(frozen=True)
class SteadyTurn:
    """Linear steady-state turn of the bicycle model (small angles).

    Attributes: radius ρ [m] (signed, inf: straight), yaw_rate r [rad/s], body_slip β [rad],
    slip angles alpha_f, alpha_r [rad] (wheel heading minus velocity direction), speed v
    [m/s], lateral_acceleration [m/s^2].
    """

    radius: float
    yaw_rate: float
    body_slip: float
    alpha_f: float
    alpha_r: float
    speed: float
    lateral_acceleration: float


@dataclass(frozen=True)
class BicycleModel:
    """The seed's bicycle model of one vehicle on one soil.

    Attributes:
        geometry: :class:`BicycleGeometry`.
        front, rear: :class:`CorneringStiffness` of one front / rear wheel.
        slip: operating slip s_0 (the common slip ratio driving straight).
        soil: the soil; effects: the contact-law effects used.
        K_xf, K_xr: longitudinal slip stiffness ∂F_x/∂s of one front / rear wheel at s_0 [N]
            (used only by the differential-slip extension, :attr:`differential_slip_factor`).
    """

    geometry: BicycleGeometry
    front: CorneringStiffness
    rear: CorneringStiffness
    slip: float
    soil: SoilParameters
    effects: object = None
    _contact: object = field(default=None, repr=False, compare=False)
    K_xf: float = math.nan
    K_xr: float = math.nan

    @property
    def differential_slip_factor(self) -> float:
        """K_d [-]: the low-speed radius increase of a vehicle whose wheels all spin at one
        rate (an extension beyond the seed, first order in the slip differences).

        On a turn of radius R the inner and outer wheels of an axle (tread t) need rim
        speeds differing by ±(t/2)/R; at one spin rate their slips differ by ∓(t/2)/R and
        their drawbar pulls by ∓K_x (t/2)/R, a yaw moment M = −(K_xf + K_xr) t²/(2R) out of
        the turn. The axles balance it with side forces ±M/L, i.e. slip angles
        α_f = −M/(2 L C_f), α_r = M/(2 L C_r), and the kinematics δ_f − δ_r − α_f + α_r = L/R
        give R = L (1 + K_d)/(δ_f − δ_r) with
        K_d = (K_xf + K_xr) t² (1/C_f + 1/C_r) / (4 L²).
        """
        g = self.geometry
        return (self.K_xf + self.K_xr) * g.tread ** 2 * (1.0 / self.C_f + 1.0 / self.C_r) / (4.0 * g.wheelbase ** 2)

    def radius_equal_wheel_speeds(self, speed: float, delta_f: float, delta_r: float = 0.0) -> float:
        """The differential-slip extension of eq. (1) [m]: ρ = ρ_kin (1 + K_s v² + K_d), ρ_kin
        the exact kinematic radius (:func:`kinematic_turn`; its small-angle form makes this
        L (1 + K_s v² + K_d)/(δ_f − δ_r)). See :attr:`differential_slip_factor`."""
        ss = self.steady_state(speed, delta_f, delta_r)   # validates
        if math.isinf(ss.radius):
            return math.inf
        kin = kinematic_turn(self.geometry, delta_f, delta_r).radius
        return kin * (1.0 + self.stability_factor * speed * speed + self.differential_slip_factor)

    @property
    def C_f(self) -> float:
        return self.front.C

    @property
    def C_r(self) -> float:
        return self.rear.C

    @property
    def stability_factor(self) -> float:
        """K_s of eq. (2) [s²/m²]."""
        g = self.geometry
        return stability_factor(g.mass, g.front_axle_to_com, g.com_to_rear_axle, self.C_f, self.C_r)

    @property
    def critical_speed(self) -> float:
        """sqrt(−1/K_s) [m/s] when oversteering (K_s < 0), else inf."""
        k = self.stability_factor
        return math.sqrt(-1.0 / k) if k < 0 else math.inf

    def free_rolling_speed(self, wheel_speed: float) -> float:
        """r ω (1 − s_0) [m/s]: the travel speed of a wheel spinning at ω [rad/s] at the
        operating slip."""
        return self.geometry.wheel.radius * wheel_speed * (1.0 - self.slip)

    def vehicle_speed(self, wheel_speed: float, delta_f: float, delta_r: float = 0.0) -> tuple[float, float]:
        """(V, u): CoM speed and its forward component [m/s] when both axles spin at ω.

        On the kinematic turn the two axle centres run at speeds proportional to their
        distances R_f, R_r from the instantaneous centre; one spin rate cannot match both,
        and with equal stiffnesses the compromise is their mean at the free-rolling speed:
        V = r ω (1 − s_0) · 2 R_cg / (R_f + R_r), u = V cos β_kin (β_kin the kinematic body
        slip angle). Straight or crab: V = r ω (1 − s_0), u = V cos δ."""
        g = self.geometry
        turn = kinematic_turn(g, delta_f, delta_r)
        v_wheel = self.free_rolling_speed(wheel_speed)
        if math.isinf(turn.radius):
            return v_wheel, v_wheel * math.cos(delta_f)
        x_c, y_c = turn.centre
        r_f = math.hypot(g.front_axle_to_com - x_c, y_c)
        r_r = math.hypot(-g.com_to_rear_axle - x_c, y_c)
        V = v_wheel * 2.0 * abs(turn.radius) / (r_f + r_r)
        return V, V * math.cos(turn.body_slip)

    def contact_model(self):
        if self._contact is None:
            object.__setattr__(self, "_contact", _contact_model(self.soil, self.geometry.wheel, self.effects))
        return self._contact

    def steady_state(self, speed: float, delta_f: float, delta_r: float = 0.0) -> SteadyTurn:
        """Linear steady-state turn at forward speed v > 0 [m/s] with axle steering angles
        [rad]: eq. (1) in the classical form, ρ = L (1 + K_s v²)/(δ_f − δ_r)."""
        g = self.geometry
        if not (isinstance(speed, (int, float, np.floating)) and math.isfinite(speed) and speed > 0):
            raise ParameterError("speed", speed, "> 0 [m/s] (a steady turn needs forward motion)", "BicycleModel.steady_state")
        check_steer(delta_f, g, "delta_f")
        check_steer(delta_r, g, "delta_r")
        k = self.stability_factor
        if 1.0 + k * speed * speed <= 0.0:
            raise ParameterError("speed", speed, f"< critical speed {self.critical_speed:.4g} m/s (oversteer, K_s = {k:.4g} s^2/m^2)",
                                 "BicycleModel.steady_state")
        L, l_f, l_r, m, n = g.wheelbase, g.front_axle_to_com, g.com_to_rear_axle, g.mass, g.wheels_per_axle
        rho = turning_radius(L, delta_f - delta_r, speed, k)
        curv = 0.0 if math.isinf(rho) else 1.0 / rho
        r = speed * curv
        f_f = m * speed * r * l_r / L   # axle lateral forces [N]
        f_r = m * speed * r * l_f / L
        a_f, a_r = f_f / (n * self.C_f), f_r / (n * self.C_r)
        beta = delta_r + l_r * curv - a_r
        return SteadyTurn(radius=rho, yaw_rate=r, body_slip=beta, alpha_f=a_f, alpha_r=a_r, speed=speed,
                          lateral_acceleration=speed * r)

    def describe(self) -> dict:
        g = self.geometry
        return {"geometry": {"name": g.name, "source": g.source, "mass_kg": g.mass, "yaw_inertia_kg_m2": g.yaw_inertia,
                             "L_f_m": g.front_axle_to_com, "L_r_m": g.com_to_rear_axle, "wheelbase_m": g.wheelbase,
                             "tread_m": g.tread, "wheel_radius_m": g.wheel.radius, "wheel_width_m": g.wheel.width},
                "soil": self.soil.name, "operating_slip": self.slip,
                "front_wheel": self.front.as_dict(), "rear_wheel": self.rear.as_dict(),
                "C_f_N_per_rad": self.C_f, "C_r_N_per_rad": self.C_r,
                "stability_factor_s2_per_m2": self.stability_factor,
                "K_xf_N": self.K_xf, "K_xr_N": self.K_xr,
                "differential_slip_factor_K_d": self.differential_slip_factor,
                "character": "understeer" if self.stability_factor > 1e-9 else
                             "oversteer" if self.stability_factor < -1e-9 else "neutral"}


def bicycle_model(geometry: BicycleGeometry | None = None, soil="jfr2007", effects=None, slip: float | None = None,
                  beta_ref: float = CORNERING_BETA_REF) -> BicycleModel:
    """Build the bicycle model: static wheel loads from the geometry, operating slip s_0
    (unless ``slip`` is given) and the cornering stiffness of each axle's wheel from the
    contact law. ``soil``: preset name or SoilParameters (unknown names raise
    :class:`rover_dyn.errors.UnknownNameError`)."""
    geometry = geometry or ROVER4_DOCUMENTED
    model = _contact_model(soil, geometry.wheel, effects)
    w_f, w_r = geometry.static_wheel_loads()
    if slip is None:
        slip = operating_slip(model, [w_f, w_r], [geometry.wheels_per_axle] * 2)
    elif not (math.isfinite(slip) and -1.0 <= slip <= 1.0):
        raise ParameterError("slip", slip, "-1 <= s <= 1", "bicycle_model")
    front = cornering_stiffness(model, w_f, slip, beta_ref)
    rear = cornering_stiffness(model, w_r, slip, beta_ref)
    ds = min(0.01, 0.5 * (1.0 - abs(slip)))
    k_xf = longitudinal_stiffness(model, w_f, slip, ds)
    k_xr = k_xf if w_r == w_f else longitudinal_stiffness(model, w_r, slip, ds)
    return BicycleModel(geometry, front, rear, float(slip), model.soil, effects, model, k_xf, k_xr)


# --------------------------------------------------------------------------------------
# Dynamic single-track models
# --------------------------------------------------------------------------------------

@dataclass
class BicycleTrajectory:
    """A single-track trajectory. Arrays of N samples; axle arrays (N, 2): front, rear.

    | field      | shape  | unit  | meaning |
    |------------|--------|-------|---------|
    | t          | (N,)   | s     | time |
    | x, y       | (N,)   | m     | CoM position, world |
    | yaw        | (N,)   | rad   | heading ψ (unwrapped) |
    | u, v       | (N,)   | m/s   | CoM velocity, body frame (forward, left) |
    | yaw_rate   | (N,)   | rad/s | r |
    | slip_angle | (N, 2) | rad   | wheel slip angle β_i = atan2(v_y, v_x) in the wheel frame (eq. 4) |
    | slip       | (N, 2) | -     | slip ratio (eq. 3); the linear model holds it at s_0 |
    | sinkage    | (N, 2) | m     | quasi-static sinkage of the axle's wheel |
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    u: np.ndarray
    v: np.ndarray
    yaw_rate: np.ndarray
    slip_angle: np.ndarray
    slip: np.ndarray
    sinkage: np.ndarray
    meta: dict = field(default_factory=dict)

    def pose(self) -> np.ndarray:
        """(N, 3): x [m], y [m], yaw [rad]."""
        return np.column_stack([self.x, self.y, self.yaw])

    def save_csv(self, path) -> Path:
        """One row per sample (slip angles in degrees), written atomically."""
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        header = ["t_s", "x_m", "y_m", "yaw_rad", "u_m_s", "v_m_s", "yaw_rate_rad_s",
                  "front_slip", "front_slip_angle_deg", "front_sinkage_m",
                  "rear_slip", "rear_slip_angle_deg", "rear_sinkage_m"]
        with open(tmp, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(header)
            for k in range(self.t.shape[0]):
                row = [self.t[k], self.x[k], self.y[k], self.yaw[k], self.u[k], self.v[k], self.yaw_rate[k]]
                for i in range(2):
                    row += [self.slip[k, i], math.degrees(self.slip_angle[k, i]), self.sinkage[k, i]]
                wr.writerow([f"{val:.10g}" for val in row])
        tmp.replace(path)
        return path


def _check_run(bm: BicycleModel, delta_f, delta_r, wheel_speed, duration, sample_dt, ctx):
    g = bm.geometry
    check_steer(delta_f, g, "delta_f")
    check_steer(delta_r, g, "delta_r")
    if not (isinstance(wheel_speed, (int, float, np.floating)) and math.isfinite(wheel_speed) and 0 < wheel_speed <= g.wheel_speed_limit):
        raise ParameterError("wheel_speed", wheel_speed, f"0 < omega <= {g.wheel_speed_limit:g} rad/s (drive joint limit)", ctx)
    if not (math.isfinite(duration) and duration > 0):
        raise ParameterError("duration", duration, "> 0 [s]", ctx)
    if not (math.isfinite(sample_dt) and 0 < sample_dt <= duration):
        raise ParameterError("sample_dt", sample_dt, f"0 < sample_dt <= duration = {duration} [s]", ctx)


def _pose_rates(state):
    x, y, psi, u, v, r = state
    c, s = math.cos(psi), math.sin(psi)
    return u * c - v * s, u * s + v * c, r


def simulate_linear(bm: BicycleModel, delta_f: float, delta_r: float = 0.0, wheel_speed: float = 0.4,
                    duration: float = 13.0, sample_dt: float = 0.01) -> BicycleTrajectory:
    """The seed's bicycle model as a dynamic single track (module docstring): constant
    u (:meth:`BicycleModel.vehicle_speed`), linear tyres F_y,i = −C_i α_i. Integrated with Radau (the lateral
    time constant m u / (2 (C_f + C_r)) is ~1 ms at the seed's speed), rtol 1e-8."""
    _check_run(bm, delta_f, delta_r, wheel_speed, duration, sample_dt, "simulate_linear")
    g = bm.geometry
    m, iz, n = g.mass, g.yaw_inertia, g.wheels_per_axle
    axles = ((g.front_axle_to_com, delta_f, bm.C_f), (-g.com_to_rear_axle, delta_r, bm.C_r))
    _, u0 = bm.vehicle_speed(wheel_speed, delta_f, delta_r)

    def wheel_slip_angles(v, r):  # β_i = velocity direction − heading (eq. 4); α_i = −β_i
        return [math.atan2(v + xi * r, u0) - d for xi, d, _ in axles]

    def rhs(t, z):
        _, _, psi, u, v, r = z
        fy_sum, mz = 0.0, 0.0
        for (xi, d, c), b in zip(axles, wheel_slip_angles(v, r)):
            fy = -c * b * n * math.cos(d)   # opposes the lateral slip, projected on the body y
            fy_sum += fy
            mz += xi * fy
        xd, yd, psid = _pose_rates(z)
        return [xd, yd, psid, 0.0, fy_sum / m - u * r, mz / iz]

    t_eval = _sample_times(duration, sample_dt)
    sol = integrate.solve_ivp(rhs, (0.0, duration), [0.0, 0.0, 0.0, u0, 0.0, 0.0], method="Radau",
                              t_eval=t_eval, rtol=1e-8, atol=1e-10)
    if not sol.success:
        raise RoverDynError(f"simulate_linear: integration failed: {sol.message}")
    X, Y, PSI, U, V, R = sol.y
    beta = np.array([wheel_slip_angles(V[k], R[k]) for k in range(len(sol.t))])
    h = np.tile([bm.front.sinkage, bm.rear.sinkage], (len(sol.t), 1))
    return BicycleTrajectory(t=sol.t, x=X, y=Y, yaw=PSI, u=U, v=V, yaw_rate=R, slip_angle=beta,
                             slip=np.full((len(sol.t), 2), bm.slip), sinkage=h,
                             meta={"model": "bicycle (linear, seed eqs. 1-2)", "delta_f_rad": delta_f,
                                   "delta_r_rad": delta_r, "wheel_speed_rad_s": wheel_speed, "speed_m_s": u0,
                                   **bm.describe()})


def _sample_times(duration, sample_dt):
    n = int(math.floor(duration / sample_dt + 1e-9))
    t = np.minimum(np.arange(n + 1) * sample_dt, duration)   # no rounding past the end
    if t[-1] < duration - 1e-9 * sample_dt:
        t = np.append(t, duration)
    return t


def simulate_nonlinear(bm: BicycleModel, delta_f: float, delta_r: float = 0.0, wheel_speed: float = 0.4,
                       duration: float = 13.0, sample_dt: float = 0.01) -> BicycleTrajectory:
    """Single track with the contact law per axle (module docstring): F_x, F_y, M_z of one
    wheel at the commanded spin rate ω, the quasi-static sinkage of the axle's static load
    at the wheel's current (s, β), times the wheels per axle; longitudinal dynamics on.
    Integrated with LSODA (stiff), rtol 1e-6."""
    from .terramechanics import contact_wrench, quasi_static_sinkage
    from .terramechanics.slip import slip_state

    _check_run(bm, delta_f, delta_r, wheel_speed, duration, sample_dt, "simulate_nonlinear")
    g = bm.geometry
    model = bm.contact_model()
    m, iz, n, rad = g.mass, g.yaw_inertia, g.wheels_per_axle, g.wheel.radius
    w_f, w_r = g.static_wheel_loads()
    xs = np.array([g.front_axle_to_com, -g.com_to_rear_axle])
    ds = np.array([delta_f, delta_r])
    cos_d, sin_d = np.cos(ds), np.sin(ds)
    loads = np.array([w_f, w_r])
    omega = np.full(2, float(wheel_speed))

    def wheels(u, v, r):
        vyb = v + xs * r
        vx = cos_d * u + sin_d * vyb          # wheel-centre velocity in the wheel frame
        vy = -sin_d * u + cos_d * vyb
        _, s, beta, _ = slip_state(rad, vx, vy, omega)
        h = quasi_static_sinkage(model, loads, s, beta)
        F, M = contact_wrench(model, vx, vy, omega, h)
        return F, M, s, beta, h

    def rhs(t, z):
        _, _, psi, u, v, r = z
        F, M, *_ = wheels(u, v, r)
        fxb = n * (F[:, 0] * cos_d - F[:, 1] * sin_d)
        fyb = n * (F[:, 0] * sin_d + F[:, 1] * cos_d)
        xd, yd, psid = _pose_rates(z)
        return [xd, yd, psid, fxb.sum() / m + v * r, fyb.sum() / m - u * r,
                (float(xs @ fyb) + n * M[:, 2].sum()) / iz]

    _, u0 = bm.vehicle_speed(wheel_speed, delta_f, delta_r)
    t_eval = _sample_times(duration, sample_dt)
    sol = integrate.solve_ivp(rhs, (0.0, duration), [0.0, 0.0, 0.0, u0, 0.0, 0.0], method="LSODA",
                              t_eval=t_eval, rtol=1e-6, atol=1e-9)
    if not sol.success:
        raise RoverDynError(f"simulate_nonlinear: integration failed: {sol.message}")
    X, Y, PSI, U, V, R = sol.y
    S, B, H = (np.empty((len(sol.t), 2)) for _ in range(3))
    for k in range(len(sol.t)):
        _, _, S[k], B[k], H[k] = wheels(U[k], V[k], R[k])
    return BicycleTrajectory(t=sol.t, x=X, y=Y, yaw=PSI, u=U, v=V, yaw_rate=R, slip_angle=B, slip=S, sinkage=H,
                             meta={"model": "single track, contact law per axle", "delta_f_rad": delta_f,
                                   "delta_r_rad": delta_r, "wheel_speed_rad_s": wheel_speed, **bm.describe()})
