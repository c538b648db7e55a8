"""The step-by-step environment: gymnasium's checks, the plant it integrates, its sensors, batches."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from furuta_jax.envs import functional
from furuta_jax.model.dynamics import dynamics_matrix_form
from furuta_jax.model.params import FurutaParams

jax.config.update("jax_enable_x64", True)

gymnasium = pytest.importorskip("gymnasium")
from furuta_jax.envs.furuta import FurutaPendulumEnv, make_params  # noqa: E402


# the checker advises a [-1, 1] action space and finite observation bounds; the units are physical on purpose
@pytest.mark.filterwarnings("ignore:.*WARN.*:UserWarning")
@pytest.mark.parametrize("options", [{}, {"preset": "qube_servo2", "input": "volts", "noise_std": 1e-3,
                                          "task": "swing_up"}], ids=["torque", "qube-volts"])
def test_the_environment_passes_gymnasiums_checker(options):
    from gymnasium.utils.env_checker import check_env

    import furuta_jax.envs  # noqa: F401 (registers the id)

    env = gymnasium.make("FurutaPendulum-v0", render_mode="rgb_array", **options)
    check_env(env.unwrapped)
    frame = env.unwrapped.render()
    assert frame.shape == (240, 240, 3) and frame.dtype == np.uint8 and frame.min() < 255


def test_the_plant_between_samples_is_the_model_integrated_independently():
    params = make_params(ts=1e-2, dt=1e-3)  # the paper's plant, exact sensors
    state, _ = functional.reset(params, jax.random.PRNGKey(0))
    u = 0.3  # N m, held
    from furuta_jax.envs.furuta import _step as step

    for _ in range(50):
        state, *_ = step(params, state, jnp.array([u]))
    z0 = np.asarray(functional.reset(params, jax.random.PRNGKey(0))[0].z)
    plant = FurutaParams.paper()
    f = jax.jit(lambda z: dynamics_matrix_form(plant, z, u))  # D^-1 (tau - C qdot - G): another form of the model
    sol = solve_ivp(lambda t, z: np.asarray(f(jnp.asarray(z))), (0.0, 0.5), z0, rtol=1e-10, atol=1e-12)
    # RK4 at 1 ms over 0.5 s: error O(dt^4), far below 1e-6 rad at these rates
    np.testing.assert_allclose(np.asarray(state.z), sol.y[:, -1], atol=1e-6)


def test_the_observation_is_what_the_encoders_read():
    env = FurutaPendulumEnv(preset="qube_servo2")
    obs, _ = env.reset(seed=4)
    for _ in range(20):
        obs, *_ = env.step(np.array([0.02]))
    q = 2 * np.pi / 2048
    assert np.allclose(obs[[0, 2]] / q, np.round(obs[[0, 2]] / q), atol=1e-9)  # multiples of one count
    z = env._state.z
    assert abs(obs[0] - z[0]) <= q / 2 + 1e-12 and obs[0] != z[0]
    again, _ = env.reset(seed=4)
    assert np.array_equal(again, env.reset(seed=4)[0])


def test_a_voltage_action_gives_the_motors_torque_at_the_true_rate():
    env = FurutaPendulumEnv(preset="qube_servo2", input="volts")
    env.reset(seed=0)
    env.step(np.array([5.0]))  # from rest: kt V / R
    assert env._state.u == pytest.approx(0.042 * 5.0 / 8.4, rel=1e-12)
    w = float(env._state.z[1])
    env.step(np.array([5.0]))
    assert env._state.u == pytest.approx(0.042 * (5.0 - 0.042 * w) / 8.4, rel=1e-12)
    assert env.action_space.high[0] == 10.0  # V, the amplifier's limit


@pytest.mark.slow
def test_a_batch_under_vmap_is_the_environments_one_by_one():
    params = make_params(preset="qube_servo2", noise_std=1e-3)
    keys = jax.random.split(jax.random.PRNGKey(1), 4)
    actions = jnp.linspace(-0.05, 0.05, 4)
    from furuta_jax.envs.furuta import _reset, _step

    states, obs = jax.jit(functional.batch_reset)(params, keys)
    batch_step = jax.jit(functional.batch_step)
    for _ in range(3):
        states, obs, reward, terminated, truncated = batch_step(params, states, actions)
    for i in range(4):
        s, o = _reset(params, keys[i])
        for _ in range(3):
            s, o, r, te, tr = _step(params, s, actions[i])
        np.testing.assert_allclose(np.asarray(obs[i]), np.asarray(o), rtol=0, atol=1e-12)
        assert float(reward[i]) == pytest.approx(float(r), abs=1e-12)
    assert obs.shape == (4, 4) and not np.any(np.asarray(terminated))


def test_bad_options_name_the_option():
    with pytest.raises(ValueError, match="--input volts needs a motor"):
        make_params(input="volts")
    with pytest.raises(ValueError, match="task"):
        make_params(task="juggle")


def test_a_plant_file_sets_the_plant_and_its_friction(tmp_path):
    path = tmp_path / "plant.json"
    path.write_text('{"params": {"m2": 0.03, "l1": 0.1, "l2": {"value": 0.07, "std_error": 1e-3}, "J1": 3e-4, '
                    '"J2": 4e-5}, "friction": {"b1": 2e-3, "tau_c2": 1e-4}}')
    params = make_params(plant=str(path))
    assert float(params.plant.l2) == 0.07 and float(params.plant.g) == 9.81
    assert (params.friction.b1, params.friction.tau_c2, params.friction.b2) == (2e-3, 1e-4, 0.0)
    path.write_text('{"m2": 0.03}')
    with pytest.raises(ValueError, match="missing plant field"):
        make_params(plant=str(path))
