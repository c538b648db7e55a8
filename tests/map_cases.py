"""The small maps the map tests share (one compiled shape per controller and draw count)."""

import pytest

from furuta_jax import maps

LQR = maps.MapSpec(grid=4, t_final=4.0, controller="lqr", ranges={"phi1": (-0.4, 0.4), "phi2": (-1.4, 1.4)}, chunk_size=4)
"""Rows phi2 = -1.4, -0.47, 0.47, 1.4: a mix of stabilized and diverged points."""
LQR_ARGS = ["--controller", "lqr", "--grid", "4", "--t-final", "4", "--range", "phi1=-0.4:0.4", "--range", "phi2=-1.4:1.4",
            "--chunk-size", "4", "--no-progress"]


@pytest.fixture(scope="module")
def lqr_map():
    return maps.compute_map(LQR, "lqr", progress=False)
