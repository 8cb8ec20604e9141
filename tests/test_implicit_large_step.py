"""The implicit integrator's large step (50 ms) against a fine reference: the end pose of the
seed's manoeuvre within 1 cm (the large-step target; its contact Jacobians are finite
differences of the contact law on a coarser quadrature, rover_dyn.linearize, and the
linearisation is kept over steps by the default rule, linearize.JacobianReuse; the quick
test also checks the step that re-linearises every step)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_dyn.rollout import Scenario, simulate


def _end_pose(scenario):
    return simulate(scenario).base_pose_planar()[-1]


def _check(base, ref_dt, reuse=(True,)):
    ref = _end_pose(base.replace(dt=ref_dt))
    for dt in (0.05, 0.075):
        for r in reuse:
            coarse = _end_pose(base.replace(dt=dt, integrator="implicit", jacobian_reuse=r))
            assert np.hypot(*(coarse[:2] - ref[:2])) < 0.01, (dt, r)  # [m]
            assert abs(coarse[2] - ref[2]) < math.radians(0.5), (dt, r)


def test_implicit_50ms_matches_a_fine_reference_quickly():
    """4 s of the seed's manoeuvre at 50 and 75 ms against the semi-implicit step at 0.25 ms,
    with the linearisation kept (the default) and renewed at every step."""
    _check(Scenario(steer_deg=15.0, duration_s=4.0, settle_s=1.0), 2.5e-4, reuse=(True, False))


@pytest.mark.slow
def test_implicit_50ms_on_the_seed_manoeuvre_against_0p1ms():
    """The seed's 13 s manoeuvre against 0.1 ms (measured: 2.34 mm at 50 ms, 3.37 mm at 75 ms;
    every step re-linearised: 2.34 / 3.36 mm)."""
    _check(Scenario(steer_deg=15.0, duration_s=13.0, settle_s=1.0), 1e-4)


# ------------------------------------------------- braking to rest against a load (fuzz runs)


def _planar_gap(scenario, dt, ref_dt=1e-3):
    """|end position, implicit at dt − semi-implicit at ref_dt| [m] and the heading gap [rad]."""
    end = _end_pose(scenario.replace(dt=dt, integrator="implicit"))
    ref = _end_pose(scenario.replace(dt=ref_dt, integrator="semi_implicit"))
    return float(np.hypot(*(end[:2] - ref[:2]))), abs(float(end[2] - ref[2]))


def _braking(scenario, t_brake):
    """(distance covered from t_brake to the end [m], end heading [rad])."""
    tr = simulate(scenario.replace(record_dt=0.01))
    pose = tr.base_pose_planar()
    i = int(np.argmin(np.abs(tr.t - (tr.t[0] + t_brake))))
    return float(np.hypot(*(pose[-1, :2] - pose[i, :2]))), float(pose[-1, 2])


def test_implicit_brakes_to_rest_against_a_tow_load_at_10ms():
    """The wheels commanded from 1 rad/s to 0 in 10 ms with a 39.5 N tow holding the rover
    against them: the wheels spun against their travel and the slip velocity chattered
    between +30 and −40 mm/s until the monitor stopped the run at t = 1.34 s (the chords to
    zero velocity keep the slip's sign there: linearize._soil_jacobians' slip chords). Now
    the braking (from the command at 1.2 s to rest) covers within 1 mm of the semi-implicit
    step at 1 ms, heading within 0.5° (measured 0.44 mm; 0.56 mm with the rolling resistance
    faded over 20 mm/s, before 2026-12-15). The end pose itself also carries the 10 ms step's
    error in the wheels' spin-up from 0 to 1 rad/s at 0.4 s, which this test is not about:
    0.28 mm when it was written, 0.68 mm before the fade narrowed to 2 mm/s, 1.13 mm after
    (against 0.25 ms: 1.5 and 1.8 mm)."""
    from rover_dyn.control import Profile

    wheel = Profile(([0, 0.4, 0.41, 1.2, 1.21, 2], [0, 0, 1, 1, 0, 0]))
    base = Scenario(soil="Ding2011_planetary_simulant", wheel_speed_rad_s=wheel, tow_load_N=39.5, duration_s=2.0)
    d_imp, yaw_imp = _braking(base.replace(dt=0.01, integrator="implicit"), 1.2)
    d_ref, yaw_ref = _braking(base.replace(dt=1e-3, integrator="semi_implicit"), 1.2)
    assert d_imp > 1e-3  # it does brake from ~49 mm/s: a few mm
    gap, dyaw = abs(d_imp - d_ref), abs(yaw_imp - yaw_ref)
    assert gap < 1e-3 and dyaw < math.radians(0.5), (gap, dyaw)


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_implicit_holds_a_creeping_wheel_against_a_load_on_a_slope(dt):
    """rocker_bogie6 on a 25° slope, facing downhill, steer −45° opposite, a 33.8 N tow, the
    wheels commanded from 2 rad/s to 0: the rear-right wheel creeps at 2 mm/s held by its
    static patch, whose force fades over a few mm/s; without that fade in the Jacobian its
    drive and steer chattered (stopped at t = 1.9 s at 1 ms, 2.1 s at 10 ms). Now within
    1 mm and 0.5° of the semi-implicit step at 1 ms (measured 0.05 mm, 0.03° at 1 ms; 0.75 mm,
    0.12° at 10 ms)."""
    from rover_dyn.control import Profile

    base = Scenario(
        urdf="rocker_bogie6",
        soil="JSC-1A",
        terrain="slope:25:180",
        steer_deg=-45.0,
        steer_pattern="opposite",
        wheel_speed_rad_s=Profile(([0, 1.5, 1.501, 3], [2, 2, 0, 0])),
        tow_load_N=33.8,
        duration_s=3.0,
    )
    gap, dyaw = _planar_gap(base, dt)
    assert gap < 1e-3 and dyaw < math.radians(0.5), (gap, dyaw)


def test_implicit_drives_up_a_loose_slope_from_rest_at_5ms():
    """rover4 on a 5° Apollo_regolith_loose uphill, all wheels steered −7°, 1 rad/s from rest
    without a settle phase, an 8.7 N push from behind: the wheels spin (r ω = 84 mm/s) while
    the centres creep at 9 mm/s, where the bulldozing force's smooth sign (β_b = 2°) makes
    F_y saturate within |v_y| ~ 0.3 mm/s. With the tangent v_y column the step swung v_y
    between +1.0 and −1.7 mm/s and the monitor stopped the run at t = 0.145 s (the v_y chord
    was left out below 2 v_eps: linearize._soil_jacobians). Now within 0.5 mm and 0.5° of
    the semi-implicit step at 0.25 ms (measured 0.06 mm for 3.4 mm of travel)."""
    base = Scenario(
        soil="Apollo_regolith_loose",
        terrain="slope:5:0",
        steer_deg=-6.95,
        steer_pattern="all",
        wheel_speed_rad_s=1.0,
        tow_load_N=-8.71,
        duration_s=0.5,
        settle_s=0.0,
    )
    gap, dyaw = _planar_gap(base, 5e-3, ref_dt=2.5e-4)
    assert gap < 5e-4 and dyaw < math.radians(0.5), (gap, dyaw)


def test_implicit_creeps_down_a_slope_on_dense_regolith_at_10ms():
    """rocker_bogie6 on a 10° Apollo_regolith_dense slope (descent azimuth 192°: a cross
    component), every wheel steered straight, creeping at 10 mm/s of rim speed after a 0.5 s
    settle: the centres at v_x = 10 mm/s sit in the bulldozing force's kink in v_y
    (|v_y| ~ 0.35 mm/s); with the tangent column v_y swung between +0.8 and −0.65 mm/s
    (F_y ∓35 N) and the monitor stopped the run at t = 0.39 s (3 of 36 neighbouring
    scenarios, azimuth 180-225°, 3-27 mm/s, 5 and 10 ms, chattered; none with the chord).
    Now within 1 mm and 0.5° of the semi-implicit step at 1 ms (measured 0.08 mm for 4.7 mm
    of travel)."""
    base = Scenario(
        urdf="rocker_bogie6",
        soil="Apollo_regolith_dense",
        terrain="slope:10:192",
        steer_pattern="all",
        wheel_speed_rad_s=0.1111,
        duration_s=0.6,
        settle_s=0.5,
    )
    gap, dyaw = _planar_gap(base, 1e-2)
    assert gap < 1e-3 and dyaw < math.radians(0.5), (gap, dyaw)


@pytest.mark.parametrize("steer", [-8.0, 8.0])
def test_implicit_settles_on_a_cross_slope_at_5ms(steer):
    """rover4 placed on a 25° Ding2011_planetary_simulant cross slope, every wheel steered
    ±8°, the wheels held at rest: while it settles the wheels slide sideways at ~5 mm/s with
    v_x and r ω below 2 mm/s, where F_x is a friction on the slip velocity u = v_x − r ω
    saturating within |u| ~ 1 mm/s (+37 to −11 N over u = −1 to +1 mm/s). No column of the
    soil Jacobian had that slope across u = 0 (the chords to zero velocity stay inside their
    2 v_eps zone, the window secants span ±5 mm/s, the slip chords were for a wheel spinning
    against its travel only): u swung between −1.2 and +1.4 mm/s on the front wheels and the
    monitor stopped the settle phase at t = −0.855 s (2 of 54 neighbours: 3 soils x 15-25°
    x steer −8/0/8° x all/front at 5 ms; 8 of 162 at 2.5 / 10 / 50 ms). A creeping wheel now takes the slip
    chords too (linearize._soil_jacobians). Within 1 mm and 0.5° of the semi-implicit step at
    1 ms."""
    base = Scenario(
        soil="Ding2011_planetary_simulant",
        terrain="slope:25:90",
        steer_deg=steer,
        steer_pattern="all",
        wheel_speed_rad_s=0.0,
        duration_s=0.1,
        settle_s=1.0,
    )
    gap, dyaw = _planar_gap(base, 5e-3)
    assert gap < 1e-3 and dyaw < math.radians(0.5), (gap, dyaw)
