"""Calling the CLI in-process from tests."""

from furuta_jax.cli import main


def run_cli(args):
    try:
        return main(args)
    except SystemExit as e:  # argparse-level errors
        return e.code
