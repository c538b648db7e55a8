"""Gradient-based tuning (``tuning/``, ``furuta-jax tune``).

Kept fast: one compiled reverse-mode objective (Lawson RK4, 1 s horizon, one case) is
shared by the gradient, trace-count, divergence and sigma = 0 tests and by the tiny
``tune`` runs (same static settings and shapes, so no recompilation); the RK4-reference
gradient uses forward mode over 0.1 s.
"""

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from cli_helpers import run_cli
from furuta_jax.model import paper
from furuta_jax.controllers import safe_power
from furuta_jax.sim.evaluate import controller_from_gains
from furuta_jax.tuning import objective as obj
from furuta_jax.model.params import PAPER_VARIATION
from furuta_jax.tuning.cases import CaseSpec, random_cases, training_and_heldout
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.loop import guard_rejects
from furuta_jax.tuning.parametrization import GAINS, K_NAMES, Parametrization, build_controller, expand_names, from_unconstrained, \
    gains_of, to_unconstrained

LOOSE = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)
"""Settle box wide enough that a 1 s run counts as stabilized (the objective is then the smooth ITSE)."""
LAWSON_1S = fj.SimConfig.fast(t_final=1.0, chunk=500, criteria=LOOSE)  # as `tune --chunk 500` runs it
TINY_FLAGS = ["--t-final", "1", "--dt", "1e-3", "--chunk", "500", "--train-cases", "1", "--heldout-cases", "1",
              "--checkpoint-every", "1", "--no-progress", "--search", "adam", "--space", "gains"]
"""A tune run with the static settings and shapes of LAWSON_1S (it reuses that compilation)."""
PARAM = Parametrization.create("ndo_smc", K_start=paper.K)


def relerr(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return np.abs(a - b) / np.maximum(np.abs(b), 1e-300)


@pytest.fixture(scope="module")
def varied():
    return fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)


@pytest.fixture(scope="module")
def ic1_problem(varied):
    return obj.make_problem(fj.NdoSmc.paper(), varied, paper.IC1[None], [1.0], LAWSON_1S)


@pytest.fixture(scope="module")
def theta0():
    return to_unconstrained(gains_of(fj.NdoSmc.paper()), PARAM)


@pytest.fixture(scope="module")
def grad0(ic1_problem, theta0):
    (value, aux), grad = obj.value_and_grad(theta0, ic1_problem, PARAM)
    return float(value), aux, np.asarray(grad)


# ----------------------------------------------------------------------------- parametrization


def test_parametrization_round_trip():
    rng = np.random.default_rng(0)
    names = [n for n in GAINS if n not in K_NAMES]
    param = Parametrization.create(names)
    values = {n: float(rng.uniform(0.05, 0.95) if n == "gamma" else 10 ** rng.uniform(-3, 4)) for n in names}
    theta = to_unconstrained(values, param)
    back = {k: float(v) for k, v in from_unconstrained(theta, param).items()}
    assert set(back) == set(values)
    for n in names:
        assert back[n] == pytest.approx(values[n], rel=1e-12)
    K = [-0.3, 0.2, -3.0, 0.01]
    pk = Parametrization.create(["K", "gamma"], K_start=K)
    assert pk.K_signs == (-1.0, 1.0, -1.0, 1.0)
    tk = to_unconstrained({**{f"K{i + 1}": K[i] for i in range(4)}, "gamma": 0.5}, pk)
    np.testing.assert_allclose([float(from_unconstrained(tk, pk)[f"K{i + 1}"]) for i in range(4)], K, rtol=1e-12)
    # gamma stays in (0, 1) and positive gains stay positive for any theta.
    wild = jnp.array([-40.0, 40.0, 0.0, 3.0, -3.0])
    gains = from_unconstrained(wild, pk)
    assert all(float(gains[f"K{i + 1}"]) * K[i] > 0 for i in range(4))
    assert 0.0 < float(from_unconstrained(jnp.array([-30.0]), Parametrization(("gamma",)))["gamma"]) < 1.0


@pytest.mark.parametrize("values, match", [({"gamma": 1.0}, "gamma"), ({"c1": -1.0}, "c1"), ({"c1": 0.0}, "c1")])
def test_parametrization_rejects_out_of_range(values, match):
    with pytest.raises(ValueError, match=match):
        to_unconstrained(values, Parametrization.create(list(values)))


def test_expand_names_groups_and_errors():
    assert expand_names("ndo_smc") == ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")
    assert expand_names(["gamma", "p", "c1", "p1"]) == ("p1", "p2", "p3", "p4", "c1", "gamma")
    with pytest.raises(ValueError, match="unknown gain name 'c3'"):
        expand_names(["c1", "c3"])
    with pytest.raises(ValueError, match="not both"):
        expand_names(["K1", "q1"])


def test_build_controller_lqr_weights_feed_lqr(monkeypatch):
    """Tuned weights reach ``furuta_jax.lqr`` as Q = diag(q), R = r and its K becomes the surface."""
    import furuta_jax.tuning.parametrization as tp

    seen = {}

    def fake_lqr(A, B, Q, R):
        seen.update(A=A, B=B, Q=Q, R=R)
        return jnp.array([-1.0, -2.0, -3.0, -4.0]), None

    monkeypatch.setattr(tp, "lqr", fake_lqr)
    param = Parametrization.create(["q1", "q3", "r"])
    theta = to_unconstrained({"q1": 0.5, "q3": 0.02, "r": 3.0}, param)
    base = fj.NdoSmc.paper()
    ctrl = build_controller(theta, param, base, paper.Q, paper.R)
    np.testing.assert_allclose(np.diag(seen["Q"]), [0.5, paper.Q[1, 1], 0.02, paper.Q[3, 3]], rtol=1e-12)
    assert float(seen["R"]) == pytest.approx(3.0, rel=1e-12)
    np.testing.assert_array_equal(seen["A"], base.A)
    np.testing.assert_array_equal(ctrl.K, [-1.0, -2.0, -3.0, -4.0])
    np.testing.assert_allclose(ctrl.p, paper.P_GAINS)


# ----------------------------------------------------------------------------- gradients


def test_safe_power_gradient_finite_at_sigma_zero():
    for gamma in (0.2, 0.5, 0.9):
        gx, gg = jax.grad(safe_power, argnums=(0, 1))(0.0, gamma)
        assert np.isfinite(gx) and np.isfinite(gg)
        assert float(safe_power(0.0, gamma)) == 0.0
    ctrl = fj.NdoSmc.paper()

    def u_at_surface(c1, gamma, K):
        c = dataclasses.replace(ctrl, c1=c1, gamma=gamma, K=K)
        return c.control(jnp.zeros(4), jnp.zeros(4), 0.0)  # sigma = K z = 0

    grads = jax.jit(jax.grad(u_at_surface, argnums=(0, 1, 2)))(ctrl.c1, ctrl.gamma, ctrl.K)
    assert all(np.all(np.isfinite(g)) for g in grads)


def _central_fd(f, theta, h):
    out = []
    for i in range(theta.shape[0]):
        e = jnp.zeros_like(theta).at[i].set(h)
        out.append((f(theta + e) - f(theta - e)) / (2 * h))
    return np.array(out)


@pytest.mark.slow
def test_gradient_matches_finite_differences_lawson(ic1_problem, theta0, grad0):
    """Reverse mode through the checkpointed Lawson-RK4 scan (and expm of the observer matrix)."""
    value, aux, grad = grad0
    assert int(aux.status[0]) == fj.sim.simulation.STABILIZED and np.isfinite(value)
    f = lambda t: float(obj.value_and_grad(t, ic1_problem, PARAM)[0][0])  # noqa: E731  (same compiled function)
    # log-gain step h = 1e-4: truncation f''' h^2 / 6 and round-off 3 s / h (s ~ 5e-15, the loss's
    # measured noise) are each ~1e-10 absolute, 2e-6 of the smallest component (6.6e-5): 50x under 1e-4
    fd = _central_fd(f, theta0, 1e-4)
    assert np.all(grad != 0)
    assert np.all(relerr(grad, fd) < 1e-4), dict(zip(PARAM.names, relerr(grad, fd)))


@pytest.mark.slow
def test_checkpoint_chunk_changes_neither_loss_nor_gradient(varied, theta0, grad0):
    """Why TuneConfig's fingerprint ignores chunk: 100-step chunks give the 500-step run's numbers."""
    value, _, grad = grad0
    config = dataclasses.replace(LAWSON_1S, chunk=100)
    problem = obj.make_problem(fj.NdoSmc.paper(), varied, paper.IC1[None], [1.0], config)
    (v100, _), g100 = obj.value_and_grad(theta0, problem, PARAM)
    np.testing.assert_allclose(float(v100), value, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(g100), grad, rtol=1e-9, atol=1e-12)
    assert TuneConfig(chunk=100).fingerprint() == TuneConfig(chunk=1000).fingerprint()


@pytest.mark.slow
def test_gradient_matches_finite_differences_rk4(varied, theta0):
    """The RK4 reference solver (dt = 5e-5 s), forward mode, over 0.1 s."""
    config = fj.SimConfig(t_final=0.1, dt=5e-5, chunk=1000, checkpoint=True, criteria=LOOSE)
    problem = obj.make_problem(fj.NdoSmc.paper(), varied, paper.IC1[None], [1.0], config)
    (value, _), grad = obj.value_and_grad(theta0, problem, PARAM, mode="forward")
    f = lambda t: float(obj.value_and_grad(t, problem, PARAM, mode="forward")[0][0])  # noqa: E731
    fd = _central_fd(f, theta0, 1e-4)
    assert np.all(relerr(grad, fd) < 1e-4), dict(zip(PARAM.names, relerr(grad, fd)))


@pytest.mark.slow
def test_objective_compiles_once_per_shape(ic1_problem, theta0, grad0, varied):
    key = "value_and_grad/reverse"
    before = obj.TRACES[key]
    assert before >= 1
    other = ic1_problem._replace(weights=obj.Weights(phi1=2.0, phi2=0.5, effort=0.1, chattering=0.01, penalty=10.0))
    other = obj._canonical(other)
    moved = other._replace(cases=other.cases._replace(z0=other.cases.z0 * 0.5))
    for theta, problem in ((theta0 + 0.1, ic1_problem), (theta0, other), (theta0 - 0.2, moved)):
        (v, _), g = obj.value_and_grad(theta, problem, PARAM)
        assert np.isfinite(float(v)) and np.all(np.isfinite(np.asarray(g)))
    assert obj.TRACES[key] == before  # new gains, weights and cases: no retrace
    # A new batch shape traces anew, once (abstract evaluation only: tracing, no compilation).
    two = obj.make_problem(fj.NdoSmc.paper(), varied, np.stack([paper.IC1, paper.IC2]), [1.0, 1.0], LAWSON_1S)
    n_value = obj.TRACES["value"]
    shape = lambda t, p: obj._value_jit(t, p, PARAM)  # noqa: E731
    jax.eval_shape(shape, theta0, two)
    jax.eval_shape(shape, theta0 + 1.0, two)
    assert obj.TRACES["value"] == n_value + 1


@pytest.mark.slow
def test_diverging_candidate_has_large_finite_loss_and_finite_gradient(ic1_problem, theta0, grad0):
    # c2 = 1e4 makes the reaching law unstable at dt = 1e-3 s (c2 dt = 10): the state blows up.
    theta = theta0.at[PARAM.names.index("c2")].set(np.log(1e4))
    (value, aux), grad = obj.value_and_grad(theta, ic1_problem, PARAM)
    assert int(aux.status[0]) != fj.sim.simulation.STABILIZED
    assert np.isfinite(float(value)) and float(value) >= float(ic1_problem.weights.penalty)
    assert np.all(np.isfinite(np.asarray(grad)))


@pytest.mark.slow
def test_gradient_finite_on_the_surface(ic1_problem, theta0, grad0):
    # z0 = 0 without disturbance: sigma = K z stays exactly 0 for the whole run.
    still = ic1_problem._replace(cases=ic1_problem.cases._replace(z0=jnp.zeros((1, 4)), disturbance_scale=jnp.zeros(1)))
    (value, aux), grad = obj.value_and_grad(theta0, still, PARAM)
    assert float(value) == 0.0 and int(aux.status[0]) == fj.sim.simulation.STABILIZED
    assert np.all(np.isfinite(np.asarray(grad)))


# ----------------------------------------------------------------------------- cases and configuration


def test_cases_seeded_and_disjoint():
    a_train, a_held = training_and_heldout(6, 5, train_seed=3, heldout_seed=4)
    b_train, b_held = training_and_heldout(6, 5, train_seed=3, heldout_seed=4)
    assert a_train == b_train and a_held == b_held
    assert a_train[0]["ic"] == list(paper.IC1) and a_train[1]["ic"] == list(paper.IC2)
    assert not {json.dumps(c) for c in a_train} & {json.dumps(c) for c in a_held}
    with pytest.raises(ValueError, match="differ"):
        training_and_heldout(4, 4, train_seed=2, heldout_seed=2)
    train, held = training_and_heldout(4, 3, train_seed=3, heldout_seed=4, n_hard_train=2, n_hard_heldout=3)
    assert len(train) == 6 and len(held) == 6 and train[:4] == a_train[:4] and held[:3] == a_held[:3]
    for case in train[4:] + held[3:]:  # the hard group lies around IC-(2)
        assert 2.5 <= abs(case["ic"][0]) <= np.pi and 0.95 <= abs(case["ic"][2]) <= 1.12
    assert not {json.dumps(c) for c in train} & {json.dumps(c) for c in held}


def test_stratified_cases_reach_every_slice_of_each_range():
    spec = CaseSpec(phi2_min=0.7, phi2_max=0.95, stratified=True)
    n = 12
    cases = random_cases(n, 5, spec)
    assert cases == random_cases(n, 5, spec) and cases != random_cases(n, 6, spec)
    m2 = np.array([c["scale"]["m2"] for c in cases])
    v = PAPER_VARIATION["m2"] - 1.0  # factors in [1 - v, 1 + v], one in each of n slices
    slot = np.floor((m2 - (1.0 - v)) / (2.0 * v) * n).astype(int)
    assert sorted(slot.tolist()) == list(range(n))
    rate = np.array([c["ic"][1] for c in cases]) / spec.rate_max  # in [-1, 1], one in each slice
    assert sorted(np.floor((rate + 1.0) / 2.0 * n).astype(int).tolist()) == list(range(n))
    phi2 = np.abs([c["ic"][2] for c in cases])
    assert np.all((phi2 >= 0.7) & (phi2 <= 0.95)) and phi2.max() > 0.95 - 0.25 * 2 / n
    with pytest.raises(ValueError, match="stratified must be true or false"):
        CaseSpec(stratified=1).validate()


def test_guard_rejects_only_new_failures():
    assert not guard_rejects([False, True], [False, True])  # same failures
    assert not guard_rejects([False, False], [False, True])  # a case recovered
    assert guard_rejects([True, False], [False, True])  # swapped: case 0 lost
    assert guard_rejects([True, True], [False, True])


def _run(args, capsys):
    return run_cli(args), capsys.readouterr().err


@pytest.mark.parametrize("extra, message", [
    (["--weight", "phi1=0"], "--weight phi1 must be > 0"),
    (["--weight", "phi2=-1"], "--weight phi2 must be > 0"),
    (["--weight", "effort=-0.5"], "--weight effort must be >= 0"),
    (["--weight", "speed=1"], "--weight must be NAME=VALUE"),
    (["--penalty", "0"], "penalty must be"),
    (["--steps", "0"], "steps must be an integer >= 1"),
    (["--steps", "-3"], "steps must be an integer >= 1"),
    (["--lr", "0"], "--learning-rate must be finite and > 0"),
    (["--lr", "-0.1"], "--learning-rate must be finite and > 0"),
    (["--tune", "p1,c3"], "unknown gain name 'c3'"),
    (["--config", "/nonexistent/tune.json"], "file not found"),
    (["--config", "/nonexistent/tune.toml"], "file not found"),
    (["--optimizer", "newton"], "optimizer must be one of"),
])
def test_tune_cli_bad_input(tmp_path, capsys, extra, message):
    code, err = _run(["tune", "--out", str(tmp_path / "o")] + extra, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("furuta-jax tune: error:") and message in lines[0], err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("name, text, message", [
    ("bad.json", "{not json", "not valid JSON"),
    ("bad.toml", "steps = = 3", "not valid TOML"),
    ("list.json", "[1, 2]", "must hold an object"),
    ("keys.toml", "stepz = 3", "unknown setting(s) ['stepz']"),
    ("lr.toml", "learning_rate = -1.0", "--learning-rate must be"),
    ("hard.json", '{"hard_cases": {"phi3_max": 1}}', "hard_cases: unknown key(s) ['phi3_max']"),
    ("tune.json", '{"tune": ["p1", "K9"]}', "unknown gain name 'K9'"),
    ("weights.json", '{"weights": {"phi1": 0}}', "--weight phi1 must be > 0"),
])
def test_tune_cli_bad_config_file(tmp_path, capsys, name, text, message):
    path = tmp_path / name
    path.write_text(text)
    code, err = _run(["tune", "--out", str(tmp_path / "o"), "--config", str(path)], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and message in err, err


def test_tune_config_round_trip():
    cfg = TuneConfig.from_dict({"tune": "p,gamma", "weights": {"effort": 0.1}, "steps": 3})
    assert cfg.tune == ("p1", "p2", "p3", "p4", "gamma")
    assert cfg.weights == {"phi1": 1.0, "phi2": 1.0, "effort": 0.1, "chattering": 0.0}
    again = TuneConfig.from_dict(json.loads(json.dumps(cfg.as_dict())))
    assert again == cfg and again.fingerprint() == cfg.fingerprint()
    assert cfg.replace(steps=9).fingerprint() == cfg.fingerprint()  # steps may change on resume


# ----------------------------------------------------------------------------- tiny tune runs


@pytest.mark.slow
def test_tiny_tune_run_writes_loadable_gains_and_resumes(tmp_path, capsys, grad0):
    traces = obj.TRACES["value_and_grad/reverse"]
    out = tmp_path / "run"
    code, err = _run(["tune", "--out", str(out), "--steps", "2"] + TINY_FLAGS, capsys)
    assert code == 0, err
    assert obj.TRACES["value_and_grad/reverse"] == traces  # reused the compiled objective
    for name in ("config.json", "log.jsonl", "checkpoint.json", "tuned.json", "comparison.md", "loss.png"):
        assert (out / name).exists(), name
    tuned = json.loads((out / "tuned.json").read_text())
    ctrl = controller_from_gains(tuned)  # the file itself is an evaluate --gains file
    assert isinstance(ctrl, fj.NdoSmc)
    assert {"history", "train", "heldout", "config"} <= set(tuned) and "K" not in tuned
    assert tuned["history"]["step"] == [0, 1, 2]
    np.testing.assert_allclose(ctrl.p, [tuned[f"p{i}"] for i in range(1, 5)])
    assert tuned["train"]["cases"][0]["ic"] == list(paper.IC1) and len(tuned["heldout"]["cases"]) == 1
    log = [json.loads(line) for line in (out / "log.jsonl").read_text().splitlines()]
    assert [r["step"] for r in log] == [0, 1, 2] and all(r["grad_finite"] for r in log)
    all_fail = log[0]["failed"] == len(tuned["train"]["cases"])
    assert ("warning: every training case fails at the start" in err) == all_fail, err
    assert json.loads((out / "checkpoint.json").read_text())["step"] == 2
    assert "paper" in (out / "comparison.md").read_text()

    # --resume continues to step 3 and matches an uninterrupted 3-step run (configured by a TOML file),
    # from a config.json without "search" and "space" as folders made before the settings have (an adam run
    # in the gains' coordinates: the checkpoint's fingerprint matches).
    stored = json.loads((out / "config.json").read_text())
    assert stored.pop("search") == "adam" and stored.pop("space") == "gains"
    (out / "config.json").write_text(json.dumps(stored))
    code, err = _run(["tune", "--out", str(out), "--resume", "--steps", "3", "--no-progress"], capsys)
    assert code == 0, err
    resumed = json.loads((out / "tuned.json").read_text())
    assert resumed["history"]["step"] == [0, 1, 2, 3]
    toml = tmp_path / "tune.toml"
    toml.write_text('steps = 3\ntune = ["ndo_smc"]\n[weights]\nphi1 = 1.0\n')
    straight = tmp_path / "straight"
    code, err = _run(["tune", "--out", str(straight), "--config", str(toml)] + TINY_FLAGS, capsys)
    assert code == 0, err
    direct = json.loads((straight / "tuned.json").read_text())
    np.testing.assert_allclose(resumed["history"]["loss"], direct["history"]["loss"], rtol=1e-12)
    for k in ("p1", "p2", "p3", "p4", "c1", "c2", "gamma"):
        assert resumed[k] == pytest.approx(direct[k], rel=1e-12)
    # --resume refuses a changed configuration (beyond --steps).
    code, err = _run(["tune", "--out", str(out), "--resume", "--steps", "4", "--lr", "0.2", "--no-progress"], capsys)
    assert code == 2 and "configuration differs" in err


# ----------------------------------------------------------------------------- damaged run folders (no simulation)
