"""rover_dyn: dynamics of planetary rovers on loose soil.

Pipeline (each stage a module): soil parameters (:mod:`rover_dyn.soil`) -> wheel contact
law (:mod:`rover_dyn.terramechanics`) -> vehicle model, URDF -> Pinocchio
(:mod:`rover_dyn.vehicle`) -> dynamics step, wrenches -> fext -> ABA
(:mod:`rover_dyn.dynamics`) -> rollout (:mod:`rover_dyn.rollout`) -> analyses (test bed,
bicycle model, steering, discrepancy) -> interfaces (CLI, viewer, benchmarks).
"""
__version__ = "0.1.0"

from .errors import DataError, DivergenceError, ParameterError, RoverDynError, UnknownNameError  # noqa: F401
from .soil import SoilParameters, WheelParameters, soil_preset, soil_preset_names, wheel_preset  # noqa: F401


def __getattr__(name):
    # Heavy stages are imported lazily so that `import rover_dyn` stays cheap.
    if name == "forward_dynamics":
        from .dynamics import forward_dynamics
        return forward_dynamics
    raise AttributeError(f"module 'rover_dyn' has no attribute {name!r}")
