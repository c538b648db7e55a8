"""The rig in the loop: actuator limits (torque, slew rate, DC motor) and joint friction."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.sim import simulation
from furuta_jax.rig.actuator import Actuator, DCMotor
from furuta_jax.sim.closed_loop import closed_loop_rhs, initial_state
from furuta_jax.cli import main
from furuta_jax.rig.friction import Friction
from cli_helpers import captured_config

CTRL = fj.NdoSmc.paper()
FAST = fj.SimConfig.fast(t_final=2.0)
GAINS = {"p1": 600, "p2": 28000, "p3": 50, "p4": 1500, "c1": 15, "c2": 10, "gamma": 0.5}


def _fast(**kwargs):
    return fj.SimConfig.fast(t_final=kwargs.pop("t_final", 2.0), **kwargs)


def _equal(a, b):
    """Same statuses, the rest equal to rounding: the programs differ (simulate()'s and a fresh jit),
    and XLA:CPU compiles each loop as one function, which may reorder a sum (1e-12 relative, as the
    stage forms' and the XLA options' tests allow)."""
    return np.array_equal(np.asarray(a.status), np.asarray(b.status)) and all(
        np.allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=1e-300, equal_nan=True) for x, y in zip(a[:7], b[:7]))


@pytest.mark.slow
def test_defaults_reproduce_the_run_without_actuator_and_friction(varied, monkeypatch):
    z0 = jnp.asarray(fj.paper.IC2)
    default = fj.simulate(CTRL, varied, z0, FAST)
    explicit = fj.simulate(CTRL, varied, z0, _fast(actuator=Actuator(u_max=math.inf), friction=Friction(b1=0.0)))
    # The run without them: the right-hand side as before the actuator (u applied as
    # commanded, no friction terms), traced afresh.
    bare = simulation.rhs
    monkeypatch.setattr(simulation, "rhs", lambda c, p, t, d, y, actuator=None, friction=None, backlash=None: bare(c, p, t, d, y))
    without = jax.jit(lambda c, p, z, cfg: fj.rollout(c, p, z, cfg))(CTRL, varied, z0, simulation.cast_floats(FAST, z0.dtype))
    assert _equal(default, without) and _equal(explicit, without)
    assert not Friction().active and not Actuator().slew and Actuator().state_size == 0


@pytest.mark.parametrize("u_max", [4.0, 2.0])
def test_torque_limit_bounds_the_applied_torque_and_changes_ic2(varied, u_max):
    free = fj.simulate(CTRL, varied, fj.paper.IC2, FAST)
    limited = fj.simulate(CTRL, varied, fj.paper.IC2, _fast(actuator=Actuator(u_max=u_max)))
    assert float(free.max_abs_u) > 5.0  # the limit is active
    assert float(limited.max_abs_u) <= u_max
    assert float(limited.metric("phi2", "ITSE")) != float(free.metric("phi2", "ITSE"))
    assert limited.status_names() == "diverged" and free.status_names() != "diverged"


def test_recorded_torque_is_the_applied_one(varied):
    cfg = _fast(t_final=0.5, save_every=10, actuator=Actuator(u_max=1.5))
    res = fj.simulate(CTRL, varied, fj.paper.IC2, cfg)
    assert float(np.max(np.abs(res.trajectory.u))) <= 1.5 and float(res.max_abs_u) == 1.5


@pytest.mark.slow
def test_slew_rate_limits_the_applied_torque(varied):
    slew = 50.0
    cfg = _fast(t_final=0.5, save_every=1, actuator=Actuator(u_max=3.0, slew_max=slew))
    res = fj.simulate(CTRL, varied, fj.paper.IC1, cfg)
    u = np.asarray(res.trajectory.u)
    assert res.trajectory.xc.shape[-1] == CTRL.state_size  # the controller's state only
    assert res.trajectory.rig.shape[-1] == 1  # the drive's torque has its own slot
    np.testing.assert_array_equal(np.asarray(res.trajectory.rig[:, 0]), u)  # and is the applied torque
    assert u[0] == 0.0  # the drive starts at rest
    assert np.max(np.abs(np.diff(u))) / cfg.dt <= slew * (1 + 1e-9)
    assert np.max(np.abs(u)) <= 3.0


@pytest.mark.slow
def test_observer_input_switch(varied):
    # IC-(1): the command leaves the limit after a while, so the observer's input shows.
    runs = [fj.simulate(CTRL, varied, fj.paper.IC1, _fast(actuator=Actuator(u_max=1.0, observer_input=o)))
            for o in ("applied", "commanded")]
    assert float(runs[0].metric("phi2", "ITSE")) != float(runs[1].metric("phi2", "ITSE"))
    with pytest.raises(ValueError, match="observer_input"):
        Actuator(observer_input="measured")


@pytest.mark.slow
def test_friction_energy_law(nominal):
    friction = Friction(b1=0.02, tau_c1=0.01, b2=0.001, tau_c2=0.0005)
    zero = fj.StateFeedback(K=np.zeros(4))
    rng = np.random.default_rng(3)
    for z in rng.normal(size=(5, 4)):
        x = initial_state(zero, z)
        xdot, u, _ = closed_loop_rhs(zero, nominal, fj.NoDisturbance(), 0.0, x, friction=friction)
        dE = jnp.dot(jax.grad(lambda zz: fj.energy(nominal, zz))(jnp.asarray(z)), xdot[:4])
        assert float(u) == 0.0
        np.testing.assert_allclose(float(dE), -float(friction.power(jnp.asarray(z))), rtol=1e-10, atol=1e-14)
        assert float(friction.power(jnp.asarray(z))) >= 0
    cfg = fj.SimConfig(t_final=2.0, dt=1e-3, save_every=1, disturbance=fj.NoDisturbance(), friction=friction)
    res = fj.simulate(zero, nominal, [0.0, 2.0, 0.5, -1.0], cfg)
    E = np.asarray(jax.vmap(lambda z: fj.energy(nominal, z))(res.trajectory.z))
    assert np.all(np.diff(E) <= 1e-12 * np.abs(E).max())
    assert E[-1] < E[0] - 1e-3  # it does dissipate
    frictionless = fj.simulate(zero, nominal, [0.0, 2.0, 0.5, -1.0], cfg.__class__(
        t_final=2.0, dt=1e-3, save_every=1, disturbance=fj.NoDisturbance()))
    E0 = np.asarray(jax.vmap(lambda z: fj.energy(nominal, z))(frictionless.trajectory.z))
    assert np.ptp(E0) < 1e-6 * np.abs(E0).max()


@pytest.mark.slow
def test_gradient_through_active_saturation(varied):
    cfg = _fast(t_final=1.0, actuator=Actuator(u_max=2.0))
    z0 = jnp.asarray(fj.paper.IC1)

    def itse(c1, u_max):
        ctrl = simulation.replace_unchecked(CTRL, c1=c1)
        config = simulation.replace_unchecked(cfg, actuator=simulation.replace_unchecked(cfg.actuator, u_max=u_max))
        res = fj.rollout(ctrl, varied, z0, config)
        return res.metric("phi2", "ITSE"), res.max_abs_u

    # One compiled program gives the values (for the differences), the gradient and the peak torque.
    run = jax.jit(jax.value_and_grad(itse, argnums=(0, 1), has_aux=True))
    f = lambda c1, u_max: run(jnp.asarray(c1), jnp.asarray(u_max))[0][0]  # noqa: E731
    (_, peak), (g_c1, g_u) = run(jnp.asarray(15.0), jnp.asarray(2.0))
    assert float(peak) == 2.0  # saturated
    for g, (x, h) in ((g_c1, (15.0, 1e-3)), (g_u, (2.0, 1e-4))):
        args = lambda v: (v, 2.0) if x == 15.0 else (15.0, v)  # noqa: E731
        fd = (f(*args(x + h)) - f(*args(x - h))) / (2 * h)
        assert abs(float(fd)) > 0
        np.testing.assert_allclose(float(g), float(fd), rtol=1e-3)


def test_vmap_over_torque_limits_compiles_once(varied):
    traces = []

    def run(u_max):
        traces.append(1)
        config = simulation.replace_unchecked(FAST, actuator=simulation.replace_unchecked(FAST.actuator, u_max=u_max))
        return fj.rollout(CTRL, varied, jnp.asarray(fj.paper.IC2), config).max_abs_u

    batched = jax.jit(jax.vmap(run))
    a = batched(jnp.array([5.0, 4.0, 2.0]))
    b = batched(jnp.array([3.0, 1.0, 8.0]))
    assert len(traces) == 1
    np.testing.assert_array_equal(np.asarray(a), [5.0, 4.0, 2.0])
    assert np.all(np.asarray(b) <= np.array([3.0, 1.0, 8.0]))


def test_dc_motor():
    motor = DCMotor(R=2.0, kt=0.05, ke=0.05, gear=10.0, v_max=12.0)
    for u in (-1.0, 0.3, 1.1):  # |V| = |u| R / (gear kt) <= 4.4 V < v_max at rest
        assert float(motor.torque(jnp.asarray(u), 0.0)) == pytest.approx(u, rel=1e-14)
    assert float(motor.torque(jnp.asarray(10.0), 0.0)) == pytest.approx(10.0 * 0.05 * 12.0 / 2.0)  # voltage-limited
    # Back-EMF: at speed the same voltage gives less torque.
    assert float(motor.torque(jnp.asarray(2.5), 5.0)) < float(motor.torque(jnp.asarray(2.5), 0.0))
    act = Actuator(u_max=2.0, motor=motor)
    u, _ = act.torque(jnp.asarray(1.0), (), 0.0)
    assert float(u) == pytest.approx(1.0, rel=1e-14)
    with pytest.raises(ValueError, match="v_max"):
        DCMotor(v_max=0.0)


@pytest.mark.parametrize("kwargs, field", [({"u_max": 0.0}, "u_max"), ({"u_max": float("nan")}, "u_max"),
                                           ({"slew_max": -1.0}, "slew_max"), ({"tau": 0.0}, "tau")])
def test_actuator_errors_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field} must be > 0"):
        Actuator(**kwargs)


def test_friction_errors_name_the_field():
    with pytest.raises(ValueError, match=r"^tau_c2 must be finite and >= 0"):
        Friction(tau_c2=-1.0)
    with pytest.raises(ValueError, match=r"^eps must be finite and > 0"):
        Friction(eps=0.0)
    with pytest.raises(ValueError, match=r"^actuator must be an Actuator"):
        fj.SimConfig(actuator=2.0)


def test_rig_settings_enter_the_fingerprints():
    from furuta_jax.maps import MapSpec
    from furuta_jax.rig import RigSettings
    from furuta_jax.tuning import TuneConfig

    base = MapSpec(grid=4).validate()
    assert base.fingerprint("ndo_smc") != MapSpec(grid=4, rig=RigSettings(u_max=2.0)).validate().fingerprint("ndo_smc")
    assert MapSpec(grid=4, rig=RigSettings(u_max=2.0)).validate().fingerprint("ndo_smc") != MapSpec(grid=4, rig=RigSettings(u_max=3.0)).validate().fingerprint("ndo_smc")
    assert base.fingerprint("ndo_smc") != MapSpec(grid=4, rig=RigSettings(friction=(0.01, 0, 0, 0))).validate().fingerprint("ndo_smc")
    assert "u_max" not in base.to_json()  # unset: maps made before the rig settings keep their fingerprints
    tc = TuneConfig().validate()
    assert tc.fingerprint() != TuneConfig(rig=RigSettings(u_max=2.0)).validate().fingerprint()
    assert tc.fingerprint() != TuneConfig(rig=RigSettings(slew_rate=100.0)).validate().fingerprint()
    with pytest.raises(ValueError, match="--u-max"):
        TuneConfig(rig=RigSettings(u_max=-1.0)).validate()


@pytest.mark.slow
def test_cli_evaluate_u_max(tmp_path):
    (tmp_path / "g.json").write_text(json.dumps(GAINS))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": list(fj.paper.IC2), "scale": dict(fj.PAPER_VARIATION)},
                                                  {"ic": list(fj.paper.IC1)}]))
    out = tmp_path / "o.json"
    code = main(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"), "--out", str(out),
                 "--t-final", "1", "--u-max", "2", "--friction", "0.001,0.001,0,0", "--no-progress"])
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["u_max"] == 2.0 and doc["config"]["friction"] == [0.001, 0.001, 0.0, 0.0]
    assert all(r["max_abs_u"] <= 2 + 1e-12 for r in doc["results"])
    assert max(r["max_abs_u"] for r in doc["results"]) == pytest.approx(2.0)


# ----------------------------------------------------------------------------- RigSettings: one group for every command

RIG_FLAGS = ["--u-max", "0.5", "--slew-rate", "40", "--friction", "0.001,0,5e-5,0", "--ts", "2e-3", "--delay",
             "--encoder-counts", "1024", "--noise-std", "1e-3", "--noise-seed", "7", "--velocity", "exact"]


@pytest.mark.parametrize("extra", [RIG_FLAGS, ["--preset", "qube_servo2", "--encoder-counts", "512"], []])
def test_rig_settings_round_trip_from_args_to_json_from_mapping(extra):
    from furuta_jax.cli.parsers import build_parser
    from furuta_jax.rig import RigSettings, rig_from_args

    args = build_parser().parse_args(["map", "--out", "x", *extra])
    rig = rig_from_args(args).validate(dt=1e-3, t_final=10.0)
    again = RigSettings.from_mapping(json.loads(json.dumps(rig.to_json())))
    assert again == rig and again.to_json() == rig.to_json()
    if extra == RIG_FLAGS:
        assert rig.ts == 2e-3 and rig.delay and rig.encoder_counts == 1024 and rig.velocity == "exact" and rig.noise_seed == 7
    elif extra:  # the preset fills what is not given; the flag wins
        assert rig.encoder_counts == 512 and rig.ts == 1e-3 and rig.motor == (8.4, 0.042, 0.042, 1.0, 10.0)
    else:
        assert rig.to_json() == {} and not rig.active and rig.sim_kwargs()["sampling"] is None


def test_fingerprints_without_rig_flags_are_those_before_rig_settings(monkeypatch):
    """The values were computed on the code before RigSettings existed (commit aa21fe1)."""
    from furuta_jax.output import rundir
    from furuta_jax.maps import MapSpec
    from furuta_jax.rig import RigSettings
    from furuta_jax.tuning import TuneConfig

    monkeypatch.setattr(rundir, "package_version", lambda: "baseline")
    # dt = 1e-3 s was MapSpec's default then (now the step-size rule's step when dt is None)
    spec = MapSpec(grid=8, chunk_size=64, dt=1e-3).resolved()
    assert spec.fingerprint("ndo_smc") == "dc4b7f6349b3f7ce" and spec.fingerprint("lqr") == "34b6643266da9977"
    assert TuneConfig(search="adam", space="gains").fingerprint() == "0e3e692df2619172"  # the search and space those runs had
    # and the settings that existed before keep theirs
    assert MapSpec(grid=8, chunk_size=64, dt=1e-3, rig=RigSettings(u_max=0.5, friction=(0.01, 0, 0, 0))).resolved().fingerprint("ndo_smc") == "262b2a47ed788be8"
    assert TuneConfig(search="adam", space="gains", rig=RigSettings(u_max=0.5, slew_rate=10.0)).fingerprint() == "8d8c85658cd70940"
    assert TuneConfig().fingerprint() != TuneConfig(search="adam").fingerprint()  # the default search is another run
    assert TuneConfig(search="adam").fingerprint() != TuneConfig(search="adam", space="gains").fingerprint()  # and space
    assert MapSpec(grid=8, chunk_size=64, rig=RigSettings(ts=1e-3)).resolved().fingerprint("lqr") != "34b6643266da9977"


@pytest.mark.parametrize("command", ["reproduce", "evaluate", "map", "tune"])
def test_ts_and_encoder_counts_reach_the_simulation_of_every_command(command, monkeypatch, tmp_path):
    cfg = captured_config(command, monkeypatch, tmp_path, ["--ts", "2e-3", "--encoder-counts", "1024", "--delay",
                                                              "--noise-std", "1e-4", "--u-max", "0.7"])
    assert cfg.sampling is not None and cfg.sampling.Ts == pytest.approx(2e-3) and cfg.sampling.delay
    assert cfg.sampling.sensors.encoder_counts == 1024 and float(cfg.sampling.sensors.noise_std) == pytest.approx(1e-4)
    assert float(cfg.actuator.u_max) == pytest.approx(0.7)


@pytest.mark.parametrize("command", ["reproduce", "map", "tune"])
def test_preset_reaches_the_simulation_of_every_command(command, monkeypatch, tmp_path):
    cfg = captured_config(command, monkeypatch, tmp_path, ["--preset", "qube_servo2"])
    assert cfg.sampling.Ts == pytest.approx(1e-3) and cfg.sampling.sensors.encoder_counts == 2048
    assert cfg.actuator.motor is not None and float(cfg.actuator.motor.R) == pytest.approx(8.4)
    assert float(cfg.friction.b1) == pytest.approx(1e-3)
