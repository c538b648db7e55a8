"""Performance-related properties without timing: no retracing when only values change,
the benchmark references agree with furuta_jax, the hot loop's vectorised sin/cos and log, and
the structural assumptions the fast integrator makes."""

import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.sim import simulation
from furuta_jax._internal import linalg
from furuta_jax._internal.linalg import log, sincos

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package

TINY = fj.SimConfig.fast(t_final=0.05)


def _f64(v):
    return jnp.asarray(v, dtype=jnp.float64)


@pytest.mark.slow
def test_new_gains_ics_and_parameters_do_not_retrace(varied, nominal):
    ctrl = fj.NdoSmc.paper()
    traces = []

    @jax.jit
    def run(c, p, z0):
        traces.append(1)
        return fj.rollout(c, p, z0, TINY).metrics

    gains = [ctrl, dataclasses.replace(ctrl, c1=_f64(12.0), c2=_f64(7.0), gamma=_f64(0.6), Omega=_f64(0.1),
                                       p=_f64([500.0, 20000.0, 40.0, 1200.0]))]
    for c in gains:
        for p in (varied, nominal, nominal.scaled(m2=1.2)):
            for z0 in (paper.IC1, paper.IC2, [0.1, 0.2, -0.3, 0.4]):
                run(c, p, jnp.asarray(z0, dtype=jnp.float64)).block_until_ready()
    assert len(traces) == 1

    fj.simulate(ctrl, varied, paper.IC1, TINY)
    fj.simulate_batch(ctrl, varied, np.stack([paper.IC1, paper.IC2]), TINY)
    before = (simulation._run_jit._cache_size(), simulation._run_batch_jit._cache_size())
    fj.simulate(gains[1], nominal, paper.IC2, TINY)
    fj.simulate_batch(gains[1], nominal, np.stack([paper.IC2, paper.IC1]), TINY, disturbance_scale=np.array([0.0, 1.0]))
    assert (simulation._run_jit._cache_size(), simulation._run_batch_jit._cache_size()) == before


REF_ICS = np.array([paper.IC1, paper.IC2, [0.3, 0.5, -1.3, 2.0], [-2.0, 0.0, 1.5, 0.0], [0.0, 0.0, 1.56, 0.0]])
REF_DIST = np.array([1.0, 1.0, 0.0, 1.0, 0.0])


@pytest.fixture(scope="module")
def reference_run(varied):
    ctrl = fj.NdoSmc.paper()
    cfg = fj.SimConfig(t_final=0.2)
    r = fj.simulate_batch(ctrl, varied, REF_ICS, cfg, disturbance_scale=REF_DIST)
    return ctrl, cfg, np.asarray(r.status), np.asarray(r.metrics)


@pytest.mark.slow
def test_numpy_reference_agrees_with_furuta_jax(varied, reference_run):
    from benchmarks import numpy_ref

    ctrl, cfg, status, metrics = reference_run
    c = numpy_ref.constants(ctrl, varied, cfg)
    st, m, _ = numpy_ref.simulate(c, REF_ICS, REF_DIST, cfg.dt, cfg.n_steps)
    np.testing.assert_array_equal(st, status)
    np.testing.assert_allclose(m, metrics, rtol=1e-9)


def test_numba_reference_agrees_with_furuta_jax(varied, reference_run):
    pytest.importorskip("numba")
    from benchmarks import numba_ref, numpy_ref

    ctrl, cfg, status, metrics = reference_run
    c = numpy_ref.constants(ctrl, varied, cfg)
    for early_exit in (False, True):
        st, m, _ = numba_ref.run(c, REF_ICS, REF_DIST, cfg.dt, cfg.n_steps, early_exit=early_exit)
        np.testing.assert_array_equal(st, status)
        np.testing.assert_allclose(m, metrics, rtol=1e-9)


def test_numba_lawson_step_agrees_with_furuta_jax(varied):
    # The like-for-like per-step reference: numba's Lawson RK4 against furuta_jax's fast setting.
    pytest.importorskip("numba")
    from benchmarks import numba_ref, numpy_ref

    ctrl, cfg = fj.NdoSmc.paper(), fj.SimConfig.fast(t_final=0.5)
    r = fj.simulate_batch(ctrl, varied, REF_ICS, cfg, disturbance_scale=REF_DIST)
    c = numpy_ref.constants(ctrl, varied, cfg)
    st, m, _ = numba_ref.run(c, REF_ICS, REF_DIST, cfg.dt, cfg.n_steps, early_exit=False, solver="lawson_rk4")
    np.testing.assert_array_equal(st, np.asarray(r.status))
    np.testing.assert_allclose(m, np.asarray(r.metrics), rtol=1e-9)
    rk4, _, _ = numba_ref.run(c, REF_ICS, REF_DIST, cfg.dt, cfg.n_steps, early_exit=False)
    assert not np.array_equal(rk4, st)  # plain RK4 at the Lawson step is not the same integrator


def test_vectorised_sincos_matches_libm():
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-4, 4, 20000), rng.uniform(-1e5, 1e5, 20000),
                        np.arange(-8, 9) * np.pi / 2 + 1e-9, [0.0, 1e-300, -1e-300]])
    s, c = (np.asarray(v) for v in jax.jit(sincos)(jnp.asarray(x)))
    for got, want in ((s, np.sin(x)), (c, np.cos(x))):
        ulp = np.abs(got - want) / np.spacing(np.maximum(np.abs(want), np.finfo(float).tiny))
        assert ulp.max() <= 2.0
    s, c = sincos(jnp.asarray([np.inf, -np.inf, np.nan, 2.0**31]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))
    d = jax.grad(lambda v: sincos(v)[0] + 3 * sincos(v)[1])(0.7)
    assert float(d) == pytest.approx(np.cos(0.7) - 3 * np.sin(0.7), rel=1e-15)
    s32, c32 = sincos(jnp.asarray([0.5], jnp.float32))
    assert s32.dtype == jnp.float32 and c32.dtype == jnp.float32


def test_vectorised_log_matches_libm():
    rng = np.random.default_rng(0)
    tiny = np.finfo(float).tiny
    x = np.concatenate([np.exp(rng.uniform(-700, 700, 20000)), rng.uniform(0.5, 2.0, 20000),
                        1.0 + rng.uniform(-1e-6, 1e-6, 2000), [tiny, 0.5, 1.0, 2.0, np.sqrt(0.5), np.sqrt(2.0),
                                                               np.finfo(float).max]])
    got = np.asarray(jax.jit(log)(jnp.asarray(x)))
    want = np.log(x)
    assert (np.abs(got - want) / np.spacing(np.maximum(np.abs(want), tiny))).max() <= 1.0
    assert got[np.flatnonzero(x == 1.0)[0]] == 0.0
    special = np.asarray(log(jnp.asarray([0.0, np.inf, -1.0, np.nan])))
    assert special[0] == -np.inf and special[1] == np.inf and np.isnan(special[2:]).all()
    assert float(jax.grad(log)(0.7)) == pytest.approx(1 / 0.7, rel=1e-15)
    assert log(jnp.asarray([0.5], jnp.float32)).dtype == jnp.float32


def test_vectorised_log_leaves_the_closed_loop_as_libm_gives_it(varied, monkeypatch):
    # The NDO-SMC's power-rate term through linalg.log against jnp.log (libm): statuses equal, the
    # rest to 1e-12 relative over a horizon with stabilizing and diverging lanes.
    ics = jnp.asarray([paper.IC1, paper.IC2, [0.2, -0.1, 1.4, 0.5], [0.0, 0.0, 1.5, 6.0]])
    config = fj.SimConfig.fast(t_final=0.4)

    def step():  # a new function each time: its own trace with the log of the moment
        return lambda z: fj.rollout_batch(fj.NdoSmc.paper(), varied, z, config)

    def run():
        return jax.jit(step())(ics)

    assert " log " not in str(jax.make_jaxpr(step())(ics))  # no log primitive left: nothing for libm
    vector = run()
    monkeypatch.setattr(linalg, "log", jnp.log)
    assert " log " in str(jax.make_jaxpr(step())(ics))
    libm = run()
    np.testing.assert_array_equal(np.asarray(vector.status), np.asarray(libm.status))
    assert len(set(np.asarray(libm.status).tolist())) > 1
    for field in ("metrics", "effort", "max_abs_u", "chattering", "final_z", "t_event"):
        np.testing.assert_allclose(np.asarray(getattr(vector, field)), np.asarray(getattr(libm, field)),
                                   rtol=1e-12, atol=1e-300, err_msg=field)


@pytest.mark.parametrize("assignment", ["as_printed", "swapped"])
def test_observer_propagators_are_exactly_block_diagonal(assignment):
    # The Lawson step skips the off-block products of exp(L dt): they must be exact zeros.
    ctrl = fj.NdoSmc.paper(assignment=assignment)
    for p in (ctrl.p, _f64([1.0, 3.0e4, 2.0, 10.0])):
        c = dataclasses.replace(ctrl, p=p)
        for dt in (1e-3, 5e-4, 2e-3):
            half, full = (np.asarray(m) for m in fj.LawsonRK4(dt).prepare(c))
            for M in (half, full, np.asarray(c.linear_part())):
                assert np.all(M[:2, 2:] == 0) and np.all(M[2:, :2] == 0)


@pytest.mark.slow
def test_block_skipping_equals_dense_products(varied, monkeypatch):
    ctrl = fj.NdoSmc.paper()
    cfg = fj.SimConfig.fast(t_final=0.5)
    z0 = jnp.asarray(paper.IC2)
    blocked = np.asarray(jax.jit(lambda z: fj.rollout(ctrl, varied, z, cfg).metrics)(z0))
    monkeypatch.setattr(fj.NdoSmc, "linear_blocks", None)
    dense = np.asarray(jax.jit(lambda z: fj.rollout(ctrl, varied, z, cfg).metrics)(z0))
    np.testing.assert_allclose(blocked, dense, rtol=1e-13)


def test_closed_loop_rhs_is_the_integrated_right_hand_side(varied):
    from furuta_jax.sim import closed_loop

    # The public flat closed_loop_rhs and the unstacked one the integrator uses agree.
    ctrl = fj.NdoSmc.paper()
    dist = fj.SimConfig().disturbance
    x = jnp.asarray(np.random.default_rng(1).normal(size=17))
    xdot, u, _ = simulation.closed_loop_rhs(ctrl, varied, dist, 0.7, x)
    d = dist(0.7)
    parts, u2, _ = closed_loop.rhs(ctrl, varied, jnp.asarray(0.7), (d[0], d[1]), tuple(x[i] for i in range(17)))
    np.testing.assert_array_equal(np.asarray(xdot), np.asarray(jnp.stack(parts)))
    zdot = fj.dynamics(varied, x[:4], u) + jnp.array([0.0, d[0], 0.0, d[1]])
    np.testing.assert_allclose(np.asarray(xdot[:4]), np.asarray(zdot), rtol=1e-14, atol=1e-14)
    assert float(u) == float(u2)


@pytest.mark.slow
def test_early_exit_gives_the_same_results(varied):
    ctrl = fj.NdoSmc.paper()
    z0 = np.array([paper.IC1, [0.0, 0.0, 1.5, 0.0], [2.0, 0.0, -1.4, 0.0], [0.0, 0.0, 1.56, 3.0]])
    base = fj.simulate_batch(ctrl, varied, z0, fj.SimConfig.fast(t_final=3.0, chunk=500))
    early = fj.simulate_batch(ctrl, varied, z0, fj.SimConfig.fast(t_final=3.0, chunk=500, early_exit=True))
    np.testing.assert_array_equal(np.asarray(early.status), np.asarray(base.status))
    np.testing.assert_array_equal(np.asarray(early.t_event), np.asarray(base.t_event))
    for field in ("metrics", "effort", "max_abs_u", "chattering", "final_z"):
        np.testing.assert_allclose(np.asarray(getattr(early, field)), np.asarray(getattr(base, field)), rtol=1e-12, atol=1e-14)
    single = fj.simulate(ctrl, varied, z0[1], fj.SimConfig.fast(t_final=3.0, chunk=500, early_exit=True))
    assert int(single.status) == int(base.status[1]) == fj.STATUS_NAMES.index("diverged")
