"""Command-line interface: ``furuta-jax {reproduce,evaluate,map,tune} ...``.

Every command takes the same simulation options where they apply (``--t-final``, ``--dt``,
``--solver``, ``--dtype``, ``--seed``, ``--config``, ``--no-progress``), with the same
meanings and defaults. Bad input ends with one line on stderr,
``furuta-jax <command>: error: <message naming the option>``, and exit status 2, before
any simulation runs; an output that cannot be written ends with 1; Ctrl-C (also during an
XLA compilation) ends with 130. Every JSON object written carries ``schema_version`` and
``furuta_jax_version`` (:func:`furuta_jax.io.stamped`).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

__all__ = ["main", "build_parser", "sim_config", "check_horizon", "check_out", "load_settings", "option_names",
           "CliError", "COMMANDS", "MAX_STEPS", "MAX_GRID", "MAX_SIMULATIONS", "MAX_TUNE_CASES", "MAX_TUNE_STEPS",
           "MAX_PARAM_SAMPLES"]

PROG = "furuta-jax"

MAX_STEPS = 10_000_000
"""Most time steps (``--t-final / --dt``) of one simulation."""
MAX_GRID = 4096
"""Most map grid points per axis (``--grid``)."""
MAX_SIMULATIONS = 100_000_000
"""Most simulations (points x plant draws) of one map."""
MAX_TUNE_CASES = 100_000
"""Most training or held-out cases of one tuning run."""
MAX_TUNE_STEPS = 1_000_000
"""Most optimiser steps of one tuning run."""
MAX_PARAM_SAMPLES = 1_000_000
"""Most Monte-Carlo plant draws per map point."""

_FAST_SOLVER = "lawson_rk4"
_T_FINAL = 20.0  # s, the default horizon of reproduce, evaluate and tune (map: 10 s)
_MAP_T_FINAL = 10.0


class CliError(ValueError):
    """Bad command-line input; the message already names the option."""


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line: ``furuta-jax <command>: error: <message>``, exit 2."""

    def error(self, message: str):
        m = re.match(r"argument ([^:]+): (.*)$", message, re.S)
        if m:  # "argument --dt: --dt must be ..." -> "--dt must be ..."; "argument --dt: invalid ..." -> "--dt: invalid ..."
            opt, rest = m.groups()
            opt = opt.split("/")[0]
            message = rest if rest.startswith(opt) else f"{opt}: {rest}"
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


# ----------------------------------------------------------------------------- argument types


def _number(option: str, *, positive: bool = True) -> Callable[[str], float]:
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number; got {text!r}") from None
        if not math.isfinite(value) or (positive and not value > 0):
            raise argparse.ArgumentTypeError(f"{option} must be finite{' and > 0' if positive else ''}; got {text}")
        return value

    parse.__name__ = "number"
    return parse


def _integer(option: str, lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer; got {text!r}") from None
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            span = f">= {lo}" if hi is None else (f"<= {hi}" if lo is None else f">= {lo} and <= {hi}")
            raise argparse.ArgumentTypeError(f"{option} must be an integer {span}; got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def _choice(option: str, allowed: Sequence[str]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if text not in allowed:
            raise argparse.ArgumentTypeError(f"{option} must be one of {list(allowed)}; got {text!r}")
        return text

    parse.__name__ = "choice"
    return parse


def _text(option: str) -> Callable[[str], str]:
    def parse(text: str) -> str:
        if not str(text).strip():
            raise argparse.ArgumentTypeError(f"{option} must not be empty")
        if "\x00" in text:
            raise argparse.ArgumentTypeError(f"{option} must not contain NUL characters")
        return text

    parse.__name__ = "text"
    return parse


# ----------------------------------------------------------------------------- shared options


def _dt_help(solver_default: str | None) -> str:
    from furuta_jax.simulation import DEFAULT_DT, FAST_DT

    if solver_default is None:  # reproduce: the RK4 reference only
        return f"time step in seconds (default: {DEFAULT_DT:g}; RK4 must stay stable at the observer's stiffest pole)"
    return (f"time step in seconds (default: {FAST_DT:g} with lawson_rk4, {DEFAULT_DT:g} with rk4; "
            f"t_final / dt at most {MAX_STEPS} steps)")


def _add_common(p: argparse.ArgumentParser, *, out: str, t_final: float, solver: bool = True, dtype: bool = False,
                seed: str | None = None, tune: bool = False) -> None:
    """The options shared by the commands (``tune``: defaults ``None``, resolved by ``TuneConfig``)."""
    from furuta_jax.simulation import SOLVERS

    none = tune  # tune must know which flags were given (they override --config and --resume)
    p.add_argument("--out", required=True, type=_text("--out"), metavar=out,
                   help="output file (written atomically)" if out.endswith(".json") else "output folder (created if missing)")
    p.add_argument("--config", type=_text("--config"), metavar="FILE.toml",
                   help="settings file, TOML (.toml) or JSON: keys are the long option names (dashes or underscores); "
                        "flags given on the command line override it (default: none)")
    p.add_argument("--t-final", type=_number("--t-final"), default=None if none else t_final, metavar="S",
                   help=f"horizon in seconds (default: {t_final:g})")
    p.add_argument("--dt", type=_number("--dt"), default=None, metavar="S", help=_dt_help(_FAST_SOLVER if solver else None))
    if solver:
        p.add_argument("--solver", choices=SOLVERS, default=None if none else _FAST_SOLVER,
                       help=f"integrator: lawson_rk4 (observer's stiff part exact, dt ~1e-3 s) or rk4 (the reference, "
                            f"dt <= 5e-5 s) (default: {_FAST_SOLVER})")
    if dtype:
        p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="floating-point precision (default: float64)")
    if seed:
        p.add_argument("--seed", type=_integer("--seed", 0, 2**32 - 1), default=None if none else 0, metavar="N",
                       help=f"{seed} (integer >= 0; default: 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines on stderr (default: shown)")


def build_parser() -> argparse.ArgumentParser:
    """The ``furuta-jax`` argument parser (four sub-commands)."""
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.io import package_version
    from furuta_jax.observer import ASSIGNMENTS

    parser = _Parser(prog=PROG, description="Simulate, analyse and tune robust controllers of the rotational (Furuta) pendulum.")
    parser.add_argument("--version", action="version", version=f"{PROG} {package_version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    rep = sub.add_parser("reproduce", help="reproduce the paper's Table 1 and Figs. 3-6 with a claims report",
                         description="Simulate NDO-SMC, coupled SMC and LQR on IC-(1) and IC-(2) with the RK4 reference and "
                                     "write table1.{json,csv,md}, fig3_ic1.png, fig4_ic2.png, fig5_estimates.png, "
                                     "fig6_phase.png and report.md.")
    _add_common(rep, out="DIR", t_final=_T_FINAL, solver=False)
    rep.add_argument("--omega", type=_number("--omega"), default=DEFAULT_OMEGA, metavar="X",
                     help=f"NDO-SMC boundary layer Omega of sat(), dimensionless (default: {DEFAULT_OMEGA:g})")
    rep.add_argument("--assignment", choices=ASSIGNMENTS, default="as_printed", help="observer gain assignment (default: as_printed)")
    rep.add_argument("--compensation", choices=COMPENSATIONS, default="consistent", help="disturbance compensation in u_eq (default: consistent)")
    rep.add_argument("--K", choices=("printed", "lqr"), default="printed", help="NDO-SMC sliding surface: the printed K or K_LQR of the printed Q, R (default: printed)")
    rep.add_argument("--nominal", action="store_true", help="simulate the nominal plant (default: the paper's parameter variations)")
    rep.add_argument("--no-disturbance", action="store_true", help="switch the external disturbances off (default: on)")
    rep.add_argument("--no-sensitivity", action="store_true", help="skip the interpretation-choice sensitivity table (faster; default: computed)")

    ev = sub.add_parser("evaluate", help="evaluate a gain set on user-given cases (batched)",
                        description="Evaluate a controller configuration (GAINS.json) on cases (CASES.json) in one vmapped run "
                                    "and write one JSON object to OUT.json: schema_version, furuta_jax_version, inputs, "
                                    "config and results (one record per case with every metric).")
    ev.add_argument("--gains", required=True, type=_text("--gains"), metavar="GAINS.json",
                    help='{"controller": "ndo_smc" (default) | "coupled_smc" | "lqr"} and the keys that apply to it: '
                         'ndo_smc "p1","p2","p3","p4","c1","c2","gamma" (required), "K", "Omega", "assignment", '
                         '"compensation"; lqr "K"; coupled_smc none')
    ev.add_argument("--cases", required=True, type=_text("--cases"), metavar="CASES.json",
                    help='list of {"ic": [phi1, phi1dot, phi2, phi2dot] (rad, rad/s), "scale": {"m2": 1.5, ...} '
                         '(factors of the nominal plant; default 1), "disturbance": true (default)}')
    _add_common(ev, out="OUT.json", t_final=_T_FINAL, dtype=True)
    _add_map_parser(sub)
    _add_tune_parser(sub)
    return parser


def _add_map_parser(sub) -> None:
    from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
    from furuta_jax.maps import AXIS_NAMES, CONTROLLER_CHOICES, DEFAULT_CHUNK, DEFAULT_CHUNK_ACCELERATOR
    from furuta_jax.observer import ASSIGNMENTS

    mp = sub.add_parser("map", help="stability-region map over a grid of initial conditions (batched, sharded)",
                        description="Label a grid over two initial states with the simulator status (stabilized, diverged, "
                                    "singular, nonfinite) and ITSE; write DIR/<controller>/map.npz and map.png and DIR/summary.json.")
    _add_common(mp, out="DIR", t_final=_MAP_T_FINAL, seed="seed of the plant draws of --param-samples")
    mp.add_argument("--axes", default="phi1,phi2", metavar="X,Y", help=f"two of {', '.join(AXIS_NAMES)} (default: phi1,phi2)")
    mp.add_argument("--range", action="append", metavar="NAME=LO:HI",
                    help="axis range override in rad or rad/s, repeatable, e.g. phi2=-pi/2:pi/2 "
                         "(defaults: phi1 [-pi, pi], phi2 [-pi/2, pi/2], rates [-10, 10] rad/s)")
    mp.add_argument("--fixed", action="append", metavar="NAME=VALUE", help="value of a non-axis state in rad or rad/s (default 0), repeatable")
    mp.add_argument("--grid", default="128", metavar="N", help=f"points per axis, N or NX,NY, 2 to {MAX_GRID} each (default: 128)")
    mp.add_argument("--ic", action="append", metavar="IC",
                    help="evaluate this IC list instead of a grid: IC1, IC2 or phi1,phi1dot,phi2,phi2dot in rad, rad/s (repeatable; default: the grid)")
    mp.add_argument("--controller", choices=CONTROLLER_CHOICES, default="ndo_smc", help="controller (default: ndo_smc)")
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
    from tuning import GRAD_MODES, OPTIMIZERS, SCHEDULES

    tp = sub.add_parser("tune", help="tune the NDO-SMC gains by gradient descent (optax)",
                        description="Minimise the mean weighted ITSE over training cases (initial conditions x parameter draws) "
                                    "with optax, then compare paper vs tuned gains on training and held-out cases. Writes "
                                    "config.json, log.jsonl, checkpoint.json, tuned.json (an evaluate --gains file), "
                                    "comparison.md and loss.png into DIR. Settings: --config (TOML or JSON; option names "
                                    "or tuning.TuneConfig keys), then flags.")
    _add_common(tp, out="DIR", t_final=_T_FINAL, seed="seed of the training cases", tune=True)
    tp.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.json; only --steps and --checkpoint-every may change (default: start afresh)")
    tp.add_argument("--tune", metavar="NAMES", help="comma-separated gains or groups: p1..p4,c1,c2,gamma,K1..K4,Omega,q1..q4,r; "
                                                    "groups p, switching, ndo_smc, K, lqr (default: ndo_smc)")
    tp.add_argument("--K", choices=("printed", "lqr"), help="starting sliding surface (default: printed)")
    tp.add_argument("--steps", type=_integer("--steps", 1, MAX_TUNE_STEPS), metavar="N", help="optimiser steps (default: 50)")
    tp.add_argument("--learning-rate", "--lr", dest="learning_rate", type=_number("--learning-rate"), metavar="X",
                    help="learning rate in log-gain units per step, > 0 (default: 0.05; --lr is an alias)")
    tp.add_argument("--optimizer", type=_choice("--optimizer", OPTIMIZERS), metavar="NAME", help=f"optimiser: one of {', '.join(OPTIMIZERS)} (default: adam)")
    tp.add_argument("--schedule", type=_choice("--schedule", SCHEDULES), metavar="NAME", help=f"learning-rate schedule: one of {', '.join(SCHEDULES)} (default: constant)")
    tp.add_argument("--clip", type=_number("--clip"), metavar="X", help="clip_by_global_norm threshold, > 0 (default: 10)")
    tp.add_argument("--grad-mode", type=_choice("--grad-mode", GRAD_MODES), metavar="NAME", help=f"differentiation mode: one of {', '.join(GRAD_MODES)} (default: reverse)")
    tp.add_argument("--weight", action="append", metavar="NAME=X",
                    help="objective weight: phi1, phi2 (> 0), effort, chattering (>= 0); repeatable (default: phi1=1, phi2=1)")
    tp.add_argument("--penalty", type=_number("--penalty"), metavar="X", help="loss of a failed case, > 0 (default: 1e4)")
    tp.add_argument("--train-cases", type=_integer("--train-cases", 1, MAX_TUNE_CASES), metavar="N",
                    help="training cases (default: 12, IC-(1) and IC-(2) included)")
    tp.add_argument("--heldout-cases", type=_integer("--heldout-cases", 1, MAX_TUNE_CASES), metavar="N", help="held-out cases (default: 16)")
    tp.add_argument("--heldout-seed", type=_integer("--heldout-seed", 0, 2**32 - 1), metavar="N",
                    help="seed of the held-out cases (default: 1; must differ from --seed)")
    tp.add_argument("--chunk-steps", "--chunk", dest="chunk_steps", type=_integer("--chunk-steps", 1), metavar="N",
                    help="time steps per checkpointed chunk of a simulation; must divide t_final / dt "
                         "(default: 1000; --chunk is an alias)")
    tp.add_argument("--checkpoint-every", type=_integer("--checkpoint-every", 1), metavar="N",
                    help="optimiser steps between checkpoints (default: 10)")
    tp.add_argument("--map-grid", type=_integer("--map-grid", 0, MAX_GRID), metavar="N",
                    help="compare the stabilized fraction of an N x N map, 0 or >= 2 (default: 0, off)")


# ----------------------------------------------------------------------------- --config


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[command]
    raise KeyError(command)


def _option_actions(sub: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """``{"t_final": action, "chunk_size": action, ...}``: every long option name (underscores) of ``sub``."""
    out = {}
    for action in sub._actions:
        for s in action.option_strings:
            if s.startswith("--") and s not in ("--help", "--config"):
                out[s[2:].replace("-", "_")] = action
    return out


def _tune_fields() -> set[str]:
    import dataclasses

    from tuning import TuneConfig

    return {f.name for f in dataclasses.fields(TuneConfig)}


def load_settings(path: str) -> dict[str, Any]:
    """The settings of a ``--config`` file: TOML if it ends in ``.toml``, else JSON (``ValueError`` names ``--config``)."""
    from furuta_jax.io import read_json, read_text

    if str(path).lower().endswith(".toml"):
        import tomllib

        text = read_text(path, "--config")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise CliError(f"--config: not valid TOML ({path}: {' '.join(str(e).split())})") from None
        except RecursionError:
            raise CliError(f"--config: {path} is nested too deeply") from None
    else:
        data = read_json(path, "--config")
    if not isinstance(data, Mapping):
        raise CliError(f"--config: {path} must hold an object/table of settings")
    return dict(data)


def _token_value(key: str, value: Any, path: str) -> str:
    if isinstance(value, bool) or value is None or isinstance(value, (dict, list)):
        raise CliError(f"--config: {key} in {path} must be a number or a string; got {type(value).__name__}")
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _config_tokens(command: str, sub: argparse.ArgumentParser, settings: Mapping[str, Any], path: str,
                   given: Sequence[str]) -> tuple[list[str], dict[str, Any]]:
    """argv tokens for the options in ``settings`` (flags in ``given`` win) and, for ``tune``, TuneConfig settings."""
    actions = _option_actions(sub)
    fields = _tune_fields() if command == "tune" else set()
    tokens: list[str] = []
    passthrough: dict[str, Any] = {}
    for raw, value in settings.items():
        key = str(raw).replace("-", "_")
        if command == "tune" and key in fields:
            passthrough[key] = value
            continue
        action = actions.get(key)
        if action is None:
            options = {a.option_strings[0][2:] for a in actions.values()}
            allowed = sorted(options | (fields - {o.replace("-", "_") for o in options}))
            raise CliError(f"--config: unknown setting(s) [{str(raw)!r}] in {path}; allowed: {allowed}")
        option = action.option_strings[0]
        if isinstance(action, (argparse._StoreTrueAction, argparse._VersionAction)):
            if not isinstance(value, bool):
                raise CliError(f"--config: {raw} in {path} must be true or false; got {value!r}")
            if value:
                tokens.append(option)
        elif isinstance(action, argparse._AppendAction):
            if any(g in action.option_strings for g in given):
                continue  # the command line replaces the file's list
            for item in value if isinstance(value, list) else [value]:
                tokens.append(f"{option}={_token_value(str(raw), item, path)}")
        else:
            if isinstance(value, list):
                value = ",".join(_token_value(str(raw), v, path) for v in value)
            tokens.append(f"{option}={_token_value(str(raw), value, path)}")
    return tokens, passthrough


def _with_config(parser: argparse.ArgumentParser, argv: list[str]) -> tuple[list[str], dict[str, Any], str | None]:
    """``argv`` with the ``--config`` file's settings inserted before the flags (which then override them)."""
    if not argv or argv[0] not in ("reproduce", "evaluate", "map", "tune"):
        return argv, {}, None
    command, rest = argv[0], argv[1:]
    path = None
    given = []
    for i, tok in enumerate(rest):
        if tok == "--":
            break
        if tok.startswith("--"):
            given.append(tok.split("=", 1)[0])
        if tok == "--config" and i + 1 < len(rest):
            path = rest[i + 1]
        elif tok.startswith("--config="):
            path = tok.split("=", 1)[1]
    if path is None or not path.strip():
        return argv, {}, None
    sub = _subparser(parser, command)
    try:
        tokens, passthrough = _config_tokens(command, sub, load_settings(path), path, given)
    except ValueError as e:
        sub.error(str(e))
    return [command, *tokens, *rest], passthrough, path


# ----------------------------------------------------------------------------- checks shared by the commands


def check_out(path: str, *, kind: str, option: str = "--out") -> Path:
    """Raise ``CliError`` unless ``path`` can be written: a file (``kind="file"``) or a folder (``kind="dir"``).

    Nothing is created: the nearest existing folder is checked with a temporary probe file.
    """
    import tempfile

    text = str(path)
    if not text.strip():
        raise CliError(f"{option} must not be empty")
    p = Path(text)
    if kind == "file":
        if text.endswith(os.sep) or p.is_dir():
            raise CliError(f"{option}: {text} is a directory; expected a file name like out.json")
        if p.exists() and not p.is_file():
            raise CliError(f"{option}: {text} exists and is not a regular file")
    elif p.exists() and not p.is_dir():
        raise CliError(f"{option}: {text} exists and is not a folder")
    probe_dir = p if (kind == "dir" and p.is_dir()) else None
    if probe_dir is None:
        for parent in p.absolute().parents:
            if parent.exists():
                if not parent.is_dir():
                    raise CliError(f"{option}: {parent} is a file, not a folder, so {text} cannot be created")
                probe_dir = parent
                break
            if parent.is_symlink():
                raise CliError(f"{option}: {parent} is a broken symbolic link")
    if probe_dir is None:
        raise CliError(f"{option}: no existing folder above {text}")
    try:
        with tempfile.TemporaryFile(dir=probe_dir):
            pass
    except OSError as e:
        raise CliError(f"{option}: cannot write in {probe_dir} ({e.strerror or e})") from None
    return p


def _default_dt(solver: str) -> float:
    from furuta_jax.simulation import DEFAULT_DT, FAST_DT

    return FAST_DT if solver == "lawson_rk4" else DEFAULT_DT


def check_horizon(t_final: float, dt: float) -> int:
    """The number of steps ``t_final / dt``; ``CliError`` naming ``--t-final`` when above ``MAX_STEPS``."""
    n = t_final / dt
    if not math.isfinite(n) or n > MAX_STEPS:
        raise CliError(f"--t-final: {t_final:g} s at --dt {dt:g} s is {n:.3g} steps; at most {MAX_STEPS} steps "
                       f"(--t-final / --dt) are allowed: shorten --t-final or raise --dt")
    return int(round(n))


def sim_config(*, t_final: float, dt: float, solver: str = "rk4", **extra):
    """THE one place the CLI builds a :class:`furuta_jax.simulation.SimConfig` (validated).

    ``solver`` is the option's name (``"rk4"`` or ``"lawson_rk4"``); ``extra`` holds further
    SimConfig fields. The step count is capped first (:func:`check_horizon`).
    """
    from furuta_jax.simulation import SimConfig

    check_horizon(t_final, dt)
    return SimConfig(t_final=t_final, dt=dt, solver=solver, **extra).validate()


def _precheck(controllers, config) -> None:
    """Raise the simulator's input errors (e.g. an unstable RK4 step) now, before any progress line."""
    import numpy as np

    from furuta_jax import simulation
    from furuta_jax.params import FurutaParams

    validate = getattr(simulation, "validate_inputs", None)
    if validate is None:
        return
    for controller in controllers:
        validate(controller, FurutaParams.paper(), np.zeros(4), config)


_FIELD_OPTIONS = {  # API field names -> option names in CLI messages
    "t_final": "--t-final", "dt": "--dt", "solver": "--solver", "chunk_size": "--batch-size", "param_samples": "--param-samples",
    "learning_rate": "--learning-rate", "train_seed": "--seed", "heldout_seed": "--heldout-seed",
    "train_cases": "--train-cases", "heldout_cases": "--heldout-cases", "grad_mode": "--grad-mode",
    "checkpoint_every": "--checkpoint-every", "map_grid": "--map-grid", "steps": "--steps", "penalty": "--penalty",
    "clip": "--clip", "optimizer": "--optimizer", "schedule": "--schedule", "seed": "--seed", "spread": "--spread",
}
_COMMAND_FIELDS = {"tune": {"chunk": "--chunk-steps"}, "map": {"Omega": "--omega", "K": "--K"},
                   "reproduce": {"Omega": "--omega", "K": "--K"}}


def option_names(message: str, command: str) -> str:
    """``message`` with API field names (``dt``, ``t_final``, ...) replaced by the option names (``--dt``, ...).

    Messages that already start with an option (``--gains: ...``) are returned unchanged. A field
    is replaced where it is the subject (at the start or after ``: `` / ``; ``); ``t_final`` and
    ``dt`` and names with an underscore (``train_seed``) anywhere; ``weights.phi1`` becomes ``--weight phi1``.
    """
    if message.startswith("-"):
        return message
    names = {**_FIELD_OPTIONS, **_COMMAND_FIELDS.get(command, {})}
    alt = "|".join(sorted(map(re.escape, names), key=len, reverse=True))
    message = re.sub(rf"(^|: |; )({alt})(?![\w\-\[.(])", lambda m: m.group(1) + names[m.group(2)], message)
    anywhere = "|".join(sorted((re.escape(k) for k in names if "_" in k or k == "dt"), key=len, reverse=True))
    message = re.sub(rf"(?<![\w\-.])({anywhere})(?![\w\-\[(])", lambda m: names[m.group(1)], message)
    message = re.sub(r"(?<![\w\-.])weights\.(phi1|phi2|effort|chattering)\b", r"--weight \1", message)
    if command == "tune" and message.startswith("unknown gain name"):
        message = "--tune: " + message
    return message


def _log(args) -> Callable[[str], None]:
    if getattr(args, "no_progress", False):
        return lambda _m: None
    return lambda m: print(m, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- commands


def _reproduce(args) -> None:
    from furuta_jax.reproduce import ReproduceOptions, reproduce

    dt = args.dt if args.dt is not None else _default_dt("rk4")
    sim_config(t_final=args.t_final, dt=dt, solver="rk4")
    opts = ReproduceOptions(t_final=args.t_final, dt=dt, Omega=args.omega, assignment=args.assignment,
                            compensation=args.compensation, K=args.K, variations=not args.nominal,
                            disturbance=not args.no_disturbance, sensitivity=not args.no_sensitivity)
    config = opts.config()  # validate dt / horizon before any work
    _precheck(opts.controllers().values(), config)
    check_out(args.out, kind="dir")
    reproduce(args.out, opts, log=_log(args))


def _evaluate(args) -> None:
    import jax.numpy as jnp

    from furuta_jax.evaluate import controller_from_gains, evaluate_cases, parse_cases
    from furuta_jax.io import package_version, read_json, write_json, SCHEMA_VERSION

    dt = args.dt if args.dt is not None else _default_dt(args.solver)
    config = sim_config(t_final=args.t_final, dt=dt, solver=args.solver)
    gains = read_json(args.gains, "--gains")
    cases = read_json(args.cases, "--cases")
    try:
        controller = controller_from_gains(gains)
    except ValueError as e:
        raise CliError(f"--gains: {e}") from None
    try:
        parse_cases(cases)
    except ValueError as e:
        raise CliError(f"--cases: {e}") from None
    _precheck([controller], config)
    check_out(args.out, kind="file")
    records = evaluate_cases(controller, cases, config, dtype=getattr(jnp, args.dtype))
    document = {
        "schema_version": SCHEMA_VERSION,
        "furuta_jax_version": package_version(),
        "inputs": {"gains_file": str(args.gains), "gains": gains, "cases_file": str(args.cases), "cases": cases},
        "config": {"t_final": args.t_final, "dt": dt, "solver": args.solver, "dtype": args.dtype,
                   "n_steps": config.n_steps},
        "results": records,
    }
    write_json(args.out, document)
    _log(args)(f"wrote {len(records)} result(s) to {args.out}")


def _map(args) -> None:
    from furuta_jax import maps

    dt = args.dt if args.dt is not None else _default_dt(args.solver)
    config = sim_config(t_final=args.t_final, dt=dt, solver=args.solver)
    grid = maps.parse_grid(args.grid)
    for n in (grid if isinstance(grid, tuple) else (grid,)):
        if n > MAX_GRID:
            raise CliError(f"--grid: at most {MAX_GRID} points per axis; got {n}")
    spec = maps.MapSpec(
        axes=tuple(a.strip() for a in args.axes.split(",")), ranges=maps.parse_ranges(args.range),
        fixed=maps.parse_fixed(args.fixed), grid=grid,
        ics=tuple(maps.parse_ic(t) for t in args.ic) if args.ic else None, controller=args.controller,
        variations=not args.nominal, disturbance=not args.no_disturbance, t_final=args.t_final, dt=dt,
        solver=args.solver, Omega=args.omega, assignment=args.assignment, compensation=args.compensation, K=args.K,
        param_samples=args.param_samples, spread=args.spread, seed=args.seed, chunk_size=args.batch_size,
    ).validate()
    n_points = len(spec.ics) if spec.ics is not None else spec.grid_shape[0] * spec.grid_shape[1]
    if n_points * spec.n_draws > MAX_SIMULATIONS:
        option = "--param-samples" if spec.n_draws > 1 else "--grid"
        raise CliError(f"{option}: {n_points} points x {spec.n_draws} plant draws is {n_points * spec.n_draws} "
                       f"simulations; at most {MAX_SIMULATIONS}")
    _precheck([spec.build_controller(name) for name in spec.controller_names()], config)
    check_out(args.out, kind="dir")
    if args.resume:
        _check_map_resume(spec, Path(args.out))
    log = _log(args)
    summary = maps.run_map(args.out, spec, resume=args.resume, progress=not args.no_progress, log=log)
    fractions = ", ".join(f"{k} {100 * v:.1f} %" for k, v in summary["stabilized_fraction"].items())
    if summary["written"]:  # several hosts: process 0 writes
        log(f"wrote {args.out}/ in {summary['wall_s']:.1f} s; stabilized: {fractions}")


def _check_map_resume(spec, out: Path) -> None:
    """Refuse ``--resume`` onto batches of another configuration now, before any progress line."""
    import json

    resolved = spec.resolved()
    for name in spec.controller_names():
        meta = out / name / "chunks" / "meta.json"
        if not meta.is_file():
            continue
        try:
            old = json.loads(meta.read_text(encoding="utf-8")).get("fingerprint")
        except (OSError, ValueError, AttributeError):
            continue  # unreadable: the map's own check decides
        if old != resolved.fingerprint(name):
            raise CliError(f"--resume: the batches in {meta.parent} were computed with another configuration; "
                           f"rerun without --resume or with the same options")


_TUNE_FLAGS = {"tune": "tune", "K": "K", "steps": "steps", "learning_rate": "learning_rate", "optimizer": "optimizer",
               "schedule": "schedule", "clip": "clip", "grad_mode": "grad_mode", "penalty": "penalty",
               "train_cases": "train_cases", "heldout_cases": "heldout_cases", "seed": "train_seed",
               "heldout_seed": "heldout_seed", "t_final": "t_final", "dt": "dt", "solver": "solver",
               "chunk_steps": "chunk", "checkpoint_every": "checkpoint_every", "map_grid": "map_grid"}
"""tune option dests -> ``tuning.TuneConfig`` fields."""


def _weights(items) -> dict[str, float]:
    out = {}
    for item in items or []:
        name, sep, value = str(item).partition("=")
        name = name.strip()
        if not sep or name not in ("phi1", "phi2", "effort", "chattering"):
            raise CliError(f"--weight must be NAME=VALUE with NAME in phi1, phi2, effort, chattering; got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise CliError(f"--weight {name} must be a number; got {value!r}") from None
        if not math.isfinite(out[name]):
            raise CliError(f"--weight {name} must be finite; got {value!r}")
    return out


def _tune_config(args):
    """The run's ``TuneConfig``: the --config file (or, with --resume, DIR/config.json), then the flags."""
    from furuta_jax.io import read_json
    from tuning import TuneConfig

    data: dict[str, Any] = dict(args.settings)
    if args.config is None and args.resume and (Path(args.out) / "config.json").is_file():
        data = read_json(Path(args.out) / "config.json", "--resume config")
    if "dt" not in data and args.dt is None and "solver" in data:
        data["dt"] = _default_dt(data["solver"])
    flags = {key: getattr(args, attr) for attr, key in _TUNE_FLAGS.items() if getattr(args, attr, None) is not None}
    if args.solver is not None and args.dt is None and "dt" not in data:
        flags["dt"] = _default_dt(args.solver)
    merged = {"t_final": TuneConfig.t_final, "dt": TuneConfig.dt, **data, **flags}
    if all(isinstance(merged[k], (int, float)) and not isinstance(merged[k], bool) and merged[k] > 0 for k in ("t_final", "dt")):
        check_horizon(float(merged["t_final"]), float(merged["dt"]))  # before TuneConfig counts the steps
    base = TuneConfig.from_dict(data, where=args.config or "config")
    weights = _weights(args.weight)
    if weights:
        flags["weights"] = {**base.weights, **weights}
    cfg = TuneConfig.from_dict({**base.as_dict(), **flags}, where="flags")
    for option, value, cap in (("--steps", cfg.steps, MAX_TUNE_STEPS), ("--train-cases", cfg.train_cases, MAX_TUNE_CASES),
                               ("--heldout-cases", cfg.heldout_cases, MAX_TUNE_CASES), ("--map-grid", cfg.map_grid, MAX_GRID),
                               ("--train-cases", cfg.hard_train_cases, MAX_TUNE_CASES),
                               ("--heldout-cases", cfg.hard_heldout_cases, MAX_TUNE_CASES)):
        if value > cap:  # the same caps as the flags, for values from --config or --resume
            raise CliError(f"{option} must be at most {cap}; got {value}")
    return cfg


def _tune(args) -> None:
    from tuning import tune

    cfg = _tune_config(args)
    sim_config(t_final=float(cfg.t_final), dt=float(cfg.dt), solver=cfg.solver, chunk=int(cfg.chunk), checkpoint=True)
    check_out(args.out, kind="dir")
    log = _log(args)
    command = "furuta-jax tune " + " ".join(args.argv) if getattr(args, "argv", None) else None
    tune(cfg, args.out, resume=args.resume, progress=not args.no_progress, log=log, command=command)
    log(f"wrote {Path(args.out) / 'tuned.json'}, comparison.md, loss.png")


COMMANDS = {"reproduce": _reproduce, "evaluate": _evaluate, "map": _map, "tune": _tune}
"""Command name -> function running it on the parsed arguments."""


# ----------------------------------------------------------------------------- Ctrl-C


class _Interrupts:
    """SIGINT bookkeeping of a CLI process: remembers a Ctrl-C and, if the main thread does not
    react within ``grace`` seconds (e.g. inside an XLA compilation), ends the process with 130."""

    def __init__(self):
        self.seen = False
        self.command = None

    def install(self, grace: float = 3.0) -> None:
        """Install the SIGINT handler and the watchdog (main thread of a CLI process only)."""
        import signal
        import socket
        import threading
        import time

        def handler(signum, frame):
            self.seen = True
            raise KeyboardInterrupt

        previous_hook = sys.unraisablehook

        def unraisable(info):
            # A Ctrl-C that lands in a callback whose exceptions Python ignores (e.g. JAX's gc
            # callback) would be printed as "Exception ignored" and lost: end the process instead.
            if info.exc_type is not None and issubclass(info.exc_type, KeyboardInterrupt):
                _hard_exit(130, _interrupted_message(self.command))
            previous_hook(info)

        try:
            signal.signal(signal.SIGINT, handler)
            sys.unraisablehook = unraisable
            r, w = socket.socketpair()
            w.setblocking(False)
            signal.set_wakeup_fd(w.fileno(), warn_on_full_buffer=False)
        except (ValueError, OSError):  # not the main thread, or no sockets: keep the default behaviour
            return
        self._sockets = (r, w)

        def watch():
            while True:
                data = r.recv(64)
                if not data:
                    return
                if signal.SIGINT in data:
                    self.seen = True
                    time.sleep(grace)
                    _hard_exit(130, _interrupted_message(self.command))

        threading.Thread(target=watch, name="furuta-jax-sigint", daemon=True).start()


def _interrupted_message(command: str | None) -> str:
    where = f"{PROG} {command}" if command else PROG
    return f"{where}: interrupted (files already written are complete)"


def _hard_exit(code: int, message: str | None = None) -> None:
    """Flush, print ``message`` and end the process now (no interpreter or XLA teardown)."""
    try:
        if message:
            sys.stderr.write(message + "\n")
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


# ----------------------------------------------------------------------------- entry point


def _enable_x64() -> None:
    import jax

    jax.config.update("jax_enable_x64", True)


def _run(argv: list[str], interrupts: _Interrupts) -> int:
    _enable_x64()  # before any computation: float64 is the CLI's default precision
    parser = build_parser()
    command = argv[0] if argv and argv[0] in COMMANDS else None
    interrupts.command = command
    try:
        full, settings, _path = _with_config(parser, argv)
        args, extras = parser.parse_known_args(full)
        if extras:  # reported by the sub-command's parser: "furuta-jax map: error: ..."
            _subparser(parser, args.command).error(f"unrecognized arguments: {' '.join(extras)}")
    except SystemExit as e:  # --help / --version (0) or a usage error (2, message already printed)
        return int(e.code or 0) if not isinstance(e.code, str) else 2
    args.settings = settings
    args.argv = list(argv[1:])
    sub = _subparser(parser, args.command)
    try:
        from furuta_jax.io import stamped

        with stamped():  # every JSON object the command writes carries schema_version and the package version
            COMMANDS[args.command](args)
    except ValueError as e:
        if interrupts.seen:
            raise KeyboardInterrupt from e
        text = " ".join(option_names(str(e), args.command).split())
        sys.stdout.flush()
        print(f"{sub.prog}: error: {text}", file=sys.stderr, flush=True)
        return 2
    except OSError as e:
        if interrupts.seen:
            raise KeyboardInterrupt from e
        print(f"{sub.prog}: error: {e.filename or '--out'}: {e.strerror or e}", file=sys.stderr, flush=True)
        return 1
    except RecursionError:
        print(f"{sub.prog}: error: input nested too deeply", file=sys.stderr, flush=True)
        return 2
    except Exception as e:  # a Ctrl-C that a library turned into another exception is still an interrupt
        if interrupts.seen:
            raise KeyboardInterrupt from e
        raise
    if interrupts.seen:  # a Ctrl-C that some library swallowed (e.g. inside a gc callback) still ends with 130
        raise KeyboardInterrupt
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``furuta-jax`` with ``argv`` (default ``sys.argv[1:]``) and return the exit status.

    0: success; 1: an output could not be written; 2: bad input (one line on stderr);
    130: interrupted (Ctrl-C). Called without ``argv`` (the installed command), an interrupt
    ends the process at once with status 130, skipping the teardown of XLA's threads.
    """
    process = argv is None
    argv = list(sys.argv[1:] if argv is None else argv)
    interrupts = _Interrupts()
    if process:
        interrupts.install()
    try:
        return _run(argv, interrupts)
    except KeyboardInterrupt:
        message = _interrupted_message(interrupts.command)
        if process:
            _hard_exit(130, message)
        print(message, file=sys.stderr, flush=True)
        return 130


if __name__ == "__main__":
    sys.exit(main())
