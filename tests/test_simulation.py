"""Closed-loop simulator: accuracy, cross-check with scipy, statuses, batching, validation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.sim.simulation import DEFAULT_DT, closed_loop_rhs, initial_state

from conftest import SHORT

FULL = fj.SimConfig()  # 20 s, RK4 reference, default dt


@pytest.fixture(scope="module")
def ic1_default(varied):
    return np.asarray(fj.simulate(fj.NdoSmc.paper(), varied, paper.IC1, FULL).metrics)


@pytest.mark.slow
def test_default_step_is_converged_for_ic1(varied, ic1_default):
    half = fj.SimConfig(dt=DEFAULT_DT / 2)
    m_half = np.asarray(fj.simulate(fj.NdoSmc.paper(), varied, paper.IC1, half).metrics)
    rel = np.abs(ic1_default / m_half - 1)
    assert np.all(rel < 1e-3), rel


@pytest.mark.slow
def test_metrics_match_scipy_solve_ivp(varied, ic1_default):
    ctrl = fj.NdoSmc.paper()
    dist = FULL.disturbance
    rhs = jax.jit(lambda t, x: closed_loop_rhs(ctrl, varied, dist, t, x)[0])
    jac = jax.jit(jax.jacfwd(lambda t, x: closed_loop_rhs(ctrl, varied, dist, t, x)[0], argnums=1))
    x0 = np.asarray(initial_state(ctrl, jnp.asarray(paper.IC1)))
    sol = solve_ivp(lambda t, x: np.asarray(rhs(t, x)), (0.0, FULL.t_final), x0, method="Radau",
                    rtol=1e-9, atol=1e-11, jac=lambda t, x: np.asarray(jac(t, x)))
    assert sol.success
    m_ref = sol.y[4 + ctrl.state_size : 4 + ctrl.state_size + 8, -1].reshape(2, 4)
    np.testing.assert_allclose(ic1_default, m_ref, rtol=5e-3)


@pytest.mark.slow
def test_fast_solver_matches_reference(varied, ic1_default):
    m = np.asarray(fj.simulate(fj.NdoSmc.paper(), varied, paper.IC1, fj.SimConfig.fast()).metrics)
    np.testing.assert_allclose(m, ic1_default, rtol=1e-4)


@pytest.mark.slow
def test_paper_statuses(varied):
    ics = np.stack([paper.IC1, paper.IC2])
    ndo = fj.simulate_batch(fj.NdoSmc.paper(), varied, ics, fj.SimConfig.fast())
    assert [fj.STATUS_NAMES[s] for s in np.asarray(ndo.status)] == ["stabilized", "stabilized"]
    coupled = fj.simulate(fj.CoupledSmc.paper(), varied, paper.IC2, fj.SimConfig(t_final=1.0))
    assert fj.STATUS_NAMES[int(coupled.status)] == "singular"
    assert 0.0 < float(coupled.t_event) < 1.0
    assert np.all(np.isfinite(np.asarray(coupled.metrics)))


def test_nonfinite_is_labelled_and_does_not_poison_batch(varied):
    # An absurd initial rate overflows the state to inf within a step (phi2dot^2 terms).
    ctrl = fj.StateFeedback.lqr()
    res = fj.simulate_batch(ctrl, varied, np.array([[0.0, 0.0, 0.1, 1e200], [0.0, 0.0, 0.0, 0.0]]), SHORT, disturbance_scale=np.zeros(2))
    names = [fj.STATUS_NAMES[s] for s in np.asarray(res.status)]
    assert names[0] == "nonfinite"
    assert names[1] == "stabilized"  # the origin is an equilibrium without disturbance
    assert np.all(np.isfinite(np.asarray(res.metrics)))
    summary = fj.batch_summary(res)
    assert summary["counts"]["nonfinite"] == 1 and summary["stabilized_fraction"] == 0.5
    assert all(np.isfinite(v) for a in summary["mean"].values() for v in a.values())


def test_divergence_is_detected_with_event_time(varied):
    res = fj.simulate(fj.StateFeedback(K=jnp.zeros(4)), varied, jnp.array([0.0, 0.0, 0.3, 0.0]), fj.SimConfig(t_final=3.0))
    assert fj.STATUS_NAMES[int(res.status)] == "diverged"
    assert 0.0 < float(res.t_event) < 3.0
    assert abs(float(res.final_z[2])) <= np.pi / 2 + 0.1


@pytest.mark.slow
def test_vmap_over_initial_conditions_equals_single_runs(varied, rng):
    ctrl = fj.NdoSmc.paper()
    ics = rng.uniform([-1, -0.5, -0.5, -0.5], [1, 0.5, 0.5, 0.5], size=(3, 4))
    batch = fj.simulate_batch(ctrl, varied, ics, SHORT)
    for i, ic in enumerate(ics):
        one = fj.simulate(ctrl, varied, ic, SHORT)
        np.testing.assert_allclose(np.asarray(batch.metrics[i]), np.asarray(one.metrics), rtol=1e-12)


@pytest.mark.slow
def test_vmap_over_parameter_sets(nominal):
    ctrl = fj.NdoSmc.paper()
    m2 = nominal.m2 * np.array([1.0, 1.5])
    params = dataclasses.replace(nominal, m2=m2)
    batch = fj.simulate_batch(ctrl, params, np.tile(paper.IC1, (2, 1)), SHORT)
    heavy = fj.simulate(ctrl, dataclasses.replace(nominal, m2=float(m2[1])), paper.IC1, SHORT)
    np.testing.assert_allclose(np.asarray(batch.metrics[1]), np.asarray(heavy.metrics), rtol=1e-12)
    assert not np.allclose(np.asarray(batch.metrics[0]), np.asarray(batch.metrics[1]))


def test_user_vmap_of_rollout_over_gains(varied):
    ctrl = fj.NdoSmc.paper()
    c1 = jnp.array([10.0, 15.0])
    batched = dataclasses.replace(ctrl, c1=c1)
    axes = fj.batch_axes(batched, c1=0)
    res = jax.jit(jax.vmap(fj.rollout, in_axes=(axes, None, None, None)), static_argnums=3)(batched, varied, jnp.asarray(paper.IC1), SHORT)
    single = fj.simulate(ctrl, varied, paper.IC1, SHORT)
    np.testing.assert_allclose(np.asarray(res.metrics[1]), np.asarray(single.metrics), rtol=1e-12)


def test_disturbance_switch(varied):
    ctrl = fj.NdoSmc.paper()
    on = fj.simulate_batch(ctrl, varied, np.zeros((2, 4)), SHORT, disturbance_scale=np.array([1.0, 0.0]))
    assert float(on.metrics[1, 0, 0]) == 0.0  # at rest without disturbance: stays at rest
    assert float(on.metrics[0, 0, 0]) > 0.0


def test_metrics_accumulate_the_index_definitions(varied):
    # ISE/IAE from the scan against quadrature of the recorded trajectory.
    res = fj.simulate(fj.NdoSmc.paper(), varied, paper.IC1, fj.SimConfig(t_final=0.5, save_every=10))
    t, z = np.asarray(res.trajectory.t), np.asarray(res.trajectory.z)
    for i, col in enumerate((0, 2)):
        x = z[:, col]
        expected = [np.trapezoid(np.abs(x), t), np.trapezoid(t * np.abs(x), t), np.trapezoid(x**2, t), np.trapezoid(t * x**2, t)]
        np.testing.assert_allclose(np.asarray(res.metrics[i]), expected, rtol=1e-5)


def test_step_rule_rejects_absurd_gains(varied):
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.simulate(fj.StateFeedback(K=jnp.array([0.0, 0.0, -1e9, 0.0])), varied, paper.IC1, SHORT)


def test_float32_run_stays_float32(varied):
    res = fj.simulate(fj.NdoSmc.paper(), varied, np.asarray(paper.IC1, np.float32), SHORT)
    assert res.metrics.dtype == jnp.float32
    ref = fj.simulate(fj.NdoSmc.paper(), varied, paper.IC1, SHORT)
    np.testing.assert_allclose(np.asarray(res.metrics), np.asarray(ref.metrics), rtol=1e-3)


@pytest.mark.parametrize(
    "z0, config, match",
    [
        (paper.IC1, fj.SimConfig(t_final=0.5, dt=2e-4), "dt must be at most"),
        (paper.IC1, fj.SimConfig(t_final=0.5, dt=-1e-4), "dt must be"),
        (paper.IC1, fj.SimConfig(t_final=0.5, dt=3e-5), "divisor of t_final"),
        (paper.IC1[:3], SHORT, "z0 must be of shape"),
        (np.array([np.nan, 0, 0, 0]), SHORT, "z0 must be finite"),
    ],
)
def test_bad_simulation_input(varied, z0, config, match):
    with pytest.raises(ValueError, match=match):
        fj.simulate(fj.NdoSmc.paper(), varied, z0, config)


def test_unknown_solver_is_rejected_at_construction():
    with pytest.raises(ValueError, match="solver must be one of"):
        fj.SimConfig(t_final=0.5, solver="euler")


def test_new_values_do_not_retrace(varied, nominal):
    from furuta_jax.sim import simulation

    ctrl = fj.NdoSmc.paper()
    fj.simulate(ctrl, varied, paper.IC1, SHORT)
    before = simulation._run_jit._cache_size()
    fj.simulate(dataclasses.replace(ctrl, c1=jnp.asarray(12.0), p=jnp.asarray([500.0, 20000, 40, 1200])), nominal, paper.IC2, SHORT)
    assert simulation._run_jit._cache_size() == before
