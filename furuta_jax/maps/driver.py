"""``run_map``: compute every selected controller's map and write its files (``furuta-jax map``)."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any, Callable, Sequence, TextIO

import jax
import numpy as np

from furuta_jax._internal.atomic import remove_stale
from furuta_jax._internal.folders import hold, refuse_link
from furuta_jax.output.figure import FigureOptions
from furuta_jax.output.io import write_json
from furuta_jax.output.warmup import start_figure_warmup
from furuta_jax.maps import speculate
from furuta_jax.maps.compute import MapResult, compute_map, prepare
from furuta_jax.maps.plots import plot_map, plot_maps
from furuta_jax.maps.spec import MapSpec
from furuta_jax.maps.stats import map_summary, points_records
from furuta_jax.maps.store import write_map_npz
from furuta_jax.sim.simulation import STABILIZED

__all__ = ["run_map"]


def run_map(out_dir: str | os.PathLike, spec: MapSpec, *, resume: bool = False, devices: Sequence[Any] | None = None,
            progress: bool | TextIO = True, log: Callable[[str], None] | None = None,
            on_chunk: Callable[[int, int], None] | None = None, figures: bool = True,
            figure: FigureOptions | None = None) -> dict[str, Any]:
    """Compute the map of every selected controller and write its files.

    Returns summary.json's content plus ``"written"`` (False on processes other than 0,
    which compute their shards but write nothing).

    Writes ``DIR/<controller>/map.npz`` and ``map.png`` (``points.json`` instead for an IC
    list), ``DIR/map_all.png`` for ``controller="all"``, and ``DIR/summary.json``. ``figures``:
    draw the figures at all; ``figure``: their format and dpi (:class:`furuta_jax.output.figure.FigureOptions`,
    default PNG: ``map.svg`` etc. with ``FigureOptions("svg")``).
    """
    figure = figure or FigureOptions()
    devices = tuple(jax.devices() if devices is None else devices)
    spec = spec.resolved(devices)
    say = log or (lambda _m: None)
    out = Path(out_dir)
    writer = jax.process_index() == 0
    start = time.perf_counter()
    results: list[MapResult] = []
    for name in spec.controller_names():  # every input error before the first line of output
        prepare(spec, name)
    n = spec.initial_conditions().shape[0]
    ndev = len(devices)
    lock = hold(out) if writer else None  # one run per folder; stale temporary files of a killed run removed
    # matplotlib's first-figure cost, paid while XLA compiles and runs (Python's lock is released then)
    warmup = (start_figure_warmup(figure.format, at_next_compile=not speculate.in_flight())
              if writer and figures and spec.ics is None else None)
    try:
        for name in spec.controller_names():
            if writer:
                refuse_link(out / name)  # never write or delete through a link inside DIR
                remove_stale(out / name)
            say(f"{name}: {n} points x {spec.n_draws} plant(s), {spec.t_final:g} s horizon, {spec.solver} dt = {spec.dt:g} s, "
                f"{ndev} device(s)")
            folder = out / name
            r = compute_map(spec, name, chunk_dir=folder / "chunks", resume=resume, devices=devices, progress=progress,
                            on_chunk=on_chunk, log=log)
            results.append(r)
            if writer:
                if spec.ics is None:
                    write_map_npz(r, folder / "map.npz")
                    if figures:
                        warmup.wait()
                        plot_map(r, figure.path(folder, "map"), dpi=figure.dpi)
                else:
                    write_json(folder / "points.json", points_records(r))
            say(f"{name}: {100.0 * float(np.mean(r.status == STABILIZED)):.1f} % stabilized in {r.wall_s:.1f} s")
        if writer and figures and spec.ics is None and len(results) > 1:
            warmup.wait()
            plot_maps(results, figure.path(out, "map_all"), dpi=figure.dpi)
    finally:
        if warmup is not None:
            warmup.wait()  # never leave the thread inside matplotlib at exit
    per = {r.controller: map_summary(r) for r in results}
    summary = {
        "stabilized_fraction": {k: v["stabilized_fraction"] for k, v in per.items()},
        "config": spec.to_json(),
        "wall_s": round(time.perf_counter() - start, 3),
        "controllers": per,
    }
    if writer:
        write_json(out / "summary.json", summary)
    if lock is not None:
        lock.release()  # on an error, when the frame goes (or with the process)
    return {**summary, "written": writer}
