# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Tutorial: from the paper's IC-(1) to a controller of your own
#
# This page is a script in jupytext's percent format (`docs/tutorial.py`): run it as it is,
#
# ```bash
# python docs/tutorial.py                          # full horizons: 1.5 min of CPU (4 min on 2 busy cores)
# FURUTA_TUTORIAL_FAST=1 python docs/tutorial.py   # short horizons, what the test suite runs
# ```
#
# or open it as a notebook with `jupytext --to notebook docs/tutorial.py` (or in JupyterLab with the
# jupytext extension) and run it cell by cell. It writes everything into `tutorial_out/`
# (`FURUTA_TUTORIAL_OUT=DIR` moves it).
#
# You will reproduce the paper's first initial condition, read the written results back, write a
# controller of your own against the public base class, map its stability region on a small grid,
# tune the NDO-SMC's gains for a few steps and, last, watch the pendulum move.

# %%
import csv
import os
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)  # float64, before any array is made (the observer is stiff)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import furuta_jax as fj  # noqa: E402

FAST = os.environ.get("FURUTA_TUTORIAL_FAST") == "1"
OUT = Path(os.environ.get("FURUTA_TUTORIAL_OUT", "tutorial_out"))
OUT.mkdir(parents=True, exist_ok=True)
T_PAPER = 10.0 if FAST else 20.0  # horizon of the reproduction (s); the paper's is 20 s
print(f"float64: {jax.config.jax_enable_x64}, fast: {FAST}, writing into {OUT}/")

# %% [markdown]
# ## 1. Reproduce IC-(1)
#
# `furuta_jax.reproduce` is what `furuta-jax reproduce` runs. Its `table1` simulates every
# controller of the paper's Table 1 (NDO-SMC, the coupled SMC it is compared against, and an LQR
# baseline) from the paper's two initial conditions, IC-(1) and IC-(2), on the plant with the
# paper's parameter variations (+50 % m2, +10 % l1, l2, +5 % J1, J2) and under its disturbances.
# The fast solver (Lawson RK4 at dt = 1e-3 s) agrees with the RK4 reference to about 1e-5 on the
# NDO-SMC's indices at a fiftieth of the steps. (`reproduce(out_dir, opts)` does the same and also
# draws Figs. 3-6 and writes `report.md`, which checks the paper's claims.)

# %%
from furuta_jax.output import interop
from furuta_jax.model import paper  # noqa: E402
from furuta_jax.reproduce import ReproduceOptions, table1  # noqa: E402

opts = ReproduceOptions(t_final=T_PAPER, solver="lawson_rk4", dt=1e-3, sensitivity=False)
rows, results = table1(opts)  # rows: one per controller and IC; results: SimResult batches [IC-(1), IC-(2)]
for row in rows:
    if row["ic"] == "IC1":
        print(f"{row['controller']:12s} {row['status']:10s} ITSE(phi2) = {row['phi2']['ITSE']:.4g} rad^2 s^2  "
              f"(paper: {row['paper']['phi2']['ITSE'] if row['paper'] else '-'})  max |u| = {row['max_abs_u']:.3g} N m")

# %% [markdown]
# ## 2. Write the results and load them back
#
# `furuta_jax.output.interop` writes a (batched) `SimResult` as a CSV table with one row per trajectory
# (status, event time, the IAE, ITAE, ISE and ITSE of phi1 and phi2, torque statistics, final
# state), and a recorded trajectory with one row per time; both read back with any CSV reader
# (`pandas.read_csv` too).

# %%
(OUT / "paper").mkdir(exist_ok=True)
for name, result in results.items():
    interop.result_to_csv(result, OUT / "paper" / f"{name}.csv")
interop.trajectory_to_csv(results["ndo_smc"], OUT / "paper" / "ndo_smc_ic1_trajectory.csv", index=0)

with open(OUT / "paper" / "ndo_smc.csv", newline="") as f:
    ndo_rows = list(csv.DictReader(f))  # row 0: IC-(1), row 1: IC-(2)
with open(OUT / "paper" / "ndo_smc_ic1_trajectory.csv", newline="") as f:
    samples = list(csv.DictReader(f))
ic1_status = ndo_rows[0]["status"]
late = [abs(float(r["phi2"])) for r in samples if float(r["t"]) >= T_PAPER / 2]
print(f"NDO-SMC on IC-(1): {ic1_status}, ITSE(phi2) = {float(ndo_rows[0]['phi2_ITSE']):.4g} rad^2 s^2, "
      f"{len(samples)} samples, max |phi2| over the second half {max(late):.3g} rad")

# %% [markdown]
# ## 3. A controller of your own
#
# Every controller is a pytree dataclass behind the base class `fj.Controller`: a static law only
# implements `control(xc, z, t)` (xc: the internal state, empty here; z = [phi1, phi1dot, phi2,
# phi2dot] in rad and rad/s; t in s) and returns the arm torque in N m. Here: LQR state feedback
# whose torque saturates smoothly at `u_max`, u = -u_max tanh(K z / u_max). Its fields are JAX
# leaves, so it is `jit`-ed, `vmap`-ed and differentiated like the built-in ones.

# %%
@fj.pytree_dataclass
class SaturatedLqr(fj.Controller):
    """u = -u_max tanh(K z / u_max): LQR feedback that never asks for more than u_max (N m)."""

    K: jnp.ndarray  # (4,), N m per rad and per rad/s
    u_max: float = 5.0  # N m

    def control(self, xc, z, t):
        return -self.u_max * jnp.tanh(jnp.dot(self.K, z) / self.u_max)

    def sliding_variable(self, z):  # what the figures and the animation draw as sigma
        return jnp.dot(self.K, z)


plant, config = opts.plant(), opts.config(record=True)  # the varied plant and the run's settings
mine = SaturatedLqr(K=jnp.asarray(fj.paper_lqr_gain()), u_max=5.0)
ics = np.stack([paper.INITIAL_CONDITIONS["IC1"], paper.INITIAL_CONDITIONS["IC2"]])
res_mine = fj.simulate_batch(mine, plant, ics, config)  # both initial conditions in one vmapped call
for i, ic in enumerate(("IC-(1)", "IC-(2)")):
    print(f"saturated LQR on {ic}: {res_mine.status_names()[i]}, "
          f"ITSE(phi2) = {float(res_mine.metric('phi2', 'ITSE')[i]):.4g} rad^2 s^2, "
          f"max |u| = {float(res_mine.max_abs_u[i]):.3g} N m")

# %% [markdown]
# It catches IC-(1) with about a third of the NDO-SMC's peak torque, but loses IC-(2)
# (phi2(0) = 1.1 rad), which the NDO-SMC catches: the robustness the paper is about.
#
# Registering it under a name makes it available to everything in this process that takes
# controllers by name: `fj.make_controller("saturated_lqr", u_max=3.0)`, the map driver below,
# `furuta_jax.sim.evaluate` and `ReproduceOptions(extra_controllers=("saturated_lqr",))`. (A
# `furuta-jax` command is a new process: it knows the built-in names only.)

# %%
fj.register_controller(
    "saturated_lqr", lambda u_max=5.0: SaturatedLqr(K=jnp.asarray(fj.paper_lqr_gain()), u_max=u_max),
    label="saturated LQR", options=("u_max",), replace=True)
print(fj.controller_names())

# %% [markdown]
# ## 4. Map a small grid
#
# `furuta_jax.maps` labels every point of a grid of initial conditions over two states with the
# status of its trajectory (one batched, sharded simulation per chunk of points). A small grid
# over phi1(0) and phi2(0), the other two states at rest:

# %%
from furuta_jax import maps  # noqa: E402

GRID = 5 if FAST else 24
T_MAP = 5.0 if FAST else 10.0
spec = maps.MapSpec(grid=GRID, t_final=T_MAP, controller="saturated_lqr",
                    ranges={"phi1": (-1.0, 1.0), "phi2": (-1.2, 1.2)})  # rad
summary = maps.run_map(OUT / "map", spec, progress=False)  # writes map.npz, map.png and summary.json
m = maps.load_map(OUT / "map" / "saturated_lqr" / "map.npz")
labels = np.asarray(m["status_names"])[np.asarray(m["status"])]  # (ny, nx) names; row i is phi2(0) = m["y"][i]
fraction = float(np.mean(m["stabilized_fraction"]))
print(f"saturated LQR, {GRID} x {GRID} points, {T_MAP:g} s: stabilized fraction {fraction:.2f}")
symbol = {"stabilized": "o", "diverged": "x", "singular": "!", "nonfinite": "?", "unsettled": "~"}
for y, row in zip(m["y"][::-1], labels[::-1]):  # largest phi2(0) on top, phi1(0) from left to right
    print(f"phi2(0) = {y:+.2f} rad  " + " ".join(symbol[n] for n in row))

# %% [markdown]
# ## 5. Tune the NDO-SMC's gains for a few steps
#
# The `tuning` package minimises the mean weighted ITSE of phi1 and phi2 over a batch of cases
# (initial conditions and plant draws; a case that fails costs a large penalty) with optax,
# through the differentiable simulator. `TuneConfig` holds a run's settings; the objective and
# its gradient with respect to the (unconstrained, log-scale) gains are one jit-compiled call,
# so a few optimiser steps are a short loop. Here c1, c2 and gamma are tuned on IC-(1), IC-(2)
# and one random case. `tuning.tune(cfg, out_dir)` (or `furuta-jax tune --out DIR`) runs the
# whole loop with checkpoints, a held-out comparison and `tuned.json`; the experiments in
# `experiments/` and [the tuning guide](tuning.md) show what it finds.

# %%
import tuning  # noqa: E402
from furuta_jax.tuning.loop import build_problem  # noqa: E402

cfg = tuning.TuneConfig(tune=("c1", "c2", "gamma"), t_final=T_PAPER, chunk=1000, train_cases=1, heldout_cases=1,
                        include_paper_cases=True).validate()
train, _ = cfg.case_sets()
param = cfg.parametrization()
problem = build_problem(cfg, train)  # the objective over the training cases
optimizer = tuning.make_optimizer(cfg)  # Adam with clip_by_global_norm
theta = tuning.to_unconstrained(cfg.start_values(), param)
opt_state = optimizer.init(theta)
losses = []
for step in range(3 if FAST else 30):
    (loss, aux), grad = tuning.value_and_grad(theta, problem, param)
    losses.append(float(loss))
    failed = int(np.sum(np.asarray(aux.status) != fj.STATUS_NAMES.index("stabilized")))
    print(f"step {step}: loss {float(loss):.5g}, failed cases {failed}, |grad| {float(jnp.linalg.norm(grad)):.3g}")
    updates, opt_state = optimizer.update(grad, opt_state, theta)
    theta = theta + updates
gains = tuning.from_unconstrained(theta, param)
print("gains after the steps:", {k: round(float(v), 4) for k, v in gains.items()})

# %% [markdown]
# ## 6. Watch it move
#
# `furuta_jax.output.animation.animate` draws the arm and the pendulum in 3D for several controllers side by
# side, with time, u and sigma; each `SimResult` must have been recorded with `save_every`. Here:
# IC-(2) (phi2(0) = 1.1 rad), which the NDO-SMC catches and the coupled SMC does not.

# %%
import furuta_jax.output.animation as animation

# The IC-(2) members of the Table 1 batches, recorded every record_dt = 0.01 s: every 4th sample
# (0.04 s, 25 frames per second in real time) over the first T_ANIM seconds.
T_ANIM = 2.0 if FAST else 8.0
frames = slice(0, int(round(T_ANIM / opts.record_dt)) + 1, 4)


def ic2_movie_part(result):
    one = jax.tree_util.tree_map(lambda a: a[1], result)
    return one._replace(trajectory=jax.tree_util.tree_map(lambda a: a[frames], one.trajectory))


runs = {fj.controllers.registry.controller_label(name): ic2_movie_part(results[name]) for name in ("ndo_smc", "coupled_smc")}
movie = animation.animate(runs, OUT / "ic2.gif", params=plant, fps=25, dpi=60 if FAST else 80)
print(f"wrote {movie}")
