"""Argument types, the options every command shares, and ``--config`` settings files."""

from __future__ import annotations

import argparse
import math
import re
from typing import Any, Callable, Mapping, Sequence


PROG = "furuta-jax"

MAX_STEPS = 10_000_000
"""Most time steps (``--t-final / --dt``) of one simulation."""
MAX_GRID = 4096
"""Most map grid points per axis (``--grid``)."""
MAX_SIMULATIONS = 100_000_000
"""Most simulations (points x plant draws) of one map."""
MAX_TUNE_CASES = 100_000
"""Most training or held-out cases of one tuning run."""
MAX_RIG_DRAWS = 1000
"""Most rig draws per training case of one tuning run (``--rig-draws``)."""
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
    """An ``ArgumentParser`` whose errors are one line: ``furuta-jax <command>: error: <message>``, exit 2.

    Abbreviated options are refused (``--conf`` is not ``--config``): the settings file is read
    before parsing, by its full name, so an abbreviation would be silently ignored."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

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


def _friction(text: str) -> tuple[float, float, float, float]:
    values = [v.strip() for v in str(text).split(",")]
    try:
        numbers = tuple(float(v) for v in values)
    except ValueError:
        numbers = ()
    if len(numbers) != 4 or not all(math.isfinite(v) and v >= 0 for v in numbers):
        raise argparse.ArgumentTypeError(f"--friction must be four finite numbers >= 0, B1,TC1,B2,TC2 "
                                         f"(N m s/rad, N m, N m s/rad, N m); got {text!r}")
    return numbers


_friction.__name__ = "friction"


def _integer(option: str, lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer; got {text!r}") from None
        if abs(value) > 2**63 - 1:  # no count or seed is that large; it would overflow a 64-bit array later
            raise argparse.ArgumentTypeError(f"{option} must be an integer of at most 19 digits; got {len(str(abs(value)))} digits")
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
    from furuta_jax.sim.simulation import DEFAULT_DT, FAST_DT

    if solver_default is None:  # reproduce: the RK4 reference only
        return f"time step in seconds (default: {DEFAULT_DT:g}; RK4 must stay stable at the observer's stiffest pole)"
    return (f"time step in seconds (default: {FAST_DT:g} with lawson_rk4, or for evaluate the step-size rule's "
            f"shorter step where gains need it; for map the rule's step, at most 1e-2; {DEFAULT_DT:g} with rk4; "
            f"t_final / dt at most {MAX_STEPS} steps)")


def _add_common(p: argparse.ArgumentParser, *, out: str, t_final: float, solver: bool = True, dtype: bool = False,
                seed: str | None = None, tune: bool = False, solver_default: str = _FAST_SOLVER,
                solver_help: str | None = None, dt_help: str | None = None) -> None:
    """The options shared by the commands (``tune``: defaults ``None``, resolved by ``TuneConfig``;
    ``solver_help``/``dt_help``: a command's own texts, and then ``--solver`` defaults to ``None``)."""
    from furuta_jax.sim.simulation import SOLVERS

    none = tune  # tune must know which flags were given (they override --config and --resume)
    p.add_argument("--out", required=True, type=_text("--out"), metavar=out,
                   help="output file (written atomically)" if "." in out else "output folder (created if missing)")
    p.add_argument("--config", type=_text("--config"), metavar="FILE.toml",
                   help="settings file, TOML (.toml) or JSON: keys are the long option names (dashes or underscores); "
                        "flags given on the command line override it (default: none)")
    p.add_argument("--t-final", type=_number("--t-final"), default=None if none else t_final, metavar="S",
                   help=f"horizon in seconds (default: {t_final:g})")
    p.add_argument("--dt", type=_number("--dt"), default=None, metavar="S", help=dt_help or _dt_help(solver_default if solver else None))
    if solver:
        p.add_argument("--solver", choices=SOLVERS, default=None if none or solver_help else solver_default,
                       help=solver_help or f"integrator: lawson_rk4 (observer's stiff part exact, dt ~1e-3 s) or rk4 (the "
                                           f"reference, dt <= 5e-5 s) (default: {solver_default})")
    if dtype:
        p.add_argument("--dtype", choices=("float64", "float32"), default="float64", help="floating-point precision (default: float64)")
    if seed:
        p.add_argument("--seed", type=_integer("--seed", 0, 2**32 - 1), default=None if none else 0, metavar="N",
                       help=f"{seed} (integer >= 0; default: 0)")
    p.add_argument("--u-max", type=_number("--u-max"), default=None, metavar="N_M",
                   help="actuator torque limit in N m, > 0: the applied torque is clipped to it (default: unlimited)")
    p.add_argument("--slew-rate", type=_number("--slew-rate"), default=None, metavar="N_M_PER_S",
                   help="actuator slew-rate limit in N m/s, > 0 (default: unlimited)")
    p.add_argument("--friction", type=_friction, default=None, metavar="B1,TC1,B2,TC2",
                   help="joint friction of the plant: viscous B1 (N m s/rad) and Coulomb TC1 (N m) at the arm, "
                        "B2 and TC2 at the pendulum, each >= 0 (default: 0,0,0,0)")
    p.add_argument("--backlash", type=_number("--backlash", positive=False), default=None, metavar="RAD",
                   help="gear backlash between motor and arm: the full dead-band width in rad, >= 0, with a stiff "
                        "contact beyond it and a motor-side inertia (docs/rig.md; default: 0, none)")
    _add_rig(p, none=none)
    p.add_argument("--no-progress", action="store_true", help="no progress bar or progress lines on stderr; warnings still show (default: shown)")


def _add_figure_options(p: argparse.ArgumentParser) -> None:
    """``--format`` and ``--dpi`` of the commands that write figures (:class:`furuta_jax.output.figure.FigureOptions`)."""
    from furuta_jax.output.figure import DEFAULT_DPI, FIGURE_FORMATS

    p.add_argument("--format", dest="figure_format", type=_choice("--format", FIGURE_FORMATS), default="png",
                   metavar="FMT", help=f"file format of the figures: {', '.join(FIGURE_FORMATS)} (svg and pdf are vector "
                                       f"graphics for print) (default: png)")
    p.add_argument("--dpi", dest="figure_dpi", type=_integer("--dpi", 10, 1200), default=None, metavar="N",
                   help=f"figure resolution in dots per inch, 10 to 1200 (svg/pdf: of embedded images only) "
                        f"(default: {DEFAULT_DPI})")


def _figure_options(args):
    """The :class:`furuta_jax.output.figure.FigureOptions` of parsed arguments (png at the default dpi if absent)."""
    from furuta_jax.output.figure import FigureOptions

    return FigureOptions(getattr(args, "figure_format", None) or "png", getattr(args, "figure_dpi", None))


def _add_rig(p: argparse.ArgumentParser, *, none: bool) -> None:
    """The sampled-data and preset options (``furuta_jax.rig.RigSettings``); their combinations
    (``--delay`` needs ``--ts``, ...) are checked by ``RigSettings.validate``."""
    from furuta_jax.rig.presets import PRESETS

    p.add_argument("--ts", type=_number("--ts"), default=None, metavar="S",
                   help="sample period in seconds: sampled-data control with a zero-order hold, a multiple of --dt "
                        "and at most --t-final / 10 (default: continuous control)")
    p.add_argument("--delay", action="store_true", default=None if none else False,
                   help="apply each torque one sample late (requires --ts; default: no delay)")
    p.add_argument("--encoder-counts", type=_integer("--encoder-counts", 4), default=None, metavar="N",
                   help="encoder counts per revolution, >= 4: the angle readings are quantized (requires --ts; default: exact)")
    p.add_argument("--noise-std", type=_number("--noise-std", positive=False), default=None, metavar="RAD",
                   help="standard deviation of the Gaussian noise on each angle reading in rad, >= 0 (requires --ts; default: 0)")
    p.add_argument("--noise-seed", type=_integer("--noise-seed", 0, 2**32 - 1), default=None, metavar="N",
                   help="seed of the sensor noise (integer >= 0; default: 0)")
    p.add_argument("--velocity", type=_choice("--velocity", ("filter", "exact")), default=None,
                   help="velocities of the sampled loop: filter (filtered difference of the readings) or exact "
                        "(requires --ts; default: filter)")
    p.add_argument("--preset", type=_choice("--preset", tuple(PRESETS)), default=None, metavar="NAME",
                   help=f"simulate a real rig ({', '.join(PRESETS)}; docs/presets.md): its plant, motor, friction, "
                        f"encoder and sample period, and the controllers redesigned for it; flags override its values "
                        f"(default: the paper's plant)")
    p.add_argument("--input", type=_choice("--input", ("torque", "volts")), default=None, metavar="KIND",
                   help="what the motor's drive is given: torque (the drive cancels the back-EMF with the true arm "
                        "rate) or volts (as a real amplifier: the controller computes the voltage with its own arm-rate "
                        "estimate, held over the sample); needs a motor, e.g. --preset qube_servo2 (default: torque)")
    p.add_argument("--arm-inertia", type=_choice("--arm-inertia", ("rod-end", "published")), default=None, metavar="READING",
                   help="the preset's arm inertia: rod-end (the arm a rod about its end plus the pendulum's mass at the "
                        "tip; QUBE D11 = 4.02e-4 kg m^2) or published (as Quanser's linear model uses, D11 = 2.31e-4 "
                        "kg m^2); needs --preset (docs/presets.md; default: rod-end)")
    _add_plant(p)


def _add_plant(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--plant FILE.json``: a plant file (:mod:`furuta_jax.rig.plant_file`), e.g. written by ``identify``."""
    p.add_argument("--plant", dest="plant_file", type=_plant_path, default=None, metavar="FILE.json",
                   help=help or "simulate this plant file (e.g. DIR/plant.json written by identify): its plant (m2, l1, l2, J1, "
                        "J2) and joint friction, on the rig it names (motor, encoder, sample period), with the "
                        "controllers redesigned for it; replaces --preset (default: none)")


def _plant_path(text: str) -> str:
    from furuta_jax.rig.plant_file import is_plant_file

    if not is_plant_file(text):
        raise argparse.ArgumentTypeError(f"--plant must be a plant file ending in .json; got {text!r}")
    import os

    # recorded absolute, so a run folder resumes (and a gains file evaluates) from any working folder
    return os.path.abspath(text)


_plant_path.__name__ = "plant file"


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

    from furuta_jax.rig import RIG_KEYS
    from furuta_jax.tuning import TuneConfig

    return ({f.name for f in dataclasses.fields(TuneConfig)} - {"rig"}) | set(RIG_KEYS)


def load_settings(path: str) -> dict[str, Any]:
    """The settings of a ``--config`` file: TOML if it ends in ``.toml``, else JSON (``ValueError`` names ``--config``)."""
    from furuta_jax.output.io import read_json, read_text

    if str(path).lower().endswith(".toml"):
        import tomllib

        text = read_text(path, "--config")
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise CliError(f"--config: not valid TOML ({path}: {' '.join(str(e).split())})") from None
        except RecursionError:
            raise CliError(f"--config: {path} is nested too deeply") from None
        from furuta_jax.output.json_numbers import check_numbers

        check_numbers(data, "--config", path)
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
    if not argv or argv[0] not in ("reproduce", "evaluate", "map", "tune", "animate"):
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
