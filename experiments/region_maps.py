"""Before and after: the default 128 x 128 (phi1, phi2) map of the committed gains files, measured with ``furuta-jax map``.

    python -m experiments.region_maps [--grid 128]

Runs ``furuta-jax map --gains FILE --u-max U --out results/region_maps/NAME`` for each entry of ``MAPS`` (the
paper's NDO-SMC and the region-grown one at 2 N m; the swing-up hand-over as it was, a latch that never releases
and the unsaturated pump k_E = 5, with today's defaults, and the grown one at 0.25 N m), then writes the stabilized counts with the
wall time and load average to ``experiments/results/region_maps.json`` and a small figure of the four labelled
maps to ``docs/img/region_maps.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
OLD_SWING_UP = {"controller": "swing_up", "k_energy": 5.0, "release_angle": 4.0}
"""The swing-up as it was: k_E = 5 and a latch that never releases (|phi2| wrapped never exceeds 4 rad)."""
MAPS = (  # name, title, gains (a file under experiments/results or a dict), u_max (N m), in the figure
    ("ndo_paper", "NDO-SMC, paper's gains", {"controller": "ndo_smc"}, 2.0, True),
    ("ndo_grown", "NDO-SMC, region-grown gains", "grow_region_ndo_smc_umax2.json", 2.0, True),
    ("swing_old", "swing-up hand-over as it was", OLD_SWING_UP, 0.25, True),
    ("swing_default", "swing-up hand-over, defaults", {"controller": "swing_up"}, 0.25, False),
    ("swing_grown", "swing-up hand-over, grown gains", "grow_region_swing_up_umax0.25.json", 0.25, True),
)


def run_map(name: str, gains, u_max: float, grid: int, out_root: Path) -> dict:
    from furuta_jax.cli import main

    out = out_root / name
    if isinstance(gains, dict):
        path = out_root / f"{name}.json"
        path.write_text(json.dumps(gains))
        shown = "GAINS.json"
    else:
        path = RESULTS / gains
        shown = str(path.relative_to(ROOT))
    args = ["map", "--gains", str(path), "--u-max", f"{u_max:g}", "--grid", str(grid), "--out", str(out), "--no-progress"]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    if main(args):
        raise RuntimeError(f"furuta-jax {' '.join(args)} failed")
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text())
    (controller, record), = summary["controllers"].items()
    return {"command": f"furuta-jax map --gains {shown} --u-max {u_max:g}" + ("" if grid == 128 else f" --grid {grid}"),
            **({"gains_json": gains} if isinstance(gains, dict) else {}), "controller": controller, "u_max_Nm": u_max, "counts": record["counts"],
            "stabilized_fraction": record["stabilized_fraction"], "n_points": record["n_points"], "wall_s": round(wall, 1),
            "loadavg_1min_before_after": [round(load, 2), round(os.getloadavg()[0], 2)], "npz": str(out / controller / "map.npz")}


def figure(records: dict, titles: dict, path: Path) -> None:
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from furuta_jax.maps.plots import STATUS_COLORS
    from furuta_jax.output.figure import subplots
    from furuta_jax.sim.simulation import STATUS_NAMES

    fig, axes = subplots(1, len(records), figsize=(3.0 * len(records), 2.9), squeeze=False, sharey=True)
    cmap = ListedColormap(STATUS_COLORS)
    norm = BoundaryNorm(np.arange(-0.5, len(STATUS_NAMES)), cmap.N)
    for ax, (name, rec) in zip(axes[0], records.items()):
        d = np.load(rec["npz"])
        ax.pcolormesh(d["x"], d["y"], d["status"].reshape(len(d["y"]), len(d["x"])), shading="nearest", cmap=cmap, norm=norm)
        ax.set_title(f"{titles[name]}\n{rec['u_max_Nm']:g} N m: {100 * rec['stabilized_fraction']:.1f} % stabilized", fontsize=8)
        ax.set_xlabel("arm angle phi1(0) (rad)", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0][0].set_ylabel("pendulum angle phi2(0) (rad)", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=72)


def main(argv=None) -> int:
    import jax

    jax.config.update("jax_enable_x64", True)
    p = argparse.ArgumentParser(prog="python -m experiments.region_maps", description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", type=int, default=128, help="points per axis (default 128, the map's default)")
    p.add_argument("--out", type=Path, default=ROOT / "results" / "region_maps", help="folder of the map runs")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    records = {}
    for name, title, gains, u_max, _ in MAPS:
        records[name] = run_map(name, gains, u_max, args.grid, args.out)
        print(f"{title}: {records[name]['counts']} ({records[name]['wall_s']} s)", file=sys.stderr)
    shown = {n: records[n] for n, *_, drawn in MAPS if drawn}
    figure(shown, {n: t for n, t, *_ in MAPS}, ROOT / "docs" / "img" / "region_maps.png")
    doc = {"grid": args.grid, "cpu_count": os.cpu_count(), "titles": {n: t for n, t, *_ in MAPS},
           "maps": {n: {k: v for k, v in r.items() if k != "npz"} for n, r in records.items()}}
    (RESULTS / "region_maps.json").write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
