"""Importing and using the package changes no process-wide JAX or matplotlib setting."""

import subprocess
import sys

_SCRIPT = r"""
import sys
import jax
import furuta_jax as fj
assert not jax.config.jax_enable_x64, "import switched x64 on"
from furuta_jax.reproduce import ReproduceOptions, table1
from furuta_jax.maps import MapSpec, compute_map, plot_map
r = compute_map(MapSpec(controller="lqr", grid=2, t_final=0.1), "lqr", progress=False)
plot_map(r, sys.argv[1])
import numpy as np
from furuta_jax.output.animation import animate
from furuta_jax.sim.result import SimResult, Trajectory
t = np.linspace(0, 0.2, 5)
z = np.stack([t, t, t, t], -1)
run = SimResult(np.array(0), np.array(np.nan), np.zeros((2, 4)), 0.0, 0.0, 0.0, z[-1], Trajectory(t, z, z, t, t))
animate({"a": run}, sys.argv[1] + ".gif", params=fj.FurutaParams.paper(), fps=10, dpi=20)
assert not jax.config.jax_enable_x64
assert "matplotlib.pyplot" not in sys.modules, "plotting imported pyplot (global figure state, backend)"
print("ok")
"""


def test_import_and_plotting_leave_global_settings_alone(tmp_path):
    proc = subprocess.run([sys.executable, "-W", "ignore", "-c", _SCRIPT, str(tmp_path / "m.png")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout.strip().endswith("ok"), proc.stderr[-2000:]
    assert (tmp_path / "m.png").stat().st_size > 1000
