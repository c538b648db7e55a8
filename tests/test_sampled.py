"""Sampled-data control: zero-order hold, exact observer discretisation, sensors, delay."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.rig.sensors import Sampling, Sensors

EXACT = Sensors(velocity="exact")


def _cfg(Ts, t_final=2.0, **kw):
    return fj.SimConfig(t_final=t_final, dt=5e-5, sampling=Sampling(Ts=Ts, **kw))


NOISY = _cfg(1e-3, t_final=0.4, sensors=Sensors(noise_std=2e-3, seed=1))
"""Noisy sensors, 1 ms samples: one compiled run shared by the noise and gradient tests."""


@pytest.mark.slow
def test_zero_order_hold_converges_to_continuous_control_at_first_order(varied):
    ctrl = fj.NdoSmc.paper()
    cont = float(fj.simulate(ctrl, varied, paper.IC1, fj.SimConfig(t_final=1.0)).metric("phi2", "ITSE"))
    errs = [abs(float(fj.simulate(ctrl, varied, paper.IC1, _cfg(Ts, t_final=1.0, sensors=EXACT)).metric("phi2", "ITSE")) - cont)
            for Ts in (4e-4, 2e-4)]
    assert 1.6 < errs[0] / errs[1] < 2.4, errs  # ZOH: error proportional to Ts


def test_observer_update_is_the_exact_zero_order_hold_solution():
    from scipy.integrate import solve_ivp

    ctrl = fj.NdoSmc.paper(assignment="swapped")
    Ts = 2e-3
    rng = np.random.default_rng(3)
    s, z, u = rng.normal(size=4), rng.normal(size=4), 0.7
    got = np.asarray(ctrl.sampled_update(jnp.asarray(s), jnp.asarray(z), u, ctrl.sampled_prepare(Ts)))
    M = np.asarray(ctrl.linear_part())
    kd, kz = (np.asarray(g) for g in fj.controllers.observer.channel_gains(ctrl.p, ctrl.assignment))
    A, B = np.asarray(ctrl.A), np.asarray(ctrl.B)
    w = np.concatenate([[A[r] @ z + B[r] * u + kz[j] * z[r], -kd[j] * z[r]] for j, r in enumerate((1, 3))])
    ref = solve_ivp(lambda t, x: M @ x + w, (0.0, Ts), s, rtol=1e-12, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10)


def test_sensor_reading_quantizes_with_a_straight_through_derivative():
    sensors = Sensors(encoder_counts=4096)
    q = 2 * np.pi / 4096
    angles = jnp.array([0.123456, -1.0])
    read = np.asarray(sensors.read(angles, 3))
    np.testing.assert_allclose(read / q, np.round(read / q), atol=1e-9)
    assert np.all(np.abs(read - np.asarray(angles)) <= q / 2 + 1e-15)
    grad = jax.grad(lambda a: sensors.read(a, 3).sum())(angles)
    np.testing.assert_array_equal(np.asarray(grad), [1.0, 1.0])


@pytest.mark.slow
def test_noise_is_seeded_and_vmaps_over_seeds(varied):
    ctrl = fj.NdoSmc.paper()
    base = NOISY
    one = fj.simulate(ctrl, varied, paper.IC1, base)
    again = fj.simulate(ctrl, varied, paper.IC1, base)
    assert float(one.metric("phi2", "ITSE")) == float(again.metric("phi2", "ITSE"))

    def run(seed):
        sensors = dataclasses.replace(base.sampling.sensors, seed=seed)
        cfg = dataclasses.replace(base, sampling=dataclasses.replace(base.sampling, sensors=sensors))
        return fj.rollout(ctrl, varied, jnp.asarray(paper.IC1), cfg).metric("phi2", "ITSE")

    itse = np.asarray(jax.jit(jax.vmap(run))(jnp.arange(3)))
    assert len(set(itse.tolist())) == 3
    np.testing.assert_allclose(itse[1], float(one.metric("phi2", "ITSE")), rtol=1e-12)


@pytest.mark.slow
def test_delay_and_stateless_laws_run_sampled(varied):
    for ctrl in (fj.NdoSmc.paper(), fj.CoupledSmc.paper()):
        plain = fj.simulate(ctrl, varied, paper.IC1, _cfg(1e-3, t_final=0.3))
        late = fj.simulate(ctrl, varied, paper.IC1, _cfg(1e-3, t_final=0.3, delay=True))
        assert np.all(np.isfinite(np.asarray(plain.metrics)))
        assert float(plain.metric("phi2", "ITSE")) != float(late.metric("phi2", "ITSE"))


@pytest.mark.slow
def test_gradient_through_the_sampled_loop_matches_finite_differences(varied):
    cfg = NOISY  # values by simulate: the program test_noise_is_seeded_and_vmaps_over_seeds compiled
    z0 = jnp.asarray(paper.IC1)

    def itse(c1):
        return fj.rollout(fj.NdoSmc.paper(c1=c1), varied, z0, cfg).metric("phi2", "ITSE")

    def simulated(c1):
        return float(fj.simulate(fj.NdoSmc.paper(c1=c1), varied, z0, cfg).metric("phi2", "ITSE"))

    g = float(jax.jit(jax.grad(itse))(15.0))
    # c1 ~ 15, h = 1e-3: truncation h^2 f''' / 6 and round-off 3 s / h (s ~ 1e-17, measured) are 5e-9
    # and 2e-9 of g, 2e4 times under the tolerance
    h = 1e-3
    fd = (simulated(15.0 + h) - simulated(15.0 - h)) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4)


@pytest.mark.parametrize("build, match", [
    (lambda: fj.SimConfig(t_final=1.0, dt=5e-5, sampling=Sampling(Ts=7e-5)).validate(), "Ts must be a multiple of dt"),
    (lambda: fj.SimConfig(t_final=1.0, dt=5e-5, sampling=Sampling(Ts=3e-2)).validate(), "Ts must be a divisor of t_final"),
    (lambda: fj.SimConfig(t_final=1.0, dt=5e-5, sampling=Sampling(Ts=0.2)).validate(), "Ts must be at most t_final / 10"),
    (lambda: Sampling(Ts=-1.0), "Ts must be finite and > 0"),
    (lambda: Sensors(encoder_counts=2), "Sensors.encoder_counts must be"),
    (lambda: Sensors(velocity="kalman"), "Sensors.velocity must be one of"),
    (lambda: Sensors(noise_std=-0.1), "Sensors.noise_std must be"),
])
def test_bad_sampling_settings_raise_naming_the_field(build, match):
    with pytest.raises(ValueError, match=match):
        build()
