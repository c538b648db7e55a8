"""Shared fixtures: float64 everywhere, one plant and config objects reused across files
so jit caches are shared (same static config -> no recompilation)."""

import gc

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

import furuta_jax as fj  # noqa: E402

# The imports' objects (JAX, SciPy, this package: some hundreds of thousands) out of the collector's
# sight and a larger youngest generation: with Python's defaults its full passes walk them all, ~5 %
# of a test file's CPU time (measured with gc.callbacks). Other thresholds than the command's
# (furuta_jax._internal.startup.GC_THRESHOLD), so the test of the command's settings still sees them change.
gc.freeze()
gc.set_threshold(20_000, 10, 10)

SHORT = fj.SimConfig(t_final=0.5)
"""Short RK4-reference horizon for unit tests (10 000 steps)."""

LONGEST_FILES = (
    "test_multiprocess.py", "test_tune_search.py", "test_simulation.py", "test_identify.py", "test_backlash.py",
    "test_device_script.py", "test_pytrees.py", "test_tune_rig_draws.py", "test_tuning.py", "test_tutorial.py",
    "test_sampled.py", "test_readme.py", "test_gradient_routes.py", "test_gradient_schedule.py",
    "test_region_map.py", "test_disturbances.py", "test_plugins.py", "test_export.py",
)
"""The files with the longest sums of test times on 2 cores, longest first (measured with
``--durations``); only their order of scheduling depends on this list."""


def pytest_configure(config):
    # ``--dist loadfile`` hands each worker one whole file at a time, by default the files with the
    # most tests first: a long file of few tests (the two-process tuning step) then starts last and
    # one worker runs it alone at the end. Keep the order of the collection instead (below).
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def pytest_collection_modifyitems(config, items):
    """The longest files first, then the others by their number of tests (most first), each file's
    tests in their order: the workers then finish close together."""
    rank = {name: i for i, name in enumerate(LONGEST_FILES)}
    count = {}
    for item in items:
        count[item.path] = count.get(item.path, 0) + 1
    items.sort(key=lambda item: (rank.get(item.path.name, len(rank)), -count[item.path], str(item.path)))


@pytest.fixture(scope="session")
def nominal():
    return fj.FurutaParams.paper()


@pytest.fixture(scope="session")
def varied(nominal):
    return nominal.scaled(fj.PAPER_VARIATION)


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(20181)


def _noise_level(f, x, step):
    """Moré and Wild's estimate of the rounding noise of f near x along ``step`` (absolute): from
    the k-th differences (k = 3..6) of 8 values spaced by the tiny ``step``, whose smooth part
    (|f^(k)| |step|^k) lies far under the rounding, sigma_k^2 = (k!)^2 / (2k)! mean((Delta^k f)^2)."""
    import math

    values = np.array([float(f(x + j * step)) for j in range(8)])
    sigma = [math.sqrt(math.factorial(k) ** 2 / math.factorial(2 * k) * np.mean(np.diff(values, k) ** 2))
             for k in range(3, 7)]
    return max(max(sigma), np.finfo(float).eps * np.max(np.abs(values)))


def _check_central_difference(grad, f, x, h, *, meaningful=1e-6, atol=0.0):
    """Assert ``grad`` (x's shape) is the gradient of the scalar ``f`` at ``x``, against central
    differences with a tolerance derived from the method, along each coordinate i (step h_i).

    D(h) = (f(x + h) - f(x - h)) / 2h = f' + c2 h^2 + c4 h^4 + O(h^6) + (r+ - r-) / 2h, with
    |r| <= 3 s (s: f's rounding noise, measured here, not assumed: another machine has its own).
    Richardson's R(h) = (4 D(h/2) - D(h)) / 3 cancels the h^2 term, leaving c4 h^4 / 4 and a
    rounding within (4 * 12 + 6) / 3 s / h for R(h/2) (D(h/4)'s is 12 s / h, D(h/2)'s 6 s / h).
    The truncation of R(h/2) is |R(h) - R(h/2)| / 15 (one h^4 term), so
    |grad - R(h/2)| <= 2 (|R(h) - R(h/2)| / 15 + 18 s / h) + eps |grad| + atol, the factor 2 for
    the truncation being an estimate. That bound must lie under ``meaningful`` max|R| (else h
    is badly chosen and the check could fail to see a wrong gradient); h ~ s^(1/5) (in x's scale) is best.
    """
    x = np.asarray(x, dtype=float)
    grad = np.asarray(grad, dtype=float).ravel()
    h = np.broadcast_to(np.asarray(h, dtype=float), x.shape).ravel()
    est, bound = np.empty(x.size), np.empty(x.size)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = 1.0
        e = e.reshape(x.shape)
        d = [(float(f(x + step * e)) - float(f(x - step * e))) / (2 * step) for step in h[i] / np.array([1, 2, 4])]
        coarse, fine = (4 * d[1] - d[0]) / 3, (4 * d[2] - d[1]) / 3
        noise = _noise_level(f, x, 1e-3 * h[i] * e)
        est[i] = fine
        bound[i] = 2 * (abs(coarse - fine) / 15 + 18 * noise / h[i]) + np.finfo(float).eps * abs(grad[i]) + atol
    assert np.all(bound <= meaningful * np.max(np.abs(est)) + atol), dict(estimate=est, bound=bound)
    assert np.all(np.abs(grad - est) <= bound), dict(grad=grad, estimate=est, error=grad - est, bound=bound)
    return est


@pytest.fixture(scope="session")
def check_central_difference():
    """:func:`_check_central_difference`: a gradient against Richardson-extrapolated central differences."""
    return _check_central_difference
