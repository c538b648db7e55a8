"""The region objective on the map's own runs (``tuning.region.map_problem``, ``map_region``): its hard count is
the count ``furuta-jax map`` reports for the same spec, for a population of gains in one batch; and a swing-up
gains file goes through map and evaluate as is."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.maps import MapSpec
from furuta_jax.rig import RigSettings
from furuta_jax.sim.gains import controller_from_gains
from furuta_jax.sim.simulation import STABILIZED
from furuta_jax.tuning.region import map_problem, map_region, region_margin, replace_fields

from cli_helpers import run_cli

# A tiny map whose edge runs through it: 4 x 6 points at 2 N m, 3 s (the points with |phi2(0)| ~ 1 rad fall).
SPEC = dict(grid=(4, 6), t_final=3.0, rig=RigSettings(u_max=2.0))


@pytest.fixture(scope="module")
def problem():
    return map_problem(MapSpec(**SPEC))


def test_the_objectives_count_is_the_maps_count_for_every_member_of_a_population(problem, tmp_path_factory):
    c1 = np.array([15.0, 3.0])  # the paper's c1 and a weaker one
    pop = replace_fields(problem.controller, {"c1": jnp.asarray(c1)})
    res = jax.jit(lambda p: map_region(problem, p, ("c1",)))(pop)
    crit = problem.controller.status_criteria(problem.config.criteria)
    margin = np.asarray(region_margin(res.status, res.final_z, res.t_event, problem.config.t_final, crit))
    counts = np.sum(np.asarray(res.status) == STABILIZED, axis=1)
    np.testing.assert_array_equal(np.sum(margin == 1.0, axis=1), counts)
    assert np.all(margin.sum(axis=1) >= counts) and np.all((margin >= 0) & (margin <= 1))
    for i, value in enumerate(c1):
        gains = tmp_path_factory.mktemp("g") / "g.json"
        gains.write_text(json.dumps({"controller": "ndo_smc", "c1": float(value)}))
        out = tmp_path_factory.mktemp("m")
        assert run_cli(["map", "--gains", str(gains), "--grid", "4,6", "--t-final", "3", "--u-max", "2", "--out", str(out),
                        "--no-progress"]) == 0
        summary = json.loads((out / "summary.json").read_text())["controllers"]["ndo_smc"]
        assert summary["counts"]["stabilized"] == counts[i]
        assert 0 < counts[i] < summary["n_points"]  # the edge runs through the grid: the count can differ


ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
SWING_FILE = ROOT / "experiments" / "results" / "grow_region_swing_up_umax0.25.json"


def test_the_committed_swing_up_gains_file_builds_its_swing_up():
    data = json.loads(SWING_FILE.read_text())
    ctrl = controller_from_gains(data)
    assert isinstance(ctrl, fj.SwingUp)
    for key in ("k_energy", "a_max", "e_target", "catch_angle", "release_angle"):
        assert float(getattr(ctrl, key)) == data[key]


@pytest.mark.slow  # two CLI runs: compile a swing-up simulation each
def test_a_swing_up_gains_file_round_trips_through_map_and_evaluate(tmp_path):
    gains = {"controller": "swing_up", "k_energy": 12.0, "catch_angle": 0.25, "release_angle": 0.9, "e_target": 0.01}
    path = tmp_path / "g.json"
    path.write_text(json.dumps(gains))
    out = tmp_path / "m"
    assert run_cli(["map", "--gains", str(path), "--grid", "2", "--t-final", "0.3", "--u-max", "0.25", "--out", str(out),
                    "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["gains"] == gains and summary["controllers"]["swing_up"]["n_points"] == 4
    ev = tmp_path / "e.json"
    assert run_cli(["evaluate", "--gains", str(path), "--ic", "0,0,0.1,0", "--t-final", "0.3", "--u-max", "0.25",
                    "--out", str(ev), "--no-progress"]) == 0
    resolved = json.loads(ev.read_text())["resolved"]["gains"]
    assert {k: resolved[k] for k in gains} == gains
    # the resolved gains are a gains file again: the same map
    again = tmp_path / "again.json"
    again.write_text(json.dumps(resolved))
    assert run_cli(["map", "--gains", str(again), "--grid", "2", "--t-final", "0.3", "--u-max", "0.25",
                    "--out", str(tmp_path / "m2"), "--no-progress"]) == 0
    second = json.loads((tmp_path / "m2" / "summary.json").read_text())["controllers"]["swing_up"]["counts"]
    assert second == summary["controllers"]["swing_up"]["counts"]


def test_a_swing_up_maps_balanced_pendulum_is_tested_wrapped():
    """A swing-up run may end upright at phi2 = 2 pi: the map's 'balanced' counts it (its status rules wrap phi2)."""
    import math

    from furuta_jax import maps

    spec = MapSpec(grid=(2, 2), controller="swing_up").validate()
    final = np.zeros((1, 4, 4))
    final[0, :, 2] = [0.0, 2 * math.pi + 0.01, math.pi, -2 * math.pi]
    r = maps.MapResult("swing_up", spec, spec.initial_conditions(), np.zeros((1, 4), np.int8), np.ones((1, 4, 2)), final,
                       np.full((1, 4), np.nan), np.ones((1, 5)), 1.0, 4, 1.0, 1)
    np.testing.assert_array_equal(r.balanced[0], [True, True, False, True])
