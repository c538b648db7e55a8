"""Built-in disturbances: Step, SumOfSines, BandLimitedNoise, TimeFunction, Sum/Scaled:
shapes, values, validation, jit/vmap/grad, and a closed-loop run."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper

T = jnp.linspace(0.0, 20.0, 4001)
SHAPES = [(), (7,), (3, 4)]


def _two(t):
    return jnp.stack([jnp.sin(t), t**2], axis=-1)


TWO = fj.TimeFunction(_two)
ALL = [fj.Step(), fj.SumOfSines(), fj.BandLimitedNoise(), TWO, fj.Step() + fj.Sinusoids(), 0.5 * fj.BandLimitedNoise()]


@pytest.mark.parametrize("d", ALL, ids=lambda d: type(d).__name__)
@pytest.mark.parametrize("shape", SHAPES, ids=str)
def test_shape_dtype_and_jit(d, shape):
    t = jnp.full(shape, 1.5)
    out = d(t)
    assert out.shape == shape + (2,) and out.dtype == jnp.float64
    np.testing.assert_allclose(jax.jit(lambda d, t: d(t))(d, t), out, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("d", ALL, ids=lambda d: type(d).__name__)
def test_hashable_in_a_config(d):
    assert hash(fj.SimConfig.fast(t_final=0.5, disturbance=d)) == hash(fj.SimConfig.fast(t_final=0.5, disturbance=d))


def test_step_values_per_channel_and_gradient_in_size():
    d = fj.Step(t0=(1.0, 2.0), size=(0.5, -0.3))
    out = np.asarray(d(jnp.array([0.0, 1.0, 1.5, 2.0, 3.0])))
    np.testing.assert_array_equal(out, [[0, 0], [0.5, 0], [0.5, 0], [0.5, -0.3], [0.5, -0.3]])
    np.testing.assert_array_equal(fj.Step(t0=1.0, size=(1.0, 2.0))(jnp.array([0.5, 1.0])), [[0, 0], [1, 2]])
    g = jax.grad(lambda s: jnp.sum(fj.Step(t0=(1.0, 2.0), size=s)(T)))(jnp.array([0.5, -0.3]))
    np.testing.assert_array_equal(g, [np.sum(T >= 1.0), np.sum(T >= 2.0)])


def test_sinusoids_equal_a_one_term_sum_of_sines():
    for a, w, p in [((1.0, 0.5), 0.3, (0.0, math.pi / 2)), ((0.2, -0.7), 4.0, (1.0, -2.0))]:
        one = fj.SumOfSines(amplitude=[a], omega=[w], phase=[p])
        np.testing.assert_allclose(one(T), fj.Sinusoids(a, w, p)(T), rtol=0, atol=1e-14)
    np.testing.assert_allclose(fj.SumOfSines()(T), fj.Sinusoids()(T), rtol=0, atol=1e-14)


def test_sum_of_sines_adds_terms_and_differentiates():
    amp, om, ph = np.array([[1.0, 0.2], [0.3, 0.4], [0.0, 2.0]]), np.array([0.3, 2.0, 7.0]), np.array([[0, 1], [2, 3], [4, 5.0]])
    want = sum(fj.Sinusoids(amp[k], om[k], ph[k])(T) for k in range(3))
    np.testing.assert_allclose(fj.SumOfSines(amp, om, ph)(T), want, rtol=0, atol=1e-13)
    g = jax.grad(lambda a: jnp.sum(fj.SumOfSines(a, om, ph)(T)))(jnp.asarray(amp))
    np.testing.assert_allclose(g, np.sin(np.asarray(T)[:, None, None] * om[:, None] + ph).sum(0), rtol=1e-12, atol=1e-12)


def test_noise_is_reproducible_and_seeded():
    a = fj.BandLimitedNoise(seed=3)(T)
    np.testing.assert_array_equal(a, fj.BandLimitedNoise(seed=3)(T))
    assert not np.allclose(a, fj.BandLimitedNoise(seed=4)(T))
    assert not np.allclose(a[:, 0], a[:, 1])  # independent channels
    seeds = jnp.arange(4)
    batch = jax.jit(jax.vmap(lambda s: fj.BandLimitedNoise(seed=s)(T)))(seeds)
    np.testing.assert_allclose(batch[3], a, rtol=1e-12, atol=1e-14)
    assert len({float(batch[i, 100, 0]) for i in range(4)}) == 4


def test_noise_phases_do_not_depend_on_precision():
    # phases are drawn in float32 whether or not float64 is on
    p = fj.BandLimitedNoise(seed=7).phases()
    assert p.dtype == jnp.float32 and p.shape == (100, 2)
    assert np.all((np.asarray(p) >= 0) & (np.asarray(p) < 2 * np.pi))


@pytest.mark.parametrize("std,cutoff,t_max", [((0.2, 0.05), 5.0, 20.0), ((1.0, 3.0), 2.5, 40.0)])
def test_noise_std_and_band_limit(std, cutoff, t_max):
    fs = 8 * cutoff
    n = int(round(t_max * fs))
    t = jnp.arange(n) / fs
    x = np.asarray(fj.BandLimitedNoise(std=std, cutoff=cutoff, t_max=t_max, seed=11)(t))
    np.testing.assert_allclose(x.std(0), std, rtol=0.02)
    np.testing.assert_allclose(x.mean(0), 0.0, atol=1e-10)
    # a shorter window is still within 10 %
    np.testing.assert_allclose(x[: n // 2].std(0), std, rtol=0.1)
    power = np.abs(np.fft.rfft(x, axis=0)) ** 2
    f = np.fft.rfftfreq(n, 1 / fs)
    above = power[f > cutoff * 1.001].sum(0) / power.sum(0)
    assert np.all(above < 1e-20), above
    assert np.all(power[(f > 0) & (f <= cutoff)].min(0) > 0.1 * power.max(0))  # flat in the band


def test_noise_is_linear_in_std_and_differentiable():
    std = jnp.array([0.2, 0.4])
    d = fj.BandLimitedNoise(std=std, seed=2)(T)
    g = jax.grad(lambda s: jnp.sum(fj.BandLimitedNoise(std=s, seed=2)(T)))(std)
    np.testing.assert_allclose(g, d.sum(0) / std, rtol=1e-10)


def test_time_function_broadcasts_and_validates():
    np.testing.assert_allclose(TWO(T), _two(T))
    const = fj.TimeFunction(lambda t: jnp.array([0.1, -0.2]))
    np.testing.assert_allclose(const(jnp.zeros((3, 2))), np.broadcast_to([0.1, -0.2], (3, 2, 2)))
    g = jax.grad(lambda t: jnp.sum(TWO(t)))(2.0)
    np.testing.assert_allclose(g, math.cos(2.0) + 4.0)
    for bad in [lambda t: t, lambda t: jnp.stack([t, t, t], -1), lambda t: jnp.zeros((1,) + t.shape + (2,))]:
        with pytest.raises(ValueError, match=r"TimeFunction\.fn must return an array broadcastable"):
            fj.TimeFunction(bad)
    with pytest.raises(ValueError, match=r"TimeFunction\.fn must be a callable"):
        fj.TimeFunction(3.0)
    with pytest.raises(ValueError, match=r"TimeFunction\.fn must be a JAX-traceable"):
        fj.TimeFunction(lambda t: np.stack([np.sin(np.asarray(t))] * 2, -1) if float(t[0]) > 0 else 0)


def test_sum_and_scaled_compose():
    a, b, c = fj.Step(), fj.Sinusoids(), fj.BandLimitedNoise()
    s = a + b + c
    assert isinstance(s, fj.Sum) and s.terms == (a, b, c)
    np.testing.assert_allclose(s(T), a(T) + b(T) + c(T), rtol=1e-12, atol=1e-15)
    assert sum([a, b]) == a + b
    np.testing.assert_allclose((2.0 * a)(T), 2 * a(T))
    np.testing.assert_allclose((a * 0.5)(T), a.scaled(0.5)(T))
    assert isinstance(a.scaled(0.0), fj.Scaled) and np.all(np.asarray(a.scaled(0.0)(T)) == 0)
    np.testing.assert_allclose(fj.Sum([a, b])(T), (a + b)(T))
    g = jax.grad(lambda d: jnp.sum(d(T)))(a + b)  # gradients with respect to every leaf of a sum
    np.testing.assert_array_equal(g.terms[0].size, [np.sum(T >= 1.0)] * 2)
    with pytest.raises(ValueError, match=r"Sum\.terms must be a non-empty tuple"):
        fj.Sum([])
    with pytest.raises(ValueError, match=r"Sum\.terms must be a non-empty tuple"):
        fj.Sum([a, 1.0])
    with pytest.raises(TypeError):
        a + 1.0


@pytest.mark.parametrize("make,match", [
    (lambda: fj.Step(size=(1.0,)), r"Step\.size must be 2 finite numbers \(rad/s\^2\)"),
    (lambda: fj.Step(size=(1.0, np.nan)), r"Step\.size must be 2 finite numbers"),
    (lambda: fj.Step(t0=(1.0, 2.0, 3.0)), r"Step\.t0 must be a finite number or 2"),
    (lambda: fj.SumOfSines(omega=[[1.0]]), r"SumOfSines\.omega must be n >= 1"),
    (lambda: fj.SumOfSines(omega=[]), r"SumOfSines\.omega must be n >= 1"),
    (lambda: fj.SumOfSines(omega=[1.0, 2.0]), r"SumOfSines\.amplitude must be \(2, 2\)"),
    (lambda: fj.SumOfSines(phase=[0.0, 1.0]), r"SumOfSines\.phase must be \(1, 2\)"),
    (lambda: fj.BandLimitedNoise(std=(0.1, -0.1)), r"BandLimitedNoise\.std must be 2 finite numbers >= 0"),
    (lambda: fj.BandLimitedNoise(std=0.1), r"BandLimitedNoise\.std must be 2"),
    (lambda: fj.BandLimitedNoise(seed=1.5), r"BandLimitedNoise\.seed must be an integer >= 0"),
    (lambda: fj.BandLimitedNoise(seed=-1), r"BandLimitedNoise\.seed must be an integer >= 0"),
    (lambda: fj.BandLimitedNoise(cutoff=0.0), r"BandLimitedNoise\.cutoff must be a finite number > 0"),
    (lambda: fj.BandLimitedNoise(cutoff=jnp.array(5.0)), r"BandLimitedNoise\.cutoff must be a finite number > 0"),
    (lambda: fj.BandLimitedNoise(t_max=-1.0), r"BandLimitedNoise\.t_max must be a finite number > 0"),
    (lambda: fj.BandLimitedNoise(cutoff=0.01), r"BandLimitedNoise\.cutoff must be such that 1 <= cutoff \* t_max"),
    (lambda: fj.BandLimitedNoise(cutoff=1e3), r"BandLimitedNoise\.cutoff must be such that 1 <= cutoff \* t_max"),
    (lambda: fj.Scaled(fj.Step(), np.inf), r"Scaled\.factor must be a finite number"),
    (lambda: fj.Scaled(1.0), r"Scaled\.disturbance must be a Disturbance"),
])
def test_validation_names_the_field(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.slow
def test_closed_loop_with_new_disturbances():
    ctrl, plant = fj.NdoSmc.paper(), fj.FurutaParams.paper()
    run = lambda d: fj.simulate(ctrl, plant, paper.IC1, fj.SimConfig.fast(t_final=0.5, disturbance=d))  # noqa: E731
    base = run(fj.Sinusoids())
    step = run(fj.Step(t0=0.1, size=(0.5, 2.0)))
    mix = run(fj.Sinusoids() + fj.BandLimitedNoise(std=(0.5, 0.5), seed=1) + fj.TimeFunction(_two))
    for res in (step, mix):
        itse = float(res.metric("phi2", "ITSE"))
        assert np.isfinite(itse) and itse != float(base.metric("phi2", "ITSE"))
        assert np.isfinite(float(res.metric("phi1", "ITSE")))


@pytest.mark.slow
def test_monte_carlo_over_noise_seeds_is_a_vmap_and_std_a_gradient():
    ctrl, plant, z0 = fj.NdoSmc.paper(), fj.FurutaParams.paper(), jnp.asarray(paper.IC1, jnp.float64)

    def itse(seed, std=(0.5, 0.5)):
        config = fj.SimConfig.fast(t_final=0.2, disturbance=fj.BandLimitedNoise(std=std, seed=seed))
        return fj.rollout(ctrl, plant, z0, config).metric("phi2", "ITSE")

    mc = jax.jit(jax.vmap(itse))(jnp.arange(3))
    assert np.all(np.isfinite(mc)) and len(set(np.asarray(mc).tolist())) == 3
    np.testing.assert_allclose(mc[1], fj.simulate(ctrl, plant, z0, fj.SimConfig.fast(
        t_final=0.2, disturbance=fj.BandLimitedNoise(std=(0.5, 0.5), seed=1))).metric("phi2", "ITSE"), rtol=1e-10)
    g = jax.jit(jax.grad(lambda s: itse(1, s)))(jnp.array([0.5, 0.5]))  # one program: 2/3 of the eager grad's time
    assert np.all(np.isfinite(g)) and np.any(g != 0)
