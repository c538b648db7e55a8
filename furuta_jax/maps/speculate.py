"""A map's program compiled ahead, while the step-size rule and the input checks run: :func:`compile_ahead`.

A fresh ``furuta-jax map`` spends most of its time compiling two XLA programs one after the
other: the closed-loop Jacobian of the step-size rule (which picks ``dt``) and then the map's
step for that ``dt``; the step's program is the larger one. :func:`compile_ahead` guesses ``dt`` without the Jacobian
(:func:`furuta_jax.sim.stepsize.likely_dt`: the rule's step whenever the stability limit does not
bind, as with the paper's plant and gains; ``--dt`` when given) and compiles the map's
program for it in a background thread. XLA compiles with Python's lock released, so on a
machine with a free core the two compilations overlap. :func:`furuta_jax.maps.compute.compute_map`
then waits (:func:`wait`) for a compilation of the same map instead of starting its own, and JAX
reuses it (same program, same arguments: nothing about the results changes). A wrong guess
costs one unused compilation in the background, never a wrong map: the guessed map is only
ever used when its fingerprint (``dt`` included) equals the real one's.

Tracing and lowering are Python work that holds the interpreter's lock, so :func:`compile_ahead`
returns only once the map's first program is lowered (or failed to): the rule's Jacobian, the
input checks and the figure warm-up then trace while XLA compiles the map's program, instead of
taking turns with its tracing on the path to the result.
"""

from __future__ import annotations

import atexit
import dataclasses
import threading
from typing import Any, Sequence

import jax

from furuta_jax._internal import xla_options

__all__ = ["compile_ahead", "guess", "wait", "in_flight"]

_LOCK = threading.Lock()
_PENDING: dict[tuple, threading.Event] = {}
"""(devices, controller, fingerprint) -> set when that map's compilation has finished (or failed)."""
_THREADS: list[threading.Thread] = []


def _key(devices: tuple, controller: str, spec) -> tuple:
    return (devices, controller, spec.fingerprint(controller))


def guess(spec) -> Any | None:
    """``spec`` validated with ``dt`` set to the step-size rule's likely step (``spec.dt`` if
    given), or ``None`` when there is no guess or the spec is invalid (its own validation then
    reports it)."""
    from furuta_jax.sim.stepsize import MAX_AUTO_DT, likely_dt
    from furuta_jax.solvers import solver_named

    try:
        if spec.dt is not None:
            return spec.validate()
        solver = solver_named(spec.solver)
        if not solver.sized_by_rule:
            return dataclasses.replace(spec, dt=solver.dt).validate()
        probe = dataclasses.replace(spec, dt=MAX_AUTO_DT).validate()  # every check but the rule's
        dt = likely_dt([probe.build_controller(n) for n in probe.controller_names()], probe.solver,
                       float(probe.t_final), **probe.rig.sim_kwargs())
        return None if dt is None else dataclasses.replace(probe, dt=dt).validate()
    except Exception:  # noqa: BLE001 (any input the spec's own validation rejects: no guess, the run reports it)
        return None


def compile_ahead(spec, devices: Sequence[Any] | None = None) -> bool:
    """Start compiling the map program of every controller of ``spec`` for the guessed ``dt``
    (:func:`guess`) in a background thread and return once the first is lowered (XLA compiles it
    on); ``False`` (nothing started) without a guess or with several processes
    (``jax.distributed``). Call it before ``spec.validate()`` runs the rule."""
    if jax.process_count() > 1:
        return False
    xla_options.probe_emitter_option()  # a small map's program form asks; found while the spec is checked
    guessed = guess(spec)
    if guessed is None:
        return False
    devices = tuple(jax.devices() if devices is None else devices)
    resolved = guessed.resolved(devices)
    names = resolved.controller_names()
    keys = [_key(devices, name, resolved) for name in names]
    with _LOCK:
        keys = [k for k in keys if k not in _PENDING]
        for k in keys:
            _PENDING[k] = threading.Event()
    if not keys:
        return False
    lowered = threading.Event()
    thread = threading.Thread(target=_compile, args=(resolved, devices, keys, lowered), name="furuta-jax-map-compile",
                              daemon=True)
    _THREADS.append(thread)
    thread.start()
    lowered.wait()
    return True


def _compile(spec, devices: tuple, keys: list[tuple], lowered: threading.Event) -> None:
    from furuta_jax.maps.compute import lower_args, prepare

    for key in keys:
        try:
            prep = prepare(spec, key[1], check=False)  # the real run checks its inputs itself
            fn, args = lower_args(prep, spec, devices)
            program = fn.lower(*args)
            lowered.set()  # the rest is XLA's, with Python's lock released
            program.compile()  # kept by JAX: the run's call of fn with these arguments reuses it
        except Exception:  # only a head start: the run compiles (and reports) on its own
            pass
        finally:
            lowered.set()
            _PENDING[key].set()


def wait(devices: tuple, controller: str, spec) -> bool:
    """Block until a compilation started by :func:`compile_ahead` for this map (same devices,
    controller and fingerprint) has finished; ``False`` at once if there is none."""
    if not _PENDING:  # nothing was compiled ahead in this process (the fingerprint is not free)
        return False
    with _LOCK:
        done = _PENDING.get(_key(tuple(devices), controller, spec))
    if done is None:
        return False
    done.wait()
    return True


def in_flight() -> bool:
    """Whether a compilation started by :func:`compile_ahead` is still running."""
    with _LOCK:
        return any(not e.is_set() for e in _PENDING.values())


@atexit.register
def _join() -> None:
    # Never leave the interpreter while a thread is inside XLA (its teardown would race the compiler).
    for thread in _THREADS:
        thread.join()
    xla_options.join_probe()
