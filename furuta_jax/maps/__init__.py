"""Batched stability-region maps over a grid of initial conditions (``furuta-jax map``).

A map labels every point of a grid over two of the four initial states
(``AXIS_NAMES``; the other two are fixed, 0 by default) with the status of the core
simulator (``furuta_jax.STATUS_NAMES``) and its ITSE of phi1 and phi2. With
``param_samples = M`` every point is simulated on M plants drawn around the base plant
(each physical field scaled uniformly in [1 - spread/100, 1 + spread/100], seeded) and
the map holds the fraction of draws that stabilize; the draws are a ``vmap`` axis, not a
Python loop.

Scale:

- The points are processed in chunks of ``chunk_size`` simulations (default: 512 per CPU
  device, 8192 per GPU/TPU device, resolved once and recorded); each chunk is padded
  to a multiple of the device count and sharded over ``jax.devices()`` with
  ``shard_map`` on a one-axis ``Mesh`` (``"points"``). Every chunk has the same padded
  shape, so each controller compiles once.
- Finished chunks are saved atomically to ``DIR/<controller>/chunks/chunk_NNNNN.npz``
  with a fingerprint of the configuration and package version (``furuta_jax.output.rundir``);
  ``resume=True`` reuses the ones whose fingerprint matches, so an interrupted run
  continues where it stopped and gives the same map as an uninterrupted one; a damaged
  chunk is reported in one line and recomputed.
- Several hosts: call ``jax.distributed.initialize()`` before importing ``furuta_jax``
  (docs/maps.md has a launcher); every process builds the same grid, feeds its
  addressable shards, the results are gathered with ``process_allgather`` and only
  process 0 writes files.

Layout of ``map.npz``: ``x``, ``y`` (axis values, lengths nx, ny), ``axes`` (the two
names), ``ics`` (nx ny, 4) with ``ics.reshape(ny, nx, 4)[i, j]`` the state at
(x[j], y[i]); ``status`` int8 codes (ny, nx) (``(M, ny, nx)`` with draws) and
``status_names``; ``itse_phi1``, ``itse_phi2`` (rad^2 s^2), ``t_event`` (s, NaN if none) of the same shape and
``final_z`` (..., 4), the state at the horizon or at the event;
``stabilized_fraction`` (ny, nx) (fraction of draws that stabilize; 0 or 1 without
draws); ``draw_factors`` (M, 5) for the fields ``DRAW_FIELDS``; ``config`` (a JSON string).

Modules: :mod:`~furuta_jax.maps.spec` (``MapSpec``, option parsing),
:mod:`~furuta_jax.maps.compute` (sharded evaluation), :mod:`~furuta_jax.maps.store`
(chunks, ``map.npz``), :mod:`~furuta_jax.maps.stats` (``map_summary``, ``edge_profile``),
:mod:`~furuta_jax.maps.plots` (figures), :mod:`~furuta_jax.maps.driver` (``run_map``),
:mod:`~furuta_jax.maps.speculate` (the program compiled ahead of the step-size rule).
"""

from furuta_jax.maps.spec import (AXIS_LABELS, AXIS_NAMES, AXIS_UNITS, CONTROLLER_CHOICES, DEFAULT_CHUNK,
                                  DEFAULT_CHUNK_ACCELERATOR, DEFAULT_RANGES, DRAW_FIELDS, MAP_CONTROLLERS, MapSpec,
                                  parse_fixed, parse_grid, parse_ic, parse_number, parse_ranges)
from furuta_jax.maps.store import load_map
from furuta_jax.maps.compute import MapResult, _evaluator, _replicate, compute_map
from furuta_jax.maps.stats import edge_profile, map_summary
from furuta_jax.maps.plots import STATUS_COLORS, plot_map, plot_maps
from furuta_jax.maps.driver import run_map
from furuta_jax.maps import speculate
from furuta_jax.output.progress import Progress

__all__ = [
    "AXIS_NAMES", "AXIS_UNITS", "DEFAULT_RANGES", "MAP_CONTROLLERS", "DRAW_FIELDS", "MapSpec", "MapResult",
    "DEFAULT_CHUNK", "DEFAULT_CHUNK_ACCELERATOR", "compute_map", "run_map", "parse_number", "parse_ranges", "parse_grid",
    "parse_fixed", "parse_ic", "edge_profile", "map_summary", "plot_map", "plot_maps", "load_map", "Progress",
]
