"""The implicit step's linearisation kept over steps (rover_dyn.linearize.JacobianReuse): the
factored solve is the every-step solve bit for bit, reuse off is the every-step rollout bit
for bit, each refresh test fires just beyond its threshold and not inside it, and the kept
linearisation stays accurate (the end-pose thresholds are tests/test_implicit_large_step.py's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_dyn import integrators
from rover_dyn.errors import ParameterError
from rover_dyn.linearize import (
    DEFAULT_REUSE,
    REFRESH_REASONS,
    JacobianReuse,
    _implicit_euler_dv,
    _implicit_euler_update,
    _stale_reason,
    _step_factor,
    _step_solve,
    _store_reference,
)
from rover_dyn.rollout import Scenario, build_system, simulate

FIELDS = ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center")


def _every_step(system, q, v, t, dt):
    """The implicit step as it was before the reuse: linearise, solve, at every step."""
    a, A_q, A_v = system._linearize_at(q, v, t, system.acceleration(q, v, t).copy())
    v_next, dq = _implicit_euler_update(a, A_q, A_v, v, dt)
    return integrators.pin.integrate(system.model, q, dq), v_next


def test_factored_solve_is_the_elimination_bit_for_bit():
    """_step_factor + _step_solve against LAPACK's dgesv (numpy.linalg.solve) on random
    operators (pivoting on: rows scaled at random; to 1e-12 of the solution's scale, the
    conditioning kept moderate), _implicit_euler_dv equal to them bit for bit, on an operator
    with exact zeros, and a singular one (NaN)."""
    rng = np.random.default_rng(7)
    for trial in range(200):
        n = int(rng.integers(2, 20))
        A_q = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 3, size=(n, 1))
        A_v = rng.normal(size=(n, n)) * 10.0 ** rng.uniform(-3, 3, size=(n, 1))
        if trial % 3 == 0:
            A_q[rng.random((n, n)) < 0.5] = 0.0
            A_v[rng.random((n, n)) < 0.5] = 0.0
        a, v, dt = rng.normal(size=n), rng.normal(size=n), float(rng.uniform(1e-3, 0.1))
        ref = np.empty(n)
        assert _implicit_euler_dv(a, A_q, A_v, v, dt, ref) == 0
        LU, piv, dv = np.empty((n, n)), np.empty(n, dtype=np.int64), np.empty(n)
        singular = _step_factor(A_q, A_v, dt, LU, piv)
        v_next, dq = _step_solve(LU, piv, singular, A_q, a, v, dt, dv)
        assert np.array_equal(dv, ref)
        assert np.array_equal(v_next, v + ref) and np.array_equal(dq, (v + ref) * dt)
        op = np.eye(n) - dt * A_v - dt * dt * A_q
        if np.linalg.cond(op) < 1e6:
            lapack = np.linalg.solve(op, dt * (a + dt * A_q @ v))
            assert np.abs(dv - lapack).max() <= 1e-12 * np.linalg.cond(op) * np.abs(lapack).max()
    n, dt = 3, 0.05
    A_v = np.eye(n) / dt  # I - dt A_v = 0
    LU, piv, dv = np.empty((n, n)), np.empty(n, dtype=np.int64), np.empty(n)
    singular = _step_factor(np.zeros((n, n)), A_v, dt, LU, piv)
    assert singular == 1
    v_next, _ = _step_solve(LU, piv, singular, np.zeros((n, n)), np.ones(n), np.ones(n), dt, dv)
    assert np.isnan(v_next).all()


@pytest.mark.parametrize(
    "scenario",
    [
        Scenario(duration_s=2.0, settle_s=0.3, dt=0.05, integrator="implicit", steer_deg=20.0),
        Scenario(duration_s=1.0, settle_s=0.2, dt=0.01, integrator="implicit", terrain="slope:10:45", tow_load_N=20.0),
        Scenario(duration_s=4.0, settle_s=0.2, dt=0.075, integrator="implicit", urdf="rocker_bogie6", steer_deg=12.0),
    ],
    ids=["seed-50ms", "slope-10ms", "rb6-75ms"],
)
def test_reuse_off_and_max_age_1_are_the_every_step_rollout(monkeypatch, scenario):
    """jacobian_reuse=False and a rule with max_age = 1 give the every-step linearisation's
    rollout bit for bit (np.array_equal of every recorded array); the default rule does
    not (it keeps linearisations: fewer refreshes than steps)."""
    off = simulate(scenario.replace(jacobian_reuse=False))
    one = simulate(scenario.replace(jacobian_reuse=JacobianReuse(max_age=1)))
    on = simulate(scenario)
    old_method = integrators.INTEGRATORS["implicit"]
    with monkeypatch.context() as m:
        m.setitem(
            integrators.INTEGRATORS,
            "implicit",
            integrators.Method(_every_step, 1, True, "every step", fallback_dt_factor=0.5, stages=None),
        )
        before = simulate(scenario)
    assert integrators.INTEGRATORS["implicit"] is old_method
    for name in FIELDS:
        assert np.array_equal(getattr(off, name), getattr(before, name)), name
        assert np.array_equal(getattr(one, name), getattr(before, name)), name
    assert not np.array_equal(on.q, before.q)
    system, _ = build_system(scenario)
    assert system.jacobian_reuse is DEFAULT_REUSE


def test_reuse_keeps_linearisations_and_counts_the_refreshes():
    """On the seed manoeuvre at 50 ms the default rule refreshes at a minority of the steps,
    each refresh counted under one reason; with max_age = 1 at every step."""
    from rover_dyn.rollout import initial_state, run

    for rule, few in ((DEFAULT_REUSE, True), (JacobianReuse(max_age=1), False)):
        sc = Scenario(duration_s=3.0, settle_s=0.5, dt=0.05, integrator="implicit", steer_deg=20.0)
        system, steer = build_system(sc)
        system.jacobian_reuse = rule
        q, v = initial_state(system, sc, steer)
        _, _, n = run(system, q, v, 0.0, sc.duration_s, sc.dt, "implicit")
        total = int(system.refresh_reasons.sum())
        assert system.refresh_reasons.shape == (len(REFRESH_REASONS),)
        if few:
            assert 1 <= total < n / 2
        else:
            assert total == n


def _wheel_state(W=4):
    """A loaded, rolling wheel state (v_x, v_y, ω, h, s, β, r, stick) and its reference."""
    VX = np.full(W, 0.04)
    VY = np.full(W, 0.004)
    OM = np.full(W, 0.4)
    H = np.full(W, 0.02)
    slip = np.full(W, 0.1)
    beta = np.full(W, 0.1)
    radius = np.full(W, 0.1)
    stick = np.zeros((W, 5))
    stick[:, :2] = 50.0
    ref = np.zeros((W, 8))
    _store_reference(ref, VX, VY, OM, H, slip, beta, radius, stick)
    return [ref, VX, VY, OM, H, slip, beta, radius, stick]


def _reason(wheel, rule=DEFAULT_REUSE, dv=None, a=None, last=np.inf):
    nv = 6
    v_last = np.zeros(nv)
    dv = np.zeros(nv) if dv is None else dv
    a = np.zeros(nv) if a is None else a
    res = np.full(1, last)
    return _stale_reason(tuple(wheel), rule.thresholds(), v_last + dv, v_last, dv, a, 0.05, res), res[0]


@pytest.mark.parametrize(
    "index, scale_of, threshold, reason",
    [
        (4, "H", DEFAULT_REUSE.rel_sinkage, "sinkage"),
        (1, "VX", DEFAULT_REUSE.rel_speed, "speed"),
        (5, "slip", None, "slip"),
    ],
)
def test_each_test_fires_just_beyond_its_threshold(index, scale_of, threshold, reason):
    """A change of 0.98x the threshold keeps the linearisation, 1.02x refreshes it with the
    named reason (sinkage relative to h_ref, speed relative to the wheel's speed scale,
    slip ratio absolute)."""
    for factor, fires in ((0.98, False), (1.02, True)):
        wheel = _wheel_state()
        if reason == "slip":
            wheel[index][2] += factor * DEFAULT_REUSE.slip
        elif reason == "speed":
            scale = max(0.04, 0.004, 0.1 * 0.4)
            wheel[index][2] += factor * threshold * scale
        else:
            wheel[index][2] *= 1.0 + factor * threshold
        code, _ = _reason(wheel)
        assert (code == REFRESH_REASONS.index(reason) + 1) if fires else code == 0, (reason, factor)


def test_contact_slip_angle_patch_and_residual_tests():
    """A wheel leaving contact, the slip angle beyond slip_angle_deg, a static patch's damper
    released, a state that does not continue the last step, and a residual that grew more
    than residual_growth beyond residual_floor each refresh; inside them it is kept."""
    code = lambda w, **kw: _reason(w, **kw)[0]  # noqa: E731
    idx = REFRESH_REASONS.index
    wheel = _wheel_state()
    wheel[4][0] = 0.0  # out of contact
    assert code(wheel) == idx("contact") + 1
    for dbeta, expect in ((0.98, 0), (1.02, idx("slip") + 1)):
        wheel = _wheel_state()
        wheel[6][3] += dbeta * math.radians(DEFAULT_REUSE.slip_angle_deg)
        assert code(wheel) == expect
    wheel = _wheel_state()
    wheel[8][1, 0] = 0.0  # the patch slides at its cap: its damper is gone
    assert code(wheel) == idx("patch") + 1
    wheel = _wheel_state()
    wheel[8][1, 0] *= 1.0 + 0.9 * DEFAULT_REUSE.rel_patch
    assert code(wheel) == 0
    # residual max|dv - dt a|: 0.01 after 0.004 grows 2.5x (refresh), after 0.006 1.67x (kept)
    dv = np.zeros(6)
    a = np.zeros(6)
    a[2] = -0.01 / 0.05
    assert _reason(_wheel_state(), dv=dv, a=a, last=0.004) == (idx("residual") + 1, pytest.approx(0.01))
    assert _reason(_wheel_state(), dv=dv, a=a, last=0.006)[0] == 0
    a[2] = -0.5 * DEFAULT_REUSE.residual_floor / 0.05  # below the floor: kept whatever the growth
    assert _reason(_wheel_state(), dv=dv, a=a, last=1e-9)[0] == 0
    # not the continuation of the last step
    ref, *_ = wheel = _wheel_state()
    res = np.full(1, 0.0)
    v_last, dv = np.zeros(6), np.full(6, 1e-3)
    out = _stale_reason(tuple(wheel), DEFAULT_REUSE.thresholds(), v_last + 2 * dv, v_last, dv, a, 0.05, res)
    assert out == idx("first") + 1 and res[0] == np.inf


def test_rule_and_scenario_switch_are_validated():
    """Bad rule fields and bad Scenario.jacobian_reuse values name the field, the value and
    the valid range; a dict gives the rule, and the description records a non-default one."""
    for kw, name in ((dict(max_age=0), "max_age"), (dict(slip=-0.1), "slip"), (dict(rel_speed=math.nan), "rel_speed")):
        with pytest.raises(ParameterError, match=name):
            JacobianReuse(**kw)
    with pytest.raises(ParameterError, match="residual_growth"):
        JacobianReuse(residual_growth=0.5)
    with pytest.raises(ParameterError, match="low_speed"):
        JacobianReuse(low_speed=1)
    with pytest.raises(ParameterError, match="jacobian_reuse"):
        Scenario(jacobian_reuse="yes")
    with pytest.raises(ParameterError, match="maxage"):
        Scenario(jacobian_reuse={"maxage": 3})
    sc = Scenario(jacobian_reuse={"max_age": 3})
    system, _ = build_system(sc)
    assert system.jacobian_reuse == JacobianReuse(max_age=3)
    assert sc.describe()["jacobian_reuse"]["max_age"] == 3
    assert Scenario(jacobian_reuse=False).describe()["jacobian_reuse"] is False
    assert "jacobian_reuse" not in Scenario().describe()
    assert build_system(Scenario(jacobian_reuse=False))[0].jacobian_reuse is None


def test_kept_linearisation_moves_the_end_pose_little():
    """4 s of the seed manoeuvre at 50 and 75 ms: the default rule's end pose within 0.05 mm
    and 0.001 deg of the every-step one (measured 0.003 / 0.007 mm, 6e-5 / 1.2e-4 deg; a
    looser rule, max_age 200, rel_speed 0.5, slip 0.2, 5 deg, moved it 0.017 / 0.27 mm and
    0.004 / 0.0003 deg; both steps are 2.3-3.4 mm from the 0.1 ms reference on the 13 s
    manoeuvre, tests/test_implicit_large_step.py)."""
    base = Scenario(steer_deg=15.0, duration_s=4.0, settle_s=1.0, integrator="implicit")
    for dt in (0.05, 0.075):
        on = simulate(base.replace(dt=dt)).base_pose_planar()[-1]
        off = simulate(base.replace(dt=dt, jacobian_reuse=False)).base_pose_planar()[-1]
        assert np.hypot(*(on[:2] - off[:2])) < 5e-5, dt
        assert abs(on[2] - off[2]) < math.radians(0.001), dt


def test_low_speed_zone_keeps_a_resting_rover_and_refreshes_a_creeping_one():
    """pre = 8 (a loaded wheel in the low-speed zone): kept while no loaded wheel's v_x,
    v_y, r ω moved more than low_speed_floor since the linearisation, refreshed beyond."""
    from rover_dyn.linearize import _reused_step

    idx = REFRESH_REASONS.index("low_speed") + 1
    nv = 6
    for moved, expect in ((0.5, 0), (2.0, idx)):
        wheel = _wheel_state()
        wheel[1][3] += moved * DEFAULT_REUSE.low_speed_floor
        work = (
            np.eye(nv),
            np.arange(nv, dtype=np.int64),
            np.zeros((nv, nv)),
            np.zeros(nv),
            np.zeros(nv),
            np.full(1, np.inf),
            np.array([0, 1], dtype=np.int64),
            np.zeros(nv),
        )
        v_next, dq = np.full(nv, np.nan), np.full(nv, np.nan)
        code = _reused_step(
            tuple(wheel), work, DEFAULT_REUSE.thresholds(), np.zeros(nv), np.ones(nv), 0.05, 8, v_next, dq
        )
        assert code == expect, moved
        if expect == 0:
            assert np.array_equal(v_next, 0.05 * np.ones(nv))  # I dv = dt a with the kept identity operator
