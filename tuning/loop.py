"""The optax loop behind ``furuta-jax tune --out DIR``: :func:`tune`.

Writes into DIR:

- ``config.json``: the effective configuration (written first);
- ``log.jsonl``: one JSON object per step (loss at the step's gains, the gains, the
  number of failed training cases, whether the guard took the step back, the step
  scale, the gradient norm, seconds);
- ``checkpoint.json`` (:mod:`tuning.checkpoint`): theta, the optimiser state and the
  best iterate, every ``checkpoint_every`` steps and at the end; ``resume=True``
  continues from it and gives the same result as an uninterrupted run;
- ``tuned.json``, ``comparison.md``, ``loss.png`` (see :mod:`tuning.report`).

The tuned gains are the best iterate (lowest training loss) over the run, not the last.
With ``guard`` (default) a step that makes a training case fail that the last accepted
point stabilizes is taken back and retried with half the step: the loss has a cliff where
a case stops being stabilized, and the gradient of the stabilized cases often points
over it (faster convergence of the arm until the pendulum falls). The trust region and the
stopping rule are those of :mod:`tuning.stopping` (``stopped``: converged, stalled or
budget, in tuned.json's history). ``search`` other than ``"adam"`` runs :mod:`tuning.search`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax._internal.folders import hold, open_append
from furuta_jax.controllers import NdoSmc
from furuta_jax.output.io import read_json, write_json, write_text
from furuta_jax.output.progress import Progress, compile_notice
from furuta_jax.output.rundir import RunDir
from furuta_jax.sim.simulation import STABILIZED
from furuta_jax.tuning.cases import as_arrays
from furuta_jax.tuning.checkpoint import CHECKPOINT, Checkpoint, load_checkpoint, log_records, save_checkpoint
from furuta_jax.tuning.config import RESUME_MUTABLE, TuneConfig
from furuta_jax.tuning.objective import Weights, make_problem, value_and_grad
from furuta_jax.tuning.parametrization import Parametrization, build_controller, from_unconstrained, to_unconstrained
from furuta_jax.tuning.reductions import REDUCTIONS
from furuta_jax.tuning.rig_draws import draw_rig, expand_cases
from furuta_jax.tuning.search_config import RESUMABLE_SEARCHES
from furuta_jax.tuning.stopping import stop_reason, trust_update

__all__ = ["make_optimizer", "guard_rejects", "build_problem", "tuned_controller", "tune", "TuneResult", "ALL_FAIL_WARNING",
           "PENALTY_STEPS", "penalty_warning", "steady_rate", "COMPILE_SECONDS"]

ALL_FAIL_WARNING = ("warning: every training case fails at the start: the loss is only the failure penalty; "
                    "lengthen --t-final or check the gains")
"""Logged when no training case is stabilized at step 0 (the gradient then only pushes the end state)."""
PENALTY_STEPS = 5
"""Consecutive steps with every training case failed before :func:`penalty_warning` is logged."""


def penalty_warning(step: int, streak: int, n_failed: int, n_cases: int) -> str | None:
    """The warning for a step whose loss sits at the failure penalty (every training case failed for
    ``streak`` consecutive steps up to ``step``), or ``None``: logged at step 0 and once the streak reaches
    :data:`PENALTY_STEPS`."""
    if n_cases == 0 or n_failed < n_cases:
        return None
    if step == 0 and streak == 1:
        return ALL_FAIL_WARNING
    if streak == PENALTY_STEPS:
        return (f"warning: the loss has sat at the failure penalty for {streak} steps (step {step}: all {n_cases} "
                "training cases fail); the gradient only pulls the end states; lower --learning-rate, lengthen "
                "--t-final or start from other gains")
    return None


def steady_rate(seconds) -> float | None:
    """Steps/s of a session's step times (s) without its first step (the compilation), ``None`` before two steps
    (the progress line then shows ``ETA ?``)."""
    rest = list(seconds)[1:]
    return len(rest) / sum(rest) if rest and sum(rest) > 0 else None
COMPILE_SECONDS = {"reverse": 25.0, "forward": 15.0}
"""Rough XLA compile time (s; measured on a shared 2-core CPU) of the objective and its gradient per
``grad_mode``, for the notice before it."""


def make_optimizer(cfg: TuneConfig):
    """Optimiser of the run (an ``optax.GradientTransformation``): optional clip_by_global_norm, then the
    optimiser with its schedule."""
    import optax

    lr, n, end = cfg.learning_rate, cfg.steps, cfg.learning_rate * cfg.final_lr_ratio
    schedule = {
        "constant": lambda: optax.constant_schedule(lr),
        "cosine": lambda: optax.cosine_decay_schedule(lr, n, alpha=cfg.final_lr_ratio),
        "exponential": lambda: optax.exponential_decay(lr, transition_steps=n, decay_rate=cfg.final_lr_ratio),
        "warmup_cosine": lambda: optax.warmup_cosine_decay_schedule(0.0, lr, max(1, n // 10), n, end_value=end),
    }[cfg.schedule]()
    opt = {
        "adam": lambda: optax.adam(schedule),
        "adamw": lambda: optax.adamw(schedule),
        "sgd": lambda: optax.sgd(schedule, momentum=0.9),
        "rmsprop": lambda: optax.rmsprop(schedule),
    }[cfg.optimizer]()
    return optax.chain(optax.clip_by_global_norm(cfg.clip), opt) if cfg.clip is not None else opt



def guard_rejects(failed_cases, accepted_failed_cases) -> bool:
    """True when a case fails that the last accepted point stabilized (the step is taken back)."""
    return any(bool(f) and not bool(a) for f, a in zip(failed_cases, accepted_failed_cases))


@dataclasses.dataclass
class TuneResult:
    """Outcome of :func:`tune`: the tuned.json mapping and the controllers compared."""

    tuned: dict[str, Any]
    controller: NdoSmc
    out_dir: Path


def _gain_record(theta, param: Parametrization) -> dict[str, float]:
    """The gains (paper units) at unconstrained ``theta`` (for log.jsonl)."""
    return {k: float(v) for k, v in from_unconstrained(jnp.asarray(theta), param).items()}


def tuned_controller(cfg: TuneConfig, param: Parametrization, base: NdoSmc, theta) -> NdoSmc:
    """The NDO-SMC of the unconstrained gains ``theta`` (concrete, validated), its nominal
    model (A, B) and the gains not tuned from ``base`` (with ``--preset``: the preset's design)."""
    Q, R = cfg.start_Q()
    ctrl = jax.tree_util.tree_map(lambda a: np.asarray(a), build_controller(theta, param, base, Q, R))
    return NdoSmc.paper(K=ctrl.K, A=ctrl.A, B=ctrl.B, p=ctrl.p, c1=float(ctrl.c1), c2=float(ctrl.c2),
                        gamma=float(ctrl.gamma), Omega=float(ctrl.Omega), assignment=cfg.assignment,
                        compensation=cfg.compensation)


def build_problem(cfg: TuneConfig, cases, *, rig_draws: bool = True):
    """The objective over ``cases`` with the run's starting controller, weights and simulation settings;
    with ``cfg.rig_draws = D >= 1`` (and ``rig_draws``) each case runs on D seeded rig draws
    (``tuning.rig_draws``: rows case-major, N D in all)."""
    params, z0, dist = as_arrays(cases, cfg.nominal())
    spec, rig = cfg.rig_draw_spec(), None
    if rig_draws and spec.active:
        rig = draw_rig(spec, cfg.rig, len(z0), cfg.train_seed)
        params, z0, dist = expand_cases(params, z0, dist, spec.draws)
    Q, R = cfg.start_Q()
    w = cfg.weights
    weights = Weights(phi1=w["phi1"], phi2=w["phi2"], effort=w["effort"], chattering=w["chattering"], penalty=cfg.penalty,
                      reduction=float(REDUCTIONS.index(cfg.objective)), alpha=cfg.alpha, temperature=cfg.temperature)
    return make_problem(cfg.start_controller(), params, z0, dist, cfg.sim_config(), weights, Q=Q, R=R, rig=rig)



def _resume_state(cfg: TuneConfig, out: Path, n_theta: int, opt_template) -> Checkpoint:
    """The checked checkpoint of the run in ``out`` (``ValueError`` before anything is written)."""
    ckpt_path, cfg_path = out / CHECKPOINT, out / "config.json"
    if not ckpt_path.exists() or not cfg_path.exists():
        raise ValueError(f"--resume: no checkpoint in {out} (expected {ckpt_path.name} and {cfg_path.name})")
    saved = TuneConfig.from_stored(read_json(cfg_path, "--resume config"), where=str(cfg_path))
    if cfg.fingerprint() != saved.fingerprint():
        raise ValueError(f"--resume: the configuration differs from the one in {cfg_path} (only {list(RESUME_MUTABLE)} may change)")
    return load_checkpoint(RunDir(out, saved.fingerprint()), n_theta, opt_template, owner=str(cfg_path), steps=cfg.steps)


def _keep_log_before(log_path: Path, start: int, best: dict) -> None:
    """Keep the log lines of steps < ``start`` (checked: :func:`furuta_jax.tuning.checkpoint.log_records`)
    and drop the rest (they are run again); ``ValueError`` naming the file for a damaged line."""
    kept = log_records(log_path, start, best)
    write_text(log_path, "".join(json.dumps(r, allow_nan=False) + "\n" for r in kept))


def tune(cfg: TuneConfig, out_dir, *, resume: bool = False, progress: bool = True,
         log: Callable[[str], None] | None = None, command: str | None = None, figure=None) -> TuneResult:
    """Run the optimiser, write results into ``out_dir`` and return them.

    Args:
        cfg: the run. out_dir: output folder (created). resume: continue from
            ``out_dir/checkpoint.json`` (the configuration must match ``out_dir/config.json``
            except ``steps`` and ``checkpoint_every``; a malformed checkpoint is a
            ``ValueError`` naming it). progress: progress bar and compile notice on stderr.
        log: receives one-line messages. command: recorded in the outputs.
        figure: format and dpi of the loss figure (:class:`furuta_jax.output.figure.FigureOptions`; default PNG).
    """
    from furuta_jax.tuning import report

    log = log or (lambda m: None)
    cfg = cfg.validate()
    if resume and cfg.search not in RESUMABLE_SEARCHES:
        if not (Path(out_dir) / "config.json").exists():  # no run there at all: say that first
            raise ValueError(f"--resume: no checkpoint in {out_dir} (expected {CHECKPOINT} and config.json)")
        raise ValueError(f"--resume works only with --search {' or '.join(RESUMABLE_SEARCHES)} (this run's search is "
                         f"{cfg.search}, which writes no checkpoint: run it again without --resume)")
    if cfg.search != "adam":
        from furuta_jax.tuning.search import tune_search

        return tune_search(cfg, out_dir, progress=progress, log=log, command=command, figure=figure)
    out = Path(out_dir)
    log_path, cfg_path = out / "log.jsonl", out / "config.json"
    param = cfg.parametrization()
    optimizer = make_optimizer(cfg)
    theta = to_unconstrained(cfg.start_values(), param)
    opt_state = optimizer.init(theta)
    ckpt = _resume_state(cfg, out, int(np.size(theta)), opt_state) if resume else None
    lock = hold(out)  # one run per folder (a second one is refused); stale temporary files removed
    write_json(cfg_path, cfg.as_dict())
    run = RunDir(out, cfg.fingerprint(), log=log)

    train, heldout = cfg.case_sets()
    problem = build_problem(cfg, train)
    from furuta_jax.tuning.steprule import step_rule

    rule = step_rule(cfg, param, problem.base, train)  # a point beyond it is neither a best nor a step taken
    best = {"step": -1, "loss": None, "theta": np.asarray(theta).tolist()}
    accepted, trust = None, 1.0
    start = 0
    if ckpt is not None:
        start, theta, opt_state = ckpt.step, ckpt.theta, ckpt.opt_state
        best, accepted, trust = ckpt.best, ckpt.accepted, ckpt.trust
        _keep_log_before(log_path, start, best)
        log(f"resuming at step {start} of {cfg.steps}")
    elif os.path.lexists(log_path):
        log_path.unlink()  # a link there is removed, never followed

    bar = Progress(cfg.steps + 1, "tune", unit="steps", enabled=progress)
    sim = cfg.sim_config()
    compile_notice(("tune", cfg.grad_mode, param, len(train) * max(1, cfg.rig_draws), sim.n_steps, sim.chunk, cfg.solver),
                   f"the tuning objective and its {cfg.grad_mode}-mode gradient", COMPILE_SECONDS[cfg.grad_mode],
                   enabled=progress)
    streak, times, bests, stopped, restarts = 0, [], [], None, 0
    train_rows = len(train) * max(1, cfg.rig_draws)
    with open_append(log_path) as logf:
        for step in range(start, cfg.steps + 1):
            t0 = time.perf_counter()
            (loss, aux), grad = value_and_grad(theta, problem, param, cfg.grad_mode)
            loss = float(loss) if np.isfinite(float(loss)) else None  # finite by construction; never NaN in the log
            grad = np.asarray(grad)
            finite = bool(np.all(np.isfinite(grad)))
            failed_cases = [bool(f) for f in np.asarray(aux.status) != STABILIZED]
            failed = int(sum(failed_cases))
            streak = streak + 1 if failed_cases and all(failed_cases) else 0
            warning = penalty_warning(step, streak, failed, len(failed_cases))
            if warning:
                log(warning)
            # The guard: a step that makes a training case fail that the last accepted point
            # stabilizes is taken back and retried with half the step (no optimiser update).
            rejected = bool(cfg.guard and accepted is not None and guard_rejects(failed_cases, accepted["failed_cases"]))
            beyond = bool(rule.beyond(rule.limit(theta)))
            rejected = rejected or (beyond and accepted is not None)
            record = {"step": step, "loss": loss, "failed": failed, "rejected": rejected, "rejected_rule": beyond, "trust": trust,
                      "grad_norm": float(np.linalg.norm(grad)) if finite else None, "grad_finite": finite,
                      "gains": _gain_record(theta, param), "seconds": round(time.perf_counter() - t0, 3)}
            if loss is not None and not beyond and (best["loss"] is None or loss < best["loss"]):
                best = {"step": step, "loss": loss, "theta": np.asarray(theta).tolist()}
            bests.append(best["loss"])
            stopped = stop_reason(bests, steps_done=step, max_steps=cfg.steps, rollouts=(step + 1) * train_rows,
                                  seconds=sum(times) + time.perf_counter() - t0, tol=cfg.tol, window=cfg.window,
                                  patience=cfg.patience, max_rollouts=cfg.max_rollouts, max_seconds=cfg.max_seconds)
            record["stopped"] = stopped
            logf.write(json.dumps(record, allow_nan=False) + "\n")
            logf.flush()
            times.append(time.perf_counter() - t0)
            bar.update(step + 1, step + 1 - start, final=step == cfg.steps, rate=steady_rate(times) or math.nan,
                       tail=f"loss {math.nan if loss is None else loss:.6g} failed {failed}/{len(failed_cases)}")
            if stopped is not None:
                break  # the final gains are evaluated, not updated
            if rejected:
                trust, restart = trust_update(trust, True)
                if restart:  # rejected at the floor: back to the best point, fresh optimiser state
                    restarts += 1
                    theta, opt_state, accepted = jnp.asarray(np.array(best["theta"])), optimizer.init(theta), None
                else:
                    theta = jnp.asarray(accepted["theta"]) + trust * jnp.asarray(accepted["updates"])
            else:
                g = jnp.asarray(grad if finite else np.zeros_like(grad))
                updates, opt_state = optimizer.update(g, opt_state, theta)
                if accepted is not None:
                    trust, _ = trust_update(trust, False)
                accepted = {"theta": np.asarray(theta).tolist(), "failed_cases": failed_cases,
                            "updates": np.asarray(updates).tolist()}
                theta = theta + trust * updates
            if (step + 1) % cfg.checkpoint_every == 0 or step + 1 >= cfg.steps:
                save_checkpoint(run, step + 1, theta, opt_state, best, accepted, trust)
    history = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines() if line.strip()]
    elapsed = float(sum(h["seconds"] for h in history))  # optimiser time over all sessions of the run

    if best["loss"] is None:
        if any(h.get("rejected_rule") for h in history):
            raise ValueError(f"every step's gains need a step below dt = {cfg.dt:g} s (the step-size rule, see {log_path}); "
                             "give a smaller --dt or other starting gains")
        raise ValueError(f"no step gave a finite loss (see {log_path}); try other starting gains or a smaller learning rate")
    tuned_ctrl = tuned_controller(cfg, param, problem.base, jnp.asarray(np.array(best["theta"], dtype=float)))
    log(f"best training loss {best['loss']:.6g} at step {best['step']} ({elapsed:.0f} s); comparing on train and held-out cases")
    stopped = history[-1].get("stopped") or "budget"
    log(f"stopped: {stopped} after {history[-1]['step']} steps ({restarts} restarts from the best point this session)")
    tuned = report.write_results(out, cfg, param, train, heldout, tuned_ctrl, history, best, elapsed, log=log,
                                 command=command, figure=figure, search={"search": "adam", "stopped": stopped,
                                                                         "rollouts": len(history) * train_rows})
    lock.release()  # on an error, when the frame goes (or with the process)
    return TuneResult(tuned=tuned, controller=tuned_ctrl, out_dir=out)
