"""furuta-jax: simulate, analyse and tune robust controllers of the rotational pendulum."""

import jax as _jax

# Double precision by default: the observer's fast pole and 20 s horizons need it.
_jax.config.update("jax_enable_x64", True)

from furuta_jax import paper  # noqa: E402
from furuta_jax.dynamics import (  # noqa: E402
    coriolis_matrix,
    dynamics,
    dynamics_lagrangian,
    dynamics_matrix_form,
    energy,
    gravity_vector,
    lagrangian,
    mass_matrix,
)
from furuta_jax.linear import care_residual, linearize, lqr, lyap, sliding_poles  # noqa: E402
from furuta_jax.params import FIELDS, PAPER_VARIATION, FurutaParams  # noqa: E402
from furuta_jax.observer import observer_matrix, observer_poles  # noqa: E402
from furuta_jax.controllers import CoupledSmc, NdoSmc, StateFeedback  # noqa: E402
from furuta_jax.simulation import (  # noqa: E402
    STATUS_NAMES,
    Disturbance,
    SimConfig,
    SimResult,
    StatusCriteria,
    Trajectory,
    batch_axes,
    rollout,
    simulate,
    simulate_batch,
)
from furuta_jax.metrics import batch_summary, metrics_dict, result_records  # noqa: E402
