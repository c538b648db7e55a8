"""The batched objective's value program: the fused route and the split over devices give each candidate's own loss."""

import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.batch_value import fused_pays, value_program
from furuta_jax.tuning.config import TuneConfig
from furuta_jax.tuning.parametrization import to_unconstrained
from furuta_jax.tuning.search import spread_starts

jax.config.update("jax_enable_x64", True)

SETTINGS = {"tune": ["switching"], "train_cases": 2, "heldout_cases": 1, "t_final": 0.5, "include_paper_cases": False,
            "cases": {"phi1_max": 0.3, "phi2_max": 0.2, "rate_max": 0.1}}


def _problem():
    from furuta_jax.tuning.loop import build_problem

    cfg = TuneConfig.from_dict(SETTINGS)
    train, _ = cfg.case_sets()
    param = cfg.parametrization()
    theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
    return param, build_problem(cfg, train), theta0


@pytest.fixture(scope="module")
def tiny():
    return _problem()


def test_value_is_each_candidates_objective(tiny):
    param, problem, theta0 = tiny
    starts = spread_starts(theta0, 0.3, 3, seed=2)
    loss, status = value_program(problem, param)(starts)
    assert loss.shape == (3,) and status.shape == (3, 2)
    for i, s in enumerate(starts):
        one, aux = obj.objective_value(s, problem, param)
        assert loss[i] == pytest.approx(float(one), rel=1e-12)
        np.testing.assert_array_equal(status[i], np.asarray(aux.status))


@pytest.mark.slow
def test_the_fused_route_gives_the_plain_programs_losses(tiny):
    """32 candidates x 2 cases (64 lanes) over 1000 calls of 500 steps pay for fusion, one call does not;
    both routes give the same losses to rounding."""
    param, problem, theta0 = tiny
    starts = spread_starts(theta0, 0.3, 32, seed=4)
    assert fused_pays(problem, 32, 1000, 1) and not fused_pays(problem, 32, 1, 1)
    before = obj.TRACES["batch_value"]
    fused, _ = value_program(problem, param, calls=1000, devices=jax.local_devices()[:1])(starts)
    plain, _ = value_program(problem, param, calls=1, devices=jax.local_devices()[:1])(starts)
    assert obj.TRACES["batch_value"] - before == 2  # two programs: the fused one and the plain one
    np.testing.assert_allclose(fused, plain, rtol=1e-12)


_SPLIT = r"""
import json, sys
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
from tests.test_tune_batch_value import _problem
from furuta_jax.tuning.batch_value import value_program
from furuta_jax.tuning.search import spread_starts

assert jax.device_count() == 2, jax.devices()
param, problem, theta0 = _problem()
starts = spread_starts(theta0, 0.3, 5, seed=5)  # 5 candidates on 2 devices: padded to 6
two = value_program(problem, param)(starts)
one = value_program(problem, param, devices=jax.local_devices()[:1])(starts)
print(json.dumps({"two": two[0].tolist(), "one": one[0].tolist(), "status_equal": bool((two[1] == one[1]).all())}))
"""


@pytest.mark.slow
def test_split_over_two_cpu_devices_matches_one_device():
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu",
           "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-c", _SPLIT], env=env, capture_output=True, text=True, timeout=600, cwd=root)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["status_equal"] and len(got["two"]) == 5
    np.testing.assert_allclose(got["two"], got["one"], rtol=1e-12)
