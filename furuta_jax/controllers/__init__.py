"""Control laws of the rotational pendulum behind one interface (:class:`Controller`)."""

from furuta_jax.controllers.base import Controller, safe_power, sat
from furuta_jax.controllers.coupled_smc import CoupledSmc
from furuta_jax.controllers.ndo_smc import COMPENSATIONS, DEFAULT_OMEGA, NdoSmc
from furuta_jax.controllers.state_feedback import StateFeedback
from furuta_jax.controllers.swing_up import SwingUp
from furuta_jax.controllers.switched import Switched

__all__ = ["Controller", "NdoSmc", "CoupledSmc", "StateFeedback", "SwingUp", "Switched", "COMPENSATIONS", "DEFAULT_OMEGA", "safe_power", "sat"]
