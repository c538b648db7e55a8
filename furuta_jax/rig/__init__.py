"""The rig in the loop: torque limits and motor, gear backlash, joint friction, sensors and sampling, presets of real rigs,
and the settings record that turns command-line options into these parts.
"""

from furuta_jax.rig.actuator import Actuator, DCMotor
from furuta_jax.rig.backlash import Backlash
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.presets import PRESETS, preset
from furuta_jax.rig.sensors import Sampling, Sensors
from furuta_jax.rig.settings import MOTOR_KEYS, RIG_KEYS, RigSettings, rig_from_args

__all__ = ["Actuator", "DCMotor", "Backlash", "Friction", "PRESETS", "preset", "Sampling", "Sensors", "MOTOR_KEYS", "RIG_KEYS",
           "RigSettings", "rig_from_args"]
