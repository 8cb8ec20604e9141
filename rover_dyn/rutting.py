"""The soil memory of a rover on a deformable terrain (:mod:`rover_dyn.deformable`): each
wheel's contact law meets the soil the earlier wheels left, and each accepted step presses
the grid.

:class:`SoilMemory` belongs to a :class:`~rover_dyn.system.RoverSystem` whose terrain is
:class:`~rover_dyn.deformable.Deformable`. It holds a per-wheel copy of the packed contact
parameters, (W, N_PARAMS), whose memory slots (P_ZU = the z_u the wheel meets, P_MEM1..3 =
the reload stiffness and the shear origin of :mod:`rover_dyn.terramechanics.memory`) differ
per wheel, and the :class:`~rover_dyn.deformable.SoilGrid`.

* The wheel stage (:func:`_wheel_stage_memory`): the compiled steps 2–4 of
  :func:`rover_dyn.system._wheel_stage`, with the contact law evaluated per wheel on its own
  parameter row (the rigid-terrain stage is untouched).
* After each accepted step (:meth:`SoilMemory.update`, called by
  :meth:`~rover_dyn.system.RoverSystem.advance_patch`): the nodes under each contact patch
  get max(z_u, rim depth), then each wheel samples the memory ahead of its entry point in
  its direction of travel d = sign(r omega + v_x) (as :mod:`rover_dyn.terramechanics.slip`),
  for the next step. Both use the wheel state of the last evaluation (the start of the
  step for the one-stage methods): the memory lags the motion by one step (36 um at the
  seed's speed and dt = 1 ms, against 5 mm cells).
* Choice named: the integrators' contact Jacobians (:mod:`rover_dyn.linearize`) use the
  virgin-soil parameters for every wheel (a W-method operator; the step itself uses the
  memory). A wheel in a rut is stiffer in sinkage, which the velocity Jacobian does not
  contain (no h-dependence), so the semi-implicit step is unaffected.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .deformable import Deformable, SoilGrid
from .dynamics import _wrench_to_fext
from .kinematics import _low_speed, _stage_kinematics
from .terramechanics.contact import P_MEM1, P_MEM2, P_MEM3, P_ZU
from .terramechanics.memory import AU_DEFAULT, K0_DEFAULT, SHEAR_ORIGINS, check_reload
from .terramechanics.slip import _stick_batch, _wrench_batch


@numba.njit(cache=True)
def _wheel_stage_memory(geometry, terrain, law, wheel_p, q, v, J, kin, wr):
    """:func:`rover_dyn.system._wheel_stage` with the contact law of wheel k on row k of
    ``wheel_p`` (W, N_PARAMS). Returns (code, low_speed) as that function."""
    parent_of = geometry[0]
    active, p, u, wq, v_eps, c_z, v_low = law
    Hs, Hp, P, C, AXLE, VX, VY, OM, VN, H = kin
    Fc, Mc, S, B, Fw, Mw, f_wheel, f_parent, patch, stick, _ = wr
    code = _stage_kinematics(geometry, terrain, q, v, J, kin)
    if code != 0:
        return code, False
    for k in range(VX.shape[0]):
        e = k + 1
        _wrench_batch(wheel_p[k], VX[k:e], VY[k:e], OM[k:e], H[k:e], u, wq, v_eps, Fc[k:e], Mc[k:e], S[k:e], B[k:e])
    _stick_batch(p, VX, VY, OM, H, v_eps, patch, Fc, Mc, stick)
    _wrench_to_fext(Hs, Hp, parent_of, P, C, AXLE, Fc, Mc, VN, H, c_z, Fw, Mw, f_wheel, f_parent)
    return code, _low_speed(VX, H, v_low)


@numba.njit(cache=True)
def _headings(frames, radius, OM, VX, heading, direction):
    """Unit horizontal heading (W, 2) of each contact frame and the direction of travel
    d = sign(r omega + v_x) (+1 at 0), as :mod:`rover_dyn.terramechanics.slip`."""
    for k in range(frames.shape[0]):
        hx = frames[k, 0, 0]
        hy = frames[k, 1, 0]
        n = math.hypot(hx, hy)
        if n < 1e-12:
            n = 1.0
        heading[k, 0] = hx / n
        heading[k, 1] = hy / n
        direction[k] = 1.0 if radius[k] * OM[k] + VX[k] >= 0.0 else -1.0


@numba.njit(cache=True)
def _set_memory(wheel_p, zs, radius):
    """The memory slot of each wheel's parameter row: z_u, kept below r (the law needs h < r)."""
    for k in range(wheel_p.shape[0]):
        wheel_p[k, P_ZU] = min(zs[k], 0.999999 * radius[k])


class SoilMemory:
    """The soil memory of ``system`` (a RoverSystem with contact on a Deformable terrain).

    Args: k0, au: reload stiffness k_u = k0 + au z_u [Pa/m] (defaults: Wong's LETE sand,
    :mod:`rover_dyn.terramechanics.memory`); shear_origin: ``"surface"`` or ``"floor"``.
    Attributes: ``grid`` (:class:`~rover_dyn.deformable.SoilGrid`), ``wheel_params``
    (W, N_PARAMS), ``z_u`` (W,) the memory each wheel meets [m].
    """

    def __init__(self, system, k0: float = K0_DEFAULT, au: float = AU_DEFAULT, shear_origin: str = "surface"):
        terrain = system.terrain
        if not isinstance(terrain, Deformable) or system.contact is None:
            raise TypeError("SoilMemory needs a RoverSystem with a contact law on a Deformable terrain")
        self.system = system
        wheel = system.contact.wheel
        self.grid = SoilGrid(terrain.cell_m, wheel.radius, wheel.width, terrain.berm_fraction)
        k0, au = check_reload(k0, au)
        W = system.W
        self.wheel_params = np.ascontiguousarray(np.tile(system.law.params, (W, 1)))
        self.wheel_params[:, P_MEM1] = k0
        self.wheel_params[:, P_MEM2] = au
        self.wheel_params[:, P_MEM3] = SHEAR_ORIGINS.index(shear_origin)
        self.z_u = self.wheel_params[:, P_ZU]  # a view of the memory slots
        self._heading = np.zeros((W, 2))
        self._direction = np.ones(W)
        self._zs = np.zeros(W)

    def stage(self, q, v, J):
        """Steps 2–4 with each wheel's memory (:func:`_wheel_stage_memory`)."""
        s = self.system
        geometry, terrain, law = s._stage_args
        kin, wr = s._work_args
        return _wheel_stage_memory(geometry, terrain, law, self.wheel_params, q, v, J, kin, wr)

    def update(self) -> None:
        """Press the grid under every wheel, then sample the memory each wheel meets next."""
        s = self.system
        _headings(s.frames, s.radius, s.OM, s.VX, self._heading, self._direction)
        self.grid.press(s.centers, self._heading, s.sinkage)
        self.grid.sample(s.centers, self._heading, self._direction, s.sinkage, self._zs)
        _set_memory(self.wheel_params, self._zs, s.radius)
