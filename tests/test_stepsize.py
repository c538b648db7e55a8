"""The map's step rule (furuta_jax.sim.stepsize): what it picks, checked against the stability
polynomial independently, and labels at its step against a 10x smaller one."""

import json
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


@pytest.mark.slow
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
    assert json.loads(stored.read_text())["limit"] == fresh

    def no_jacobian(*args, **kwargs):
        raise AssertionError("the stored limit should have been read")

    monkeypatch.setattr(step_checks, "closed_loop_jacobian", no_jacobian)
    assert step_checks.step_limit(controller, varied, config) == fresh  # read back, no Jacobian
    other = fj.NdoSmc.paper(Omega=0.02)  # another value: another key, computed again
    with pytest.raises(AssertionError, match="should have been read"):
        step_checks.step_limit(other, varied, config)


# The solvers' rule itself (Solver.max_dt): RK4 stable, safety times over, on the sampled rates.
RK4_REAL_LIMIT = 2.785293563405282
"""RK4's stability boundary on the negative real axis: the root of 1 + z + z^2/2 + z^3/6 + z^4/24 = 1."""


def _diagonal_limit(solver, rates):
    """The rule's stability part on a closed loop whose Jacobian is diag(rates), for a law
    without state (4 rates): max_dt, with the accuracy bound (if any) scaled out of reach."""
    jacobian = np.diag(np.asarray(rates, dtype=float))
    limit = solver.max_dt(fj.CoupledSmc.paper(), jacobian)
    if solver.accuracy_reach:  # the bound is reach / max|rate|: compare it with the stability part alone
        top = np.max(np.abs(rates))
        assert limit == pytest.approx(min(solver.stability_limit(np.asarray(rates, complex)), solver.accuracy_reach / top),
                                      rel=1e-12)
        return solver.stability_limit(np.linalg.eigvals(jacobian))
    return limit


@pytest.mark.parametrize("rate", [-0.7, -10.0, -28000.0])
def test_rule_limit_of_one_real_rate_is_rk4s_real_boundary(rate):
    for solver in (fj.RK4(), fj.LawsonRK4()):
        limit = _diagonal_limit(solver, [rate, 0.0, 0.0, 0.0])
        assert limit == pytest.approx(RK4_REAL_LIMIT / abs(rate) / solver.safety, rel=1e-12)
        assert rk4_stable([rate * solver.safety], limit)
        assert not rk4_stable([rate * solver.safety], limit * (1 + 1e-9))


def test_rule_ignores_rounding_level_rates():
    """Rates at rounding level (-2.8e-28 is what eigvals gives for an exactly zero rate of the
    printed compensation's Jacobian on some machines) give the limit of the rates without them."""
    for solver in (fj.RK4(), fj.LawsonRK4()):
        clean = _diagonal_limit(solver, [0.0, 0.0, -10.0, -28000.0])
        assert clean == pytest.approx(RK4_REAL_LIMIT / 28000.0 / solver.safety, rel=1e-12)
        assert _diagonal_limit(solver, [-2.8e-28, 1e-30, -10.0, -28000.0]) == pytest.approx(clean, rel=1e-9)
        assert _diagonal_limit(solver, [-2.8e-28, 0.0, 0.0, -10.0]) == pytest.approx(clean * 2800.0, rel=1e-9)


@pytest.mark.parametrize("compensation", ["consistent", "as_printed"])
def test_rule_on_the_closed_loop_is_unmoved_by_rounding(nominal, compensation):
    """The real closed loops, with each entry of the Jacobian moved by rounding-level noise
    (as another BLAS or compiler would): the limits move by no more than 1e-9 relative. The
    printed compensation's limits equal the consistent one's (same sampled rates)."""
    from furuta_jax.sim.closed_loop import closed_loop_jacobian

    rng = np.random.default_rng(7)
    controller = fj.NdoSmc.paper(compensation=compensation)
    reference = fj.NdoSmc.paper(compensation="consistent")
    jacobian = closed_loop_jacobian(controller, nominal)
    for solver in (fj.RK4(), fj.LawsonRK4()):
        limit = solver.max_dt(controller, jacobian)
        assert limit == pytest.approx(solver.max_dt(reference, closed_loop_jacobian(reference, nominal)), rel=1e-9)
        for _ in range(3):
            noisy = jacobian * (1 + 4 * np.finfo(float).eps * rng.standard_normal(jacobian.shape))
            assert solver.max_dt(controller, noisy) == pytest.approx(limit, rel=1e-9)
    assert fj.LawsonRK4().max_dt(controller, jacobian) > 1e-2  # the plant's rates, not the observer's


def test_rule_raises_an_internal_error_where_it_finds_no_limit(monkeypatch):
    """A limit of 0 s (or an unbracketed one) is a bug of the rule, not a user's error."""
    import sys

    rule = sys.modules[fj.Solver.__module__]  # the module of the rule and its stability test
    monkeypatch.setattr(rule, "rk4_stable", lambda rates, dt: False)  # no step is stable: limit 0
    with pytest.raises(RuntimeError, match="no stable step"):
        _diagonal_limit(fj.RK4(), [0.0, 0.0, -10.0, -28000.0])
    monkeypatch.setattr(rule, "rk4_stable", lambda rates, dt: True)  # stable at the bracket
    with pytest.raises(RuntimeError, match="bracket"):
        _diagonal_limit(fj.RK4(), [0.0, 0.0, -10.0, -28000.0])
    assert _diagonal_limit(fj.RK4(), [0.0, 0.0, 0.0, 0.0]) == np.inf  # no rate to sample: no limit
