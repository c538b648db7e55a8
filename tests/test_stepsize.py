"""The map's step rule (furuta_jax.sim.stepsize): what it picks, checked against the stability
polynomial independently, and labels at its step against a 10x smaller one."""

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.sim.simulation import closed_loop_jacobian
from furuta_jax.solvers import rk4_stable
from furuta_jax.sim.stepsize import AUTO_MARGIN, MAX_AUTO_DT, auto_dt


def test_rule_picks_the_largest_fitting_step(varied):
    ctrl = fj.NdoSmc.paper()
    assert auto_dt([ctrl], varied) == MAX_AUTO_DT  # Lawson: limit 5.4e-2 s / 2, capped
    assert auto_dt([ctrl], varied, "rk4") == 4e-5  # RK4: the observer pole, 9.9e-5 s / 2 -> 4e-5 on the ladder
    assert auto_dt([ctrl], varied, t_final=0.015) == 5e-3  # divides the horizon
    assert auto_dt([ctrl], varied, sampling=fj.Sampling(Ts=2e-3)) <= 2e-3
    with pytest.raises(ValueError, match="margin"):
        auto_dt([ctrl], varied, margin=0.5)


def test_rule_step_is_stable_with_margin_on_the_sampled_rates(varied):
    # Independent of Solver.max_dt: RK4's amplification on the eigenvalues the step samples.
    ctrl = fj.NdoSmc.paper()
    dt = auto_dt([ctrl], varied, "rk4")
    rates = np.linalg.eigvals(closed_loop_jacobian(ctrl, varied))
    assert rk4_stable(rates, AUTO_MARGIN * dt)
    assert not rk4_stable(rates, 3 * AUTO_MARGIN * dt)  # and not far from the limit


def test_labels_and_metrics_at_the_rule_step(varied):
    ctrl = fj.NdoSmc.paper()
    x, y = np.meshgrid(np.linspace(-3.0, 3.0, 4), np.linspace(-1.5, 1.5, 4))
    z0 = np.zeros((16, 4))
    z0[:, 0], z0[:, 2] = x.ravel(), y.ravel()
    dt = auto_dt([ctrl], varied, t_final=2.0)
    coarse = fj.simulate_batch(ctrl, varied, z0, fj.SimConfig.fast(t_final=2.0, dt=dt))
    fine = fj.simulate_batch(ctrl, varied, z0, fj.SimConfig.fast(t_final=2.0, dt=dt / 10))
    np.testing.assert_array_equal(np.asarray(coarse.status), np.asarray(fine.status))
    alive = [fj.STATUS_NAMES.index("stabilized"), fj.STATUS_NAMES.index("unsettled")]
    ok = np.isin(np.asarray(fine.status), alive)  # ran the whole horizon
    assert ok.sum() >= 4 and (~ok).sum() >= 1  # both kinds of label are covered
    np.testing.assert_allclose(np.asarray(coarse.metrics)[ok], np.asarray(fine.metrics)[ok], rtol=2e-3)


def test_rule_respects_the_coupled_smc_cap(varied):
    """The stability rule alone would give the coupled SMC 1e-2 s, where its sgn() switching
    flips map labels; its class cap holds the step at 1e-3 s, also in a run with other laws."""
    coupled = fj.CoupledSmc.paper()
    assert auto_dt([coupled], varied, t_final=10.0) == pytest.approx(fj.CoupledSmc.auto_dt_cap)
    assert auto_dt([fj.NdoSmc.paper(), coupled], varied, t_final=10.0) <= fj.CoupledSmc.auto_dt_cap
    assert auto_dt([fj.NdoSmc.paper()], varied, t_final=10.0) == pytest.approx(MAX_AUTO_DT)


@pytest.fixture
def compilation_cache_dir():
    """Sets jax_compilation_cache_dir (yields a setter); restores the previous value."""
    import jax

    before = jax.config.jax_compilation_cache_dir
    yield lambda path: jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_compilation_cache_dir", before)


def test_limits_are_stored_beside_a_persistent_compilation_cache(varied, tmp_path, monkeypatch, compilation_cache_dir):
    from furuta_jax.sim import step_checks

    controller, config = fj.NdoSmc.paper(), fj.SimConfig(t_final=1.0, solver="lawson_rk4", dt=1e-2)
    compilation_cache_dir(None)
    fresh = step_checks.step_limit(controller, varied, config)
    compilation_cache_dir(str(tmp_path))
    assert step_checks.step_limit(controller, varied, config) == fresh
    (stored,) = (tmp_path / "furuta_jax_step_limits").iterdir()
    assert float(stored.read_text()) == fresh

    def no_jacobian(*args, **kwargs):
        raise AssertionError("the stored limit should have been read")

    monkeypatch.setattr(step_checks, "closed_loop_jacobian", no_jacobian)
    assert step_checks.step_limit(controller, varied, config) == fresh  # read back, no Jacobian
    other = fj.NdoSmc.paper(Omega=0.02)  # another value: another key, computed again
    with pytest.raises(AssertionError, match="should have been read"):
        step_checks.step_limit(other, varied, config)
