"""Global searches over a batched objective: multi-start Adam, CMA-ES, CMA-ES then Adam.

The strategies work on any objective of a flat parameter vector theta (n,) evaluated a
batch at a time (one compiled program: the batch is a ``vmap`` axis, not a Python loop):

- :func:`multistart`: S Adam runs side by side, each with the step guard and trust region of
  :mod:`tuning.stopping`; needs ``value_and_grad(thetas (S, n)) -> (loss (S,), failed (S, N) bool,
  grad (S, n))``;
- :func:`cmaes`: CMA-ES (evosax, the optional extra ``search``) with a population of S, one batch
  per generation; needs ``value(thetas (S, n)) -> loss (S,)``;
- ``cmaes+adam``: CMA-ES finds the basin, then one guarded Adam run (:func:`multistart` with one
  start: the same compiled program as ``adam``'s) polishes its best point.

:func:`batched` builds both callables for the tuning objective (:mod:`tuning.objective`);
another objective (the region surrogate, ...) passes its own. :func:`tune_search` is
``tune()`` for ``search`` other than ``"adam"``.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax.sim.simulation import STABILIZED
from furuta_jax.tuning import objective as obj
from furuta_jax.tuning.batch_value import value_program
from furuta_jax.tuning.steprule import rejected_loss
from furuta_jax.tuning.stopping import stop_reason, trust_update

__all__ = ["batched", "multistart", "cmaes", "spread_starts", "run_search", "tune_search", "SearchResult", "CMA_SHARE"]

PROJECT_WEIGHT = 1.0
"""CMA-ES learns from a sample beyond the step-size rule with the loss of its point moved onto the bound plus
this weight x (1 + |that loss|) x the squared distance moved (theta units): sampling beyond the bound costs, and the step
size does not collapse onto the bound as it does when the moved points themselves are told (measured on a
linear toy loss, tests/test_tune_steprule.py)."""
CMA_SHARE = 0.8
"""Share of the rollout and seconds budgets that ``cmaes+adam`` gives CMA-ES (a value rollout costs several
times less than a gradient rollout, and its program compiles faster)."""


def _batch_value_and_grad(thetas, problem, param, mode):
    obj.TRACES[f"batch_value_and_grad/{mode}"] += 1
    ((loss, aux), grad) = jax.vmap(obj._value_and_grad, in_axes=(0, None, None, None))(thetas, problem, param, mode)
    return loss, aux.status, grad


_batch_value_and_grad_jit = jax.jit(_batch_value_and_grad, static_argnames=("param", "mode"))


def batched(problem, param, mode: str = "reverse", calls: int = 1):
    """(value, value_and_grad) of the tuning objective on a batch of thetas (S, n), NumPy in and out.

    value(thetas) -> loss (S,); value_and_grad(thetas) -> (loss (S,), failed (S, N) bool, grad (S, n)).
    Each is one compiled program per batch shape (``objective.TRACES``: ``batch_value``, ...); the value
    is :func:`tuning.batch_value.value_program`'s (fused where ``calls`` evaluations pay for it, the
    candidates split over the devices)."""
    batch_value = value_program(problem, param, calls=calls)

    def value(thetas):
        return batch_value(thetas)[0]

    def value_and_grad(thetas):
        loss, status, grad = _batch_value_and_grad_jit(jnp.asarray(thetas, jnp.float64), problem, param, mode)
        return np.asarray(loss), np.asarray(status) != STABILIZED, np.asarray(grad)

    return value, value_and_grad


class SearchResult(dict):
    """``{"theta": best (n,), "loss": best loss, "history": [per-step records], "stopped": reason}``."""


def spread_starts(theta0, sigma: float, n: int, seed: int = 0) -> np.ndarray:
    """(n, d) starts: theta0 first, then theta0 + sigma N(0, 1) (seeded)."""
    theta0 = np.asarray(theta0, dtype=float)
    noise = np.random.default_rng(seed).standard_normal((n - 1, theta0.size))
    return np.concatenate([theta0[None], theta0 + sigma * noise])


def _record(rec: dict, history: list, on_step, cfg_stop, bests, max_steps, seconds: float) -> str | None:
    """Append a step's record (with its stopping reason) to ``history``, report it; the reason or ``None``.
    ``seconds``: the unrounded wall time (the record holds it rounded)."""
    rec["stopped"] = stop_reason(bests, steps_done=rec["step"], max_steps=max_steps, rollouts=rec["rollouts"],
                                 seconds=seconds, **cfg_stop)
    history.append(rec)
    if on_step:
        on_step(rec)
    return rec["stopped"]


def multistart(value_and_grad: Callable, starts, optimizer, *, steps: int, guard: bool = True,
               stop: dict | None = None, rollouts_per_eval: int = 1, on_step: Callable | None = None,
               t_start: float | None = None, rollouts0: int = 0, rule=None) -> SearchResult:
    """S guarded Adam runs from ``starts`` (S, n) in one batch (see the module).

    Args:
        value_and_grad: the batched objective (see :func:`batched`). optimizer: an optax transformation.
        steps: the most steps. guard: take back a step that makes a case fail that the run's last
            accepted point stabilized (:mod:`tuning.stopping` for the trust region).
        stop: tol, window, patience, max_rollouts, max_seconds of :func:`tuning.stopping.stop_reason`.
        rollouts_per_eval: trajectories per objective evaluation of one theta (the cases).
        on_step: called with each step's record. t_start, rollouts0: clock and rollouts already spent.
        rule: a :class:`tuning.steprule.StepRule` (or ``None``): a point whose gains break the step-size rule
            never counts as a best, and a step to it is taken back as the guard's are (with or without ``guard``).
    """
    stop = dict(stop or {})
    theta = jnp.asarray(starts, jnp.float64)
    S = theta.shape[0]
    init = jax.jit(jax.vmap(optimizer.init))
    update = jax.jit(jax.vmap(optimizer.update))
    opt_state = init(theta)
    trust = np.ones(S)
    acc_theta = acc_updates = acc_failed = None
    has_acc = np.zeros(S, bool)
    best_loss, best_theta = np.full(S, np.inf), np.asarray(theta).copy()
    bests, history = [], []
    t0 = time.perf_counter() if t_start is None else t_start
    stopped = "budget"
    for step in range(steps + 1):
        loss, failed, grad = value_and_grad(theta)
        loss = np.where(np.isfinite(loss), loss, np.inf)
        grad = np.where(np.isfinite(grad).all(axis=1, keepdims=True), grad, 0.0)
        th = np.asarray(theta)
        beyond = rule.screen(th, loss)[1] if rule is not None else np.zeros(S, bool)
        loss = np.where(beyond, np.inf, loss)
        better = loss < best_loss
        best_loss, best_theta = np.where(better, loss, best_loss), np.where(better[:, None], th, best_theta)
        rejected = np.zeros(S, bool)
        if guard and acc_failed is not None:
            rejected = has_acc & np.any(failed & ~acc_failed, axis=1)
        rejected = rejected | (has_acc & beyond)
        bests.append(float(best_loss.min()))
        rollouts = rollouts0 + (step + 1) * S * rollouts_per_eval
        seconds = time.perf_counter() - t0
        i = int(np.argmin(loss))
        rec = {"step": step, "loss": float(loss[i]) if np.isfinite(loss[i]) else None, "best_loss": bests[-1],
               "failed": int(failed[i].sum()), "rejected": int(rejected.sum()), "rejected_rule": int(beyond.sum()),
               "trust": float(trust.min()),
               "theta": th[i].tolist(), "rollouts": rollouts, "seconds": round(seconds, 3)}
        reason = _record(rec, history, on_step, stop, bests, steps, seconds)
        if reason is not None:
            stopped = reason
            break
        updates, new_state = update(jnp.asarray(grad), opt_state, theta)
        updates = np.asarray(updates)
        trust_new, restart = trust_update(trust, rejected)
        trust_new = np.where(~rejected & ~has_acc, trust, trust_new)  # the first step keeps trust 1
        keep = ~rejected  # accepted: the optimiser moves on
        opt_state = jax.tree_util.tree_map(
            lambda new, old, fresh: jnp.where(jnp.reshape(jnp.asarray(keep), (S,) + (1,) * (new.ndim - 1)), new,
                                              jnp.where(jnp.reshape(jnp.asarray(restart), (S,) + (1,) * (new.ndim - 1)),
                                                        fresh, old)),
            new_state, opt_state, init(jnp.asarray(best_theta)))
        if acc_theta is None:
            acc_theta, acc_updates, acc_failed = th.copy(), updates.copy(), failed.copy()
        acc_theta = np.where(keep[:, None], th, acc_theta)
        acc_updates = np.where(keep[:, None], updates, acc_updates)
        acc_failed = np.where(keep[:, None], failed, acc_failed)
        has_acc = (has_acc | keep) & ~restart
        trust = trust_new
        nxt = np.where(keep[:, None], th + trust[:, None] * updates, acc_theta + trust[:, None] * acc_updates)
        nxt = np.where(restart[:, None], best_theta, nxt)
        theta = jnp.asarray(nxt)
    j = int(np.argmin(best_loss))
    return SearchResult(theta=best_theta[j], loss=float(best_loss[j]), history=history, stopped=stopped)


def cmaes(value: Callable, mean, *, sigma: float, population: int, generations: int, seed: int = 0,
          stop: dict | None = None, rollouts_per_eval: int = 1, on_step: Callable | None = None,
          t_start: float | None = None, rule=None) -> SearchResult:
    """CMA-ES (evosax) from ``mean`` (n,) with step ``sigma``, ``population`` thetas a generation (one batch).

    ``rule``: a :class:`tuning.steprule.StepRule` (or ``None``): a candidate whose gains break the step-size
    rule is moved onto its bound toward the best point (:meth:`tuning.steprule.StepRule.project`), evaluated
    and learnt from there; one it cannot move is ranked below every admitted one
    (:func:`tuning.steprule.rejected_loss`) and is never the best.

    ``ValueError`` when evosax is not installed (``pip install furuta-jax[search]``)."""
    try:
        from evosax.algorithms import CMA_ES
    except ImportError:
        raise ValueError("search 'cmaes' needs evosax: pip install 'furuta-jax[search]' (or evosax)") from None
    stop = dict(stop or {})
    mean = jnp.asarray(mean, jnp.float64)
    es = CMA_ES(population_size=population, solution=mean)
    # evosax computes its defaults op by op (some 50 programs compiled, ~4 s cold); traced, they are one
    params = jax.jit(lambda: es.default_params)().replace(std_init=float(sigma))
    key = jax.random.key(seed)
    state = es.init(key, mean, params)
    ask, tell = jax.jit(es.ask), jax.jit(es.tell)
    best_loss, best_theta, bests, history = np.inf, np.asarray(mean), [], []
    t0 = time.perf_counter() if t_start is None else t_start
    stopped = "budget"
    for gen in range(generations + 1):
        key, k_ask, k_tell = jax.random.split(key, 3)
        x, state = ask(k_ask, state, params)
        moved, beyond, still = np.asarray(x), np.zeros(population, bool), np.zeros(population, bool)
        if rule is not None:
            moved, beyond, lim = rule.project(moved, best_theta)
            still = rule.beyond(lim)
        loss = value(moved)
        loss = np.where(np.isfinite(loss), loss, np.finfo(float).max)
        told = loss
        if beyond.any():  # learn from the sample with the moved point's loss and its distance to it (Hansen's repair)
            told = loss + PROJECT_WEIGHT * (1.0 + np.abs(loss)) * np.sum((np.asarray(x) - moved) ** 2, axis=1)
            told = np.where(still, rejected_loss(lim, rule.dt), told)
            loss = np.where(still, np.inf, loss)
        state, _ = tell(k_tell, x, jnp.asarray(told), state, params)
        i = int(np.argmin(loss))
        if loss[i] < best_loss:
            best_loss, best_theta = float(loss[i]), moved[i].copy()
        bests.append(best_loss)
        rollouts = (gen + 1) * population * rollouts_per_eval
        seconds = time.perf_counter() - t0
        finite = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731 (every candidate rejected: no loss)
        rec = {"step": gen, "loss": finite(loss[i]), "best_loss": finite(best_loss), "theta": moved[i].tolist(),
               "rollouts": rollouts, "seconds": round(seconds, 3), "sigma": float(np.mean(np.asarray(state.std))),
               "rejected_rule": int(beyond.sum())}
        reason = _record(rec, history, on_step, stop, bests, generations, seconds)
        if reason is not None:
            stopped = reason
            break
    return SearchResult(theta=best_theta, loss=best_loss, history=history, stopped=stopped,
                        mean=np.asarray(state.mean))


def _stop_settings(cfg) -> dict:
    return {"tol": cfg.tol, "window": cfg.window, "patience": cfg.patience, "max_rollouts": cfg.max_rollouts,
            "max_seconds": cfg.max_seconds}


def run_search(cfg, value, value_and_grad, theta0, rows: int, on_step=None, rule=None) -> SearchResult:
    """The search ``cfg.search`` on a batched objective (value, value_and_grad) from theta0 (n,)
    (``rows``: trajectories per evaluation of one theta; ``rule``: the step-size rule the candidates
    must keep, :class:`tuning.steprule.StepRule`, or ``None``)."""
    from furuta_jax.tuning.loop import make_optimizer

    stop, t0 = _stop_settings(cfg), time.perf_counter()
    if cfg.search == "multistart":
        starts = spread_starts(theta0, cfg.sigma, cfg.starts, cfg.train_seed)
        return multistart(value_and_grad, starts, make_optimizer(cfg), steps=cfg.steps, guard=cfg.guard, stop=stop,
                          rollouts_per_eval=rows, on_step=on_step, t_start=t0, rule=rule)
    if cfg.search in ("cmaes", "cmaes+adam"):
        if cfg.search == "cmaes+adam":  # CMA_SHARE of each budget to the global phase (its rollouts are the cheap ones)
            stop = {**stop, "max_rollouts": int(CMA_SHARE * cfg.max_rollouts), "max_seconds": CMA_SHARE * cfg.max_seconds}
        found = cmaes(value, theta0, sigma=cfg.sigma, population=cfg.starts, generations=cfg.steps, seed=cfg.train_seed,
                      stop=stop, rollouts_per_eval=rows, on_step=on_step, t_start=t0, rule=rule)
        if cfg.search == "cmaes":
            return found
        spent = found["history"][-1]["rollouts"]
        polish_stop = _stop_settings(cfg)  # the whole budget: the polishing's rollouts count on from ``spent``
        offset = len(found["history"])
        polished = multistart(value_and_grad, np.asarray(found["theta"])[None], make_optimizer(cfg),
                              steps=max(1, cfg.steps - offset), guard=cfg.guard, stop=polish_stop,
                              rollouts_per_eval=rows, t_start=t0, rollouts0=spent, rule=rule,
                              on_step=(lambda r: on_step({**r, "step": r["step"] + offset})) if on_step else None)
        history = found["history"] + [{**r, "step": r["step"] + offset, "phase": "adam"} for r in polished["history"]]
        best = polished if polished["loss"] <= found["loss"] else found
        return SearchResult(theta=best["theta"], loss=best["loss"], history=history, stopped=polished["stopped"])
    raise ValueError(f"search must be 'multistart', 'cmaes' or 'cmaes+adam' here; got {cfg.search!r}")


def tune_search(cfg, out_dir, *, progress: bool = True, log: Callable[[str], None] | None = None,
                command: str | None = None, figure=None):
    """``tune()`` for ``cfg.search`` in multistart, cmaes, cmaes+adam: the same outputs (config.json,
    log.jsonl with one record per step or generation, tuned.json, comparison.md, loss figure), no resume."""
    from furuta_jax._internal.folders import hold, open_append
    from furuta_jax.output.io import write_json
    from furuta_jax.output.progress import Progress
    from furuta_jax.tuning import report
    from furuta_jax.tuning.budget import classify_training
    from furuta_jax.tuning.loop import TuneResult, build_problem, tuned_controller
    from furuta_jax.tuning.parametrization import from_unconstrained, to_unconstrained
    from furuta_jax.tuning.steprule import step_rule

    log = log or (lambda m: None)
    out = Path(out_dir)
    lock = hold(out)  # as tune(): one run per folder, stale temporary files removed
    write_json(out / "config.json", cfg.as_dict())
    load = [round(x, 2) for x in os.getloadavg()]  # the machine's load beside the timings (a shared CPU)
    cpu0 = time.process_time()  # CPU seconds of every thread: on a shared machine fairer than the wall time
    param = cfg.parametrization()
    train, heldout = cfg.case_sets()
    theta0 = np.asarray(to_unconstrained(cfg.start_values(), param))
    train, budget = classify_training(cfg, train, param, theta0, log=log)
    problem = build_problem(cfg, train)
    rows = len(train) * max(1, cfg.rig_draws)
    value, value_and_grad = batched(problem, param, cfg.grad_mode, calls=cfg.steps + 1)
    rule = step_rule(cfg, param, problem.base, train)
    bar = Progress(cfg.steps + 1, f"tune ({cfg.search})", unit="steps", enabled=progress)
    log_path = out / "log.jsonl"
    if os.path.lexists(log_path):
        log_path.unlink()  # a link there is removed, never followed
    with open_append(log_path) as logf:
        def on_step(rec):
            gains = {k: float(v) for k, v in from_unconstrained(jnp.asarray(rec["theta"]), param).items()}
            line = {**{k: v for k, v in rec.items() if k != "theta"}, "gains": gains, "failed": rec.get("failed", 0)}
            logf.write(json.dumps(line, allow_nan=False) + "\n")
            logf.flush()
            bar.update(min(rec["step"] + 1, cfg.steps + 1), rec["step"] + 1, final=rec.get("stopped") is not None,
                       rate=math.nan, tail=f"best {math.nan if rec['best_loss'] is None else rec['best_loss']:.6g}")

        found = run_search(cfg, value, value_and_grad, theta0, rows, on_step=on_step, rule=rule)
    history = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines() if line.strip()]
    elapsed = float(history[-1]["seconds"])
    best_step = int(min(range(len(history)), key=lambda k: math.inf if history[k]["best_loss"] is None else history[k]["best_loss"]))
    best = {"step": best_step, "loss": float(found["loss"]), "theta": np.asarray(found["theta"]).tolist()}
    tuned_ctrl = tuned_controller(cfg, param, problem.base, jnp.asarray(found["theta"]))
    log(f"{cfg.search}: best training loss {found['loss']:.6g}, stopped: {found['stopped']} after "
        f"{history[-1]['rollouts']} rollouts ({elapsed:.0f} s)")
    search = {"search": cfg.search, "stopped": found["stopped"], "rollouts": history[-1]["rollouts"],
              "starts": cfg.starts, "sigma": cfg.sigma, "space": cfg.space, "seconds": round(elapsed, 1),
              "first_step_seconds": history[0]["seconds"], "load_average_start": load,
              "cpu_seconds": round(time.process_time() - cpu0, 1),
              "load_average_end": [round(x, 2) for x in os.getloadavg()],
              "step_rule": {"dt": rule.dt, "plants": int(np.size(rule.plants.m2)),
                            "rejected": int(sum(h.get("rejected_rule", 0) for h in history)),
                            "candidates": int(history[-1]["rollouts"] // rows),
                            "limit_of_tuned_s": rule.limit(found["theta"])},
              **({"budget": budget} if budget else {})}
    tuned = report.write_results(out, cfg, param, train, heldout, tuned_ctrl, history, best, elapsed, log=log,
                                 command=command, figure=figure, search=search)
    lock.release()
    return TuneResult(tuned=tuned, controller=tuned_ctrl, out_dir=out)


def history_curve(history: list[dict[str, Any]]) -> dict[str, list]:
    """(seconds, rollouts, best loss) of a run's log records, for the comparison figure."""
    return {"seconds": [h["seconds"] for h in history], "rollouts": [h["rollouts"] for h in history],
            "best_loss": [h["best_loss"] for h in history]}
