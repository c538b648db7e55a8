"""The searches keep to the step-size rule: candidates whose gains the run's step cannot simulate are rejected."""

import jax
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model.params import PAPER_VARIATION
from furuta_jax.sim.member_steps import batch_limits
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.parametrization import build_controller, to_unconstrained
from furuta_jax.tuning.search import cmaes, multistart
from furuta_jax.tuning.steprule import PROJECT_ROUNDS, REJECTED_LOSS, StepRule, box_corners, rejected_loss, rule_plants, step_rule

jax.config.update("jax_enable_x64", True)


class _Bound(StepRule):
    """The rule on a toy objective: theta is admitted where every entry is >= -1 (its 'limit' is
    dt exp(min theta + 1), so the bound is limit >= dt, as the real rule's)."""

    def __init__(self):
        self.dt, self.seen = 1e-3, 0

    def limits(self, thetas):
        thetas = np.atleast_2d(np.asarray(thetas, dtype=float))
        self.seen += thetas.shape[0]
        return self.dt * np.exp(thetas.min(axis=1) + 1.0)


def test_rejected_loss_ranks_below_every_loss_and_by_distance():
    got = rejected_loss([1e-3, 5e-4, 1e-4, 0.0], 1e-3)
    assert got[0] == REJECTED_LOSS and np.all(np.diff(got) > 0) and np.isfinite(got).all()


def test_projection_moves_a_candidate_onto_the_bound_and_keeps_admitted_ones():
    rule = _Bound()
    x = np.array([[-3.0, 0.5], [0.2, -0.4]])
    moved, beyond, lim = rule.project(x, np.zeros(2))
    assert beyond.tolist() == [True, False]
    np.testing.assert_array_equal(moved[1], x[1])
    assert -1.0 <= moved[0, 0] <= -1.0 + 3.0 / 2 ** PROJECT_ROUNDS and lim[0] >= rule.dt  # on the segment to the anchor
    np.testing.assert_allclose(moved[0] / moved[0, 0], x[0] / x[0, 0])
    stuck, beyond, lim = rule.project(x, np.array([-2.0, 0.0]))  # an anchor beyond the bound: nothing moves
    np.testing.assert_array_equal(stuck, x) and np.testing.assert_array_equal(beyond, [True, False])


def test_cmaes_never_returns_a_point_beyond_the_bound():
    """The toy loss falls without end toward negative theta; unconstrained CMA-ES leaves the admitted
    set, with the rule it ends at its edge (theta -> -1) and counts the candidates it moved back."""
    pytest.importorskip("evosax")
    rule = _Bound()
    res = cmaes(lambda t: np.sum(np.asarray(t), axis=1), np.zeros(3), sigma=0.5, population=8, generations=40,
                seed=0, rule=rule)
    assert np.all(res["theta"] >= -1.0)
    assert res["loss"] < -2.9  # close to the edge's -3
    beyond = sum(h["rejected_rule"] for h in res["history"])
    assert 0 < beyond <= 8 * 41
    free = cmaes(lambda t: np.sum(np.asarray(t), axis=1), np.zeros(3), sigma=0.5, population=8, generations=40, seed=0)
    assert np.any(free["theta"] < -1.0)  # without the rule the same search leaves the set (the test can fail)


def test_multistart_takes_back_a_step_beyond_the_bound():
    import optax

    def value_and_grad(thetas):  # (theta + 3)^2 summed: the minimum at -3 lies beyond the bound
        t = np.asarray(thetas, dtype=float)
        return np.sum((t + 3.0) ** 2, axis=1), np.zeros((t.shape[0], 1), bool), 2.0 * (t + 3.0)

    res = multistart(value_and_grad, np.zeros((2, 2)), optax.sgd(0.3), steps=40, rule=_Bound())
    assert np.all(res["theta"] >= -1.0) and res["loss"] == pytest.approx(8.0, rel=0.05)
    assert any(h["rejected_rule"] for h in res["history"]) and any(h["rejected"] for h in res["history"])


def test_box_corners_are_the_extremes_of_the_case_draws():
    nominal = fj.FurutaParams.paper()
    corners = box_corners(nominal, 1.0)
    assert np.size(corners.m2) == 2 ** len(PAPER_VARIATION)
    for f, v in PAPER_VARIATION.items():
        got = np.unique(np.asarray(getattr(corners, f)) / float(getattr(nominal, f)))
        np.testing.assert_allclose(got, [2.0 - v, v], rtol=1e-12)


@pytest.fixture(scope="module")
def design_run():
    cfg = TuneConfig.from_dict({"tune": ["ndo_smc", "K"], "space": "design", "train_cases": 3, "heldout_cases": 1,
                                "t_final": 1.0, "include_paper_cases": True})
    train, _ = cfg.case_sets()
    param = cfg.parametrization()
    return cfg, param, train, step_rule(cfg, param, cfg.start_controller(), train)


def test_the_rule_admits_the_paper_gains_and_rejects_a_stiff_switching_gain(design_run):
    """A switching gain c2 raised 200x makes the sliding surface's rate too fast for dt = 1e-3 s: the
    rule rejects it, and the simulator's own check refuses that step on the stiffest plant."""
    cfg, param, train, rule = design_run
    theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
    stiff = theta0.copy()
    stiff[param.names.index("c2")] += np.log(200.0)
    ok, limits = rule.admits(np.stack([theta0, stiff]))
    assert ok.tolist() == [True, False] and limits[1] < rule.dt < limits[0]
    plants = rule_plants(cfg, train)
    assert np.size(plants.m2) == len(train) + 32
    ctrl = build_controller(jax.numpy.asarray(stiff), param, cfg.start_controller(), *cfg.start_Q())
    worst = batch_limits(ctrl, plants, cfg.sim_config())["stiffest"]
    plant = jax.tree_util.tree_map(lambda a: np.asarray(a)[worst], plants)
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.simulate(ctrl, plant, np.array([0.1, 0.0, 0.05, 0.0]), cfg.sim_config())


def test_batched_limits_are_each_candidates_own(design_run):
    """The candidates' limits from one vmapped Jacobian program agree with the rule on each controller alone
    (``batch_limits``), a non-finite candidate gets 0, and a batch of 3 pads without changing any."""
    cfg, param, train, rule = design_run
    theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
    thetas = theta0 + 0.3 * np.random.default_rng(3).standard_normal((3, theta0.size))
    thetas[1, param.names.index("c2")] = np.nan
    got = rule.limits(thetas)
    assert got[1] == 0.0
    for i in (0, 2):
        ctrl = build_controller(jax.numpy.asarray(thetas[i]), param, cfg.start_controller(), *cfg.start_Q())
        alone = batch_limits(ctrl, rule.plants, cfg.sim_config())
        assert got[i] == pytest.approx(min(alone["stability"], alone["accuracy"]), rel=1e-12)
    assert rule.limit(thetas[2]) == got[2]
