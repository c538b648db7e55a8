"""Rig draws per training case (``tuning.rig_draws``): seeded and reproducible, per-case losses that move
with them (and equal the draw-free ones at zero spread), the gradient against central finite differences,
config.json and fingerprints, and bad settings (ValueError / exit 2 naming the option)."""

import json

import numpy as np
import pytest

import furuta_jax as fj
from cli_helpers import run_cli
from furuta_jax.model import paper
from furuta_jax.rig import RigSettings
from furuta_jax.sim.simulation import STABILIZED
from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.loop import build_problem
from furuta_jax.tuning.parametrization import Parametrization, gains_of, to_unconstrained
from furuta_jax.tuning.rig_draws import RigDraws, RigDrawSpec, draw_rig, expand_cases

FRICTION = (0.02, 0.01, 0.002, 0.001)  # b1 N m s/rad, tau_c1 N m, b2 N m s/rad, tau_c2 N m
RIG = RigSettings(friction=FRICTION)
CRIT = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)  # 1 s runs count as stabilized
CONFIG = fj.SimConfig.fast(t_final=1.0, checkpoint=True, chunk=500, criteria=CRIT, **RIG.sim_kwargs())
Z0 = np.stack([paper.IC1, 0.5 * np.asarray(paper.IC2)])
VARIED = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
PARAM = Parametrization.create(("c1", "gamma"), K_start=paper.K)
THETA = to_unconstrained(gains_of(fj.NdoSmc.paper()), PARAM)
DRAWS = 3


def _batch(n):
    """The paper's varied plant, fields (n,)."""
    return fj.FurutaParams(**{f: np.full(n, getattr(VARIED, f)) for f in fj.model.params.FIELDS})


def _problem(spread, seed=0):
    """Two cases x DRAWS friction draws (6 rollouts of 1 s); ``spread=None``: no draws (2 rollouts)."""
    params = _batch(2)
    if spread is None:
        return obj.make_problem(fj.NdoSmc.paper(), params, Z0, [1.0, 1.0], CONFIG)
    rig = draw_rig(RigDrawSpec(DRAWS, spread), RIG, 2, seed)
    params, z0, dist = expand_cases(params, Z0, np.ones(2), DRAWS)
    return obj.make_problem(fj.NdoSmc.paper(), params, z0, dist, CONFIG, rig=rig)


def test_draws_are_seeded_reproducible_and_differ_between_cases():
    spec = RigDrawSpec(draws=4, friction_spread=0.3, noise_seeds=True)
    rig = RigSettings(friction=FRICTION, ts=1e-3, noise_std=1e-3)
    a, b, c = draw_rig(spec, rig, 5, seed=7), draw_rig(spec, rig, 5, seed=7), draw_rig(spec, rig, 5, seed=8)
    np.testing.assert_array_equal(a.friction, b.friction)
    np.testing.assert_array_equal(a.seed, b.seed)
    assert not np.allclose(a.friction, c.friction) and not np.array_equal(a.seed, c.seed)
    assert a.friction.shape == (20, 4) and a.seed.shape == (20,)
    assert len({tuple(r) for r in np.round(a.friction, 12)}) == 20 and len(set(a.seed.tolist())) == 20
    factor = a.friction / np.asarray(FRICTION)
    assert np.all(factor >= 0.7) and np.all(factor <= 1.3) and factor.min() < 0.85 and factor.max() > 1.15
    off = draw_rig(RigDrawSpec(draws=2), RigSettings(), 3, seed=7)
    assert off.friction is None and off.seed is None  # nothing to vary: the run's rig


@pytest.mark.slow
def test_losses_move_with_the_draws_and_equal_the_draw_free_ones_at_zero_spread():
    none = np.asarray(obj.objective_value(THETA, _problem(None), PARAM)[1].loss)
    zero_value, zero = obj.objective_value(THETA, _problem(0.0), PARAM)
    np.testing.assert_allclose(np.asarray(zero.loss), np.repeat(none, DRAWS), rtol=1e-12)
    assert float(zero_value) == pytest.approx(np.mean(none), rel=1e-12)
    _, drawn = obj.objective_value(THETA, _problem(0.5), PARAM)
    loss = np.asarray(drawn.loss).reshape(2, DRAWS)
    assert np.all(np.asarray(drawn.status) == STABILIZED)  # J, not the penalty, is compared
    assert np.all(np.abs(loss / none[:, None] - 1.0) > 1e-9)  # every draw moves its case's loss
    assert np.all(np.ptp(loss, axis=1) > 0)  # and the draws of one case differ
    _, again = obj.objective_value(THETA, _problem(0.5), PARAM)
    np.testing.assert_array_equal(np.asarray(again.loss), np.asarray(drawn.loss))


@pytest.mark.slow
def test_gradient_with_friction_draws_matches_central_differences():
    problem = _problem(0.5)
    (value, _), grad = obj.value_and_grad(THETA, problem, PARAM)
    h = 1e-5
    for i in range(THETA.size):
        e = np.zeros(THETA.size)
        e[i] = h
        up = float(obj.objective_value(THETA + e, problem, PARAM)[0])
        down = float(obj.objective_value(THETA - e, problem, PARAM)[0])
        assert float(grad[i]) == pytest.approx((up - down) / (2 * h), rel=1e-5, abs=1e-8 * abs(float(value)))
    assert np.all(np.abs(np.asarray(grad)) > 0)


@pytest.mark.slow
def test_noise_seed_and_delay_draws_in_the_sampled_loop():
    """Noise seeds move J; rows with the drawn delay equal the all-delayed run and the others the undelayed
    one, in row order (4 rows of one case, 0.1 s; three compiles)."""
    rig = RigSettings(ts=1e-3, noise_std=2e-3)
    config = fj.SimConfig.fast(t_final=0.1, checkpoint=True, chunk=100, criteria=CRIT, **rig.sim_kwargs())
    spec = RigDrawSpec(draws=4, noise_seeds=True, delay_fraction=0.5)
    draws = draw_rig(spec, rig, 1, seed=0)
    assert draws.delay.any() and not draws.delay.all()  # this seed splits the rows
    assert np.array_equal(draws.delay, draw_rig(spec, rig, 1, seed=0).delay)
    params, z0, dist = expand_cases(_batch(1), paper.IC1[None], np.ones(1), 4)

    def j(seed, delay):
        problem = obj.make_problem(fj.NdoSmc.paper(), params, z0, dist, config, rig=RigDraws(seed=seed, delay=delay))
        return np.asarray(obj.objective_value(THETA, problem, PARAM)[1].J)

    on_time, late = j(draws.seed, np.zeros(4, bool)), j(draws.seed, np.ones(4, bool))
    assert len(set(on_time.tolist())) == 4  # every seed its own noise, so a wrong row order shows
    same = j(np.full(4, 5, np.int64), np.zeros(4, bool))
    assert np.all(same == same[0])
    np.testing.assert_allclose(j(draws.seed, draws.delay), np.where(draws.delay, late, on_time), rtol=1e-12)
    assert np.all(late != on_time)  # the delay matters on every row


def test_config_records_draws_only_when_on_and_build_problem_expands():
    base = TuneConfig(rig=RIG).validate()
    assert not {"rig_draws", "friction_spread", "noise_seeds"} & set(base.as_dict())  # old fingerprints kept
    assert TuneConfig.from_dict({**base.as_dict(), "rig_draws": 0}).fingerprint() == base.fingerprint()
    on = TuneConfig.from_dict({**base.as_dict(), "rig_draws": 2, "friction_spread": 0.2})
    assert on.as_dict()["rig_draws"] == 2 and on.fingerprint() != base.fingerprint()
    assert TuneConfig.from_dict(json.loads(json.dumps(on.as_dict()))) == on
    assert on.replace(friction_spread=0.3).fingerprint() != on.fingerprint()
    assert "delay_fraction" not in on.as_dict()  # runs with draws but no delay draws keep their fingerprints
    small = on.replace(train_cases=3, t_final=1.0, chunk=500)
    train, _ = small.case_sets()
    problem = build_problem(small, train)
    assert problem.cases.z0.shape == (6, 4) and problem.cases.rig.friction.shape == (6, 4)
    np.testing.assert_array_equal(np.asarray(problem.cases.z0[::2]), np.asarray(problem.cases.z0[1::2]))
    np.testing.assert_array_equal(np.asarray(problem.cases.rig.friction),
                                  draw_rig(small.rig_draw_spec(), small.rig, 3, small.train_seed).friction)
    assert build_problem(small, train, rig_draws=False).cases.rig is None


@pytest.mark.parametrize("settings, message", [
    ({"rig_draws": -1}, "--rig-draws (rig_draws) must be an integer >= 0"),
    ({"rig_draws": 2, "friction_spread": 1.5, "friction": list(FRICTION)}, "--friction-spread (friction_spread) must be a number in [0, 1]"),
    ({"friction_spread": 0.2, "friction": list(FRICTION)}, "need --rig-draws >= 1"),
    ({"rig_draws": 2, "friction_spread": 0.2}, "--friction-spread needs rig friction"),
    ({"rig_draws": 2, "noise_seeds": True}, "--noise-seeds needs sensor noise"),
    ({"rig_draws": 2, "noise_seeds": "yes"}, "--noise-seeds (noise_seeds) must be true or false"),
    ({"rig_draws": 2, "delay_fraction": 2.0, "ts": 1e-3}, "--delay-fraction (delay_fraction) must be a number in [0, 1]"),
    ({"rig_draws": 2, "delay_fraction": 0.5}, "--delay-fraction needs sampled-data control"),
    ({"rig_draws": 2, "delay_fraction": 0.5, "ts": 1e-3, "delay": True}, "without --delay")])
def test_bad_draw_settings_name_the_option(settings, message):
    with pytest.raises(ValueError) as e:
        TuneConfig.from_dict(settings)
    assert message in str(e.value)


@pytest.mark.parametrize("extra, message", [(["--rig-draws", "-2"], "--rig-draws must be an integer >= 0"),
                                            (["--rig-draws", "2", "--friction-spread", "2"], "--friction-spread"),
                                            (["--rig-draws", "2", "--noise-seeds"], "--noise-seeds needs")])
def test_tune_cli_bad_draws_are_one_line(tmp_path, capsys, extra, message):
    code = run_cli(["tune", "--out", str(tmp_path / "o"), "--steps", "1", "--train-cases", "1", "--heldout-cases", "1",
                    "--t-final", "0.1", "--no-progress", *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()
