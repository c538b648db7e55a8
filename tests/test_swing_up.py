"""The energy swing-up (furuta_jax.controllers.swing_up): it pumps the pendulum's energy up
(checked against the energy law dE_total/dt = u phi1dot of the plant), hands over and
balances from hanging under a torque limit, batched, over a spread of pendulum masses, gives up a
failed catch and swings up again, and rejects bad gains."""

import dataclasses
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.rig.actuator import Actuator
from furuta_jax.controllers.swing_up import LATCH_RATE, SwingUp, swing_up_criteria, wrap_angle
from furuta_jax.disturbances import NoDisturbance
from furuta_jax.model.dynamics import energy
from furuta_jax.sim.simulation import batch_axes

from cli_helpers import run_cli

U_MAX = 0.5  # N m; the least that balances the varied paper plant from hanging lies in 0.15-0.2 N m
HANGING = np.array([[0.0, 0.0, math.pi, 0.0], [0.0, 0.0, math.pi - 0.2, 0.0], [0.3, 0.0, -math.pi + 0.1, 0.5]])


def _swing_up(nominal, **kw):
    return SwingUp(balance=fj.NdoSmc.paper(), params=nominal, **{"u_limit": U_MAX, **kw})


@pytest.fixture(scope="module")
def batch(nominal, varied):
    """Three hanging states on the paper's varied plant, disturbances on, u_max = 0.5 N m, 8 s."""
    config = fj.SimConfig(t_final=8.0, solver="lawson_rk4", save_every=10, actuator=Actuator(u_max=U_MAX),
                          criteria=swing_up_criteria())
    return fj.simulate_batch(_swing_up(nominal), varied, HANGING, config)


@pytest.mark.slow
def test_swing_up_from_hanging_balances_every_case_of_a_batch_under_u_max(batch):
    assert [fj.STATUS_NAMES[int(s)] for s in batch.status] == ["stabilized"] * len(HANGING)
    traj = batch.trajectory
    z = np.asarray(traj.z)  # (N, T, 4)
    handed = np.asarray(traj.xc[..., 4]) > 0
    for i in range(len(HANGING)):
        k = np.argmax(handed[i])
        assert handed[i].any() and k > 0
        # Stays upright: from 3 s after the hand-over on, the wrapped pendulum angle is small.
        late = np.asarray(traj.t[i]) >= traj.t[i][k] + 3.0
        assert late.sum() > 100
        assert np.max(np.abs(np.asarray(wrap_angle(z[i, late, 2])))) <= 0.05
    assert np.all(np.asarray(batch.max_abs_u) <= U_MAX + 1e-9)
    assert np.max(np.abs(np.asarray(traj.u))) > 0.9 * U_MAX  # the limit is reached (the test can fail)


@pytest.mark.slow  # reads the 8 s batch
def test_from_hanging_the_law_hands_over_once_and_stays(batch):
    handed = np.asarray(batch.trajectory.xc[..., 4]) > 0
    switches = np.count_nonzero(np.diff(handed.astype(int), axis=1), axis=1)
    np.testing.assert_array_equal(switches, 1)
    assert not handed[:, 0].any()


@pytest.mark.slow
def test_pendulum_energy_rises_by_the_work_of_the_torque(nominal):
    """Unforced plant (no disturbance, no friction): the total energy changes by the work of
    the applied torque, int u phi1dot dt; the pendulum's own energy, computed here from the
    parameters, climbs from -2 m2 g l2 (hanging) to near 0 (upright) within 3 s."""
    config = fj.SimConfig(t_final=3.0, solver="lawson_rk4", dt=2.5e-4, save_every=1, disturbance=NoDisturbance(),
                          actuator=Actuator(u_max=U_MAX), criteria=swing_up_criteria())
    ctrl = _swing_up(nominal, catch_angle=1e-6)  # never hands over: the swing-up law alone
    res = fj.simulate(ctrl, nominal, HANGING[0], config)
    traj = res.trajectory
    z, u, t = np.asarray(traj.z), np.asarray(traj.u), np.asarray(traj.t)
    total = np.asarray(jax.vmap(lambda zz: energy(nominal, zz))(jnp.asarray(z)))
    work = np.concatenate([[0.0], np.cumsum(np.diff(t) * 0.5 * (u[1:] * z[1:, 1] + u[:-1] * z[:-1, 1]))])
    # u is discontinuous where sgn(phi2dot cos phi2) flips: the trapezoid rule is first order there.
    assert np.max(np.abs(total - total[0] - work)) <= 5e-3 * np.max(np.abs(work))
    p = nominal
    mgl = float(p.m2 * p.g * p.l2)
    e_pend = 0.5 * float(p.J2 + p.m2 * p.l2**2) * z[:, 3] ** 2 + mgl * (np.cos(z[:, 2]) - 1.0)
    assert e_pend[0] == pytest.approx(-2 * mgl)
    assert e_pend[-1] > -0.1 * mgl
    # Rising: its running maximum over 0.5 s windows grows window by window until near the top.
    windows = e_pend[: len(e_pend) // 6 * 6].reshape(6, -1).max(axis=1)
    below = windows < -0.1 * mgl
    assert np.all(np.diff(windows)[below[:-1]] > 0)


def test_swing_up_is_jit_and_grad_safe(nominal, check_central_difference):
    ctrl = _swing_up(nominal)
    z = jnp.array([0.1, 0.5, 3.0, -1.0])
    xc = ctrl.init(z)

    def torque(a_max):
        law = SwingUp(balance=ctrl.balance, params=nominal, a_max=a_max, u_limit=10.0)
        return law.control(xc, z, 0.0)

    g = jax.jit(jax.grad(torque))(20.0)
    assert np.isfinite(g) and g != 0.0
    check_central_difference(g, torque, 20.0, 1e-2)  # a_max ~ 20 rad/s^2: step 1e-2
    near = jnp.array([0.0, 0.0, 2 * math.pi - 0.1, 0.0])  # inside the catch box once wrapped
    assert bool(ctrl.inside(near))
    np.testing.assert_allclose(ctrl.control(xc, near, 0.0),
                               ctrl.balance.control(xc[:4], jnp.array([0.0, 0.0, -0.1, 0.0]), 0.0), rtol=1e-12)


def test_sampled_form_latches_once_and_resets_the_ndo_at_the_hand_over(nominal):
    ctrl = _swing_up(nominal)
    aux = ctrl.sampled_prepare(1e-3)
    hanging, inside, outside = (jnp.array(v) for v in ([0.0, 0.0, math.pi, 1.0], [0.0, 0.0, 0.1, -1.0],
                                                          [0.0, 0.0, 0.5, 2.0]))
    s = ctrl.sampled_init(hanging)
    s = ctrl.sampled_update(s, hanging, 0.1, aux)
    assert float(s[4]) == 0.0
    np.testing.assert_array_equal(s[:4], ctrl.balance.sampled_init(hanging))  # held at its start while swinging
    np.testing.assert_allclose(ctrl.sampled_control(s, hanging, 0.0), ctrl.swing_torque(hanging))
    # At the hand-over sample the NDO starts from the reading, as the NDO-SMC's own first sample.
    np.testing.assert_allclose(ctrl.sampled_control(s, inside, 0.0),
                               ctrl.balance.sampled_control(ctrl.balance.sampled_init(inside), inside, 0.0))
    s = ctrl.sampled_update(s, inside, 0.1, aux)
    assert float(s[4]) == 1.0
    s = ctrl.sampled_update(s, outside, 0.1, aux)
    assert float(s[4]) == 1.0  # latched: leaving the catch set within the release angle does not switch back
    np.testing.assert_allclose(ctrl.sampled_control(s, outside, 0.0), ctrl.balance.sampled_control(s[:4], outside, 0.0))
    fallen = jnp.array([0.0, 0.0, float(ctrl.release_angle) + 0.05, 2.0])
    s = ctrl.sampled_update(s, fallen, 0.1, aux)
    assert float(s[4]) == 0.0  # past the release angle: swinging up again, the NDO restarts at the next catch
    np.testing.assert_allclose(ctrl.sampled_control(s, fallen, 0.0), ctrl.swing_torque(fallen))


def test_the_continuous_latch_rises_in_the_catch_set_and_falls_past_the_release_angle(nominal):
    ctrl = _swing_up(nominal)
    inside, between, fallen = (jnp.array(v) for v in ([0.0, 0.0, 0.1, -1.0], [0.0, 0.0, 0.5, 2.0],
                                                       [0.0, 0.0, float(ctrl.release_angle) + 0.05, 2.0]))
    on = jnp.concatenate([jnp.full(4, 0.3), jnp.ones(1)])
    zdot = jnp.zeros(4)
    assert float(ctrl.state_rhs(ctrl.init(inside), inside, 0.0, zdot)[4]) > 0  # rises
    assert float(ctrl.state_rhs(on, between, 0.0, zdot)[4]) == 0.0 and bool(ctrl.handed_over(on, between))  # holds
    falling = ctrl.state_rhs(on, fallen, 0.0, zdot)
    assert float(falling[4]) < 0 and not bool(ctrl.handed_over(on, fallen))  # released at once, the latch falls
    np.testing.assert_allclose(falling[:4], -on[:4] * LATCH_RATE)  # the NDO decays to its start


RESWING = np.array([-0.238, 1.674, -0.069, 2.74])
"""In the catch set at t = 0, but under 0.25 N m the NDO-SMC loses it (released at 0.72 s); caught again at 3.66 s."""


@pytest.fixture(scope="module")
def reswing(nominal, varied):
    """RESWING under 0.25 N m, 5 s: the default release angle and one past pi (never released: the old latch)."""
    config = fj.SimConfig(t_final=5.0, solver="lawson_rk4", dt=0.01, save_every=5, actuator=Actuator(u_max=0.25),
                          criteria=swing_up_criteria())
    law = _swing_up(nominal, u_limit=0.25)
    laws = dataclasses.replace(law, release_angle=np.array([float(law.release_angle), 4.0]))
    return law, fj.simulate_batch(laws, varied, np.stack([RESWING, RESWING]), config,
                                  controller_axes=batch_axes(laws, release_angle=0))


def test_a_failed_catch_is_released_and_the_second_catch_balances(reswing):
    law, res = reswing
    tr = res.trajectory
    on = np.asarray(jax.vmap(jax.vmap(law.handed_over))(tr.xc, tr.z))
    final = np.asarray(res.final_z)
    phi2 = np.asarray(wrap_angle(final[:, 2]))
    # released: on at t = 0, off after the failed catch, on again, and upright at the end
    assert on[0, 0] and np.count_nonzero(np.diff(on[0].astype(int))) == 2
    assert abs(phi2[0]) <= 0.05 and abs(final[0, 3]) <= 0.5
    # the latch that never releases keeps the NDO-SMC on a lost pendulum: not balanced
    assert fj.STATUS_NAMES[int(res.status[1])] != "stabilized" and not (abs(phi2[1]) <= 0.05 and abs(final[1, 3]) <= 0.5)


def test_swing_up_balances_from_hanging_over_a_spread_of_pendulum_masses(nominal, varied):
    """m2 of the varied plant scaled 0.7 ... 1.3 (one batch), 0.5 N m, 6 s: every case stabilized."""
    scales = np.array([0.7, 0.85, 1.0, 1.15, 1.2, 1.3])
    plants = fj.FurutaParams(**{f: np.asarray(getattr(varied, f)) * (scales if f == "m2" else np.ones_like(scales))
                                for f in ("m2", "l1", "l2", "J1", "J2", "g")})
    config = fj.SimConfig(t_final=6.0, solver="lawson_rk4", dt=0.01, actuator=Actuator(u_max=U_MAX),
                          criteria=swing_up_criteria())
    res = fj.simulate_batch(_swing_up(nominal), plants, np.tile([0.0, 0.0, math.pi, 0.0], (len(scales), 1)), config)
    assert [fj.STATUS_NAMES[int(s)] for s in res.status] == ["stabilized"] * len(scales)
    assert np.all(np.asarray(res.max_abs_u) <= U_MAX + 1e-9)


@pytest.mark.parametrize("field, value", [("k_energy", 0.0), ("a_max", -1.0), ("catch_angle", 0.0),
                                          ("catch_rate", float("nan")), ("u_limit", -0.5), ("k_p", -1.0), ("release_angle", 0.0),
                                          ("e_target", float("inf"))])
def test_bad_gains_raise_naming_the_field(nominal, field, value):
    with pytest.raises(ValueError, match=f"SwingUp.{field}"):
        _swing_up(nominal, **{field: value})


def test_bad_observer_mode_and_balance_raise(nominal):
    with pytest.raises(ValueError, match="SwingUp.observer"):
        _swing_up(nominal, observer="frozen")
    with pytest.raises(ValueError, match="SwingUp.balance"):
        SwingUp(balance=fj.StateFeedback(K=[1.0, 2.0, 3.0, 4.0]), params=nominal)


@pytest.mark.slow
def test_evaluate_cli_runs_a_swing_up_from_hanging(tmp_path):
    gains, cases, out = tmp_path / "g.json", tmp_path / "c.json", tmp_path / "r.json"
    gains.write_text(json.dumps({"controller": "swing_up", "u_limit": U_MAX}))
    cases.write_text(json.dumps([{"ic": [0, 0, math.pi, 0], "disturbance": False}]))
    rc = run_cli(["evaluate", "--gains", str(gains), "--cases", str(cases), "--out", str(out), "--u-max", str(U_MAX),
                  "--t-final", "8", "--no-progress"])
    assert rc == 0
    (record,) = json.loads(out.read_text())["results"]
    assert record["status"] == "stabilized"
    assert record["max_abs_u"] <= U_MAX + 1e-9
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"controller": "swing_up", "catch_angle": -1}))
    assert run_cli(["evaluate", "--gains", str(bad), "--cases", str(cases), "--out", str(out), "--no-progress"]) == 2
