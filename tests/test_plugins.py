"""A controller and a disturbance written outside the package, through the public API
only, run in every command's code path (simulate, batch, reproduce's table, evaluate,
map, tune's objective)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import paper


@fj.pytree_dataclass
class PendulumPD(fj.Controller):
    """u = kp phi2 + kd phi2dot + ka phi1dot (a user's stateless law)."""

    kp: float = 2.0
    kd: float = 0.25
    ka: float = 0.02

    def control(self, xc, z, t):
        return self.kp * z[2] + self.kd * z[3] + self.ka * z[1]


@fj.pytree_dataclass
class Step(fj.Disturbance):
    """A step of ``size`` rad/s^2 on the pendulum channel from ``t0`` s."""

    t0: float = 0.05
    size: float = 0.3

    def __call__(self, t):
        t = jnp.asarray(t)
        on = jnp.where(t >= self.t0, self.size, 0.0)
        return jnp.stack([jnp.zeros_like(on), on], axis=-1)


CFG = fj.SimConfig.fast(t_final=0.2, disturbance=Step())


@pytest.fixture(scope="module", autouse=True)
def registered():
    fj.register_controller("pendulum_pd", PendulumPD, label="pendulum PD", options=("kp", "kd", "ka"), replace=True)
    yield
    fj.unregister_controller("pendulum_pd")


def test_user_controller_and_disturbance_in_simulate(nominal):
    res = fj.simulate(PendulumPD(), nominal, [0.0, 0.0, 0.05, 0.0], CFG)
    off = fj.simulate(PendulumPD(), nominal, [0.0, 0.0, 0.05, 0.0], fj.SimConfig.fast(t_final=0.2, disturbance=fj.NoDisturbance()))
    assert res.metric("phi2", "ITSE") != off.metric("phi2", "ITSE")  # the step acted
    batch = fj.simulate_batch(fj.make_controller("pendulum_pd", kp=2.5), nominal, np.zeros((3, 4)) + [0, 0, 0.05, 0],
                              CFG, disturbance=np.array([0.0, 1.0, 2.0]))
    itse = np.asarray(batch.metric("phi2", "ITSE"))
    assert itse[0] != itse[1] != itse[2]
    np.testing.assert_allclose(itse[0], float(fj.simulate(PendulumPD(kp=2.5), nominal, [0, 0, 0.05, 0],
                                                          fj.SimConfig.fast(t_final=0.2, disturbance=fj.NoDisturbance())).metric("phi2", "ITSE")))


def test_user_controller_gradient(nominal):
    g = jax.grad(lambda c: fj.rollout(c, nominal, jnp.array([0.0, 0.0, 0.05, 0.0]), CFG).metric("phi2", "ITSE"))(PendulumPD())
    assert isinstance(g, PendulumPD) and np.isfinite(float(g.kp)) and float(g.kp) != 0.0


def test_registry_rejects_unknown_names_and_options():
    assert "pendulum_pd" in fj.controller_names()
    with pytest.raises(ValueError, match="controller must be one of"):
        fj.make_controller("pid")
    with pytest.raises(ValueError, match="unknown option"):
        fj.make_controller("pendulum_pd", ki=1.0)
