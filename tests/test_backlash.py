"""Gear backlash (furuta_jax.rig.backlash) and the rig parts' slot of the closed-loop state."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model.dynamics import _dynamics, energy
from furuta_jax.output.interop import trajectory_to_dict
from furuta_jax.rig import RigSettings
from furuta_jax.rig.backlash import Backlash
from furuta_jax.sim.closed_loop import closed_loop_jacobian, closed_loop_rhs, initial_state, rig_size
from furuta_jax.sim.step_checks import step_limit
from cli_helpers import GAINS, captured_config, run_cli

CTRL = fj.NdoSmc.paper()
PLANT = fj.FurutaParams.paper()
GEAR = Backlash(width=2e-3)


@fj.pytree_dataclass
class _Torque(fj.Controller):
    """A constant torque (0: the unforced plant)."""

    u: float = 0.0

    def control(self, xc, z, t):
        return self.u + 0.0 * z[0]


# The unforced, frictionless pendulum swinging from 0.8 rad off hanging drives the arm, which
# drives the motor side back and forth across the dead band.
SWING = jnp.asarray([0.0, 0.0, math.pi - 0.8, 0.0])
FREE = fj.StatusCriteria(phi1_max=1e3, phi2_max=1e3, rate_max=1e3)


def _energy(gear, z, rig):
    """Plant (the arm without the motor side) + motor-side kinetic + contact spring energy (J)."""
    arm = gear.arm_params(PLANT)
    plant = jax.vmap(lambda zz: energy(arm, zz))(jnp.asarray(z))
    return np.asarray(plant + gear.energy((jnp.asarray(rig[:, 0]), jnp.asarray(rig[:, 1])), PLANT))


def _swing(gear, dt, t_final=0.5):
    cfg = fj.SimConfig(t_final=t_final, solver="rk4", dt=dt, save_every=int(round(1e-2 / dt)),
                       disturbance=fj.NoDisturbance(), criteria=FREE, backlash=gear)
    tr = fj.simulate(_Torque(), PLANT, SWING, cfg).trajectory
    return tr, _energy(gear, tr.z, tr.rig)


def test_energy_without_play_is_conserved_at_rk4s_fourth_order():
    # b = 0, no damping: a linear spring between two inertias, smooth: RK4's error falls 16x per halving.
    gear = Backlash(width=0.0, damping_ratio=0.0)
    drift = []
    for dt in (2e-4, 1e-4):
        tr, e = _swing(gear, dt)
        drift.append(np.max(np.abs(e - e[0])))
        assert np.max(np.abs(np.asarray(tr.rig[:, 0]))) > 1e-5  # the shaft twists
    assert drift[1] < 1e-9 and drift[0] / drift[1] > 12.0  # 2^4 = 16 asymptotically


def test_energy_across_the_dead_band_is_conserved():
    # b > 0: the contact starts and ends inside steps, where the right-hand side has a kink, so
    # RK4 drops to second order there; the model's own conservation is checked against an
    # adaptive integrator at rtol 1e-10, RK4's convergence to it by halving dt.
    from scipy.integrate import solve_ivp

    gear = Backlash(width=2e-3, damping_ratio=0.0)
    f = jax.jit(lambda t, x: closed_loop_rhs(_Torque(), PLANT, fj.NoDisturbance(), t, x, backlash=gear)[0])
    x0 = np.asarray(initial_state(_Torque(), SWING, backlash=gear))
    t_eval = np.linspace(0.0, 0.5, 51)
    sol = solve_ivp(lambda t, x: np.asarray(f(t, x)), (0.0, 0.5), x0, method="DOP853", rtol=1e-10, atol=1e-12,
                    t_eval=t_eval)
    e_ref = _energy(gear, sol.y[:4].T, sol.y[4:6].T)
    scale = float(PLANT.m2 * PLANT.g * PLANT.l2)  # the pendulum's potential energy scale (J)
    assert np.max(np.abs(e_ref - e_ref[0])) < 1e-8 * scale  # the model conserves it
    pen = np.asarray(gear.penetration(jnp.asarray(sol.y[4])))
    assert 0.02 < np.mean(pen != 0) < 0.9  # it was in contact and in the gap
    drift = [np.max(np.abs(_swing(gear, dt)[1] - e_ref[0])) for dt in (1e-4, 5e-5)]
    assert drift[1] < 1e-7 * scale and drift[0] / drift[1] > 3.0  # at least ~2nd order


def test_dead_band_transmits_no_torque_inside_the_gap():
    z = (0.1, 2.0, 0.05, -1.0)
    for delta in (-0.99e-3, -3e-4, 0.0, 5e-4, 0.99e-3):
        for rel in (-5.0, 0.0, 5.0):
            assert float(GEAR.torque((delta, z[1] + rel), z, PLANT)) == 0.0
    # the closed loop: in the gap the arm moves as if unforced and the motor side takes the torque
    u = 0.7
    x = initial_state(_Torque(u), jnp.asarray(z), backlash=GEAR).at[4:6].set(jnp.asarray([5e-4, 3.0]))
    xdot, applied, _ = closed_loop_rhs(_Torque(u), PLANT, fj.NoDisturbance(), 0.0, x, backlash=GEAR)
    free = _dynamics(GEAR.arm_params(PLANT), jnp.asarray(z), 0.0, jnp.sin(z[2]), jnp.cos(z[2]))
    np.testing.assert_array_equal(np.asarray(xdot[:4]), np.asarray(free))
    J_m, k, c = GEAR.constants(PLANT)
    assert float(applied) == u and float(xdot[4]) == pytest.approx(3.0 - z[1]) and float(xdot[5]) == pytest.approx(u / J_m)
    # beyond it a one-sided spring-damper: pushes, never pulls
    assert float(GEAR.torque((1.5e-3, z[1]), z, PLANT)) == pytest.approx(k * 5e-4)
    assert float(GEAR.torque((-1.5e-3, z[1] + 0.1), z, PLANT)) == pytest.approx(-k * 5e-4 + c * 0.1)
    assert float(GEAR.torque((1.5e-3, z[1] - 10.0), z, PLANT)) == 0.0


def test_default_contact_is_stiff_and_rk4_stable_at_the_default_steps():
    J_m, k, c = GEAR.constants(PLANT)
    assert J_m == pytest.approx(0.1 * float(PLANT.J1)) and 500 < k < 1000 and 0.3 < c < 1.0
    J = closed_loop_jacobian(CTRL, PLANT, backlash=GEAR)
    assert J.shape == (10, 10)
    rates = np.linalg.eigvals(J)
    assert np.max(np.abs(rates[np.abs(rates.imag) > 100])) == pytest.approx(700.0, rel=0.05)  # the contact's mode
    fast, ref = fj.SimConfig.fast(backlash=GEAR), fj.SimConfig(backlash=GEAR)
    # Lawson RK4: the accuracy bound |rate| dt <= 1 on the contact's 700 1/s binds (1.43e-3 s), above the default step
    assert step_limit(CTRL, PLANT, fast) > 1.4e-3 and step_limit(CTRL, PLANT, ref) > 5e-5
    # the rule sees the contact: a contact far stiffer than the step allows is refused
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.simulate(CTRL, PLANT, fj.paper.IC1, fj.SimConfig.fast(t_final=0.01, backlash=Backlash(width=2e-3, frequency=1e4)))


def test_backlash_off_is_bit_identical_to_no_backlash(varied):
    off = RigSettings(backlash=0.0).validate()
    assert off.to_json() == {} and not off.active and off.sim_kwargs()["backlash"] is None
    base = fj.SimConfig.fast(t_final=1.0, save_every=50)
    a = fj.simulate(CTRL, varied, fj.paper.IC1, base)
    b = fj.simulate(CTRL, varied, fj.paper.IC1, fj.SimConfig.fast(t_final=1.0, save_every=50, **off.sim_kwargs()))
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert a.trajectory.rig is None and rig_size(base.actuator, base.backlash) == 0


def test_a_stiff_gear_without_play_approaches_the_rigid_arm(varied):
    rigid = fj.simulate(CTRL, varied, fj.paper.IC1, fj.SimConfig.fast(t_final=2.0))
    geared = fj.simulate(CTRL, varied, fj.paper.IC1, fj.SimConfig.fast(t_final=2.0, backlash=Backlash(width=0.0)))
    np.testing.assert_allclose(np.asarray(geared.metrics), np.asarray(rigid.metrics), rtol=5e-3)


def test_every_stateful_rig_part_has_its_slot_in_order(varied):
    # the slew-limited drive (1) then the gear (2), after the controller's state; sampled control too
    act = fj.Actuator(u_max=3.0, slew_max=200.0)
    for sampling in (None, fj.Sampling(Ts=1e-3)):
        cfg = fj.SimConfig.fast(t_final=0.5, save_every=1, actuator=act, backlash=GEAR, sampling=sampling)
        res = fj.simulate(CTRL, varied, fj.paper.IC1, cfg)
        tr = res.trajectory
        assert tr.xc.shape[-1] == CTRL.state_size and tr.rig.shape[-1] == 3
        assert float(tr.rig[0, 0]) == 0.0 and float(tr.rig[0, 2]) == float(fj.paper.IC1[1])
        if sampling is None:
            np.testing.assert_array_equal(np.asarray(tr.rig[:, 0]), np.asarray(tr.u))  # the drive's torque is u
        assert res.status_names() != "nonfinite" and np.max(np.abs(np.asarray(tr.rig[:, 1]))) < 0.05
    columns = trajectory_to_dict(res)  # the slot's columns in the CSV export
    assert [k for k in columns if k.startswith("rig_")] == ["rig_0", "rig_1", "rig_2"]
    assert len(columns["rig_1"]) == len(columns["t"])


@pytest.mark.parametrize("kwargs, match", [
    (dict(width=-1e-3), "width must be finite and >= 0"),
    (dict(width=math.inf), "width must be finite and >= 0"),
    (dict(inertia_share=1.0), "inertia_share must be > 0 and < 1"),
    (dict(frequency=0.0), "frequency must be finite and > 0"),
    (dict(damping_ratio=-0.1), "damping_ratio must be finite and >= 0"),
])
def test_bad_backlash_values_are_refused_in_one_line(kwargs, match):
    with pytest.raises(ValueError, match=match) as e:
        Backlash(**kwargs)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("value", [-0.001, math.nan, "0.002", True])
def test_bad_backlash_settings_are_refused_in_one_line(value):
    with pytest.raises(ValueError, match=r"--backlash must be a finite number >= 0 \(rad") as e:
        RigSettings(backlash=value).validate()
    assert "\n" not in str(e.value)


def test_backlash_settings_round_trip():
    rig = RigSettings(backlash=2e-3)
    assert rig.to_json() == {"backlash": 0.002} and rig.active and ", backlash 0.002 rad" in rig.describe()
    assert RigSettings.from_mapping(json.loads(json.dumps(rig.to_json()))) == rig
    assert float(rig.sim_kwargs()["backlash"].width) == 0.002


def test_cli_evaluate_accepts_backlash(monkeypatch, tmp_path):
    cfg = captured_config("evaluate", monkeypatch, tmp_path, ["--backlash", "0.002"])
    assert isinstance(cfg.backlash, Backlash) and float(cfg.backlash.width) == pytest.approx(0.002)
    assert captured_config("evaluate", monkeypatch, tmp_path, ["--backlash", "0"]).backlash is None


def test_cli_evaluate_runs_with_backlash(tmp_path):
    (tmp_path / "g.json").write_text(json.dumps(GAINS))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": list(fj.paper.IC1)}]))
    out = tmp_path / "o.json"
    assert run_cli(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"), "--out", str(out),
                    "--t-final", "0.5", "--backlash", "0.002", "--no-progress"]) == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["backlash"] == 0.002 and len(doc["results"]) == 1


@pytest.mark.parametrize("value", ["-0.001", "nan", "x"])
def test_cli_refuses_a_bad_backlash_with_exit_2(value, tmp_path, capsys):
    (tmp_path / "g.json").write_text(json.dumps(GAINS))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": list(fj.paper.IC1)}]))
    code = run_cli(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"),
                    "--out", str(tmp_path / "o.json"), "--t-final", "0.5", "--backlash", value, "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--backlash" in err[0]
