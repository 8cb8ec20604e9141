"""Speed-ups of the step that must not move a bit (speed itself is measured by the bench)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from rover_dyn.rollout import Scenario, build_system, initial_state, simulate
from rover_dyn.system import RoverSystem


def test_cached_motor_position_jacobian_is_the_controllers():
    """The cached ∂τ/∂q equals Controller.jacobians()[0] for every steer saturation
    pattern met (switched by hand here), and is never written to."""
    sc = Scenario(steer_deg=10.0)
    system, steer = build_system(sc)
    q, v = initial_state(system, sc, steer)
    system.acceleration(q, v, 0.0)
    ctrl = system.controller
    for pattern in ([False] * 4, [True, False, True, False], [True] * 4):
        ctrl._steer_sat[:] = pattern
        cached = system._motor_position_jacobian()
        assert np.array_equal(cached, ctrl.jacobians()[0])
        assert not cached.flags.writeable
    assert len(system._Kq_cache) == 3


def test_implicit_rollout_unchanged_by_the_cache(monkeypatch):
    """The implicit integrator's rollout with the cached ∂τ/∂q is bit for bit the one that
    recomputes it at every linearisation."""
    sc = Scenario(duration_s=1.0, settle_s=0.3, dt=0.05, integrator="implicit", steer_deg=15.0)
    cached = simulate(sc)
    monkeypatch.setattr(RoverSystem, "_motor_position_jacobian", lambda self: self.controller.jacobians()[0])
    fresh = simulate(sc)
    for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench"):
        assert np.array_equal(getattr(cached, name), getattr(fresh, name)), name


def test_compiled_after_step_is_bit_for_bit_the_python_one(monkeypatch):
    """rollout.advance's compiled after-step (check_step, static patch, drive integral in
    one call: RoverSystem.after_step) against the three Python calls it replaces
    (after_step returning False), on flat and sloped soil, with a tow load, the implicit
    method and the six-wheel rover; plus the NaN / runaway checks return False (nothing
    done) so that Monitor.check_step raises its own error."""
    from rover_dyn import integrators
    from rover_dyn.divergence import Monitor

    scenarios = [
        Scenario(duration_s=0.3, settle_s=0.05, steer_deg=10.0, terrain="slope:5", soil="GRC-1", tow_load_N=10.0),
        Scenario(duration_s=0.3, settle_s=0.1, dt=0.01, integrator="implicit"),
        Scenario(duration_s=0.2, settle_s=0.05, urdf="rocker_bogie6", steer_deg=12.0),
    ]
    fast = [simulate(sc) for sc in scenarios]
    with monkeypatch.context() as m:
        m.setattr(RoverSystem, "after_step", lambda self, monitor, v, dt: False)
        slow = [simulate(sc) for sc in scenarios]
    for a, b in zip(fast, slow):
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name

    sc = Scenario()
    system, steer = build_system(sc)
    q, v = initial_state(system, sc, steer)
    system.acceleration(q, v, 0.0)
    monitor = Monitor(system, integrators.get_integrator("semi_implicit"), "semi_implicit", 1e-3)
    patch = system.patch.copy()
    bad = v.copy()
    bad[0] = np.nan
    assert system.after_step(monitor, bad, 1e-3) is False
    runaway = v.copy()
    runaway[system.drive_v[0]] = 2.0 * monitor.spin_bound[0]
    assert system.after_step(monitor, runaway, 1e-3) is False
    assert np.array_equal(system.patch, patch)  # nothing done
    assert system.after_step(monitor, v, 1e-3) is True


def _wheel_state(system):
    return [a.copy() for a in (system.Fc, system.Mc, system.slip, system.sinkage, system.f_local, system.f_parent)]


def test_wheel_wrenches_memo_is_bit_for_bit_and_cleared(monkeypatch):
    """wheel_wrenches skips an evaluation only at the state of the last one: rollouts with
    and without the memo are equal bit for bit (implicit at 50 ms recording every step,
    where it skips one evaluation of two; semi-implicit at 1 ms; a deformable terrain), and
    an array changed in place, a moved patch or a new tow force are evaluated afresh."""
    import rover_dyn.system as system_mod

    scenarios = [
        Scenario(duration_s=1.0, settle_s=0.2, dt=0.05, integrator="implicit", steer_deg=15.0, record_dt=0.05),
        Scenario(duration_s=0.2, settle_s=0.05, steer_deg=10.0, tow_load_N=10.0),
        Scenario(duration_s=0.2, settle_s=0.05, terrain="deformable", wheel_speed_rad_s=2.0),
    ]
    with_memo = [simulate(sc) for sc in scenarios]
    with monkeypatch.context() as m:
        m.setattr(system_mod, "_same_state", lambda *args: False)
        without = [simulate(sc) for sc in scenarios]
    for a, b in zip(with_memo, without):
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name

    sc = Scenario()
    system, steer = build_system(sc)
    fresh, _ = build_system(sc)
    q, v = initial_state(system, sc, steer)
    v = v.copy()
    v[system.drive_v] = 0.4
    system.wheel_wrenches(q, v)
    assert system._memo_ok
    v[0] = 0.02  # the same array, changed in place: a new state
    system.wheel_wrenches(q, v)
    fresh.wheel_wrenches(q, v.copy())
    for x, y in zip(_wheel_state(system), _wheel_state(fresh)):
        assert np.array_equal(x, y)
    system.advance_patch(v, 1e-3)
    assert not system._memo_ok
    system.wheel_wrenches(q, v)
    system.set_tow_force([5.0, 0.0, 0.0])
    assert not system._memo_ok


def test_direct_wheel_stage_is_bit_for_bit_the_python_one(monkeypatch):
    """The wheel stage reading the wheel placements from and writing fext into Pinocchio's
    memory (system._wheel_stage_direct) against the per-wheel Python calls it replaces:
    rollouts equal bit for bit (semi-implicit with a tow load on a slope, implicit at
    50 ms, the six-wheel rover); the memory views are found on both shipped rovers."""
    import rover_dyn.system as system_mod

    scenarios = [
        Scenario(duration_s=0.3, settle_s=0.05, steer_deg=10.0, terrain="slope:5", soil="GRC-1", tow_load_N=10.0),
        Scenario(duration_s=1.0, settle_s=0.2, dt=0.05, integrator="implicit", steer_deg=15.0),
        Scenario(duration_s=0.2, settle_s=0.05, urdf="rocker_bogie6", steer_deg=12.0),
    ]
    for sc in scenarios:
        assert build_system(sc)[0]._views is not None
    direct = [simulate(sc) for sc in scenarios]
    with monkeypatch.context() as m:
        m.setattr(system_mod, "_pinocchio_views", lambda *args: None)
        python = [simulate(sc) for sc in scenarios]
    for a, b in zip(direct, python):
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name


def _near(x, rel=(0.0, 1e-13, 1e-9, 1e-6, 0.1)):
    """x and values around it (both sides, relative steps ``rel``)."""
    return sorted({x * (1.0 + s * r) for r in rel for s in (-1.0, 1.0)})


def test_a_rollout_does_not_depend_on_the_layout_checks_before_it(monkeypatch):
    """The first system of a process confirms Pinocchio's memory layout in full on its own
    data (forward kinematics at a random configuration, ABA derivatives at neutral:
    system._pinocchio_views, system._aba_views); later systems check their addresses only.
    A later system's rollout equals bit for bit one whose system ran the full checks, and
    both find the views (implicit at 50 ms, semi-implicit on a slope, the six-wheel rover)."""
    import rover_dyn.system as system_mod

    scenarios = [
        Scenario(duration_s=1.0, settle_s=0.2, dt=0.05, integrator="implicit", steer_deg=20.0),
        Scenario(duration_s=0.3, settle_s=0.05, steer_deg=10.0, terrain="slope:5", tow_load_N=10.0),
        Scenario(duration_s=1.0, settle_s=0.2, dt=0.05, integrator="implicit", urdf="rocker_bogie6"),
    ]
    build_system(scenarios[0])  # the layout confirmed before the systems below
    later = [simulate(sc) for sc in scenarios]
    full = []
    for sc in scenarios:
        monkeypatch.setitem(system_mod._LAYOUT, "views", False)
        monkeypatch.setitem(system_mod._LAYOUT, "aba", False)
        system = build_system(sc)[0]
        assert system._views is not None and system._aba_views is not None
        assert system_mod._LAYOUT == {"views": True, "aba": True}
        monkeypatch.setitem(system_mod._LAYOUT, "views", False)
        monkeypatch.setitem(system_mod._LAYOUT, "aba", False)
        full.append(simulate(sc))
    for a, b in zip(later, full):
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_compiled_state_check_decides_as_the_python_checks(monkeypatch):
    """Monitor.check_state (a state that passes every check with room to spare passed by one
    compiled call, divergence._clear_state; any other decided by the Python checks) against
    the Python checks alone (Monitor.check_state_reference), on states at and around every
    threshold: the base's z axis level with the horizon, the centre of mass on an edge of the
    support polygon, the horizontal base speed at the slide speed (with and without a descent
    accounting for the kinetic energy), the kinetic energy at the bound, velocity increments
    that reverse at the chatter floor and at the cosine -0.5, a non-finite state, a runaway
    wheel, random base rotations (upside down included). Same error and message, or the same
    chatter state after the check; both paths are taken."""
    from rover_dyn import divergence, integrators
    from rover_dyn.divergence import Monitor, stability_margin
    from rover_dyn.errors import DivergenceError
    from rover_dyn.rollout import run

    dt = 0.05
    sc = Scenario(steer_deg=15.0, dt=dt, integrator="implicit")
    system, steer = build_system(sc)
    q0, v0 = initial_state(system, sc, steer)
    q0, v0, _ = run(system, q0, v0, 0.0, 1.0, dt, "implicit")
    system.wheel_wrenches(q0, v0)
    method = integrators.get_integrator("implicit")
    probe = Monitor(system, method, "implicit", dt)
    pe_q0 = divergence._potential_energy(system, q0)
    ke0 = system.kinetic_energy(q0, v0)
    calls = []
    reference = Monitor.check_state_reference
    monkeypatch.setattr(Monitor, "check_state_reference", lambda self, *a: (calls.append(1), reference(self, *a)))

    def outcome(check, i, q, v, vp, vp2, limit, pe0, chatter):
        m = Monitor(system, method, "implicit", dt, energy_limit=limit)
        m.pe0 = pe0
        m.chatter_count, m.chatter_amp = chatter
        try:
            check(m, i, q, v, vp, vp2)
        except DivergenceError as err:
            return type(err).__name__, str(err)
        return m.chatter_count, m.chatter_amp

    cases = []  # (i, q, v, v_prev, v_prev2, energy limit, pe0, chatter state)

    def add(q=q0, v=v0, vp=v0, vp2=v0, i=5, limit=1e3, pe0=pe_q0, chatter=(0, 0.0)):
        cases.append((i, np.array(q), np.array(v), np.array(vp), np.array(vp2), limit, pe0, chatter))

    add()
    add(i=1, chatter=(2, 0.3))
    rng = np.random.default_rng(11)
    for _ in range(40):  # random base rotations
        q = q0.copy()
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        add(q=q)
    for angle in _near(0.5 * np.pi):  # the base's z axis about level (rotation about x)
        q = q0.copy()
        q[3:7] = [np.sin(angle / 2), 0.0, 0.0, np.cos(angle / 2)]
        add(q=q)
    # the horizontal speed at the slide speed, with and without the descent
    R = pin.Quaternion(q0[3:7]).toRotationMatrix()
    for speed in _near(probe.slide_speed):
        v = v0.copy()
        v[:3] = R.T @ np.array([speed * 0.6, speed * 0.8, 0.0])
        for pe0 in (pe_q0, pe_q0 + 1e6):
            add(v=v, pe0=pe0)
    for limit in _near(ke0):  # the energy bound
        add(limit=limit)
    # increments reversing at the chatter floor and about the cosine -0.5
    d = rng.normal(size=system.nv)
    d /= np.linalg.norm(d)
    floor = 0.0
    for _ in range(60):  # the floor at v = v0 + floor d (a contraction: CHATTER_REL < 1)
        floor = max(
            divergence.CHATTER_ACCEL * dt,
            divergence.CHATTER_REL * (np.linalg.norm(v0 + floor * d) + divergence.CHATTER_V0),
        )
    for a in _near(floor, (0.0, 1e-9, 1e-6, 0.01)):
        for prior in ((0, 0.0), (2, a), (1, 10.0)):
            add(v=v0 + a * d, vp=v0, vp2=v0 + a * d, chatter=prior)
    e = rng.normal(size=system.nv)
    e -= (e @ d) * d
    e /= np.linalg.norm(e)
    for ang in _near(2.0 * np.pi / 3.0, (0.0, 1e-12, 1e-8, 1e-3)):  # d1 . d0 = cos(ang) |d1| |d0|
        d0 = np.cos(ang) * d + np.sin(ang) * e
        add(v=v0 + 2 * floor * d, vp=v0, vp2=v0 - 2 * floor * d0, chatter=(2, 2 * floor))
    bad = v0.copy()
    bad[3] = np.nan
    add(v=bad)
    spin = v0.copy()
    spin[system.drive_v[0]] = 1.0001 * probe.spin_bound[0]
    add(v=spin)
    checks = [outcome(Monitor.check_state_reference, *c) for c in cases]
    calls.clear()
    got = [outcome(Monitor.check_state, *c) for c in cases]
    assert got == checks
    assert 0 < len(calls) < len(cases)  # both paths taken

    # the centre of mass on an edge of the support polygon: the contact points shifted
    centers = system.centers.copy()
    u = np.array([0.6, 0.8, 0.0])

    def margin(t):
        system.centers[:] = centers + t * u
        return stability_margin(system, q0)

    lo, hi = 0.0, 2.0
    assert margin(lo) > 0.0 > margin(hi)
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if margin(mid) > 0.0 else (lo, mid)
    edge = []
    for t in _near(lo, (0.0, 1e-12, 1e-9, 1e-6, 1e-2)):
        margin(t)
        edge.append((outcome(Monitor.check_state_reference, *cases[0]), outcome(Monitor.check_state, *cases[0])))
    system.centers[:] = centers
    assert all(a == b for a, b in edge)
    assert {type(a[0][0]) for a in edge} == {str, int}  # tipped over on one side, passed on the other


def test_fused_implicit_step_and_recording_are_bit_for_bit_the_python_ones(monkeypatch):
    """The implicit step's linearisation in one compiled call (system._implicit_linearization:
    soil and patch Jacobians, motor Jacobians, assembly), its solve with v + dv and dt v in one
    call (linearize._implicit_euler_update) and the Recorder's compiled copy
    (rollout._record_sample) against the Python paths they replace: rollouts equal bit for
    bit (implicit at 50 ms, at 10 ms on a slope with a tow load, the six-wheel rover), and
    the linearisation equal at states met on the way."""
    import rover_dyn.integrators as integrators_mod
    import rover_dyn.rollout as rollout_mod
    import rover_dyn.system as system_mod
    from rover_dyn.linearize import _implicit_euler_dv

    scenarios = [  # every step linearised (jacobian_reuse=False), so that every step takes these paths
        Scenario(duration_s=2.0, settle_s=0.3, dt=0.05, integrator="implicit", steer_deg=20.0, jacobian_reuse=False),
        Scenario(
            duration_s=1.0,
            settle_s=0.2,
            dt=0.01,
            integrator="implicit",
            terrain="slope:10:45",
            tow_load_N=20.0,
            jacobian_reuse=False,
        ),
        Scenario(
            duration_s=1.5,
            settle_s=0.2,
            dt=0.05,
            integrator="implicit",
            urdf="rocker_bogie6",
            steer_deg=12.0,
            jacobian_reuse=False,
        ),
    ]
    fused = [simulate(sc) for sc in scenarios]
    states = [(tr.q[k], tr.v[k]) for tr in fused[:1] for k in (0, 10, len(tr.t) - 1)]
    sc = scenarios[0]
    system, _ = build_system(sc)
    lin_fused = []
    for q, v in states:
        a = system.acceleration(q, v, 0.0).copy()
        lin_fused.append(system._linearize_at(q, v, 0.0, a))

    class Other:  # not the classes the fast paths are taken for
        pass

    def record(k, t, q, v, slip, slip_angle, sinkage, force, moment, centers, T, Q, V, S, B, H, WR, C):
        T[k], Q[k], V[k], S[k], B[k], H[k], C[k] = t, q, v, slip, slip_angle, sinkage, centers
        WR[k, :, :3], WR[k, :, 3:] = force, moment

    def update(a, A_q, A_v, v, dt):
        dv = np.empty_like(v)
        _implicit_euler_dv(a, A_q, A_v, v, dt, dv)
        v_next = v + dv
        return v_next, v_next * dt

    with monkeypatch.context() as m:
        m.setattr(system_mod, "Controller", Other)
        m.setattr(rollout_mod, "_record_sample", record)
        m.setattr(integrators_mod, "_implicit_euler_update", update)
        python = [simulate(sc) for sc in scenarios]
        lin_python = []
        for q, v in states:
            a = system.acceleration(q, v, 0.0).copy()
            lin_python.append(system._linearize_at(q, v, 0.0, a))
    for a, b in zip(fused, python):
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for x, y in zip(lin_fused, lin_python):
        for u, w in zip(x, y):
            assert np.array_equal(u, w)
    assert not np.array_equal(lin_fused[0][2], lin_fused[-1][2])  # the states differ


def test_setup_caches_give_the_same_rollout_and_see_an_edited_urdf(tmp_path):
    """build_system's caches (the Vehicle per URDF file version and arguments, the
    ContactModel per soil, wheel, effects and law, the URDF description): a rollout built
    from them is bit for bit the one built from scratch; the same inputs share the objects,
    other roles or a rewritten file (other wheels, same path) do not."""
    import rover_dyn.rollout as rollout_mod
    from rover_dyn import models

    sc = Scenario(duration_s=0.5, settle_s=0.1, dt=0.05, integrator="implicit", steer_deg=10.0)
    cached = [simulate(sc), simulate(sc)]
    rollout_mod._CACHE.__dict__.clear()  # a fresh thread's caches
    fresh = simulate(sc)
    for tr in cached:
        for name in ("t", "q", "v", "slip", "slip_angle", "sinkage", "wrench", "wheel_center"):
            assert np.array_equal(getattr(tr, name), getattr(fresh, name)), name
    a, b = build_system(sc)[0], build_system(sc)[0]
    assert a.vehicle is b.vehicle and a.contact is b.contact and a.model is not b.model
    assert build_system(sc.replace(soil="GRC-1"))[0].contact is not a.contact
    src = models.path("rover4").read_text()
    path = tmp_path / "rover.urdf"
    path.write_text(src)
    radii = lambda: [w.radius for w in build_system(Scenario(urdf=str(path)))[0].vehicle.wheels]  # noqa: E731
    assert radii() == [0.09] * 4 and radii() == [0.09] * 4
    path.write_text(src.replace('radius="0.09"', 'radius="0.105"'))
    assert radii() == [0.105] * 4
    assert Scenario().describe()["urdf"] == "rover4" and Scenario(urdf=str(path)).describe()["urdf"] == str(path)
