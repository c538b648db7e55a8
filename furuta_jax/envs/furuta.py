"""``FurutaPendulum-v0``: the gymnasium environment around :mod:`furuta_jax.envs.functional`."""

from __future__ import annotations

import dataclasses
import math

import gymnasium
import jax
import numpy as np

from furuta_jax.envs import functional
from furuta_jax.envs.render import draw

__all__ = ["FurutaPendulumEnv", "make_params"]

# One compiled program per rig structure, shared by every environment (the rig's numbers are arguments).
_reset = jax.jit(functional.reset)
_step = jax.jit(functional.step)


def make_params(*, preset: str | None = None, plant=None, ts: float | None = None, u_max: float | None = None,
                input: str = "torque", encoder_counts: int | None = None, noise_std: float | None = None,
                arm_inertia: str | None = None, task: str = "balance", max_steps: int = 5000,
                dt: float | None = None) -> functional.EnvParams:
    """:class:`~furuta_jax.envs.functional.EnvParams` from the rig options every command takes.

    Args:
        preset: a rig preset (``"qube_servo2"``): its plant, motor, friction, encoders, Ts.
        plant: a plant file's path (``--plant``; its friction too, if it has some) or a FurutaParams.
        ts: sample period = step length (s; default: the preset's, else 1e-3).
        u_max: torque bound of the action (N m; default: the preset's stall torque, else 2).
        input: ``"torque"`` (action in N m) or ``"volts"`` (action in V; needs a motor).
        encoder_counts: encoder counts per revolution (default: the preset's, else exact readings).
        noise_std: Gaussian noise on each angle reading (rad; default: none).
        arm_inertia: the preset's arm-inertia reading (``"rod-end"``, ``"published"``).
        task: ``"balance"`` or ``"swing_up"``.
        max_steps: steps before truncation.
        dt: RK4 step inside a sample (s; default: Ts / ceil(Ts / 1e-3)).
    """
    from furuta_jax.model.params import FurutaParams
    from furuta_jax.rig import RigSettings
    from furuta_jax.rig.plant_file import read_plant
    from furuta_jax.rig.presets import preset as preset_named

    rig = RigSettings(preset=preset, ts=ts, u_max=u_max, input=None if input == "torque" else input,
                      encoder_counts=encoder_counts, noise_std=noise_std, arm_inertia=arm_inertia).with_preset()
    if rig.ts is None:
        rig = dataclasses.replace(rig, ts=1e-3)
    parts = rig.validate().sim_kwargs()
    params = rig.plant(FurutaParams.paper())
    friction = parts["friction"]
    if isinstance(plant, FurutaParams):
        params = plant
    elif plant is not None:
        params, fitted = read_plant(plant, "plant")
        friction = fitted or friction
    sensors = parts["sampling"].sensors
    actuator = parts["actuator"]
    if input == "volts":
        bound = float(actuator.motor.v_max)
    else:
        bound = u_max if u_max is not None else (preset_named(preset).tau_max if preset is not None else 2.0)
        actuator = type(actuator)(u_max=float(bound), motor=actuator.motor)
    Ts = float(rig.ts)
    n_sub = max(1, math.ceil(Ts / 1e-3 - 1e-9)) if dt is None else max(1, round(Ts / dt))
    return functional.EnvParams(plant=params, friction=friction, actuator=actuator, sensors=sensors,
                                action_bound=float(bound), Ts=Ts, n_sub=int(n_sub), volts=input == "volts", task=task,
                                max_steps=int(max_steps))


class FurutaPendulumEnv(gymnasium.Env):
    """The rotary (Furuta) pendulum with its rig's sensors (:mod:`furuta_jax.envs.functional`).

    Observation: [phi1, phi1dot, phi2, phi2dot] from the encoders and the velocity filter (rad,
    rad/s; phi2 wrapped, 0 upright). Action: (1,) torque in N m within +-u_max, or the motor
    voltage in V within +-v_max with ``input="volts"``. One step is one sample period. Keyword
    arguments: those of :func:`make_params`, and ``render_mode`` (``"rgb_array"`` or None).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, **options):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None; got {render_mode!r}")
        self.render_mode = render_mode
        self.params = make_params(**options)
        bound = float(self.params.action_bound)
        self.action_space = gymnasium.spaces.Box(-bound, bound, (1,), np.float64)
        self.observation_space = gymnasium.spaces.Box(-np.inf, np.inf, (4,), np.float64)
        self.metadata = {**self.metadata, "render_fps": min(50, int(round(1.0 / self.params.Ts)))}
        self._state = None

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        key = jax.random.PRNGKey(int(self.np_random.integers(0, 2**31 - 1)))
        self._state, obs = _reset(self.params, key)
        return np.asarray(obs, np.float64), {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        action = np.asarray(action, np.float64).reshape(-1)[:1]
        self._state, obs, reward, terminated, truncated = _step(self.params, self._state, action)
        info = {"z": np.asarray(self._state.z), "u": float(self._state.u)}
        return np.asarray(obs, np.float64), float(reward), bool(terminated), bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array" or self._state is None:
            return None
        return draw(np.asarray(self._state.z), self.params.plant)
