"""Results flow between commands: every gains file the project writes is read by evaluate, map and animate."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from cli_helpers import GAINS, run_cli
from furuta_jax.controllers import NdoSmc
from furuta_jax.model import paper
from furuta_jax.rig.presets import make_controller
from furuta_jax.sim.gains import controller_from_gains, gains_from_file, resolved_gains

ROOT = Path(__file__).resolve().parents[1]
TUNED = sorted((ROOT / "experiments" / "results").glob("*tuned*.json"))


def _leaves_equal(a, b) -> bool:
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    same_tree = jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    return same_tree and all(np.array_equal(np.asarray(x), np.asarray(y)) for x, y in zip(la, lb))


def test_the_committed_tuning_results_exist():
    assert len(TUNED) >= 5


@pytest.mark.parametrize("path", TUNED, ids=lambda p: p.stem)
@pytest.mark.parametrize("preset", [None, "qube_servo2"])
def test_every_committed_tuning_result_builds_its_tuned_controller(path, preset):
    data = json.loads(path.read_text())
    ctrl = controller_from_gains(data, preset=preset)
    assert isinstance(ctrl, NdoSmc)
    np.testing.assert_array_equal(np.asarray(ctrl.p), [data[f"p{i}"] for i in range(1, 5)])
    assert float(ctrl.c1) == data["c1"] and float(ctrl.gamma) == data["gamma"]
    if "K" in data:
        np.testing.assert_array_equal(np.asarray(ctrl.K), data["K"])
    assert float(ctrl.Omega) == data["config"]["Omega"]
    assert ctrl.assignment == data["config"]["assignment"]


@pytest.mark.parametrize("name", ["ndo_smc", "swing_up", "lqr", "coupled_smc"])
def test_resolved_gains_build_the_same_controller_again(name):
    data = dict(json.loads(TUNED[0].read_text()), controller=name) if name in ("ndo_smc", "swing_up") else {"controller": name}
    ctrl = controller_from_gains(data)
    resolved = resolved_gains(name, ctrl)
    json.dumps(resolved, allow_nan=False)  # a JSON file, as evaluate writes it
    assert _leaves_equal(ctrl, controller_from_gains(resolved))


@pytest.mark.parametrize("name", ["ndo_smc", "swing_up", "lqr", "coupled_smc"])
def test_a_preset_fills_the_gains_a_file_does_not_give(name):
    assert _leaves_equal(controller_from_gains({"controller": name}, preset="qube_servo2"),
                         make_controller(name, "qube_servo2"))


def test_gains_not_given_take_the_paper_design():
    ctrl = controller_from_gains({"c1": 20.0})
    assert float(ctrl.c1) == 20.0
    np.testing.assert_array_equal(np.asarray(ctrl.p), paper.P_GAINS)
    assert float(ctrl.c2) == paper.C2


def test_a_misspelt_key_is_still_an_error():
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['c3'\]"):
        controller_from_gains(dict(GAINS, c3=1.0))
    assert gains_from_file(dict(GAINS, history=[], config={"tune": ["c1"]}, c3=1.0)) == GAINS  # a tuner's record


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    """An evaluate run of a committed tuning result on two --ic cases (no CASES file)."""
    out = tmp_path_factory.mktemp("flow") / "out.json"
    code = run_cli(["evaluate", "--gains", str(TUNED[0]), "--ic", "IC1", "--ic", "0,0,0.8,0", "--t-final", "0.2",
                    "--out", str(out), "--no-progress"])
    assert code == 0
    return out


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_evaluate_takes_ic_cases_and_writes_what_it_ran(evaluated, capsys):
    doc = json.loads(evaluated.read_text())
    assert len(doc["results"]) == 2
    assert doc["inputs"]["cases"][0]["ic"] == list(paper.IC1)
    resolved = doc["resolved"]
    assert resolved["controller"] == "ndo_smc"
    assert resolved["gains"]["p1"] == json.loads(TUNED[0].read_text())["p1"]
    assert set(resolved["nominal_plant"]) >= {"m2", "l1", "l2", "J1", "J2"}


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_evaluate_prints_a_table_per_case(tmp_path, capsys):
    code = run_cli(["evaluate", "--ic", "IC1", "--t-final", "0.2", "--out", str(tmp_path / "o.json"), "--no-progress"])
    assert code == 0
    out = capsys.readouterr().out.splitlines()
    assert "status" in out[0] and "t_event (s)" in out[0] and "max |u| (N m)" in out[0]
    record = json.loads((tmp_path / "o.json").read_text())["results"][0]
    assert out[1].split()[1] == record["status"]


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_an_evaluate_output_is_a_gains_file(evaluated, tmp_path):
    again = tmp_path / "again.json"
    code = run_cli(["evaluate", "--gains", str(evaluated), "--ic", "IC1", "--ic", "0,0,0.8,0", "--t-final", "0.2",
                    "--out", str(again), "--no-progress"])
    assert code == 0
    assert json.loads(again.read_text())["results"] == json.loads(evaluated.read_text())["results"]


def test_evaluate_wants_cases_or_ic(tmp_path, capsys):
    assert run_cli(["evaluate", "--out", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--ic" in err[0]


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_map_takes_a_tuning_result(tmp_path):
    out = tmp_path / "m"
    code = run_cli(["map", "--gains", str(TUNED[0]), "--ic", "IC1", "--ic", "0,0,0.3,0", "--t-final", "0.2",
                    "--out", str(out), "--no-progress"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert "ndo_smc" in json.dumps(summary)


def test_map_refuses_a_controller_that_differs_from_the_gains_file(tmp_path, capsys):
    code = run_cli(["map", "--gains", str(TUNED[0]), "--controller", "lqr", "--ic", "IC1", "--out", str(tmp_path / "m")])
    assert code == 2
    assert "--controller lqr differs" in capsys.readouterr().err


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_map_takes_the_swing_up_with_its_status_rules(tmp_path):
    out = tmp_path / "m"
    code = run_cli(["map", "--controller", "swing_up", "--ic", "0,0,3.14159,0", "--t-final", "0.2", "--out", str(out),
                    "--no-progress"])
    assert code == 0
    counts = json.loads((out / "summary.json").read_text())["controllers"]["swing_up"]["counts"]
    # from hanging a swing-up run is not "diverged" at once: its rules test phi2 wrapped, with no bound on it
    assert counts["diverged"] == 0 and counts["unsettled"] == 1
    criteria = json.loads((out / "summary.json").read_text())["config"]["status_criteria"]
    assert criteria["wrap_phi2"] == 1.0


STIFF = ROOT / "experiments" / "results" / "tune_global_umax2_tuned.json"  # gains tuned at dt = 2.5e-4 s: too stiff for 1e-3 s


def test_without_dt_a_stiff_gains_file_gets_the_rules_shorter_step_and_other_files_keep_the_default():
    from furuta_jax.cli.checks import rule_step, sim_config
    from furuta_jax.model.params import PAPER_VARIATION, FurutaParams
    from furuta_jax.sim.step_checks import check_step

    plant = FurutaParams.paper().scaled(PAPER_VARIATION)  # the plant of evaluate --ic
    config = sim_config(t_final=1.0, dt=1e-3, solver="lawson_rk4")
    stiff = controller_from_gains(gains_from_file(json.loads(STIFF.read_text())), plant)
    with pytest.raises(ValueError, match="step-size rule"):
        check_step(stiff, plant, config)
    dt = rule_step([stiff], config, plant)
    assert dt is not None and dt < 1e-3
    check_step(stiff, plant, sim_config(t_final=1.0, dt=dt, solver="lawson_rk4"))  # the step it picks passes
    assert rule_step([NdoSmc.paper()], config, plant) is None


@pytest.mark.slow  # a CLI run: compiles a simulation
def test_evaluate_runs_a_stiff_gains_file_as_is_at_the_step_it_records(tmp_path):
    auto, given = tmp_path / "auto.json", tmp_path / "given.json"
    assert run_cli(["evaluate", "--gains", str(STIFF), "--ic", "IC1", "--t-final", "0.2", "--out", str(auto),
                    "--no-progress"]) == 0
    dt = json.loads(auto.read_text())["config"]["dt"]
    assert dt < 1e-3
    assert run_cli(["evaluate", "--gains", str(STIFF), "--ic", "IC1", "--t-final", "0.2", "--dt", repr(dt),
                    "--out", str(given), "--no-progress"]) == 0
    assert json.loads(auto.read_text())["results"] == json.loads(given.read_text())["results"]
