"""One process of the two-process tuning step in test_multiprocess.py (run as a script).

Joins the processes through the launcher's :func:`furuta_jax.cli.distributed.initialize`
(from ``FURUTA_JAX_*`` variables), evaluates the tuning objective and its gradient on the
cases split over both processes' devices, and (process 0) writes them as JSON to argv[1].
"""

import json
import sys

from furuta_jax.cli.distributed import initialize

initialize()

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

from tuning_step import problem_and_theta  # noqa: E402

from furuta_jax.tuning import objective as obj  # noqa: E402

problem, theta, param = problem_and_theta()
(value, aux), grad = obj.value_and_grad(theta, obj.shard_cases(problem), param)
from jax.experimental import multihost_utils  # noqa: E402

loss = multihost_utils.process_allgather(aux.loss, tiled=True)
if jax.process_index() == 0:
    with open(sys.argv[1], "w") as f:
        json.dump({"value": float(value), "grad": [float(g) for g in grad], "loss": [float(v) for v in loss],
                   "processes": jax.process_count(), "devices": jax.device_count()}, f)
