"""A controller and a disturbance written outside the package, through the public API
only, run in every command's code path (simulate, batch, reproduce's table, evaluate,
map, tune's objective)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj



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


@pytest.mark.slow
def test_user_controller_and_disturbance_in_simulate(nominal):
    res = fj.simulate(PendulumPD(), nominal, [0.0, 0.0, 0.05, 0.0], CFG)
    off = fj.simulate(PendulumPD(), nominal, [0.0, 0.0, 0.05, 0.0], fj.SimConfig.fast(t_final=0.2, disturbance=fj.NoDisturbance()))
    assert res.metric("phi2", "ITSE") != off.metric("phi2", "ITSE")  # the step acted
    batch = fj.simulate_batch(fj.make_controller("pendulum_pd", kp=2.5), nominal, np.zeros((3, 4)) + [0, 0, 0.05, 0],
                              CFG, disturbance_scale=np.array([0.0, 1.0, 2.0]))
    itse = np.asarray(batch.metric("phi2", "ITSE"))
    assert itse[0] != itse[1] != itse[2]
    np.testing.assert_allclose(itse[0], float(fj.simulate(PendulumPD(kp=2.5), nominal, [0, 0, 0.05, 0],
                                                          fj.SimConfig.fast(t_final=0.2, disturbance=fj.NoDisturbance())).metric("phi2", "ITSE")))


@pytest.mark.slow
def test_user_controller_gradient(nominal):
    g = jax.grad(lambda c: fj.rollout(c, nominal, jnp.array([0.0, 0.0, 0.05, 0.0]), CFG).metric("phi2", "ITSE"))(PendulumPD())
    assert isinstance(g, PendulumPD) and np.isfinite(float(g.kp)) and float(g.kp) != 0.0


def test_registry_rejects_unknown_names_and_options():
    assert "pendulum_pd" in fj.controller_names()
    with pytest.raises(ValueError, match="controller must be one of"):
        fj.make_controller("pid")
    with pytest.raises(ValueError, match="unknown option"):
        fj.make_controller("pendulum_pd", ki=1.0)


@pytest.mark.slow
def test_evaluate_path_takes_a_registered_controller(tmp_path, capsys):
    from furuta_jax import cli
    from furuta_jax.sim.evaluate import controller_from_gains, evaluate_cases

    ctrl = controller_from_gains({"controller": "pendulum_pd", "kp": 2.5})
    assert ctrl == PendulumPD(kp=2.5)
    cases = [{"ic": [0.0, 0.0, 0.05, 0.0]}, {"ic": [0.0, 0.0, -0.05, 0.0], "scale": {"m2": 1.2}}]
    records = evaluate_cases(ctrl, cases, CFG)
    assert [r["status"] for r in records] and all(np.isfinite(r["phi2"]["ITSE"]) for r in records)
    (tmp_path / "g.json").write_text('{"controller": "pendulum_pd", "kd": 0.3}')
    (tmp_path / "c.json").write_text('[{"ic": [0, 0, 0.05, 0]}]')
    rc = cli.main(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"),
                   "--out", str(tmp_path / "out.json"), "--t-final", "0.2", "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown option"):
        controller_from_gains({"controller": "pendulum_pd", "p1": 5.0})


def test_map_path_takes_a_registered_controller_and_a_disturbance():
    from furuta_jax import maps

    spec = maps.MapSpec(axes=("phi2", "phi2dot"), grid=2, t_final=0.2, controller="pendulum_pd")
    with_step = maps.compute_map(spec, "pendulum_pd", progress=False, disturbance=Step(size=3.0))
    without = maps.compute_map(spec, "pendulum_pd", progress=False, disturbance=fj.NoDisturbance())
    assert with_step.status.size == 4
    assert not np.allclose(with_step.itse, without.itse)


@pytest.mark.slow
def test_tune_objective_takes_a_user_controller_and_disturbance(nominal):
    from furuta_jax.tuning.objective import Cases, Weights, case_losses

    z0 = jnp.array([[0.0, 0.0, 0.05, 0.0], [0.0, 0.0, -0.03, 0.0]])
    params = jax.tree_util.tree_map(lambda a: jnp.full((2,), a), nominal)
    cases = Cases(params, z0, jnp.ones(2))
    loss, J, res = jax.jit(lambda c: case_losses(c, cases, CFG, Weights()))(PendulumPD())
    off = jax.jit(lambda c: case_losses(c, cases._replace(disturbance_scale=jnp.zeros(2)), CFG, Weights())[1])(PendulumPD())
    assert loss.shape == (2,) and np.all(np.asarray(J) != np.asarray(off))
    g = jax.jit(jax.grad(lambda c: jnp.mean(case_losses(c, cases, CFG, Weights())[1])))(PendulumPD())
    assert np.isfinite(float(g.kd))


@pytest.mark.slow
def test_reproduce_table_takes_a_registered_controller():
    from furuta_jax.reproduce import ReproduceOptions, table1

    rows, results = table1(ReproduceOptions(t_final=0.2, extra_controllers=("pendulum_pd",), sensitivity=False))
    mine = [r for r in rows if r["controller"] == "pendulum_pd"]
    assert [r["ic"] for r in mine] == ["IC1", "IC2"] and "pendulum_pd" in results
