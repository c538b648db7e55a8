"""The tuner's ``checkpoint.json`` on :class:`furuta_jax.output.rundir.RunDir`: save, load and check.

The file holds ``step`` (the next step to run), ``theta`` (the unconstrained gains, one
number per tuned name), ``opt_state`` (the optax state's leaves: dtype, shape, data),
``best`` (step, loss, theta of the lowest training loss so far), ``accepted`` (the last
accepted point of the guard, or null) and ``trust`` (its step scale), plus the run's
fingerprint. A malformed checkpoint is a ``ValueError`` naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.output.rundir import RunDir
from furuta_jax.tuning.config import _is_number

__all__ = ["CHECKPOINT", "Checkpoint", "save_checkpoint", "load_checkpoint"]

CHECKPOINT = "checkpoint.json"
"""File name of the checkpoint in the run folder."""


@dataclasses.dataclass
class Checkpoint:
    """A loaded, checked checkpoint: the loop's state before step ``step``."""

    step: int
    theta: jnp.ndarray
    opt_state: Any
    best: dict[str, Any]
    accepted: dict[str, Any] | None
    trust: float


def _vector(n: int) -> Callable[[Any], str | None]:
    def check(v):
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            return "must be a list of finite numbers"
        if len(v) != n:
            return f"has {len(v)} entries; the configuration tunes {n} gain(s)"
        return None

    return check


def _step(v) -> str | None:
    return None if isinstance(v, int) and not isinstance(v, bool) and v >= 0 else f"must be an integer >= 0; got {v!r}"


def _best(n: int) -> Callable[[Any], str | None]:
    vec = _vector(n)

    def check(v):
        if not isinstance(v, dict) or not {"step", "loss", "theta"} <= set(v):
            return "must be an object with step, loss and theta"
        if v["loss"] is not None and not _is_number(v["loss"]):
            return f"loss must be a finite number or null; got {v['loss']!r}"
        problem = vec(v["theta"])
        return None if problem is None else f"theta {problem}"

    return check


def _accepted(n: int) -> Callable[[Any], str | None]:
    vec = _vector(n)

    def check(v):
        if v is None:
            return None
        if not isinstance(v, dict) or not {"theta", "failed_cases", "updates"} <= set(v):
            return "must be null or an object with theta, failed_cases and updates"
        if not isinstance(v["failed_cases"], list):
            return "failed_cases must be a list"
        for key in ("theta", "updates"):
            problem = vec(v[key])
            if problem:
                return f"{key} {problem}"
        return None

    return check


def _state_to_json(opt_state) -> list:
    leaves = jax.tree_util.tree_leaves(opt_state)
    return [{"dtype": str(np.asarray(a).dtype), "shape": list(np.shape(a)), "data": np.asarray(a).reshape(-1).tolist()}
            for a in leaves]


def _state_from_json(template, data: list, where: str):
    leaves, treedef = jax.tree_util.tree_flatten(template)
    if not isinstance(data, list) or len(leaves) != len(data):
        raise ValueError(f"--resume: {where} is malformed: opt_state does not match the configuration's optimiser")
    new = []
    for k, (leaf, d) in enumerate(zip(leaves, data)):
        try:
            a = np.array(d["data"], dtype=d["dtype"]).reshape(d["shape"])
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} cannot be read ({e})") from None
        if a.shape != np.shape(leaf):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} has shape {a.shape}, "
                             f"expected {np.shape(leaf)}")
        new.append(jnp.asarray(a))
    return jax.tree_util.tree_unflatten(treedef, new)


def save_checkpoint(run: RunDir, step: int, theta, opt_state, best: dict, accepted: dict | None, trust: float) -> None:
    """Write the loop's state before ``step`` atomically."""
    run.save_checkpoint(CHECKPOINT, {"step": step, "theta": np.asarray(theta).tolist(),
                                     "opt_state": _state_to_json(opt_state), "best": best, "accepted": accepted,
                                     "trust": trust})


def load_checkpoint(run: RunDir, n_theta: int, opt_template, *, owner: str) -> Checkpoint:
    """Read and check the checkpoint of a run tuning ``n_theta`` gains (``opt_template``: a fresh optimiser state).

    ``ValueError`` naming the file and the problem when it is not JSON, not an object,
    lacks a key, has values of the wrong kind or length, or belongs to another run (``owner``).
    """
    data = run.load_checkpoint(CHECKPOINT, {"step": _step, "theta": _vector(n_theta), "opt_state": lambda v: None,
                                            "best": _best(n_theta)}, owner=owner)
    where = str(run / CHECKPOINT)
    problem = _accepted(n_theta)(data.get("accepted"))
    if problem:
        raise ValueError(f"--resume: {where} is malformed: accepted {problem}")
    trust = data.get("trust", 1.0)
    if not _is_number(trust) or not trust > 0:
        raise ValueError(f"--resume: {where} is malformed: trust must be a number > 0; got {trust!r}")
    opt_state = _state_from_json(opt_template, data["opt_state"], where)
    return Checkpoint(step=int(data["step"]), theta=jnp.asarray(np.array(data["theta"], dtype=float)), opt_state=opt_state,
                      best=data["best"], accepted=data.get("accepted"), trust=float(trust))
