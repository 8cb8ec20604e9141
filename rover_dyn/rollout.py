"""Rollouts of the all-wheel dynamics model: the seed's procedure V.A over time.

* :class:`Scenario`: one rollout, all inputs (vehicle, soil, terrain, commands, step);
* :func:`simulate`: roll a Scenario out and return a :class:`~rover_dyn.trajectory.Trajectory`;
* :func:`run`: the run loop (integrator steps, controller update, recording, the divergence
  checks of :mod:`rover_dyn.divergence`), for a :class:`~rover_dyn.system.RoverSystem`;
* :class:`Recorder`: the samples a run records (the wheel state of each recorded (q, v));
* :func:`build_system`, :func:`initial_state`, :func:`steer_references`: the pieces of
  :func:`simulate`, for custom rollouts; :func:`summarize`: a Trajectory's summary.

The step itself (kinematics → contact law → fext → eq. 19) is
:meth:`rover_dyn.system.RoverSystem.acceleration`; the integrators are
:mod:`rover_dyn.integrators`.

Example::

    from rover_dyn.rollout import Scenario, simulate
    traj = simulate(Scenario(soil="jfr2007", steer_deg=15.0, duration_s=2.0))
"""

from __future__ import annotations

import math
import numbers
import os
import threading
import time
from contextvars import ContextVar
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np
import pinocchio as pin

from . import integrators, models
from ._numba_cache import njit_no_runtime
from .control import Controller, MotorGains
from .deformable import Deformable, SoilSnapshots, check_berm_fraction, check_cell, check_snapshot_every
from .divergence import Monitor, PhysicalLimitError, energy_bound
from .errors import DivergenceError, ParameterError
from .fileio import jsonable
from .linearize import DEFAULT_REUSE, REFRESH_REASONS, JacobianReuse
from .soil import SoilParameters, WheelParameters, soil_preset
from .system import VERTICAL_DAMPING, RoverSystem
from .terrain import from_description
from .terramechanics import ContactModel
from .trajectory import Trajectory
from .turning import STEADY_FRACTION, steady_window, turning_radius
from .vehicle import Vehicle, load_vehicle

__all__ = [
    "STEER_PATTERNS",
    "VERTICAL_DAMPING",
    "Recorder",
    "RoverSystem",
    "STOPPED_RUN_ERRORS",
    "Scenario",
    "build_system",
    "initial_state",
    "keep_samples",
    "run",
    "simulate",
    "steer_references",
    "summarize",
]

STEER_PATTERNS = ("front", "opposite", "all")
#: Simulated time between the run loop's state checks (energy, chatter) [s]: 50 steps at 1 ms.
CHECK_INTERVAL_S = 0.05


#: Largest |x|, |y| of Scenario.start_xy_yaw [m] (1000 km; the float64 spacing there is ~1e-10 m).
MAX_START_M = 1e6


@dataclass(frozen=True)
class Scenario:
    """One rollout. All fields SI (angles in degrees where the name says so).

    Attributes:
        urdf: a shipped model name (``rover_dyn.models.names()``, default ``"rover4"``), a
            URDF path, or a loaded :class:`~rover_dyn.vehicle.Vehicle`.
        soil: preset name (``rover_dyn.soil.soil_preset_names()``) or SoilParameters.
        wheel: WheelParameters overriding the URDF wheel (grousers...), or None (URDF r, b).
        effects: contact-law effects (None: all on), see ``rover_dyn.terramechanics.EFFECTS``.
        terrain: a Terrain or its description (:func:`rover_dyn.terrain.from_description`:
            None = flat, "flat[:z0]", "slope:<deg>[:<uphill_yaw_deg>]", a describe() dict).
        steer_deg: steering angle δ [deg], a scalar (applied by ``steer_pattern``) or one per
            steer joint (``Vehicle.steer_joints`` order).
        steer_pattern: "front" (steer joints ahead of the base origin get δ, the others 0),
            "opposite" (front δ, rear −δ), "all" (every steer joint δ: crab).
        wheel_speed_rad_s: commanded wheel spin rate ω [rad/s], scalar, per wheel, or Profile.
        duration_s: manoeuvre time [s]; dt: step [s]; integrator: ``integrators.INTEGRATORS`` key.
        settle_s: time [s] at rest (ω = 0, steering at δ) before t = 0, to reach the static sinkage.
        record_dt: sampling interval of the trajectory [s] (rounded to a multiple of dt; the
            final state at duration_s is always recorded too).
        gains: MotorGains; vertical_damping: c_z [N s/m].
        start_xy_yaw: initial base (x [m], y [m], yaw [rad]).
        roles, wheel_dims: passed to :func:`~rover_dyn.vehicle.load_vehicle`.
        tow_load_N: a horizontal force [N] on the base (at its origin) against the start
            heading, applied from t = 0 (after settling): a drawbar load for the rover-level
            drawbar-pull-vs-slip test (> 0 pulls backward, < 0 tows forward).
        soil_grid_m: grid spacing [m] of a deformable terrain's soil memory (None: the
            terrain's own, :data:`rover_dyn.deformable.DEFAULT_CELL_M`); only with
            ``terrain="deformable[:BASE]"`` (:mod:`rover_dyn.deformable`).
        soil_snapshot_every_s: interval [s] of snapshots of a deformable terrain's soil grid
            during the run (None: the final grid only), from t = 0, rounded to a multiple of
            the record interval (snapshots are taken at recorded samples);
            ``Trajectory.soil_snapshots`` (:class:`rover_dyn.deformable.SoilSnapshots`).
        soil_berm_fraction: share in [0, 1] of a deformable terrain's rut volume pushed into
            side berms (0: none, the default; :mod:`rover_dyn.deformable`).
        contact_law: ``terramechanics.contact.CONTACT_LAWS`` (``bekker``: eqs. 5-18; ``rft``:
            resistive force theory, :mod:`rover_dyn.terramechanics.rft`).
        jacobian_reuse: whether ``integrator="implicit"`` keeps its linearisation over steps:
            True (the default rule, :data:`rover_dyn.linearize.DEFAULT_REUSE`), False (a new
            linearisation at every step), or a :class:`rover_dyn.linearize.JacobianReuse`
            (or the dict of its fields). Other integrators ignore it.
    """

    # Polymorphic inputs (a name, a path, an object; a number, a list or a Profile) are
    # typed Any: build_system resolves and validates them.
    urdf: Any = models.DEFAULT_MODEL
    soil: Any = "jfr2007"
    wheel: WheelParameters | None = None
    effects: Any = None
    terrain: Any = None
    steer_deg: Any = 0.0
    steer_pattern: str = "front"
    wheel_speed_rad_s: Any = 0.4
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
    tow_load_N: float = 0.0
    soil_grid_m: float | None = None
    contact_law: str = "bekker"
    soil_snapshot_every_s: float | None = None
    soil_berm_fraction: float = 0.0
    jacobian_reuse: Any = True

    def __post_init__(self):
        ctx = "Scenario"
        reuse_rule(self.jacobian_reuse)
        for name, lo, hi in (
            ("duration_s", 0.0, 1e6),
            ("dt", 1e-6, 0.1),
            ("settle_s", 0.0, 1e4),
            ("record_dt", 0.0, 1e4),
            ("vertical_damping", 0.0, 1e7),
            ("tow_load_N", -1e7, 1e7),
        ):
            val = getattr(self, name)
            # NumPy scalars count (np.int64, np.float32: numbers.Real); booleans do not
            if not (
                isinstance(val, numbers.Real)
                and not isinstance(val, bool)
                and math.isfinite(float(val))
                and lo <= float(val) <= hi
            ):
                raise ParameterError(name, val, f"a finite number in [{lo:g}, {hi:g}]", ctx)
        start = self.start_xy_yaw
        try:
            x0, y0, yaw0 = (float(a) for a in start)
        except (TypeError, ValueError):
            raise ParameterError("start_xy_yaw", start, "three numbers (x [m], y [m], yaw [rad])", ctx) from None
        if not (all(math.isfinite(a) for a in (x0, y0, yaw0)) and max(abs(x0), abs(y0)) <= MAX_START_M):
            raise ParameterError(
                "start_xy_yaw",
                start,
                f"finite, with |x|, |y| <= {MAX_START_M:g} m (float64 keeps sub-nm positions there)",
                ctx,
            )
        if self.steer_pattern not in STEER_PATTERNS:
            raise ParameterError("steer_pattern", self.steer_pattern, " | ".join(STEER_PATTERNS), ctx)
        integrators.get_integrator(self.integrator)
        # objects of the wrong kind (before: an AttributeError or a TypeError at build_system)
        for name, kinds, valid in (
            ("gains", MotorGains, "a MotorGains"),
            ("wheel", (WheelParameters, type(None)), "None or a WheelParameters, e.g. wheel_preset('seed')"),
            ("roles", (dict, type(None)), "None or a dict {joint_name: role}"),
            ("wheel_dims", (dict, type(None)), "None or a dict {joint_or_link_name: (radius [m], width [m])}"),
        ):
            if not isinstance(getattr(self, name), kinds):
                raise ParameterError(name, getattr(self, name), valid, ctx)
        if self.soil_grid_m is not None:
            check_cell(self.soil_grid_m)
        if self.soil_snapshot_every_s is not None:
            check_snapshot_every(self.soil_snapshot_every_s, self.record_interval_s, self.duration_s)
            if not isinstance(from_description(self.terrain), Deformable):
                raise ParameterError(
                    "soil_snapshot_every_s",
                    self.soil_snapshot_every_s,
                    "only with a deformable terrain (deformable[:BASE])",
                    ctx,
                )
        if check_berm_fraction(self.soil_berm_fraction) > 0 and not isinstance(
            from_description(self.terrain), Deformable
        ):
            raise ParameterError(
                "soil_berm_fraction",
                self.soil_berm_fraction,
                "0, or a deformable terrain (deformable[:BASE])",
                ctx,
            )

    @property
    def record_every(self) -> int:
        """Steps between two samples of the trajectory: ``record_dt`` rounded to a multiple of
        dt (at least 1; 0 records every step)."""
        return max(1, int(round(self.record_dt / self.dt))) if self.record_dt > 0 else 1

    @property
    def n_samples(self) -> int:
        """Samples :func:`simulate` records: at t = 0, every ``record_every`` steps, and the
        final state when the last of those is before the end (record_dt not dividing
        duration_s, or longer than it)."""
        n_steps, every = int(round(self.duration_s / self.dt)), self.record_every
        return n_steps // every + 1 + (n_steps % every != 0)

    def sample_times(self) -> np.ndarray:
        """The times [s] of the :attr:`n_samples` samples :func:`simulate` records."""
        n_steps, every = int(round(self.duration_s / self.dt)), self.record_every
        t = np.arange(0, n_steps + 1, every) * self.dt
        return np.append(t, n_steps * self.dt) if n_steps % every else t

    @property
    def record_interval_s(self) -> float:
        """The trajectory's sampling interval [s]: ``record_dt`` rounded to a multiple of dt."""
        return self.record_every * self.dt

    def replace(self, **changes) -> Scenario:
        return replace(self, **changes)

    def describe(self) -> dict:
        """The scenario as JSON-ready data (``Trajectory.meta["scenario"]``); the URDF as a
        shipped model name or an absolute path (:func:`rover_dyn.models.describe`)."""
        soil = self.soil if isinstance(self.soil, str) else getattr(self.soil, "name", "custom")
        effects = self.effects
        if effects is not None and not isinstance(effects, str):
            effects = sorted(effects)
        return {
            "urdf": _describe_urdf(self.urdf),
            "soil": soil,
            "effects": effects,
            "terrain": from_description(self.terrain).describe(),
            "steer_deg": jsonable(self.steer_deg),
            "steer_pattern": self.steer_pattern,
            "wheel_speed_rad_s": jsonable(self.wheel_speed_rad_s),
            "duration_s": self.duration_s,
            "dt": self.dt,
            "integrator": self.integrator,
            "settle_s": self.settle_s,
            "vertical_damping": self.vertical_damping,
            "tow_load_N": self.tow_load_N,
            # only when given, so that a plain run's description is unchanged
            **({"soil_grid_m": self.soil_grid_m} if self.soil_grid_m is not None else {}),
            **({"soil_snapshot_every_s": self.soil_snapshot_every_s} if self.soil_snapshot_every_s is not None else {}),
            **({"soil_berm_fraction": self.soil_berm_fraction} if self.soil_berm_fraction else {}),
            **({"roles": dict(self.roles)} if self.roles else {}),
            **({"wheel_dims": {k: list(v) for k, v in self.wheel_dims.items()}} if self.wheel_dims else {}),
            **({"contact_law": self.contact_law} if self.contact_law != "bekker" else {}),
            **({"jacobian_reuse": _describe_reuse(self.jacobian_reuse)} if self.jacobian_reuse is not True else {}),
        }


def reuse_rule(spec) -> JacobianReuse | None:
    """The :class:`~rover_dyn.linearize.JacobianReuse` of ``Scenario.jacobian_reuse``: True
    the default rule, False or None none (every step), a rule or the dict of its fields."""
    if spec is True:
        return DEFAULT_REUSE
    if spec is False or spec is None:
        return None
    if isinstance(spec, JacobianReuse):
        return spec
    if isinstance(spec, dict):
        names = [f.name for f in fields(JacobianReuse)]
        unknown = sorted(set(spec) - set(names))
        if unknown:
            raise ParameterError("jacobian_reuse", unknown, f"fields of JacobianReuse ({', '.join(names)})", "Scenario")
        return JacobianReuse(**spec)
    raise ParameterError("jacobian_reuse", spec, "True, False, a JacobianReuse or the dict of its fields", "Scenario")


def _describe_reuse(spec):
    rule = reuse_rule(spec)
    return False if rule is None else asdict(rule)


#: Per thread: {(urdf, working directory): models.describe(urdf)} (_describe_urdf) and the
#: vehicles loaded by build_system by file version (_load_vehicle); at most _CACHE_SIZE each.
_CACHE = threading.local()
_CACHE_SIZE = 32


def _cache(name: str) -> dict:
    d = getattr(_CACHE, name, None)
    if d is None:
        d = {}
        setattr(_CACHE, name, d)
    return d


def _remember(cache: dict, key, value):
    if len(cache) >= _CACHE_SIZE:
        cache.pop(next(iter(cache)))
    cache[key] = value
    return value


def _describe_urdf(urdf) -> str:
    """models.describe of the scenario's URDF, cached per (urdf, working directory) (the
    mapping of a shipped model's file to its name does not change; ~0.3 ms a call)."""
    if isinstance(urdf, Vehicle):
        urdf = urdf.urdf_path
    if not isinstance(urdf, (str, os.PathLike)):
        return models.describe(urdf)
    cache = _cache("describe")
    key = (os.fspath(urdf), os.getcwd())
    hit = cache.get(key)
    return hit if hit is not None else _remember(cache, key, models.describe(urdf))


def _load_vehicle(urdf, roles, wheel_dims) -> Vehicle:
    """``load_vehicle`` of a scenario's URDF, cached per file version (resolved path,
    modification time, size) and arguments in this thread (~2 ms a load). The Vehicle is
    shared read-only, as a Scenario given a Vehicle shares it (RoverSystem copies the
    model); a rewritten file is loaded again."""
    path = models.resolve(urdf)
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size, repr(roles), repr(wheel_dims))
    cache = _cache("vehicles")
    hit = cache.get(key)
    if hit is not None:
        return hit
    return _remember(cache, key, load_vehicle(path, roles=roles, wheel_dims=wheel_dims))


def _contact_model(soil, wheel, effects, contact_law) -> ContactModel:
    """``ContactModel(soil, wheel, effects, contact_law=...)``, cached per (soil, wheel,
    effects, law) in this thread (~0.3 ms a build; a frozen dataclass, shared read-only);
    inputs that cannot be hashed are not cached."""
    try:
        key = (soil, wheel, effects if effects is None or isinstance(effects, str) else repr(effects), contact_law)
        cache = _cache("contact")
        hit = cache.get(key)
    except TypeError:
        return ContactModel(soil, wheel, effects, contact_law=contact_law)
    if hit is not None:
        return hit
    return _remember(cache, key, ContactModel(soil, wheel, effects, contact_law=contact_law))


def build_system(scenario: Scenario) -> tuple[RoverSystem, np.ndarray]:
    """The RoverSystem of a scenario and the steer references [rad] (one per steer joint)."""
    if not isinstance(scenario, Scenario):
        raise ParameterError("scenario", scenario, "a rover_dyn.Scenario, e.g. Scenario(soil='jfr2007')")
    vehicle = (
        scenario.urdf
        if isinstance(scenario.urdf, Vehicle)
        else _load_vehicle(scenario.urdf, scenario.roles, scenario.wheel_dims)
    )
    soil = soil_preset(scenario.soil) if isinstance(scenario.soil, str) else scenario.soil
    if not isinstance(soil, SoilParameters):
        raise ParameterError("soil", scenario.soil, "a soil preset name or SoilParameters", "Scenario")
    w0 = vehicle.wheels[0]
    wheel = scenario.wheel or WheelParameters(radius=w0.radius, width=w0.width, name=f"{vehicle.name} wheel")
    contact = _contact_model(soil, wheel, scenario.effects, scenario.contact_law)
    steer = steer_references(vehicle, scenario.steer_deg, scenario.steer_pattern)
    controller = Controller(vehicle, scenario.wheel_speed_rad_s, list(steer), scenario.gains)
    system = RoverSystem(vehicle, contact, _terrain(scenario), controller, scenario.vertical_damping)
    system.jacobian_reuse = reuse_rule(scenario.jacobian_reuse)
    return system, steer


def _terrain(scenario: Scenario):
    """The scenario's terrain, with ``soil_grid_m`` and ``soil_berm_fraction`` applied to a deformable one."""
    if scenario.soil_berm_fraction:
        terrain = from_description(scenario.terrain)
        assert isinstance(terrain, Deformable)  # Scenario checked it
        return replace(
            terrain, cell_m=scenario.soil_grid_m or terrain.cell_m, berm_fraction=scenario.soil_berm_fraction
        )
    if scenario.soil_grid_m is None:
        return scenario.terrain
    terrain = from_description(scenario.terrain)
    if not isinstance(terrain, Deformable):
        raise ParameterError(
            "soil_grid_m", scenario.soil_grid_m, "only with a deformable terrain (deformable[:BASE])", "Scenario"
        )
    return Deformable(terrain.base, scenario.soil_grid_m)


def steer_references(vehicle: Vehicle, steer_deg, pattern: str) -> np.ndarray:
    """Steer angle per steer joint [rad] from δ [deg] and a pattern (see :class:`Scenario`)."""
    names = vehicle.steer_joints
    if isinstance(steer_deg, (list, tuple, np.ndarray)):
        if len(steer_deg) != len(names):
            raise ParameterError(
                "steer_deg", steer_deg, f"a scalar or {len(names)} values ({', '.join(names)})", "Scenario"
            )
        return np.radians(np.asarray(steer_deg, dtype=float))
    if not (isinstance(steer_deg, (int, float)) and math.isfinite(steer_deg) and abs(steer_deg) <= 90):
        raise ParameterError("steer_deg", steer_deg, "a finite angle in [-90, 90] deg", "Scenario")
    data = vehicle.data  # the vehicle's own work data (a new one is ~20 us)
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
    vehicle = system.vehicle
    q = vehicle.q_reference.copy()
    for j, d in zip(vehicle.steer_joints, steer):
        q[vehicle.joint_index_q(j)] = d
    h0 = system.static_sinkage()
    if h0 is None:  # the soil cannot carry the load: start on the surface (the run reports it)
        h0 = 0.0
    x, y, yaw = scenario.start_xy_yaw
    q = vehicle.q_on_ground(system.terrain, sinkage=h0, q=q, xy=(x, y), yaw=yaw)
    return q, np.zeros(system.nv)


@njit_no_runtime
def _record_sample(k, t, q, v, slip, slip_angle, sinkage, force, moment, centers, T, Q, V, S, B, H, WR, C):
    """Sample k of a :class:`Recorder` (T, Q, V, S, B, H, WR, C) <- t, q, v and the wheel
    state (k < len(T)); False, nothing copied, where a shape does not match the recording."""
    W = S.shape[1]
    if not (
        q.shape[0] == Q.shape[1]
        and v.shape[0] == V.shape[1]
        and slip.shape[0] == W
        and slip_angle.shape[0] == W
        and sinkage.shape[0] == W
        and force.shape == (W, 3)
        and moment.shape == (W, 3)
        and centers.shape == (W, 3)
    ):
        return False
    T[k] = t
    for i in range(q.shape[0]):
        Q[k, i] = q[i]
    for i in range(v.shape[0]):
        V[k, i] = v[i]
    for w in range(W):
        S[k, w] = slip[w]
        B[k, w] = slip_angle[w]
        H[k, w] = sinkage[w]
        for e in range(3):
            WR[k, w, e] = force[w, e]
            WR[k, w, 3 + e] = moment[w, e]
            C[k, w, e] = centers[w, e]
    return True


class Recorder:
    """Samples of a run, preallocated for ``n`` samples (later ones are dropped).

    :func:`run` calls ``record(system, t, q, v)`` every ``record_every`` steps; any object
    with that method can stand in. Each sample holds (q, v) and the wheel state of *that*
    (q, v) (slip, slip angle, sinkage, soil wrench in the world frame about the centre,
    wheel centres), re-evaluated at recording time. :meth:`trajectory` returns the samples
    so far as a :class:`~rover_dyn.trajectory.Trajectory`.
    """

    def __init__(self, system: RoverSystem, n: int):
        W, nq, nv = system.W, system.model.nq, system.nv
        self.wheel_names = system.vehicle.wheel_names
        self.t = np.zeros(n)
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.slip = np.zeros((n, W))
        self.slip_angle = np.zeros((n, W))
        self.sinkage = np.zeros((n, W))
        self.wrench = np.zeros((n, W, 6))
        self.center = np.zeros((n, W, 3))
        self.k = 0
        #: soil-grid snapshots taken at every ``snapshot_every``-th sample (simulate sets them)
        self.snapshots: SoilSnapshots | None = None
        self.snapshot_every = 0

    def record(self, system: RoverSystem, t: float, q, v) -> None:
        k = self.k
        if k >= self.t.shape[0]:
            return
        # the wheel state of *this* (q, v): the work arrays hold the last evaluation, which an
        # implicit or multi-stage step made elsewhere (the next step starts from it anyway)
        system.wheel_wrenches(q, v)
        if not (
            type(q) is np.ndarray
            and type(v) is np.ndarray
            and type(system) is RoverSystem
            and _record_sample(  # the copies below in one compiled call
                k,
                t,
                q,
                v,
                system.slip,
                system.slip_angle,
                system.sinkage,
                system.force_world,
                system.moment_world,
                system.centers,
                self.t,
                self.q,
                self.v,
                self.slip,
                self.slip_angle,
                self.sinkage,
                self.wrench,
                self.center,
            )
        ):
            self._copy_sample(k, system, t, q, v)
        self.k = k + 1
        if self.snapshots is not None and k % self.snapshot_every == 0:
            self.snapshots.take(t)

    def _copy_sample(self, k: int, system, t: float, q, v) -> None:
        self.t[k] = t
        self.q[k] = q
        self.v[k] = v
        self.slip[k] = system.slip
        self.slip_angle[k] = system.slip_angle
        self.sinkage[k] = system.sinkage
        self.wrench[k, :, :3] = system.force_world
        self.wrench[k, :, 3:] = system.moment_world
        self.center[k] = system.centers

    def trajectory(self, meta: dict | None = None) -> Trajectory:
        """The samples recorded so far."""
        k = self.k
        return Trajectory(
            t=self.t[:k],
            q=self.q[:k],
            v=self.v[:k],
            wheel_names=self.wheel_names,
            slip=self.slip[:k],
            slip_angle=self.slip_angle[:k],
            sinkage=self.sinkage[:k],
            wrench=self.wrench[:k],
            wheel_center=self.center[:k],
            meta=meta or {},
        )


def run(
    system: RoverSystem,
    q0,
    v0,
    t0: float,
    duration: float,
    dt: float,
    integrator: str = "semi_implicit",
    record_every: int = 0,
    recorder: Recorder | None = None,
    energy_limit: float = float("inf"),
    check_every: int | None = None,
    energy_origin=None,
):
    """Integrate from (q0, v0) at t0 for ``duration`` [s]; returns (q, v, steps).
    ``energy_origin``: the configuration the slide check measures the potential energy
    lost from (default q0; a run continuing another passes where that one began).

    Each step: the integrator (``integrators.INTEGRATORS[integrator]``), then the
    controller's integral state, then ``recorder.record`` every ``record_every`` steps.
    After every step the cheap checks (finite velocity, no runaway wheel:
    :meth:`~rover_dyn.divergence.Monitor.check_step`); every ``check_every`` steps (default:
    every CHECK_INTERVAL_S of simulated time) and after the last the state checks of
    :class:`rover_dyn.divergence.Monitor` (finite, no runaway wheel, energy below
    ``energy_limit``, no step-frequency chatter); in contact, the integrator's declared
    stability estimate (``Method.stability``) once per simulated second. A failed check, or
    a buried wheel (h >= r), raises DivergenceError with a suggested dt (``err.suggested_dt``,
    by the integrator's contract) and the time ``err.t``.
    """
    method = integrators.get_integrator(integrator)
    if check_every is None:
        check_every = max(1, int(round(CHECK_INTERVAL_S / dt)))
    monitor = Monitor(system, method, integrator, dt, energy_limit)
    monitor.start(q0 if energy_origin is None else energy_origin)
    n = int(round(duration / dt))
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    block = BATCH_STEP.get()  # rover_dyn.batch: this rover's steps go with the others'
    q_prev, v_prev, v_prev2, t = q, v, v, t0
    try:
        if block is None:
            for i in range(n):
                t = t0 + i * dt
                q_prev, v_prev2, v_prev = q, v_prev, v
                q, v = advance(system, monitor, q, v, t, dt)
                if recorder is not None and record_every and (i + 1) % record_every == 0:
                    recorder.record(system, t + dt, q, v)
                if (i + 1) % check_every == 0 or i == n - 1:
                    monitor.check_state(i, q, v, v_prev, v_prev2)
                monitor.check_stability(i, q, v, t + dt)
        i = 0
        while block is not None and i < n:
            # steps i..j as the loop above takes them (t = t0 + j dt, the same (q_prev, v_prev,
            # v_prev2) shifts), j the first step after which the loop has work below, or the
            # step that raised ``exc``
            q_prev, v_prev2, v_prev, q, v, j, exc = block(
                system, monitor, q, v, v_prev, t0, i, n, dt, record_every if recorder is not None else 0, check_every
            )
            t = t0 + j * dt
            if exc is not None:
                raise exc
            if recorder is not None and record_every and (j + 1) % record_every == 0:
                recorder.record(system, t + dt, q, v)
            if (j + 1) % check_every == 0 or j == n - 1:
                monitor.check_state(j, q, v, v_prev, v_prev2)
            monitor.check_stability(j, q, v, t + dt)
            i = j + 1
    except DivergenceError as exc:
        raise monitor.failure(exc, t, q_prev, v_prev) from None
    return q, v, n


#: The block function of the run loops in this context (None: each step by :func:`advance`):
#: :func:`rover_dyn.batch.simulate_batch` sets it in each rover's own context. Called as
#: ``block(system, monitor, q, v, v_prev, t0, i, n, dt, record_every, check_every)``, it takes
#: steps i, i + 1, ... j of the loop, j the first after which the loop has work (a sample, a
#: check, the last step), and returns (q_prev, v_prev2, v_prev, q, v, j, exc): the loop's
#: variables after step j, or before the step j that raised ``exc``.
BATCH_STEP: ContextVar = ContextVar("rover_dyn_batch_step", default=None)


def advance(system: RoverSystem, monitor: Monitor, q, v, t: float, dt: float):
    """One step of the run loop from (q, v) at t: the integrator (``monitor.method``), the
    cheap checks (:meth:`~rover_dyn.divergence.Monitor.check_step`), the static patch, the
    controller's integral state. Returns (q, v) after the step."""
    q, v = monitor.method.step(system, q, v, t, dt)
    if not system.after_step(monitor, v, dt):  # the three below in one compiled call, when it can
        monitor.check_step(v)
        system.advance_patch(v, dt)
        if system.controller is not None:
            system.controller.update(dt)
    return q, v


#: Largest recording simulate (and follow) allocates [bytes]; a longer one is refused before running.
MAX_RECORDING_BYTES = 2 * 1024**3


def sample_bytes(system: RoverSystem) -> int:
    """Memory [bytes] of one sample of a :class:`Recorder`: t, q, v and the 6 wheel arrays."""
    W = system.W
    return 8 * (1 + system.model.nq + system.nv + W * (1 + 1 + 1 + 6 + 3))


def recording_bytes(system: RoverSystem, scenario: Scenario) -> int:
    """Memory [bytes] of the Recorder of a scenario: samples x (t, q, v, 6 wheel arrays)."""
    return scenario.n_samples * sample_bytes(system)


def check_recording_bytes(size: int, field: str, value, hint: str, context: str) -> None:
    """Raise :class:`ParameterError` (``field``, ``value``, the limit, ``hint``) when a
    recording of ``size`` bytes exceeds :data:`MAX_RECORDING_BYTES`."""
    if size > MAX_RECORDING_BYTES:
        gib = size / 1024**3
        raise ParameterError(
            field,
            value,
            f"a recording below {MAX_RECORDING_BYTES / 1024**3:g} GiB (this one needs {gib:.3g} GiB: {hint})",
            context,
        )


def _check_recording_size(system: RoverSystem, scenario: Scenario) -> None:
    check_recording_bytes(
        recording_bytes(system, scenario),
        "duration_s / record_dt",
        f"{scenario.duration_s:g} s / {scenario.record_dt:g} s",
        "shorten duration_s or raise record_dt",
        "Scenario",
    )


#: The settle phase lasts ``settle_s`` and then goes on, in chunks of SETTLE_CHUNK_S, while the
#: base still moves faster than SETTLE_REST_SPEED [m/s], for at most SETTLE_MAX_EXTRA_S more:
#: a heavy rover on small wheels (Centauro on cmu-sand) takes ~3.5 s to stop rocking into its
#: static sinkage, and driving must start from rest, or a rover "at rest" creeps 2 cm in its
#: first second. A rover already at rest after ``settle_s`` is not affected (bit for bit), nor
#: one moving faster than at the end of ``settle_s`` (sliding: Centauro on 40° reaches 12 m/s).
SETTLE_REST_SPEED = 1e-3
SETTLE_CHUNK_S = 0.1
SETTLE_MAX_EXTRA_S = 10.0


def settle(system: RoverSystem, scenario: Scenario, q, v, energy_limit: float = float("inf")):
    """The settle phase before t = 0: wheels held at ω = 0 (the steering at its start
    angles), for ``scenario.settle_s`` and then until the base is at rest (see
    :data:`SETTLE_REST_SPEED`). Returns (q, v, extra_s), extra_s the time [s] settled beyond
    ``settle_s`` (0 when it came to rest in time, or when ``settle_s`` is 0: no settle)."""
    if scenario.settle_s <= 0:
        return q, v, 0.0
    ctrl = system.controller
    assert ctrl is not None  # build_system always gives the rover its motors
    saved = ctrl.wheel_speed
    ctrl.wheel_speed = [type(p)(0.0) for p in saved]
    dt, method = scenario.dt, scenario.integrator
    q_start = q
    try:
        q, v, _ = run(system, q, v, -scenario.settle_s, scenario.settle_s, dt, method, energy_limit=energy_limit)
        extra = 0.0
        speed0 = speed = float(np.linalg.norm(v[:3]))
        # on until at rest; a rover moving faster than when the settle time ended is not
        # settling (it slides down a slope it cannot hold): driving starts, and the run's
        # checks (the slide, the energy bound) judge it as before
        while SETTLE_REST_SPEED < speed <= speed0 and extra < SETTLE_MAX_EXTRA_S - 1e-9:
            chunk = (-SETTLE_CHUNK_S, SETTLE_CHUNK_S, dt, method)
            q, v, _ = run(system, q, v, *chunk, energy_limit=energy_limit, energy_origin=q_start)
            extra += SETTLE_CHUNK_S
            speed = float(np.linalg.norm(v[:3]))
    finally:
        ctrl.wheel_speed = saved
    ctrl.integral[:] = 0.0
    return q, v, extra


def simulate(scenario: Scenario) -> Trajectory:
    """Roll out a :class:`Scenario` and return the :class:`~rover_dyn.trajectory.Trajectory`
    (samples every ``record_dt`` from t = 0, after the settle phase at rest, and always the
    final state at ``duration_s``: when ``record_dt`` does not divide ``duration_s`` (or
    exceeds it) the last interval is shorter).

    Raises :class:`~rover_dyn.divergence.PhysicalLimitError` (reason ``"buried"``) before
    running when the mean static wheel load sinks the wheel beyond
    ``divergence.BURIED_SINKAGE_RATIO`` of its radius (outside the wheel model's range), and
    during the run for a slide it cannot stop (``"cannot hold the slope"``); DivergenceError
    with a suggested dt for a numerical divergence. An error during the run (and a
    KeyboardInterrupt, Ctrl-C) carries the samples recorded before it as
    ``exc.trajectory``, a Trajectory whose ``meta["incomplete"]`` gives the reason, the last
    sample's time ``t_s`` and the error's time ``error_t_s``: a run that fails at 12 s of 13
    keeps its first 12 s (``rover-dyn simulate`` writes them as ``trajectory_incomplete.*``)."""
    system, steer = build_system(scenario)
    _check_recording_size(system, scenario)
    note = system._soil_capacity_note()
    if note:  # outside the wheel model's range: refused before running (divergence.PhysicalLimitError)
        raise PhysicalLimitError("buried", f"{system.vehicle.name} on soil {scenario.describe()['soil']}{note}")
    q, v = initial_state(system, scenario, steer)
    dt = scenario.dt
    ctrl = system.controller
    assert ctrl is not None  # build_system always gives the rover its motors
    speed = max(abs(p(0.0)) for p in ctrl.wheel_speed) if ctrl.wheel_speed else 0.0
    limit = energy_bound(system, max(speed, 1.0))
    wall0 = time.perf_counter()
    q_placed = q  # the slide check counts the potential energy lost from the placement on
    q, v, settle_extra = settle(system, scenario, q, v, energy_limit=limit)
    if scenario.tow_load_N:
        yaw0 = scenario.start_xy_yaw[2]
        system.set_tow_force(-scenario.tow_load_N * np.array([math.cos(yaw0), math.sin(yaw0), 0.0]))
    every = scenario.record_every
    n_steps = int(round(scenario.duration_s / dt))
    rec = Recorder(system, scenario.n_samples)
    if scenario.soil_snapshot_every_s is not None and system.soil_memory is not None:
        rec.snapshots = SoilSnapshots(system.soil_memory.grid)
        rec.snapshot_every = max(1, int(round(scenario.soil_snapshot_every_s / scenario.record_interval_s)))
    system.acceleration(q, v, 0.0)  # wheel state at t = 0
    rec.record(system, 0.0, q, v)
    try:
        q, v, steps = run(
            system,
            q,
            v,
            0.0,
            scenario.duration_s,
            dt,
            scenario.integrator,
            record_every=every,
            recorder=rec,
            energy_limit=limit,
            energy_origin=q_placed if scenario.settle_s > 0 else None,
        )
    except STOPPED_RUN_ERRORS as exc:  # the samples so far go with the error
        meta = _rollout_meta(scenario, system, steer, None, time.perf_counter() - wall0, settle_extra)
        _finished(keep_samples(exc, rec, meta, dt), system, rec, scenario)
        raise
    if n_steps % every:  # the final state, never lost between two samples (t as run() counts it)
        rec.record(system, (n_steps - 1) * dt + dt, q, v)
    meta = _rollout_meta(scenario, system, steer, steps, time.perf_counter() - wall0, settle_extra)
    return _finished(rec.trajectory(meta), system, rec, scenario)


#: What a run stopped by an error (or Ctrl-C) leaves: ``exc.trajectory`` (:func:`keep_samples`).
STOPPED_RUN_ERRORS = (DivergenceError, KeyboardInterrupt)


def keep_samples(exc: BaseException, rec: Recorder, meta: dict, dt: float) -> Trajectory:
    """Attach the samples ``rec`` holds (at least the one at the run's start) to ``exc`` (a
    DivergenceError or KeyboardInterrupt of a run) as ``exc.trajectory``, and return it, so
    that no result is lost with the error: samples after the error's time ``exc.t`` (the last
    state the checks accepted) are dropped, and ``meta["incomplete"]`` gets the reason, the
    last sample's time ``t_s`` and the error's time ``error_t_s`` (None for Ctrl-C)."""
    why = str(exc) if isinstance(exc, DivergenceError) else "interrupted (KeyboardInterrupt)"
    t_err = getattr(exc, "t", None)
    if t_err is not None:
        rec.k = max(1, int(np.count_nonzero(rec.t[: rec.k] <= t_err + 0.5 * dt)))
    meta["incomplete"] = {"reason": why, "t_s": float(rec.t[rec.k - 1]), "error_t_s": t_err}
    traj = exc.trajectory = rec.trajectory(meta)  # type: ignore[attr-defined]
    return traj


def _rollout_meta(scenario: Scenario, system: RoverSystem, steer, steps, wall: float, settle_extra: float) -> dict:
    """The meta of :func:`simulate`'s trajectory (``steps`` None: a run that stopped early)."""
    meta = {
        "scenario": scenario.describe(),
        "vehicle": system.vehicle.name,
        "mass_kg": system.vehicle.mass,
        "steer_joints": list(system.vehicle.steer_joints),
        "steer_rad": steer.tolist(),
        "wheel_radius_m": system.radius.tolist(),
        "drive_v": system.drive_v.tolist(),
        "steps": steps,
        "wall_s": wall,
        "settle_extra_s": settle_extra,
        "real_time_factor": (scenario.duration_s + scenario.settle_s + settle_extra) / wall
        if wall > 0 and steps is not None
        else None,
    }
    if system.refresh_reasons.any():  # the implicit step's linearisations by reason (linearize.JacobianReuse)
        meta["linearizations"] = {r: int(n) for r, n in zip(REFRESH_REASONS, system.refresh_reasons) if n}
    return meta


def _finished(traj: Trajectory, system: RoverSystem, rec: Recorder, scenario: Scenario) -> Trajectory:
    """``traj`` with the soil grid and its snapshots of a deformable terrain."""
    meta = traj.meta
    if system.soil_memory is not None:  # the final soil grid of a deformable terrain
        traj.soil_grid = system.soil_memory.grid.to_arrays()
        meta["soil_grid_bytes"] = system.soil_memory.grid.allocated_bytes
    if rec.snapshots is not None:
        traj.soil_snapshots = rec.snapshots.to_arrays()
        meta["soil_snapshot_bytes"] = rec.snapshots.nbytes
        meta["soil_snapshot_interval_s"] = rec.snapshot_every * scenario.record_interval_s
    return traj


#: Rim distance [m] below which a run counts as not driven (no travel reduction, never stuck).
MIN_RIM_DISTANCE = 0.01
#: A driven run whose travel reduction is at least this is stuck (it made no headway).
STUCK_TRAVEL_REDUCTION = 1.0


def _travel(traj: Trajectory, forward: float) -> dict:
    """Travel-reduction ratio i = 1 - forward progress / rim distance (the rim distance
    r ∫|ω| dt of the drive joints, mean over wheels) and the ``stuck`` flag (i >= 1: no
    headway, e.g. sliding back with spinning wheels). Unlike the slip ratio it stays
    meaningful when the rover slides back faster than its rim moves (i > 1). None without
    the drive data in ``traj.meta`` or below MIN_RIM_DISTANCE of rim travel."""
    r, idx = traj.meta.get("wheel_radius_m"), traj.meta.get("drive_v")
    if not r or not idx or len(traj.t) < 2:
        return {"rim_distance_m": None, "travel_reduction": None, "stuck": None}
    om = np.abs(traj.v[:, idx])
    rim = float(np.mean(np.asarray(r) * np.trapezoid(om, traj.t, axis=0)))
    if rim < MIN_RIM_DISTANCE:
        return {"rim_distance_m": rim, "travel_reduction": None, "stuck": False}
    i = 1.0 - forward / rim
    return {"rim_distance_m": rim, "travel_reduction": i, "stuck": bool(i >= STUCK_TRAVEL_REDUCTION)}


def _wheel_forces(traj: Trajectory, pose, half, k: int) -> dict:
    """Mean over the last half of wheel k's soil force in the heading frame (x along the
    base's heading, y to its left, horizontal; z up): drawbar pull F_x, lateral F_y and the
    vertical load F_z [N]."""
    c, s = np.cos(pose[half, 2]), np.sin(pose[half, 2])
    F = traj.wrench[half, k, :3]
    return {
        "drawbar_pull_N_mean": float(np.mean(c * F[:, 0] + s * F[:, 1])),
        "lateral_force_N_mean": float(np.mean(-s * F[:, 0] + c * F[:, 1])),
        "normal_load_N_mean": float(np.mean(F[:, 2])),
    }


def summarize(traj: Trajectory) -> dict:
    """Start and end pose, progress, path length, turning radius, the travel-reduction
    ratio and ``stuck`` flag (:func:`_travel`), and per-wheel means over the last half
    (slip, slip angle, sinkage, drawbar pull, lateral force, normal load).

    Progress is counted from the first sample (t = 0, the start of driving after the
    settle phase), so a rover that settled into the ground reports only its own travel.
    ``turning_radius_m`` is the steady turning radius of :func:`rover_dyn.turning.turning_radius`
    (signed, + for a left turn; None when straight)."""
    pose = traj.base_pose_planar()
    half = traj.t >= traj.t[-1] / 2
    dxy = np.diff(pose[:, :2], axis=0)
    path = float(np.sum(np.hypot(dxy[:, 0], dxy[:, 1])))
    # a run too short for a steady part (fewer than 3 samples in it) has no turning radius
    steady = int(np.count_nonzero(steady_window(traj.t, STEADY_FRACTION))) if len(traj.t) else 0
    radius = turning_radius(traj.t, pose[:, 0], pose[:, 1], pose[:, 2]) if steady >= 3 else math.inf
    dx, dy = pose[-1, :2] - pose[0, :2]
    c, s = math.cos(pose[0, 2]), math.sin(pose[0, 2])
    return {
        "meta": traj.meta,
        "end_pose": {
            "t_s": float(traj.t[-1]),
            "x_m": float(pose[-1, 0]),
            "y_m": float(pose[-1, 1]),
            "yaw_deg": math.degrees(pose[-1, 2]),
        },
        "start_pose": {"x_m": float(pose[0, 0]), "y_m": float(pose[0, 1]), "yaw_deg": math.degrees(pose[0, 2])},
        # displacement since t = 0, along and across the start heading [m]
        "progress": {"forward_m": float(c * dx + s * dy), "lateral_m": float(-s * dx + c * dy)},
        "path_length_m": path,
        "turning_radius_m": radius if math.isfinite(radius) else None,
        **_travel(traj, c * dx + s * dy),
        "wheels": {
            w: {
                "slip_mean": float(traj.slip[half, i].mean()),
                "slip_angle_deg_mean": float(np.degrees(traj.slip_angle[half, i]).mean()),
                "sinkage_m_mean": float(traj.sinkage[half, i].mean()),
                **_wheel_forces(traj, pose, half, i),
            }
            for i, w in enumerate(traj.wheel_names)
        },
        "real_time_factor": traj.meta.get("real_time_factor"),
    }
