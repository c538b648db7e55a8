"""Step-by-step environments of the pendulum and its rig: pure JAX functions
(:mod:`furuta_jax.envs.functional`, vmap for batches) and, with the ``gym`` extra, the gymnasium
environment ``FurutaPendulum-v0`` (registered when this package is imported).
"""

from furuta_jax.envs.functional import EnvParams, EnvState, TASKS, batch_reset, batch_step, observe, reset, step

__all__ = ["EnvParams", "EnvState", "TASKS", "reset", "step", "observe", "batch_reset", "batch_step", "ENV_ID"]

ENV_ID = "FurutaPendulum-v0"

try:
    import gymnasium as _gymnasium
except ImportError:  # the gym extra is not installed: the functional environment still works
    _gymnasium = None
if _gymnasium is not None and ENV_ID not in _gymnasium.registry:
    _gymnasium.register(id=ENV_ID, entry_point="furuta_jax.envs.furuta:FurutaPendulumEnv")
