"""The budgeted tuning experiments (``experiments/tune_*.py --u-max 2``): settings helper, the committed
``*_umax2_tuned.json`` files' configs, and ``furuta-jax evaluate --u-max 2`` reproducing their numbers."""

import json
import sys
from pathlib import Path

import pytest

from cli_helpers import run_cli
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.experiment import BUDGET_EFFORT, COMMON, budget_overrides, experiment_settings, variant_name

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
EXPERIMENTS = ("tune_fixed_K", "tune_joint_K", "tune_lqr_weights")
BUDGETED = [RESULTS / f"{name}_umax2_tuned.json" for name in EXPERIMENTS]


def _module(name):
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        return __import__(name)
    finally:
        sys.path.pop(0)


def _settings(name):
    return _module(name).SETTINGS


def test_variant_names_and_budget_overrides():
    assert variant_name("tune_fixed_K", None) == "tune_fixed_K"
    assert variant_name("tune_fixed_K", 2.0) == "tune_fixed_K_umax2"
    assert variant_name("tune_fixed_K", 0.5) == "tune_fixed_K_umax0p5"
    s = budget_overrides(experiment_settings(K="lqr"), 2.0, None)
    assert s["u_max"] == 2.0 and s["weights"]["effort"] == BUDGET_EFFORT and s["K"] == "lqr"
    assert budget_overrides(COMMON, None, None) == COMMON  # no budget: the settings as they were
    assert budget_overrides(COMMON, 2.0, 0.0)["weights"]["effort"] == 0.0
    cfg = TuneConfig.from_dict(s)
    assert cfg.rig.u_max == 2.0 and cfg.sim_config().actuator.u_max == 2.0 and cfg.weights["effort"] == BUDGET_EFFORT


def test_budget_settings_apply_only_with_a_torque_limit():
    """An experiment's own settings at the limit (its cases, search) replace the common ones with --u-max only."""
    own = {"hard_train_cases": 3, "search": "cmaes", "u_max": 9.0}
    assert budget_overrides(COMMON, None, None, own) == COMMON
    s = budget_overrides(COMMON, 2.0, None, own)
    assert s["hard_train_cases"] == 3 and s["search"] == "cmaes" and s["u_max"] == 2.0  # the flag's limit wins
    assert COMMON["hard_train_cases"] != 3 and "search" not in COMMON
    assert s["weights"]["effort"] == BUDGET_EFFORT
    own = {**own, "weights": {"effort": 0.1}}  # an experiment's own effort weight at the limit, unless --effort
    assert budget_overrides(COMMON, 2.0, None, own)["weights"]["effort"] == 0.1
    assert budget_overrides(COMMON, 2.0, 0.5, own)["weights"]["effort"] == 0.5


def test_global_experiment_trains_on_cases_the_paper_gains_hold_at_two_newton_metres():
    """The budgeted global run's hard group is the edge of what 2 N m holds, not the corner no gains recover."""
    settings = budget_overrides(_settings("tune_global"), 2.0, None, _module("tune_global").BUDGET)
    cfg = TuneConfig.from_stored(settings)
    hard = cfg.case_spec("hard_cases")
    assert hard.phi2_max < 1.0 and hard.phi1_min == 0.0 and cfg.hard_train_cases >= 8
    assert cfg.heldout_cases + cfg.hard_heldout_cases >= 40
    unlimited = TuneConfig.from_stored(_settings("tune_global")).case_spec("hard_cases")
    assert unlimited.phi2_min >= 0.95  # the run without a limit keeps its cases around IC-(2)


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_unlimited_experiments_keep_their_committed_configs(name):
    """Factoring the settings into tuning.experiment changed no setting of the committed runs."""
    committed = json.loads((RESULTS / f"{name}_tuned.json").read_text())["config"]
    committed.pop("command", None)
    cfg, then = TuneConfig.from_stored(_settings(name)), TuneConfig.from_stored(committed)  # adam runs
    # The checkpoint chunk only sets how the gradient is computed (default 1000 then, 100 now).
    assert {**cfg.as_dict(), "chunk": None} == {**then.as_dict(), "chunk": None}
    assert cfg.fingerprint() == then.fingerprint()


def test_budgeted_results_are_committed_with_their_budget_in_the_config():
    for path in BUDGETED:  # a missing file fails here
        tuned = json.loads(path.read_text())
        config = dict(tuned["config"])
        assert config.pop("command").endswith("--u-max 2")
        cfg = TuneConfig.from_stored(config)  # round trip: config.json / tuned.json -> the same run
        assert cfg.search == "adam" and cfg.space == "gains"  # made before the settings
        assert cfg.as_dict() == {**config, "search": "adam", "space": "gains"}
        name = path.name[: -len("_umax2_tuned.json")]
        assert cfg.fingerprint() == TuneConfig.from_stored(budget_overrides(_settings(name), 2.0, None)).fingerprint()
        assert cfg.rig.u_max == 2.0 and cfg.weights["effort"] > 0
        for who, rec in tuned["heldout"]["per_case"].items():  # the budget held in the evaluation too
            assert max(r["max_abs_u"] for r in rec) <= 2.0 + 1e-9, who
        summary = tuned["heldout"]["summary"]
        assert {"paper", "tuned"} <= set(summary) and ("K_LQR" in summary or "start" in summary)


@pytest.mark.slow
def test_evaluate_with_u_max_reproduces_a_budgeted_result(tmp_path, capsys):
    path = RESULTS / "tune_fixed_K_umax2_tuned.json"
    tuned = json.loads(path.read_text())
    cfg = tuned["config"]
    pick = [0, 1, len(tuned["heldout"]["cases"]) - 1]  # two broad cases and a hard one
    (tmp_path / "cases.json").write_text(json.dumps([tuned["heldout"]["cases"][i] for i in pick]))
    out = tmp_path / "res.json"
    code = run_cli(["evaluate", "--gains", str(path), "--cases", str(tmp_path / "cases.json"), "--u-max", "2",
                    "--solver", cfg["solver"], "--dt", str(cfg["dt"]), "--t-final", str(cfg["t_final"]),
                    "--out", str(out), "--no-progress"])
    assert code == 0, capsys.readouterr().err
    got = json.loads(out.read_text())["results"]
    for i, r in zip(pick, got):
        want = tuned["heldout"]["per_case"]["tuned"][i]
        assert r["status"] == want["status"]
        assert r["phi1"]["ITSE"] == pytest.approx(want["itse_phi1"], rel=1e-9)
        assert r["max_abs_u"] == pytest.approx(want["max_abs_u"], rel=1e-9) and r["max_abs_u"] <= 2.0 + 1e-12


def test_committed_global_budget_result_keeps_every_case_the_paper_gains_hold():
    """The committed 2 N m global result is the run of the experiment's settings and keeps its claim:
    no held-out case lost that the paper's gains stabilize there, the torque within 2 N m."""
    tuned = json.loads((RESULTS / "tune_global_umax2_tuned.json").read_text())
    config = dict(tuned["config"])
    assert config.pop("command") == "python -m experiments.tune_global --u-max 2"
    want = budget_overrides(_settings("tune_global"), 2.0, None, _module("tune_global").BUDGET)
    assert TuneConfig.from_stored(config).fingerprint() == TuneConfig.from_stored(want).fingerprint()
    per_case = tuned["heldout"]["per_case"]
    assert len(per_case["tuned"]) >= 40
    lost = [i for i, (p, t) in enumerate(zip(per_case["paper"], per_case["tuned"]))
            if p["status"] == "stabilized" and t["status"] != "stabilized"]
    assert lost == [] and tuned["heldout"]["summary"]["tuned"]["lost_vs_paper"] == []
    assert max(r["max_abs_u"] for r in per_case["tuned"]) <= 2.0 + 1e-9


def test_committed_frontier_of_the_global_budget_result_backs_its_claim():
    """``tune_global_umax2_frontier.json`` (``experiments/tune_umax2_frontier.py``) starts from the committed
    2 N m gains and says what binds them: every point it evaluates below 0.10 of the paper's held-out ITSE
    loses a training case the paper's gains stabilize, and none that keeps them all reaches 0.10."""
    tuned = json.loads((RESULTS / "tune_global_umax2_tuned.json").read_text())
    doc = json.loads((RESULTS / "tune_global_umax2_frontier.json").read_text())
    assert doc["dt"] <= tuned["config"]["dt"] and doc["u_max"] == tuned["config"]["u_max"]
    assert doc["paper_stabilized"]["train"] == doc["cases"]["train"] == len(tuned["train"]["cases"])
    start = doc["points"][0]
    assert start["offset"] == {} and start["change"] == {} and start["train"]["lost"] == []
    for name, value in tuned["history"]["best_values"].items():  # the design coordinates' round trip
        assert start["gains"][name] == pytest.approx(value, rel=1e-9)
    per_case = tuned["heldout"]["per_case"]
    both = [p["status"] == t["status"] == "stabilized" for p, t in zip(per_case["paper"], per_case["tuned"])]
    ratio = (sum(t["itse_phi1"] + t["itse_phi2"] for t, b in zip(per_case["tuned"], both) if b)
             / sum(p["itse_phi1"] + p["itse_phi2"] for p, b in zip(per_case["paper"], both) if b))
    assert start["seed1"]["common"] == sum(both)
    assert start["seed1"]["ratio"] == pytest.approx(ratio, rel=1e-4)  # run's dt against half of it: Lawson RK4's error
    run = [p for p in doc["points"] if "skipped" not in p]
    assert len(run) >= 10
    for p in run:
        below = min(p["seed1"]["ratio"], p["seed2"]["ratio"]) < 0.10
        assert not below or p["train"]["lost"], p["label"]
        assert p["seed1"]["max_abs_u"] <= doc["u_max"] + 1e-9 and p["seed2"]["max_abs_u"] <= doc["u_max"] + 1e-9
    assert any(p["train"]["lost"] and not p["seed1"]["lost"] and not p["seed2"]["lost"] and p["seed1"]["ratio"] < 0.10
               for p in run)  # the binding case is a training case: held-out draws lose nothing there
    without = doc["without"]
    if without is not None:  # the search without the binding case: lower ITSE, but held-out cases the paper's gains hold lost
        last = doc["points"][-1]
        assert last["label"].endswith(f"training case {without['case']}") and without["best_loss"] < without["start_loss"]
        assert last["train"]["lost"] == [without["case"]] and (last["seed1"]["lost"] or last["seed2"]["lost"])
