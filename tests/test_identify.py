"""Plant identification: a hidden plant and friction recovered from encoder-quantised runs, bad files refused,
the excitation plan within its limits, and identify on the plan's own output."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cli_helpers import run_cli
from furuta_jax.identify import combinations, fit, predict, read_run
from furuta_jax.identify.data import Run, motor_torque_model
from furuta_jax.identify.excite import multisine, plan_excitation
from furuta_jax.identify.model import derivative
from furuta_jax.model.params import FurutaParams

HIDDEN = FurutaParams(m2=0.027, l1=0.09, l2=0.07, J1=2.6e-4, J2=4.0e-5)
FRICTION = (8e-4, 1.5e-3, 4e-5, 2e-5)  # b1, tau_c1, b2, tau_c2
COUNTS, TS = 4096, 1e-3
EPS = 0.05  # the simulator's Coulomb smoothing (rad/s)


def _numpy_rhs(z, u, p, friction):
    """The plant with friction as D(q) qdd = tau - C qdot - G (numpy, matrices solved per state): independent of
    the combination form the fit uses."""
    b1, tc1, b2, tc2 = friction
    q2, w1, w2 = z[:, 2], z[:, 1], z[:, 3]
    s, c = np.sin(q2), np.cos(q2)
    D = np.empty((len(z), 2, 2))
    D[:, 0, 0] = p["J1"] + p["m2"] * (p["l1"] ** 2 + p["l2"] ** 2 * s**2)
    D[:, 0, 1] = D[:, 1, 0] = p["m2"] * p["l1"] * p["l2"] * c
    D[:, 1, 1] = p["J2"] + p["m2"] * p["l2"] ** 2
    h = 0.5 * p["m2"] * p["l2"] ** 2 * np.sin(2 * q2)
    Cq = np.stack([h * w2 * w1 + (h * w1 - p["m2"] * p["l1"] * p["l2"] * s * w2) * w2, -h * w1 * w1], 1)
    G = np.stack([0 * s, -p["m2"] * p["g"] * p["l2"] * s], 1)
    tau = np.stack([u - b1 * w1 - tc1 * np.tanh(w1 / EPS), -b2 * w2 - tc2 * np.tanh(w2 / EPS)], 1)
    qdd = np.linalg.solve(D, (tau - Cq - G)[..., None])[..., 0]
    return np.stack([w1, qdd[:, 0], w2, qdd[:, 1]], 1)


def _simulate(z0, u, p=HIDDEN, friction=FRICTION, sub=4):
    """(runs, N, 4) states at the samples: RK4 at TS / sub, torque held per sample (batched over runs)."""
    params = p.as_dict()
    z = np.array(z0, float)
    out = [z]
    h = TS / sub
    for k in range(u.shape[1] - 1):
        for _ in range(sub):
            k1 = _numpy_rhs(z, u[:, k], params, friction)
            k2 = _numpy_rhs(z + h / 2 * k1, u[:, k], params, friction)
            k3 = _numpy_rhs(z + h / 2 * k2, u[:, k], params, friction)
            k4 = _numpy_rhs(z + h * k3, u[:, k], params, friction)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(z)
    return np.stack(out, 1)


def test_the_fits_equations_in_the_combinations_are_the_plant_with_friction():
    # the fit's equations of motion, written in (a, b, c, d, e), against the matrix form in the fields
    rng = np.random.default_rng(0)
    z = rng.uniform(-3.0, 3.0, (256, 4)) * np.array([1.0, 5.0, 1.0, 5.0])
    u, b_emf = rng.uniform(-0.1, 0.1, 256), 2e-3
    kappa = jnp.asarray(np.concatenate([np.asarray(combinations(HIDDEN)), FRICTION]))
    got = np.asarray(jax.vmap(lambda zz, uu: derivative(kappa, zz, uu, b_emf))(z, u))
    ref = _numpy_rhs(z, u - b_emf * z[:, 1], HIDDEN.as_dict(), FRICTION)
    # both sides round a few tens of operations and a 2 x 2 solve (D well conditioned for this plant)
    assert np.all(np.abs(got - ref) <= 100 * np.finfo(float).eps * np.max(np.abs(ref), axis=0))


def _encoder(angle, rng):
    q = 2 * math.pi / COUNTS
    return np.round((angle + rng.normal(0.0, q, angle.shape)) / q) * q  # one count of noise, then quantised


@pytest.fixture(scope="module")
def runs():
    """Two training runs of 1.5 s and a held-out run of 3 s at 1 kHz, from different torques and starts."""
    rng = np.random.default_rng(7)
    t = np.arange(3001) * TS
    u = np.stack([0.04 * multisine(t, np.array(f)) for f in ([0.7, 1.3, 2.1, 3.4, 5.0], [0.5, 1.1, 1.9, 2.9, 4.3],
                                                              [0.6, 1.5, 2.4, 3.7, 5.5])])
    states = _simulate([[0, 0, math.pi - 0.4, 0], [0.2, 0, math.pi + 0.3, 1.0], [0, 0, math.pi - 0.2, 0]], u)
    make = [Run(f"run{i}.csv", t[:n], u[i, :n], _encoder(states[i, :n, 0], rng), _encoder(states[i, :n, 2], rng), None, 0.0)
            for i, n in ((0, 1501), (1, 1501), (2, 3001))]
    return make[:2], make[2]


@pytest.fixture(scope="module")
def result(runs):
    return fit(runs[0], segment=0.5, starts=2)


def test_inertia_and_gravity_terms_are_recovered_within_2_percent(result):
    true = np.asarray(combinations(HIDDEN))
    got = np.array([result.kappa[n] for n in "abce"])
    want = true[[0, 1, 2, 4]]
    assert got == pytest.approx(want, rel=0.02)
    assert result.kappa["e"] / result.g == pytest.approx(HIDDEN.m2 * HIDDEN.l2, rel=0.02)  # m2 l2


def test_standard_errors_account_for_the_errors_of_the_combinations(result):
    true = dict(zip("abcde", np.asarray(combinations(HIDDEN))))
    for n in "abcde":
        assert abs(result.kappa[n] - true[n]) < 5 * result.se[n] + 1e-9 * true[n], n


def test_a_held_out_run_is_predicted_within_5_percent(result, runs):
    _, nrms = predict(result, runs[1])
    assert max(nrms) < 0.05


def test_the_segments_fit_to_the_noise_level(result):
    # quantisation plus one count of noise: ~1.6e-3 rad per sample, a small fraction of the swings
    assert max(max(n) for n in result.nrms) < 0.02
    assert all(1e-3 < s < 3e-3 for sig in result.sigma for s in sig)


def test_small_swings_leave_m2_l2_squared_to_the_convention_and_the_report_names_it():
    from furuta_jax.identify.report import report_text

    rng = np.random.default_rng(3)
    t = np.arange(1501) * TS
    u = np.stack([0.006 * multisine(t, np.array(f)) for f in ([0.7, 1.3, 2.1, 3.4, 5.0], [0.5, 1.1, 1.9, 2.9, 4.3])])
    states = _simulate([[0, 0, math.pi, 0], [0, 0, math.pi, 0]], u)  # swings of ~0.1 rad: sin^2 phi2 < 0.02
    small = [Run(f"small{i}.csv", t, u[i], _encoder(states[i, :, 0], rng), _encoder(states[i, :, 2], rng), None, 0.0)
             for i in range(2)]
    res = fit(small, segment=0.5, starts=1)
    assert not res.d_from_data
    assert any(set(weights) == {"d"} for _, weights in res.separation)
    true = np.asarray(combinations(HIDDEN))
    assert [res.kappa[n] for n in "abce"] == pytest.approx(true[[0, 1, 2, 4]], rel=0.02)
    text = report_text(res, small, [(None, (0.0, 0.0))] * 2, figures=["a.png", "b.png"])
    assert "The data do not fix d = m2 l2^2" in text and "1 m2 l2^2" in text


@pytest.mark.slow
def test_block_levenberg_marquardt_reaches_optimistix_s_minimum(runs):
    optx = pytest.importorskip("optimistix")
    import jax.numpy as jnp

    from furuta_jax.identify import shooting as F

    # 0.6 s of each training run in segments of 0.3 s: long enough that no friction term sits at zero, where
    # the problem is flat and two solvers may stop at different points of equal cost
    short = [Run(r.name, r.t[:600], r.u[:600], r.phi1[:600], r.phi2[:600], None, 0.0) for r in runs[0]]
    data, _, _ = F._segments(short, 300)
    ref, scale = F.initial_kappa(short)
    theta0 = jnp.asarray(F._theta_of(ref, ref, scale))
    theta, delta, cost, _ = F._levenberg_marquardt(theta0, jnp.zeros((4, 4)), ref, scale, data, g=9.81, substeps=1,
                                                   max_steps=100)

    def fn(y, _):
        return F._residuals(F._kappa_of(y[0], jnp.asarray(ref), jnp.asarray(scale)), y[1], data, 9.81, 1)

    sol = optx.least_squares(fn, optx.LevenbergMarquardt(rtol=1e-12, atol=1e-12), (theta0, jnp.zeros((4, 4))),
                             max_steps=200, throw=False)
    other = 0.5 * float(jnp.sum(fn(sol.value, None) ** 2))
    assert cost == pytest.approx(other, rel=1e-9)
    assert np.asarray(F._kappa_of(theta, jnp.asarray(ref), jnp.asarray(scale))) == pytest.approx(
        np.asarray(F._kappa_of(sol.value[0], jnp.asarray(ref), jnp.asarray(scale))), rel=1e-5)


# ----------------------------------------------------------------------------- bad files


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _rows(n=30, dt=1e-3):
    return "".join(f"{k * dt!r},0.01,0.0,3.14\n" for k in range(n))


@pytest.mark.parametrize("name, text, words", [
    ("unsorted.csv", "t,u,phi1,phi2\n" + _rows(5) + "0.002,0,0,3.14\n" + _rows(25),
     "row 7: t = 0.002 s does not increase"),
    ("gappy.csv", "t,u,phi1,phi2\n" + _rows(10) + "".join(f"{0.0105 + k * 1e-3!r},0,0,3.14\n" for k in range(20)),
     "row 12: time step"),
    ("columns.csv", "t,u,phi1\n" + "".join(f"{k * 1e-3},0,0\n" for k in range(30)), "row 1: missing column(s) phi2"),
    ("nan.csv", "t,u,phi1,phi2\n" + _rows(10) + "0.01,nan,0,3.14\n" + _rows(20), "row 12: column u is 'nan'"),
    ("single.csv", "t,u,phi1,phi2\n0,0,0,3.14\n", "1 sample(s)"),
])
def test_bad_files_are_refused_with_one_line_naming_the_file_and_row(tmp_path, capsys, name, text, words):
    path = _write(tmp_path, name, text)
    with pytest.raises(ValueError, match="--data: .*" + name):
        read_run(path)
    assert run_cli(["identify", "--data", path, "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err and words in err
    assert not (tmp_path / "out").exists()


def test_angles_read_modulo_one_turn_are_unwrapped(tmp_path):
    phi2 = np.pi + 0.01 * np.arange(30) - 0.15  # crosses pi: wrapped into (-pi, pi] it jumps by 2 pi
    wrapped = np.angle(np.exp(1j * phi2))
    path = _write(tmp_path, "wrap.csv", "t,u,phi1,phi2\n" + "".join(f"{k * 1e-3!r},0,0,{float(w)!r}\n" for k, w in enumerate(wrapped)))
    assert read_run(path).phi2 - read_run(path).phi2[0] == pytest.approx(phi2 - phi2[0], abs=1e-12)


def test_volts_become_torque_with_the_motors_back_emf_as_arm_damping(tmp_path):
    motor = (8.4, 0.042, 0.042, 1.0, 10.0)
    path = _write(tmp_path, "volts.csv", "t,V,phi1,phi2\n" + "".join(f"{k * 1e-3!r},2.0,0.0,3.14\n" for k in range(30)))
    run = read_run(path, motor=motor)
    gain, b_emf = motor_torque_model(motor)
    assert gain == pytest.approx(0.042 / 8.4) and b_emf == pytest.approx(0.042**2 / 8.4)
    assert run.u == pytest.approx(np.full(30, 2.0 * gain)) and run.b_emf == b_emf
    with pytest.raises(ValueError, match="column V .*--preset"):
        read_run(path)


# ----------------------------------------------------------------------------- excitation


def test_the_plan_keeps_every_limit_in_simulation_and_scales_down_to_do_so():
    plan = plan_excitation(HIDDEN, FRICTION, u_max=0.08, phi1_max=0.5, t_final=3.0)
    assert plan.scale < 1.0  # 0.08 N m would swing the arm past 0.5 rad
    assert np.max(np.abs(plan.u)) <= 0.08 * plan.scale * (1 + 1e-12)
    states = _simulate([[0, 0, math.pi, 0]], plan.u[None], sub=4)[0]  # the independent integrator
    assert np.max(np.abs(states[:, 0])) <= 0.5 * 1.001
    assert np.max(np.abs(states[:, 2] - math.pi)) < math.pi / 2
    assert np.max(np.abs(states[:, 0] - plan.states[:, 0])) < 1e-6


def test_a_plan_no_scaling_can_keep_is_refused():
    with pytest.raises(ValueError, match="--phi1-max"):
        plan_excitation(HIDDEN, FRICTION, u_max=0.05, phi1_max=1e-6, t_final=3.0)


def test_identify_on_the_excite_output_recovers_the_plant_it_was_simulated_on(tmp_path, result):
    plant = tmp_path / "rig.json"
    plant.write_text(json.dumps({"params": HIDDEN.as_dict(), "friction": dict(zip(("b1", "tau_c1", "b2", "tau_c2"), FRICTION))}))
    plan = tmp_path / "plan.csv"
    assert run_cli(["excite", "--plant", str(plant), "--out", str(plan), "--u-max", "0.04", "--phi1-max", "1.5",
                    "--t-final", "3", "--encoder-counts", str(COUNTS), "--noise-std", str(2 * math.pi / COUNTS),
                    "--no-progress"]) == 0
    assert (tmp_path / "plan.png").is_file()
    check = tmp_path / "check.csv"  # another band: a held-out run
    assert run_cli(["excite", "--plant", str(plant), "--out", str(check), "--u-max", "0.04", "--t-final", "3",
                    "--f-min", "0.8", "--f-max", "5", "--encoder-counts", str(COUNTS), "--no-progress"]) == 0
    out = tmp_path / "fit"
    assert run_cli(["identify", "--data", str(plan), "--check", str(check), "--out", str(out), "--starts", "2",
                    "--no-progress"]) == 0
    fitted = json.loads((out / "plant.json").read_text())
    got = FurutaParams(**fitted["params"])
    assert np.asarray(combinations(got))[[0, 1, 2, 4]] == pytest.approx(np.asarray(combinations(HIDDEN))[[0, 1, 2, 4]], rel=0.02)
    assert set(fitted["standard_error"]["params"]) == {"m2", "l1", "l2", "J1", "J2"}
    report = (out / "report.md").read_text()
    assert "plan.csv" in report and "What the data cannot separate" in report
    held = next(line for line in report.splitlines() if "check.csv (held out)" in line).split("|")
    assert max(float(held[6].strip(" %")), float(held[7].strip(" %"))) < 5.0  # free-run normalised RMS error, %
    assert (out / "fit_plan.png").is_file() and (out / "check_check.png").is_file()
