"""The tuning step of test_multiprocess.py, shared by the test and its worker processes."""

import numpy as np

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.parametrization import Parametrization, gains_of, to_unconstrained

LOOSE = fj.StatusCriteria(settle_phi1=10.0, settle_phi2=1.5, settle_rate=100.0)


def problem_and_theta():
    """(Problem of 4 cases over 0.2 s, theta at the printed gains, parametrization)."""
    param = Parametrization.create("ndo_smc", K_start=paper.K)
    z0 = np.zeros((4, 4))
    z0[:, 0] = [0.1, -0.3, 0.5, 0.0]
    z0[:, 2] = [0.2, 0.1, -0.15, 0.3]
    plant = fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
    config = fj.SimConfig.fast(t_final=0.2, criteria=LOOSE)
    problem = obj.make_problem(fj.NdoSmc.paper(), plant, z0, [1.0, 0.0, 1.0, 1.0], config)
    return problem, to_unconstrained(gains_of(fj.NdoSmc.paper()), param), param
