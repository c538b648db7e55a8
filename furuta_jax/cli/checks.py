"""Checks that run before any simulation: ``--out``, horizon caps, and option names in messages."""

from __future__ import annotations

import math
import os
import re
import sys
from pathlib import Path
from typing import Callable

from furuta_jax.cli.options import CliError, MAX_STEPS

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
    from furuta_jax.solvers import solver_named

    return solver_named(solver).dt  # the solver's own default step


def check_horizon(t_final: float, dt: float) -> int:
    """The number of steps ``t_final / dt``; ``CliError`` naming ``--t-final`` when above ``MAX_STEPS``."""
    n = t_final / dt
    if not math.isfinite(n) or n > MAX_STEPS:
        raise CliError(f"--t-final: {t_final:g} s at --dt {dt:g} s is {n:.3g} steps; at most {MAX_STEPS} steps "
                       f"(--t-final / --dt) are allowed: shorten --t-final or raise --dt")
    return int(round(n))


def sim_config(*, t_final: float, dt: float, solver: str = "rk4", rig=None, **extra):
    """THE one place the CLI builds a :class:`furuta_jax.sim.simulation.SimConfig` (validated).

    ``solver`` is the option's name (``"rk4"`` or ``"lawson_rk4"``); ``rig``: the run's
    :class:`furuta_jax.rig.RigSettings` (actuator, friction, sampling; None: off), checked
    against ``dt`` and ``t_final`` (``--ts``); ``extra`` holds further SimConfig fields. The
    step count is capped first (:func:`check_horizon`).
    """
    from furuta_jax.rig import RigSettings
    from furuta_jax.sim.simulation import SimConfig

    check_horizon(t_final, dt)
    rig = RigSettings() if rig is None else rig
    try:
        rig.validate(dt=dt, t_final=t_final)
    except ValueError as e:
        raise CliError(str(e)) from None
    extra.update(rig.sim_kwargs())
    return SimConfig(t_final=t_final, dt=dt, solver=solver, **extra).validate()


def _precheck(controllers, config, plant) -> None:
    """Raise the simulator's input errors (e.g. a step the solver's rule rejects for this
    controller on this plant) now, before any progress line."""
    import numpy as np

    from furuta_jax.sim.simulation import validate_inputs

    for controller in controllers:
        validate_inputs(controller, plant, np.zeros(4), config)


def rule_step(controllers, config, plant) -> float | None:
    """The step-size rule's step (s) when ``config``'s step is the solver's default and longer than the
    rule allows for these controllers on ``plant`` (a stiff tuned observer, a light plant); else None.

    Used where ``--dt`` was left out, so a gains file the default step cannot integrate runs at a step
    that can (never a longer one) instead of being refused."""
    from furuta_jax.sim.step_checks import check_step
    from furuta_jax.sim.stepsize import auto_dt

    if not type(config.solver).sized_by_rule:
        return None
    try:
        for controller in controllers:
            check_step(controller, plant, config)
        return None
    except ValueError:
        pass
    try:
        dt = auto_dt(controllers, plant, config.solver.name, config.t_final, actuator=config.actuator,
                     friction=config.friction, sampling=config.sampling, backlash=config.backlash)
    except ValueError:
        return None  # no step fits: the run's own check names the problem
    return dt if dt < config.dt else None


def warn_accuracy(controllers, config) -> None:
    """Warn (one ``warning:`` line in the CLI) for each controller the solver is known to
    integrate inaccurately (:func:`furuta_jax.sim.simulation.accuracy_warning`)."""
    import warnings

    from furuta_jax.sim.simulation import AccuracyWarning, accuracy_warning

    for controller in controllers:
        message = accuracy_warning(controller, config)
        if message:
            warnings.warn(message, AccuracyWarning, stacklevel=2)


_FIELD_OPTIONS = {  # API field names -> option names in CLI messages
    "t_final": "--t-final", "dt": "--dt", "solver": "--solver", "chunk_size": "--batch-size", "param_samples": "--param-samples",
    "learning_rate": "--learning-rate", "train_seed": "--seed", "heldout_seed": "--heldout-seed",
    "train_cases": "--train-cases", "heldout_cases": "--heldout-cases", "grad_mode": "--grad-mode",
    "checkpoint_every": "--checkpoint-every", "map_grid": "--map-grid", "steps": "--steps", "penalty": "--penalty",
    "clip": "--clip", "optimizer": "--optimizer", "schedule": "--schedule", "seed": "--seed", "spread": "--spread",
    "u_max": "--u-max", "slew_max": "--slew-rate", "slew_rate": "--slew-rate", "friction": "--friction",
    "Ts": "--ts", "encoder_counts": "--encoder-counts", "noise_std": "--noise-std",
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
    # --no-progress silences progress bars and notes; warnings ("warning: ...") always show.
    quiet = getattr(args, "no_progress", False)
    return lambda m: (quiet and not m.startswith("warning:")) or print(m, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- commands
