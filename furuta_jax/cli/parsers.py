"""The argument parser: one sub-command per command, shared options from :mod:`.options`."""

from __future__ import annotations

import argparse

from furuta_jax.cli.search_options import add_search_options
from furuta_jax.cli.options import (MAX_GRID, MAX_PARAM_SAMPLES, MAX_RIG_DRAWS, MAX_TUNE_CASES, MAX_TUNE_STEPS, PROG, _MAP_T_FINAL, _Parser,
                                    _T_FINAL, _add_common, _add_figure_options, _choice, _integer, _number, _text)

def build_parser() -> argparse.ArgumentParser:
    """The ``furuta-jax`` argument parser (one sub-command per command)."""
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.output.io import package_version
    from furuta_jax.controllers.observer import ASSIGNMENTS

    parser = _Parser(prog=PROG, description="Simulate, analyse and tune robust controllers of the rotational (Furuta) pendulum.")
    parser.add_argument("--version", action="version", version=f"{PROG} {package_version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    rep = sub.add_parser("reproduce", help="reproduce the paper's Table 1 and Figs. 3-6 with a claims report",
                         description="Simulate NDO-SMC, coupled SMC and LQR on IC-(1) and IC-(2) (batched; the fast plan by default, "
                                     "--reference for RK4 at 5e-05 s everywhere) and write table1.{json,csv,md}, fig3_ic1.png, "
                                     "fig4_ic2.png, fig5_estimates.png, fig6_phase.png (or .svg/.pdf with --format), the same at the stated budget "
                                     "(table1_budget.*, fig*_budget.png) and report.md.")
    _add_common(rep, out="DIR", t_final=_T_FINAL, solver_default="rk4",
                solver_help="one integrator for every run: lawson_rk4 (dt ~1e-3 s) or rk4 (dt <= 5e-5 s) (default: the "
                            "fast plan, Lawson RK4 where it is accurate and RK4 where it is not; see --reference)",
                dt_help="time step in seconds for every run (default: the fast plan's; 5e-05 with --reference or --solver rk4)")
    rep.add_argument("--reference", action="store_true",
                     help="the RK4 reference at --dt (default 5e-05 s) for every run (slow; default: the fast plan, "
                          "within a documented tolerance of it)")
    rep.add_argument("--omega", type=_number("--omega"), default=DEFAULT_OMEGA, metavar="X",
                     help=f"NDO-SMC boundary layer Omega of sat(), dimensionless (default: {DEFAULT_OMEGA:g})")
    rep.add_argument("--assignment", choices=ASSIGNMENTS, default="as_printed", help="observer gain assignment (default: as_printed)")
    rep.add_argument("--compensation", choices=COMPENSATIONS, default="consistent", help="disturbance compensation in u_eq (default: consistent)")
    rep.add_argument("--K", choices=("printed", "lqr"), default="printed", help="NDO-SMC sliding surface: the printed K or K_LQR of the printed Q, R (default: printed)")
    rep.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    rep.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off (default: on)")
    rep.add_argument("--no-sensitivity", action="store_true", help="skip the interpretation-choice and J2-closure sensitivity tables (default: computed)")
    rep.add_argument("--no-budget", action="store_true", help="skip Table 1 and Figs. 3-6 at the stated budget (2 N m, 1 ms, 4096 counts, noise; default: computed)")
    rep.add_argument("--controller", action="append", type=_text("--controller"), default=None, metavar="NAME",
                     help="a further registered controller (swing_up or your own) run on the same cases and added to "
                          "Table 1, repeatable (default: the paper's three only)")
    _add_figure_options(rep)

    ev = sub.add_parser("evaluate", help="evaluate a gain set on user-given cases (batched)",
                        description="Evaluate a controller configuration (GAINS.json) on cases (CASES.json) in one vmapped run "
                                    "and write one JSON object to OUT.json: schema_version, furuta_jax_version, inputs, "
                                    "config and results (one record per case with every metric).")
    ev.add_argument("--gains", default=None, type=_text("--gains"), metavar="GAINS.json",
                    help='{"controller": "ndo_smc" (default) | "coupled_smc" | "lqr" | "swing_up" | a registered name} and '
                         'the keys that apply to it: ndo_smc "p1","p2","p3","p4","c1","c2","gamma", "K", "Omega", '
                         '"assignment", "compensation"; lqr "K"; coupled_smc none; swing_up (from hanging, phi2 = pi) '
                         '"u_limit" (N m), "k_energy", "a_max", "k_p", "k_d", "e_target", "catch_angle", "catch_rate", '
                         '"catch_arm_rate", "release_angle", "observer" and the ndo_smc keys of its balancing law. Keys not given take the '
                         'design\'s value (the paper\'s, or the --preset redesign). A tuning result (tuned.json) or an '
                         'evaluate output works as it is. Default: the NDO-SMC\'s design')
    ev.add_argument("--cases", default=None, type=_text("--cases"), metavar="CASES.json",
                    help='list of {"ic": [phi1, phi1dot, phi2, phi2dot] (rad, rad/s), "scale": {"m2": 1.5, ...} '
                         '(factors of the nominal plant; default 1), "disturbance_scale": 1 (multiplier of the '
                         'disturbance, default 1; true/false work)}; or give --ic')
    ev.add_argument("--ic", action="append", metavar="IC",
                    help="a case from this initial condition instead of --cases: IC1, IC2 or phi1,phi1dot,phi2,phi2dot in "
                         "rad, rad/s (repeatable), on the paper's varied plant (--nominal: the nominal one) (default: none, --cases)")
    ev.add_argument("--nominal", action="store_true", help="with --ic: simulate the nominal plant (default: the paper's variations)")
    ev.add_argument("--no-disturbance", action="store_true", help="with --ic: switch the external disturbances off (default: on)")
    _add_common(ev, out="OUT.json", t_final=_T_FINAL, dtype=True)
    _add_map_parser(sub)
    _add_tune_parser(sub)
    _add_animate_parser(sub)
    from furuta_jax.cli.export_command import add_export_parser

    add_export_parser(sub)
    from furuta_jax.cli.bench import add_parsers as _add_bench_parsers

    _add_bench_parsers(sub)
    return parser


def _add_map_parser(sub) -> None:
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.maps import AXIS_NAMES, CONTROLLER_CHOICES, DEFAULT_CHUNK, DEFAULT_CHUNK_ACCELERATOR
    from furuta_jax.controllers.observer import ASSIGNMENTS

    mp = sub.add_parser("map", help="stability-region map over a grid of initial conditions (batched, sharded)",
                        description="Label a grid over two initial states with the simulator status (stabilized, diverged, "
                                    "singular, nonfinite) and ITSE; write DIR/<controller>/map.npz and map.png (or .svg/.pdf with --format) and DIR/summary.json.")
    _add_common(mp, out="DIR", t_final=_MAP_T_FINAL, seed="seed of the plant draws of --param-samples")
    _add_figure_options(mp)
    mp.add_argument("--axes", default="phi1,phi2", metavar="X,Y", help=f"two of {', '.join(AXIS_NAMES)} (default: phi1,phi2)")
    mp.add_argument("--range", action="append", metavar="NAME=LO:HI",
                    help="axis range override in rad or rad/s, repeatable, e.g. phi2=-pi/2:pi/2 "
                         "(defaults: phi1 [-pi, pi], phi2 [-pi/2, pi/2], rates [-10, 10] rad/s)")
    mp.add_argument("--fixed", action="append", metavar="NAME=VALUE", help="value of a non-axis state in rad or rad/s (default 0), repeatable")
    mp.add_argument("--grid", default="128", metavar="N", help=f"points per axis, N or NX,NY, 2 to {MAX_GRID} each (default: 128)")
    mp.add_argument("--ic", action="append", metavar="IC",
                    help="evaluate this IC list instead of a grid: IC1, IC2 or phi1,phi1dot,phi2,phi2dot in rad, rad/s (repeatable; default: the grid)")
    mp.add_argument("--controller", type=_text("--controller"), default=None, metavar="NAME",
                    help=f"a registered controller ({', '.join(CONTROLLER_CHOICES[:-1])}, swing_up or your own) or all "
                         "(the built-in three) (default: ndo_smc, or the one --gains names)")
    mp.add_argument("--gains", type=_text("--gains"), default=None, metavar="FILE",
                    help="map this controller and its gains: a GAINS.json, a tuning result (tuned.json) or an evaluate "
                         "output; gains it does not give take the design's (paper or --preset); replaces --omega, "
                         "--assignment, --compensation and --K")
    mp.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    mp.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off (default: on)")
    mp.add_argument("--omega", type=_number("--omega"), default=DEFAULT_OMEGA, metavar="X",
                    help=f"NDO-SMC boundary layer Omega, dimensionless (default: {DEFAULT_OMEGA:g})")
    mp.add_argument("--assignment", choices=ASSIGNMENTS, default="as_printed", help="observer gain assignment (default: as_printed)")
    mp.add_argument("--compensation", choices=COMPENSATIONS, default="consistent", help="disturbance compensation (default: consistent)")
    mp.add_argument("--K", choices=("printed", "lqr"), default="printed", help="NDO-SMC sliding surface (default: printed)")
    mp.add_argument("--param-samples", type=_integer("--param-samples", 1, MAX_PARAM_SAMPLES), default=None, metavar="M",
                    help="Monte-Carlo plant draws per point (default: none, the base plant only)")
    mp.add_argument("--spread", type=_number("--spread", positive=False), default=10.0, metavar="PCT",
                    help="draws vary each of m2, l1, l2, J1, J2 uniformly by up to PCT percent, in [0, 100) (default: 10)")
    mp.add_argument("--batch-size", "--chunk-size", dest="batch_size", type=_integer("--batch-size", 1), default=None, metavar="N",
                    help=f"simulations (points x draws) per batch, the unit of --resume (default: {DEFAULT_CHUNK} per CPU "
                         f"device, {DEFAULT_CHUNK_ACCELERATOR} per GPU; --chunk-size is an alias)")
    mp.add_argument("--resume", action="store_true", help="continue from the finished batches in DIR (default: start afresh)")


def _add_tune_parser(sub) -> None:
    from furuta_jax.tuning import GRAD_MODES, OPTIMIZERS, SCHEDULES
    from furuta_jax.tuning.reductions import REDUCTIONS

    tp = sub.add_parser("tune", help="tune the NDO-SMC gains by gradient descent (optax)",
                        description="Minimise a reduction (mean, CVaR or smooth max; --objective) over training cases (initial "
                                    "conditions x parameter draws, x rig draws with --rig-draws) of the per-case loss: J = w_phi1 ITSE(phi1) + w_phi2 "
                                    "ITSE(phi2) [rad^2 s^2] + w_effort int u^2 dt [N^2 m^2 s] + w_chattering TV(u)/T [N m/s] "
                                    "(--weight) when the case is stabilized, penalty (1 + log(1 + |z_end / z_settle|^2)) when "
                                    "not (--penalty; z_end: the state where it stopped, z_settle: the settle box), "
                                    "with optax from a batch of spread starts (--search), then compare paper vs tuned gains on training and held-out cases. Writes "
                                    "config.json, log.jsonl, checkpoint.json, tuned.json (an evaluate --gains file), "
                                    "comparison.md and loss.png (or .svg/.pdf with --format) into DIR. Settings: --config (TOML or JSON; option names "
                                    "or tuning.TuneConfig keys), then flags.")
    _add_common(tp, out="DIR", t_final=_T_FINAL, seed="seed of the training cases", tune=True)
    _add_figure_options(tp)
    tp.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.json of a --search adam run; only --steps and --checkpoint-every may change (default: start afresh)")
    add_search_options(tp)
    tp.add_argument("--tune", metavar="NAMES", help="comma-separated gains or groups: p1..p4,c1,c2,gamma,K1..K4,Omega,q1..q4,r; "
                                                    "groups p, switching, ndo_smc, K, lqr (default: ndo_smc)")
    tp.add_argument("--K", choices=("printed", "lqr"), help="starting sliding surface (default: printed)")
    tp.add_argument("--steps", type=_integer("--steps", 1, MAX_TUNE_STEPS), metavar="N", help="optimiser steps (default: 50)")
    tp.add_argument("--learning-rate", "--lr", dest="learning_rate", type=_number("--learning-rate"), metavar="X",
                    help="learning rate in log-gain units per step, > 0 and at most 10 (default: 0.05; --lr is an alias)")
    tp.add_argument("--optimizer", type=_choice("--optimizer", OPTIMIZERS), metavar="NAME", help=f"optimiser: one of {', '.join(OPTIMIZERS)} (default: adam)")
    tp.add_argument("--schedule", type=_choice("--schedule", SCHEDULES), metavar="NAME", help=f"learning-rate schedule: one of {', '.join(SCHEDULES)} (default: constant)")
    tp.add_argument("--clip", type=_number("--clip"), metavar="X", help="clip_by_global_norm threshold, > 0 (default: 10)")
    tp.add_argument("--grad-mode", type=_choice("--grad-mode", GRAD_MODES), metavar="NAME", help=f"differentiation mode: one of {', '.join(GRAD_MODES)} (default: reverse)")
    tp.add_argument("--weight", action="append", metavar="NAME=X",
                    help="objective weight; per case J = phi1 ITSE(phi1) + phi2 ITSE(phi2) (rad^2 s^2) + effort int u^2 dt "
                         "(N^2 m^2 s) + chattering TV(u)/T (N m/s); phi1, phi2 > 0, effort, chattering >= 0; repeatable "
                         "(default: phi1=1, phi2=1, effort=0, chattering=0)")
    tp.add_argument("--penalty", type=_number("--penalty"), metavar="X",
                    help="loss of a failed case: X (1 + log(1 + |z_end / z_settle|^2)), in the units of J, > 0 and at most 1e12 (default: 1e4)")
    tp.add_argument("--objective", type=_choice("--objective", REDUCTIONS), metavar="NAME",
                    help="reduction of the per-case losses: mean, cvar (mean of the worst --alpha fraction) or smoothmax "
                         "(T log mean exp(loss / T), T = --temperature) (default: mean)")
    tp.add_argument("--alpha", type=_number("--alpha"), metavar="A", help="CVaR fraction of worst cases, in (0, 1] (default: 0.25)")
    tp.add_argument("--temperature", type=_number("--temperature"), metavar="T",
                    help="smoothmax temperature in loss units (rad^2 s^2), > 0 (default: 100)")
    tp.add_argument("--rig-draws", type=_integer("--rig-draws", 0, MAX_RIG_DRAWS), metavar="D",
                    help="rig draws per training case: each case runs on D seeded (--seed) variations of the rig, so "
                         "--objective reduces over cases x rig draws; 0 <= D <= %d (default: 0, off)" % MAX_RIG_DRAWS)
    tp.add_argument("--friction-spread", type=_number("--friction-spread", positive=False), metavar="S",
                    help="with --rig-draws: each friction coefficient of --friction (or the preset's) times a factor "
                         "uniform in [1 - S, 1 + S] per draw, S in [0, 1] (default: 0)")
    tp.add_argument("--noise-seeds", action="store_true", default=None,
                    help="with --rig-draws: a sensor-noise seed per draw (needs --ts and --noise-std > 0); the "
                         "one-sample delay is drawn by --delay-fraction (default: the --noise-seed of the run)")
    tp.add_argument("--delay-fraction", type=_number("--delay-fraction", positive=False), metavar="P",
                    help="with --rig-draws: probability in [0, 1] that a draw applies each torque one sample late "
                         "(needs --ts, not --delay) (default: 0)")
    tp.add_argument("--train-cases", type=_integer("--train-cases", 1, MAX_TUNE_CASES), metavar="N",
                    help="training cases (default: 12, IC-(1) and IC-(2) included)")
    tp.add_argument("--heldout-cases", type=_integer("--heldout-cases", 1, MAX_TUNE_CASES), metavar="N", help="held-out cases (default: 16)")
    tp.add_argument("--heldout-seed", type=_integer("--heldout-seed", 0, 2**32 - 1), metavar="N",
                    help="seed of the held-out cases (default: 1; must differ from --seed)")
    tp.add_argument("--chunk-steps", "--chunk", dest="chunk_steps", type=_integer("--chunk-steps", 1), metavar="N",
                    help="time steps per checkpointed chunk of a simulation; must divide t_final / dt "
                         "(default: 100; --chunk is an alias)")
    tp.add_argument("--checkpoint-every", type=_integer("--checkpoint-every", 1), metavar="N",
                    help="optimiser steps between checkpoints (default: 10)")
    tp.add_argument("--map-grid", type=_integer("--map-grid", 0, MAX_GRID), metavar="N",
                    help="compare the stabilized fraction of an N x N map, 0 or >= 2 (default: 0, off)")


# ----------------------------------------------------------------------------- --config


_ANIMATE_T_FINAL = 5.0


def _add_animate_parser(sub) -> None:
    from furuta_jax.output.animation import MAX_PANELS
    from furuta_jax.controllers.registry import controller_names

    an = sub.add_parser("animate", help="animate the arm and pendulum in 3D, several controllers side by side (GIF/MP4)",
                        description="Simulate each controller from one initial state and write an animation (GIF with Pillow, "
                                    "or MP4 when ffmpeg is installed; chosen by the suffix of --out) of the arm and pendulum "
                                    "in 3D side by side, with the time, torque u and sliding variable sigma.")
    _add_common(an, out="FILE.gif", t_final=_ANIMATE_T_FINAL)
    an.add_argument("--ic", default="IC2", metavar="IC",
                    help="initial state: IC1, IC2 or phi1,phi1dot,phi2,phi2dot in rad, rad/s (default: IC2)")
    an.add_argument("--controller", nargs="+", type=_text("--controller"), default=None,
                    metavar="NAME", help=f"one to {MAX_PANELS} controllers side by side (space- or comma-separated), "
                                         f"of {', '.join(controller_names())} or your own registered ones "
                                         f"(default: ndo_smc coupled_smc, none with --gains)")
    an.add_argument("--gains", action="append", type=_text("--gains"), default=None, metavar="FILE",
                    help="a panel for this gains file (GAINS.json, a tuning result or an evaluate output), repeatable; "
                         "labelled by the file's name")
    an.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    an.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off (default: on)")
    an.add_argument("--fps", type=_integer("--fps", 1, 100), default=25, metavar="N", help="frames per second, 1 to 100 (default: 25)")
    an.add_argument("--dpi", type=_integer("--dpi", 10, 600), default=80, metavar="N",
                    help="resolution in dots per inch, 10 to 600 (default: 80; about 540 x 450 pixels for two controllers)")
    an.add_argument("--speed", type=_number("--speed"), default=1.0, metavar="X",
                    help="simulated seconds per second of video, > 0 (default: 1, real time)")
