"""Rig presets: the QUBE-Servo 2's documented numbers, its linearization and the redesigned controllers."""

import json

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.cli import main
from furuta_jax.controllers.observer import ASSIGNMENTS, observer_poles
from furuta_jax.status import STATUS_NAMES
from furuta_jax.rig.presets import PRESETS, design_options, make_controller, observer_gains_for_poles, preset

QUBE = PRESETS["qube_servo2"]


def test_qube_servo2_reproduces_the_documented_numbers():
    # qube2_rotpen_param.m: mr 0.095 kg, r 0.085 m, Jr = mr r^2/3; mp 0.024 kg, Lp 0.129 m; Rm 8.4, kt = km 0.042
    p = QUBE.params
    assert float(p.m2) == pytest.approx(0.024) and float(p.l1) == pytest.approx(0.085)
    assert float(p.l2) == pytest.approx(0.129 / 2) and float(p.g) == pytest.approx(9.81)
    assert float(p.J1) == pytest.approx(0.095 * 0.085**2 / 3)
    assert float(p.J2) == pytest.approx(0.024 * 0.129**2 / 12)
    assert QUBE.motor == (8.4, 0.042, 0.042, 1.0, 10.0)
    assert QUBE.friction == (1e-3, 0.0, 5e-5, 0.0)
    assert QUBE.encoder_counts == 2048 and QUBE.ts == pytest.approx(1e-3)
    assert QUBE.tau_max == pytest.approx(0.042 * 10 / 8.4)  # Quanser's tau_max = kt 10 V / Rm
    assert "qube2_rotpen_param.m" in QUBE.source and "Quanser_Interactive_Labs_Resources" in QUBE.source
    with pytest.raises(ValueError, match="^--preset must be one of"):
        preset("qube_servo9")


def test_qube_linearization_is_that_of_a_furuta_pendulum():
    A, B = (np.asarray(m) for m in fj.linearize(QUBE.params))
    assert A[1, 2] < 0 and A[3, 2] > 0 and B[1] > 0 and B[3] < 0
    # from_linearization's checks (a, b, c, e, det > 0) pass, and with the rod closure J2 = m2 l2^2/3
    # (J2 = mp Lp^2/12 with l2 = Lp/2) it gives the preset's parameters back
    back = fj.FurutaParams.from_linearization(A, B, g=9.81, J2_ratio=1.0 / 3.0)
    for f in ("m2", "l1", "l2", "J1", "J2"):
        assert float(getattr(back, f)) == pytest.approx(float(getattr(QUBE.params, f)), rel=1e-9), f


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_preset_ndo_smc_is_redesigned_with_the_documented_observer_poles(assignment):
    ctrl = make_controller("ndo_smc", "qube_servo2", assignment=assignment)
    want = np.sort_complex(observer_poles(paper.P_GAINS, "swapped"))  # roots of s^2+600s+28000, s^2+50s+1500
    assert np.allclose(np.sort_complex(observer_poles(np.asarray(ctrl.p), assignment)), want)
    A, B = (np.asarray(m) for m in fj.linearize(QUBE.params))
    K, _ = fj.lqr(A, B, paper.Q, paper.R)
    assert np.allclose(np.asarray(ctrl.A), A) and np.allclose(np.asarray(ctrl.B).reshape(-1), B)
    assert np.allclose(np.asarray(ctrl.K), np.asarray(K))
    assert float(ctrl.c1) == paper.C1 and float(ctrl.c2) == paper.C2 and float(ctrl.gamma) == paper.GAMMA
    assert observer_gains_for_poles("swapped") == paper.P_GAINS


def test_preset_lqr_and_coupled_smc_use_the_preset():
    assert np.allclose(np.asarray(make_controller("lqr", "qube_servo2").K), design_options("lqr", "qube_servo2")["K"])
    assert not np.allclose(np.asarray(make_controller("lqr", "qube_servo2").K), np.asarray(make_controller("lqr").K))
    assert float(make_controller("coupled_smc", "qube_servo2").params.m2) == pytest.approx(0.024)
    # given options win; a named sliding surface is replaced by the preset's K_LQR
    assert np.allclose(np.asarray(make_controller("ndo_smc", "qube_servo2", K="printed").K), design_options("lqr", "qube_servo2")["K"])
    assert np.allclose(np.asarray(make_controller("ndo_smc", "qube_servo2", c1=3.0).c1), 3.0)
    assert design_options("ndo_smc", None) == {}


@pytest.mark.slow
def test_cli_evaluate_with_the_preset(tmp_path):
    gains = {"p1": 28000, "p2": 600, "p3": 1500, "p4": 50, "c1": 15, "c2": 10, "gamma": 0.5}
    (tmp_path / "g.json").write_text(json.dumps(gains))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": [0.5, 0, 0.2, 0], "disturbance": False}]))
    out = tmp_path / "r.json"
    code = main(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"), "--out", str(out),
                 "--preset", "qube_servo2", "--t-final", "0.5", "--no-progress"])
    assert code == 0
    doc = json.loads(out.read_text())
    cfg = doc["config"]
    assert cfg["preset"] == "qube_servo2" and cfg["ts"] == pytest.approx(1e-3) and cfg["encoder_counts"] == 2048
    assert cfg["motor"] == {"R": 8.4, "kt": 0.042, "ke": 0.042, "gear": 1.0, "v_max": 10.0}
    assert cfg["friction"] == [1e-3, 0.0, 5e-5, 0.0]
    (rec,) = doc["results"]
    assert rec["status"] in STATUS_NAMES
    assert rec["max_abs_u"] is not None and rec["max_abs_u"] <= 0.06  # within the motor's few-percent torque


def test_tuner_keeps_the_sensor_noise_seed_an_integer():
    """tune --preset: the tuner's canonical cast made the noise seed a float, which
    jax.random.PRNGKey refuses; integer leaves stay integers, floats become float64."""
    import jax

    from furuta_jax.rig.sensors import Sampling, Sensors
    from furuta_jax.tuning.objective import _canonical

    sampling = _canonical(Sampling(Ts=1e-3, sensors=Sensors(encoder_counts=2048, noise_std=1e-3, seed=3)))
    assert np.issubdtype(sampling.sensors.seed.dtype, np.integer)
    assert sampling.sensors.noise_std.dtype == np.float64
    jax.random.PRNGKey(sampling.sensors.seed)  # raised TypeError before the fix


def test_preset_swing_up_is_redesigned_for_the_preset():
    ctrl = make_controller("swing_up", "qube_servo2", u_limit=0.05)
    ndo = design_options("ndo_smc", "qube_servo2")
    np.testing.assert_allclose(ctrl.balance.K, ndo["K"])
    np.testing.assert_allclose(ctrl.balance.A, ndo["A"])
    assert float(ctrl.params.m2) == float(QUBE.params.m2)
    assert float(ctrl.k_energy) == 20.0 and float(ctrl.u_limit) == 0.05


def test_tuned_controller_keeps_the_preset_model():
    """tune --preset compared the tuned gains on the paper's (A, B) (NdoSmc.paper's default)
    instead of the preset's: the tuned controller keeps the starting controller's model."""
    import jax.numpy as jnp

    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.loop import tuned_controller
    from furuta_jax.tuning.parametrization import to_unconstrained

    cfg = TuneConfig.from_dict({"preset": "qube_servo2", "space": "gains"}, where="test")
    param = cfg.parametrization()
    base = cfg.start_controller()
    theta = jnp.asarray(to_unconstrained(cfg.start_values(), param)) + 0.1  # every tuned gain x e^0.1 (log gains)
    ctrl = tuned_controller(cfg, param, base, theta)
    design = design_options("ndo_smc", "qube_servo2")
    np.testing.assert_allclose(ctrl.A, design["A"])
    np.testing.assert_allclose(ctrl.B, design["B"])
    np.testing.assert_allclose(ctrl.K, design["K"])
    np.testing.assert_allclose(ctrl.p, np.asarray(design["p"]) * np.exp(0.1), rtol=1e-12)
