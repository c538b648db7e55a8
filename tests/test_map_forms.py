"""A map's program form chosen by its size: a small map compiles the form that compiles fastest (loop
stages in one time loop, multi-output fusion, XLA:CPU's classic kernel emitter), a larger one the
plain loop form; both label every
point alike and give the same metrics to rounding (1e-12 relative: the forms evaluate the same
arithmetic, XLA only groups it into other kernels)."""

import dataclasses

import jax
import numpy as np
import pytest

from furuta_jax import maps
from furuta_jax._internal import xla_options
from furuta_jax.maps import compute
from furuta_jax.status import DIVERGED, STABILIZED

NDO = maps.MapSpec(grid=(2, 3), t_final=3.0, controller="ndo_smc", ranges={"phi1": (-0.5, 0.5), "phi2": (-1.3, 1.3)},
                   chunk_size=6)
"""The default map's controller, varied plant and disturbances; rows phi2 = -1.3, 0, 1.3: points
stabilized and diverged (checked below), so an event's time is compared too."""

QUICK = jax.default_backend() == "cpu" and xla_options.fusion_options() is not None
"""Whether this JAX and backend can compile the quick form (XLA:CPU with per-program options)."""


def _form(spec):
    devices = tuple(jax.devices())
    spec = spec.resolved(devices)
    return compute.program_form(compute.prepare(spec, spec.controller_names()[0], check=False), spec, devices)


def test_small_maps_take_the_quick_form_and_large_ones_the_loop(monkeypatch):
    prep, fused = _form(NDO)
    assert fused == ("quick" if QUICK else False)
    if QUICK:  # one time loop over the whole horizon: no early stop between chunks
        assert not prep.config.early_exit and prep.config.chunk == prep.config.n_steps
        assert prep.config.solver.stages == "loop"
    monkeypatch.setattr(xla_options, "QUICK_COMPILE_MAX_WORK", 0)
    prep, fused = _form(NDO)
    assert not fused and prep.config.early_exit and prep.config.chunk < prep.config.n_steps
    monkeypatch.setattr(xla_options, "QUICK_COMPILE_MAX_WORK", 10**9)
    monkeypatch.setenv("FURUTA_JAX_FUSION", "0")  # fusion off: no fused program at any size
    assert not _form(NDO)[1]
    # fusion for every program of the process (FURUTA_JAX_FUSION=1): the straight stages at any size
    monkeypatch.setenv("XLA_FLAGS", f"--xla_backend_extra_options={xla_options.MULTI_OUTPUT_OPTION}=true")
    prep, fused = _form(NDO)
    assert fused is True and prep.config.solver.stages == "straight"


def test_quick_options_turn_the_fusion_emitters_off_where_xla_has_the_option(monkeypatch):
    if not QUICK:
        pytest.skip("no per-program fusion here")
    known = xla_options._emitter_option_known()
    assert xla_options.quick_compile_options().get(xla_options.QUICK_EMITTER_OPTION, "absent") == (False if known else "absent")
    monkeypatch.setattr(xla_options, "QUICK_EMITTER_OPTION", "xla_cpu_no_such_option")
    for probe in (False, True):  # asked directly, or found by a probe started ahead
        monkeypatch.setattr(xla_options, "_EMITTER", [])
        monkeypatch.setattr(xla_options, "_PROBE", [])
        if probe:
            xla_options.probe_emitter_option()
        assert xla_options.quick_compile_options() == xla_options.fusion_options()  # an XLA without it: fusion only


def test_work_counts_every_chunk_and_draw():
    # 6 points in chunks of 4 simulations, 2 draws: 2 points per chunk, 3 chunks of 2 points x 2 draws.
    spec = dataclasses.replace(NDO, chunk_size=4, param_samples=2).resolved(tuple(jax.devices()))
    prep = compute.prepare(spec, "ndo_smc", check=False)
    lanes, steps = compute._work(prep, spec, tuple(jax.devices()))
    n_dev = len(jax.devices())
    assert lanes == -(-2 // n_dev) * n_dev * 2 and steps == 3 * prep.config.n_steps


def test_quick_form_agrees_with_the_loop_form(monkeypatch):
    if not QUICK:
        pytest.skip("no per-program fusion here: every map takes the loop form")
    quick = maps.compute_map(NDO, "ndo_smc", progress=False)
    monkeypatch.setattr(xla_options, "QUICK_COMPILE_MAX_WORK", 0)
    loop = maps.compute_map(NDO, "ndo_smc", progress=False)
    assert {STABILIZED, DIVERGED} <= set(np.unique(loop.status))
    np.testing.assert_array_equal(quick.status, loop.status)
    np.testing.assert_array_equal(np.isnan(quick.t_event), np.isnan(loop.t_event))
    for field in ("itse", "final_z", "t_event"):
        np.testing.assert_allclose(getattr(quick, field), getattr(loop, field), rtol=1e-12, atol=1e-300, err_msg=field)
