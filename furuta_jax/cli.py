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


COMMANDS = {"reproduce": _reproduce, "evaluate": _evaluate}


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
