"""Evaluating a map: the sharded, chunked simulation of every (point, draw) pair.

Each chunk of points is padded to a multiple of the device count and sharded over the
devices with ``shard_map`` on a one-axis ``Mesh`` (``"points"``); every chunk has the
same padded shape, so each controller compiles once. Finished chunks go to a
:class:`~furuta_jax.maps.store.ChunkStore` (atomic, fingerprinted, resumable).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import threading
import time
from functools import lru_cache
from typing import Any, Callable, Sequence, TextIO

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal import xla_options
from furuta_jax.disturbances import Disturbance
from furuta_jax.output.rundir import fingerprint
from furuta_jax.maps import speculate
from furuta_jax.maps.spec import MapSpec
from furuta_jax.maps.store import CHUNK_ARRAYS, ChunkStore, chunk_shapes
from furuta_jax.output.progress import Progress, compile_notice
from furuta_jax.sim import fusion
from furuta_jax.sim.simulation import NONFINITE, SINGULAR, STABILIZED, SimConfig, rollout_batch, validate_inputs

__all__ = ["MapResult", "Prepared", "prepare", "compute_map", "COMPILE_SECONDS"]

COMPILE_SECONDS = {"ndo_smc": 5.0, "coupled_smc": 3.0, "lqr": 3.0}
"""Rough XLA compile time (s; measured on a shared 2-core CPU) of one controller's map step, for the
notice before it."""


def _block(controller, params, z0, config):
    """(P, 4) initial states x M plants -> status (P, M) int8, ITSE (P, M, 2), final z (P, M, 4), t_event (P, M).

    The P x M runs are one batch of lanes (:func:`~furuta_jax.sim.simulation.rollout_batch`), point-major."""
    n_points = z0.shape[0]
    n_draws = jax.tree_util.tree_leaves(params)[0].shape[0]
    lanes = jax.tree_util.tree_map(lambda a: jnp.tile(a, n_points), params)
    r = rollout_batch(controller, lanes, jnp.repeat(z0, n_draws, axis=0), config)
    per_point = lambda a: a.reshape((n_points, n_draws) + a.shape[1:])  # noqa: E731
    return (per_point(r.status.astype(jnp.int8)), per_point(r.metrics[:, :, 3]), per_point(r.final_z),
            per_point(r.t_event))


_EVALUATOR_LOCK = threading.Lock()


def _evaluator(devices: tuple, fused: bool | str = False):
    """(mesh, the jitted sharded map step) of ``devices``: one per device tuple (and ``fused``: True,
    compiled with multi-output fusion, :mod:`furuta_jax.sim.fusion`; ``"quick"``, with the options of
    the form that compiles fastest, :func:`program_form`), also when the background compilation
    (:mod:`furuta_jax.maps.speculate`) asks at the same time as the run."""
    with _EVALUATOR_LOCK:
        return _new_evaluator(devices, fused)


@lru_cache(maxsize=8)
def _new_evaluator(devices: tuple, fused: bool | str):
    from jax.sharding import Mesh, PartitionSpec as P

    mesh = Mesh(np.array(devices), ("points",))
    sharded = jax.shard_map(_block, mesh=mesh, in_specs=(P(), P(), P("points"), P()), out_specs=P("points"),
                            check_vma=False)
    if fused == "quick":
        return mesh, jax.jit(sharded, compiler_options=xla_options.quick_compile_options())
    return mesh, (fusion.fused_jit(sharded) if fused else jax.jit(sharded))


def _work(prep: "Prepared", spec: MapSpec, devices: tuple) -> tuple[int, int]:
    """(lanes of a chunk's program, steps of all its runs): one program, compiled once, runs every chunk."""
    lanes = padded_points(spec, prep.ics.shape[0], len(devices)) * prep.factors.shape[0]
    chunks = -(-prep.ics.shape[0] // spec.chunk_points())
    return lanes, chunks * prep.config.n_steps


def _fused(prep: "Prepared", spec: MapSpec, devices: tuple) -> "Prepared":
    """``prep`` with the straight-line stages where a chunk's lanes per device make fusion pay (a map
    never differentiates), else ``prep`` itself."""
    lanes, steps = _work(prep, spec, devices)
    if not fusion.pays(lanes, steps, lanes_per_device=lanes // len(devices), platform=devices[0].platform):
        return prep
    return dataclasses.replace(prep, config=fusion.straight(prep.config))


def program_form(prep: "Prepared", spec: MapSpec, devices: tuple) -> tuple["Prepared", bool | str]:
    """(``prep`` in the form its map program compiles in, its options: ``fused`` of :func:`_evaluator`),
    by the program's size: a large map runs fastest with the straight stages fused (:func:`_fused`);
    a small one spends most of its time compiling, so it takes the form that compiles fastest
    (``"quick"``: the loop stages in one time loop without the early stop's chunks, multi-output
    fusion, the classic kernel emitter; :func:`furuta_jax._internal.xla_options.quick_compile_pays`);
    the rest the plain loop form. The forms' results differ by rounding only (labels equal, metrics
    to 1e-12)."""
    fused = _fused(prep, spec, devices)
    if fused is not prep:
        return fused, True
    lanes, steps = _work(prep, spec, devices)
    if prep.config.solver.stages == "loop" and xla_options.quick_compile_pays(lanes, steps, devices[0].platform):
        config = dataclasses.replace(prep.config, early_exit=False, chunk=prep.config.n_steps)
        return dataclasses.replace(prep, config=config), "quick"
    return prep, False


def _replicate(tree, mesh):
    from jax.sharding import NamedSharding, PartitionSpec as P

    sharding = NamedSharding(mesh, P())
    return jax.tree_util.tree_map(lambda a: jax.device_put(np.asarray(a), sharding), tree)


def _gather(x) -> np.ndarray:
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


def _evaluate_chunk(fn, mesh, controller, params, config, z0: np.ndarray, padded: int):
    from jax.sharding import NamedSharding, PartitionSpec as P

    n = z0.shape[0]
    zpad = np.concatenate([z0, np.repeat(z0[:1], padded - n, axis=0)]) if padded > n else z0
    zarr = jax.make_array_from_callback(zpad.shape, NamedSharding(mesh, P("points")), lambda idx: zpad[idx])
    return tuple(_gather(a)[:n] for a in fn(controller, params, zarr, config))


def padded_points(spec: MapSpec, n: int, n_dev: int) -> int:
    """Points of every chunk's evaluation: a chunk (or all ``n`` points if fewer) rounded up to the devices."""
    per_chunk = spec.chunk_points()
    return -(-per_chunk // n_dev) * n_dev if n >= per_chunk else -(-n // n_dev) * n_dev


def lower_args(prep: Prepared, spec: MapSpec, devices: tuple):
    """(the compiled map step, its arguments): the replicated (controller, plant batch, settings) and
    the sharded shape of a chunk of initial states (for ``fn.lower``)."""
    from jax.sharding import NamedSharding, PartitionSpec as P

    prep, fused = program_form(prep, spec, devices)
    mesh, fn = _evaluator(devices, fused)
    controller, params, config = _replicate((prep.controller, prep.params, prep.config), mesh)
    padded = padded_points(spec, prep.ics.shape[0], len(devices))
    z0 = jax.ShapeDtypeStruct((padded, 4), prep.ics.dtype, sharding=NamedSharding(mesh, P("points")))
    return fn, (controller, params, z0, config)


@dataclasses.dataclass
class MapResult:
    """One controller's map; the arrays keep the draw axis first.

    status (M, N) int8, itse (M, N, 2) [phi1, phi2], final_z (M, N, 4) (the state at the
    horizon or at the event), t_event (M, N) (s, NaN without event).
    """

    controller: str
    spec: MapSpec
    ics: np.ndarray
    status: np.ndarray
    itse: np.ndarray
    final_z: np.ndarray
    t_event: np.ndarray
    draw_factors: np.ndarray
    wall_s: float
    computed_points: int
    compute_s: float
    n_devices: int

    @property
    def shape(self) -> tuple[int, ...]:
        """Map shape: (ny, nx) for a grid, (K,) for an IC list."""
        if self.spec.ics is not None:
            return (self.ics.shape[0],)
        nx, ny = self.spec.grid_shape
        return (ny, nx)

    @property
    def fraction(self) -> np.ndarray:
        """Fraction of draws that stabilize per point, grid-shaped."""
        return np.mean(self.status == STABILIZED, axis=0).reshape(self.shape)

    def grid(self, a: np.ndarray) -> np.ndarray:
        """(M, N, ...) -> (ny, nx, ...) without draws, (M, ny, nx, ...) with draws."""
        out = a.reshape(a.shape[0], *self.shape, *a.shape[2:])
        return out[0] if not self.spec.param_samples else out

    @property
    def balanced(self) -> np.ndarray:
        """(M, N): no event and the pendulum inside the settle box at the horizon, whatever the arm does
        (phi2 wrapped where the controller's status rules wrap it: a swing-up)."""
        crit = self.spec.build_controller(self.controller).status_criteria(SimConfig().criteria)
        z = self.final_z
        phi2 = np.pi - np.mod(np.pi - z[..., 2], 2.0 * np.pi) if crit.wrap_phi2 else z[..., 2]
        ok = ~np.isfinite(self.t_event) & (np.abs(phi2) <= crit.settle_phi2) & (np.abs(z[..., 3]) <= crit.settle_rate)
        return ok & (self.status != SINGULAR) & (self.status != NONFINITE)

    @property
    def points_per_s(self) -> float | None:
        """Points computed per second of evaluation in this run (``None`` if everything was resumed)."""
        return self.computed_points / self.compute_s if self.compute_s > 0 and self.computed_points else None



@dataclasses.dataclass(frozen=True)
class Prepared:
    """A controller's validated inputs: controller, draw factors (M, 5), plant batch (fields (M,)),
    simulation settings and initial conditions (N, 4)."""

    name: str
    controller: Any
    factors: np.ndarray
    params: Any
    config: SimConfig
    ics: np.ndarray


def prepare(spec: MapSpec, controller: str, disturbance: Disturbance | None = None, *, check: bool = True) -> Prepared:
    """Build and check everything ``controller``'s map needs (``ValueError`` on bad input, before any output).

    ``disturbance`` replaces the spec's (the paper's sinusoids or none) with any
    :class:`~furuta_jax.disturbances.Disturbance`; ``check=False`` skips the simulator's input
    checks (the step-size rule among them: :mod:`furuta_jax.maps.speculate` compiles ahead of it).
    """
    ctrl = spec.build_controller(controller)
    factors, params = spec.draws()
    config = spec.sim_config()
    # Blocks whose trajectories have all had their event stop at the end of a chunk (tenths of
    # the horizon); results are the same (SimConfig.early_exit).
    config = dataclasses.replace(config, early_exit=True, chunk=max(1, config.n_steps // 10))
    if disturbance is not None:
        config = dataclasses.replace(config, disturbance=disturbance)
    ics = spec.initial_conditions()
    if check:
        validate_inputs(ctrl, params, ics[0], config)
    return Prepared(controller, ctrl, factors, params, config, ics)


def _stderr_line(message: str) -> None:
    print(message, file=sys.stderr)


def compute_map(spec: MapSpec, controller: str, *, chunk_dir: str | os.PathLike | None = None, resume: bool = False,
                devices: Sequence[Any] | None = None, progress: bool | TextIO = True,
                on_chunk: Callable[[int, int], None] | None = None, log: Callable[[str], None] | None = None,
                disturbance: Disturbance | None = None) -> MapResult:
    """Evaluate one controller's map chunk by chunk over ``devices`` (default: all).

    Args:
        spec: the map (validated here).
        controller: a registered controller name (``furuta_jax.controllers.registry``).
        chunk_dir: folder for per-chunk files (``None``: keep nothing on disk, no resume).
        resume: reuse chunk files whose fingerprint matches ``spec`` (else they are deleted);
            a damaged chunk is reported in one line (``log``, else stderr) and recomputed.
        devices: devices to shard over (default ``jax.devices()``, every host's).
        progress: ``True`` (stderr), ``False`` or a text stream for the progress bar and
            the compile notice.
        on_chunk: called as ``on_chunk(i, n_chunks)`` after chunk i is finished and saved.
        log: receives one-line messages.
    """
    devices = tuple(jax.devices() if devices is None else devices)
    spec = spec.resolved(devices)
    start = time.perf_counter()
    prep, fused = program_form(prepare(spec, controller, disturbance), spec, devices)

    mesh, fn = _evaluator(devices, fused)
    n_dev = len(devices)
    ics = prep.ics
    n, m = ics.shape[0], prep.factors.shape[0]
    per_chunk = spec.chunk_points()
    padded = padded_points(spec, n, n_dev)
    bounds = [(i, min(i + per_chunk, n)) for i in range(0, n, per_chunk)]

    writer = jax.process_index() == 0
    store = None
    if chunk_dir is not None:
        # A custom disturbance is not in the spec: its repr joins the fingerprint.
        key = spec.fingerprint(controller)
        if disturbance is not None:
            key = fingerprint({"map": key, "disturbance": repr(disturbance)})
        store = ChunkStore(chunk_dir, key, m, log=log or _stderr_line)
        if writer:
            store.claim(resume, {"controller": controller, "n_points": n, "chunk_points": per_chunk,
                                 "n_chunks": len(bounds), "config": spec.to_json()})
    cached = store.load_all(bounds) if resume and store is not None and writer else {}
    skip = _agree_on_skipped(cached, len(bounds))

    out = {k: np.zeros(shape, np.int8 if k == "status" else float) for k, shape in chunk_shapes(n, m).items()}
    stream = None if progress is True else (progress or None)
    bar = Progress(n, controller, file=stream, enabled=bool(progress), per_item=(m, "sims"))
    done = computed = 0
    compute_s = 0.0
    replicated = None
    for i, (a, b) in enumerate(bounds):
        if i not in skip:
            if replicated is None:
                if disturbance is None:  # a compilation started ahead for this map: wait for it, not compile twice
                    speculate.wait(devices, controller, spec)
                replicated = _replicate((prep.controller, prep.params, prep.config), mesh)
                compile_notice(("map", controller, devices, padded, m, prep.config.n_steps, spec.solver),
                               f"the {controller} map step", COMPILE_SECONDS.get(controller, 5.0), file=stream,
                               enabled=bool(progress))
            t0 = time.perf_counter()
            arrays = _evaluate_chunk(fn, mesh, *replicated, ics[a:b], padded)
            compute_s += time.perf_counter() - t0
            computed += b - a
            if store is not None and writer:
                store.save(i, dict(zip(CHUNK_ARRAYS, arrays)), a, b)
        else:  # resumed (on processes other than 0 the values stay 0: only process 0 writes files)
            arrays = cached[i] if i in cached else tuple(np.zeros(sh) for sh in chunk_shapes(b - a, m).values())
        for k, v in zip(CHUNK_ARRAYS, arrays):
            out[k][a:b] = v
        done += b - a
        bar.update(done, computed, final=i == len(bounds) - 1)
        if on_chunk is not None:
            on_chunk(i, len(bounds))
    if store is not None:
        store.run.release()
    draw_first = {k: np.ascontiguousarray(np.moveaxis(v, 1, 0)) for k, v in out.items()}
    return MapResult(controller=controller, spec=spec, ics=ics, status=draw_first["status"], itse=draw_first["itse"],
                     final_z=draw_first["final_z"], t_event=draw_first["t_event"], draw_factors=prep.factors,
                     wall_s=time.perf_counter() - start, computed_points=computed, compute_s=compute_s, n_devices=n_dev)


def _agree_on_skipped(cached: dict, n_chunks: int) -> set[int]:
    """The chunks every process skips: the computation is collective, so process 0 decides."""
    if jax.process_count() == 1:
        return set(cached)
    from jax.experimental import multihost_utils

    mask = np.zeros(n_chunks, np.int32)
    mask[list(cached)] = 1
    mask = np.asarray(multihost_utils.broadcast_one_to_all(mask))
    return {i for i in range(n_chunks) if mask[i]}
