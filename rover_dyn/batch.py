"""Batch rollouts: N scenarios of one vehicle stepped in lockstep (issue #15).

:func:`simulate_batch` rolls out a list of :class:`~rover_dyn.rollout.Scenario` (same
vehicle, same dt; soil, terrain, commands, integrator, duration may differ) and returns, per
scenario, exactly what :func:`~rover_dyn.rollout.simulate` returns for it, bit for bit, or
the error it raises.

How (the choices, named):

* **One run loop.** Each rover runs the unchanged :func:`~rover_dyn.rollout.simulate` in its
  own greenlet (a coroutine with its own stack, the ``greenlet`` package); its run loop
  (:data:`rover_dyn.rollout.BATCH_STEP`, set in that greenlet's context only) hands this
  module's scheduler a *block* of steps: from step i to the first step after which the loop
  has work of its own (a recorded sample, a state check, a due stability check, the last
  step; :func:`_block_end`), and waits. When every live rover waits, the scheduler steps
  them all together, one step per round, each rover at its own t = t0 + j dt with the loop's
  own (q_prev, v_prev, v_prev2) shifts, and resumes a rover when its block ends, or with
  the error its step raised (which the rover's own run loop then handles as it does alone:
  a stopped rover ends with the same error, the others go on). Setup, settling, recording,
  the state and stability checks are the rover's own code, in its own order; one greenlet
  switch per block (~10 steps at the default ``record_dt``), not per step.
* **The semi-implicit step together** (the default method, rigid terrain, a plain
  Controller: :meth:`_Scheduler._semi_round`). Per round: per rover
  ``computeJointJacobians``; ONE compiled call (:func:`_fast_stage`) for the motor torques
  and the wheel stage of all the rovers (J and the wheel placements read from Pinocchio's
  memory, the contact law, fext written into Pinocchio's memory: what
  :meth:`RoverSystem.wheel_wrenches` does alone, :func:`rover_dyn.system._wheel_stage_direct`);
  per rover ABA; the velocity operators due for a refresh refreshed together
  (:meth:`_Scheduler._refresh`: the soil Jacobians of all in one compiled call, the
  dissipative projection's ``eigh`` and products stacked, per rover ``computeMinverse``,
  the operators in one compiled call); v + S (dt a) as one stacked product; per rover
  ``pin.integrate``; ONE compiled call for the cheap checks, the static patch and the drive
  integral. The Recorder's wheel evaluation after a block's last step is made for all the
  recording rovers in one more call (:meth:`_Scheduler._pre_record`), and kept by the memo
  of ``wheel_wrenches`` for the Recorder's own call and the next step, as alone.
* **Other steps** (implicit, rk4, symplectic; a rover that is not the plain kind): the
  rover's integrator is driven as a generator of its acceleration requests
  (``Method.stages``, :func:`rover_dyn.integrators._stepper`); each round of requests runs
  ONE compiled call for the wheel stages of all (:func:`_fast_stage` for the rovers it can
  take, else :func:`_stage_batch` with the fext handed over per rover), per rover ABA.
* **Bit for bit.** Every floating-point operation is the one the rover does alone, on the
  same inputs, in the same order: the compiled kernels are the same functions (numba does
  not reassociate without fastmath); a stacked NumPy operation is elementwise, or makes per
  matrix the LAPACK/BLAS call the rover makes on its own matrix, with the same layout
  (``eigh`` per matrix, ``matmul`` per matrix: gemv with each S in the Fortran layout
  ``np.linalg.inv`` gives it, gemm for the projection). Only the interleaving between rovers
  differs, and rovers share no state. ``tests/test_batch.py`` compares every trajectory
  array.
* **Not batched** (run per rover, still bit for bit): a deformable terrain (its soil memory
  has its own wheel stage and grid update, :mod:`rover_dyn.rutting`), a method without
  ``stages``, a system whose compiled arguments have another type than the others' (its own
  group, one call per group), the stability estimates, the implicit method's step after its
  acceleration (its kept or renewed linearisation).
* **Where the time goes** (N = 64, the bench's manoeuvre, pinned, process CPU per
  rover-step, measured 2026-12-15 by timing each call): of ~27-30 µs, the torques and
  wheel stage (:func:`_fast_stage`) 7.3-7.6 µs, the operator refreshes 7.1-7.4 µs (every
  step while settling, then every 20 ms: soil Jacobians 3.0, ``eigh`` 1.8, the operator
  0.8, ``computeMinverse`` 0.5, the rest NumPy stacking), ABA 4.3, :func:`_after_step` 1.7,
  ``computeJointJacobians`` 1.1, ``pin.integrate`` 0.8, the Recorder's wheel evaluation and
  sample 1.3, the rounds' Python ~3-5 µs. Alone (``simulate``, ~33 µs): the wheel stage
  8.4, ``velocity_operator`` 11.2, ABA 3.8, ``after_step`` 2.2. The compiled and Pinocchio
  arithmetic made as alone is ~23 µs of the batch's rover-step: bit for bit, its ceiling
  is ~33 / 23 ≈ 1.4x, not 3x. The batch removes Python dispatch, not arithmetic.

Refused: scenarios of different vehicles (URDF, roles, wheel dimensions) or time steps
(:class:`~rover_dyn.errors.ParameterError`).
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence

import numba
import numpy as np
import pinocchio as pin
from numba.typed import List

from . import rollout
from .control import Controller, MotorGains, _integrate_error, _motor_torques
from .divergence import Monitor
from .errors import ParameterError, RoverDynError
from .integrators import semi_implicit_stages
from .linearize import _implicit_operator, _soil_jacobians, _sym_upper_matmul
from .system import (
    REFRESH_INTERVAL_S,
    RoverSystem,
    _patch_velocity,
    _same_state,
    _stick_damping,
    _store_state,
    _wheel_stage,
    _wheel_stage_direct,
)
from .terramechanics.slip import _patch_update
from .trajectory import Trajectory

__all__ = ["simulate_batch"]


@numba.njit(cache=True, inline="always")
def _rover_torques(ctrl, q, v, active):
    """:func:`rover_dyn.control._motor_torques` of one rover from its controller tuple."""
    w_ref, d_ref, dv, sign, kp, ki, integ, dlim, sv, sq, skp, skd, slim, ci, cf, tau, err, dsat, ssat = ctrl
    _motor_torques(
        q, v, active, w_ref, d_ref, dv, sign, kp, ki, integ, dlim, sv, sq, skp, skd, slim, ci, cf, tau, err, dsat, ssat
    )


@numba.njit(cache=True)
def _stage_batch(stages, works, ctrls, Qs, Vs, Js, todo, torque, active, codes, lows):
    """One acceleration round's compiled part for the rovers ``todo`` (slots): the motor
    torques where ``torque[m]`` (:func:`rover_dyn.control._motor_torques`, active
    ``active[m]``), then the wheel stage (:func:`rover_dyn.system._wheel_stage`: kinematics →
    contact law → fext), each rover with its own arguments: the same compiled functions, on
    the same inputs, as :meth:`RoverSystem.acceleration` of one rover."""
    for m in range(todo.shape[0]):
        i = todo[m]
        q = Qs[i]
        v = Vs[i]
        if torque[m]:
            _rover_torques(ctrls[i], q, v, active[m])
        geometry, terrain, law = stages[i]
        kin, wr = works[i]
        code, low = _wheel_stage(geometry, terrain, law, q, v, Js[i], kin, wr)
        codes[m] = code
        lows[m] = low


@numba.njit(cache=True)
def _fast_stage(stages, works, ctrls, views, data_js, Js, todo, Q, V, stage, torque, active, codes, lows):
    """One step's compiled part for the semi-implicit rovers ``todo`` (slots) at Q[m], V[m]:
    where ``torque[m]`` the motor torques (:func:`rover_dyn.control._motor_torques`, active
    ``active[m]``), then,
    where ``stage[m]``, what :meth:`RoverSystem.wheel_wrenches` does after
    ``computeJointJacobians`` on rigid terrain: J <- data.J (``data_js``: arrays over
    Pinocchio's memory), :func:`rover_dyn.system._wheel_stage_direct` (the wheel placements
    from ``data.oMi``, the wheel stage, the fext into Pinocchio's memory where it succeeded).
    The same compiled functions, on the same inputs, as one rover's acceleration."""
    for m in range(todo.shape[0]):
        i = todo[m]
        q = Q[m]
        v = V[m]
        if torque[m]:
            _rover_torques(ctrls[i], q, v, active[m])
        if not stage[m]:
            continue
        J = Js[i]
        dJ = data_js[i]
        for c in range(J.shape[1]):
            for r in range(J.shape[0]):
                J[r, c] = dJ[r, c]
        geometry, terrain, law = stages[i]
        kin, wr = works[i]
        codes[m], lows[m] = _wheel_stage_direct(geometry, terrain, law, q, v, J, kin, wr, views[i])


def _group_fast_stage(group, todo, Q, V, stage, torque, active):
    """:func:`_fast_stage` over a group's compiled arguments for the slots ``todo`` at Q, V;
    returns its (codes, lows)."""
    codes = np.zeros(todo.shape[0], dtype=np.int64)
    lows = np.zeros(todo.shape[0], dtype=np.bool_)
    _fast_stage(
        group.stages,
        group.works,
        group.ctrls,
        group.views,
        group.data_js,
        group.Js,
        todo,
        Q,
        V,
        stage,
        torque,
        active,
        codes,
        lows,
    )
    return codes, lows


@numba.njit(cache=True)
def _refresh_soil(jacs, todo, with_h, exact, dQ_dq, dQ_dv):
    """The soil part of :meth:`RoverSystem._contact_jacobians` (into zeroed dQ_dq[r],
    dQ_dv[r]) for the rovers ``todo`` (slots): :func:`rover_dyn.linearize._soil_jacobians`
    and :func:`rover_dyn.system._stick_damping` on each rover's wheel state."""
    for r in range(todo.shape[0]):
        J, support, P, C, p, VX, VY, OM, H, Fc, radius, u, wq, stick, patch, v_eps, c_z = jacs[todo[r]]
        _soil_jacobians(
            J,
            support,
            P,
            C,
            p,
            VX,
            VY,
            OM,
            H,
            Fc[:, 2].copy(),
            radius,
            u,
            wq,
            v_eps,
            c_z,
            with_h,
            dQ_dq[r],
            dQ_dv[r],
            exact,
            patch,
            stick,
        )
        _stick_damping(J, support, P, C, radius, stick, dQ_dv[r])


@numba.njit(cache=True)
def _refresh_operator(minvs, todo, D, K, dt, S_all):
    """The rest of :meth:`RoverSystem.velocity_operator`'s refresh for the rovers ``todo``
    (slots), after ``computeMinverse``: D[r] += K[r] (the motors' ∂τ/∂v), then
    S_all[:, :, r] <- (I − dt Minv D[r])⁻¹ (:func:`rover_dyn.linearize._sym_upper_matmul`,
    :func:`rover_dyn.linearize._implicit_operator`)."""
    for r in range(todo.shape[0]):
        B = D[r]
        Kr = K[r]
        n = B.shape[0]
        for i in range(n):
            for j in range(n):
                B[i, j] += Kr[i, j]
        S_all[:, :, r] = _implicit_operator(_sym_upper_matmul(minvs[todo[r]], B), dt)


@numba.njit(cache=True)
def _after_step(posts, ctrls, spins, V, Js, todo, patch, update, dt, ok):
    """After a step to V[m], for the rovers ``todo`` (slots): the cheap checks of
    :meth:`~rover_dyn.divergence.Monitor.check_step` (finite v, no wheel beyond its spin
    bound; ``ok[m]``), then for those that pass the static patch where ``patch[m]``
    (:meth:`RoverSystem.advance_patch`) and the drive integral where ``update[m]``
    (:meth:`~rover_dyn.control.Controller.update`): the same compiled kernels."""
    for m in range(todo.shape[0]):
        i = todo[m]
        v = V[m]
        good = True
        for x in v:
            if not np.isfinite(x):
                good = False
        spin_idx, bound = spins[i]
        for k in range(spin_idx.shape[0]):
            if abs(v[spin_idx[k]]) > bound[k]:
                good = False
        ok[m] = good
        if not good:
            continue
        if patch[m]:
            support, radius, P, C, ux, uy, jp, h, stick = posts[i]
            _patch_velocity(Js[i], support, P, C, radius, v, ux, uy)
            _patch_update(jp, ux, uy, h, stick, dt)
        if update[m]:
            c = ctrls[i]
            _integrate_error(c[6], c[16], c[17], dt)


class _Group:
    """Rovers whose compiled arguments have one type: typed lists of them, by slot."""

    def __init__(self, fast: bool, soil: bool):
        self.fast = fast  # its rovers' semi-implicit steps go through _fast_stage
        self.soil = soil  # and their velocity operators are refreshed together (_refresh)
        self.stages, self.works, self.ctrls, self.posts, self.spins = List(), List(), List(), List(), List()
        self.Qs, self.Vs, self.Js = List(), List(), List()
        self.views, self.data_js = List(), List()  # of a fast group
        self.jacs, self.minvs = List(), List()  # of its rovers with soil (the operator's refresh)
        #: the rovers' velocity operators S by slot, each in the layout of the rover's own S
        self.S_stack = np.empty((0, 0, 0))


def _data_j(system: RoverSystem):
    """``system.data.J`` as an array kept across steps (each read is an array over the same
    memory, which ``computeJointJacobians`` fills), or None when two reads do not give the
    same memory in the layout np.array(data.J) has."""
    a, b = system.data.J, system.data.J
    if a.__array_interface__ != b.__array_interface__ or a.shape != (6, system.nv) or not a.flags.f_contiguous:
        return None
    return a


def _signature(x):
    """What numba's type of ``x`` is made of, for the group key (``numba.typeof`` of these
    nested tuples costs ~1 ms a rover): per array its dtype, ndim, layout (C, F or A, in
    numba's order of the checks), writeable and aligned flags; per tuple its items'; else the
    Python type. Equal signatures give equal numba types."""
    if isinstance(x, tuple):
        return tuple(_signature(item) for item in x)
    if isinstance(x, np.ndarray):
        f = x.flags
        layout = "C" if f.c_contiguous else "F" if f.f_contiguous else "A"
        return (x.dtype.str, x.ndim, layout, f.writeable, f.aligned)
    return type(x).__name__


def _jac_args(system: RoverSystem, J) -> tuple:
    """The arguments of :func:`_refresh_soil` for one rover (its work arrays, J its slot's)."""
    u, wq = system._jacobian_rule
    P, C, H = system.centers, system.frames, system.sinkage
    return (J, system.support, P, C, system._p, system.VX, system.VY, system.OM, H, system.Fc, system.radius, u, wq) + (
        system.stick,
        system.patch,
        system.v_eps,
        system.c_z,
    )


def _fast_capable(system: RoverSystem) -> bool:
    """The rover's semi-implicit step can go through :func:`_fast_stage`: rigid terrain with
    Pinocchio's memory views (:func:`rover_dyn.system._pinocchio_views`), a plain Controller,
    none of the step's methods replaced on the instance."""
    names = (
        "joint_torques",
        "wheel_wrenches",
        "velocity_operator",
        "advance_patch",
        "after_step",
        "_apply_wheel_stage",
    )
    return (
        system._views is not None
        and system._aba_views is not None
        and type(system.controller) is Controller
        and _data_j(system) is not None
        and not any(_overrides(system, name) for name in names)
    )


class _Slot:
    """A rover's place in its group: its buffers (the arrays the typed lists hold)."""

    def __init__(self, group: _Group, system: RoverSystem, key: str):
        self.group, self.system, self.index = group, system, len(group.stages)
        self.fast = group.fast
        nq, nv = system.model.nq, system.nv
        self.q, self.v = np.zeros(nq), np.zeros(nv)
        self.J = np.zeros((6, nv), order="F")  # the layout of np.array(data.J)
        #: the slot's entry in group.jacs (the refresh of the velocity operator), or None
        self.jac = _jac_args(system, self.J) if group.soil else None
        self.S_src = None  # the operator whose numbers group.S_stack[index] holds
        # the rover's own objects its step passes to Pinocchio (never rebound on a system)
        self.model, self.data, self.fext, self.solve = system.model, system.data, system.fext, system._solve
        if group.fast:
            stack = np.empty((self.index + 1, nv, nv)).transpose(0, 2, 1)
            if self.index:
                stack[: self.index] = group.S_stack
            group.S_stack = stack
            group.views.append(system._views)
            group.data_js.append(_data_j(system))
            group.minvs.append(system._aba_views[2])
            if self.jac is not None:
                group.jacs.append(self.jac)
        ctrl = system.controller
        #: the motor torques in the compiled round (a Controller as rollout builds it)
        self.ctrl = ctrl if type(ctrl) is Controller and not _overrides(system, "joint_torques") else None
        c = self.ctrl or _NO_CONTROLLER
        self.w_ref, self.d_ref = np.zeros(len(c.drive_v)), np.zeros(len(c.steer_v))
        self._refs = (None, None)
        self.ctrl_args = self._ctrl_args(c)
        self.monitor = None
        self.plain_monitor = False  # the run's Monitor is divergence.Monitor (its check_step compiled here)
        #: the static patch advanced in the compiled pass (RoverSystem.advance_patch, with soil)
        self.patch = system.contact is not None and not _overrides(system, "advance_patch")
        group.stages.append(system._stage_args)
        group.works.append(system._work_args)
        group.ctrls.append(self.ctrl_args)
        ux, uy = system._u
        group.posts.append(
            (
                system.support,
                system.radius,
                system.centers,
                system.frames,
                ux,
                uy,
                system.patch,
                system.sinkage,
                system.stick,
            )
        )
        group.spins.append((np.zeros(0, dtype=np.int64), np.zeros(0)))
        group.Qs.append(self.q)
        group.Vs.append(self.v)
        group.Js.append(self.J)

    def _ctrl_args(self, c) -> tuple:
        g = c.gains
        return (
            self.w_ref,
            self.d_ref,
            c.drive_v,
            c.spin_sign,
            float(g.drive_kp),
            float(g.drive_ki),
            c.integral,
            c.drive_limit,
            c.steer_v,
            c.steer_q,
            float(g.steer_kp),
            float(g.steer_kd),
            c.steer_limit,
            c._cpl_i,
            c._cpl_f,
            c.tau,
            c._err,
            c._drive_sat,
            c._steer_sat,
        )

    def torque_in_round(self, t: float) -> bool:
        """Ready the references at t for the compiled torques (what Controller.torque uses);
        False where this rover's torques are computed by its own joint_torques."""
        c = self.ctrl
        if c is None:
            return False
        args = self.ctrl_args
        if args[6] is not c.integral or args[15] is not c.tau:  # rebound by someone: rebuild
            self.ctrl_args = args = self._ctrl_args(c)
            self.group.ctrls[self.index] = args
        if c._constant:
            refs = (c._w_ref, c._d_ref)
            if refs[0] is self._refs[0] and refs[1] is self._refs[1]:
                return True
            self._refs = refs
        else:
            refs = c.references(t)
            self._refs = (None, None)
        self.w_ref[:] = refs[0]
        self.d_ref[:] = refs[1]
        return True

    def watch(self, monitor) -> None:
        """The spin bound of the run's Monitor (a new one per run of the rollout)."""
        if monitor is not self.monitor:
            self.monitor = monitor
            self.plain_monitor = type(monitor).check_step is Monitor.check_step
            if self.plain_monitor:
                self.group.spins[self.index] = (monitor.spin_idx, monitor.spin_bound)


class _NoController:
    """Stand-in arrays of a rover without a batched Controller (never used by the kernels)."""

    drive_v = steer_v = steer_q = np.zeros(0, dtype=np.int64)
    _cpl_i = np.zeros((0, 4), dtype=np.int64)
    spin_sign = integral = drive_limit = steer_limit = tau = _err = np.zeros(0)
    _cpl_f = np.zeros((0, 4))
    _drive_sat = _steer_sat = np.zeros(0, dtype=np.bool_)
    gains = MotorGains()


_NO_CONTROLLER = _NoController()


def _overrides(system, name: str) -> bool:
    return name in vars(system) or getattr(type(system), name) is not getattr(RoverSystem, name)


class _Done:
    """What a rover's greenlet returns: its Trajectory or the error simulate raised."""

    def __init__(self, value):
        self.value = value


class _Block:
    """A rover's run of steps j = i .. stop of its run loop (:data:`rover_dyn.rollout.BATCH_STEP`):
    its state and the loop's variables, shifted before each step as the loop shifts them."""

    __slots__ = (
        "record",
        "system",
        "monitor",
        "slot",
        "fast",
        "q",
        "v",
        "q_prev",
        "v_prev",
        "v_prev2",
        "t0",
        "t",
        "j",
        "stop",
        "dt",
    )

    def result(self, exc) -> tuple:
        return self.q_prev, self.v_prev2, self.v_prev, self.q, self.v, self.j, exc


def _block_end(monitor, i: int, n: int, record_every: int, check_every: int) -> int:
    """The first step j >= i after which rollout.run has work: a recorded sample
    (``(j + 1) % record_every == 0``), a state check (``(j + 1) % check_every == 0``), the
    last step, or a due stability check (:meth:`Monitor.check_stability`: j % every == offset;
    any step for another check_stability)."""
    end = n - 1
    if record_every:
        end = min(end, (i + record_every) // record_every * record_every - 1)
    end = min(end, (i + check_every) // check_every * check_every - 1)
    if type(monitor).check_stability is not Monitor.check_stability:
        return i
    if monitor._offset >= 0:
        end = min(end, i + (monitor._offset - i) % monitor._every)
    return end


class _Scheduler:
    def __init__(self):
        self.groups: dict = {}
        self.slots: dict = {}  # id(system) -> _Slot or None (not batched)

    # ---------------- the rover side (runs in the rover's greenlet)
    def rover(self, scenario):
        rollout.BATCH_STEP.set(self.block)
        try:
            return _Done(rollout.simulate(scenario))
        except RoverDynError as exc:
            return _Done(exc)

    def block(self, system, monitor, q, v, v_prev, t0, i, n, dt, record_every, check_every):
        """The run loop's steps i .. (its next work) in a batch: wait for the scheduler."""
        b = _Block()
        b.system, b.monitor, b.q, b.v, b.v_prev, b.t0, b.j, b.dt = system, monitor, q, v, v_prev, t0, i, dt
        b.stop = _block_end(monitor, i, n, record_every, check_every)
        b.slot = slot = self.slot_of(system)
        if slot is not None:
            slot.watch(monitor)
        b.fast = slot is not None and slot.fast and slot.plain_monitor and monitor.method.stages is semi_implicit_stages
        # the loop records after the block's last step (its Recorder evaluates the wheels there)
        b.record = slot is not None and slot.fast and record_every > 0 and (b.stop + 1) % record_every == 0
        return self.main.switch(b)

    # ---------------- the scheduler side (the calling greenlet)
    def run(self, scenarios) -> list:
        from greenlet import getcurrent, greenlet

        self.main = getcurrent()
        results: list = [None] * len(scenarios)
        blocks: dict = {}
        rovers = [greenlet(self.rover) for _ in scenarios]

        def resume(k, value):
            out = rovers[k].switch(value)
            if isinstance(out, _Done):
                results[k] = out.value
                blocks.pop(k, None)
            else:
                blocks[k] = out

        for k, scenario in enumerate(scenarios):
            resume(k, scenario)
        while blocks:
            live = list(blocks.items())
            ending = []
            for (k, b), res in zip(live, self.steps([b for _, b in live])):
                if type(res) is tuple:
                    b.q, b.v = res
                    if b.j < b.stop:
                        b.j += 1
                        continue
                    ending.append((k, b, None))
                else:
                    ending.append((k, b, res))
            recording = [b for _, b, exc in ending if exc is None and b.record]
            if recording:
                self._pre_record(recording)
            for k, b, exc in ending:
                resume(k, b.result(exc))
        return results

    @staticmethod
    def _pre_record(blocks: list) -> None:
        """The wheel evaluation the rovers' Recorders make after their blocks' last steps
        (:meth:`RoverSystem.wheel_wrenches` at the new (q, v)) in one :func:`_fast_stage` call
        per group (no torques, as wheel_wrenches), its memo set so that the Recorder's own
        call finds it (and the next step after it, as alone). A wheel stage that fails sets
        no memo: the Recorder evaluates again and raises its error, as alone."""
        groups: dict = {}
        for b in blocks:
            groups.setdefault(id(b.slot.group), (b.slot.group, []))[1].append(b)
        cjj = pin.computeJointJacobians
        for group, members in groups.values():
            for b in members:
                cjj(b.slot.model, b.slot.data, b.q)
            ones = np.ones(len(members), dtype=np.bool_)
            codes, lows = _group_fast_stage(
                group,
                np.array([b.slot.index for b in members], dtype=np.int64),
                np.array([b.q for b in members]),
                np.array([b.v for b in members]),
                ones,
                ~ones,
                ones,
            )
            for b, code, low in zip(members, codes.tolist(), lows.tolist()):
                system = b.slot.system
                system.low_speed = low
                system.J = b.slot.J
                if code:
                    continue
                if system._tow:
                    system._apply_tow()
                system._memo_ok = _store_state(b.q, b.v, system._memo_q, system._memo_v)

    def slot_of(self, system) -> _Slot | None:
        """The slot of a system (made on first sight), None where it is not batched."""
        slot = self.slots.get(id(system), False)
        if slot is False:
            slot = None
            # a deformable terrain's wheels each have their own soil memory (rover_dyn.rutting):
            # its own stage and grid update, run per rover (still in lockstep)
            plain = getattr(system, "soil_memory", None) is None
            if plain and type(system) is RoverSystem and not _overrides(system, "acceleration"):
                fast = _fast_capable(system)
                soil = fast and system.contact is not None and not _overrides(system, "stiff_velocity_jacobian")
                args = (system._stage_args, system._work_args)
                if fast:
                    args += (system._views, _data_j(system), system._aba_views[2])
                if soil:
                    args += (_jac_args(system, np.zeros((6, system.nv), order="F")),)
                key = ("fast " if fast else "") + ("soil " if soil else "") + repr(_signature(args))
                group = self.groups.get(key)
                if group is None:
                    group = self.groups[key] = _Group(fast, soil)
                slot = _Slot(group, system, key)
            self.slots[id(system)] = slot
        return slot

    def steps(self, blocks: list) -> list:
        """Step j of every block (its t and the run loop's shifts set here): the result
        (q, v) or the exception the step raised, per block. The semi-implicit steps of fast slots go through
        :meth:`_semi_round` (per group), the others through :meth:`generic_steps`."""
        out: list = [None] * len(blocks)
        fast: dict = {}
        generic: dict = {}
        for m, b in enumerate(blocks):
            b.t = b.t0 + b.j * b.dt  # the run loop's t and shift before step j
            b.q_prev, b.v_prev2, b.v_prev = b.q, b.v_prev, b.v
            if b.fast:
                fast.setdefault(id(b.slot.group), (b.slot.group, []))[1].append(m)
            else:
                generic[m] = (b.system, b.monitor, b.q, b.v, b.t, b.dt)
        for group, ms in fast.values():
            self._semi_round(group, [blocks[m] for m in ms], ms, out)
        if generic:
            for m, res in self.generic_steps(generic).items():
                out[m] = res
        return out

    def _semi_round(self, group: _Group, blocks: list, ms: list, out: list) -> None:
        """One semi-implicit step (:func:`rover_dyn.integrators.semi_implicit_euler`, then
        the rest of :func:`rover_dyn.rollout.advance`) of the fast rovers ``blocks`` of one
        group: per rover ``computeJointJacobians``, one :func:`_fast_stage` call for the
        torques and wheel stages of all, per rover ABA, the velocity operators to refresh
        together (:meth:`_refresh`), v + S (dt a) per rover's S, ``pin.integrate`` per rover,
        one :func:`_after_step` call; the rover's own arithmetic, elementwise parts stacked."""
        cjj = pin.computeJointJacobians
        todo, active, stage = [], [], []
        for b in blocks:
            slot = b.slot
            system = slot.system
            todo.append(slot.index)
            slot.torque_in_round(b.t)
            active.append(slot.ctrl.active)
            if system._memo_ok and _same_state(b.q, b.v, system._memo_q, system._memo_v):
                # the state the recorder evaluated (RoverSystem.wheel_wrenches' memo): its
                # wheel stage and fext are kept, as alone
                stage.append(False)
                slot.J[:] = system.J
            else:
                stage.append(True)
                cjj(slot.model, slot.data, b.q)
            system._memo_ok = False
            system.J = slot.J
        V = np.array([b.v for b in blocks])
        codes, lows = _group_fast_stage(
            group,
            np.array(todo, dtype=np.int64),
            np.array([b.q for b in blocks]),
            V,
            np.array(stage, dtype=np.bool_),
            np.ones(len(blocks), dtype=np.bool_),
            np.array(active, dtype=np.bool_),
        )
        codes_l, lows_l = codes.tolist(), lows.tolist()
        dt = blocks[0].dt
        every = max(1, int(round(REFRESH_INTERVAL_S / dt)))
        good, accs, stale = [], [], []
        stack = group.S_stack
        for m, b in enumerate(blocks):
            slot = b.slot
            system = slot.system
            try:
                if stage[m]:
                    system.low_speed = lows_l[m]
                    if codes_l[m] or system._tow:
                        system._apply_wheel_stage(codes_l[m], fext_set=True)
                # ABA with the controller's tau (ctrl_args[15], kept current by torque_in_round)
                accs.append(slot.solve(slot.model, slot.data, b.q, b.v, slot.ctrl_args[15], slot.fext))
            except Exception as exc:  # noqa: BLE001 - handed to the rover, raised there
                out[ms[m]] = exc
                continue
            good.append(m)
            # RoverSystem.velocity_operator's test: refreshed, or one step older
            S = system._S
            if (
                S is None
                or system._S_dt != dt
                or system._S_age >= (1 if system.low_speed else (system.refresh_every or every))
            ):
                stale.append((m, b))
            else:
                system._S_age += 1
                if S is not slot.S_src:  # a new operator: its numbers into the group's stack
                    stack[slot.index] = S
                    slot.S_src = S
        if not good:
            return
        if len(good) < len(blocks):
            V = V[good]
        A = dt * np.array(accs)  # dt a of each rover
        if stale:
            self._refresh(group, stale, dt, out, ms)
            done = [n for n, m in enumerate(good) if out[ms[m]] is None]
            if len(done) < len(good):
                V, A = V[done], A[done]
                good = [good[n] for n in done]
                if not good:
                    return
        rows = [todo[m] for m in good]
        if rows == list(range(stack.shape[0])):  # every rover of the group, in slot order: its stack
            Ss = stack
        else:
            nv = V.shape[1]
            Ss = np.empty((len(good), nv, nv)).transpose(0, 2, 1)  # each S in its own (Fortran) layout
            np.take(stack, rows, axis=0, out=Ss)
        Vn = V + np.matmul(Ss, A[:, :, None])[:, :, 0]  # v + S (dt a): per rover the BLAS call of S @ x
        DQ = Vn * dt
        integrate = pin.integrate
        qs = []
        idx, patch, update = [], [], []
        for m, dq in zip(good, DQ):
            b = blocks[m]
            slot = b.slot
            idx.append(slot.index)
            try:
                qs.append(integrate(slot.model, b.q, dq))
            except Exception as exc:  # noqa: BLE001
                out[ms[m]] = exc
                qs.append(None)
                patch.append(False)
                update.append(False)
                continue
            patch.append(slot.patch)
            update.append(active[m])
        ok = np.zeros(len(good), dtype=np.bool_)
        _after_step(
            group.posts,
            group.ctrls,
            group.spins,
            Vn,
            group.Js,
            np.array(idx, dtype=np.int64),
            np.array(patch, dtype=np.bool_),
            np.array(update, dtype=np.bool_),
            dt,
            ok,
        )
        for n, (m, q_next, passed, v_next) in enumerate(zip(good, qs, ok.tolist(), Vn)):
            if q_next is None:
                continue
            if not passed:
                b = blocks[m]
                self._after_step_alone(b.slot.system, b.monitor, q_next, v_next, b.dt, ms[m], out)
                continue
            if not patch[n]:
                b = blocks[m]
                b.slot.system.advance_patch(v_next, b.dt)
            out[ms[m]] = (q_next, v_next)

    @staticmethod
    def _refresh(group: _Group, stale: list, dt: float, out: list, ms: list) -> None:
        """:meth:`RoverSystem.velocity_operator`'s refresh of the rovers ``stale`` ((m,
        block), after their ABA): S = (I − dt H⁻¹ (D(∂Q_soil/∂v) + ∂τ/∂v))⁻¹ of
        :meth:`RoverSystem.stiff_velocity_jacobian` with the soil Jacobians of all in one
        call (:func:`_refresh_soil`), :func:`rover_dyn.system.dissipative_part` stacked (one
        ``eigh`` over all: the same LAPACK call per matrix), per rover ``computeMinverse``, and
        :func:`_refresh_operator`. A rover without soil or with a non-finite Jacobian takes
        its own velocity_operator."""
        alone = [(m, b) for m, b in stale if b.slot.jac is None]
        stale = [(m, b) for m, b in stale if b.slot.jac is not None]
        if stale:
            R = len(stale)
            nv = stale[0][1].slot.system.nv
            idx = np.array([b.slot.index for _, b in stale], dtype=np.int64)
            dQ_dq, B = np.zeros((R, nv, nv)), np.zeros((R, nv, nv))
            _refresh_soil(group.jacs, idx, False, False, dQ_dq, B)
            finite = np.isfinite(B).all(axis=(1, 2)).tolist()
            if not all(finite):
                alone += [item for item, f in zip(stale, finite) if not f]
                keep = [r for r, f in enumerate(finite) if f]
                stale = [stale[r] for r in keep]
                B, idx = B[keep], idx[keep]
        if stale:
            try:
                lam, V = np.linalg.eigh(0.5 * (B + B.transpose(0, 2, 1)))
            except np.linalg.LinAlgError:  # each rover on its own (its own error)
                alone += stale
                stale = []
        if stale:
            lo, hi = lam[:, 0].tolist(), lam[:, -1].tolist()
            proj = [r for r in range(len(stale)) if not hi[r] <= 1e-9 * max(1.0, -lo[r])]
            if proj:
                Vp, Bp = V[proj], B[proj]
                lp = np.minimum(lam[proj], 0.0)
                B[proj] = (Vp * lp[:, None, :]) @ Vp.transpose(0, 2, 1) + 0.5 * (Bp - Bp.transpose(0, 2, 1))
            K = np.array([b.slot.system.controller.velocity_jacobian() for _, b in stale])
            for _, b in stale:
                system = b.slot.system
                pin.computeMinverse(system.model, system.data, b.q)
            S_all = np.empty((nv, nv, len(stale)), order="F")  # each S in the layout np.linalg.inv gives
            _refresh_operator(group.minvs, idx, B, K, dt, S_all)
            stack = group.S_stack
            for r, (_, b) in enumerate(stale):
                slot = b.slot
                system = slot.system
                system._S = slot.S_src = S_all[:, :, r]
                stack[slot.index] = system._S
                system._S_dt = dt
                system._S_age = 1
                system.jacobian_refreshes += 1
        for m, b in alone:
            slot = b.slot
            try:
                slot.S_src = slot.system.velocity_operator(b.q, b.v, b.t, dt)
            except Exception as exc:  # noqa: BLE001 - handed to the rover, raised there
                out[ms[m]] = exc
                continue
            group.S_stack[slot.index] = slot.S_src

    def accelerations(self, items: list) -> list:
        """``system.acceleration(q, v, t)`` of each item (system, q, v, t) in order, the
        compiled parts in one call per group. Returns a or the exception raised, per item."""
        out: list = [None] * len(items)
        rounds: dict = {}
        fast: dict = {}
        for n, (system, q, v, t) in enumerate(items):
            slot = self.slot_of(system)
            if slot is None:
                try:
                    out[n] = system.acceleration(q, v, t)
                except Exception as exc:  # noqa: BLE001 - handed to the rover, raised there
                    out[n] = exc
                continue
            torque = slot.torque_in_round(t)
            tau = system.controller.tau if torque else system.joint_torques(q, v, t)
            if slot.fast:  # through _fast_stage, as the semi-implicit rounds (a Controller's torques)
                stage = not (system._memo_ok and _same_state(q, v, system._memo_q, system._memo_v))
                if stage:
                    pin.computeJointJacobians(slot.model, slot.data, q)
                else:  # the state the recorder evaluated: kept, as alone
                    slot.J[:] = system.J
                system._memo_ok = False
                system.J = slot.J
                fast.setdefault(id(slot.group), (slot.group, []))[1].append((n, slot, stage, tau))
                continue
            system._memo_ok = False  # its work arrays are refilled here, not by wheel_wrenches
            system._joint_kinematics(q, slot.J)
            slot.q[:] = q
            slot.v[:] = v
            rounds.setdefault(id(slot.group), (slot.group, []))[1].append((n, slot, torque, tau))
        for group, members in fast.values():
            codes, lows = _group_fast_stage(
                group,
                np.array([member[1].index for member in members], dtype=np.int64),
                np.array([items[member[0]][1] for member in members]),
                np.array([items[member[0]][2] for member in members]),
                np.array([member[2] for member in members], dtype=np.bool_),
                np.ones(len(members), dtype=np.bool_),
                np.array([member[1].ctrl.active for member in members], dtype=np.bool_),
            )
            codes_l, lows_l = codes.tolist(), lows.tolist()
            for m, (n, slot, stage, tau) in enumerate(members):
                system, q, v, _t = items[n]
                try:
                    if stage:
                        system.low_speed = lows_l[m]
                        if codes_l[m] or system._tow:
                            system._apply_wheel_stage(codes_l[m], fext_set=True)
                    out[n] = slot.solve(slot.model, slot.data, q, v, tau, slot.fext)
                except Exception as exc:  # noqa: BLE001 - handed to the rover, raised there
                    out[n] = exc
        for group, members in rounds.values():
            todo = np.array([member[1].index for member in members], dtype=np.int64)
            torques = np.array([member[2] for member in members], dtype=np.bool_)
            active = np.array([member[2] and member[1].ctrl.active for member in members], dtype=np.bool_)
            codes = np.zeros(len(members), dtype=np.int64)
            lows = np.zeros(len(members), dtype=np.bool_)
            _stage_batch(
                group.stages, group.works, group.ctrls, group.Qs, group.Vs, group.Js, todo, torques, active, codes, lows
            )
            for m, (n, _slot, _, tau) in enumerate(members):
                system, q, v, _t = items[n]
                system.low_speed = bool(lows[m])
                try:
                    system._apply_wheel_stage(int(codes[m]))
                    out[n] = system._solve(system.model, system.data, q, v, tau, system.fext)
                except Exception as exc:  # noqa: BLE001 - handed to the rover, raised there
                    out[n] = exc
        return out

    def generic_steps(self, requests: dict) -> dict:
        """:func:`rover_dyn.rollout.advance` of every request i -> (system, monitor, q, v, t,
        dt), the accelerations of each stage together. Returns i -> (q, v) or the exception."""
        out: dict = {}
        gens: dict = {}
        pending: list = []
        for i, (system, monitor, q, v, t, dt) in requests.items():
            stages = monitor.method.stages
            if stages is None:
                try:
                    out[i] = rollout.advance(system, monitor, q, v, t, dt)
                except Exception as exc:  # noqa: BLE001
                    out[i] = exc
                continue
            gens[i] = gen = stages(system, q, v, t, dt)
            pending.append((i, (system, *next(gen))))
        stepped: list = []
        while pending:
            accs = self.accelerations([item for _, item in pending])
            again = []
            for (i, _), a in zip(pending, accs):
                gen = gens[i]
                if isinstance(a, BaseException):
                    gen.close()
                    out[i] = a
                    continue
                try:
                    again.append((i, (requests[i][0], *gen.send(a))))
                except StopIteration as done:
                    stepped.append((i, done.value))
                except Exception as exc:  # noqa: BLE001
                    out[i] = exc
            pending = again
        self._after_steps(requests, stepped, out)
        return out

    def _after_steps(self, requests: dict, stepped: list, out: dict) -> None:
        """The rest of :func:`rover_dyn.rollout.advance` after the integrator: check_step,
        the patch, the controller; compiled per group where the rover's arrays allow it."""
        rounds: dict = {}
        slots = self.slots
        for i, (q, v) in stepped:
            system, monitor, _, _, _, dt = requests[i]
            slot = slots.get(id(system))
            if slot is not None:
                slot.watch(monitor)
            if slot is None or not slot.plain_monitor:
                self._after_step_alone(system, monitor, q, v, dt, i, out)
                continue
            patch = slot.patch and system.J is slot.J
            update = slot.ctrl is not None and slot.ctrl.active
            rounds.setdefault(id(slot.group), (slot.group, []))[1].append((i, slot, patch, update, q, v, dt))
        for group, members in rounds.values():
            todo = np.array([m[1].index for m in members], dtype=np.int64)
            patch = np.array([m[2] for m in members], dtype=np.bool_)
            update = np.array([m[3] for m in members], dtype=np.bool_)
            ok = np.zeros(len(members), dtype=np.bool_)
            dt = members[0][6]
            V = np.array([m[5] for m in members])
            _after_step(group.posts, group.ctrls, group.spins, V, group.Js, todo, patch, update, dt, ok)
            for m, (i, slot, p, u, q, v, _) in enumerate(members):
                system = slot.system
                if not ok[m]:
                    self._after_step_alone(system, requests[i][1], q, v, dt, i, out)
                    continue
                if not p:
                    system.advance_patch(v, dt)
                if not u and system.controller is not None:
                    system.controller.update(dt)
                out[i] = (q, v)

    @staticmethod
    def _after_step_alone(system, monitor, q, v, dt, i, out) -> None:
        try:
            monitor.check_step(v)
        except Exception as exc:  # noqa: BLE001
            out[i] = exc
            return
        system.advance_patch(v, dt)
        if system.controller is not None:
            system.controller.update(dt)
        out[i] = (q, v)


def _alone(scenario) -> list:
    try:
        return [rollout.simulate(scenario)]
    except RoverDynError as exc:
        return [exc]


def _vehicle_key(scenario) -> tuple:
    return (
        scenario.describe()["urdf"],
        repr(sorted((scenario.roles or {}).items())),
        repr(sorted((scenario.wheel_dims or {}).items())),
    )


def simulate_batch(scenarios: Sequence) -> list:
    """Roll out N :class:`~rover_dyn.rollout.Scenario` of one vehicle in lockstep.

    Returns one entry per scenario, in order: the :class:`~rover_dyn.trajectory.Trajectory`
    that :func:`~rover_dyn.rollout.simulate` returns for it (every array equal bit for bit),
    or the :class:`~rover_dyn.errors.RoverDynError` it raises (a diverged or physically
    stopped rover; the others go on). ``meta["wall_s"]`` is the batch's wall time shared
    equally, ``real_time_factor`` from it; ``meta["batch"]`` holds the batch size and wall time.

    Raises ParameterError before running when the scenarios differ in vehicle (URDF, roles,
    wheel dimensions) or time step dt.
    """
    if isinstance(scenarios, (str, bytes, rollout.Scenario)) or not isinstance(scenarios, Iterable):
        raise ParameterError(
            "scenarios", scenarios, "a list of rover_dyn.rollout.Scenario (one Scenario: simulate)", "simulate_batch"
        )
    scenarios = list(scenarios)
    if not scenarios:
        return []
    try:
        import greenlet  # noqa: F401
    except ImportError:  # pragma: no cover - a dependency of the package
        raise ParameterError(
            "simulate_batch", "greenlet missing", "the greenlet package (pip install greenlet)"
        ) from None
    for k, sc in enumerate(scenarios):
        if not isinstance(sc, rollout.Scenario):
            raise ParameterError(f"scenarios[{k}]", type(sc).__name__, "a rover_dyn.rollout.Scenario", "simulate_batch")
    key, dt = _vehicle_key(scenarios[0]), scenarios[0].dt
    for k, sc in enumerate(scenarios[1:], start=1):
        if _vehicle_key(sc) != key:
            raise ParameterError(
                f"scenarios[{k}].urdf",
                _vehicle_key(sc),
                f"one vehicle per batch (scenarios[0]: {key})",
                "simulate_batch",
            )
        if sc.dt != dt:
            raise ParameterError(
                f"scenarios[{k}].dt", sc.dt, f"one dt per batch (scenarios[0]: {dt:g} s)", "simulate_batch"
            )
    wall0 = time.perf_counter()
    if len(scenarios) == 1:  # nothing to step together: simulate itself (no scheduler overhead)
        results = _alone(scenarios[0])
    else:
        results = _Scheduler().run(scenarios)
    wall = time.perf_counter() - wall0
    share = wall / len(scenarios)
    for traj in results:
        if isinstance(traj, Trajectory):
            old, rtf = traj.meta.get("wall_s"), traj.meta.get("real_time_factor")
            traj.meta["wall_s"] = share
            if old and rtf and share > 0:
                traj.meta["real_time_factor"] = rtf * old / share
            traj.meta["batch"] = {"size": len(scenarios), "wall_s": wall}
    return results
