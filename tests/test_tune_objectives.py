"""Robust tuning objectives (``tuning.reductions``) against numpy, gradients by finite differences,
the settings and flags that choose them, and the loop's ETA and failure-penalty warning."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import logsumexp

import furuta_jax as fj
from cli_helpers import run_cli
from furuta_jax.model import paper
from furuta_jax.tuning import loop
from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.reductions import REDUCTIONS, check_reduction, cvar, reduce_losses, smoothmax

RNG = np.random.default_rng(7)
LOSSES = RNG.uniform(50.0, 300.0, size=18)  # distinct values: the sort is locally fixed


def cvar_numpy(loss, alpha):
    """Rockafellar-Uryasev: min_t t + mean(max(loss - t, 0)) / alpha, evaluated at the minimiser's candidates."""
    loss = np.asarray(loss, float)
    return min(t + np.mean(np.maximum(loss - t, 0.0)) / alpha for t in loss)


@pytest.mark.parametrize("alpha", [1.0, 0.5, 0.25, 0.2, 1 / 18, 0.01])
def test_cvar_matches_numpy(alpha):
    got = float(cvar(jnp.asarray(LOSSES), alpha))
    want = cvar_numpy(LOSSES, max(alpha, 1 / LOSSES.size))
    assert got == pytest.approx(want, rel=1e-12)
    k = alpha * LOSSES.size
    if abs(k - round(k)) < 1e-12:  # an integer count: the mean of the k worst
        assert got == pytest.approx(np.mean(np.sort(LOSSES)[::-1][: int(round(k))]), rel=1e-12)
    if alpha == 1.0:
        assert got == pytest.approx(np.mean(LOSSES), rel=1e-12)
    if alpha <= 1 / LOSSES.size:
        assert got == pytest.approx(np.max(LOSSES), rel=1e-12)


@pytest.mark.parametrize("temperature", [1.0, 30.0, 1e4])
def test_smoothmax_matches_numpy_and_bounds(temperature):
    got = float(smoothmax(jnp.asarray(LOSSES), None, temperature))
    assert got == pytest.approx(temperature * (logsumexp(LOSSES / temperature) - math.log(LOSSES.size)), rel=1e-12)
    assert np.mean(LOSSES) - 1e-9 <= got <= np.max(LOSSES) + 1e-9
    assert got >= np.max(LOSSES) - temperature * math.log(LOSSES.size) - 1e-9


def test_reduce_losses_switch_and_gradients_by_finite_differences(check_central_difference):
    loss = jnp.asarray(LOSSES)
    cases = {"mean": np.mean(LOSSES), "cvar": cvar_numpy(LOSSES, 0.25),
             "smoothmax": 30.0 * (logsumexp(LOSSES / 30.0) - math.log(LOSSES.size))}
    f = jax.jit(reduce_losses)
    for code, name in enumerate(REDUCTIONS):
        assert float(f(loss, float(code), 0.25, 30.0)) == pytest.approx(cases[name], rel=1e-12)
        grad = np.asarray(jax.grad(reduce_losses)(loss, float(code), 0.25, 30.0))
        # step 1e-2 (losses ~100, temperature 30), far under half the least gap of LOSSES (0.72):
        # the sort, and so CVaR's piecewise-linear branch, stay fixed
        check_central_difference(grad, lambda x: f(x, float(code), 0.25, 30.0), LOSSES, 1e-2, atol=1e-12)
        assert grad.sum() == pytest.approx(1.0, rel=1e-9)  # every reduction is shift-equivariant
    worst = np.argsort(LOSSES)[::-1]
    g = np.asarray(jax.grad(reduce_losses)(loss, 1.0, 0.25, 30.0))
    assert np.all(g[worst[5:]] == 0.0) and np.all(g[worst[:4]] > 0)  # CVaR: only the 4.5 worst cases pull


@pytest.mark.parametrize("objective, alpha, temperature, message", [
    ("median", 0.25, 1.0, "objective must be one of"), ("cvar", 0.0, 1.0, "alpha must be a finite number in (0, 1]"),
    ("cvar", 1.5, 1.0, "alpha must be"), ("smoothmax", 0.25, 0.0, "temperature must be a finite number > 0"),
    ("smoothmax", 0.25, math.inf, "temperature must be")])
def test_bad_reduction_settings(objective, alpha, temperature, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_reduction(objective, alpha, temperature)
    with pytest.raises(ValueError, match="alpha|temperature|objective"):
        TuneConfig.from_dict({"objective": objective, "alpha": alpha, "temperature": temperature})


@pytest.mark.parametrize("extra, message", [(["--objective", "max"], "--objective must be one of"),
                                            (["--objective", "cvar", "--alpha", "2"], "alpha must be a finite number in (0, 1]"),
                                            (["--temperature", "-1"], "--temperature must be finite and > 0")])
def test_tune_cli_bad_reduction_is_one_line(tmp_path, capsys, extra, message):
    code = run_cli(["tune", "--out", str(tmp_path / "o"), "--steps", "1", "--train-cases", "1", "--heldout-cases", "1",
                    "--t-final", "0.1", "--no-progress", *extra])  # small, should validation ever let it through
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()


def test_reduction_settings_round_trip_and_keep_old_fingerprints():
    base = TuneConfig.from_dict({"steps": 3})
    explicit = TuneConfig.from_dict({"steps": 3, "objective": "mean", "alpha": 0.25, "temperature": 100.0})
    assert explicit.fingerprint() == base.fingerprint()  # runs made before the setting resume
    cv = TuneConfig.from_dict({"steps": 3, "objective": "cvar", "alpha": 0.5})
    assert cv.fingerprint() != base.fingerprint()
    assert TuneConfig.from_dict(json.loads(json.dumps(cv.as_dict()))) == cv


@pytest.mark.slow
def test_objective_value_uses_the_reduction():
    """The compiled objective returns the chosen reduction of its own per-case losses (two cases, 1 s)."""
    crit = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)
    config = fj.SimConfig.fast(t_final=1.0, checkpoint=True, chunk=500, criteria=crit)
    varied = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
    from furuta_jax.tuning.parametrization import Parametrization, gains_of, to_unconstrained

    param = Parametrization.create("ndo_smc", K_start=paper.K)
    theta = to_unconstrained(gains_of(fj.NdoSmc.paper()), param)
    # three cases: a batch shape no other test file compiles (test_tuning counts the traces of its shapes)
    z0 = np.stack([paper.IC1, paper.IC2, 0.5 * np.asarray(paper.IC1)])
    values = {}
    for code, name in enumerate(REDUCTIONS):
        w = obj.Weights(reduction=float(code), alpha=1 / 3, temperature=5.0)
        problem = obj.make_problem(fj.NdoSmc.paper(), varied, z0, [1.0, 1.0, 1.0], config, w)
        value, aux = obj.objective_value(theta, problem, param)
        values[name], loss = float(value), np.asarray(aux.loss)
    assert values["mean"] == pytest.approx(np.mean(loss), rel=1e-12)
    assert values["cvar"] == pytest.approx(np.max(loss), rel=1e-12)  # alpha N = 1: the worst case
    assert values["smoothmax"] == pytest.approx(5.0 * (logsumexp(loss / 5.0) - math.log(3)), rel=1e-12)
    assert obj.TRACES["value"] >= 1 and len(set(np.round(loss, 9))) == 3


def test_penalty_warning_and_steady_eta():
    assert loop.penalty_warning(0, 1, 3, 3) == loop.ALL_FAIL_WARNING
    assert loop.penalty_warning(0, 1, 2, 3) is None
    assert loop.penalty_warning(3, 4, 3, 3) is None
    msg = loop.penalty_warning(7, loop.PENALTY_STEPS, 3, 3)
    assert msg and "failure penalty" in msg and f"{loop.PENALTY_STEPS} steps" in msg
    assert loop.penalty_warning(8, loop.PENALTY_STEPS + 1, 3, 3) is None  # once per streak
    assert loop.steady_rate([60.0]) is None
    assert loop.steady_rate([60.0, 2.0, 4.0]) == pytest.approx(2 / 6.0)  # the compile step is left out
    from furuta_jax.output.progress import Progress

    line = Progress(10, "tune", unit="steps", enabled=False).format(3, 3, 66.0, rate=0.5)
    assert "ETA 0:14" in line and "0.5 steps/s" in line
