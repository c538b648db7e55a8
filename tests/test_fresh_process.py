"""The set-up work of a fresh ``furuta-jax map``: the step checks evaluate eagerly only under a
trace, the observer matrix of host gains is NumPy, the figure warm-up thread, the command's
garbage-collector settings, the remote-path module hidden from JAX, the rule's likely step and the map program compiled ahead of the rule
(used only for the same map, never for another step)."""

import contextlib
import gc
import threading

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax._internal import startup
from furuta_jax.controllers.observer import ASSIGNMENTS
from furuta_jax.maps import MapSpec, speculate
from furuta_jax.maps.compute import compute_map
from furuta_jax.output.warmup import start_figure_warmup
from furuta_jax.sim.step_checks import _eager_under_trace
from furuta_jax.sim.stepsize import auto_dt, likely_dt


def test_step_checks_evaluate_eagerly_only_under_a_trace():
    assert isinstance(_eager_under_trace(), contextlib.nullcontext)
    inside = []

    @jax.jit
    def f(x):
        inside.append(_eager_under_trace())
        return x + 1.0

    f(1.0)
    assert inside and not isinstance(inside[0], contextlib.nullcontext)


@pytest.mark.parametrize("assignment", ASSIGNMENTS)
def test_observer_matrix_of_numpy_gains_is_numpy_and_equal(assignment):
    p = np.array([[600.0, 28000.0, 50.0, 1500.0], [1.0, 2.0, 3.0, 4.0]])
    host = fj.observer_matrix(p, assignment)
    assert isinstance(host, np.ndarray) and host.shape == (2, 4, 4)
    np.testing.assert_array_equal(host, np.asarray(fj.observer_matrix(jnp.asarray(p), assignment)))
    # By hand: [[-k_z, -1], [k_d, 0]] per channel, (k_d, k_z) = (p1, p2), (p3, p4) as printed.
    kd, kz = (p[:, [0, 2]], p[:, [1, 3]]) if assignment == "as_printed" else (p[:, [1, 3]], p[:, [0, 2]])
    for j in range(2):
        block = host[:, 2 * j:2 * j + 2, 2 * j:2 * j + 2]
        np.testing.assert_array_equal(block[:, 0, 0], -kz[:, j])
        np.testing.assert_array_equal(block[:, 1, 0], kd[:, j])
        assert np.all(block[:, 0, 1] == -1.0) and np.all(block[:, 1, 1] == 0.0)
    assert np.count_nonzero(host[0]) == 6  # nothing off the two blocks


def test_figure_warmup_waits_for_a_compilation_then_finishes():
    warm = start_figure_warmup("png")
    assert not warm._go.is_set()  # not before JAX lowers a program
    jax.jit(lambda x: x * 3.0 - 1.0).lower(np.float32(1.0))  # a new program: lowered now
    assert warm._go.is_set()
    warm.wait()
    assert not warm._thread.is_alive() and warm._listener is None
    assert not any(t.name == "furuta-jax-figure-warmup" for t in threading.enumerate())


def test_garbage_collector_settings_apply_to_the_command_only():
    assert startup.pause_gc_for_command() is False  # pytest is not the furuta-jax command
    assert gc.isenabled()
    old = gc.get_threshold()
    try:
        startup.settle_gc()
        assert gc.isenabled() and gc.get_threshold() == startup.GC_THRESHOLD
    finally:
        gc.unfreeze()
        gc.set_threshold(*old)


def test_the_remote_path_module_is_hidden_from_jax_in_the_command_only(monkeypatch):
    before = {"numpy": object()}  # JAX not imported yet
    assert startup.skip_remote_paths(dict(before)) is False  # pytest is not the furuta-jax command
    monkeypatch.setattr(startup, "is_command", lambda: True)
    monkeypatch.delenv("FURUTA_JAX_CACHE_DIR", raising=False)
    modules = dict(before)
    assert startup.skip_remote_paths(modules) is True and modules[startup.REMOTE_PATHS] is None
    assert startup.skip_remote_paths({**before, "jax": object()}) is False  # too late: JAX chose already
    monkeypatch.setenv("FURUTA_JAX_CACHE_DIR", "gs://bucket/cache")  # a remote cache needs the module
    assert startup.skip_remote_paths(dict(before)) is False


def test_the_command_ends_without_teardown_only_as_the_command(monkeypatch, capsys):
    class Exited(Exception):
        pass

    def fake_exit(status):
        raise Exited(status)

    monkeypatch.setattr(startup.os, "_exit", fake_exit)
    assert startup.end_command(3) == 3  # pytest is not the furuta-jax command: the normal exit
    monkeypatch.setattr(startup, "is_command", lambda: True)
    print("last line", end="")
    with pytest.raises(Exited) as ended:
        startup.end_command(2)
    assert ended.value.args == (2,)
    assert capsys.readouterr().out == "last line"
    from jax._src import distributed

    monkeypatch.setattr(distributed.global_state, "client", object())  # a jax.distributed run shuts down at exit
    assert startup.end_command(0) == 0


def test_likely_step_is_the_rule_step_where_the_limit_does_not_bind(varied):
    ndo, coupled = fj.NdoSmc.paper(), fj.CoupledSmc.paper()
    for controllers, t_final in (([ndo], 10.0), ([coupled], 10.0), ([ndo, coupled], 10.0), ([ndo], 0.015)):
        assert likely_dt(controllers, "lawson_rk4", t_final) == auto_dt(controllers, varied, "lawson_rk4", t_final)


def test_guess_of_a_map():
    assert speculate.guess(MapSpec(grid=4)).dt == pytest.approx(1e-2)
    assert speculate.guess(MapSpec(grid=4, dt=2e-3)).dt == 2e-3
    assert speculate.guess(MapSpec(grid=4, solver="rk4")).dt == fj.solver_named("rk4").dt
    assert speculate.guess(MapSpec(grid=1)) is None  # invalid: its own validation reports it
    assert speculate.wait(tuple(jax.devices()), "ndo_smc", MapSpec(grid=3, t_final=0.3).resolved()) is False


def _main_thread_compiles(fn):
    """(fn's value, XLA compilations of a map program this thread ran during it)."""
    count = [0]
    me = threading.current_thread()

    def listener(event, secs, **kw):
        if (event == "/jax/core/compile/backend_compile_duration" and threading.current_thread() is me
                and "_block" in str(kw.get("fun_name", "_block"))):  # not the step-size rule's Jacobian
            count[0] += 1

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        return fn(), count[0]
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.mark.slow
def test_map_compiled_ahead_is_reused_and_a_wrong_guess_is_not(monkeypatch):
    spec = MapSpec(grid=3, t_final=0.3, ranges={"phi1": (-0.4, 0.4), "phi2": (-0.3, 0.3)})
    lowered = []

    def listener(event, secs, **kw):
        if event == "/jax/core/compile/jaxpr_to_mlir_module_duration":
            lowered.append(threading.current_thread().name)

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        assert speculate.compile_ahead(spec)
        assert "furuta-jax-map-compile" in lowered  # it returns once the program is lowered, not before
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    ahead, compiles = _main_thread_compiles(lambda: compute_map(spec.validate(), "ndo_smc", progress=False))
    assert compiles == 0  # the run waited for the background compilation and used it

    monkeypatch.setattr("furuta_jax.sim.stepsize.likely_dt", lambda *a, **k: 5e-3)  # the rule gives 1e-2
    other = MapSpec(grid=4, t_final=0.3, ranges={"phi1": (-0.4, 0.4), "phi2": (-0.3, 0.3)})  # another shape
    assert speculate.compile_ahead(other)
    r, compiles = _main_thread_compiles(lambda: compute_map(other.validate(), "ndo_smc", progress=False))
    assert compiles >= 1 and r.spec.dt == pytest.approx(1e-2)  # its own program, at the rule's step
    assert ahead.spec.dt == r.spec.dt and ahead.status.shape == (1, 9) and r.status.shape == (1, 16)
