"""Stability-region maps (``furuta_jax.maps``, ``furuta-jax map``).

Kept fast: 4 x 4 grids, chunks of 4 points (one compiled shape per controller and draw
count), LQR over 4 s for the machinery, one NDO-SMC run over the default 10 s horizon.
"""

import dataclasses
import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import maps
from furuta_jax.model.params import FIELDS

from cli_helpers import run_cli
from map_cases import LQR, lqr_map  # noqa: F401 (lqr_map: a fixture)


# ----------------------------------------------------------------------------- grid and spec (no simulation)


def test_grid_layout_and_defaults():
    spec = maps.MapSpec(grid=(3, 2), fixed={"phi2dot": 0.25}).validate()
    x, y = spec.axis_values()
    np.testing.assert_allclose(x, [-np.pi, 0.0, np.pi])
    np.testing.assert_allclose(y, [-np.pi / 2, np.pi / 2])
    ics = spec.initial_conditions()
    assert ics.shape == (6, 4)
    grid = ics.reshape(2, 3, 4)  # (ny, nx, 4), x fastest
    np.testing.assert_allclose(grid[1, 2], [np.pi, 0.0, np.pi / 2, 0.25])
    np.testing.assert_allclose(grid[0, 0], [-np.pi, 0.0, -np.pi / 2, 0.25])
    other = maps.MapSpec(axes=("phi2", "phi2dot"), grid=2).validate()
    assert other.axis_range("phi2dot") == maps.DEFAULT_RANGES["phi2dot"]
    assert maps.MapSpec().validate().grid_shape == (128, 128)
    assert maps.MapSpec(grid=256).validate().initial_conditions().shape == (256 * 256, 4)


def test_parsers():
    assert maps.parse_number("-pi/2", "--range") == pytest.approx(-np.pi / 2)
    assert maps.parse_number("0.5pi", "--range") == pytest.approx(np.pi / 2)
    assert maps.parse_number("2*pi/3", "--range") == pytest.approx(2 * np.pi / 3)
    assert maps.parse_ranges(["phi2=-pi/2:1", "phi2dot=-8:8"]) == {"phi2": (pytest.approx(-np.pi / 2), 1.0), "phi2dot": (-8.0, 8.0)}
    assert maps.parse_grid("64,32") == (64, 32)
    assert maps.parse_ic("IC-(2)") == pytest.approx((np.pi, 0.0, 1.1, 0.0))
    assert maps.parse_ic("0,0,0.3,0") == (0.0, 0.0, 0.3, 0.0)


@pytest.mark.parametrize("kwargs, option", [
    (dict(ranges={"phi2": (1.0, 1.0)}), "--range"),
    (dict(ranges={"phi2": (1.0, -1.0)}), "--range"),
    (dict(ranges={"phi1dot": (-1.0, 1.0)}), "--range"),
    (dict(grid=1), "--grid"),
    (dict(grid=(4, 1)), "--grid"),
    (dict(grid=2.5), "--grid"),
    (dict(axes=("phi1", "psi")), "--axes"),
    (dict(axes=("phi2", "phi2")), "--axes"),
    (dict(axes=("phi1",)), "--axes"),
    (dict(param_samples=0), "--param-samples"),
    (dict(param_samples=-3), "--param-samples"),
    (dict(spread=-1.0), "--spread"),
    (dict(spread=100.0), "--spread"),
    (dict(chunk_size=0), "--chunk-size"),
    (dict(controller="pid"), "--controller"),
    (dict(dt=0.003), "--dt"),
    (dict(fixed={"phi1": 1.0}), "--fixed"),
])
def test_bad_spec_raises_naming_the_option(kwargs, option):
    with pytest.raises(ValueError, match=f"^{option}:"):
        maps.MapSpec(**kwargs).validate()


@pytest.mark.parametrize("extra, option", [
    (["--range", "phi2=1:1"], "--range"),
    (["--range", "phi2=1:-1"], "--range"),
    (["--range", "psi=0:1"], "--range"),
    (["--range", "phi2=a:b"], "--range"),
    (["--grid", "1"], "--grid"),
    (["--grid", "abc"], "--grid"),
    (["--axes", "phi1,theta"], "--axes"),
    (["--axes", "phi2,phi2"], "--axes"),
    (["--param-samples", "0"], "--param-samples"),
    (["--param-samples", "2", "--spread", "-5"], "--spread"),
    (["--ic", "1,2,3"], "--ic"),
    (["--dt", "0.003"], "--dt"),
    (["--controller", "pid"], "--controller"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, capsys, extra, option):
    rc = run_cli(["map", "--out", str(tmp_path / "m"), *extra])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.strip().count("\n") == 0 and option in err, err
    assert not (tmp_path / "m" / "summary.json").exists()


def test_draws_are_seeded_and_bounded():
    spec = maps.MapSpec(param_samples=50, spread=20.0, seed=3).validate()
    factors, params = spec.draws()
    again, _ = spec.draws()
    other, _ = dataclasses.replace(spec, seed=4).draws()
    np.testing.assert_array_equal(factors, again)
    assert not np.allclose(factors, other)
    assert factors.shape == (50, len(maps.DRAW_FIELDS))
    assert factors.min() >= 0.8 and factors.max() <= 1.2 and factors.std() > 0.05
    base = spec.plant()
    np.testing.assert_allclose(params.m2, base.m2 * factors[:, 0])
    np.testing.assert_allclose(params.g, np.full(50, base.g))
    zero, p0 = dataclasses.replace(spec, spread=0.0).draws()
    np.testing.assert_array_equal(zero, np.ones_like(zero))
    none, p1 = maps.MapSpec().validate().draws()
    assert none.shape == (1, 5) and np.asarray(p1.J1).shape == (1,)


def test_progress_line(tmp_path):
    buf = io.StringIO()
    bar = maps.Progress(100, "ndo_smc", file=buf, interval=0.0)
    bar.update(25, 25)
    bar.update(100, 100, final=True)
    lines = buf.getvalue().splitlines()
    assert len(lines) == 2
    assert "25/100 points" in lines[0] and "points/s" in lines[0] and "ETA" in lines[0]
    assert "100/100 points (100.0 %)" in lines[1]
    resumed = maps.Progress(10, file=io.StringIO()).format(10, 0, 1.0)  # all chunks resumed: no rate
    assert "- points/s" in resumed and "nan" not in resumed.lower()
    silent = io.StringIO()
    maps.Progress(10, file=silent, enabled=False).update(5, 5, final=True)
    assert silent.getvalue() == ""


def test_one_progress_reporter_for_steps_and_a_compile_notice_once_per_key():
    from furuta_jax.output import progress

    assert maps.Progress is progress.Progress  # map and tune share it
    buf = io.StringIO()
    bar = progress.Progress(11, "tune", unit="steps", file=buf, interval=0.0)
    bar.update(3, 3, tail="loss 1.5 failed 0")
    assert buf.getvalue().startswith("tune: [") and "3/11 steps" in buf.getvalue() and "steps/s" in buf.getvalue()
    assert "ETA" in buf.getvalue() and buf.getvalue().rstrip().endswith("| loss 1.5 failed 0")
    notes = io.StringIO()
    key = ("test", object())
    assert progress.compile_notice(key, "the lqr map step", 4.0, file=notes)
    assert not progress.compile_notice(key, "the lqr map step", 4.0, file=notes)  # compiled already
    assert notes.getvalue() == "compiling the lqr map step (first run takes ~4 s)…\n"
    silent = io.StringIO()
    assert not progress.compile_notice(("test", object()), "x", 1.0, file=silent, enabled=False)
    assert silent.getvalue() == ""


def test_fingerprint_includes_the_package_version(monkeypatch):
    from furuta_jax.output import rundir

    spec = LQR.validate()
    before = spec.fingerprint("lqr")
    assert before == spec.fingerprint("lqr") and before != spec.fingerprint("ndo_smc")
    monkeypatch.setattr(rundir, "package_version", lambda: "999.0")
    assert spec.fingerprint("lqr") != before


# ----------------------------------------------------------------------------- synthetic results (no simulation)


def _synthetic(status, itse=None, param_samples=None):
    """A 3 x 5 (nx x ny) phi1-phi2 map with given status (M, 15)."""
    status = np.asarray(status, np.int8).reshape(-1, 15)
    m = status.shape[0]
    spec = maps.MapSpec(grid=(3, 5), ranges={"phi2": (-1.0, 1.0)}, param_samples=param_samples).validate()
    itse = np.ones((m, 15, 2)) if itse is None else itse
    t_event = np.where(status == 0, np.nan, 1.0)
    return maps.MapResult("ndo_smc", spec, spec.initial_conditions(), status, itse, np.zeros((m, 15, 4)), t_event,
                          np.ones((m, 5)), 1.0, 15, 1.0, 1)


def test_edge_profile_exact():
    # y = -1, -0.5, 0, 0.5, 1 (rows); x = -pi, 0, pi (columns)
    ok = np.array([[0, 1, 0],
                   [1, 1, 0],
                   [1, 1, 1],
                   [1, 1, 0],
                   [0, 0, 1]], bool)  # column 2: 0.5 is not stabilized, so its region ends at 0
    r = _synthetic(np.where(ok, 0, 1).ravel())
    edge = maps.edge_profile(r)
    assert edge["upper"] == {"min": 0.0, "median": 0.5, "max": 0.5}
    assert edge["lower"] == {"min": -1.0, "median": -0.5, "max": 0.0}
    assert edge["columns_differing_from_x0"] == 2 and edge["x0"] == 0.0 and edge["dy"] == pytest.approx(0.5)


def test_balanced_differs_from_stabilized_when_the_arm_has_not_settled(tmp_path):
    status = np.array([1, 0, 1] * 5)  # the middle column stabilized
    r = _synthetic(status)
    r.t_event[:] = np.where(np.arange(15) % 3 == 2, np.nan, r.t_event)  # right column: no event ...
    r.final_z[0, 2::3, 0] = 2.0  # ... pendulum upright, arm 2 rad away: diverged (not settled) but balanced
    np.testing.assert_array_equal(r.balanced[0], (np.arange(15) % 3) >= 1)
    s = maps.map_summary(r)
    assert s["stabilized_fraction"] == pytest.approx(1 / 3) and s["pendulum_balanced_fraction"] == pytest.approx(2 / 3)
    assert s["edge"]["columns_without_region"] == 2 and s["edge_balanced"]["columns_without_region"] == 1
    maps.plot_map(r, tmp_path / "b.png")  # draws the dashed balanced contour
    assert (tmp_path / "b.png").stat().st_size > 0


def test_summary_never_nan():
    status = np.array([0, 1, 2, 3, 1] * 3)
    itse = np.ones((1, 15, 2))
    itse[0, 1:, :] = np.nan  # diverged and non-finite members with NaN indices
    itse[0, 5, 0] = np.inf
    s = maps.map_summary(_synthetic(status, itse))
    json.dumps(s, allow_nan=False)
    assert s["counts"] == {"stabilized": 3, "diverged": 6, "singular": 3, "nonfinite": 3, "unsettled": 0}
    assert s["stabilized_fraction"] == pytest.approx(0.2)
    assert s["itse_median_stabilized"]["phi1"] == 1.0  # only the stabilized, finite values
    none = maps.map_summary(_synthetic(np.full(15, 3), np.full((1, 15, 2), np.nan)))
    json.dumps(none, allow_nan=False)
    assert none["stabilized_fraction"] == 0.0 and none["itse_median_stabilized"] == {"phi1": None, "phi2": None}
    assert none["edge"]["upper"]["max"] is None


def test_figures_are_written(tmp_path):
    a = _synthetic(np.array([0, 1, 2, 3, 0] * 3))
    b = dataclasses.replace(a, controller="lqr")
    mc = _synthetic(np.stack([np.zeros(15), np.ones(15)]), np.ones((2, 15, 2)), param_samples=2)
    for path, fn in ((tmp_path / "one.png", lambda p: maps.plot_map(a, p)),
                     (tmp_path / "all.png", lambda p: maps.plot_maps([a, b], p)),
                     (tmp_path / "mc.png", lambda p: maps.plot_map(mc, p))):
        fn(path)
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_allclose(mc.fraction, np.full((5, 3), 0.5))
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


# ----------------------------------------------------------------------------- simulations


def test_map_matches_direct_simulation(lqr_map):
    spec = LQR.validate()
    direct = fj.simulate_batch(spec.build_controller("lqr"), spec.plant(), spec.initial_conditions(), spec.sim_config())
    np.testing.assert_array_equal(lqr_map.status[0], np.asarray(direct.status))
    np.testing.assert_allclose(lqr_map.itse[0], np.asarray(direct.metrics)[:, :, 3], rtol=1e-12)
    np.testing.assert_allclose(lqr_map.final_z[0], np.asarray(direct.final_z), rtol=1e-12)
    assert {0, 1} <= set(np.unique(lqr_map.status))  # the grid really has both labels
    assert lqr_map.grid(lqr_map.status).shape == (4, 4)


def test_ic_list(tmp_path):
    out = tmp_path / "ic"
    args = ["map", "--out", str(out), "--controller", "lqr", "--t-final", "4", "--chunk-size", "4", "--no-progress",
            "--ic", "IC1", "--ic", "IC2", "--ic", "0,0,0.3,0", "--ic", "0,0,1.4,0"]
    assert run_cli(args) == 0
    recs = json.loads((out / "lqr" / "points.json").read_text())
    assert [r["ic"][2] for r in recs] == [0.5, 1.1, 0.3, 1.4]
    assert recs[2]["stabilized_fraction"] == 1.0 and recs[3]["stabilized_fraction"] == 0.0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stabilized_fraction"]["lqr"] == pytest.approx(np.mean([r["stabilized_fraction"] for r in recs]))


def test_monte_carlo_is_vmapped_over_draws_and_matches_per_draw_runs(lqr_map):
    spec = dataclasses.replace(LQR, param_samples=3, spread=30.0, seed=1).validate()
    r = maps.compute_map(spec, "lqr", progress=False)
    assert r.status.shape == (3, 16) and r.fraction.shape == (4, 4)
    factors, params = spec.draws()
    ctrl, ics, cfg = spec.build_controller("lqr"), spec.initial_conditions(), spec.sim_config()
    for k in range(3):  # the reference: one plain batch per draw
        plant = fj.FurutaParams(**{f: float(np.asarray(getattr(params, f))[k]) for f in FIELDS})
        direct = fj.simulate_batch(ctrl, plant, ics, cfg)
        np.testing.assert_array_equal(r.status[k], np.asarray(direct.status), err_msg=f"draw {k}")
    np.testing.assert_allclose(r.fraction.ravel(), np.mean(r.status == 0, axis=0))
    assert set(np.unique(r.fraction)) <= {0.0, 1 / 3, 2 / 3, 1.0}
    s = maps.map_summary(r)
    json.dumps(s, allow_nan=False)
    assert s["n_draws"] == 3 and s["stabilized_fraction"] == pytest.approx(float(np.mean(r.status == 0)))


@pytest.mark.slow
def test_default_ndo_smc_map_via_cli(tmp_path, capsys):
    """The default configuration (NDO-SMC, varied plant, disturbances, 10 s, Lawson RK4) at 4 x 4."""
    out = tmp_path / "ndo"
    assert run_cli(["map", "--out", str(out), "--grid", "4", "--chunk-size", "4"]) == 0
    err = capsys.readouterr().err
    assert "16/16 points" in err and "points/s" in err and "ETA" in err
    m = maps.load_map(out / "ndo_smc" / "map.npz")
    np.testing.assert_allclose(m["x"], np.linspace(-np.pi, np.pi, 4))
    np.testing.assert_allclose(m["y"], np.linspace(-np.pi / 2, np.pi / 2, 4))
    assert m["ics"].shape == (16, 4) and list(m["axes"]) == ["phi1", "phi2"]
    assert list(m["status_names"]) == list(fj.STATUS_NAMES)
    assert m["status"].shape == m["itse_phi1"].shape == m["itse_phi2"].shape == (4, 4)
    assert m["config"]["controller"] == "ndo_smc" and m["config"]["t_final"] == 10.0 and m["config"]["variations"]
    # phi2(0) = +-pi/2 falls at once; phi2(0) = +-pi/6 is caught for every phi1(0), including +-pi.
    expected = np.array([[1] * 4, [0] * 4, [0] * 4, [1] * 4])
    np.testing.assert_array_equal(m["status"], expected)
    assert (out / "ndo_smc" / "map.png").read_bytes()[:4] == b"\x89PNG"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stabilized_fraction"] == {"ndo_smc": 0.5}
    assert set(summary) >= {"stabilized_fraction", "config", "wall_s"}
    assert summary["controllers"]["ndo_smc"]["edge"]["columns_differing_from_x0"] == 0


_SUBPROCESS = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec as P
from furuta_jax import maps

assert jax.device_count() == 4, jax.devices()
spec = maps.MapSpec(**json.loads(sys.argv[1]))
r = maps.compute_map(spec, "lqr", progress=False)
mesh, fn = maps._evaluator(tuple(jax.devices()))
ctrl, (_, params), cfg = spec.build_controller("lqr"), spec.draws(), spec.sim_config()
z = spec.initial_conditions()[:8]
zarr = jax.make_array_from_callback(z.shape, NamedSharding(mesh, P("points")), lambda i: z[i])
rc, rp, rcfg = maps._replicate((ctrl, params, cfg), mesh)
out = fn(rc, rp, zarr, rcfg)[0]
shards = sorted(tuple(s.index[0].indices(8)[:2]) for s in out.addressable_shards)
np.savez(sys.argv[2], status=r.status, itse=r.itse, n_devices=r.n_devices, shards=np.array(shards))
"""


@pytest.mark.slow
def test_sharded_over_four_cpu_devices_matches_one_device(tmp_path, lqr_map):
    # chunk_size 6 on 4 devices: chunks of 6, 6, 4 points, each padded to 8.
    spec = {"grid": 4, "t_final": 4.0, "controller": "lqr", "ranges": {"phi1": [-0.4, 0.4], "phi2": [-1.4, 1.4]}, "chunk_size": 6}
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4", "JAX_PLATFORMS": "cpu"}
    result = tmp_path / "sharded.npz"
    proc = subprocess.run([sys.executable, "-c", _SUBPROCESS, json.dumps(spec), str(result)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(result) as f:
        assert int(f["n_devices"]) == 4
        assert f["shards"].tolist() == [[0, 2], [2, 4], [4, 6], [6, 8]]  # one slice of the chunk per device
        np.testing.assert_array_equal(f["status"], lqr_map.status)
        np.testing.assert_allclose(f["itse"], lqr_map.itse, rtol=1e-12)


def test_default_chunk_size_resolves_per_device():
    import jax

    spec = maps.MapSpec().resolved()
    per_device = maps.DEFAULT_CHUNK if jax.devices()[0].platform == "cpu" else maps.DEFAULT_CHUNK_ACCELERATOR
    assert spec.chunk_size == per_device * jax.device_count()
    assert maps.MapSpec(chunk_size=64).resolved().chunk_size == 64
    assert maps.MapSpec(chunk_size=64, param_samples=8).resolved().chunk_points() == 8
