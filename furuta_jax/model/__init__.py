"""The model of the rotational pendulum: parameters, equations of motion, linearization and LQR.
"""

from furuta_jax.model import dynamics, linear, paper, params  # noqa: F401
