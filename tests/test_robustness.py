"""Robustness of the rollouts (reliability issue): every scenario of the matrix vehicles x
soils x terrains x wheel speeds finishes, or stops for a physical, documented reason
(:data:`rover_dyn.divergence.PHYSICAL_REASONS`: buried, cannot hold the slope, tipped
over); none diverges numerically and none returns a wrong answer silently.

The full matrix (3 vehicles x 13 soils x 17 terrains x 4 wheel speeds) is marked slow
(``make test-slow``); a subset covering each vehicle, heading and speed runs by default.
Measured (``pytest -m slow tests/test_robustness.py`` in two shards, ``-k "rover4 or
centauro"`` and ``-k rocker_bogie6``, 37 and 45 min on a shared 2-core Xeon, 2026-12-15):
every matrix cell and 60 s rest cell passes (2733; KNOWN_FAILURES is empty); 36 rest cells
are skipped because simulate refuses them as buried (Centauro on the soils that cannot
carry it).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_dyn.divergence import PHYSICAL_REASONS, PhysicalLimitError
from rover_dyn.errors import DivergenceError
from rover_dyn.rollout import Scenario, build_system, initial_state, run, simulate
from rover_dyn.soil import soil_preset_names
from rover_dyn.terramechanics import quasi_static_sinkage, wheel_forces_array
from rover_dyn.vehicle import load_centauro

VEHICLES = ("rover4", "rocker_bogie6", "centauro")
TERRAINS = ("flat",) + tuple(f"slope:{a}:{h}" for a in (10, 20, 30, 40) for h in (0, 45, 90, 180))
SPEEDS = (0.0, 0.4, 2.0, 5.0)
#: Cells of the default suite: each vehicle, several soils, every heading and speed.
SUBSET = [
    ("rover4", "jfr2007", "slope:20:90", 0.4),
    ("rover4", "Apollo_regolith_loose", "slope:40:0", 2.0),
    ("rover4", "GRC-1", "slope:30:45", 5.0),
    ("rocker_bogie6", "jfr2007", "flat", 5.0),
    ("rocker_bogie6", "GRC-1", "slope:20:45", 2.0),
    ("rocker_bogie6", "KLS-1", "slope:40:180", 0.4),
    # wheels spinning at s = 1 while the rover holds the slope (v_x ~ 0)
    ("rover4", "JSC-1A", "slope:20:0", 2.0),
    # without the rear contact these cells failed while the rolling resistance did not need
    # the centre to advance (terramechanics.slip): wheels spinning in place pushed the rover
    # backwards; locked wheels at rest on the slopes chattered at the step frequency
    ("rover4", "Apollo_regolith_loose", "flat", 2.0),
    ("rover4", "JSC-1A", "slope:40:0", 0.0),
    ("rocker_bogie6", "Ding2011_planetary_simulant", "slope:30:0", 0.0),
    ("rover4", "Apollo_regolith_loose", "flat", 0.4),
    # locked wheels at rest on 40° slopes of a phi = 50° soil: the spin chattered on the
    # standstill blend's ramp at dt = 1 ms before the soil Jacobians' window secants
    ("rover4", "Apollo_regolith_dense", "slope:40:0", 0.0),
    ("rocker_bogie6", "Apollo_regolith_dense", "slope:40:180", 0.0),
    ("centauro", "Ding2011_planetary_simulant", "flat", 2.0),  # sinks to 0.54 r: buried
    ("centauro", "cmu-sand", "flat", 2.0),
    ("centauro", "cmu-sand", "slope:10:90", 0.0),  # tips over (test below)
    ("centauro", "jfr2007", "flat", 0.4),  # sinks beyond r/2: refused as buried
]
_CENTAURO = []


def _vehicle(name):
    if name != "centauro":
        return name
    if not _CENTAURO:
        _CENTAURO.append(load_centauro())
    return _CENTAURO[0]


def _cell(vehicle, soil, terrain, speed, duration=1.0):
    """Run one cell; returns the trajectory, or the PhysicalLimitError it stopped with. A
    numerical divergence (any other DivergenceError) fails the test."""
    sc = Scenario(
        urdf=_vehicle(vehicle),
        soil=soil,
        terrain=None if terrain == "flat" else terrain,
        wheel_speed_rad_s=speed,
        duration_s=duration,
        settle_s=0.5,
        record_dt=0.05,
    )
    try:
        return simulate(sc)
    except PhysicalLimitError as err:
        assert err.reason in PHYSICAL_REASONS and err.suggested_dt is None
        return err


def _immobilised(vehicle, soil, tr) -> bool:
    """True when every wheel, at the load it carries at the end of the run, has a negative
    single-wheel drawbar pull at every slip in [0, 1] (the contact law of the rollout, beta = 0,
    quasi-static sinkage): the soil cannot propel it, a bogged rover."""
    model = build_system(Scenario(urdf=_vehicle(vehicle), soil=soil))[0].contact
    s = np.linspace(0.0, 1.0, 21)
    for fz in tr.wrench[-1, :, 2]:
        w = np.full(s.shape, float(fz))
        h = quasi_static_sinkage(model, w, s, np.zeros_like(s))
        if wheel_forces_array(model, s, 0.0, h)[:, 0].max() > 0.0:
            return False
    return True


def _check_cell(vehicle, soil, terrain, speed):
    out = _cell(vehicle, soil, terrain, speed)
    if isinstance(out, PhysicalLimitError):
        return out.reason
    tr = out
    assert np.isfinite(tr.q).all() and np.isfinite(tr.wrench).all()
    if terrain == "flat":
        # no silent wrong answer: on flat ground a rover driven at rim speed r omega moves
        # forward by about the rim distance, and stays put at omega = 0. The bound allows a
        # slip down to -0.25: the Wong-Reece shear displacement at s = 0 is not zero for a
        # deep sinkage (j = r[(theta_f - theta) - (sin theta_f - sin theta)] > 0), so the
        # zero-thrust slip of a deeply sunk wheel is negative (-0.12 for Centauro at
        # h = 0.39 r; -0.014 on firm soil). rk4 at 2 ms went 3x the right distance.
        pose = tr.base_pose_planar()
        rim = speed * _radius(vehicle) * tr.t[-1]
        forward = pose[-1, 0] - pose[0, 0]
        if speed == 0.0:
            assert abs(forward) < 0.01, forward
        elif _immobilised(vehicle, soil, tr):
            # a bogged rover stays put (slip >= 0.95): with the rolling-resistance fade at
            # 20 mm/s (terramechanics.slip, before 2026-12-15) rover4 on Apollo_regolith_loose,
            # where no slip gives a positive drawbar pull, crept 10.7 / 11.1 mm forward in 1 s
            # at 0.4 / 2 rad/s (rim travel 36 / 180 mm); at 2 mm/s -0.13 mm
            assert abs(forward) <= 0.05 * rim, (forward, rim)
        else:
            assert 0.0 < forward < 1.25 * rim, (forward, rim)
    return "ok"


def _radius(vehicle):
    return {"rover4": 0.09, "rocker_bogie6": 0.09, "centauro": 0.124}[vehicle]


@pytest.mark.parametrize("vehicle,soil,terrain,speed", SUBSET)
def test_robustness_subset(vehicle, soil, terrain, speed):
    outcome = _check_cell(vehicle, soil, terrain, speed)
    if (vehicle, soil) == ("centauro", "jfr2007"):
        assert outcome == "buried"  # 117 kg on 3-cm wheels sinks to 0.71 r at rest
    elif (vehicle, soil) == ("centauro", "Ding2011_planetary_simulant"):
        # quasi-static sinkage 0.54 r without the rear contact (lam = 0 on the catalogue
        # simulants; 0.39 r with the journal's lam = 0.9): beyond r/2, refused as buried
        assert outcome == "buried"
    elif (vehicle, soil, terrain) == ("centauro", "cmu-sand", "slope:10:90"):
        assert outcome == "tipped over"
    elif (soil, terrain) == ("Apollo_regolith_loose", "slope:40:0"):
        # phi = 30° < 40°: no traction holds the rover; it slides back, stopped as 'cannot
        # hold the slope' or still going downhill at the end: every recorded interval of the
        # last half second downhill at >= 5 cm/s (it backs down at a steady ~0.18 m/s with the
        # wheels driven forward, the catalogue simulants having no rear contact; ~1 m/s and
        # accelerating with the journal's lam = 0.9) and >= 0.1 m below where it began
        out = _cell(vehicle, soil, terrain, speed)
        if isinstance(out, PhysicalLimitError):
            assert out.reason == "cannot hold the slope"
        else:
            pose, t = out.base_pose_planar(), out.t
            last = t >= t[-1] - 0.5
            speed_down = -np.diff(pose[last, 0]) / np.diff(t[last])
            assert speed_down.min() >= 0.05, speed_down
            assert pose[-1, 0] - pose[0, 0] < -0.1, pose[-1]
    else:
        assert outcome == "ok"


#: Cells of the full matrix that fail today (strict: a fix shows up). None: since a slide is
#: recognised by the base speed as well as by the energy bound (divergence.Monitor.slide_speed)
#: Centauro's slides on the 30-40° slopes it cannot hold are stopped as physical. Five cells
#: failed after the catalogue simulants lost the rear contact (lam = 0): rovers with locked
#: wheels at rest on 40° slopes of Apollo_regolith_dense (phi = 50°) and KLS-1 chattered at
#: the step frequency at dt = 1 ms (semi-implicit and implicit alike), the wheels' spin
#: alternating between r omega = -0.2 and -2.5 mm/s on the standstill blend's ramp; the soil
#: Jacobians' window secants near standstill (linearize._soil_jacobians) damp that cycle
#: (test_locked_wheels_hold_a_40_degree_slope_at_dt_1ms).
KNOWN_FAILURES: dict = {}


def _matrix_cells():
    for vehicle in VEHICLES:
        for soil in soil_preset_names():
            for terrain in TERRAINS:
                for speed in SPEEDS:
                    reason = KNOWN_FAILURES.get((vehicle, soil, terrain, speed))
                    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
                    yield pytest.param(vehicle, soil, terrain, speed, marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize("vehicle,soil,terrain,speed", list(_matrix_cells()))
def test_robustness_matrix(vehicle, soil, terrain, speed):
    _check_cell(vehicle, soil, terrain, speed)


# ------------------------------------------------------------------ cross slope, rest


def test_cross_slope_settles_with_the_default_integrator():
    """``rover-dyn simulate --terrain slope:2:90 --duration-s 2`` diverged while settling
    ('velocity oscillates at the step frequency'): the rolling resistance flipped with the
    sign of a sub-mm/s creep (a Coulomb kink of the contact law at r omega = v_x = 0)."""
    for deg in (2.0, 10.0):
        tr = simulate(Scenario(terrain=f"slope:{deg}:90", duration_s=2.0, record_dt=0.1))
        pose = tr.base_pose_planar()
        assert 0.5 * 0.036 * 2.0 < pose[-1, 0] - pose[0, 0] < 1.1 * 0.036 * 2.0


def _rest(vehicle, soil, terrain, T):
    sc = Scenario(urdf=_vehicle(vehicle), soil=soil, wheel_speed_rad_s=0.0, settle_s=0.0, terrain=terrain)
    system, steer = build_system(sc)
    q0, v0 = initial_state(system, sc, steer)
    q, v, _ = run(system, q0, v0, 0.0, T, sc.dt)
    return system, q, v


def test_rest_on_a_slope_without_the_rear_contact_stays_exact():
    """rover4 at rest on a 10° slope of Apollo_regolith_dense (a catalogue simulant: no rear
    contact) stays at rest: with only the compaction term of the rolling resistance taken out
    for a centre that does not advance, the rolling shear of the faded slip pushed along the
    creep and the rover crept at up to 3.6 mm/s (0.76 mm in 60 s)."""
    system, q, v = _rest("rover4", "Apollo_regolith_dense", "slope:10:0", 15.0)
    q1, v1, _ = run(system, q, v, 15.0, 5.0, 1e-3)
    assert np.abs(v1).max() < 1e-6
    assert np.linalg.norm(q1[:3] - q[:3]) < 1e-6


@pytest.mark.parametrize("integrator", ["semi_implicit", "implicit"])
def test_locked_wheels_hold_a_40_degree_slope_at_dt_1ms(integrator):
    """rover4 with its wheels held at omega = 0 on a 40° slope of Apollo_regolith_dense
    (phi = 50°, no rear contact) holds at dt = 1 ms as it does at dt = 0.25 ms (the dt the
    monitor suggested when this chattered): the same creep down the slope to 0.2 mm (about
    2.7 mm in 3 s). It does not come to rest exactly: the front wheels, unloaded to a quarter
    of the rear ones' F_z, need more than their patch's Mohr-Coulomb cap and slip in small
    steps (wheel spin up to ~0.03 rad/s) at both dt alike, a physical stick-slip, not the
    step-frequency cycle. Before the window secants of the soil Jacobians both integrators
    were stopped at t ~ 0.95 s ('the velocity oscillates at the step frequency')."""

    def hold(dt):
        sc = Scenario(
            soil="Apollo_regolith_dense",
            terrain="slope:40:0",
            wheel_speed_rad_s=0.0,
            duration_s=3.0,
            settle_s=0.5,
            record_dt=0.05,
            dt=dt,
            integrator=integrator,
        )
        pose = simulate(sc).base_pose_planar()
        return pose[-1, 0] - pose[0, 0]

    creep, creep_ref = hold(1e-3), hold(2.5e-4)
    assert -0.01 < creep_ref < 0.0  # a few mm downhill, not a slide
    assert abs(creep - creep_ref) < 2e-4, (creep, creep_ref)


def test_cross_slope_holds_at_rest():
    """On a 10° cross slope rover4 comes to rest and stays (the static patch: the elastic
    shear displacement j holds the lateral load m g sin(10°) / 4 = 14.9 N per wheel with
    j = F / k ~ 3 mm); before it crept downhill at ~v_eps forever."""
    system, q, v = _rest("rover4", "jfr2007", "slope:10:90", 12.0)
    q1, v1, _ = run(system, q, v, 12.0, 2.0, 1e-3)
    assert np.abs(v1).max() < 1e-6
    assert np.linalg.norm(q1[:3] - q[:3]) < 1e-6
    # the patch carries the downhill load: j_y * k_y ~ m g sin(10 deg) / 4 per wheel
    load = system.vehicle.mass * 9.81 * math.sin(math.radians(10.0))
    assert abs(np.abs(system.Fc[:, 1]).sum() - load) < 0.05 * load


#: Cells of the rest test where the rover tips over instead (see
#: test_a_rover_that_tips_over_is_stopped_not_left_upside_down): Centauro's static tip angle is
#: ~14.5° sideways on rigid ground, and on these soft soils its downhill wheels sink deeper.
#: Before the tip-over check, both rolled over, fell through the ground and "rested" upside down.
TIPS_AT_REST = {
    ("centauro", "cmu-sand", "slope:10:90"),
    ("centauro", "Ding2011_planetary_simulant", "slope:10:90"),
}


@pytest.mark.slow
@pytest.mark.parametrize("terrain", [None, "slope:10:0", "slope:10:90"], ids=["flat", "slope10-0", "slope10-90"])
@pytest.mark.parametrize("soil", soil_preset_names())
@pytest.mark.parametrize("vehicle", VEHICLES)
def test_rest_is_exact_for_60_s(vehicle, soil, terrain):
    """A rover at rest stays at rest for 60 s on every shipped vehicle and preset soil, flat
    and on a 10° slope (well inside every preset's friction angle, 29-50°): after settling,
    no velocity above 1e-6 and no creep, except where the rover tips over (TIPS_AT_REST). Centauro on the soils where its static sinkage
    exceeds r/2 is refused as buried (outside the wheel model's range)."""
    sc = Scenario(urdf=_vehicle(vehicle), soil=soil, wheel_speed_rad_s=0.0, settle_s=0.0, terrain=terrain)
    system, _ = build_system(sc)
    if system._soil_capacity_note():
        pytest.skip("the soil cannot carry the vehicle (refused as buried by simulate)")
    if (vehicle, soil, terrain) in TIPS_AT_REST:
        with pytest.raises(PhysicalLimitError, match="tipped over"):
            _rest(vehicle, soil, terrain, 15.0)
        return
    system, q, v = _rest(vehicle, soil, terrain, 15.0)
    q1, v1, _ = run(system, q, v, 15.0, 60.0, 1e-3)
    assert np.abs(v1).max() < 1e-6
    assert np.linalg.norm(q1[:3] - q[:3]) < 1e-5


# ------------------------------------------------------------------ silent wrong answers


@pytest.mark.parametrize("integrator", ["rk4", "symplectic"])
def test_explicit_too_large_dt_is_refused_with_a_dt_that_works(integrator):
    """rk4 at dt = 2 ms returned x = 1.02 m, yaw 37° on the seed manoeuvre (right: ~0.33 m)
    with every wheel at s = 1: the stability check ran at saturated states only. Now it is
    refused at the first step, and the suggested dt runs and agrees with semi_implicit."""
    kw = dict(steer_deg=20.0, wheel_speed_rad_s=0.4, duration_s=0.3, settle_s=0.2, record_dt=0.05)
    with pytest.raises(DivergenceError) as info:
        simulate(Scenario(integrator=integrator, dt=2e-3, **kw))
    err = info.value
    assert not isinstance(err, PhysicalLimitError)
    assert 0 < err.suggested_dt < 2e-3 and "Suggested dt" in str(err)
    tr = simulate(Scenario(integrator=integrator, dt=err.suggested_dt, **kw))
    ref = simulate(Scenario(dt=err.suggested_dt, **kw))
    x, x_ref = tr.base_pose_planar()[-1, 0], ref.base_pose_planar()[-1, 0]
    assert x_ref > 0.005 and abs(x - x_ref) < 0.05 * x_ref


def test_steep_slope_is_a_physical_slide_not_a_dt_problem():
    """A 60° slope said 'kinetic energy exceeds bound, reduce dt' for what is physical: on 50°
    (beyond jfr2007's friction angle, inside rover4's tip angle) rover4 slides and stops with
    reason 'cannot hold the slope', no dt suggestion; on 60° it tips over backwards, as its
    geometry says it must (static tip angle atan(half wheelbase / centre-of-mass height above
    the contact points) = 55° on rigid ground)."""
    with pytest.raises(PhysicalLimitError) as info:
        simulate(Scenario(terrain="slope:50:0", wheel_speed_rad_s=0.0, duration_s=13.0, record_dt=0.1))
    assert info.value.reason == "cannot hold the slope" and "Suggested dt" not in str(info.value)
    tip = _static_tip_angle_deg("rover4", pitch=True)
    assert 50.0 < tip < 60.0, tip
    with pytest.raises(PhysicalLimitError) as info:
        simulate(Scenario(terrain="slope:60:0", wheel_speed_rad_s=0.0, duration_s=13.0, record_dt=0.1))
    assert info.value.reason == "tipped over" and "Suggested dt" not in str(info.value)


def _static_tip_angle_deg(vehicle, pitch):
    """The slope [deg] at which the centre of mass of the rover placed on flat ground passes
    over the line through its downhill contact points (rigid ground, no sinkage change)."""
    import pinocchio as pin

    sc = Scenario(urdf=_vehicle(vehicle), wheel_speed_rad_s=0.0, settle_s=0.0)
    system, steer = build_system(sc)
    q, v = initial_state(system, sc, steer)
    system.acceleration(q, v, 0.0)
    com = pin.centerOfMass(system.model, system.data, q)
    contact = system.centers - np.asarray(system.radius)[:, None] * np.array([0.0, 0.0, 1.0])
    axis = 0 if pitch else 1
    half = np.abs(contact[:, axis] - com[axis]).min()
    return math.degrees(math.atan2(half, com[2] - contact[:, 2].mean()))


def test_stability_margin_hull_matches_qhull():
    """The compiled support-polygon margin (divergence._hull_margin, monotone chain) equals
    the distance to scipy's Qhull hull facets, inside and outside, with ties and collinear
    points; NaN for points that span no polygon."""
    from scipy.spatial import ConvexHull, QhullError

    from rover_dyn.divergence import _hull_margin

    rng = np.random.default_rng(3)
    checked = 0
    for t in range(600):
        p = rng.normal(size=(int(rng.integers(3, 9)), 2))
        if t % 3 == 0:
            p = np.round(p, 1)
        c = rng.normal(size=2) * 1.5
        try:
            hull = ConvexHull(p)
        except QhullError:
            continue
        ref = -np.max(hull.equations[:, :2] @ c + hull.equations[:, 2])
        assert abs(_hull_margin(p[:, 0].copy(), p[:, 1].copy(), c[0], c[1]) - ref) < 1e-12
        checked += 1
    assert checked > 500
    assert math.isnan(_hull_margin(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0, 2.0]), 0.5, 0.5))


def test_a_rover_that_tips_over_is_stopped_not_left_upside_down():
    """Centauro (centre of mass 0.86 m above its contact points, half track 0.22 m: a static
    tip angle of ~14.5° on rigid ground) on a 10° cmu-sand cross slope: the downhill wheels sink
    deeper, the uphill ones lift out, and it rolls over. There is no body-terrain contact in
    the model; before, it fell through the ground and came to 'rest' upside down, and the rest
    test counted that as at rest. Now the run stops: 'tipped over'."""
    tip = _static_tip_angle_deg("centauro", pitch=False)
    assert 10.0 < tip < 20.0, tip
    out = _cell("centauro", "cmu-sand", "slope:10:90", 0.0)
    assert isinstance(out, PhysicalLimitError) and out.reason == "tipped over"
    assert "Suggested dt" not in str(out)


def test_a_soil_that_cannot_carry_the_vehicle_is_refused_as_buried():
    with pytest.raises(PhysicalLimitError, match="buried") as info:
        simulate(Scenario(urdf=_vehicle("centauro"), soil="jfr2007", duration_s=1.0))
    assert info.value.reason == "buried"


# ------------------------------------------------------------------ summary: stuck, forces


def test_a_stalled_rover_sliding_back_is_reported_stuck():
    """rover4 on jfr2007 cannot climb 30° at heading 45° at 0.4 rad/s: it slides back with
    its wheels spinning (s = 1). The slip ratio says nothing useful there; the travel
    reduction 1 - progress / rim distance exceeds 1 and the summary says stuck. Driving on
    flat ground is not stuck (i ~ slip, small)."""
    from rover_dyn.rollout import summarize

    kw = dict(wheel_speed_rad_s=0.4, duration_s=1.5, settle_s=0.5, record_dt=0.05)
    stalled = summarize(simulate(Scenario(terrain="slope:30:45", **kw)))
    assert stalled["progress"]["forward_m"] < 0.0
    assert stalled["travel_reduction"] > 1.0 and stalled["stuck"] is True
    flat = summarize(simulate(Scenario(**kw)))
    assert abs(flat["travel_reduction"]) < 0.1 and flat["stuck"] is False
    # steady driving on flat ground: no net horizontal force on the rover (sum of drawbar
    # pulls ~ 0 against its weight m g = 343 N), every wheel carries ~ m g / 4
    wheels = flat["wheels"].values()
    assert abs(sum(w["drawbar_pull_N_mean"] for w in wheels)) < 0.01 * 35.0 * 9.81
    for w in wheels:
        assert abs(w["normal_load_N_mean"] - 35.0 * 9.81 / 4) < 0.1 * 35.0 * 9.81 / 4


def test_a_recording_too_large_is_refused_before_allocating():
    """--duration-s 1e6 allocated a 14 GiB recording; it is refused at once with the size."""
    from rover_dyn.errors import ParameterError

    with pytest.raises(ParameterError, match="GiB"):
        simulate(Scenario(duration_s=1e6))


def test_tow_load_gives_the_drawbar_pull_vs_slip_curve():
    """Rover-level drawbar-pull test: a horizontal tow load F on the base. At steady speed
    Newton says the soil's drawbar pulls sum to F (independent of the soil model); the slip
    grows with F, and each wheel's pull matches the single-wheel model at the rover's slip
    and the wheel's own load (quasi-static, within 10 %)."""
    from rover_dyn.rollout import summarize
    from rover_dyn.terramechanics import contact_wrench, quasi_static_sinkage

    slips = []
    for tow in (0.0, 40.0):
        sc = Scenario(wheel_speed_rad_s=0.4, duration_s=4.0, settle_s=0.5, record_dt=0.05, tow_load_N=tow)
        wheels = list(summarize(simulate(sc))["wheels"].values())
        assert abs(sum(w["drawbar_pull_N_mean"] for w in wheels) - tow) < 0.02 * max(tow, 10.0)
        s = float(np.mean([w["slip_mean"] for w in wheels]))
        slips.append(s)
        system, _ = build_system(sc)
        load = np.array([w["normal_load_N_mean"] for w in wheels])
        h = quasi_static_sinkage(system.contact, load, s=s)
        r, om = system.contact.wheel.radius, np.full(4, 0.4)
        F, _ = contact_wrench(system.contact, r * om * (1 - s), np.zeros(4), om, h)
        if tow:
            assert abs(F[:, 0].sum() - tow) < 0.1 * tow, (F[:, 0], tow)
    assert slips[1] > slips[0] + 0.05


def test_implicit_at_10ms_and_5_rad_s_is_right_or_refused():
    """omega = 5 rad/s: the implicit method at 10 ms spun a wheel to -799 rad/s between two
    sampled checks (the saturated motor's slope 0 in its Jacobian) and returned x = 1.22 m
    for a rim distance of 0.9 m. The runaway check now runs every step, and the operator keeps
    the motors' free gain: the run agrees with semi_implicit at 1 ms (or, if it is refused,
    the suggested dt does)."""
    kw = dict(terrain="slope:20:90", wheel_speed_rad_s=5.0, duration_s=1.0, settle_s=0.5, record_dt=0.05)
    x_ref = simulate(Scenario(**kw)).base_pose_planar()[-1, 0]
    try:
        tr = simulate(Scenario(integrator="implicit", dt=1e-2, **kw))
    except DivergenceError as err:
        tr = simulate(Scenario(integrator="implicit", dt=err.suggested_dt, **kw))
    x = tr.base_pose_planar()[-1, 0]
    assert x_ref > 0.3 and abs(x - x_ref) < 0.05 * x_ref


@pytest.mark.parametrize("dt", [5e-3, 1e-2])
def test_semi_implicit_brakes_to_rest_with_the_steering_opposite(dt):
    """rover4 on jfr2007, the steering at 80° 'opposite', the wheels 0 -> 2 rad/s -> 0: braked
    to rest, the front wheels are held by their static patch (~75 N on the left one), whose
    force fades with the wheel's speed over a few mm/s, a slope of ~1e4 N s/m on the wheel's
    spin. The semi-implicit operator left that slope explicit (only the implicit step's
    Jacobian had the fade): the spin cycled between the patch holding (r ω ~ 0, F_x ~ 72 N)
    and the patch faded (r ω ~ −5 mm/s, F_x ~ 8 N), and the monitor stopped the run at
    t ~ 1.4-1.5 s at 5 and 10 ms (5 of 32 neighbouring scenarios: steer 30-80°, wheel speeds and braking
    times around this one, 3 of 16 at 2.5 ms), while the method's stability estimate (dt ω_max < 2) accepted 12 ms there: a
    dt inside its contract. Now the run ends within 1 cm and 0.5° of the step at 1 ms."""
    from rover_dyn.control import Profile

    wheel = Profile(([0, 0.4, 0.41, 1.2, 1.21, 2.0], [0, 0, 2.0, 2.0, 0, 0]))
    base = Scenario(
        soil="jfr2007", steer_deg=80.0, steer_pattern="opposite", wheel_speed_rad_s=wheel, duration_s=2.0, settle_s=0.5
    )
    end = simulate(base.replace(dt=dt)).base_pose_planar()[-1]
    ref = simulate(base.replace(dt=1e-3)).base_pose_planar()[-1]
    assert np.hypot(*(end[:2] - ref[:2])) < 0.01 and abs(end[2] - ref[2]) < math.radians(0.5), (end, ref)


@pytest.mark.xfail(
    strict=True,
    reason="known defect (2026-12-15): a braked rover creeps ~1 cm forward over seconds after its wheels lock "
    "(the static patch gives back the displacement it stored while driving, terramechanics.slip)",
)
def test_a_braked_rover_stops_where_its_wheels_lock():
    """rover4 driving at 1 rad/s on Ding2011_planetary_simulant, wheels commanded to 0 at 1.2 s
    (semi-implicit 1 ms): with the wheels locked the soil resists any slide (a locked wheel's
    skid resistance is ~W tan phi), so the rover should stop within 2 mm of where the wheels
    stopped turning (t = 1.3 s). Measured: it creeps on at 1-3 mm/s with F_x ~ 0 and comes
    to rest ~12 mm further, 6-7 s later; the same with a 39.5 N tow pulling it back (10 mm
    forward against the tow). The cause, measured: the static patch's displacement j,
    integrated while the wheel drives at positive slip, sits at its cap K = 11 mm when the
    wheels lock (j_x = -11.0 mm on every wheel at 1.2 s) and unloads along the same soft
    spring (k = F_cap / K) as the rover creeps (-10.7 / -8.4 / -5.2 / -0.6 mm at 1.3 / 2 / 3 /
    5 s): the creep is the stored displacement given back, where a plastically sheared soil
    unloads stiffly. The standstill blend weights the patch in below ~10 mm/s."""
    from rover_dyn.control import Profile

    wheel = Profile(([0, 0.4, 0.41, 1.2, 1.21, 8], [0, 0, 1, 1, 0, 0]))
    sc = Scenario(
        soil="Ding2011_planetary_simulant",
        wheel_speed_rad_s=wheel,
        duration_s=8.0,
        record_dt=0.1,
        dt=1e-3,
        integrator="semi_implicit",
    )
    tr = simulate(sc)
    pose = tr.base_pose_planar()
    i = int(np.argmin(np.abs(tr.t - (tr.t[0] + 1.3))))
    assert np.all(np.abs(tr.v[i:, 6:]) < 0.05)  # the wheels are locked from there on
    assert abs(pose[-1, 0] - pose[i, 0]) < 2e-3, pose[-1, 0] - pose[i, 0]
