"""A large batch run tile by tile: its lanes in groups of about :data:`TILE_LANES`, each group's
whole time loop after the other's.

XLA:CPU's fused kernels of a step write each intermediate as an (N,)-array and the next kernel
reads it back: at N = 1024 float64 lanes the step's few hundred intermediates of 8 KB no longer
fit the core's L1 and L2 caches, and the fused step cost about 1.3x its cost per trajectory-step
at N = 256 (BENCHMARKS.md, scale section). Every lane is computed on its own (the step is
elementwise over the lanes; the early stop waits for the tile's lanes only and freezes a finished
lane's state), so running a batch as tiles changes no result (bit-equal in the benchmarks' runs; the
tests ask for equal statuses and the rest to 1e-12).

Taken by the forward-only programs of large batches on a CPU (the straight-line stages of
:mod:`furuta_jax.sim.fusion`); the loop form (small batches, gradients) runs the whole batch at once.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["TILE_LANES", "tiling", "applies", "by_tiles"]

TILE_LANES = 128
"""Lanes of a tile at most (a multiple of :data:`LANE_MULTIPLE`). Chosen by measurement (one core, CPU ns per
trajectory-step of the fused step, ad-hoc, libm's log then): at N = 1024 tiles of 64 / 128 / 256 / 512 lanes
took 54.6 / 53.1 / 56.5 / 70.2 against 70.8 untiled (load 1.8), at N = 4096 78.6 / 79.0 / 83.7 (64 / 128 /
256) against 98.5 (load 4.4); the table by N: BENCHMARKS.md, scale section."""
LANE_MULTIPLE = 8
"""A tile's lanes are a multiple of this: the float64 lanes of one AVX-512 register (no scalar remainder)."""


def tiling(n: int, tile: int | None = None) -> tuple[int, int]:
    """(tiles, lanes per tile) for ``n`` lanes: the fewest tiles of at most ``tile`` lanes (default
    :data:`TILE_LANES`, read at the call; rounded up to :data:`LANE_MULTIPLE`), as even as they can be,
    so that the padding is under :data:`LANE_MULTIPLE` lanes a tile (1000 lanes: 8 tiles of 128, 24
    padded lanes)."""
    count = max(1, -(-n // (TILE_LANES if tile is None else tile)))
    size = -(-n // count)
    return count, -(-size // LANE_MULTIPLE) * LANE_MULTIPLE


def applies(config, n: int) -> bool:
    """True where a batch of ``n`` lanes under ``config`` runs as tiles: the straight-line stages (the
    fused forward programs), more than one tile's lanes, and JAX's default backend a CPU (an
    accelerator runs the whole batch at once)."""
    return config.solver.stages == "straight" and tiling(n)[0] > 1 and jax.default_backend() == "cpu"


def _is_none(a) -> bool:
    return a is None


def _to_tiles(leaf, axis: int, count: int, size: int):
    """``leaf`` with its lane ``axis`` padded to count x size lanes (copies of its last lane) and
    split into (count, size), the tile axis moved first."""
    n = leaf.shape[axis]
    if count * size > n:
        last = jax.lax.slice_in_dim(leaf, n - 1, n, axis=axis)
        leaf = jnp.concatenate([leaf, jnp.repeat(last, count * size - n, axis=axis)], axis=axis)
    leaf = leaf.reshape(leaf.shape[:axis] + (count, size) + leaf.shape[axis + 1 :])
    return jnp.moveaxis(leaf, axis, 0)


def _split(tree, axes, count: int, size: int):
    """The batched parts of ``tree`` (``axes``: a ``vmap`` ``in_axes`` prefix, None: unbatched) in
    tiles, None in place of the unbatched ones."""
    def part(axis, sub):
        return None if axis is None else jax.tree_util.tree_map(lambda a: _to_tiles(a, axis, count, size), sub)

    return jax.tree_util.tree_map(part, axes, tree, is_leaf=_is_none)


def _merge(tile, tree, axes):
    """``tree`` with its batched parts those of ``tile`` (one tile of :func:`_split`)."""
    return jax.tree_util.tree_map(lambda axis, t, full: full if axis is None else t, axes, tile, tree, is_leaf=_is_none)


def by_tiles(run, trees: tuple, axes: tuple, n: int):
    """``run(*trees)`` computed tile by tile (``lax.map`` over :func:`tiling` ``(n)``'s tiles).

    Args:
        run: the batch's program; each leaf of its result has the ``n`` lanes as axis 0.
        trees: its arguments. axes: for each, a ``vmap`` ``in_axes`` prefix (the lane axis of each
            batched leaf, of ``n`` lanes; None: shared by every lane).
        n: lanes of the batch.

    Returns ``run(*trees)``'s result (each lane's values computed alone, padded lanes dropped).
    """
    count, size = tiling(n)
    tiled = tuple(_split(t, a, count, size) for t, a in zip(trees, axes))

    def one(tile):
        return run(*(_merge(p, t, a) for p, t, a in zip(tile, trees, axes)))

    out = jax.lax.map(one, tiled)
    return jax.tree_util.tree_map(lambda a: a.reshape((count * size,) + a.shape[2:])[:n], out)
