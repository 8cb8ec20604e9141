"""Rollout benchmark: steps/s and real-time factor at dt = 1 ms for rover4 and rocker_bogie6,
ABA (the rollout's step) against the same step with a dense mass-matrix solve (CRBA +
Cholesky, SpaceDyn's approach), measured in the same process, plus the per-stage split
(kinematics, contact law, fext + ABA, integration) and the cost per wheel.

Wall-clock steps/s are what a user sees; on a shared machine they depend on the load, so
the CPU time of the process (``time.process_time``) is reported beside them
(``cpu_steps_per_s``). Method: each case runs the seed's manoeuvre (δ = 15° front steering, ω = 0.4 rad/s on
jfr2007) for a warm-up second, then ``repeats`` timed runs of ``steps`` steps from the same
state; the median is reported. One greppable line per case:

    bench-rollout model=rover4 solver=aba steps_per_s=... rtf=... us_per_step=...

Called by ``rover-dyn bench rollout`` (``run_benchmark``) or directly:
``python benchmarks/bench_rollout.py [--steps N] [--repeats R] [--out results.json]``.
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from rover_dyn import rollout
from rover_dyn.dynamics import dense_solve

REPO = Path(__file__).resolve().parents[1]
MODELS = ("urdf/rover4.urdf", "urdf/rocker_bogie6.urdf")


class DenseRoverSystem(rollout.RoverSystem):
    """The same step with eq. (19) solved densely: H (CRBA), C (RNEA), Σ Jᵀ f, Cholesky."""

    def acceleration(self, q, v, t):
        tau = self.joint_torques(q, v, t)
        self.wheel_wrenches(q, v)
        return dense_solve(self.model, self.data, q, v, tau, self.fext)


def _system(urdf: str, dense: bool):
    sc = rollout.Scenario(urdf=str(REPO / urdf) if not Path(urdf).is_absolute() else urdf,
                          steer_deg=15.0, wheel_speed_rad_s=0.4, dt=1e-3)
    system, steer = rollout.build_system(sc)
    if dense:
        system.__class__ = DenseRoverSystem
    q, v = rollout.initial_state(system, sc, steer)
    q, v, _ = rollout.run(system, q, v, 0.0, 1.0, sc.dt)  # warm-up: moving, compiled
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
    return {"steps_per_s": med, "rtf": med * dt, "us_per_step": 1e6 / med,
            "spread_steps_per_s": [min(rates), max(rates)],
            "cpu_steps_per_s": cpu, "cpu_us_per_step": 1e6 / cpu}


def stage_split(system, q, v, dt: float, steps: int) -> dict:
    """Mean time per step [us] of each stage, by timing the stages of a semi-implicit step
    (the same calls as ``RoverSystem.acceleration`` and the integrator, unfused, so the sum
    is a little above the fused step)."""
    model = system.model
    acc = {"motor": 0.0, "kinematics": 0.0, "contact_law": 0.0, "fext": 0.0, "aba": 0.0, "integration": 0.0}
    pc = time.perf_counter
    from rover_dyn.rollout import _parents_from_wheels, _wheel_kinematics, _wrench_batch, _wrench_to_fext
    data = system.data
    for i in range(steps):
        t = i * dt
        t0 = pc()
        tau = system.joint_torques(q, v, t)
        t1 = pc()
        pin.computeJointJacobians(model, data, q)
        system.J = J = np.array(data.J)
        for k, placement in enumerate(system._placements):
            system.Hs[k] = placement.homogeneous
        _parents_from_wheels(system.Hs, q, system.drive_q, system.drive_geo, system.parent_of, system.Hp)
        _wheel_kinematics(system.Hs, J, v, system.support, system.axle_l, system.center_l, system.radius,
                          system.t_kind, system.t_par, system.t_grid, system.centers, system.frames,
                          system.VX, system.VY, system.OM, system.VN, system.sinkage, system.axles)
        t2 = pc()
        _wrench_batch(system._p, system.VX, system.VY, system.OM, system.sinkage, system.contact.nodes,
                      system.contact.weights, system.v_eps, system.Fc, system.Mc, system.slip, system.slip_angle)
        t3 = pc()
        _wrench_to_fext(system.Hs, system.Hp, system.parent_of, system.centers, system.frames, system.axles,
                        system.Fc, system.Mc, system.VN, system.sinkage, system.c_z, system.force_world,
                        system.moment_world, system.f_local, system.f_parent)
        for k, f in enumerate(system._fext_refs):
            f.vector = system.f_local[k]
        for k, f in enumerate(system._fext_parent_refs):
            f.vector = system.f_parent[k]
        t4 = pc()
        a = (pin.aba(model, data, q, v, tau, system.fext) if not isinstance(system, DenseRoverSystem)
             else dense_solve(model, data, q, v, tau, system.fext))
        t5 = pc()
        v = v + system.velocity_operator(q, v, t, dt) @ (dt * a)
        q = pin.integrate(model, q, v * dt)
        system.controller.update(dt)
        t6 = pc()
        for key, d in zip(acc, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
            acc[key] += d
    return {k: 1e6 * val / steps for k, val in acc.items()}


def run_benchmark(steps: int = 3000, repeats: int = 5, models=MODELS, dt: float = 1e-3, out=None,
                  verbose: bool = True) -> dict:
    """Measure every model with both solvers; print one line per case; optionally write JSON."""
    import numba
    import scipy

    results = {"versions": {"python": sys.version.split()[0], "pinocchio": pin.__version__, "numpy": np.__version__,
                            "numba": numba.__version__, "scipy": scipy.__version__},
               "cpu": platform.processor() or platform.machine(), "platform": platform.platform(),
               "dt": dt, "steps": steps, "repeats": repeats, "cases": []}
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    results["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    for urdf in models:
        for solver in ("aba", "dense"):
            system, q, v = _system(urdf, dense=(solver == "dense"))
            timing = time_rollout(system, q, v, dt, steps, repeats)
            split = stage_split(system, q, v, dt, min(steps, 1000))
            case = {"model": Path(urdf).stem, "solver": solver, "wheels": system.W, "nv": system.nv,
                    **timing, "stage_us": split, "us_per_wheel": timing["us_per_step"] / system.W}
            results["cases"].append(case)
            if verbose:
                print(f"bench-rollout model={case['model']} solver={solver} wheels={system.W} nv={system.nv} "
                      f"steps_per_s={timing['steps_per_s']:.0f} rtf={timing['rtf']:.1f} "
                      f"us_per_step={timing['us_per_step']:.1f} cpu_steps_per_s={timing['cpu_steps_per_s']:.0f} "
                      + " ".join(f"{k}_us={val:.1f}" for k, val in split.items()), flush=True)
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        tmp.write_text(json.dumps(results, indent=2))
        tmp.replace(out)
    return results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    run_benchmark(args.steps, args.repeats, out=args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
