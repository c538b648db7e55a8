"""Command-line interface: ``furuta-jax {reproduce,evaluate} ...``.

Bad input ends with one line on stderr and exit status 2; no traceback.
"""

from __future__ import annotations

import argparse
import sys
from typing import Callable, Sequence

__all__ = ["main", "build_parser"]

PROG = "furuta-jax"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too by default)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive(name: str) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number; got {text!r}") from None
        if not value > 0 or value != value or value == float("inf"):
            raise argparse.ArgumentTypeError(f"{name} must be finite and > 0; got {text}")
        return value

    return parse


def _add_sim_flags(p: argparse.ArgumentParser) -> None:
    from furuta_jax.simulation import DEFAULT_DT

    p.add_argument("--t-final", type=_positive("--t-final"), default=20.0, metavar="S", help="horizon in seconds (default: 20)")
    p.add_argument("--dt", type=_positive("--dt"), default=DEFAULT_DT, metavar="S",
                   help=f"RK4 step in seconds (default: {DEFAULT_DT:g}; must keep RK4 stable at the observer's stiffest pole)")


def build_parser() -> argparse.ArgumentParser:
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.observer import ASSIGNMENTS

    parser = _Parser(prog=PROG, description="Simulate, analyse and tune robust controllers of the rotational (Furuta) pendulum.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    rep = sub.add_parser("reproduce", help="reproduce the paper's Table 1 and Figs. 3-6 with a claims report",
                         description="Simulate NDO-SMC, coupled SMC and LQR on IC-(1) and IC-(2) and write table1.{json,csv,md}, "
                                     "fig3_ic1.png, fig4_ic2.png, fig5_estimates.png, fig6_phase.png and report.md.")
    rep.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    _add_sim_flags(rep)
    rep.add_argument("--omega", type=_positive("--omega"), default=DEFAULT_OMEGA, help=f"NDO-SMC boundary layer Omega of sat() (default: {DEFAULT_OMEGA:g})")
    rep.add_argument("--assignment", choices=ASSIGNMENTS, default="as_printed", help="observer gain assignment (default: as_printed)")
    rep.add_argument("--compensation", choices=COMPENSATIONS, default="consistent", help="disturbance compensation in u_eq (default: consistent)")
    rep.add_argument("--K", choices=("printed", "lqr"), default="printed", help="NDO-SMC sliding surface: the printed K or K_LQR of the printed Q, R (default: printed)")
    rep.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    rep.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off")
    rep.add_argument("--no-sensitivity", action="store_true", help="skip the interpretation-choice sensitivity table (faster)")

    ev = sub.add_parser("evaluate", help="evaluate a gain set on user-given cases (batched)",
                        description="Evaluate a controller configuration (GAINS.json) on cases (CASES.json) in one vmapped run "
                                    "and write one result per case to OUT.json.")
    ev.add_argument("--gains", required=True, metavar="GAINS.json", help='{"p1","p2","p3","p4","c1","c2","gamma"} and optionally "K", "Omega", "controller"')
    ev.add_argument("--cases", required=True, metavar="CASES.json", help='list of {"ic": [4 numbers], "scale": {"m2": 1.5, ...}, "disturbance": true}')
    ev.add_argument("--out", required=True, metavar="OUT.json", help="result file (written atomically)")
    _add_sim_flags(ev)
    ev.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="floating-point precision (default: float64)")
    _add_map_parser(sub)
    _add_tune_parser(sub)
    return parser


def _reproduce(args) -> None:
    from furuta_jax.reproduce import ReproduceOptions, reproduce

    opts = ReproduceOptions(t_final=args.t_final, dt=args.dt, Omega=args.omega, assignment=args.assignment,
                            compensation=args.compensation, K=args.K, variations=not args.nominal,
                            disturbance=not args.no_disturbance, sensitivity=not args.no_sensitivity)
    opts.config()  # validate dt / horizon before any work
    reproduce(args.out, opts, log=lambda m: print(m, file=sys.stderr))


def _evaluate(args) -> None:
    import jax.numpy as jnp

    from furuta_jax.evaluate import controller_from_gains, evaluate_cases
    from furuta_jax.io import read_json, write_json
    from furuta_jax.simulation import SimConfig

    gains = read_json(args.gains, "--gains")
    cases = read_json(args.cases, "--cases")
    controller = controller_from_gains(gains)
    config = SimConfig(t_final=args.t_final, dt=args.dt).validate()
    records = evaluate_cases(controller, cases, config, dtype=getattr(jnp, args.dtype))
    write_json(args.out, records)
    print(f"wrote {len(records)} result(s) to {args.out}", file=sys.stderr)


def _add_map_parser(sub) -> None:
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.maps import AXIS_NAMES, CONTROLLER_CHOICES, DEFAULT_CHUNK, DEFAULT_CHUNK_ACCELERATOR
    from furuta_jax.observer import ASSIGNMENTS
    from furuta_jax.simulation import FAST_DT, SOLVERS

    mp = sub.add_parser("map", help="stability-region map over a grid of initial conditions (batched, sharded)",
                        description="Label a grid over two initial states with the simulator status (stabilized, diverged, "
                                    "singular, nonfinite) and ITSE; write DIR/<controller>/map.npz and map.png and DIR/summary.json.")
    mp.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    mp.add_argument("--axes", default="phi1,phi2", metavar="X,Y", help=f"two of {', '.join(AXIS_NAMES)} (default: phi1,phi2)")
    mp.add_argument("--range", action="append", metavar="NAME=LO:HI",
                    help="axis range override, repeatable, e.g. phi2=-pi/2:pi/2 (defaults: phi1 [-pi, pi], phi2 [-pi/2, pi/2], rates [-10, 10] rad/s)")
    mp.add_argument("--fixed", action="append", metavar="NAME=VALUE", help="value of a non-axis state (default 0), repeatable")
    mp.add_argument("--grid", default="128", metavar="N", help="points per axis, N or NX,NY (default: 128)")
    mp.add_argument("--ic", action="append", metavar="IC", help="evaluate this IC list instead of a grid: IC1, IC2 or phi1,phi1dot,phi2,phi2dot (repeatable)")
    mp.add_argument("--controller", choices=CONTROLLER_CHOICES, default="ndo_smc", help="controller (default: ndo_smc)")
    mp.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    mp.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off")
    mp.add_argument("--t-final", type=_positive("--t-final"), default=10.0, metavar="S", help="horizon in seconds (default: 10)")
    mp.add_argument("--dt", type=_positive("--dt"), default=FAST_DT, metavar="S", help=f"step in seconds (default: {FAST_DT:g})")
    mp.add_argument("--solver", choices=SOLVERS, default="lawson_rk4", help="integrator (default: lawson_rk4; rk4 needs --dt 5e-5)")
    mp.add_argument("--omega", type=_positive("--omega"), default=DEFAULT_OMEGA, help=f"NDO-SMC boundary layer Omega (default: {DEFAULT_OMEGA:g})")
    mp.add_argument("--assignment", choices=ASSIGNMENTS, default="as_printed", help="observer gain assignment (default: as_printed)")
    mp.add_argument("--compensation", choices=COMPENSATIONS, default="consistent", help="disturbance compensation (default: consistent)")
    mp.add_argument("--K", choices=("printed", "lqr"), default="printed", help="NDO-SMC sliding surface (default: printed)")
    mp.add_argument("--param-samples", type=int, default=None, metavar="M", help="Monte-Carlo plant draws per point (default: none)")
    mp.add_argument("--spread", type=float, default=10.0, metavar="X", help="draws vary each of m2, l1, l2, J1, J2 uniformly by up to X %% (default: 10)")
    mp.add_argument("--seed", type=int, default=0, help="seed of the draws (default: 0)")
    mp.add_argument("--chunk-size", type=int, default=None, metavar="N",
                    help=f"simulations per chunk (default: {DEFAULT_CHUNK} per CPU device, {DEFAULT_CHUNK_ACCELERATOR} per GPU)")
    mp.add_argument("--resume", action="store_true", help="continue from the finished chunks in DIR")
    mp.add_argument("--no-progress", action="store_true", help="no progress bar")


def _map(args) -> None:
    from furuta_jax import maps

    spec = maps.MapSpec(
        axes=tuple(a.strip() for a in args.axes.split(",")), ranges=maps.parse_ranges(args.range),
        fixed=maps.parse_fixed(args.fixed), grid=maps.parse_grid(args.grid),
        ics=tuple(maps.parse_ic(t) for t in args.ic) if args.ic else None, controller=args.controller,
        variations=not args.nominal, disturbance=not args.no_disturbance, t_final=args.t_final, dt=args.dt,
        solver=args.solver, Omega=args.omega, assignment=args.assignment, compensation=args.compensation, K=args.K,
        param_samples=args.param_samples, spread=args.spread, seed=args.seed, chunk_size=args.chunk_size,
    ).validate()
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    summary = maps.run_map(args.out, spec, resume=args.resume, progress=not args.no_progress, log=log)
    fractions = ", ".join(f"{k} {100 * v:.1f} %" for k, v in summary["stabilized_fraction"].items())
    if summary["written"]:  # several hosts: process 0 writes
        log(f"wrote {args.out}/ in {summary['wall_s']:.1f} s; stabilized: {fractions}")


def _add_tune_parser(sub) -> None:
    from tuning.objective import GRAD_MODES
    from tuning.optimize import OPTIMIZERS, SCHEDULES
    from furuta_jax.simulation import SOLVERS

    tp = sub.add_parser("tune", help="tune the NDO-SMC gains by gradient descent (optax)",
                        description="Minimise the mean weighted ITSE over training cases (initial conditions x parameter draws) "
                                    "with optax, then compare paper vs tuned gains on training and held-out cases. Writes "
                                    "config.json, log.jsonl, checkpoint.json, tuned.json (an evaluate --gains file), "
                                    "comparison.md and loss.png into DIR. Settings: --config (JSON or TOML), then flags.")
    tp.add_argument("--out", required=True, metavar="DIR", help="output folder (created if missing)")
    tp.add_argument("--config", metavar="FILE", help="settings file, JSON or TOML (keys of tuning.TuneConfig)")
    tp.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.json (only --steps may change)")
    tp.add_argument("--tune", metavar="NAMES", help="comma-separated gains or groups: p1..p4,c1,c2,gamma,K1..K4,Omega,q1..q4,r; "
                                                    "groups p, switching, ndo_smc, K, lqr (default: ndo_smc)")
    tp.add_argument("--K", metavar="printed|lqr", help="starting sliding surface (default: printed)")
    tp.add_argument("--steps", type=int, metavar="N", help="optimiser steps (default: 50)")
    tp.add_argument("--lr", "--learning-rate", dest="learning_rate", type=float, metavar="X", help="learning rate, log-gain units (default: 0.05)")
    tp.add_argument("--optimizer", metavar="NAME", help=f"one of {', '.join(OPTIMIZERS)} (default: adam)")
    tp.add_argument("--schedule", metavar="NAME", help=f"one of {', '.join(SCHEDULES)} (default: constant)")
    tp.add_argument("--clip", type=float, metavar="X", help="clip_by_global_norm threshold (default: 10)")
    tp.add_argument("--grad-mode", metavar="MODE", help=f"one of {', '.join(GRAD_MODES)} (default: reverse)")
    tp.add_argument("--weight", action="append", metavar="NAME=X", help="objective weight: phi1, phi2 (> 0), effort, chattering (>= 0); repeatable")
    tp.add_argument("--penalty", type=float, metavar="X", help="loss of a failed case (default: 1e4)")
    tp.add_argument("--train-cases", type=int, metavar="N", help="training cases (default: 12, IC-(1) and IC-(2) included)")
    tp.add_argument("--heldout-cases", type=int, metavar="N", help="held-out cases (default: 16)")
    tp.add_argument("--seed", type=int, metavar="N", help="seed of the training cases (default: 0)")
    tp.add_argument("--heldout-seed", type=int, metavar="N", help="seed of the held-out cases (default: 1; must differ)")
    tp.add_argument("--t-final", type=float, metavar="S", help="horizon in seconds (default: 20)")
    tp.add_argument("--dt", type=float, metavar="S", help="step in seconds (default: 1e-3)")
    tp.add_argument("--solver", metavar="NAME", help=f"one of {', '.join(SOLVERS)} (default: lawson_rk4)")
    tp.add_argument("--chunk", type=int, metavar="N", help="steps per checkpointed chunk (default: 1000)")
    tp.add_argument("--checkpoint-every", type=int, metavar="N", help="steps between checkpoints (default: 10)")
    tp.add_argument("--map-grid", type=int, metavar="N", help="compare the stabilized fraction of an N x N map (default: 0, off)")
    tp.add_argument("--no-progress", action="store_true", help="no progress bar")


def _tune(args) -> None:
    from tuning.optimize import run_from_args

    run_from_args(args, log=lambda m: print(m, file=sys.stderr))


COMMANDS = {"reproduce": _reproduce, "evaluate": _evaluate, "map": _map, "tune": _tune}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a usage error (2, message already printed)
        return int(e.code or 0)
    try:
        COMMANDS[args.command](args)
    except ValueError as e:
        print(f"{PROG} {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted (files already written are complete)", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
