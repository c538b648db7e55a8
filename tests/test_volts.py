"""A motor driven in volts, and the two readings of the QUBE's arm inertia."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from furuta_jax.rig import RigSettings
from furuta_jax.rig.actuator import Actuator, DCMotor
from furuta_jax.rig.friction import Friction
from furuta_jax.rig.presets import make_controller, preset, preset_plant
from furuta_jax.sim.simulation import SimConfig, simulate
from furuta_jax.solvers import RK4

jax.config.update("jax_enable_x64", True)

QUBE = preset("qube_servo2")
Z0 = jnp.array([0.3, 0.0, 0.1, 0.0])
# the published numbers (qube2_rotpen_param.m): arm mass and length, pendulum mass
MR, R, MP = 0.095, 0.085, 0.024


def _motor(input):
    return DCMotor(*QUBE.motor, input=input)


def test_the_volts_drive_with_the_true_rate_is_the_torque_drive():
    w = np.linspace(-40.0, 40.0, 9)[:, None]  # rad/s
    u = np.linspace(-0.2, 0.2, 11)[None, :]  # N m, beyond the 10 V limit at the ends
    torque = np.asarray(Actuator(motor=_motor("torque")).applied(u, (), w))
    volts = np.asarray(Actuator(motor=_motor("volts")).applied(u, (), w, w))
    assert np.array_equal(volts, torque)
    assert np.any(np.abs(torque) < np.abs(np.broadcast_to(u, torque.shape)) - 1e-6)  # the voltage limit acts


def test_the_volts_drive_is_off_by_the_back_emf_of_the_rate_error():
    motor = _motor("volts")
    u, w, w_est = 0.01, 10.0, 9.0  # within the voltage limit
    expected = u + motor.gear**2 * motor.kt * motor.ke * (w_est - w) / motor.R  # kt (V - ke w) / R, V from w_est
    assert float(Actuator(motor=motor).applied(u, (), w, w_est)) == pytest.approx(expected, rel=1e-12)


def _run(motor_input, sampling=None, t_final=2.0):
    rig = RigSettings(preset="qube_servo2", input=motor_input).with_preset()
    kwargs = rig.sim_kwargs()
    if sampling == "continuous":
        kwargs["sampling"] = None
    controller = make_controller("ndo_smc", "qube_servo2")
    config = SimConfig(t_final=t_final, solver=RK4(1e-3), save_every=1, **kwargs)
    return simulate(controller, QUBE.params, Z0, config)


def test_continuous_control_in_volts_equals_the_torque_drive_bit_for_bit():
    torque, volts = _run("torque", "continuous"), _run("volts", "continuous")
    assert np.array_equal(np.asarray(torque.trajectory.z), np.asarray(volts.trajectory.z))


@pytest.mark.slow
def test_sampled_control_in_volts_cancels_the_back_emf_with_the_filtered_estimate_only():
    torque, volts = _run("torque", t_final=5.0), _run("volts", t_final=5.0)
    du = np.max(np.abs(np.asarray(torque.trajectory.u) - np.asarray(volts.trajectory.u)))
    assert du > 1e-2  # N m: of the order of the rig's 0.05 N m budget (docs/presets.md)
    assert torque.status_names() == volts.status_names() == "stabilized"


def test_volts_needs_a_motor():
    with pytest.raises(ValueError, match="--input volts needs a motor"):
        RigSettings(input="volts").validate()


def test_the_arm_inertia_readings_give_the_stated_d11():
    d11 = {r: float(p.J1 + p.m2 * p.l1**2) for r in ("rod-end", "published") for p in [preset_plant("qube_servo2", r)]}
    assert d11["rod-end"] == pytest.approx(MR * R**2 / 3 + MP * R**2, rel=1e-12)
    assert d11["rod-end"] == pytest.approx(4.02e-4, rel=1e-3)
    assert d11["published"] == pytest.approx(MR * R**2 / 12 + MP * R**2, rel=1e-12)
    assert d11["published"] == pytest.approx(2.306e-4, rel=1e-3)
    assert RigSettings(preset="qube_servo2", arm_inertia="published").plant(None).J1 == pytest.approx(MR * R**2 / 12)


def test_the_redesign_follows_the_arm_inertia_reading():
    from furuta_jax.model.linear import linearize
    from furuta_jax.model import paper
    from furuta_jax.sim.gains import controller_from_gains

    plant = RigSettings(preset="qube_servo2", arm_inertia="published").plant(None)
    lqr = controller_from_gains({"controller": "lqr"}, plant, preset="qube_servo2")
    A, B = (np.asarray(m, float) for m in linearize(plant))
    P = scipy.linalg.solve_continuous_are(A, B[:, None], np.asarray(paper.Q), np.array([[paper.R]]))
    np.testing.assert_allclose(np.asarray(lqr.K), (B @ P) / paper.R, rtol=1e-8)
    rod_end = controller_from_gains({"controller": "lqr"}, QUBE.params, preset="qube_servo2")
    assert not np.allclose(np.asarray(lqr.K), np.asarray(rod_end.K), rtol=1e-3)


@pytest.mark.parametrize("argv, message", [(["--input", "volts"], "--input volts needs a motor"),
                                           (["--arm-inertia", "published"], "--arm-inertia requires --preset")])
def test_bad_rig_options_are_one_line(tmp_path, capsys, argv, message):
    from furuta_jax.cli import main

    status = main(["evaluate", "--ic", "0.1,0,0.1,0", "--t-final", "0.1", "--out", str(tmp_path / "o.json"), *argv])
    err = capsys.readouterr().err.strip()
    assert status == 2 and message in err and len(err.splitlines()) == 1


def test_every_command_redesigns_on_the_reading_it_simulates():
    from furuta_jax.rig.presets import design_options

    rig = RigSettings(preset="qube_servo2", arm_inertia="published").with_preset()
    assert rig.preset == "qube_servo2/published" and rig.with_preset() == rig
    on_plant = design_options("lqr", "qube_servo2", plant=preset_plant("qube_servo2", "published"))["K"]
    np.testing.assert_array_equal(design_options("lqr", rig.preset)["K"], on_plant)
    assert rig.plant(None).J1 == preset_plant("qube_servo2", "published").J1
