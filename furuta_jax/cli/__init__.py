"""Command-line interface: ``furuta-jax {reproduce,evaluate,map,tune,animate,excite,identify} ...``.

Every command takes the same simulation options where they apply (``--t-final``, ``--dt``,
``--solver``, ``--dtype``, ``--seed``, ``--config``, ``--no-progress``), with the same
meanings and defaults. Bad input ends with one line on stderr,
``furuta-jax <command>: error: <message naming the option>``, and exit status 2, before
any simulation runs; an output that cannot be written ends with 1; Ctrl-C (also during an
XLA compilation) ends with 130, SIGTERM with 143, with whole files only
(:mod:`furuta_jax._internal.interrupts`). Every JSON object written carries ``schema_version`` and
``furuta_jax_version`` (:func:`furuta_jax.output.io.stamped`).
"""

from furuta_jax.cli.checks import check_horizon, check_out, option_names, sim_config
from furuta_jax.cli.commands import COMMANDS
from furuta_jax.cli.main import main
from furuta_jax.cli.options import (MAX_GRID, MAX_PARAM_SAMPLES, MAX_SIMULATIONS, MAX_STEPS, MAX_TUNE_CASES,
                                    MAX_TUNE_STEPS, PROG, CliError, load_settings)
from furuta_jax.cli.parsers import build_parser

__all__ = ["main", "build_parser", "sim_config", "check_horizon", "check_out", "load_settings", "option_names",
           "CliError", "COMMANDS", "MAX_STEPS", "MAX_GRID", "MAX_SIMULATIONS", "MAX_TUNE_CASES", "MAX_TUNE_STEPS",
           "MAX_PARAM_SAMPLES", "PROG"]
