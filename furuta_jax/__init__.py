"""furuta-jax: simulate, analyse and tune robust controllers of the rotational pendulum.

Importing the package changes no JAX or matplotlib setting, except that, imported before JAX's
backend starts, it adds XLA:CPU options that compile each simulation loop as one function to
``$XLA_FLAGS`` (:mod:`furuta_jax.cli.xla_setup`; ``FURUTA_JAX_FAST_LOOPS=0``: not). Simulations run in the
dtype of the initial state; for float64 (recommended: the observer's stiff pole and
20 s horizons need it) call ``jax.config.update("jax_enable_x64", True)`` first. The
``furuta-jax`` command does so itself.
"""

# First, before anything heavy is imported: in the furuta-jax command, Ctrl-C and SIGTERM end the
# process with one line and status 130 / 143 from this point on (furuta_jax._internal.interrupts).
from furuta_jax._internal import interrupts as _interrupts

_interrupts.install_for_command()
from furuta_jax._internal import startup as _startup

_startup.pause_gc_for_command()  # the command turns it on again after its imports (furuta_jax.cli.main)
_startup.skip_remote_paths()  # the command's cache folder is local: JAX needs no remote-path module
from furuta_jax._internal import xla_options as _xla_options

_xla_options.enable_on_import()  # before any JAX computation: XLA reads its flags when its backend starts

from furuta_jax._internal import checkout as _checkout
from furuta_jax._internal import moved as _moved
from furuta_jax.model import paper
from furuta_jax._internal.pytree import pytree_dataclass, static_field
from furuta_jax.model.dynamics import (
    coriolis_matrix,
    dynamics,
    dynamics_lagrangian,
    dynamics_matrix_form,
    energy,
    gravity_vector,
    lagrangian,
    mass_matrix,
)
from furuta_jax.model.linear import care_residual, linearize, lqr, lyap, paper_lqr_gain, sliding_poles, sliding_surface
from furuta_jax.model.params import FIELDS, PAPER_VARIATION, FurutaParams
from furuta_jax.controllers.observer import observer_matrix, observer_poles
from furuta_jax.controllers import Controller, CoupledSmc, NdoSmc, StateFeedback, SwingUp
from furuta_jax.controllers.swing_up import swing_up_criteria
from furuta_jax.disturbances import (
    BandLimitedNoise, Disturbance, NoDisturbance, Scaled, Sinusoids, Step, Sum, SumOfSines, TimeFunction,
)
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.actuator import Actuator, DCMotor
from furuta_jax.rig.backlash import Backlash
from furuta_jax.solvers import RK4, LawsonRK4, Solver, solver_named
from furuta_jax.status import STATUS_NAMES, StatusCriteria
from furuta_jax.rig.sensors import Sampling, Sensors
from furuta_jax.controllers.registry import controller_names, make_controller, register_controller, unregister_controller
from furuta_jax.sim.simulation import (
    AccuracyWarning,
    SimConfig,
    SimResult,
    Trajectory,
    accuracy_warning,
    batch_axes,
    check_step,
    rollout,
    rollout_batch,
    simulate,
    simulate_batch,
)
from furuta_jax.sim.metrics import batch_summary, metrics_dict, result_records
from furuta_jax.rig import RigSettings
from furuta_jax.rig.presets import PRESETS, preset

_moved.install()
_checkout.install(__path__[0])


def __getattr__(name: str):
    # ``furuta_jax.simulation`` and the other old submodule attributes, for one release
    old = f"{__name__}.{name}"
    if old in _moved.MOVED:
        import importlib

        return importlib.import_module(old)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "paper", "pytree_dataclass", "static_field", "coriolis_matrix", "dynamics", "dynamics_lagrangian",
    "dynamics_matrix_form", "energy", "gravity_vector", "lagrangian", "mass_matrix", "care_residual", "linearize",
    "lqr", "lyap", "paper_lqr_gain", "sliding_poles", "sliding_surface", "FIELDS", "PAPER_VARIATION", "FurutaParams",
    "observer_matrix", "observer_poles", "Controller", "CoupledSmc", "NdoSmc", "StateFeedback", "SwingUp", "swing_up_criteria", "Disturbance",
    "NoDisturbance", "Scaled", "Sinusoids", "Actuator", "DCMotor", "Backlash", "Friction", "RK4", "LawsonRK4", "Solver", "solver_named",
    "STATUS_NAMES", "StatusCriteria", "Sampling", "Sensors", "controller_names", "make_controller", "register_controller",
    "unregister_controller",
    "SimConfig", "SimResult", "Trajectory", "batch_axes", "check_step", "rollout", "rollout_batch", "simulate", "simulate_batch",
    "AccuracyWarning", "accuracy_warning", "batch_summary", "metrics_dict", "result_records", "RigSettings", "PRESETS", "preset",
    "Step", "Sum", "SumOfSines", "BandLimitedNoise", "TimeFunction",
]
