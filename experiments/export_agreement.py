"""The exported controllers against the simulated sampled controller (docs/guide/export.md).

For each built-in law a 10 s closed loop is simulated with sampled-data control (Ts = 1 ms, RK4 at
1 ms, 2048-count encoders, 1e-3 rad noise seed 3, filtered velocities, a torque limit; the QUBE
plant and friction, the paper's plant for the coupled SMC); its sensor readings are replayed into
the JAX step, the generated Python module and the generated C (compiled with
``cc -std=c99 -O2 -ffp-contract=off``); the table gives the largest torque differences (N m).

Run: ``python -m experiments.export_agreement`` (needs a C compiler).
"""

import importlib.util
import math
import tempfile
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from furuta_jax.export import SampledController, write_controller  # noqa: E402
from furuta_jax.export.replay import find_compiler, replay_c  # noqa: E402
from furuta_jax.model.params import FurutaParams  # noqa: E402
from furuta_jax.rig.actuator import Actuator  # noqa: E402
from furuta_jax.rig.friction import Friction  # noqa: E402
from furuta_jax.rig.presets import make_controller, preset  # noqa: E402
from furuta_jax.rig.sensors import Sampling, Sensors  # noqa: E402
from furuta_jax.sim.simulation import SimConfig, simulate  # noqa: E402
from furuta_jax.solvers import RK4  # noqa: E402

TS, T_FINAL = 1e-3, 10.0
QUBE = preset("qube_servo2")
SENSORS = Sensors(encoder_counts=2048, noise_std=1e-3, seed=3)
CASES = {
    "lqr": (make_controller("lqr", "qube_servo2"), QUBE.params, 0.05, [0.3, 0.0, 0.1, 0.0]),
    "ndo_smc": (make_controller("ndo_smc", "qube_servo2"), QUBE.params, 0.05, [0.3, 0.0, 0.1, 0.0]),
    "coupled_smc": (make_controller("coupled_smc"), FurutaParams.paper(), 2.0, [0.2, 0.0, 0.1, 0.0]),
    "swing_up": (make_controller("swing_up", "qube_servo2", u_limit=0.05), QUBE.params, 0.05, [0.0, 0.0, math.pi, 0.0]),
}


def main() -> None:
    cc = find_compiler()
    print("| controller | status | max abs u (N m) | JAX step - sim | Python - sim | C - sim | C - Python |")
    print("|---|---|---|---|---|---|---|")
    for name, (controller, plant, u_max, z0) in CASES.items():
        config = SimConfig(t_final=T_FINAL, solver=RK4(TS), save_every=1, sampling=Sampling(Ts=TS, sensors=SENSORS),
                           actuator=Actuator(u_max=u_max), friction=Friction.from_values(QUBE.friction))
        result = simulate(controller, plant, jnp.asarray(z0), config)
        n = int(round(T_FINAL / TS))
        z = np.asarray(result.trajectory.z)[:n]
        readings = np.asarray(jax.vmap(SENSORS.read)(jnp.asarray(z[:, [0, 2]]), jnp.arange(n)))
        applied = np.asarray(result.trajectory.u)[1:n + 1]
        sampled = SampledController(controller, Ts=TS, u_max=u_max)
        aux = sampled.prepare()
        _, u_jax = jax.jit(lambda r: jax.lax.scan(lambda s, p: sampled.step(s, p[0], p[1], aux),
                                                  sampled.init(r[0, 0], r[0, 1]), r))(jnp.asarray(readings))
        out = Path(tempfile.mkdtemp())
        (path,) = write_controller(sampled, "python", out)
        spec = importlib.util.spec_from_file_location(f"furuta_controller_{name}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        ctrl = module.Controller(*readings[0])
        u_py = np.array([ctrl.step(a, b) for a, b in readings])
        write_controller(sampled, "c", out)
        u_c, _ = replay_c(out, readings, cc)
        d = lambda x, y: f"{np.max(np.abs(np.asarray(x) - y)):.2g}"  # noqa: E731
        print(f"| {name} | {result.status_names()} | {np.max(np.abs(applied)):.4g} | {d(u_jax, applied)} | "
              f"{d(u_py, applied)} | {d(u_c, applied)} | {d(u_c, u_py)} |")


if __name__ == "__main__":
    main()
