"""The solvers' two forms of the four Runge-Kutta stages (a 4-trip loop, or straight-line code where
XLA fuses with several outputs) give the same trajectories: statuses equal, metrics and final states
to 1e-12 relative, for both solvers, a controller with and without a state, and a rig part's slot;
so does the route ``simulate_batch`` takes for a large batch (straight stages, compiled with
multi-output fusion)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import maps
from furuta_jax._internal import xla_options
from furuta_jax.maps import compute
from furuta_jax.sim import fusion
from map_cases import LQR, lqr_map  # noqa: F401 (lqr_map: a fixture)
from furuta_jax.status import DIVERGED

ICS = np.array([fj.paper.IC1, fj.paper.IC2, [0.2, -0.1, 1.4, 0.5], [0.0, 0.0, 1.3, -3.0]])
"""Stabilizing and diverging lanes (checked below), so an event's step is compared too."""


def _run(controller, plant, config, straight: bool, ics=ICS):
    config = fusion.straight(config) if straight else config
    return jax.jit(lambda z: fj.rollout_batch(controller, plant, z, config))(jnp.asarray(ics))


def _assert_same(straight, loop):
    np.testing.assert_array_equal(np.asarray(straight.status), np.asarray(loop.status))
    for field in ("metrics", "effort", "max_abs_u", "chattering", "final_z", "t_event"):
        a, b = np.asarray(getattr(straight, field)), np.asarray(getattr(loop, field))
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-300, err_msg=field)


def _compare(controller, plant, config):
    loop = _run(controller, plant, config, False)
    _assert_same(_run(controller, plant, config, True), loop)
    return loop


def test_forms_are_traced_as_chosen():
    # The straight-line form has no loop over the stages: one loop less in the program.
    controller, config = fj.NdoSmc.paper(), fj.SimConfig.fast(t_final=0.01)
    plant = fj.FurutaParams.paper()

    def loops(straight):
        c = fusion.straight(config) if straight else config
        text = str(jax.make_jaxpr(lambda z: fj.rollout(controller, plant, z, c))(jnp.asarray(ICS[0])))
        return text.count("while[") + text.count("scan[")

    assert loops(False) == loops(True) + 1
    with pytest.raises(ValueError, match="stages must be one of"):
        fj.simulate(controller, plant, ICS[0], fj.SimConfig(t_final=0.01, solver=fj.solvers.LawsonRK4(stages="unrolled")))


def test_fusion_is_set_per_program():
    # The option reaches XLA for the one program compiled with it: kernels with several outputs
    # there, none in the same program compiled without it.
    if xla_options.fusion_options() is None:
        pytest.skip("this JAX's compile options cannot be extended per program")

    def f(x):
        a = jnp.sin(x) * 2.0
        b = jnp.exp(a)
        return a + jnp.cos(a) * b, b * a

    x = jnp.linspace(0.0, 1.0, 64)
    several = lambda text: " fusion(" in text and ") fusion(" in text  # noqa: E731
    assert several(jax.jit(f, compiler_options=xla_options.fusion_options()).lower(x).compile().as_text())
    assert not several(jax.jit(f).lower(x).compile().as_text())


def test_large_batch_route_agrees(varied, monkeypatch):
    # simulate_batch of a batch large enough to fuse takes the fused route (straight stages, its own
    # program) with the same results as the loop form; inside a jit it keeps the loop form.
    ics = np.concatenate([ICS] * 2)
    monkeypatch.setattr(xla_options, "FUSION_MIN_LANES", len(ics))
    monkeypatch.setattr(xla_options, "FUSION_MIN_WORK", 0)
    taken = []
    monkeypatch.setattr(fusion, "straight", lambda c, f=fusion.straight: taken.append(1) or f(c))
    config = fj.SimConfig.fast(t_final=0.4)
    fused = fj.simulate_batch(fj.NdoSmc.paper(), varied, ics, config)
    assert taken == [1] and xla_options.fusion_pays(len(ics), config.n_steps) == (jax.default_backend() == "cpu")
    _assert_same(fused, _run(fj.NdoSmc.paper(), varied, config, False, ics))
    jax.jit(lambda z: fj.simulate_batch(fj.NdoSmc.paper(), varied, z, config).metrics)(jnp.asarray(ics))
    assert taken == [1]


def test_fused_map_agrees(lqr_map, monkeypatch):
    # A map large enough to fuse (the thresholds lowered here) compiles its own fused step with the
    # straight stages and labels every point as the loop form does.
    monkeypatch.setattr(xla_options, "FUSION_MIN_LANES", 1)
    monkeypatch.setattr(xla_options, "FUSION_MIN_WORK", 0)
    asked, evaluator = [], compute._evaluator
    monkeypatch.setattr(compute, "_evaluator", lambda devices, fused=False: asked.append(fused) or evaluator(devices, fused))
    fused = maps.compute_map(LQR, "lqr", progress=False)
    assert asked and all(f == (jax.default_backend() == "cpu") for f in asked), asked
    np.testing.assert_array_equal(fused.status, lqr_map.status)
    for field in ("itse", "final_z", "t_event"):
        np.testing.assert_allclose(getattr(fused, field), getattr(lqr_map, field), rtol=1e-12, atol=1e-300, err_msg=field)


def test_multi_output_fusion_is_read_from_the_flags():
    on = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=1,xla_cpu_use_multi_output_fusion=true"
    assert xla_options.multi_output_fusion(on)
    assert not xla_options.multi_output_fusion("") and not xla_options.multi_output_fusion(on.replace("true", "false"))


def test_process_wide_fusion_picks_the_straight_stages_for_concrete_inputs(monkeypatch):
    # FURUTA_JAX_FUSION=1 compiles every program fused: a forward program of any size then takes the
    # form that fuses; a traced (maybe differentiated) one keeps the loop.
    z = np.zeros((2, 4))
    monkeypatch.setenv("XLA_FLAGS", f"--xla_backend_extra_options={xla_options.MULTI_OUTPUT_OPTION}=true")
    assert fusion.pays(2, 10, z)
    assert not jax.jit(lambda a: jnp.asarray(fusion.pays(2, 10, a)))(z)
    monkeypatch.setenv("XLA_FLAGS", "")
    assert not fusion.pays(2, 10, z)  # too small to pay on its own


@pytest.mark.parametrize("solver", ["lawson_rk4", "rk4"])
def test_ndo_smc_forms_agree(varied, solver):
    config = fj.SimConfig(t_final=0.4, solver=solver, dt=1e-3 if solver == "lawson_rk4" else 5e-5)
    r = _compare(fj.NdoSmc.paper(), varied, config)
    status = np.asarray(r.status)
    assert (status == DIVERGED).any() and (status != DIVERGED).any()


@pytest.mark.parametrize("law", ["ndo_smc", "lqr"])
def test_drive_slot_forms_agree(varied, law):
    # The slew-limited drive's state after the controller's (Lawson leaves it to the stages); the
    # LQR has no state, so Lawson RK4 runs as classic RK4.
    controller = fj.NdoSmc.paper() if law == "ndo_smc" else fj.StateFeedback.lqr()
    rig = fj.RigSettings(u_max=2.0, slew_rate=200.0)
    config = fj.SimConfig(t_final=0.4, solver="lawson_rk4", dt=1e-3, **rig.sim_kwargs())
    _compare(controller, varied, config)
