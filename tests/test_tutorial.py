"""docs/tutorial.py runs end to end with short horizons and produces what its text claims."""

import csv
import json
import runpy
from pathlib import Path

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import maps

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial.py"

pytestmark = pytest.mark.slow  # every test reads the one run of the whole tutorial


CALLS = []


def _recording(animate):
    """The real ``animate``, recording the arguments of each call."""
    def spy(results, path, **kw):
        CALLS.append({"results": dict(results), **kw})
        return animate(results, path, **kw)

    return spy


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("tutorial") / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("FURUTA_TUTORIAL_FAST", "1")
        mp.setenv("FURUTA_TUTORIAL_OUT", str(out))
        mp.chdir(out.parent)
        import furuta_jax.output.animation as animation

        mp.setattr(animation, "animate", _recording(animation.animate))
        try:
            ns = runpy.run_path(str(TUTORIAL), run_name="__main__")
        finally:
            if "saturated_lqr" in fj.controller_names():  # leave the registry as the other tests expect it
                fj.unregister_controller("saturated_lqr")
    return ns, out


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_tutorial_reproduces_ic1_and_the_written_tables_read_back(run):
    ns, out = run
    assert ns["FAST"] and ns["T_PAPER"] == 10.0
    by = {(r["controller"], r["ic"]): r for r in ns["rows"]}
    assert by[("ndo_smc", "IC1")]["status"] == "stabilized"
    ndo = _read_csv(out / "paper" / "ndo_smc.csv")
    assert [r["status"] for r in ndo] == list(ns["results"]["ndo_smc"].status_names())
    # The CSV holds what the simulation returned, at full precision.
    assert float(ndo[0]["phi2_ITSE"]) == float(ns["results"]["ndo_smc"].metric("phi2", "ITSE")[0])
    assert float(ndo[0]["phi2_ITSE"]) == pytest.approx(by[("ndo_smc", "IC1")]["phi2"]["ITSE"], rel=1e-12)
    samples = _read_csv(out / "paper" / "ndo_smc_ic1_trajectory.csv")
    t = np.array([float(r["t"]) for r in samples])
    assert t[0] == 0.0 and t[-1] == pytest.approx(10.0) and len(t) == 1001  # every record_dt = 0.01 s
    phi2 = np.array([float(r["phi2"]) for r in samples])
    assert phi2[0] == pytest.approx(fj.paper.INITIAL_CONDITIONS["IC1"][2])
    assert np.max(np.abs(phi2[t >= 5.0])) < 0.05  # the pendulum is held upright
    for name in ("coupled_smc", "lqr"):
        assert len(_read_csv(out / "paper" / f"{name}.csv")) == 2


def test_tutorial_controller_of_ones_own_catches_ic1_within_its_torque_bound(run):
    ns, _ = run
    res = ns["res_mine"]
    assert isinstance(ns["mine"], fj.Controller)
    assert list(res.status_names()) == ["stabilized", "diverged"]  # what the text after the cell says
    by = {(r["controller"], r["ic"]): r for r in ns["rows"]}
    assert by[("ndo_smc", "IC2")]["status"] == "stabilized"
    assert float(res.max_abs_u[0]) < 0.5 * by[("ndo_smc", "IC1")]["max_abs_u"]  # "about a third of the peak torque"
    assert float(res.max_abs_u[0]) <= ns["mine"].u_max + 1e-9  # u = -u_max tanh(.) never exceeds u_max


def test_tutorial_map_is_written_and_its_centre_is_stabilized(run):
    ns, out = run
    m = maps.load_map(out / "map" / "saturated_lqr" / "map.npz")
    assert m["status"].shape == (5, 5)
    names = np.asarray(m["status_names"])[m["status"]]
    assert names[2, 2] == "stabilized"  # the upright state at rest
    assert (out / "map" / "saturated_lqr" / "map.png").stat().st_size > 0
    summary = json.loads((out / "map" / "summary.json").read_text())
    assert summary  # written by run_map
    assert 0.0 < float(np.mean(m["stabilized_fraction"])) < 1.0


def test_tutorial_tuning_steps_lower_the_training_loss(run):
    ns, _ = run
    losses = ns["losses"]
    assert len(losses) == 3 and all(np.isfinite(losses))
    assert losses[-1] < losses[0]  # two Adam steps along the gradient lower the objective
    assert np.all(np.asarray(ns["aux"].status) == 0)  # IC-(1), IC-(2) and the random case all stabilized
    gains = ns["gains"]
    assert set(gains) == {"c1", "c2", "gamma"} and 0 < gains["gamma"] < 1 and gains["c1"] > 0 and gains["c2"] > 0


def test_tutorial_animation_cell_passes_ic2_recordings_and_writes_a_movie(run):
    ns, out = run
    movie = Path(ns["movie"])
    assert movie == out / "ic2.gif" and movie.exists() and movie.stat().st_size > 0
    (call,) = CALLS
    assert list(call["results"]) == ["NDO-SMC", "coupled SMC"] and isinstance(call["params"], fj.FurutaParams)
    for res in call["results"].values():
        t = np.asarray(res.trajectory.t)
        assert t.ndim == 1 and len(t) == 51  # 2 s at 25 frames per second
        np.testing.assert_allclose(np.diff(t), 0.04, atol=1e-12)
        np.testing.assert_allclose(np.asarray(res.trajectory.z)[0], fj.paper.INITIAL_CONDITIONS["IC2"])
