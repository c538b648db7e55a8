"""Plant model: parameters from (32), two constructions of the dynamics, energy law."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper


def test_paper_parameters_reproduce_eq32(nominal):
    A, B = fj.linearize(nominal)
    np.testing.assert_allclose(np.asarray(A), paper.A, rtol=5e-5, atol=1e-12)
    np.testing.assert_allclose(np.asarray(B), paper.B, rtol=5e-5, atol=1e-12)


def test_closure_values_match_notes(nominal):
    # docs/interpretation.md, "Physical parameters": uniform rod closure.
    expected = dict(m2=0.055570, l2=0.109288, J1=0.017413, J2=2.2124e-4, l1=0.21522)
    for name, value in expected.items():
        assert getattr(nominal, name) == pytest.approx(value, rel=2e-4), name


def test_other_closure_still_reproduces_eq32():
    p = fj.FurutaParams.paper(J2_ratio=0.1)
    A, B = fj.linearize(p)
    np.testing.assert_allclose(np.asarray(A), paper.A, rtol=5e-5, atol=1e-12)
    assert p.J2 != pytest.approx(fj.FurutaParams.paper().J2)


def test_scaled_applies_paper_variation(nominal):
    v = nominal.scaled(fj.PAPER_VARIATION)
    assert v.m2 == pytest.approx(1.5 * nominal.m2)
    assert v.J2 == pytest.approx(1.05 * nominal.J2)
    assert v.g == nominal.g


@pytest.mark.parametrize("field", ["m2", "l1", "l2", "J1", "J2", "g"])
def test_nonpositive_parameter_is_rejected(nominal, field):
    values = nominal.as_dict() | {field: -0.1}
    with pytest.raises(ValueError, match=f"FurutaParams.{field}.*> 0"):
        fj.FurutaParams(**values)


def test_scaled_unknown_field(nominal):
    with pytest.raises(ValueError, match="unknown field"):
        nominal.scaled(mass=2.0)


@pytest.mark.slow
def test_three_constructions_of_the_dynamics_agree(nominal, rng):
    z = jnp.asarray(rng.uniform(-3, 3, size=(64, 4)))
    u = jnp.asarray(rng.uniform(-2, 2, size=64))
    closed = jax.vmap(fj.dynamics, in_axes=(None, 0, 0))(nominal, z, u)
    lagr = jax.vmap(fj.dynamics_lagrangian, in_axes=(None, 0, 0))(nominal, z, u)
    matrix = jax.vmap(fj.dynamics_matrix_form, in_axes=(None, 0, 0))(nominal, z, u)
    np.testing.assert_allclose(closed, lagr, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(closed, matrix, rtol=1e-10, atol=1e-10)


def test_coriolis_passivity(nominal, rng):
    # D' - 2C is skew-symmetric for the Christoffel-symbol C (not for the printed one).
    for z in rng.uniform(-2, 2, size=(8, 4)):
        z = jnp.asarray(z)
        dD = jax.jacfwd(fj.mass_matrix, argnums=1)(nominal, z[2]) * z[3]
        N = np.asarray(dD - 2 * fj.coriolis_matrix(nominal, z))
        np.testing.assert_allclose(N, -N.T, atol=1e-14)


def _energy_drift(params, rhs, z0, dt, n):
    def step(z, _):
        k1 = rhs(params, z, 0.0)
        k2 = rhs(params, z + dt / 2 * k1, 0.0)
        k3 = rhs(params, z + dt / 2 * k2, 0.0)
        k4 = rhs(params, z + dt * k3, 0.0)
        return z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None

    z, _ = jax.lax.scan(step, z0, None, length=n)
    e0, e1 = fj.energy(params, z0), fj.energy(params, z)
    return float(abs(e1 - e0) / abs(e0))


def test_energy_is_conserved_without_input(nominal):
    z0 = jnp.array([0.3, 2.0, 2.5, -1.0])  # large swing: nonlinear terms matter
    drift = _energy_drift(nominal, fj.dynamics, z0, fj.sim.simulation.DEFAULT_DT, int(10.0 / fj.sim.simulation.DEFAULT_DT))
    assert drift < 1e-8


def test_printed_coriolis_breaks_energy_conservation(nominal):
    # docs/interpretation.md, "Coriolis matrix": the printed C (sin 2phi1 in c21, h phi1dot in c22) is not physical.
    def printed(p, z, u):
        _, w1, phi2, w2 = z
        h = 0.5 * p.m2 * p.l2**2
        C = jnp.array([[h * jnp.sin(2 * phi2) * w2, -p.m2 * p.l1 * p.l2 * jnp.sin(phi2) * w2],
                       [-h * jnp.sin(2 * z[0]) * w1, h * jnp.sin(2 * phi2) * w1]])
        qdd = jnp.linalg.solve(fj.mass_matrix(p, phi2), jnp.array([u, 0.0]) - C @ jnp.array([w1, w2]) - fj.gravity_vector(p, phi2))
        return jnp.array([w1, qdd[0], w2, qdd[1]])

    z0 = jnp.array([0.3, 2.0, 2.5, -1.0])
    assert _energy_drift(nominal, printed, z0, 1e-3, 10_000) > 1e-4
