"""Rollout benchmark: steps/s and real-time factor at dt = 1 ms for rover4 and rocker_bogie6,
ABA (the rollout's step) against the same step with a dense mass-matrix solve (CRBA +
Cholesky, SpaceDyn's approach), measured in the same process, plus the per-stage split
(motor, kinematics, contact law, fext, ABA, integration).

Wall-clock steps/s are what a user sees; on a shared machine they depend on the load, so
the CPU time of the process (``time.process_time``) is reported beside them
(``cpu_steps_per_s``). Method: each case runs the seed's manoeuvre (δ = 15° front steering, ω = 0.4 rad/s on
jfr2007) for a warm-up second, then ``repeats`` timed runs of ``steps`` steps from the same
state; the median is reported.

Run by ``rover-dyn bench rollout`` (and, for the generated chassis, ``rover-dyn bench
scaling``) through :func:`time_steps_interleaved`.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from rover_dyn import models, rollout
from rover_dyn.dynamics import dense_solve

#: The seed's manoeuvre (section V): front steering [deg], wheel speed [rad/s].
STEER_DEG, WHEEL_SPEED_RAD_S = 15.0, 0.4
#: Simulated time [s] before timing: compiled kernels loaded, the rover moving.
WARMUP_S = 1.0
#: At most this many steps are timed stage by stage.
SPLIT_STEPS = 1000


class DenseRoverSystem(rollout.RoverSystem):
    """The same step with eq. (19) solved densely: H (CRBA), C (RNEA), Σ Jᵀ f, Cholesky."""

    def acceleration(self, q, v, t):
        tau = self.joint_torques(q, v, t)
        self.wheel_wrenches(q, v)
        return dense_solve(self.model, self.data, q, v, tau, self.fext)


def _system(urdf, dense: bool, dt: float = 1e-3):
    """(system, q, v) of the seed's manoeuvre on ``urdf`` (a shipped model name or a URDF
    file), after ``WARMUP_S`` of simulation; ``dense``: the dense-solve step."""
    sc = rollout.Scenario(
        urdf=str(models.resolve(urdf)), steer_deg=STEER_DEG, wheel_speed_rad_s=WHEEL_SPEED_RAD_S, dt=dt
    )
    system, steer = rollout.build_system(sc)
    if dense:
        system.__class__ = DenseRoverSystem
    q, v = rollout.initial_state(system, sc, steer)
    q, v, _ = rollout.run(system, q, v, 0.0, WARMUP_S, sc.dt)  # warm-up: moving, compiled
    return system, q, v


def time_rollout(system, q, v, dt: float, steps: int, repeats: int) -> dict:
    """Median steps/s over ``repeats`` runs of ``steps`` steps from (q, v)."""
    rates, cpu_rates = [], []
    integral = system.controller.integral.copy()
    for _ in range(repeats):
        system.controller.integral[:] = integral
        t0, c0 = time.perf_counter(), time.process_time()
        rollout.run(system, q, v, 0.0, steps * dt, dt)
        rates.append(steps / (time.perf_counter() - t0))
        cpu_rates.append(steps / (time.process_time() - c0))
    med = statistics.median(rates)
    cpu = statistics.median(cpu_rates)
    return {
        "steps_per_s": med,
        "rtf": med * dt,
        "us_per_step": 1e6 / med,
        "spread_steps_per_s": [min(rates), max(rates)],
        "cpu_steps_per_s": cpu,
        "cpu_us_per_step": 1e6 / cpu,
    }


def stage_split(system, q, v, dt: float, steps: int, clock=time.perf_counter) -> dict:
    """Mean time per step [us] of each stage, by timing the stages of a semi-implicit step
    (the same calls as ``RoverSystem.acceleration`` and the integrator, unfused, so the sum
    is a little above the fused step; the wheel placements and fext through Pinocchio's
    memory where the step does so, ``RoverSystem._views``). ``clock``: ``time.perf_counter`` (wall time) or
    ``time.process_time`` (this process's CPU time: what the stage costs whatever else runs
    on the core; each reading costs ~0.3 us more)."""
    model = system.model
    acc = {"motor": 0.0, "kinematics": 0.0, "contact_law": 0.0, "fext": 0.0, "aba": 0.0, "integration": 0.0}
    pc = clock
    from rover_dyn.dynamics import _wrench_to_fext
    from rover_dyn.kinematics import _parents_from_wheels, _wheel_kinematics
    from rover_dyn.terramechanics.slip import _wrench_batch

    data = system.data
    views = system._views  # the step's path: placements and fext through Pinocchio's memory
    if views is not None:
        from rover_dyn.system import _fext_to_memory, _placements_from_memory
    for i in range(steps):
        t = i * dt
        t0 = pc()
        tau = system.joint_torques(q, v, t)
        t1 = pc()
        pin.computeJointJacobians(model, data, q)
        system.J = J = np.array(data.J)
        if views is not None:
            _placements_from_memory(views[0], views[1], system.Hs)
        else:
            for k, placement in enumerate(system._placements):
                system.Hs[k] = placement.homogeneous
        _parents_from_wheels(system.Hs, q, system.drive_q, system.drive_geo, system.parent_of, system.Hp)
        _wheel_kinematics(
            system.Hs,
            J,
            v,
            system.support,
            system.axle_l,
            system.center_l,
            system.radius,
            system.t_kind,
            system.t_par,
            system.t_grid,
            system.centers,
            system.frames,
            system.VX,
            system.VY,
            system.OM,
            system.VN,
            system.sinkage,
            system.axles,
        )
        t2 = pc()
        _wrench_batch(
            system._p,
            system.VX,
            system.VY,
            system.OM,
            system.sinkage,
            system.contact.nodes,
            system.contact.weights,
            system.v_eps,
            system.Fc,
            system.Mc,
            system.slip,
            system.slip_angle,
        )
        t3 = pc()
        _wrench_to_fext(
            system.Hs,
            system.Hp,
            system.parent_of,
            system.centers,
            system.frames,
            system.axles,
            system.Fc,
            system.Mc,
            system.VN,
            system.sinkage,
            system.c_z,
            system.force_world,
            system.moment_world,
            system.f_local,
            system.f_parent,
        )
        if views is not None:
            _fext_to_memory(system.f_local, system.f_parent, views[1], views[2], views[3])
        else:
            for k, f in enumerate(system._fext_refs):
                f.vector = system.f_local[k]
            for k, f in enumerate(system._fext_parent_refs):
                f.vector = system.f_parent[k]
        t4 = pc()
        a = (
            pin.aba(model, data, q, v, tau, system.fext)
            if not isinstance(system, DenseRoverSystem)
            else dense_solve(model, data, q, v, tau, system.fext)
        )
        t5 = pc()
        v = v + system.velocity_operator(q, v, t, dt) @ (dt * a)
        q = pin.integrate(model, q, v * dt)
        system.controller.update(dt)
        t6 = pc()
        for key, d in zip(acc, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
            acc[key] += d
    return {k: 1e6 * val / steps for k, val in acc.items()}


def time_steps_interleaved(
    urdfs, steps: int, rounds: int, dt: float = 1e-3, solvers=("aba", "dense"), split_steps: int = SPLIT_STEPS
) -> list[dict]:
    """Whole-step timings of every (model, solver) (``_system``: build + warm-up;
    ``time_rollout``; ``stage_split``), measured in ``rounds`` interleaved rounds (one run of
    ``steps`` steps of each case per round), so that a change in the machine's load hits
    every case alike; median, fastest round and median CPU time per step. ``urdfs``: shipped
    model names or URDF files."""
    systems = []
    for urdf in urdfs:
        for solver in solvers:
            system, q, v = _system(urdf, dense=(solver == "dense"), dt=dt)
            systems.append((Path(urdf).stem, solver, system, q, v))
    rates: list[list[float]] = [[] for _ in systems]
    cpu_rates: list[list[float]] = [[] for _ in systems]
    for _ in range(rounds):
        for i, (_, _, system, q, v) in enumerate(systems):
            t = time_rollout(system, q, v, dt, steps, 1)
            rates[i].append(t["steps_per_s"])
            cpu_rates[i].append(t["cpu_steps_per_s"])
    out = []
    for i, (name, solver, system, q, v) in enumerate(systems):
        med = statistics.median(rates[i])
        out.append(
            {
                "model": name,
                "solver": solver,
                "wheels": system.W,
                "nv": system.nv,
                "steps_per_s": med,
                "rtf": med * dt,
                "us_per_step": 1e6 / med,
                "spread_steps_per_s": [min(rates[i]), max(rates[i])],
                "stage_us": stage_split(system, q, v, dt, min(steps, split_steps)),
                "stage_cpu_us": stage_split(system, q, v, dt, min(steps, split_steps), clock=time.process_time),
                "cpu_us_per_step": 1e6 / statistics.median(cpu_rates[i]),
            }
        )
    return out


#: The steps whose cost is split by ``step_split``: (integrator, dt [s]).
SPLIT_CASES = (("semi_implicit", 1e-3), ("implicit", 5e-2))
#: Steps of each run-loop measurement of ``step_split``.
RUN_LOOP_STEPS = 100


def _split_parts(system, q, v, integrator: str, dt: float) -> dict:
    """The timed parts of one step of ``integrator`` at (q, v) (see :func:`step_split`)."""
    from rover_dyn.divergence import Monitor
    from rover_dyn.integrators import get_integrator

    model, data = system.model, system.data
    step = get_integrator(integrator).step

    def fresh(fn):
        # each call a full evaluation, as a step meets its state: RoverSystem.wheel_wrenches
        # skips one at the state of the last (its memo), which a fixed-state loop would hit
        def call():
            system._memo_ok = False
            return fn()

        return call

    parts = {"step": fresh(lambda: step(system, q, v, 0.0, dt))}
    if integrator == "implicit":
        rule = system.jacobian_reuse

        def every_step():  # the step with a new linearisation (jacobian_reuse off)
            system.jacobian_reuse = None
            try:
                return step(system, q, v, 0.0, dt)
            finally:
                system.jacobian_reuse = rule

        def kept():  # the step with the kept one: the state set up to continue the last step
            LU, piv, A_q, v_last, dv, res, counters, _ = system._w_work
            v_last[:] = v
            dv[:] = 0.0
            res[0] = np.inf
            counters[1] = 1
            return step(system, q, v, 0.0, dt)

        parts["step"] = fresh(every_step)
        parts["kept_step"] = fresh(kept)
        parts["linearize"] = fresh(lambda: system.linearize(q, v, 0.0))
        parts["acceleration"] = fresh(lambda: system.acceleration(q, v, 0.0))
        parts["contact_jacobians"] = lambda: system._contact_jacobians(q, with_h=True)
        parts["aba_derivatives"] = lambda: pin.computeABADerivatives(model, data, q, v, system.tau, system.fext)
    # the run loop's state checks after a step (at dt >= 50 ms every step; rollout.CHECK_INTERVAL_S)
    monitor = Monitor(system, get_integrator(integrator), integrator, dt)
    monitor.start(q)
    parts["check_state"] = lambda: monitor.check_state(5, q, v, v, v)
    return parts


def _split_one(model_name: str, integrator: str, dt: float, min_time: float, repeats: int) -> dict:
    from rover_dyn.bench.timing import measure

    system, q, v = _system(model_name, dense=False)  # warm-up at 1 ms, then steps of dt
    wall, cpu = {}, {}
    for name, fn in _split_parts(system, q, v, integrator, dt).items():
        system.acceleration(q, v, 0.0)  # the state every part starts from
        t = measure(fn, min_time, repeats)
        wall[name], cpu[name] = 1e6 * t["median_s"], 1e6 * t["cpu_median_s"]
    integral = system.controller.integral.copy()
    n = RUN_LOOP_STEPS
    rule = system.jacobian_reuse

    def loop(reuse):
        out, out_cpu = [], []
        system.jacobian_reuse = reuse
        try:
            for _ in range(repeats):
                system.controller.integral[:] = integral
                t0, c0 = time.perf_counter(), time.process_time()
                rollout.run(system, q, v, 0.0, n * dt, dt, integrator)
                out.append(1e6 * (time.perf_counter() - t0) / n)
                out_cpu.append(1e6 * (time.process_time() - c0) / n)
        finally:
            system.jacobian_reuse = rule
        return out, out_cpu

    # the run loop around the every-step step; for implicit also with the kept linearisation
    loops, loops_cpu = loop(None)
    metrics = {
        "step_us": wall["step"],
        "cpu_step_us": cpu["step"],
        "check_state_us": wall["check_state"],
        "cpu_check_state_us": cpu["check_state"],
    }
    if integrator == "implicit":
        for name in ("acceleration", "contact_jacobians", "aba_derivatives"):
            metrics[f"{name}_us"] = wall[name]
            metrics[f"cpu_{name}_us"] = cpu[name]
        for prefix, d in (("", wall), ("cpu_", cpu)):
            metrics[f"{prefix}assembly_us"] = (
                d["linearize"] - d["acceleration"] - d["contact_jacobians"] - d["aba_derivatives"]
            )
            metrics[f"{prefix}solve_integrate_us"] = d["step"] - d["linearize"]
        metrics["kept_step_us"] = wall["kept_step"]
        metrics["cpu_kept_step_us"] = cpu["kept_step"]
        kept_loops, kept_cpu = loop(rule)
        metrics["rollout_kept_us_per_step"] = statistics.median(kept_loops)
        metrics["cpu_rollout_kept_us_per_step"] = statistics.median(kept_cpu)
    metrics["rollout_us_per_step"] = statistics.median(loops)
    metrics["cpu_rollout_us_per_step"] = statistics.median(loops_cpu)
    metrics["run_loop_us"] = metrics["rollout_us_per_step"] - wall["step"]
    metrics["cpu_run_loop_us"] = metrics["cpu_rollout_us_per_step"] - cpu["step"]
    return {
        "suite": "step",
        "keys": {"model": Path(model_name).stem, "integrator": integrator, "dt": dt},
        "metrics": metrics,
        "extra": {"rollout_us_per_step": loops, "cpu_rollout_us_per_step": loops_cpu},
    }


def step_split(model_name: str = "rover4", quick: bool = False) -> list[dict]:
    """Where one step goes, at a moving, loaded state of the seed manoeuvre (after the 1 s
    warm-up), each part timed on its own with ``bench.timing.measure`` (median [us], and
    the median CPU time ``cpu_*``): for ``implicit`` (dt = 50 ms) the step = ``linearize``
    (the acceleration of steps 1-5; the contact Jacobians,
    ``RoverSystem._contact_jacobians``; ``pin.computeABADerivatives``; the assembly of A_q,
    A_v = the rest of ``linearize``) + the linear solve and ``pin.integrate``, with a new
    linearisation (``jacobian_reuse`` off), and ``kept_step``: the step with the kept
    linearisation (:class:`rover_dyn.linearize.JacobianReuse`; ~1 us of it sets the state
    up as the continuation of the last step), and ``rollout_kept_us_per_step`` the run loop
    with the reuse on (its refreshes included); for both
    integrators ``run_loop``: the per-step cost of ``rollout.run`` (recording, divergence
    monitor, controller update) beyond the step function itself (``rollout_us_per_step``
    minus ``step_us``), and ``check_state``: the monitor's state checks at that state (run
    every step at 50 ms, every 50 steps at 1 ms)."""
    min_time, repeats = (0.02, 3) if quick else (0.05, 7)
    return [_split_one(model_name, integ, dt, min_time, repeats) for integ, dt in SPLIT_CASES]
