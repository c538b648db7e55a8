"""Design coordinates, trust region, stopping rule, the batched searches and the torque-budget classification."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.budget import least_torque
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.design import observer_design, observer_from_design, sliding_poles, surface_design, surface_from_design
from furuta_jax.tuning.parametrization import Parametrization, build_controller, from_unconstrained, to_unconstrained
from furuta_jax.tuning.search import batched, cmaes, multistart, spread_starts
from furuta_jax.tuning.stopping import TRUST_MIN, stop_reason, trust_update

ROOT = Path(__file__).resolve().parent.parent
A, B = np.asarray(fj.NdoSmc.paper().A), np.asarray(fj.NdoSmc.paper().B)


# ----------------------------------------------------------------------------- design coordinates


def test_lqr_weights_give_scipy_lqr_gain():
    """K of the tuned LQR weights is the optimal gain of scipy's Riccati solution (K = R^-1 B^T P, u = -K z)."""
    scipy_linalg = pytest.importorskip("scipy.linalg")
    q, r = np.array([0.3, 0.02, 0.5, 0.01]), 2.5
    param = Parametrization.create(["q1", "q2", "q3", "q4", "r"])
    theta = to_unconstrained({"q1": q[0], "q2": q[1], "q3": q[2], "q4": q[3], "r": r}, param)
    ctrl = build_controller(theta, param, fj.NdoSmc.paper(), paper.Q, paper.R)
    P = scipy_linalg.solve_continuous_are(A, B[:, None], np.diag(q), np.array([[r]]))
    K_ref = (B[None, :] @ P / r).ravel()
    K = np.asarray(ctrl.K)
    np.testing.assert_allclose(np.abs(K), np.abs(K_ref), rtol=1e-8)


@pytest.mark.parametrize("assignment", ["as_printed", "swapped"])
def test_observer_design_places_the_poles(assignment):
    """p from (log omega, log zeta) has the error poles of s^2 + 2 zeta omega s + omega^2 per channel."""
    omega, zeta = [30.0, 7.0], [0.4, 2.5]
    t = jnp.log(jnp.array([omega[0], zeta[0], omega[1], zeta[1]]))
    p = np.asarray(observer_from_design(t, assignment))
    poles = fj.controllers.observer.observer_poles(p, assignment)
    for ch in range(2):
        want = np.roots([1.0, 2 * zeta[ch] * omega[ch], omega[ch] ** 2])
        np.testing.assert_allclose(np.sort_complex(poles[2 * ch:2 * ch + 2]), np.sort_complex(want), rtol=1e-10)
    np.testing.assert_allclose(observer_design(p, assignment), np.asarray(t), atol=1e-12)


def test_sliding_surface_has_the_chosen_poles():
    """Ackermann's surface: the sliding motion (I - B K / (K B)) A has the chosen poles and a zero (checked by eig)."""
    a, omega, zeta, kb = 5.0, 2.0, 0.6, 3.0
    K = np.asarray(surface_from_design(jnp.log(jnp.array([kb, a, omega, zeta])), A, B, -1.0))
    assert float(K @ B) == pytest.approx(-kb, rel=1e-10)
    eig = np.linalg.eigvals((np.eye(4) - np.outer(B, K) / (K @ B)) @ A)
    want = np.concatenate([[0.0, -a], np.roots([1.0, 2 * zeta * omega, omega ** 2])])
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(want), atol=1e-8)
    np.testing.assert_allclose(np.sort_complex(sliding_poles(K, A, B)), np.sort_complex(want[1:]), atol=1e-8)
    t, sign = surface_design(K, A, B)
    np.testing.assert_allclose(t, np.log([kb, a, omega, zeta]), atol=1e-9)
    assert sign == -1.0


def test_design_space_round_trip_holds_the_qube_gains():
    """The paper's gains and the QUBE-Servo 2 result (K3/K1 = 6.8) are points of the design space (round trip)."""
    cfg = TuneConfig.from_dict({"tune": ["ndo_smc", "K"], "space": "design"})
    param = cfg.parametrization()
    qube = json.loads((ROOT / "experiments" / "results" / "qube_servo2_tuned.json").read_text())
    start = cfg.start_values()
    qube_values = {**start, **{f"p{i + 1}": qube[f"p{i + 1}"] for i in range(4)},
                   **{k: qube[k] for k in ("c1", "c2", "gamma")}, **{f"K{i + 1}": qube["K"][i] for i in range(4)}}
    assert qube["K"][2] / qube["K"][0] == pytest.approx(6.76, abs=0.01)
    for values in (start, qube_values):
        back = from_unconstrained(to_unconstrained(values, param), param)
        for k, v in back.items():
            assert float(v) == pytest.approx(values[k], rel=1e-9)


def test_design_space_refuses_an_unstable_surface_and_keeps_partial_blocks_in_gain_coordinates():
    with pytest.raises(ValueError, match="unstable sliding motion"):
        surface_design([1.0, 0.1, 0.1, 0.1], A, B)
    values = TuneConfig().start_values()
    for names in (["p1", "p2", "c1"], ["K1", "K3", "gamma"]):  # no poles of their own: the gains' coordinates
        design = Parametrization.create(names, K_start=paper.K, space="design", A=A, B=B)
        gains = Parametrization.create(names, K_start=paper.K, space="gains")
        np.testing.assert_array_equal(to_unconstrained(values, design), to_unconstrained(values, gains))
    full = Parametrization.create(["p", "c1"], K_start=paper.K, space="design", A=A, B=B)
    assert not np.allclose(to_unconstrained(values, full), to_unconstrained(values, Parametrization.create(["p", "c1"])))


# ----------------------------------------------------------------------------- trust region and stopping rule


def test_trust_region_floors_then_restarts_and_grows_back():
    trust, restarts = 1.0, []
    for _ in range(8):
        trust, restart = trust_update(trust, True)
        restarts.append(restart)
        assert trust >= TRUST_MIN
    assert restarts.index(True) == int(np.log2(1 / TRUST_MIN))  # halvings down to the floor, then a restart
    trust, _ = trust_update(0.25, False)
    assert trust == 0.5
    arr, rs = trust_update(np.array([TRUST_MIN, 0.5]), np.array([True, False]))
    np.testing.assert_array_equal(arr, [1.0, 1.0])
    np.testing.assert_array_equal(rs, [True, False])


@pytest.mark.parametrize("best, kw, want", [
    ([5.0, 4.0, 4.0, 4.0, 4.0], {"patience": 3}, "stalled"),
    ([5.0, 4.0, 3.999, 3.998], {"tol": 1e-2, "window": 2}, "converged"),
    ([5.0, 4.0, 3.0], {"tol": 1e-2, "window": 2}, None),
    ([5.0, 4.0, 3.0], {"max_rollouts": 30, "rollouts": 30}, "budget"),
    ([5.0, 4.0, 3.0], {"max_seconds": 1.0, "seconds": 2.0}, "budget"),
])
def test_stop_rule_fires_for_each_reason(best, kw, want):
    assert stop_reason(best, steps_done=len(best) - 1, max_steps=100, **kw) == want
    assert stop_reason(best, steps_done=100, max_steps=100) == "budget"


# ----------------------------------------------------------------------------- searches on known functions


def _quadratic(centre, fail_at=None):
    """A batched value_and_grad of sum (theta - centre)^2 with a fake case that fails where theta[0] > fail_at
    (and then costs 10 more, as a failure penalty would)."""
    centre = jnp.asarray(centre)

    @jax.jit
    def vg(thetas):
        return jax.vmap(jax.value_and_grad(lambda t: jnp.sum((t - centre) ** 2)))(thetas)

    def value_and_grad(thetas):
        loss, grad = vg(jnp.asarray(thetas))
        failed = np.zeros((len(loss), 1), bool) if fail_at is None else (np.asarray(thetas)[:, :1] > fail_at)
        return np.asarray(loss) + 10.0 * failed[:, 0], failed, np.asarray(grad)

    return value_and_grad


def test_multistart_batch_equals_single_runs():
    import optax

    vg = _quadratic([1.0, -2.0])
    starts = spread_starts([0.0, 0.0], 1.0, 3, seed=4)
    together = multistart(vg, starts, optax.adam(0.1), steps=15)
    singles = [multistart(vg, s[None], optax.adam(0.1), steps=15) for s in starts]
    assert together["loss"] == pytest.approx(min(s["loss"] for s in singles), rel=1e-12)
    best = min(singles, key=lambda s: s["loss"])
    np.testing.assert_allclose(together["theta"], best["theta"], rtol=1e-12)


def test_trust_region_recovers_after_a_forced_rejection():
    """A step into the region where a case fails is taken back; the trust grows back after accepted steps
    and the run keeps improving along the free direction (never stuck at a zero step)."""
    import optax

    vg = _quadratic([1.0, 3.0], fail_at=0.5)
    res = multistart(vg, np.array([[0.0, 0.0]]), optax.sgd(0.4), steps=60)
    hist = res["history"]
    first = next(i for i, h in enumerate(hist) if h["rejected"])
    assert any(h["trust"] == 1.0 for h in hist[first + 1:])  # grown back
    assert min(h["trust"] for h in hist) >= TRUST_MIN
    assert res["loss"] < 0.5 * hist[first]["best_loss"]  # still improving after the rejection
    assert res["theta"][0] <= 0.5  # never accepted a point where the case fails


def test_cmaes_improves_rosenbrock():
    pytest.importorskip("evosax")

    def rosen(thetas):
        x = np.asarray(thetas)
        return np.sum(100 * (x[:, 1:] - x[:, :-1] ** 2) ** 2 + (1 - x[:, :-1]) ** 2, axis=1)

    start = np.array([-1.2, 1.0, -0.5])
    res = cmaes(rosen, start, sigma=0.5, population=12, generations=150, seed=0)
    assert res["loss"] < 1e-3 * rosen(start[None])[0]
    np.testing.assert_allclose(res["theta"], 1.0, atol=0.1)
    assert res["history"][-1]["stopped"] == "budget"


def test_cmaes_then_adam_spends_the_whole_rollout_budget():
    """cmaes+adam: CMA-ES stops at its share of the rollout budget, the polishing counts on from there
    to the whole budget (not to the remainder counted twice), one start's rows a step."""
    pytest.importorskip("evosax")
    from furuta_jax.tuning.search import CMA_SHARE, run_search

    rows, population, budget = 3, 4, 600
    vg = _quadratic([1.0, -2.0])
    cfg = TuneConfig.from_dict({"search": "cmaes+adam", "starts": population, "sigma": 0.3, "steps": 500,
                                "max_rollouts": budget})
    res = run_search(cfg, lambda t: vg(t)[0], vg, np.zeros(2), rows)
    cma = [h for h in res["history"] if h.get("phase") != "adam"]
    polish = [h for h in res["history"] if h.get("phase") == "adam"]
    per_gen = population * rows
    assert cma[-1]["rollouts"] == -(-int(CMA_SHARE * budget) // per_gen) * per_gen  # first generation at the share
    assert [b["rollouts"] - a["rollouts"] for a, b in zip(polish, polish[1:])] == [rows] * (len(polish) - 1)
    assert polish[-1]["rollouts"] == budget and res["stopped"] == "budget"
    assert len(polish) == (budget - cma[-1]["rollouts"]) // rows


# ----------------------------------------------------------------------------- the real objective


@pytest.fixture(scope="module")
def tiny_problem():
    cfg = TuneConfig.from_dict({"tune": ["switching"], "train_cases": 2, "heldout_cases": 1, "t_final": 0.5,
                                "include_paper_cases": False, "cases": {"phi1_max": 0.3, "phi2_max": 0.2, "rate_max": 0.1}})
    from furuta_jax.tuning.loop import build_problem

    train, _ = cfg.case_sets()
    return cfg, cfg.parametrization(), build_problem(cfg, train)


@pytest.mark.slow
def test_multistart_on_the_objective_is_one_compiled_program(tiny_problem):
    """S starts share one trace (a vmap axis) over every step; each start's loss is the single objective's."""
    import optax

    cfg, param, problem = tiny_problem
    value, value_and_grad = batched(problem, param)
    starts = spread_starts(np.asarray(to_unconstrained(cfg.start_values(), param)), 0.3, 3, seed=1)
    before = obj.TRACES["batch_value_and_grad/reverse"]
    res = multistart(value_and_grad, starts, optax.adam(0.05), steps=3)
    assert obj.TRACES["batch_value_and_grad/reverse"] - before == 1
    assert len(res["history"]) == 4
    single = [float(obj.objective_value(s, problem, param)[0]) for s in starts]
    np.testing.assert_allclose(value(starts), single, rtol=1e-10)


@pytest.mark.slow
def test_least_torque_matches_a_direct_bisection():
    """The batched bisection's limit stabilizes when simulated alone and agrees with a plain bisection
    on single simulations."""
    plant = fj.FurutaParams.paper()
    config = fj.SimConfig.fast(t_final=10.0)  # the paper's slow arm settles within ~8 s
    z0 = np.array([[0.0, 0.0, 0.35, 0.0], [0.0, 0.0, 0.2, 0.5]])
    params = fj.FurutaParams(**{f: np.full(2, getattr(plant, f)) for f in ("m2", "l1", "l2", "J1", "J2", "g")})
    ctrl = fj.NdoSmc.paper()
    got = least_torque(ctrl, params, z0, np.zeros(2), config, lo=0.05, hi=20.0, rounds=3, k=8)
    run = jax.jit(lambda u, z: fj.rollout(ctrl, plant, z, dataclasses.replace(
        config, actuator=dataclasses.replace(config.actuator, u_max=u)), disturbance_scale=0.0).status)
    for i in range(2):
        lo, hi = 0.05, 20.0
        assert int(run(hi, z0[i])) == fj.status.STABILIZED
        for _ in range(30):
            mid = np.sqrt(lo * hi)
            lo, hi = (lo, mid) if int(run(mid, z0[i])) == fj.status.STABILIZED else (mid, hi)
        width = (20.0 / 0.05) ** (1 / 7 ** 3)  # the batched bracket after 3 rounds of 8 limits
        assert int(run(got[i], z0[i])) == fj.status.STABILIZED  # the limit found stabilizes, simulated alone
        # near the threshold stabilization need not be monotone in u_max (a limit 3 % lower may stabilize
        # again, and a marginal catch may differ between the batched and the single program), so the two
        # bisections agree to a few brackets of relative width ``width - 1``, not to one
        assert got[i] == pytest.approx(hi, rel=3 * (width - 1))


def test_report_names_the_cases_no_candidate_recovers():
    from furuta_jax.tuning.report import search_markdown

    record = {"search": "multistart", "stopped": "stalled", "rollouts": 96,
              "budget": {"u_max": 2.0, "candidates": 9, "recoverable": [0, 2],
                         "not_recoverable": [{"case": 1, "needs_u_max": 3.25, "swing_up_recovers": True},
                                             {"case": 3, "needs_u_max": None, "swing_up_recovers": None}]}}
    text = search_markdown(record)
    assert "stopped: stalled" in text and "| 1 | 3.25 | yes |" in text and "| 3 | > 50 | not run |" in text
    assert search_markdown(None) == ""
