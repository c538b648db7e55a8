"""The single-trajectory fast paths: the XLA:CPU small-loop option (furuta_jax.cli.xla_setup), which
``import furuta_jax`` turns on in a fresh process, gives the same results, and simulate()'s per-call
work (step-size check, dtype casts) is skipped only where it may be."""

import inspect
import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.sim import step_checks
from furuta_jax.cli import xla_setup
from furuta_jax._internal.pytree import cast_floats

ROOT = Path(__file__).resolve().parents[1]
CFG = fj.SimConfig.fast(t_final=0.5)
ICS = np.array([fj.paper.IC1, fj.paper.IC2, [0.0, 0.0, 1.5, 0.0]])

_CHILD = """
import json, sys
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
import furuta_jax as fj  # no call of enable_fast_loops: the import decides
ctrl, plant = fj.NdoSmc.paper(), fj.FurutaParams.paper().scaled(fj.PAPER_VARIATION)
cfg = fj.SimConfig.fast(t_final=0.5)
z = np.array(json.loads(sys.argv[1]))
r = fj.simulate_batch(ctrl, plant, z, cfg)
one = fj.simulate(ctrl, plant, z[0], cfg)
print("RESULT " + json.dumps({"flags": __import__("os").environ.get("XLA_FLAGS", ""), "status": np.asarray(r.status).tolist(),
      "metrics": np.asarray(r.metrics).tolist(), "one": np.asarray(one.metrics).tolist(), "hoisted": _hoisted(fj, ctrl, plant, z[0], cfg)}))
"""


def _hoisted(fj, ctrl, plant, z0, cfg):
    """True where the simulation loop of ``rollout`` compiled as one XLA "small call" (the option's effect)."""
    import jax

    f = jax.jit(lambda z: fj.rollout(ctrl, plant, z, cfg).metrics)
    return "xla_cpu_small_call" in f.lower(jax.numpy.asarray(z0)).compile().as_text()


_FLAGS_AFTER_IMPORT = """
import os, sys
if sys.argv[1] == "started":
    import jax
    jax.numpy.zeros(1).block_until_ready()  # the backend runs before the package is imported
import furuta_jax
print("RESULT " + os.environ.get("XLA_FLAGS", ""))
"""


def _child(script: str, *args: str, stderr: list | None = None, **env_vars: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "FURUTA_JAX_FAST_LOOPS", "FURUTA_JAX_FUSION")}
    env.update(PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu", **env_vars)
    proc = subprocess.run([sys.executable, "-c", script, *args], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    if stderr is not None:
        stderr.append(proc.stderr)
    return [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")][-1][7:]


def test_option_is_added_to_existing_flags():
    opt = ",".join([f"{xla_setup.SMALL_LOOP_OPTION}={xla_setup.SMALL_LOOP_BYTES}", *xla_setup.LOOP_OPTIONS])
    flags = " ".join(xla_setup.FLAGS)
    assert xla_setup._with_option("") == f"{flags} --xla_backend_extra_options={opt}"
    merged = xla_setup._with_option("--xla_force_host_platform_device_count=2 --xla_backend_extra_options=a=1")
    assert merged == f"--xla_force_host_platform_device_count=2 --xla_backend_extra_options=a=1,{opt} {flags}"
    assert xla_setup.fast_loops_enabled(merged) and not xla_setup.fast_loops_enabled("--xla_cpu_enable_fast_math=false")
    fused = xla_setup._with_option(merged, fusion=True)  # only what is missing is added
    assert fused == merged.replace(opt, f"{opt},{xla_setup.MULTI_OUTPUT_OPTION}=true")
    assert xla_setup._with_option(fused, fusion=True) == fused and xla_setup._with_option(fused) == fused


def test_import_sets_the_options_only_where_it_may():
    # A fresh process: the import adds the options before the backend starts, keeps an option the
    # user's flags name (a threshold of their own), and changes nothing once a backend runs.
    mine = f"--xla_backend_extra_options={xla_setup.SMALL_LOOP_OPTION}=2048"
    quiet, late = [], []
    kept = _child(_FLAGS_AFTER_IMPORT, "fresh", XLA_FLAGS=mine, stderr=quiet)
    assert kept == xla_setup._with_option(mine) and f"{xla_setup.SMALL_LOOP_OPTION}=2048" in kept
    assert kept.count(xla_setup.SMALL_LOOP_OPTION) == 1 and all(o in kept for o in xla_setup.LOOP_OPTIONS + xla_setup.FLAGS)
    assert _child(_FLAGS_AFTER_IMPORT, "started", stderr=late) == ""  # too late: unchanged, and said once
    assert "imported after a JAX computation" not in quiet[0] and late[0].count("imported after a JAX computation") == 1
    # This process imported the package (conftest) before any computation: it runs with the options.
    if os.environ.get("FURUTA_JAX_FAST_LOOPS", "1") != "0":
        assert os.environ["XLA_FLAGS"] == xla_setup._with_option(os.environ["XLA_FLAGS"])
        assert _hoisted(fj, fj.NdoSmc.paper(), fj.FurutaParams.paper(), ICS[0], CFG)


@pytest.mark.slow
def test_fast_loops_give_the_same_results(varied):
    # This process runs with the options (the import set them), a fresh one switched off: same
    # statuses, metrics to rounding, the simulation loop compiled as one XLA "small call" only here.
    script = inspect.getsource(_hoisted) + _CHILD  # the child checks its program as this process does
    out = json.loads(_child(script, json.dumps(ICS.tolist()), FURUTA_JAX_FAST_LOOPS="0"))
    assert out["flags"] == "" and not out["hoisted"]
    ref = fj.simulate_batch(fj.NdoSmc.paper(), varied, ICS, CFG)
    np.testing.assert_array_equal(out["status"], np.asarray(ref.status))
    np.testing.assert_allclose(out["metrics"], np.asarray(ref.metrics), rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(out["one"], np.asarray(ref.metrics)[0], rtol=1e-12)


def test_switched_off_or_too_late(monkeypatch):
    monkeypatch.setenv("FURUTA_JAX_FAST_LOOPS", "0")
    monkeypatch.setenv("XLA_FLAGS", "")
    assert xla_setup.enable_fast_loops() is False and os.environ["XLA_FLAGS"] == ""
    monkeypatch.delenv("FURUTA_JAX_FAST_LOOPS")
    jnp.zeros(1).block_until_ready()  # the backend runs in this process
    assert xla_setup.enable_fast_loops() is False and os.environ["XLA_FLAGS"] == ""


def test_step_check_is_remembered_but_still_catches_a_bad_step(varied):
    ctrl = fj.NdoSmc.paper()
    step_checks._STEP_CHECKED.clear()
    fj.simulate(ctrl, varied, fj.paper.IC1, CFG)
    assert len(step_checks._STEP_CHECKED) == 1
    fj.simulate(ctrl, varied, fj.paper.IC2, CFG)  # same controller, plant, config: no new entry
    assert len(step_checks._STEP_CHECKED) == 1
    # RK4 at the Lawson step breaks the rule: raised, also after the good triple was remembered.
    with pytest.raises(ValueError, match="dt must be at most"):
        fj.simulate(ctrl, varied, fj.paper.IC1, fj.SimConfig(t_final=0.5, dt=1e-3))
    # A changed plant is a new triple: checked again.
    fj.simulate(ctrl, varied.scaled(m2=1.1), fj.paper.IC1, CFG)
    assert len(step_checks._STEP_CHECKED) == 2


def test_cast_floats_keeps_strong_arrays_and_casts_the_rest():
    strong = jnp.asarray([1.0, 2.0], jnp.float64)
    tree = {"a": strong, "b": 3.0, "c": jnp.asarray(1.0), "d": np.float32(2.0), "n": 4}
    out = cast_floats(tree, jnp.float64)
    assert out["a"] is strong
    assert out["b"].dtype == jnp.float64 and not out["b"].weak_type
    assert out["d"].dtype == jnp.float64 and out["n"] == 4
    assert cast_floats(tree, jnp.float32)["a"].dtype == jnp.float32
