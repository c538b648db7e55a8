"""Plant identification from a rig's recorded runs, and the excitation to record them with.

- :mod:`~furuta_jax.identify.data`: reading and checking a run's CSV (``t,u,phi1,phi2``), volts to torque;
- :mod:`~furuta_jax.identify.model`: the plant in the combinations the data determine, segment simulation;
- :mod:`~furuta_jax.identify.shooting`: multiple shooting, Levenberg-Marquardt, standard errors;
- :mod:`~furuta_jax.identify.report`: ``plant.json``, ``report.md`` and the figure of a fit;
- :mod:`~furuta_jax.identify.excite`: a multisine torque plan checked in simulation against the limits.

The commands ``furuta-jax excite`` and ``furuta-jax identify`` use them (docs/guide/bench.md).
"""

from furuta_jax.identify.data import Run, motor_torque_model, read_run
from furuta_jax.identify.shooting import Fit, fit, predict
from furuta_jax.identify.model import COMBINATIONS, FRICTION, KAPPA, LABELS, combinations, fields

__all__ = ["Run", "read_run", "motor_torque_model", "Fit", "fit", "predict", "COMBINATIONS", "FRICTION", "KAPPA",
           "LABELS", "combinations", "fields"]
