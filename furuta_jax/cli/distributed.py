"""``furuta-jax`` as one of several processes (``jax.distributed``): the launcher.

Every process runs the same command line::

    python -m furuta_jax.cli.distributed map --out /shared/map --grid 1024

It joins the processes with :func:`jax.distributed.initialize` before JAX starts its
backend, then runs :func:`furuta_jax.cli.main.main` on the arguments. On SLURM, Open MPI
and the other clusters JAX detects, nothing else is needed (``srun python -m
furuta_jax.cli.distributed map ...``). Elsewhere set, for every process,

- ``FURUTA_JAX_COORDINATOR``: ``host:port`` of process 0 (reachable by all processes),
- ``FURUTA_JAX_NUM_PROCESSES``: the number of processes,
- ``FURUTA_JAX_PROCESS_ID``: this process's index, 0 .. N - 1.

CPU processes exchange their results through gloo collectives. Only process 0 writes
files (maps: its output folder; see the maps guide).
"""

from __future__ import annotations

import os
import sys
from typing import Mapping, Sequence

__all__ = ["initialize", "main"]

ENV = ("FURUTA_JAX_COORDINATOR", "FURUTA_JAX_NUM_PROCESSES", "FURUTA_JAX_PROCESS_ID")
"""The variables that name the processes where no cluster is detected."""


def initialize(env: Mapping[str, str] | None = None) -> None:
    """Join the processes (:func:`jax.distributed.initialize`), from ``env`` (default ``os.environ``).

    Raises ``ValueError`` naming the variable if only some of :data:`ENV` are set or a number is bad.
    Must run before any JAX computation in the process.
    """
    import jax

    env = os.environ if env is None else env
    given = [name for name in ENV if env.get(name)]
    kwargs = {}
    if given:
        missing = [name for name in ENV if name not in given]
        if missing:
            raise ValueError(f"{', '.join(missing)} must be set with {', '.join(given)}")
        try:
            n, i = int(env[ENV[1]]), int(env[ENV[2]])
        except ValueError:
            raise ValueError(f"{ENV[1]} and {ENV[2]} must be integers; got {env[ENV[1]]!r}, {env[ENV[2]]!r}") from None
        if n < 1 or not 0 <= i < n:
            raise ValueError(f"{ENV[2]} must be in 0 .. {ENV[1]} - 1 = {n - 1}; got {i}")
        kwargs = {"coordinator_address": env[ENV[0]], "num_processes": n, "process_id": i}
    try:  # CPU hosts need a collectives implementation; accelerators ignore it
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    except (AttributeError, ValueError):
        pass
    jax.distributed.initialize(**kwargs)


def main(argv: Sequence[str] | None = None) -> int:
    """Join the processes, then run the ``furuta-jax`` command ``argv`` (default ``sys.argv[1:]``)."""
    try:
        initialize()
    except ValueError as e:
        print(f"furuta-jax: {e}", file=sys.stderr)
        return 2
    from furuta_jax.cli.main import main as cli_main

    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    return cli_main()  # as the installed command: the process settings (devices, cache, fast loops)


if __name__ == "__main__":
    sys.exit(main())
