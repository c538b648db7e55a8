"""The tuner's ``checkpoint.json`` on :class:`furuta_jax.output.rundir.RunDir`: save, load and check.

The file holds ``step`` (the next step to run), ``theta`` (the unconstrained gains, one
number per tuned name), ``opt_state`` (the optax state's leaves: dtype, shape, data),
``best`` (step, loss, theta of the lowest training loss so far), ``accepted`` (the last
accepted point of the guard, or null) and ``trust`` (its step scale), plus the run's
fingerprint. A malformed checkpoint is a ``ValueError`` naming the file and the problem.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.output.rundir import RunDir
from furuta_jax.tuning.config import _is_number

__all__ = ["CHECKPOINT", "Checkpoint", "save_checkpoint", "load_checkpoint", "log_records"]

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


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _step(last: int) -> Callable[[Any], str | None]:
    def check(v):
        if not _is_int(v) or not 0 <= v <= last:
            return f"must be an integer from 0 to {last} (the run's steps); got {v!r}"
        return None

    return check


def _best(n: int) -> Callable[[Any], str | None]:
    vec = _vector(n)

    def check(v):
        if not isinstance(v, dict) or not {"step", "loss", "theta"} <= set(v):
            return "must be an object with step, loss and theta"
        if not _is_int(v["step"]) or v["step"] < -1:
            return f"step must be an integer >= -1; got {v['step']!r}"
        if v["loss"] is not None and not _is_number(v["loss"]):
            return f"loss must be a finite number or null; got {v['loss']!r}"
        if (v["loss"] is None) != (v["step"] == -1):
            return "loss must be null exactly when step is -1 (no finite loss yet)"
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
        if not isinstance(v["failed_cases"], list) or not all(isinstance(f, bool) for f in v["failed_cases"]):
            return "failed_cases must be a list of true/false"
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
        want = np.asarray(leaf).dtype
        if not isinstance(d, dict) or not {"dtype", "shape", "data"} <= set(d):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} must be an object with dtype, shape and data")
        if d["dtype"] != str(want):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} has dtype {d['dtype']!r}, expected {str(want)!r}")
        number = (lambda x: isinstance(x, bool)) if want == np.bool_ else (lambda x: _is_int(x) or isinstance(x, float))
        if not isinstance(d["data"], list) or not all(number(x) for x in d["data"]):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k}'s data must be a list of numbers")
        try:
            a = np.array(d["data"], dtype=want).reshape(d["shape"])
        except (TypeError, ValueError, OverflowError) as e:
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} cannot be read ({e})") from None
        if a.shape != np.shape(leaf):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} has shape {a.shape}, "
                             f"expected {np.shape(leaf)}")
        if not np.all(np.isfinite(a)) or (np.issubdtype(want, np.integer) and np.any(a < 0)):
            raise ValueError(f"--resume: {where} is malformed: opt_state leaf {k} holds non-finite or negative counts")
        new.append(jnp.asarray(a))
    return jax.tree_util.tree_unflatten(treedef, new)


def save_checkpoint(run: RunDir, step: int, theta, opt_state, best: dict, accepted: dict | None, trust: float) -> None:
    """Write the loop's state before ``step`` atomically."""
    run.save_checkpoint(CHECKPOINT, {"step": step, "theta": np.asarray(theta).tolist(),
                                     "opt_state": _state_to_json(opt_state), "best": best, "accepted": accepted,
                                     "trust": trust})


def load_checkpoint(run: RunDir, n_theta: int, opt_template, *, owner: str, steps: int = 10**12) -> Checkpoint:
    """Read and check the checkpoint of a run tuning ``n_theta`` gains (``opt_template``: a fresh optimiser state)
    over ``steps`` steps.

    ``ValueError`` naming the file and the problem when it is not JSON, not an object, lacks a key,
    has values of the wrong kind, length, dtype or range (``step`` past ``steps``, a best iterate not
    before ``step``, an optimiser state of other dtypes or shapes), or belongs to another run (``owner``).
    """
    data = run.load_checkpoint(CHECKPOINT, {"step": _step(steps), "theta": _vector(n_theta),
                                            "opt_state": lambda v: None, "best": _best(n_theta)}, owner=owner)
    if not data["best"]["step"] < data["step"]:
        raise ValueError(f"--resume: {run / CHECKPOINT} is malformed: best step {data['best']['step']} is not "
                         f"before step {data['step']}")
    where = str(run / CHECKPOINT)
    problem = _accepted(n_theta)(data.get("accepted"))
    if problem:
        raise ValueError(f"--resume: {where} is malformed: accepted {problem}")
    trust = data.get("trust", 1.0)
    if not _is_number(trust) or not 0 < trust <= 1:
        raise ValueError(f"--resume: {where} is malformed: trust must be a number in (0, 1]; got {trust!r}")
    opt_state = _state_from_json(opt_template, data["opt_state"], where)
    return Checkpoint(step=int(data["step"]), theta=jnp.asarray(np.array(data["theta"], dtype=float)), opt_state=opt_state,
                      best=data["best"], accepted=data.get("accepted"), trust=float(trust))


_LOG_FIELDS = {"loss": lambda v: v is None or _is_number(v), "failed": lambda v: _is_int(v) and v >= 0,
               "seconds": lambda v: _is_number(v) and v >= 0, "gains": lambda v: isinstance(v, dict)
               and all(isinstance(k, str) and _is_number(x) for k, x in v.items())}
"""The fields of a ``log.jsonl`` line the report reads, and what each must be."""


def log_records(path, start: int, best: dict) -> list[dict]:
    """The checked records of ``log.jsonl`` (``path``) for steps < ``start`` (the later ones are run again).

    A last line cut short (a process killed while writing it) is dropped; any other line that is not a
    JSON object with an integer ``step``, the fields the report reads, steps in increasing order and,
    at ``best["step"]``, the checkpoint's best loss is a ``ValueError`` naming the file and the line.
    A symbolic link there is an ``OSError`` (never followed)."""
    from pathlib import Path

    from furuta_jax._internal.folders import refuse_link

    path = Path(path)
    if not os.path.lexists(path):
        return []
    refuse_link(path)
    text = path.read_text(encoding="utf-8", errors="replace")
    lines = text.split("\n")
    kept, last = [], -1
    for i, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line, parse_constant=lambda c: None)
        except (json.JSONDecodeError, RecursionError) as e:
            if i == len(lines):  # no newline after it: the write was cut short; that step runs again
                continue
            raise ValueError(f"--resume: {path} line {i} is damaged ({getattr(e, 'msg', e)}); "
                             "delete the folder or restore the line") from None
        step = rec.get("step") if isinstance(rec, dict) else None
        if not _is_int(step) or step < 0:
            raise ValueError(f"--resume: {path} line {i} is damaged: expected an object with an integer step >= 0")
        if step >= start:
            continue
        bad = [k for k, ok in _LOG_FIELDS.items() if k not in rec or not ok(rec[k])]
        if bad or step <= last:
            what = f"bad {', '.join(bad)}" if bad else f"step {step} after step {last}"
            raise ValueError(f"--resume: {path} line {i} is damaged ({what}); delete the folder or restore the line")
        if step == best["step"] and rec["loss"] != best["loss"]:
            raise ValueError(f"--resume: {path} line {i} has loss {rec['loss']!r} at step {step}, but the checkpoint's "
                             f"best iterate there has {best['loss']!r}: one of the two files was changed")
        if rec["loss"] is not None and best["loss"] is not None and rec["loss"] < best["loss"]:
            raise ValueError(f"--resume: {path} line {i} has loss {rec['loss']!r} below the checkpoint's best "
                             f"{best['loss']!r}: one of the two files was changed")
        kept.append(rec)
        last = step
    return kept
