"""The exported controllers (C and Python) compute what the simulated sampled controller computes.

A 10 s closed loop is simulated with sampled-data control (encoders, noise, the velocity filter,
a torque limit); its sensor readings are replayed into the JAX step, the generated Python module
and the generated C compiled with the system compiler. Each must give the torques the simulation
applied, to 1e-12 N m (the difference is rounding: the same operations in the same order, with
libm's sin/exp/log in place of XLA's, which agree to an ulp or two).
"""

import importlib.util
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from furuta_jax.export import SampledController, build_program, write_controller
from furuta_jax.export.replay import find_compiler, replay_c
from furuta_jax.model.params import FurutaParams
from furuta_jax.rig.actuator import Actuator
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.presets import make_controller, preset
from furuta_jax.rig.sensors import Sampling, Sensors
from furuta_jax.sim.simulation import SimConfig, simulate
from furuta_jax.solvers import RK4

jax.config.update("jax_enable_x64", True)

TS = 1e-3
T_FINAL = 10.0
TOL = 1e-12  # N m
QUBE = preset("qube_servo2")
SENSORS = Sensors(encoder_counts=2048, noise_std=1e-3, seed=3)

# (controller, plant, torque limit N m, z0): each a loop that stays alive for the 10 s
CASES = {
    "lqr": (lambda: make_controller("lqr", "qube_servo2"), QUBE.params, 0.05, [0.3, 0.0, 0.1, 0.0]),
    "ndo_smc": (lambda: make_controller("ndo_smc", "qube_servo2"), QUBE.params, 0.05, [0.3, 0.0, 0.1, 0.0]),
    "coupled_smc": (lambda: make_controller("coupled_smc"), FurutaParams.paper(), 2.0, [0.2, 0.0, 0.1, 0.0]),
    "swing_up": (lambda: make_controller("swing_up", "qube_servo2", u_limit=0.05), QUBE.params, 0.05,
                 [0.0, 0.0, math.pi, 0.0]),
}


@pytest.fixture(scope="module", params=["lqr", "ndo_smc", pytest.param("coupled_smc", marks=pytest.mark.slow),
                                        pytest.param("swing_up", marks=pytest.mark.slow)])
def loop(request):
    """(name, SampledController, readings (N, 2), applied torques (N,), simulated law states (N, ...))."""
    make, plant, u_max, z0 = CASES[request.param]
    controller = make()
    config = SimConfig(t_final=T_FINAL, solver=RK4(TS), save_every=1, sampling=Sampling(Ts=TS, sensors=SENSORS),
                       actuator=Actuator(u_max=u_max), friction=Friction.from_values(QUBE.friction))
    result = simulate(controller, plant, jnp.asarray(z0), config)
    traj = result.trajectory
    n = int(round(T_FINAL / TS))
    z = np.asarray(traj.z)[:n]
    readings = np.asarray(jax.vmap(SENSORS.read)(jnp.asarray(z[:, [0, 2]]), jnp.arange(n)))
    sampled = SampledController(controller, Ts=TS, u_max=u_max)
    return request.param, sampled, readings, np.asarray(traj.u)[1:n + 1], result


def _jax_torques(sampled, readings):
    aux = sampled.prepare()

    def body(state, phi):
        return sampled.step(state, phi[0], phi[1], aux)

    _, u = jax.jit(lambda r: jax.lax.scan(body, sampled.init(r[0, 0], r[0, 1]), r))(jnp.asarray(readings))
    return np.asarray(u)


def test_the_loop_stays_alive_so_every_sample_counts(loop):
    name, _, _, _, result = loop
    assert result.status_names() in ("stabilized", "unsettled"), name


def test_the_jax_step_is_the_simulations_sampled_controller(loop):
    _, sampled, readings, applied, _ = loop
    assert np.max(np.abs(_jax_torques(sampled, readings) - applied)) <= TOL
    assert np.ptp(applied) > 1e-3  # the torque moves: a real comparison


def test_the_python_export_gives_the_simulated_torques(loop, tmp_path):
    _, sampled, readings, applied, _ = loop
    (path,) = write_controller(sampled, "python", tmp_path)
    spec = importlib.util.spec_from_file_location("furuta_controller_test", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    c = module.Controller(*readings[0])
    u = np.array([c.step(p1, p2) for p1, p2 in readings])
    assert module.TS == TS
    assert np.max(np.abs(u - applied)) <= TOL


def test_the_c_export_compiles_as_c99_and_gives_the_simulated_torques(loop, tmp_path):
    compiler = find_compiler()
    if compiler is None:
        pytest.skip("no C compiler (cc, gcc or clang) on this machine")
    _, sampled, readings, applied, _ = loop
    write_controller(sampled, "c", tmp_path)
    u, ts = replay_c(tmp_path, np.asarray(readings), compiler)
    assert ts == TS
    assert u.shape == applied.shape
    assert np.max(np.abs(u - applied)) <= TOL


def test_a_law_outside_the_built_in_ones_is_refused_by_name():
    from furuta_jax.controllers import Switched

    law = Switched((make_controller("lqr"),))
    with pytest.raises(ValueError, match="export supports"):
        build_program(SampledController(law, Ts=TS))


def test_the_command_writes_the_files_of_each_target(tmp_path, capsys):
    from furuta_jax.cli import main

    gains = tmp_path / "gains.json"
    gains.write_text('{"controller": "swing_up", "u_limit": 0.05}')
    assert main(["export", "--gains", str(gains), "--preset", "qube_servo2", "--u-max", "0.05", "--target", "c",
                 "--out", str(tmp_path / "c")]) == 0
    header = (tmp_path / "c" / "furuta_controller.h").read_text()
    assert "#define FURUTA_CONTROLLER_TS 0.001" in header and "double latch;" in header
    assert main(["export", "--ts", "2e-3", "--target", "python", "--out", str(tmp_path / "py")]) == 0
    assert "TS = 0.002" in (tmp_path / "py" / "furuta_controller.py").read_text()
    plant = tmp_path / "plant.json"
    plant.write_text('{"params": {"m2": 0.03, "l1": 0.1, "l2": 0.07, "J1": 3e-4, "J2": 4e-5}, "friction": {"b1": 1e-3}}')
    assert main(["export", "--gains", str(gains), "--plant", str(plant), "--preset", "qube_servo2", "--target", "python",
                 "--out", str(tmp_path / "fit")]) == 0
    assert "sw_m2 = 0.03\n" in (tmp_path / "fit" / "furuta_controller.py").read_text()
    assert "furuta_controller.py" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["--target", "c"], "--ts: give the sample period"),
    (["--target", "rust", "--ts", "1e-3"], "--target must be one of"),
    (["--target", "c", "--ts", "-1"], "--ts"),
    (["--target", "c", "--ts", "1e-3", "--arm-inertia", "published"], "--arm-inertia requires --preset"),
    (["--target", "c", "--ts", "1e-3", "--plant", "missing.json"], "--plant"),
])
def test_bad_input_is_one_line_and_status_2(tmp_path, capsys, argv, message):
    from furuta_jax.cli import main

    assert main(["export", "--out", str(tmp_path / "x"), *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
