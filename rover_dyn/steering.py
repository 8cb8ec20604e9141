"""The seed's steering experiment (section V.C, Fig. 12) and the steering characteristics
of a rover across steering angle × speed (× soil × slope): all-wheel model vs bicycle model.

* :func:`steer_experiment` — one manoeuvre: each wheel at a constant spin rate ω and a
  constant steering angle for a given time; the all-wheel dynamics model
  (``rover_dyn.rollout.simulate``), the seed's bicycle model
  (:func:`rover_dyn.bicycle.simulate_linear`) and the single track with the contact law
  per axle (:func:`rover_dyn.bicycle.simulate_nonlinear`) on the same commands; a summary
  (final poses, steady-state radii from a circle fit, the distance between the paths,
  per-wheel slip / slip angle / sinkage) and the plots. ``rover-dyn steer``.
* :func:`steering_map` — the same over a grid; maps of the steady-state turning radius
  normalised by the kinematic radius, body slip angle, yaw rate and mean wheel slip for
  both models, the map of where the bicycle model's radius is wrong by more than a given
  percentage, understeer/oversteer from the all-wheel results and an effective stability
  factor fitted from them, beside the bicycle model's K_s (eq. 2). ``rover-dyn steering-map``.

Definitions used throughout:

* steady-state radius of a path: geometric least-squares circle through the CoM positions
  of the steady window (:func:`fit_circle`; the window is the last half of the run unless
  stated), signed positive for a left turn; ``inf`` if the heading changes by less than
  0.5° in the window (straight, e.g. crab steering);
* kinematic radius ρ_kin: the exact zero-slip radius of the single track
  (:func:`rover_dyn.bicycle.kinematic_turn`); L/δ is its small-angle form;
* body slip angle: atan2(v, u) of the base velocity in the base frame, steady-window mean;
* mean wheel slip: mean over wheels of |s| (eq. 3) in the steady window (signed slips of
  inner and outer wheels cancel, so the mean of s would hide them);
* effective stability factor K_eff: the slope of ρ/ρ_0 − 1 against v², fitted by least
  squares over the speeds of each steering angle (ρ_0 the fitted zero-speed radius),
  i.e. ρ = ρ_0 (1 + K_eff v²), the form of eq. (1); the low-speed ratio ρ_0/ρ_kin is
  reported beside it (on loose soil it, not K_eff v², dominates), and so is the K_s that
  eq. (1) would need to reproduce the all-wheel radius at the slowest speed swept;
* speed trend of a steering angle: understeer / oversteer if |K_eff| v_max² exceeds the
  tolerance over the speeds swept, else neutral;
* classification of a cell: understeer if ρ_all_wheel / ρ_kin > 1 + tol, oversteer if
  < 1 − tol, else neutral (tol = 2 %).

Wheel commands: ``equal`` (the seed: every wheel at one spin rate ω, both wheels of a
steered axle at the same δ) or ``kinematic`` (Ackermann angles and each wheel at its
rolling rate about the single track's instantaneous centre).

Where and why the models part (rover4, measured; see the tests for the tolerances):

* with equal commands the inner and outer wheels cannot all roll: the inner ones drive
  (s > 0), the outer ones brake (s < 0). Their differential drawbar pull is a yaw moment
  out of the turn (−10.3 N m at δ = 20°, ω = 0.4 rad/s on jfr2007) that the side forces
  must balance (+10.3 N m, :func:`yaw_moment_budget`), which needs slip angles: the
  all-wheel radius is 15–32 % larger than the kinematic one for δ = 5–30°, growing with
  the wheels' slip, independent of speed up to the drive limit (K_s v² < 1e-4 there);
* a first-order extension of the bicycle model with that moment,
  ρ = ρ_kin (1 + K_s v² + K_d), K_d = (K_xf + K_xr) t² (1/C_f + 1/C_r)/(4 L²)
  (:attr:`rover_dyn.bicycle.BicycleModel.differential_slip_factor`, K_d = 0.148 here),
  is within 0.4 % of the all-wheel radius at δ = 5° and −6.9 % at 20°;
* the bicycle model has no such moment (one wheel per axle) and gives the kinematic
  radius at the seed's speed whatever the soil; the single track with the contact law
  per axle (:func:`rover_dyn.bicycle.simulate_nonlinear`) stays within 0.6 % of it;
* with kinematic commands the conflict is gone and the all-wheel model agrees with the
  bicycle model on loose soil too (to 0.02 %).
* the low-speed *stiff-soil* limit reaches L/δ only with kinematic commands: with equal
  commands a stiff soil makes it worse (ρ/ρ_kin = 1.8 at δ = 10° on a soil with 1 mm
  sinkage), because the side force loses its bulldozing part (C = 235 N/rad instead of
  488) while the longitudinal stiffness stays large.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import bicycle as bic
from .errors import ParameterError, RoverDynError
from .fileio import write_text_atomic
from .soil import soil_preset, soil_preset_names

#: A heading change below this in the steady window counts as straight driving [rad].
STRAIGHT_YAW = math.radians(0.5)
#: A steady radius beyond this counts as straight driving (crab steering) [m].
STRAIGHT_RADIUS = 1e3
#: Tolerance of the understeer / oversteer classification (relative radius).
CLASSIFY_TOL = 0.02


# --------------------------------------------------------------------------------------
# Path analysis
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Circle:
    """Least-squares circle: centre (xc, yc) [m], radius [m] (signed: + left turn), rms
    residual [m], heading change over the fitted points [rad]."""

    xc: float
    yc: float
    radius: float
    rms: float
    yaw_change: float


def fit_circle(x, y, yaw=None) -> Circle:
    """Geometric least-squares circle through (x, y) [m] (Kåsa's algebraic fit as the start,
    then Gauss–Newton on the distances). The sign of the radius is the sign of the heading
    change (``yaw`` [rad]; if omitted, of the cross product of the chord directions).
    Returns radius ``inf`` when the heading changes by less than :data:`STRAIGHT_YAW`."""
    from scipy import optimize

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 3:
        raise ParameterError("points", x.size, ">= 3 points to fit a circle", "fit_circle")
    if yaw is not None:
        dyaw = float(yaw[-1] - yaw[0])
    else:
        h = np.unwrap(np.arctan2(np.diff(y), np.diff(x)))
        dyaw = float(h[-1] - h[0]) if h.size else 0.0
    if abs(dyaw) < STRAIGHT_YAW:
        return Circle(math.nan, math.nan, math.inf, math.nan, dyaw)
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x * x + y * y
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    xc0, yc0 = 0.5 * sol[0], 0.5 * sol[1]

    def resid(p):
        return np.hypot(x - p[0], y - p[1]) - p[2]

    r0 = float(np.mean(np.hypot(x - xc0, y - yc0)))
    res = optimize.least_squares(resid, [xc0, yc0, r0], method="lm", xtol=1e-14, ftol=1e-14)
    xc, yc, r = res.x
    return Circle(float(xc), float(yc), math.copysign(abs(float(r)), dyaw),
                  float(np.sqrt(np.mean(resid(res.x) ** 2))), dyaw)


def path_distance(x_a, y_a, x_b, y_b) -> float:
    """Distance [m] from the point (x_a, y_a) to the polyline (x_b, y_b) (nearest segment)."""
    px, py = np.asarray(x_b, float), np.asarray(y_b, float)
    ax, ay, bx, by = px[:-1], py[:-1], px[1:], py[1:]
    dx, dy = bx - ax, by - ay
    den = np.maximum(dx * dx + dy * dy, 1e-300)
    tt = np.clip(((x_a - ax) * dx + (y_a - ay) * dy) / den, 0.0, 1.0)
    return float(np.min(np.hypot(ax + tt * dx - x_a, ay + tt * dy - y_a)))


def yaw_moment_budget(traj, urdf="urdf/rover4.urdf", window=None) -> dict:
    """Mean yaw moment [N m] about the base origin of the soil forces on the wheels, split
    into the drawbar pulls (force along each wheel's heading), the side forces (across it)
    and the wheels' own moments M_z, over ``window`` (boolean mask of samples; default
    the last half). In a steady turn they sum to ~0: the differential drawbar pull of
    wheels at one spin rate turns the rover out of the turn, the side forces hold it in."""
    from .vehicle import load_vehicle

    veh = load_vehicle(urdf)
    pose = traj.base_pose_planar()
    st = _steady(traj.t, 0.5) if window is None else window
    names = list(traj.wheel_names)
    out = {"drawbar_pull_Nm": 0.0, "side_force_Nm": 0.0, "wheel_moments_Nm": 0.0, "per_wheel": {}}
    for w in veh.wheels:
        i = names.index(w.name)
        delta = traj.q[:, veh.joint_index_q(w.steer_joint)] if w.steer_joint else 0.0
        head = pose[:, 2] + delta
        hx, hy = np.cos(head), np.sin(head)
        F = traj.wrench[:, i, :3]
        rx, ry = traj.wheel_center[:, i, 0] - pose[:, 0], traj.wheel_center[:, i, 1] - pose[:, 1]
        f_long = F[:, 0] * hx + F[:, 1] * hy
        f_lat = -F[:, 0] * hy + F[:, 1] * hx
        m_long = rx * (f_long * hy) - ry * (f_long * hx)          # r × (f_long h)
        m_lat = rx * (f_lat * hx) - ry * (-f_lat * hy)            # r × (f_lat n), n = (−hy, hx)
        m_own = traj.wrench[:, i, 5]
        row = {"drawbar_pull_N": float(f_long[st].mean()), "side_force_N": float(f_lat[st].mean()),
               "yaw_moment_drawbar_Nm": float(m_long[st].mean()), "yaw_moment_side_Nm": float(m_lat[st].mean())}
        out["per_wheel"][w.name] = row
        out["drawbar_pull_Nm"] += row["yaw_moment_drawbar_Nm"]
        out["side_force_Nm"] += row["yaw_moment_side_Nm"]
        out["wheel_moments_Nm"] += float(m_own[st].mean())
    out["sum_Nm"] = out["drawbar_pull_Nm"] + out["side_force_Nm"] + out["wheel_moments_Nm"]
    return out


def _steady(t, frac=0.5):
    return t >= t[0] + (1.0 - frac) * (t[-1] - t[0])


def _radius_from_rates(speed, yaw_rate):
    yr = float(np.mean(yaw_rate))
    return math.inf if abs(yr) < 1e-12 else float(np.mean(speed)) / yr


# --------------------------------------------------------------------------------------
# Commands and validation
# --------------------------------------------------------------------------------------

COMMAND_MODES = ("equal", "kinematic")


def _check_soil(soil):
    if isinstance(soil, str):
        return soil_preset(soil)  # raises UnknownNameError listing the presets
    return soil


def check_commands(geometry: bic.BicycleGeometry, steer_deg, wheel_speed, pattern: str, duration=None,
                   context: str = "steer") -> None:
    """Raise :class:`ParameterError` for steering past the joint limits, a wheel speed <= 0
    or past the drive limit, an unknown pattern or a non-positive duration."""
    if pattern not in bic.STEER_PATTERNS:
        raise ParameterError("steer_pattern", pattern, " | ".join(bic.STEER_PATTERNS), context)
    lim = math.degrees(geometry.steer_limit)
    if not (isinstance(steer_deg, (int, float)) and math.isfinite(steer_deg) and abs(steer_deg) <= lim and abs(steer_deg) < 90):
        raise ParameterError("steer_deg", steer_deg, f"|steer_deg| <= {lim:.4g} deg (steering joint limit of "
                             f"{geometry.name}) and < 90", context)
    vmax = geometry.wheel_speed_limit
    if not (isinstance(wheel_speed, (int, float)) and math.isfinite(wheel_speed) and 0 < wheel_speed <= vmax):
        raise ParameterError("wheel_speed_rad_s", wheel_speed,
                             f"0 < omega <= {vmax:g} rad/s (forward driving, drive joint limit of {geometry.name})", context)
    if duration is not None and not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ParameterError("duration_s", duration, "> 0 [s]", context)


def _scenario(urdf, soil, steer_deg, pattern, wheel_speed, duration, dt, integrator, terrain, commands, geometry, settle_s,
              effects=None):
    from .rollout import Scenario

    if commands == "equal":
        steer, omega = steer_deg, wheel_speed
    elif commands == "kinematic":
        df, dr = bic.axle_steer(math.radians(steer_deg), pattern)
        st, om = bic.kinematic_wheel_commands(geometry, df, dr, geometry.wheel.radius * wheel_speed)
        if np.max(np.abs(om)) > geometry.wheel_speed_limit:
            raise ParameterError("wheel_speed_rad_s", wheel_speed,
                                 f"a speed whose fastest (outer) wheel stays within the drive limit {geometry.wheel_speed_limit:g} "
                                 f"rad/s with kinematic commands (it would need {np.max(np.abs(om)):.3g} rad/s)", "steer")
        if np.max(np.abs(st)) > geometry.steer_limit:
            raise ParameterError("steer_deg", steer_deg, f"an angle whose inner (Ackermann) wheel stays within "
                                 f"{math.degrees(geometry.steer_limit):.4g} deg", "steer")
        steer, omega = [float(v) for v in np.degrees(st)], [float(v) for v in om]
    else:
        raise ParameterError("commands", commands, " | ".join(COMMAND_MODES), "steer")
    return Scenario(urdf=urdf, soil=soil, steer_deg=steer, steer_pattern=pattern, wheel_speed_rad_s=omega,
                    duration_s=duration, dt=dt, integrator=integrator, terrain=terrain, settle_s=settle_s,
                    effects=effects)


# --------------------------------------------------------------------------------------
# The experiment
# --------------------------------------------------------------------------------------

@dataclass
class SteerResult:
    """All-wheel trajectory, the two single-track trajectories, the bicycle model and the summary."""

    all_wheel: object
    bicycle: bic.BicycleTrajectory
    single_track: bic.BicycleTrajectory | None
    model: bic.BicycleModel
    summary: dict


def _model_summary(t, x, y, yaw, speed, yaw_rate, body_slip, steady_frac):
    st = _steady(t, steady_frac)
    circ = fit_circle(x[st], y[st], yaw[st])
    r_rates = _radius_from_rates(speed[st], yaw_rate[st])
    if math.isfinite(circ.radius):
        radius, method = circ.radius, "circle fit"
    elif abs(r_rates) <= STRAIGHT_RADIUS:  # arc too short for a circle fit: speed / yaw rate
        radius, method = r_rates, "speed / yaw rate (arc < 0.5 deg)"
    else:
        radius, method = math.inf, "straight"
    return {"final": {"t_s": float(t[-1]), "x_m": float(x[-1]), "y_m": float(y[-1]),
                      "heading_deg": math.degrees(float(yaw[-1]))},
            "steady_radius_m": radius, "steady_radius_method": method, "circle_fit": {"xc_m": circ.xc, "yc_m": circ.yc, "rms_m": circ.rms,
                                                           "heading_change_deg": math.degrees(circ.yaw_change)},
            "radius_from_speed_over_yaw_rate_m": r_rates,
            "yaw_rate_deg_s": math.degrees(float(np.mean(yaw_rate[st]))),
            "body_slip_deg": math.degrees(float(np.mean(body_slip[st]))),
            "speed_m_s": float(np.mean(speed[st])),
            "path_length_m": float(np.sum(np.hypot(np.diff(x), np.diff(y))))}


def _all_wheel_series(traj):
    pose = traj.base_pose_planar()
    u, v = traj.v[:, 0], traj.v[:, 1]
    return pose[:, 0], pose[:, 1], pose[:, 2], np.hypot(u, v), traj.v[:, 5], np.arctan2(v, np.maximum(u, 1e-12))


def _bic_series(bt):
    return bt.x, bt.y, bt.yaw, np.hypot(bt.u, bt.v), bt.yaw_rate, np.arctan2(bt.v, bt.u)


def _rel(a, b):
    """(a − b)/b, inf-safe."""
    if math.isinf(a) and math.isinf(b):
        return 0.0
    if math.isinf(a) or math.isinf(b) or b == 0:
        return math.inf
    return (a - b) / b


def steer_experiment(soil="jfr2007", steer_deg: float = 20.0, wheel_speed_rad_s: float = 0.4, duration_s: float = 13.0,
                     steer_pattern: str = "front", urdf="urdf/rover4.urdf", dt: float = 1e-3,
                     integrator: str = "semi_implicit", terrain=None, commands: str = "equal",
                     single_track: bool = True, steady_fraction: float = 0.5, settle_s: float = 1.0,
                     effects=None) -> SteerResult:
    """The seed's experiment (V.C): constant ω and δ for ``duration_s``; all-wheel model vs
    bicycle model (and the single track with the contact law). ``commands``: "equal" (every
    wheel at ω and the pattern's δ, as in the seed) or "kinematic" (Ackermann angles and
    each wheel's rolling rate about the kinematic centre, CoM speed r ω). ``terrain``: the
    all-wheel model's terrain (e.g. "slope:8"); the bicycle models are flat-ground models
    and ignore it. ``effects``: the
    contact-law effects of both models (None: all on; see ``rover_dyn.terramechanics.EFFECTS``)."""
    from .rollout import simulate

    soil_params = _check_soil(soil)
    geometry = bic.geometry_from_vehicle(urdf)
    check_commands(geometry, steer_deg, wheel_speed_rad_s, steer_pattern, duration_s)
    if commands not in COMMAND_MODES:
        raise ParameterError("commands", commands, " | ".join(COMMAND_MODES), "steer")
    if not (0.0 < steady_fraction <= 1.0):
        raise ParameterError("steady_fraction", steady_fraction, "0 < fraction <= 1", "steer")
    model = bic.bicycle_model(geometry, soil_params, effects=effects)
    d_f, d_r = bic.axle_steer(math.radians(steer_deg), steer_pattern)
    wall0 = time.perf_counter()
    scen = _scenario(urdf, soil, steer_deg, steer_pattern, wheel_speed_rad_s, duration_s, dt, integrator, terrain,
                     commands, geometry, settle_s, effects)
    traj = simulate(scen)
    wall_all = time.perf_counter() - wall0
    sample_dt = float(np.median(np.diff(traj.t))) if traj.n_samples > 1 else 0.01
    bt = bic.simulate_linear(model, d_f, d_r, wheel_speed_rad_s, duration_s, sample_dt)
    nt = bic.simulate_nonlinear(model, d_f, d_r, wheel_speed_rad_s, duration_s, sample_dt) if single_track else None
    kin = bic.kinematic_turn(geometry, d_f, d_r)
    speed, _ = model.vehicle_speed(wheel_speed_rad_s, d_f, d_r)
    ss = model.steady_state(speed, d_f, d_r)

    t = traj.t
    s_all = _model_summary(t, *_all_wheel_series(traj), steady_fraction)
    s_bic = _model_summary(bt.t, *_bic_series(bt), steady_fraction)
    models = {"all_wheel": s_all, "bicycle": s_bic}
    if nt is not None:
        models["single_track_contact_law"] = _model_summary(nt.t, *_bic_series(nt), steady_fraction)
    st = _steady(t, steady_fraction)
    wheels = {w: {"slip_mean": float(traj.slip[st, i].mean()),
                  "slip_angle_deg_mean": math.degrees(float(traj.slip_angle[st, i].mean())),
                  "sinkage_m_mean": float(traj.sinkage[st, i].mean())}
              for i, w in enumerate(traj.wheel_names)}
    xa, ya = s_all["final"]["x_m"], s_all["final"]["y_m"]
    xb, yb = s_bic["final"]["x_m"], s_bic["final"]["y_m"]
    end_dist = math.hypot(xa - xb, ya - yb)
    lat_dist = path_distance(xa, ya, bt.x, bt.y)
    r_all, r_bic = s_all["steady_radius_m"], s_bic["steady_radius_m"]
    mean_abs_slip = float(np.mean(np.abs(traj.slip[st])))
    summary = {
        "command": {"soil": soil_params.name, "steer_deg": steer_deg, "steer_pattern": steer_pattern,
                    "wheel_speed_rad_s": wheel_speed_rad_s, "duration_s": duration_s, "commands": commands,
                    "effects": "all" if effects is None else effects,
                    "terrain": terrain, "urdf": str(urdf), "dt_s": dt, "integrator": integrator,
                    "steady_window": f"last {steady_fraction:.0%} of the run"},
        "models": models,
        "kinematic": {"radius_m": kin.radius, "small_angle_radius_L_over_delta_m": kin.small_angle_radius,
                      "body_slip_deg": math.degrees(kin.body_slip)},
        "bicycle_model": {**model.describe(), "speed_m_s": speed,
                          "differential_slip_radius_m": model.radius_equal_wheel_speeds(speed, d_f, d_r),
                          "eq1_radius_m": ss.radius, "eq1_as_printed_radius_m":
                              bic.turning_radius_eq1_as_printed(geometry.wheelbase, d_f - d_r, speed, model.stability_factor),
                          "steady_body_slip_deg": math.degrees(ss.body_slip)},
        "comparison": {
            "end_point_distance_m": end_dist,
            "end_distance_to_bicycle_path_m": lat_dist,
            "end_point_distance_over_path_length": end_dist / max(s_all["path_length_m"], 1e-12),
            "heading_difference_deg": s_all["final"]["heading_deg"] - s_bic["final"]["heading_deg"],
            "radius_all_wheel_over_bicycle": (r_all / r_bic) if math.isfinite(r_all) and math.isfinite(r_bic) else None,
            "radius_error_of_bicycle_pct": 100.0 * _rel(r_bic, r_all) if math.isfinite(r_all) else None,
            "radius_all_wheel_over_kinematic": (r_all / kin.radius) if math.isfinite(kin.radius) and math.isfinite(r_all) else None,
            "mean_abs_wheel_slip_all_wheel": mean_abs_slip,
            "radius_error_of_differential_slip_bicycle_pct": (
                100.0 * _rel(model.radius_equal_wheel_speeds(speed, d_f, d_r), r_all)
                if math.isfinite(r_all) and commands == "equal" else None),
        },
        "wheels_all_wheel": wheels,
        "yaw_moment_budget_all_wheel": yaw_moment_budget(traj, urdf, st),
        "wall_s": {"all_wheel": wall_all},
    }
    if nt is not None:
        sn = models["single_track_contact_law"]
        summary["comparison"]["end_point_distance_all_wheel_vs_single_track_m"] = math.hypot(
            xa - sn["final"]["x_m"], ya - sn["final"]["y_m"])
    summary["explanation"] = _explain(summary)
    return SteerResult(traj, bt, nt, model, summary)


def _explain(s: dict) -> str:
    c = s["comparison"]
    w = s["wheels_all_wheel"]
    slips = ", ".join(f"{k} {v['slip_mean']:+.3f}" for k, v in w.items())
    parts = [f"After {s['command']['duration_s']:g} s the all-wheel and bicycle end points are "
             f"{c['end_point_distance_m']:.3f} m apart ({100 * c['end_point_distance_over_path_length']:.1f} % of the path)."]
    if c.get("radius_error_of_bicycle_pct") is not None:
        parts.append(f"Steady radius: all-wheel {s['models']['all_wheel']['steady_radius_m']:.3f} m, bicycle "
                     f"{s['models']['bicycle']['steady_radius_m']:.3f} m (bicycle off by {c['radius_error_of_bicycle_pct']:+.1f} %).")
    ym = s.get("yaw_moment_budget_all_wheel", {})
    moment = (f" (yaw moment of the drawbar pulls {ym['drawbar_pull_Nm']:+.2f} N m, held by the side forces "
              f"{ym['side_force_Nm']:+.2f} N m and the wheel moments {ym['wheel_moments_Nm']:+.2f} N m)") if ym else ""
    if c.get("radius_error_of_differential_slip_bicycle_pct") is not None:
        parts.append(f"With the first-order differential-slip term K_d = "
                     f"{s['bicycle_model']['differential_slip_factor_K_d']:.3f} the bicycle radius is "
                     f"{s['bicycle_model']['differential_slip_radius_m']:.3f} m ({c['radius_error_of_differential_slip_bicycle_pct']:+.1f} %).")
    parts.append(f"The bicycle model lumps left and right wheels; with every wheel at one spin rate the inner and "
                 f"outer wheels of the all-wheel model must slip differently (steady mean slip: {slips}), and that "
                 f"differential drawbar pull is a yaw moment against the turn that no single track has{moment}; "
                 f"the side forces that balance it need slip angles, which widen the turn. "
                 f"K_s v^2 = {s['bicycle_model']['stability_factor_s2_per_m2'] * s['bicycle_model']['speed_m_s'] ** 2:.2e} "
                 f"at this speed, so eq. (1) gives the kinematic radius.")
    return " ".join(parts)


def write_steer_outputs(res: SteerResult, out) -> Path:
    """trajectory_all_wheel.csv (+ .npz), trajectory_bicycle.csv, trajectory_single_track.csv,
    summary.json, path_comparison.png, wheels_over_time.png in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res.all_wheel.save_csv(out / "trajectory_all_wheel.csv")
    res.all_wheel.save_npz(out / "trajectory_all_wheel.npz")
    res.bicycle.save_csv(out / "trajectory_bicycle.csv")
    if res.single_track is not None:
        res.single_track.save_csv(out / "trajectory_single_track.csv")
    _write_json(out / "summary.json", res.summary)
    plot_paths(res, out / "path_comparison.png")
    plot_wheels(res, out / "wheels_over_time.png")
    return out


def _write_json(path: Path, obj) -> None:
    def default(o):
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    def clean(o):
        if isinstance(o, float) and not math.isfinite(o):
            return "inf" if o > 0 else "-inf" if o < 0 else None
        if isinstance(o, dict):
            return {k: clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o

    write_text_atomic(path, json.dumps(clean(obj), indent=2, default=default))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_paths(res: SteerResult, path) -> None:
    """Fig. 12 of the seed: CoM paths of the all-wheel model and the bicycle model (plus the
    single track with the contact law, the wheel tracks and the kinematic circle), with
    time marks every 5 s and at the end."""
    plt = _plt()
    traj, bt, nt = res.all_wheel, res.bicycle, res.single_track
    s = res.summary
    pose = traj.base_pose_planar()
    fig, (ax, ax_d) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1.45, 1]})
    # right panel: distance between the CoM of the all-wheel model and each single track at equal times
    for other, style, label in ((bt, "C3--", "bicycle model"), (nt, "C2:", "single track, contact law")):
        if other is None:
            continue
        ox, oy = np.interp(traj.t, other.t, other.x), np.interp(traj.t, other.t, other.y)
        ax_d.plot(traj.t, 100 * np.hypot(pose[:, 0] - ox, pose[:, 1] - oy), style, lw=2, label=label)
    ax_d.set_xlabel("t [s]")
    ax_d.set_ylabel("distance to the all-wheel CoM [cm]")
    ax_d.set_title("where the paths part", fontsize=9)
    ax_d.grid(alpha=0.3)
    ax_d.legend(fontsize=8)
    for i, w in enumerate(traj.wheel_names):
        ax.plot(traj.wheel_center[:, i, 0], traj.wheel_center[:, i, 1], color="0.75", lw=0.7,
                label="all-wheel: wheel tracks" if i == 0 else None)
    ax.plot(pose[:, 0], pose[:, 1], "C0-", lw=2.2, label="all-wheel dynamics model")
    ax.plot(bt.x, bt.y, "C3--", lw=2, label=f"bicycle model (eqs. 1-2, K_s = {res.model.stability_factor:.2g} s²/m²)")
    if nt is not None:
        ax.plot(nt.x, nt.y, "C2:", lw=2, label="single track, contact law per axle")
    kin = s["kinematic"]["radius_m"]
    if isinstance(kin, float) and math.isfinite(kin) and abs(kin) < 50:
        turn = bic.kinematic_turn(res.model.geometry, *bic.axle_steer(math.radians(s["command"]["steer_deg"]), s["command"]["steer_pattern"]))
        x_c, y_c = turn.centre  # body frame at the start = world frame (start pose 0, 0, 0)
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(x_c + abs(kin) * np.cos(th), y_c + abs(kin) * np.sin(th), color="k", lw=0.6, alpha=0.35,
                label=f"kinematic circle, ρ = {abs(kin):.3f} m")
    t_end = traj.t[-1]
    marks = sorted(set(list(np.arange(5.0, t_end, 5.0)) + [t_end]))
    for tm in marks:
        k = int(np.argmin(np.abs(traj.t - tm)))
        kb = int(np.argmin(np.abs(bt.t - tm)))
        ax.plot(pose[k, 0], pose[k, 1], "o", color="C0", ms=5)
        ax.plot(bt.x[kb], bt.y[kb], "s", color="C3", ms=5)
        ax.annotate(f"{tm:.1f} s", (pose[k, 0], pose[k, 1]), textcoords="offset points", xytext=(6, -10), fontsize=8)
    c = s["comparison"]
    ax.set_title(f"{s['command']['soil']}, δ = {s['command']['steer_deg']:g}° ({s['command']['steer_pattern']}), "
                 f"ω = {s['command']['wheel_speed_rad_s']:g} rad/s\nend points {100 * c['end_point_distance_m']:.1f} cm apart; "
                 f"radius all-wheel {_fmt(s['models']['all_wheel']['steady_radius_m'])} m, bicycle {_fmt(s['models']['bicycle']['steady_radius_m'])} m",
                 fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    wc = traj.wheel_center[:, :, :2].reshape(-1, 2)
    lo = np.min([pose[:, :2].min(0), wc.min(0), [bt.x.min(), bt.y.min()]], axis=0)
    hi = np.max([pose[:, :2].max(0), wc.max(0), [bt.x.max(), bt.y.max()]], axis=0)
    pad = 0.05 * max(hi - lo) + 0.02
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _fmt(x):
    return f"{x:.3f}" if isinstance(x, float) and math.isfinite(x) else "∞"


def plot_wheels(res: SteerResult, path) -> None:
    """Per-wheel slip ratio, slip angle and sinkage over time (all-wheel, solid) with the
    single-track axles (dashed: contact-law single track; dotted: linear bicycle)."""
    plt = _plt()
    traj, bt, nt = res.all_wheel, res.bicycle, res.single_track
    fig, axs = plt.subplots(3, 1, figsize=(8, 8.5), sharex=True)
    for i, w in enumerate(traj.wheel_names):
        axs[0].plot(traj.t, traj.slip[:, i], color=f"C{i}", label=w)
        axs[1].plot(traj.t, np.degrees(traj.slip_angle[:, i]), color=f"C{i}")
        axs[2].plot(traj.t, 1e3 * traj.sinkage[:, i], color=f"C{i}")
    for j, name in enumerate(("front axle", "rear axle")):
        if nt is not None:
            axs[0].plot(nt.t, nt.slip[:, j], "k--" if j == 0 else "k-.", lw=1, label=f"single track {name}")
            axs[1].plot(nt.t, np.degrees(nt.slip_angle[:, j]), "k--" if j == 0 else "k-.", lw=1)
            axs[2].plot(nt.t, 1e3 * nt.sinkage[:, j], "k--" if j == 0 else "k-.", lw=1)
        axs[1].plot(bt.t, np.degrees(bt.slip_angle[:, j]), ":", color="0.4", lw=1.2, label=f"bicycle {name}" if j < 2 else None)
    # the single tracks start with the full steering angle as slip angle (v = 0 at t = 0):
    # scale the axes to the motion after the first half second
    late = traj.t > min(0.5, 0.1 * traj.t[-1])
    for a, data in ((axs[0], traj.slip[late]), (axs[1], np.degrees(traj.slip_angle[late]))):
        lo, hi = float(np.min(data)), float(np.max(data))
        if nt is not None:
            lt = nt.t > min(0.5, 0.1 * nt.t[-1])
            other = nt.slip[lt] if a is axs[0] else np.degrees(nt.slip_angle[lt])
            lo, hi = min(lo, float(other.min())), max(hi, float(other.max()))
        pad = 0.1 * (hi - lo) + 1e-3
        a.set_ylim(lo - pad, hi + pad)
    axs[0].set_ylabel("slip ratio s [-]")
    axs[1].set_ylabel("slip angle β [deg]")
    axs[2].set_ylabel("sinkage h [mm]")
    axs[2].set_xlabel("t [s]")
    axs[0].legend(fontsize=7, ncol=3)
    axs[1].legend(fontsize=7)
    for a in axs:
        a.grid(alpha=0.3)
    c = res.summary["command"]
    axs[0].set_title(f"wheels: {c['soil']}, δ = {c['steer_deg']:g}° ({c['steer_pattern']}), ω = {c['wheel_speed_rad_s']:g} rad/s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# Steering map
# --------------------------------------------------------------------------------------

MAP_QUANTITIES = ("radius_over_kinematic", "body_slip_deg", "yaw_rate_deg_s", "mean_abs_slip")


def _floats(text, name):
    try:
        vals = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ParameterError(name, text, "comma-separated numbers", "steering-map") from None
    if not vals:
        raise ParameterError(name, text, "at least one number", "steering-map")
    return vals


def steering_map(steer_deg=(5.0, 10.0, 20.0, 30.0), wheel_speeds=(0.2, 0.6, 2.0), soils=("jfr2007",), slopes_deg=(0.0,),
                 steer_pattern: str = "front", duration_s: float = 5.0, urdf="urdf/rover4.urdf", dt: float = 1e-3,
                 integrator: str = "semi_implicit", threshold_pct: float = 10.0, settle_s: float = 0.5,
                 commands: str = "equal", single_track: bool = True, effects=None, progress=None) -> dict:
    """Sweep δ × ω (× soil × slope); returns {"cells": [...], "fits": [...], ...} (see module doc).

    ``commands``: "equal" (every wheel at ω, the seed's experiment) or "kinematic" (Ackermann
    angles and rolling rates; with them the all-wheel model should agree with the bicycle
    model, which isolates the wheel-speed conflict as the cause of the difference).
    ``single_track``: also map the single track with the contact law per axle (third model,
    ~0.3 s per cell). ``effects``: contact-law effects of every model (None: all).
    Every cell is validated before any rollout: steering past the joint limits, ω <= 0 (a
    steady-state map needs forward motion) or past the drive limit, unknown soils raise.
    Slopes: the rover starts heading uphill on ``slope:<deg>``; the bicycle model is the
    flat-ground model (its loads are not changed by the slope), which is one of the things
    the difference map then shows.
    """
    from .rollout import simulate

    geometry = bic.geometry_from_vehicle(urdf)
    soils = list(soils)
    soil_params = [_check_soil(s) for s in soils]
    for d in steer_deg:
        for w in wheel_speeds:
            check_commands(geometry, d, w, steer_pattern, duration_s, "steering-map")
    for sl in slopes_deg:
        if not (math.isfinite(sl) and abs(sl) < 45):
            raise ParameterError("slope_deg", sl, "|slope| < 45 deg", "steering-map")
    if commands not in COMMAND_MODES:
        raise ParameterError("commands", commands, " | ".join(COMMAND_MODES), "steering-map")
    if not (math.isfinite(threshold_pct) and threshold_pct > 0):
        raise ParameterError("threshold_pct", threshold_pct, "> 0 [%]", "steering-map")
    cells, fits = [], []
    wall0 = time.perf_counter()
    for soil, sp in zip(soils, soil_params):
        model = bic.bicycle_model(geometry, sp, effects=effects)
        for slope in slopes_deg:
            terrain = None if slope == 0 else f"slope:{slope:g}"
            for d in steer_deg:
                d_f, d_r = bic.axle_steer(math.radians(d), steer_pattern)
                kin = bic.kinematic_turn(geometry, d_f, d_r)
                for w in wheel_speeds:
                    cell = {"soil": sp.name, "slope_deg": slope, "steer_deg": d, "wheel_speed_rad_s": w,
                            "kinematic_radius_m": kin.radius}
                    try:
                        scen = _scenario(urdf, soil, d, steer_pattern, w, duration_s, dt, integrator, terrain,
                                         commands, geometry, settle_s, effects)
                        traj = _simulate_with_retry(simulate, scen, cell)
                        x, y, yaw, speed, yr, beta = _all_wheel_series(traj)
                        st = _steady(traj.t, 0.5)
                        cell["all_wheel"] = _cell_values(x[st], y[st], yaw[st], speed[st], yr[st], beta[st], kin.radius,
                                                         float(np.mean(np.abs(traj.slip[st]))))
                        cell["all_wheel"]["wheel_slip_mean"] = traj.slip[st].mean(0).tolist()
                    except RoverDynError as exc:  # a diverged cell is reported, not fatal
                        cell["all_wheel"] = {"error": str(exc)}
                    bt = bic.simulate_linear(model, d_f, d_r, w, duration_s, 0.01)
                    x, y, yaw, speed, yr, beta = _bic_series(bt)
                    st = _steady(bt.t, 0.5)
                    cell["bicycle"] = _cell_values(x[st], y[st], yaw[st], speed[st], yr[st], beta[st], kin.radius,
                                                   abs(model.slip))
                    cell["bicycle"]["eq1_radius_m"] = model.steady_state(model.vehicle_speed(w, d_f, d_r)[0], d_f, d_r).radius
                    if commands == "equal":
                        rd = model.radius_equal_wheel_speeds(model.vehicle_speed(w, d_f, d_r)[0], d_f, d_r)
                        cell["bicycle"]["differential_slip_radius_m"] = rd
                        ra = cell["all_wheel"].get("radius_m")
                        if ra is not None and math.isfinite(ra) and math.isfinite(rd):
                            cell["differential_slip_bicycle_radius_error_pct"] = 100 * _rel(rd, ra)
                    if single_track:
                        nt = bic.simulate_nonlinear(model, d_f, d_r, w, duration_s, 0.02)
                        x, y, yaw, speed, yr, beta = _bic_series(nt)
                        st = _steady(nt.t, 0.5)
                        cell["single_track"] = _cell_values(x[st], y[st], yaw[st], speed[st], yr[st], beta[st], kin.radius,
                                                            float(np.mean(np.abs(nt.slip[st]))))
                    ra, rb = cell["all_wheel"].get("radius_m"), cell["bicycle"]["radius_m"]
                    if ra is not None:
                        err = _rel(rb, ra)
                        cell["bicycle_radius_error_pct"] = 100 * err if math.isfinite(err) else None
                        cell["bicycle_wrong"] = (cell["bicycle_radius_error_pct"] is None and not (math.isinf(ra) and math.isinf(rb))) or \
                            (cell["bicycle_radius_error_pct"] is not None and abs(cell["bicycle_radius_error_pct"]) > threshold_pct)
                        cell["character"] = _classify(cell["all_wheel"]["radius_over_kinematic"])
                    cells.append(cell)
                    if progress:
                        progress(cell)
            fits.extend(_fit_stability(cells, sp.name, slope, model, geometry))
    return {"steer_pattern": steer_pattern, "commands": commands, "effects": "all" if effects is None else effects,
            "models": ["all_wheel", "bicycle"] + (["single_track"] if single_track else []), "steer_deg": list(steer_deg), "wheel_speeds_rad_s": list(wheel_speeds),
            "soils": [s.name for s in soil_params], "slopes_deg": list(slopes_deg), "duration_s": duration_s,
            "dt_s": dt, "integrator": integrator, "threshold_pct": threshold_pct, "urdf": str(urdf),
            "cells": cells, "fits": fits, "wall_s": time.perf_counter() - wall0}


def _simulate_with_retry(simulate, scen, cell):
    """simulate(scen); on divergence, once more at the rollout's suggested dt (recorded in the cell)."""
    from .errors import DivergenceError

    try:
        return simulate(scen)
    except DivergenceError as exc:
        dt = getattr(exc, "suggested_dt", None) or scen.dt / 4
        dt = max(dt, 1e-5)
        cell["retried_dt_s"] = dt
        cell["first_error"] = str(exc)
        return simulate(scen.replace(dt=dt))


def _cell_values(x, y, yaw, speed, yaw_rate, beta, kin_radius, mean_abs_slip):
    r = _radius_from_rates(speed, yaw_rate)
    if abs(r) > STRAIGHT_RADIUS:
        r = math.inf
    norm = (r / kin_radius) if math.isfinite(kin_radius) and math.isfinite(r) else (1.0 if math.isinf(r) and math.isinf(kin_radius) else math.inf)
    return {"radius_m": r, "radius_over_kinematic": norm, "body_slip_deg": math.degrees(float(np.mean(beta))),
            "yaw_rate_deg_s": math.degrees(float(np.mean(yaw_rate))), "mean_abs_slip": mean_abs_slip,
            "speed_m_s": float(np.mean(speed))}


def _classify(ratio) -> str:
    if not (isinstance(ratio, float) and math.isfinite(ratio)):
        return "n/a"
    if ratio > 1 + CLASSIFY_TOL:
        return "understeer"
    if ratio < 1 - CLASSIFY_TOL:
        return "oversteer"
    return "neutral"


def _fit_stability(cells, soil_name, slope, model, geometry):
    """K_eff per steering angle: least squares of ρ = ρ_0 (1 + K_eff v²) on the speeds."""
    out = []
    mine = [c for c in cells if c["soil"] == soil_name and c["slope_deg"] == slope and "radius_m" in c["all_wheel"]]
    for d in sorted({c["steer_deg"] for c in mine}):
        rows = [c for c in mine if c["steer_deg"] == d and math.isfinite(c["all_wheel"]["radius_m"])]
        fit = {"soil": soil_name, "slope_deg": slope, "steer_deg": d,
               "bicycle_K_s_s2_per_m2": model.stability_factor}
        if len(rows) >= 2:
            v2 = np.array([c["all_wheel"]["speed_m_s"] ** 2 for c in rows])
            rho = np.array([abs(c["all_wheel"]["radius_m"]) for c in rows])
            A = np.column_stack([np.ones_like(v2), v2])
            (rho0, slope_v2), *_ = np.linalg.lstsq(A, rho, rcond=None)
            kin = abs(rows[0]["kinematic_radius_m"])
            fit.update({"rho0_m": float(rho0), "K_eff_s2_per_m2": float(slope_v2 / rho0),
                        "rho0_over_kinematic": float(rho0 / kin) if math.isfinite(kin) else None,
                        "speeds_m_s": np.sqrt(v2).tolist()})
            k = fit["K_eff_s2_per_m2"]
            # a trend counts only if it moves the radius by more than the tolerance over the speeds swept
            kv2 = k * float(v2.max())
            trend = "understeer" if kv2 > CLASSIFY_TOL else "oversteer" if kv2 < -CLASSIFY_TOL else "neutral"
            fit["speed_trend"] = trend
            # the K_s eq. (1) would need to reproduce the all-wheel radius at the slowest speed
            # swept (and that value would then be wrong at every other speed)
            slow = min(rows, key=lambda c: c["all_wheel"]["speed_m_s"])
            if math.isfinite(kin):
                fit["K_needed_at_slowest_speed_s2_per_m2"] = float(
                    (abs(slow["all_wheel"]["radius_m"]) / kin - 1.0) / slow["all_wheel"]["speed_m_s"] ** 2)
            fit["low_speed_character"] = _classify(fit["rho0_over_kinematic"]) if fit["rho0_over_kinematic"] else "n/a"
        out.append(fit)
    return out


def write_map_outputs(result: dict, out) -> Path:
    """steering_map.json, steering_map.csv, maps_<soil>_<slope>.png, difference_<soil>_<slope>.png."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _write_json(out / "steering_map.json", result)
    cols = ["soil", "slope_deg", "steer_deg", "wheel_speed_rad_s", "kinematic_radius_m"]
    qty = ["radius_m", *MAP_QUANTITIES, "speed_m_s"]
    models = result.get("models", ["all_wheel", "bicycle"])
    header = cols + [f"{m}_{q}" for m in models for q in qty] + \
        ["bicycle_radius_error_pct", "bicycle_wrong", "character"]
    lines = [",".join(header)]
    for c in result["cells"]:
        row = [c[k] for k in cols] + [c.get(m, {}).get(q) for m in models for q in qty] + \
            [c.get("bicycle_radius_error_pct"), c.get("bicycle_wrong"), c.get("character")]
        lines.append(",".join("" if v is None else (f"{v:.6g}" if isinstance(v, float) else str(v)) for v in row))
    (out / "steering_map.csv").write_text("\n".join(lines) + "\n")
    for soil in result["soils"]:
        for slope in result["slopes_deg"]:
            plot_maps(result, soil, slope, out / f"maps_{soil}_slope{slope:g}.png")
            plot_difference(result, soil, slope, out / f"difference_{soil}_slope{slope:g}.png")
    return out


def _grid(result, soil, slope, model, qty):
    ds, ws = result["steer_deg"], result["wheel_speeds_rad_s"]
    Z = np.full((len(ds), len(ws)), np.nan)
    for c in result["cells"]:
        if c["soil"] == soil and c["slope_deg"] == slope:
            val = c[model].get(qty) if isinstance(c.get(model), dict) else c.get(qty)
            if isinstance(val, (int, float)) and not isinstance(val, bool) and math.isfinite(val):
                Z[ds.index(c["steer_deg"]), ws.index(c["wheel_speed_rad_s"])] = val
    return Z


_LABELS = {"radius_over_kinematic": "ρ / ρ_kin [-]", "body_slip_deg": "body slip angle [deg]",
           "yaw_rate_deg_s": "yaw rate [deg/s]", "mean_abs_slip": "mean |wheel slip| [-]"}


def _heat(ax, fig, Z, result, title, cmap="viridis", vmin=None, vmax=None, fmt="{:.3g}"):
    ds, ws = result["steer_deg"], result["wheel_speeds_rad_s"]
    im = ax.imshow(Z, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
    ax.set_xticks(range(len(ws)), [f"{w:g}" for w in ws])
    ax.set_yticks(range(len(ds)), [f"{d:g}" for d in ds])
    ax.set_xlabel("wheel speed ω [rad/s]")
    ax.set_ylabel("steering angle δ [deg]")
    ax.set_title(title, fontsize=9)
    for i in range(Z.shape[0]):
        for j in range(Z.shape[1]):
            if np.isfinite(Z[i, j]):
                ax.text(j, i, fmt.format(Z[i, j]), ha="center", va="center", fontsize=9, color="w",
                        path_effects=_outline())
    fig.colorbar(im, ax=ax, shrink=0.85)


def _outline():
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=1.5, foreground="k")]


def plot_maps(result, soil, slope, path) -> None:
    """Heat maps: one row per model (all-wheel, bicycle, single track), columns the four map
    quantities (shared colour scale per column)."""
    plt = _plt()
    models = result.get("models", ["all_wheel", "bicycle"])
    names = {"all_wheel": "all-wheel", "bicycle": "bicycle", "single_track": "single track (contact law)"}
    fig, axs = plt.subplots(len(models), 4, figsize=(18, 3.75 * len(models)), squeeze=False)
    for j, q in enumerate(MAP_QUANTITIES):
        Zs = [_grid(result, soil, slope, m, q) for m in models]
        both = np.concatenate([Z[np.isfinite(Z)] for Z in Zs])
        vmin, vmax = (float(both.min()), float(both.max())) if both.size else (None, None)
        for i, (m, Z) in enumerate(zip(models, Zs)):
            _heat(axs[i, j], fig, Z, result, f"{names[m]}: {_LABELS[q]}", vmin=vmin, vmax=vmax)
    fig.suptitle(f"steering characteristics, {soil}, slope {slope:g}°, pattern {result['steer_pattern']}, "
                 f"{result.get('commands', 'equal')} wheel commands "
                 f"(steady state over the last half of {result['duration_s']:g} s)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_difference(result, soil, slope, path) -> None:
    """Bicycle radius error (ρ_bicycle − ρ_all-wheel)/ρ_all-wheel [%] with the cells beyond
    the threshold outlined; the same for the bicycle model with the differential-slip term
    K_d (when the wheel commands are equal); the all-wheel classification ρ/ρ_kin."""
    plt = _plt()
    from matplotlib.patches import Rectangle

    panels = [("bicycle_radius_error_pct", "bicycle (eqs. 1-2)")]
    Zd = _grid(result, soil, slope, None, "differential_slip_bicycle_radius_error_pct")
    if np.isfinite(Zd).any():
        panels.append(("differential_slip_bicycle_radius_error_pct", "bicycle + differential slip K_d"))
    ratio = _grid(result, soil, slope, "all_wheel", "radius_over_kinematic")
    thr = result["threshold_pct"]
    fig, axs = plt.subplots(1, len(panels) + 1, figsize=(6 * (len(panels) + 1), 4.8))
    Zs = [_grid(result, soil, slope, None, key) for key, _ in panels]
    allz = np.concatenate([Z[np.isfinite(Z)] for Z in Zs])
    lim = float(np.max(np.abs(allz))) if allz.size else 1.0
    for ax, Z, (_, name) in zip(axs, Zs, panels):
        _heat(ax, fig, Z, result, f"{name}: radius error [%]\n(outlined: |error| > {thr:g} %)", cmap="RdBu_r",
              vmin=-lim, vmax=lim, fmt="{:+.1f}")
        for i in range(Z.shape[0]):
            for j in range(Z.shape[1]):
                if np.isfinite(Z[i, j]) and abs(Z[i, j]) > thr:
                    ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, lw=2.5, ec="k"))
    _heat(axs[-1], fig, ratio, result, "all-wheel ρ/ρ_kin\n(>1: understeer, <1: oversteer)", cmap="coolwarm",
          vmin=min(0.8, float(np.nanmin(ratio)) if np.isfinite(ratio).any() else 0.8),
          vmax=max(1.2, float(np.nanmax(ratio)) if np.isfinite(ratio).any() else 1.2))
    fits = [f for f in result["fits"] if f["soil"] == soil and f["slope_deg"] == slope and "K_eff_s2_per_m2" in f]
    if fits:
        txt = "; ".join(f"δ={f['steer_deg']:g}°: K_eff={f['K_eff_s2_per_m2']:.3g}" for f in fits)
        fig.text(0.5, 0.01, f"fitted from the all-wheel radii, ρ = ρ_0 (1 + K_eff v²) [s²/m²]: {txt}  |  "
                 f"bicycle K_s (eq. 2) = {fits[0]['bicycle_K_s_s2_per_m2']:.3g} s²/m²", ha="center", fontsize=8)
    fig.suptitle(f"where the bicycle model is wrong: {soil}, slope {slope:g}°, pattern {result['steer_pattern']}, "
                 f"{result.get('commands', 'equal')} wheel commands", fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------

def register_cli(subparsers) -> None:
    p = subparsers.add_parser("steer", help="seed's steering experiment: all-wheel vs bicycle model (Fig. 12)",
                              description="Each wheel at a constant spin rate and steering angle; writes "
                                          "trajectory_all_wheel.csv, trajectory_bicycle.csv, plots and summary.json.")
    p.add_argument("--soil", default="jfr2007", help=f"soil preset (default jfr2007; one of {', '.join(soil_preset_names())})")
    p.add_argument("--steer-deg", type=float, default=20.0, help="steering angle δ [deg] (default 20)")
    p.add_argument("--steer-pattern", default="front", choices=bic.STEER_PATTERNS,
                   help="front | opposite (4WS, rear −δ) | all (crab)")
    p.add_argument("--wheel-speed-rad-s", type=float, default=0.4, help="wheel spin rate ω [rad/s] (default 0.4)")
    p.add_argument("--duration-s", type=float, default=13.0, help="manoeuvre time [s] (default 13)")
    p.add_argument("--commands", default="equal", choices=COMMAND_MODES,
                   help="equal: every wheel at ω (seed); kinematic: Ackermann angles and rolling rates")
    p.add_argument("--terrain", default=None, help="flat (default) or slope:<deg>[:<uphill_yaw_deg>]")
    p.add_argument("--effects", default=None, help="comma-separated contact-law effects for both models (default: all)")
    p.add_argument("--urdf", default="urdf/rover4.urdf")
    p.add_argument("--dt", type=float, default=1e-3, help="all-wheel time step [s] (default 1e-3)")
    p.add_argument("--integrator", default="semi_implicit", help="rollout integrator (default semi_implicit)")
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=_run_steer)

    m = subparsers.add_parser("steering-map", help="steering characteristics over δ × ω (× soil × slope), both models",
                              description="Maps of ρ/ρ_kin, body slip, yaw rate, mean wheel slip for the all-wheel and "
                                          "bicycle models, the difference map and fitted stability factors.")
    m.add_argument("--steer-deg", default="5,10,20,30", help="comma-separated steering angles [deg]")
    m.add_argument("--wheel-speeds-rad-s", default="0.2,0.6,2.0", help="comma-separated wheel speeds ω > 0 [rad/s]")
    m.add_argument("--soils", default="jfr2007", help="comma-separated soil presets")
    m.add_argument("--slopes-deg", default="0", help="comma-separated slopes [deg] (uphill start)")
    m.add_argument("--steer-pattern", default="front", choices=bic.STEER_PATTERNS)
    m.add_argument("--duration-s", type=float, default=5.0, help="time per cell [s] (steady window: last half)")
    m.add_argument("--commands", default="equal", choices=COMMAND_MODES,
                   help="equal: every wheel at ω (seed); kinematic: Ackermann angles and rolling rates")
    m.add_argument("--effects", default=None, help="comma-separated contact-law effects (default: all)")
    m.add_argument("--no-single-track", action="store_true", help="map only the all-wheel and bicycle models")
    m.add_argument("--threshold-pct", type=float, default=10.0, help="bicycle radius error flagged above this [%%]")
    m.add_argument("--urdf", default="urdf/rover4.urdf")
    m.add_argument("--dt", type=float, default=1e-3, help="all-wheel time step [s] (default 1e-3; a diverged cell is "
                   "retried once at the rollout's suggested dt)")
    m.add_argument("--integrator", default="semi_implicit")
    m.add_argument("--out", required=True, help="output directory")
    m.set_defaults(func=_run_map)


def _run_steer(args) -> int:
    res = steer_experiment(soil=args.soil, steer_deg=args.steer_deg, wheel_speed_rad_s=args.wheel_speed_rad_s,
                           duration_s=args.duration_s, steer_pattern=args.steer_pattern, urdf=args.urdf, dt=args.dt,
                           integrator=args.integrator, terrain=args.terrain, commands=args.commands,
                           effects=args.effects)
    out = write_steer_outputs(res, args.out)
    s = res.summary
    print(f"steer: all-wheel radius {_fmt(s['models']['all_wheel']['steady_radius_m'])} m, bicycle "
          f"{_fmt(s['models']['bicycle']['steady_radius_m'])} m, kinematic {_fmt(s['kinematic']['radius_m'])} m; "
          f"end points {s['comparison']['end_point_distance_m']:.3f} m apart; K_s = "
          f"{s['bicycle_model']['stability_factor_s2_per_m2']:.3g} s^2/m^2; wrote {out}")
    return 0


def _run_map(args) -> int:
    soils = [s.strip() for s in args.soils.split(",") if s.strip()]
    res = steering_map(steer_deg=_floats(args.steer_deg, "steer_deg"),
                       wheel_speeds=_floats(args.wheel_speeds_rad_s, "wheel_speeds_rad_s"), soils=soils,
                       slopes_deg=_floats(args.slopes_deg, "slopes_deg"), steer_pattern=args.steer_pattern,
                       duration_s=args.duration_s, urdf=args.urdf, dt=args.dt, integrator=args.integrator,
                       threshold_pct=args.threshold_pct, commands=args.commands, effects=args.effects,
                       single_track=not args.no_single_track,
                       progress=lambda c: print(f"  {c['soil']} slope {c['slope_deg']:g} δ {c['steer_deg']:g}° ω "
                                                f"{c['wheel_speed_rad_s']:g}: ρ/ρ_kin all-wheel "
                                                f"{c['all_wheel'].get('radius_over_kinematic', float('nan')):.3f}, bicycle "
                                                f"{c['bicycle']['radius_over_kinematic']:.3f}", flush=True))
    out = write_map_outputs(res, args.out)
    n_wrong = sum(1 for c in res["cells"] if c.get("bicycle_wrong"))
    print(f"steering-map: {len(res['cells'])} cells in {res['wall_s']:.1f} s; bicycle radius off by more than "
          f"{res['threshold_pct']:g} % in {n_wrong}; wrote {out}")
    for f in res["fits"]:
        if "K_eff_s2_per_m2" in f:
            print(f"  {f['soil']} slope {f['slope_deg']:g} δ {f['steer_deg']:g}°: ρ_0/ρ_kin {f['rho0_over_kinematic']:.3f} "
                  f"({f['low_speed_character']}), K_eff {f['K_eff_s2_per_m2']:.3g} s^2/m^2 ({f['speed_trend']}), "
                  f"bicycle K_s {f['bicycle_K_s_s2_per_m2']:.3g}; eq. (1) would need K_s = "
                  f"{f.get('K_needed_at_slowest_speed_s2_per_m2', float('nan')):.3g} at the slowest speed")
    return 0
