"""Observer poles and gains, controller laws and their validation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.controllers import safe_power
from furuta_jax.controllers.observer import lumped_disturbance, observer_estimates


def test_observer_poles_as_printed_match_notes():
    poles = np.sort_complex(fj.observer_poles(paper.P_GAINS, "as_printed"))
    np.testing.assert_allclose(sorted(poles.real), sorted([-28000, -0.0214, -1500, -0.0333]), rtol=3e-3)


def test_observer_poles_swapped_match_notes():
    poles = fj.observer_poles(paper.P_GAINS, "swapped")
    np.testing.assert_allclose(sorted(poles[:2].real), [-549, -51], rtol=1e-2)
    np.testing.assert_allclose(poles[2:].real, [-25, -25], rtol=1e-9)
    np.testing.assert_allclose(sorted(np.abs(poles[2:].imag)), [29.58, 29.58], rtol=1e-3)


@pytest.mark.parametrize("assignment", ["as_printed", "swapped"])
def test_observer_matrix_eigenvalues_are_the_poles(assignment):
    L = np.asarray(fj.observer_matrix(jnp.asarray(paper.P_GAINS), assignment))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(L)), np.sort_complex(fj.observer_poles(paper.P_GAINS, assignment)), rtol=1e-9)


def test_unknown_assignment_is_rejected():
    with pytest.raises(ValueError, match="assignment"):
        fj.NdoSmc.paper(assignment="transposed")


@pytest.mark.slow
def test_observer_tracks_lumped_disturbance(varied):
    # Swapped gains give a fast observer: by 0.8 s dhat must track the true lumped d.
    ctrl = fj.NdoSmc.paper(assignment="swapped")
    cfg = fj.SimConfig(t_final=1.0, save_every=100)
    res = fj.simulate(ctrl, varied, paper.IC1, cfg)
    tr = res.trajectory
    dist = cfg.disturbance
    d = jax.vmap(lambda t, z, u: lumped_disturbance(fj.dynamics(varied, z, u) + jnp.array([0.0, 1.0, 0.0, 0.0]) * dist(t)[0] + jnp.array([0.0, 0.0, 0.0, 1.0]) * dist(t)[1], z, u, ctrl.A, ctrl.B))(tr.t, tr.z, tr.u)
    est = observer_estimates(tr.xc, tr.z)
    late = tr.t > 0.8
    err = np.abs(np.asarray(est[late][:, [1, 3]] - d[late]))
    scale = np.max(np.abs(np.asarray(d[late])), axis=0)
    assert np.all(np.max(err, axis=0) < 0.05 * scale + 1e-3)


def test_consistent_compensation_gives_reaching_law(nominal):
    # With perfect estimates the consistent u_eq makes sigma' equal the switching law exactly.
    ctrl = fj.NdoSmc.paper()
    z = jnp.array([0.4, -0.3, 0.2, 0.5])
    u0 = 0.0
    zdot0 = fj.dynamics(nominal, z, u0)
    d = lumped_disturbance(zdot0, z, u0, ctrl.A, ctrl.B)  # u-independent only if b is exact
    xc = jnp.array([0.0, d[0], 0.0, d[1]])
    u = ctrl.control(xc, z, 0.0)
    sigma = ctrl.K @ z
    sigma_dot = ctrl.K @ (ctrl.A @ z + ctrl.B * u - jnp.array([0.0, d[0], 0.0, d[1]]))
    law = -ctrl.c1 * jnp.sqrt(jnp.abs(sigma)) * jnp.clip(sigma / ctrl.Omega, -1, 1) - ctrl.c2 * sigma
    assert float(sigma_dot) == pytest.approx(float(law), rel=1e-10)


@pytest.mark.parametrize("compensation", ["consistent", "as_printed", "unweighted"])
def test_compensation_forms_match_a_hand_computation_of_the_law(compensation):
    # u = (K B)^-1 (-K A z + comp - c1 |sigma|^gamma sat(sigma/Omega) - c2 sigma), computed in NumPy
    # from the paper's printed numbers; comp per form: K2 d1hat + K4 d2hat (proof of Theorem 1),
    # d1hat' + d2hat' = p1 e2 + p3 e4 (printed (15), as-printed gains), d1hat + d2hat ((19)).
    e2, d1hat, e4, d2hat = 0.3, -2.5, -0.7, 4.0
    z = np.array([0.4, -0.3, 0.2, 0.5])
    K, A, B = np.asarray(paper.K), np.asarray(paper.A), np.asarray(paper.B)
    p1, _, p3, _ = paper.P_GAINS
    comp = {"consistent": K[1] * d1hat + K[3] * d2hat, "as_printed": p1 * e2 + p3 * e4,
            "unweighted": d1hat + d2hat}[compensation]
    sigma, omega = K @ z, 0.05
    switching = -paper.C1 * abs(sigma) ** paper.GAMMA * np.clip(sigma / omega, -1, 1) - paper.C2 * sigma
    expected = (-K @ A @ z + comp + switching) / (K @ B)
    ctrl = fj.NdoSmc.paper(Omega=omega, compensation=compensation)
    u = ctrl.control(jnp.array([e2, d1hat, e4, d2hat]), jnp.asarray(z), 0.0)
    assert float(u) == pytest.approx(float(expected), rel=1e-12)


def test_unknown_compensation_is_rejected():
    with pytest.raises(ValueError, match="compensation"):
        fj.NdoSmc.paper(compensation="weighted")


def test_safe_power_has_finite_gradients_at_zero():
    g_x, g_gamma = jax.grad(lambda x, g: safe_power(x, g) * x, argnums=(0, 1))(0.0, 0.5)
    assert np.isfinite(g_x) and np.isfinite(g_gamma)
    assert float(safe_power(0.25, 0.5)) == pytest.approx(0.5)
    assert float(safe_power(-0.25, 0.5)) == pytest.approx(0.5)


@pytest.mark.parametrize(
    "kwargs, field",
    [({"gamma": 1.0}, "gamma"), ({"gamma": 0.0}, "gamma"), ({"Omega": 0.0}, "Omega"), ({"c1": -1.0}, "c1"),
     ({"p": [600, -1, 50, 1500]}, "p"), ({"K": [1.0, 0.0, 0.0, 0.0]}, "K B")],
)
def test_bad_ndo_smc_gains_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        fj.NdoSmc.paper(**kwargs)


def test_coupled_smc_singularity_margin(nominal):
    ctrl = fj.CoupledSmc.paper()
    # lam d22 - d12 cos(phi2) = 0 where cos(phi2) = lam c / b.
    b, c = nominal.m2 * nominal.l1 * nominal.l2, nominal.J2 + nominal.m2 * nominal.l2**2
    phi2_star = np.arccos(ctrl.lam * c / b)
    assert float(ctrl.singularity_margin(jnp.array([0.0, 0.0, phi2_star, 0.0]))) < 1e-6
    assert float(ctrl.singularity_margin(jnp.zeros(4))) > 50


def test_lqr_baseline_uses_lqr_gain():
    K, _ = fj.lqr(paper.A, paper.B, paper.Q, paper.R)
    ctrl = fj.StateFeedback.lqr()
    z = jnp.array([0.1, 0.2, -0.3, 0.4])
    assert float(ctrl.control(ctrl.init(z), z, 0.0)) == pytest.approx(float(-K @ z))


def test_controllers_are_pytrees_with_static_modes():
    c = fj.NdoSmc.paper(assignment="swapped", compensation="as_printed")
    leaves, tree = jax.tree_util.tree_flatten(c)
    assert len(leaves) == 8
    c2 = jax.tree_util.tree_unflatten(tree, leaves)
    assert c2.assignment == "swapped" and c2.compensation == "as_printed"
    assert dataclasses.replace(c, c1=3.0).c1 == 3.0
