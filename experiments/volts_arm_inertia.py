"""The QUBE preset with the motor driven in torque or in volts, under both arm-inertia readings (docs/presets.md).

Nominal QUBE plant (the reading's), the preset's motor, friction, 2048-count encoders, Ts = 1 ms,
filtered velocities, no delay or noise, the paper's disturbance sinusoids, phi1(0) = 0.3 rad,
phi2(0) = 0.1 rad, 10 s, RK4 at 1 ms; the controllers redesigned on the reading's plant.

Run: ``python -m experiments.volts_arm_inertia``.
"""

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from furuta_jax.rig import RigSettings  # noqa: E402
from furuta_jax.sim.gains import controller_from_gains  # noqa: E402
from furuta_jax.sim.simulation import SimConfig, simulate  # noqa: E402
from furuta_jax.solvers import RK4  # noqa: E402

Z0 = jnp.array([0.3, 0.0, 0.1, 0.0])


def main() -> None:
    print("| controller | `--arm-inertia` | `--input` | status | ITSE phi1, phi2 (rad^2 s^2) | max abs u (N m) |")
    print("|---|---|---|---|---|---|")
    for name in ("ndo_smc", "lqr"):
        for reading in ("rod-end", "published"):
            for motor_input in ("torque", "volts"):
                rig = RigSettings(preset="qube_servo2", arm_inertia=reading, input=motor_input).with_preset()
                plant = rig.plant(None)
                controller = controller_from_gains({"controller": name}, plant, preset=rig.preset)
                config = SimConfig(t_final=10.0, solver=RK4(1e-3), **rig.sim_kwargs())
                r = simulate(controller, plant, Z0, config)
                itse = np.asarray(r.metrics)[:, 3]
                print(f"| {name} | {reading} | {motor_input} | {r.status_names()} | {itse[0]:.4g}, {itse[1]:.3g} | "
                      f"{float(r.max_abs_u):.4g} |")


if __name__ == "__main__":
    main()
