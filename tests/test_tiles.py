"""A large forward-only batch run tile by tile (furuta_jax.sim.tiles) gives each lane what the whole
batch run at once gives it: statuses equal, every other result to 1e-12 relative (the lanes are
computed alone, so only rounding could differ), for a batch that is no multiple of the tile (padded
lanes dropped), with the early stop waiting per tile and a controller batched per lane; a saved
trajectory too. Small tiles (8 lanes) stand in for the default's, so the programs stay small."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax._internal import xla_options
from furuta_jax.sim import fusion, tiles
from furuta_jax.status import DIVERGED

TILE = 8
N = 21
"""Lanes of the compared batches: 3 tiles of 8, 3 lanes of padding."""


def _ics() -> np.ndarray:
    # The first tile's lanes all diverge early (that tile's early stop comes first), the others mix
    # stabilizing and diverging lanes.
    rng = np.random.default_rng(3)
    far = np.array([0.0, 0.0, 1.5, 6.0]) + rng.uniform(-0.05, 0.05, (TILE, 4))
    mixed = np.array([fj.paper.IC1, fj.paper.IC2, [0.2, -0.1, 1.4, 0.5], [0.0, 0.0, 1.3, -3.0]])
    rest = mixed[np.arange(N - TILE) % 4] + rng.uniform(-0.02, 0.02, (N - TILE, 4))
    return np.concatenate([far, rest])


def _untiled(controller, plant, z0, config, controller_axes=None):
    """The same fused program with the whole batch as one tile (its own function: its own compilation;
    the tile's size is read while it is traced)."""
    run = lambda c, z: fj.rollout_batch(c, plant, z, config, controller_axes=controller_axes)  # noqa: E731
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(tiles, "TILE_LANES", 1 << 20)
        return fusion.fused_jit(run)(controller, jnp.asarray(z0))


def _assert_same(tiled, whole, fields=("metrics", "effort", "max_abs_u", "chattering", "final_z", "t_event")):
    np.testing.assert_array_equal(np.asarray(tiled.status), np.asarray(whole.status))
    for field in fields:
        a, b = np.asarray(getattr(tiled, field)), np.asarray(getattr(whole, field))
        assert a.shape == b.shape, field
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-300, err_msg=field)


@pytest.fixture
def small_tiles(monkeypatch):
    monkeypatch.setattr(tiles, "TILE_LANES", TILE)


def test_tiling_covers_the_lanes_with_little_padding():
    for n in range(1, 3000, 7):
        count, size = tiles.tiling(n)
        assert count * size >= n and size % tiles.LANE_MULTIPLE == 0
        assert size <= -(-tiles.TILE_LANES // tiles.LANE_MULTIPLE) * tiles.LANE_MULTIPLE
        assert count * size - n < count * tiles.LANE_MULTIPLE  # under one register of padding a tile
        assert count == max(1, -(-n // tiles.TILE_LANES))  # the fewest tiles
    assert tiles.tiling(1024) == (8, 128) and tiles.tiling(1000) == (8, 128) and tiles.tiling(100) == (1, 104)


def test_only_large_straight_batches_on_a_cpu_are_tiled(small_tiles):
    # One scan more in the program (the loop over the tiles) exactly where the batch is tiled.
    plant, controller = fj.FurutaParams.paper(), fj.NdoSmc.paper()
    config = fj.SimConfig.fast(t_final=0.01)

    def scans(config, n):
        f = lambda z: fj.rollout_batch(controller, plant, z, config)  # noqa: E731
        return str(jax.make_jaxpr(f)(jnp.zeros((n, 4)))).count("scan[")

    cpu = jax.default_backend() == "cpu"
    assert scans(fusion.straight(config), N) == scans(fusion.straight(config), TILE) + cpu
    assert scans(config, N) == scans(config, TILE)  # the loop form: never
    assert tiles.applies(fusion.straight(config), N) == cpu and not tiles.applies(config, N)


def test_tiled_batch_equals_the_whole_batch(small_tiles, varied, monkeypatch):
    # simulate_batch's fused route (thresholds lowered to this batch), a controller batched along the
    # boundary layer, the early stop: the first tile's lanes all diverged early, the others mixed.
    monkeypatch.setattr(xla_options, "FUSION_MIN_LANES", TILE)
    monkeypatch.setattr(xla_options, "FUSION_MIN_WORK", 0)
    z0 = _ics()
    controller = fj.NdoSmc.paper(Omega=np.linspace(0.02, 0.08, N))
    axes = fj.batch_axes(controller, Omega=0)
    config = fj.SimConfig.fast(t_final=0.3, early_exit=True, chunk=25)
    tiled = fj.simulate_batch(controller, varied, z0, config, controller_axes=axes)
    whole = _untiled(controller, varied, z0, fusion.straight(config), axes)
    _assert_same(tiled, whole)
    status = np.asarray(tiled.status)
    assert (status[:TILE] == DIVERGED).all() and (status[TILE:] == DIVERGED).any() and (status != DIVERGED).any()
    assert (np.asarray(tiled.t_event[:TILE]) < config.t_final / 2).all()


def test_tiled_trajectory_equals_the_whole_batch(small_tiles, nominal):
    z0 = _ics()
    config = fusion.straight(fj.SimConfig.fast(t_final=0.1, save_every=10))
    tiled = jax.jit(lambda z: fj.rollout_batch(fj.NdoSmc.paper(), nominal, z, config))(jnp.asarray(z0))
    whole = _untiled(fj.NdoSmc.paper(), nominal, z0, config)
    _assert_same(tiled, whole, ("metrics", "final_z"))
    for field in ("t", "z", "xc", "u", "sigma"):
        a, b = np.asarray(getattr(tiled.trajectory, field)), np.asarray(getattr(whole.trajectory, field))
        assert a.shape == b.shape and a.shape[:2] == (N, 11), field
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-300, err_msg=field)


_SHARDED = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from furuta_jax import maps
from furuta_jax._internal import xla_options
from furuta_jax.maps import compute
from furuta_jax.sim import tiles

assert jax.device_count() == 2, jax.devices()
xla_options.FUSION_MIN_LANES, xla_options.FUSION_MIN_WORK, tiles.TILE_LANES = 1, 0, 8
asked, evaluator = [], compute._evaluator
compute._evaluator = lambda devices, fused=False: asked.append(fused) or evaluator(devices, fused)
r = maps.compute_map(maps.MapSpec(**json.loads(sys.argv[1])), "ndo_smc", progress=False)
assert asked and all(asked), asked
np.savez(sys.argv[2], status=r.status, itse=r.itse, final_z=r.final_z, t_event=r.t_event, n_devices=r.n_devices)
"""


@pytest.mark.slow
def test_sharded_fused_map_in_tiles_matches_one_device(tmp_path):
    # Two CPU devices, the fused route with tiles of 8: chunks of 24 points, 12 lanes a device (two
    # tiles, 4 lanes of padding), against the one-device map in this process (the loop form).
    import json
    import os
    import subprocess
    import sys

    from furuta_jax import maps

    spec = {"grid": 6, "t_final": 2.0, "controller": "ndo_smc", "chunk_size": 24,
            "ranges": {"phi1": [-1.0, 1.0], "phi2": [-1.4, 1.4]}}
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    result = tmp_path / "sharded.npz"
    proc = subprocess.run([sys.executable, "-c", _SHARDED, json.dumps(spec), str(result)], env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    one = maps.compute_map(maps.MapSpec(**spec), "ndo_smc", progress=False)
    assert len(set(one.status.ravel().tolist())) > 1
    with np.load(result) as f:
        assert int(f["n_devices"]) == 2
        np.testing.assert_array_equal(f["status"], one.status)
        for field in ("itse", "final_z", "t_event"):
            np.testing.assert_allclose(f[field], getattr(one, field), rtol=1e-12, atol=1e-300, err_msg=field)
