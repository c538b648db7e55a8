"""Grow the stabilized region of the default map at a torque budget: a batched random search on the map's own runs.

    python -m experiments.grow_region --controller ndo_smc --u-max 2
    python -m experiments.grow_region --controller swing_up --u-max 0.25

Objective: the runs ``furuta-jax map --u-max U`` makes (``tuning.region.map_problem``: the default (phi1, phi2)
plane at rest, the paper's varied plant and disturbances, 10 s, the map's step and the controller's status
rules) on a coarse ``--grid`` x ``--grid`` version of the map, for a population of candidate gains in one
batch. Score (lower is better): ``-W_COUNT (stabilized count + smooth margin of the unsettled points) / N``, the
hard part being the map's count on that grid (``tuning.region.region_margin``); for ``swing_up`` plus the mean
time to balance over the horizon (the last time the state is outside the settle box; the horizon where it is not
stabilized) and (ITSE(phi1) + ITSE(phi2 wrapped)) / ``ITSE_SCALE`` (rad^2 s^2), so that at an equal count it
balances sooner with less error, and the mean final |phi1dot| over the settle rate, plus 5 times its excess over
0.7 at the worst stabilized point (at 0.25 N m the last points of the fine map to fail are balanced ones whose arm
still turns at the settle rate, 0.5 rad/s, at 10 s: the coarse map needs a margin there).

Search: our own batched random search (cross-entropy style; not the package's tuner): generation 0 is the start
gains and ``--population - 1`` log-normal draws around them; every next generation is drawn around the mean
of the best quarter in log coordinates with the spread shrunk by ``SHRINK``; the best candidate seen wins.
Writes ``experiments/results/grow_region_<controller>_umax<U>.json``, a gains file every command takes as is
(``furuta-jax map --gains FILE --u-max U``, ``evaluate --gains FILE``), with the search record under
``history`` and ``config`` (ignored by the commands).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "experiments" / "results"
SHRINK = 0.7
W_COUNT = 10.0
"""Weight of the region: one point of a 16 x 16 grid (0.039) outweighs 0.39 s of mean time to balance."""
ITSE_SCALE = 1000.0
SAVE_EVERY = 10  # steps between the saved samples of the swing-up's runs (time to balance, wrapped ITSE)

# Searched fields: name -> (log-spread of generation 1, "log" | "lin"); vectors spread per entry.
SPACES = {
    "ndo_smc": {"K": (0.5, "log"), "c1": (0.7, "log"), "c2": (0.7, "log"), "p": (0.5, "log")},
    "swing_up": {"k_energy": (0.5, "log"), "a_max": (0.4, "log"), "k_p": (0.5, "log"), "k_d": (0.5, "log"),
                 "e_target": (0.03, "lin"), "catch_angle": (0.25, "log"), "catch_rate": (0.3, "log"),
                 "catch_arm_rate": (0.4, "log"), "release_angle": (0.2, "log"), "balance.K": (0.3, "log")},
}


def spec_for(controller: str, u_max: float, grid: int, gains=None):
    from furuta_jax.maps import MapSpec
    from furuta_jax.rig import RigSettings

    return MapSpec(grid=grid, controller=controller, gains=gains, rig=RigSettings(u_max=u_max))


def encode(ctrl, fields):
    """Search coordinates of ``ctrl``'s fields: log |value| (sign kept apart) or the value."""
    from furuta_jax.tuning.region import field_value

    return encode_values({f: field_value(ctrl, f) for f in fields}, fields)


def decode(x, signs, fields):
    return {f: (signs[f] * np.exp(x[f]) if kind == "log" else x[f]) for f, (_, kind) in fields.items()}


def clamp(values, controller: str):
    if controller == "swing_up":
        values["release_angle"] = np.maximum(values["release_angle"], values["catch_angle"] * 1.2)
    return values


def score_fn(problem, controller: str, fields):
    from furuta_jax.sim.simulation import STABILIZED
    from furuta_jax.tuning.region import map_region, region_margin, replace_fields

    names = tuple(fields)
    crit = problem.config.criteria
    config = problem.config
    if controller == "swing_up":
        import dataclasses

        config = dataclasses.replace(config, save_every=SAVE_EVERY, early_exit=False)
    crit = problem.controller.status_criteria(crit)

    def run(values):
        pop = replace_fields(problem.controller, values)
        res = map_region(problem, pop, names, config)
        ok = res.status == STABILIZED
        margin = region_margin(res.status, res.final_z, res.t_event, config.t_final, crit)
        out = {"count": jnp.sum(ok, axis=1), "margin": jnp.mean(margin, axis=1),
               "itse_phi1": jnp.mean(jnp.where(ok, res.metrics[..., 0, 3], 0.0), axis=1)}
        score = -W_COUNT * out["margin"]
        if controller == "swing_up":
            tr = res.trajectory
            z = tr.z
            phi2 = jnp.pi - jnp.mod(jnp.pi - z[..., 2], 2.0 * jnp.pi)
            inside = (jnp.abs(phi2) <= crit.settle_phi2) & (jnp.maximum(jnp.abs(z[..., 1]), jnp.abs(z[..., 3])) <= crit.settle_rate)
            t = tr.t
            t_out = jnp.max(jnp.where(inside, 0.0, t + config.dt * SAVE_EVERY), axis=-1)
            t_bal = jnp.where(ok, jnp.minimum(t_out, config.t_final), config.t_final)
            dt_s = config.dt * SAVE_EVERY
            itse2 = jnp.sum(t * phi2**2, axis=-1) * dt_s
            out.update(t_balance=jnp.mean(t_bal, axis=1), t_balance_max=jnp.max(t_bal, axis=1),
                       itse_phi2=jnp.mean(jnp.where(ok, itse2, 0.0), axis=1))
            arm = jnp.abs(res.final_z[..., 1]) / crit.settle_rate
            out.update(final_arm_rate=jnp.mean(arm, axis=1), final_arm_rate_max=jnp.max(jnp.where(ok, arm, 0.0), axis=1))
            score = (score + out["t_balance"] / config.t_final + (out["itse_phi1"] + out["itse_phi2"]) / ITSE_SCALE
                     + out["final_arm_rate"] + 5.0 * jnp.maximum(out["final_arm_rate_max"] - 0.7, 0.0))
        out["score"] = score
        return out

    return jax.jit(run)


def search(controller: str, u_max: float, grid: int, population: int, generations: int, seed: int, log=print):
    from furuta_jax.tuning.region import field_value, map_problem

    problem = map_problem(spec_for(controller, u_max, grid))
    fields = SPACES[controller]
    start = problem.controller
    x0 = encode(start, fields)
    signs = {f: np.sign(np.asarray(field_value(start, f), float)) if kind == "log" else None for f, (_, kind) in fields.items()}
    run = score_fn(problem, controller, fields)
    rng = np.random.default_rng(seed)
    mean = {f: v.copy() for f, v in x0.items()}
    spread = {f: s for f, (s, _) in fields.items()}
    best, history = None, []
    for gen in range(generations):
        t0 = time.perf_counter()
        xs = [{f: mean[f] + spread[f] * rng.standard_normal(np.shape(mean[f])) for f in fields} for _ in range(population)]
        if gen == 0:
            xs[0] = {f: v.copy() for f, v in x0.items()}
        elif best is not None:
            xs[0] = {f: v.copy() for f, v in best["x"].items()}  # the best so far, re-scored with the batch
        vals = [clamp(decode(x, signs, fields), controller) for x in xs]
        xs = [encode_values(v, fields) for v in vals]
        batch = {f: jnp.asarray(np.stack([v[f] for v in vals])) for f in fields}
        out = {k: np.asarray(v) for k, v in run(batch).items()}
        order = np.argsort(out["score"])
        i = int(order[0])
        rec = {"generation": gen, "seconds": round(time.perf_counter() - t0, 1), "best_score": float(out["score"][i]),
               "best_count": int(out["count"][i]), "start_count": int(out["count"][0]) if gen == 0 else None,
               "max_count": int(out["count"].max()), **{k: float(v[i]) for k, v in out.items() if k not in ("score", "count")}}
        history.append(rec)
        log(json.dumps(rec))
        if best is None or out["score"][i] < best["score"]:
            best = {"score": float(out["score"][i]), "x": xs[i], "values": vals[i], "gen": gen,
                    **{k: float(v[i]) for k, v in out.items() if k != "score"}}
        if gen == 0:
            first = {k: float(v[0]) for k, v in out.items()}
        elite = order[: max(2, population // 4)]
        mean = {f: np.mean([xs[j][f] for j in elite], axis=0) for f in fields}
        spread = {f: s * SHRINK for f, s in spread.items()}
    return problem, best, first, history


def encode_values(values, fields):
    return {f: (np.log(np.abs(np.asarray(values[f], float))) if kind == "log" else np.asarray(values[f], float))
            for f, (_, kind) in fields.items()}


def gains_file(controller: str, values) -> dict:
    out = {"controller": controller}
    for f, v in values.items():
        v = np.asarray(v, float)
        f = f.removeprefix("balance.")  # a gains file gives the balance's NDO-SMC gains at the top level
        if f == "p":
            out.update({f"p{i + 1}": float(v[i]) for i in range(4)})
        else:
            out[f] = v.tolist() if v.ndim else float(v)
    return out


def grid_arg(text: str):
    from furuta_jax.maps.parse import parse_grid

    try:
        return parse_grid(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.grow_region", description=__doc__.split("\n\n")[0])
    p.add_argument("--controller", choices=tuple(SPACES), default="ndo_smc")
    p.add_argument("--u-max", type=float, default=2.0, help="torque limit (N m) of the map and the search")
    p.add_argument("--grid", type=grid_arg, default=16,
                   help="points per axis of the coarse map searched, N or NX,NY (default 16; the NDO-SMC's region does "
                        "not depend on phi1(0): 4,128 keeps the fine map's rows of phi2(0))")
    p.add_argument("--population", type=int, default=24, help="candidates per generation, one batch (default 24)")
    p.add_argument("--generations", type=int, default=5, help="generations (default 5)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="gains file written (default experiments/results/...)")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    problem, best, first, history = search(args.controller, args.u_max, args.grid, args.population, args.generations,
                                           args.seed, log)
    n = len(problem.ics)
    command = "python -m experiments.grow_region " + " ".join(argv if argv is not None else sys.argv[1:])
    doc = {**gains_file(args.controller, best["values"]),
           "config": {"command": command, "u_max_Nm": args.u_max, "grid": args.grid, "population": args.population,
                      "generations": args.generations, "seed": args.seed, "map": "default (phi1, phi2) plane, 10 s",
                      "search": "batched random search (cross-entropy style) of experiments/grow_region.py"},
           "history": history,
           "result": {"coarse_points": n, "start": {k: v for k, v in first.items()}, "best": {k: v for k, v in best.items() if k not in ("x", "values")},
                      "wall_s": round(time.perf_counter() - t0, 1), "loadavg_start_end": [list(load0), list(os.getloadavg())]}}
    out = args.out or RESULTS / f"grow_region_{args.controller}_umax{args.u_max:g}.json"
    tmp = Path(str(out) + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(out)
    log(f"coarse {args.grid}: start {int(first['count'])}/{n}, best {int(best['count'])}/{n}; wrote {out} "
        f"({doc['result']['wall_s']} s, load {os.getloadavg()[0]:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
