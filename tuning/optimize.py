"""The optax loop behind ``furuta-jax tune --out DIR``.

A run is described by a :class:`TuneConfig` (from a JSON or TOML file, then flags).
:func:`tune` writes into DIR:

- ``config.json``: the effective configuration (written first);
- ``log.jsonl``: one JSON object per step (loss at the step's gains, the gains, the
  number of failed training cases, whether the guard took the step back, the step
  scale, the gradient norm, seconds);
- ``checkpoint.json``: theta, the optimiser state and the best iterate, every
  ``checkpoint_every`` steps and at the end; ``resume=True`` continues from it and
  gives the same result as an uninterrupted run;
- ``tuned.json``, ``comparison.md``, ``loss.png`` (see :mod:`tuning.report`).

The tuned gains are the best iterate (lowest training loss) over the run, not the last.
With ``guard`` (default) a step that makes a training case fail that the last accepted
point stabilizes is taken back and retried with half the step: the loss has a cliff where
a case stops being stabilized, and the gradient of the stabilized cases often points
over it (faster convergence of the arm until the pendulum falls).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA, NdoSmc
from furuta_jax.io import read_json, write_json, write_text
from furuta_jax.linear import lqr
from furuta_jax.observer import ASSIGNMENTS
from furuta_jax.simulation import FAST_DT, SOLVERS, STABILIZED, SimConfig
from tuning.cases import HARD, CaseSpec, as_arrays, training_and_heldout
from tuning.objective import GRAD_MODES, Weights, make_problem, value_and_grad
from tuning.parametrization import Parametrization, build_controller, expand_names, from_unconstrained, gains_of, \
    to_unconstrained

__all__ = ["TuneConfig", "OPTIMIZERS", "SCHEDULES", "load_config", "make_optimizer", "guard_rejects", "tune", "TuneResult"]

OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop")
SCHEDULES = ("constant", "cosine", "exponential", "warmup_cosine")
WEIGHT_NAMES = ("phi1", "phi2", "effort", "chattering")
_RESUME_MUTABLE = ("steps", "checkpoint_every")


def _is_number(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _is_int(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, np.integer))


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """A tuning run.

    Attributes:
        tune: gain names or groups to tune (``tuning.parametrization.GAINS``, ``GROUPS``).
        K: starting sliding surface: ``"printed"``, ``"lqr"`` (K_LQR of Q, R) or 4 numbers.
        Q, R: starting LQR weights (diagonal of Q, 4 numbers > 0; R > 0); the paper's by default.
        start: starting values replacing the paper's for any tunable name (e.g. ``{"c1": 20}``).
        Omega, assignment, compensation: NDO-SMC settings (see ``furuta_jax.NdoSmc``).
        weights: ``{"phi1", "phi2"}`` (> 0) and ``{"effort", "chattering"}`` (>= 0) of the objective.
        penalty: loss of a failed case (> 0; see ``tuning.objective``).
        optimizer: one of ``OPTIMIZERS``. learning_rate: > 0 (steps in log-gain units).
        schedule: one of ``SCHEDULES`` (decays to ``final_lr_ratio`` of the rate over ``steps``).
        clip: clip_by_global_norm threshold on the gradient (> 0; ``None``: no clipping).
        steps: optimiser steps (>= 1). checkpoint_every: steps between checkpoints (>= 1).
        grad_mode: ``"reverse"`` or ``"forward"`` (see ``tuning.objective.value_and_grad``).
        train_cases, heldout_cases: numbers of cases; train_seed, heldout_seed: their seeds (differ).
        include_paper_cases: put IC-(1) and IC-(2) on the paper's varied plant into the training set.
        cases: the random-case distribution (``tuning.cases.CaseSpec`` fields).
        hard_train_cases, hard_heldout_cases: numbers of cases from the ``hard_cases``
            distribution (default ``tuning.cases.HARD``, around IC-(2)) added to each set.
        hard_cases: ``CaseSpec`` fields replacing those of ``tuning.cases.HARD``.
        t_final, dt, solver, chunk: simulation horizon (s), step (s), integrator, steps per
            checkpointed chunk (``chunk`` must divide t_final / dt).
        map_grid: points per axis of a (phi1, phi2) stability map over which the stabilized
            fraction is compared (0: no map).
        guard: take back a step that makes a training case fail that the last accepted point
            stabilizes and retry it with half the step (the step recovers by 1.5x per accepted step).
        reference_check: re-simulate the first two training cases with the classic-RK4
            reference (dt <= 5e-5 s) and report the objective's relative difference.
    """

    tune: tuple[str, ...] = ("p1", "p2", "p3", "p4", "c1", "c2", "gamma")
    K: Any = "printed"
    Q: tuple[float, ...] = tuple(float(v) for v in np.diag(paper.Q))
    R: float = float(paper.R)
    start: Mapping[str, float] = dataclasses.field(default_factory=dict)
    Omega: float = DEFAULT_OMEGA
    assignment: str = "as_printed"
    compensation: str = "consistent"
    weights: Mapping[str, float] = dataclasses.field(default_factory=lambda: {"phi1": 1.0, "phi2": 1.0, "effort": 0.0, "chattering": 0.0})
    penalty: float = 1e4
    optimizer: str = "adam"
    learning_rate: float = 0.05
    schedule: str = "constant"
    final_lr_ratio: float = 0.1
    clip: float | None = 10.0
    steps: int = 50
    checkpoint_every: int = 10
    grad_mode: str = "reverse"
    train_cases: int = 12
    heldout_cases: int = 16
    train_seed: int = 0
    heldout_seed: int = 1
    include_paper_cases: bool = True
    cases: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    hard_train_cases: int = 0
    hard_heldout_cases: int = 0
    hard_cases: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    t_final: float = 20.0
    dt: float = FAST_DT
    solver: str = "lawson_rk4"
    chunk: int = 1000
    map_grid: int = 0
    guard: bool = True
    reference_check: bool = False

    # -- construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "config") -> "TuneConfig":
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: must be an object/table of settings")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{where}: unknown setting(s) {unknown}; allowed: {sorted(names)}")
        data = dict(data)
        if "weights" in data:
            w = data["weights"]
            if not isinstance(w, Mapping):
                raise ValueError(f"{where}: weights must be an object like {{\"phi1\": 1, \"phi2\": 1}}")
            data["weights"] = {**cls().weights, **w}
        if isinstance(data.get("tune"), str):
            data["tune"] = tuple(s.strip() for s in data["tune"].split(",") if s.strip())
        for key in ("tune", "Q"):
            if isinstance(data.get(key), list):
                data[key] = tuple(data[key])
        if isinstance(data.get("K"), tuple):
            data["K"] = list(data["K"])
        return cls(**data).validate()

    def replace(self, **changes) -> "TuneConfig":
        return TuneConfig.from_dict({**self.as_dict(), **{k: v for k, v in changes.items() if v is not None}})

    def as_dict(self) -> dict[str, Any]:
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            out[f.name] = list(v) if isinstance(v, tuple) else (dict(v) if isinstance(v, Mapping) else v)
        return out

    # -- checks
    def validate(self) -> "TuneConfig":
        """Raise ``ValueError`` naming the first bad setting."""
        names = expand_names(self.tune)
        for key in sorted(self.weights):
            if key not in WEIGHT_NAMES:
                raise ValueError(f"weights: unknown weight {key!r}; allowed: {list(WEIGHT_NAMES)}")
        for key in WEIGHT_NAMES:
            v = self.weights.get(key)
            if not _is_number(v):
                raise ValueError(f"weights.{key} must be a finite number; got {v!r}")
            if key in ("phi1", "phi2") and not v > 0:
                raise ValueError(f"weights.{key} must be > 0; got {v:g}")
            if v < 0:
                raise ValueError(f"weights.{key} must be >= 0; got {v:g}")
        for key in ("penalty", "learning_rate", "R", "Omega"):
            v = getattr(self, key)
            if not _is_number(v) or not v > 0:
                raise ValueError(f"{key} must be a finite number > 0; got {v!r}")
        if self.clip is not None and (not _is_number(self.clip) or not self.clip > 0):
            raise ValueError(f"clip must be a finite number > 0 (or null: no clipping); got {self.clip!r}")
        if not _is_number(self.final_lr_ratio) or not 0 < self.final_lr_ratio <= 1:
            raise ValueError(f"final_lr_ratio must be in (0, 1]; got {self.final_lr_ratio!r}")
        for key in ("steps", "checkpoint_every", "chunk"):
            v = getattr(self, key)
            if not _is_int(v) or v < 1:
                raise ValueError(f"{key} must be an integer >= 1; got {v!r}")
        if not _is_int(self.map_grid) or self.map_grid < 0 or self.map_grid == 1:
            raise ValueError(f"map_grid must be 0 (no map) or an integer >= 2; got {self.map_grid!r}")
        for key, allowed in (("optimizer", OPTIMIZERS), ("schedule", SCHEDULES), ("grad_mode", GRAD_MODES),
                             ("solver", SOLVERS), ("assignment", ASSIGNMENTS), ("compensation", COMPENSATIONS)):
            if getattr(self, key) not in allowed:
                raise ValueError(f"{key} must be one of {list(allowed)}; got {getattr(self, key)!r}")
        if len(self.Q) != 4 or not all(_is_number(q) and q > 0 for q in self.Q):
            raise ValueError(f"Q must be 4 finite numbers > 0 (the diagonal); got {list(self.Q)!r}")
        if not (self.K in ("printed", "lqr") or (isinstance(self.K, list) and len(self.K) == 4 and all(_is_number(k) for k in self.K))):
            raise ValueError(f"K must be 'printed', 'lqr' or 4 finite numbers; got {self.K!r}")
        for key, v in dict(self.start).items():
            if key not in expand_names([key]) or not _is_number(v):
                raise ValueError(f"start.{key} must be a finite number; got {v!r}")
        for key in ("train_seed", "heldout_seed"):
            if not _is_int(getattr(self, key)):
                raise ValueError(f"{key} must be an integer; got {getattr(self, key)!r}")
        for key in ("include_paper_cases", "guard", "reference_check"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"{key} must be true or false; got {getattr(self, key)!r}")
        self.case_sets()
        self.sim_config()
        if self.solver == "rk4" and self.dt > 1e-4:
            raise ValueError(f"dt must be at most 1e-4 s with solver rk4 (the observer's stiff pole); got {self.dt:g}")
        if self.sim_config().n_steps % self.chunk:
            raise ValueError(f"chunk ({self.chunk}) must divide the number of steps t_final / dt = {self.sim_config().n_steps}")
        self.parametrization()
        return dataclasses.replace(self, tune=names)

    def case_spec(self, group: str = "cases") -> CaseSpec:
        data = getattr(self, group)
        if not isinstance(data, Mapping):
            raise ValueError(f"{group} must be an object with keys " + ", ".join(f.name for f in dataclasses.fields(CaseSpec)))
        allowed = {f.name for f in dataclasses.fields(CaseSpec)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f"{group}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
        base = HARD if group == "hard_cases" else CaseSpec()
        return dataclasses.replace(base, **data).validate(group)

    def case_sets(self):
        """(training cases, held-out cases) of this run."""
        return training_and_heldout(self.train_cases, self.heldout_cases, train_seed=self.train_seed,
                                    heldout_seed=self.heldout_seed, include_paper=self.include_paper_cases,
                                    spec=self.case_spec(), n_hard_train=self.hard_train_cases,
                                    n_hard_heldout=self.hard_heldout_cases, hard=self.case_spec("hard_cases"))

    def sim_config(self) -> SimConfig:
        if not _is_number(self.t_final) or not self.t_final > 0:
            raise ValueError(f"t_final must be a finite number > 0 (s); got {self.t_final!r}")
        if not _is_number(self.dt) or not self.dt > 0:
            raise ValueError(f"dt must be a finite number > 0 (s); got {self.dt!r}")
        return SimConfig(t_final=float(self.t_final), dt=float(self.dt), solver=self.solver, chunk=int(self.chunk),
                         checkpoint=True).validate()

    # -- derived objects
    def start_K(self) -> np.ndarray:
        if isinstance(self.K, list):
            return np.asarray(self.K, dtype=float)
        if self.K == "lqr":
            return np.array(_lqr_gain(tuple(float(q) for q in self.Q), float(self.R)))
        return np.asarray(paper.K, dtype=float)

    def paper_controller(self) -> NdoSmc:
        """The paper's gains (printed K) with this run's Omega and modes: the reference."""
        return NdoSmc.paper(Omega=self.Omega, assignment=self.assignment, compensation=self.compensation)

    def start_controller(self) -> NdoSmc:
        s = dict(self.start)
        p = [s.get(f"p{i + 1}", paper.P_GAINS[i]) for i in range(4)]
        K = self.start_K()
        K = np.array([s.get(f"K{i + 1}", K[i]) for i in range(4)])
        return NdoSmc.paper(K=K, p=p, c1=s.get("c1", paper.C1), c2=s.get("c2", paper.C2), gamma=s.get("gamma", paper.GAMMA),
                            Omega=s.get("Omega", self.Omega), assignment=self.assignment, compensation=self.compensation)

    def start_Q(self):
        s = dict(self.start)
        return np.diag([s.get(f"q{i + 1}", q) for i, q in enumerate(self.Q)]), float(s.get("r", self.R))

    def parametrization(self) -> Parametrization:
        return Parametrization.create(self.tune, K_start=self.start_controller().K)

    def start_values(self) -> dict[str, float]:
        Q, R = self.start_Q()
        return gains_of(self.start_controller(), Q, R)

    def fingerprint(self) -> str:
        d = {k: v for k, v in self.as_dict().items() if k not in _RESUME_MUTABLE}
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=16)
def _lqr_gain(Q_diag: tuple, R: float) -> tuple:
    """K_LQR of the paper's (A, B) for diagonal Q (cached: validation asks for it often)."""
    K, _ = lqr(jnp.asarray(paper.A), jnp.asarray(paper.B), jnp.diag(jnp.asarray(Q_diag)), R)
    return tuple(float(k) for k in np.asarray(K))


def _load_toml(path):
    import tomllib

    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ValueError(f"--config: file not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"--config: not valid TOML ({path}: {e})") from None
    except OSError as e:
        raise ValueError(f"--config: cannot read {path}: {e.strerror}") from None


def load_config(path) -> dict[str, Any]:
    """Settings from a JSON (``.json``) or TOML (``.toml``, anything else tried as JSON) file."""
    text_path = str(path)
    data = _load_toml(path) if text_path.endswith(".toml") else read_json(path, "--config")
    if not isinstance(data, Mapping):
        raise ValueError(f"--config: {path} must hold an object/table of settings")
    return dict(data)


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


# ----------------------------------------------------------------------------- checkpoints


def _state_to_json(opt_state) -> list:
    leaves = jax.tree_util.tree_leaves(opt_state)
    return [{"dtype": str(np.asarray(a).dtype), "shape": list(np.shape(a)), "data": np.asarray(a).reshape(-1).tolist()} for a in leaves]


def _state_from_json(template, data: list):
    leaves, treedef = jax.tree_util.tree_flatten(template)
    if len(leaves) != len(data):
        raise ValueError("checkpoint: optimiser state does not match the configuration")
    new = [jnp.asarray(np.array(d["data"], dtype=d["dtype"]).reshape(d["shape"])) for d in data]
    return jax.tree_util.tree_unflatten(treedef, new)


def _save_checkpoint(path, step, theta, opt_state, best, fingerprint, accepted, trust):
    write_json(path, {"step": step, "fingerprint": fingerprint, "theta": np.asarray(theta).tolist(),
                      "opt_state": _state_to_json(opt_state), "best": best, "accepted": accepted, "trust": trust})


# ----------------------------------------------------------------------------- progress


class Progress:
    """A one-line progress bar with the loss on a text stream (redrawn on a terminal)."""

    def __init__(self, total: int, stream=None, enabled: bool = True):
        self.total, self.stream, self.enabled = total, stream or sys.stderr, enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.every = 1 if self.tty else max(1, total // 10)
        self.t0 = time.perf_counter()

    def update(self, step: int, loss: float, failed: int) -> None:
        if not self.enabled:
            return
        done = step + 1
        if not self.tty and done % self.every and done != self.total:
            return
        width = 24
        filled = int(width * done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        line = f"tune [{bar}] {done}/{self.total} loss {loss:.6g} failed {failed} ({time.perf_counter() - self.t0:.0f} s)"
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ----------------------------------------------------------------------------- the loop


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
    return {k: float(v) for k, v in from_unconstrained(jnp.asarray(theta), param).items()}


def build_problem(cfg: TuneConfig, cases):
    params, z0, dist = as_arrays(cases)
    Q, R = cfg.start_Q()
    w = cfg.weights
    weights = Weights(phi1=w["phi1"], phi2=w["phi2"], effort=w["effort"], chattering=w["chattering"], penalty=cfg.penalty)
    return make_problem(cfg.start_controller(), params, z0, dist, cfg.sim_config(), weights, Q=Q, R=R)


def tune(cfg: TuneConfig, out_dir, *, resume: bool = False, progress: bool = True,
         log: Callable[[str], None] | None = None, command: str | None = None) -> TuneResult:
    """Run the optimiser, write results into ``out_dir`` and return them.

    Args:
        cfg: the run. out_dir: output folder (created). resume: continue from
            ``out_dir/checkpoint.json`` (the configuration must match ``out_dir/config.json``
            except ``steps`` and ``checkpoint_every``). progress: progress bar on stderr.
        log: receives one-line messages. command: recorded in the outputs.
    """
    import optax

    from tuning import report

    log = log or (lambda m: None)
    out = Path(out_dir)
    ckpt_path, log_path, cfg_path = out / "checkpoint.json", out / "log.jsonl", out / "config.json"
    cfg = cfg.validate()
    if resume:
        if not ckpt_path.exists() or not cfg_path.exists():
            raise ValueError(f"--resume: no checkpoint in {out} (expected {ckpt_path.name} and {cfg_path.name})")
        saved = TuneConfig.from_dict(read_json(cfg_path, "--resume config"), where=str(cfg_path))
        ckpt = read_json(ckpt_path, "--resume checkpoint")
        if ckpt.get("fingerprint") != saved.fingerprint():
            raise ValueError(f"--resume: {ckpt_path} does not belong to {cfg_path}")
        if cfg.fingerprint() != saved.fingerprint():
            raise ValueError(f"--resume: the configuration differs from the one in {cfg_path} (only {list(_RESUME_MUTABLE)} may change)")
    out.mkdir(parents=True, exist_ok=True)
    write_json(cfg_path, cfg.as_dict())

    train, heldout = cfg.case_sets()
    param = cfg.parametrization()
    problem = build_problem(cfg, train)
    optimizer = make_optimizer(cfg)
    theta = to_unconstrained(cfg.start_values(), param)
    opt_state = optimizer.init(theta)
    best = {"step": -1, "loss": None, "theta": np.asarray(theta).tolist()}
    accepted, trust = None, 1.0
    start = 0
    if resume:
        start = int(ckpt["step"])
        theta = jnp.asarray(np.array(ckpt["theta"], dtype=float))
        opt_state = _state_from_json(opt_state, ckpt["opt_state"])
        best, accepted, trust = ckpt["best"], ckpt.get("accepted"), float(ckpt.get("trust", 1.0))
        kept = []
        if log_path.exists():
            for line in log_path.read_text(encoding="utf-8").splitlines():
                try:
                    rec = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if rec.get("step", math.inf) < start:
                    kept.append(line)
        write_text(log_path, "".join(k + "\n" for k in kept))
        log(f"resuming at step {start} of {cfg.steps}")
    elif log_path.exists():
        log_path.unlink()

    bar = Progress(cfg.steps + 1, enabled=progress)
    with open(log_path, "a", encoding="utf-8") as logf:
        for step in range(start, cfg.steps + 1):
            t0 = time.perf_counter()
            (loss, aux), grad = value_and_grad(theta, problem, param, cfg.grad_mode)
            loss = float(loss) if np.isfinite(float(loss)) else None  # finite by construction; never NaN in the log
            grad = np.asarray(grad)
            finite = bool(np.all(np.isfinite(grad)))
            failed_cases = [bool(f) for f in np.asarray(aux.status) != STABILIZED]
            failed = int(sum(failed_cases))
            # The guard: a step that makes a training case fail that the last accepted point
            # stabilizes is taken back and retried with half the step (no optimiser update).
            rejected = bool(cfg.guard and accepted is not None and guard_rejects(failed_cases, accepted["failed_cases"]))
            record = {"step": step, "loss": loss, "failed": failed, "rejected": rejected, "trust": trust,
                      "grad_norm": float(np.linalg.norm(grad)) if finite else None, "grad_finite": finite,
                      "gains": _gain_record(theta, param), "seconds": round(time.perf_counter() - t0, 3)}
            if loss is not None and (best["loss"] is None or loss < best["loss"]):
                best = {"step": step, "loss": loss, "theta": np.asarray(theta).tolist()}
            logf.write(json.dumps(record, allow_nan=False) + "\n")
            logf.flush()
            bar.update(step, math.nan if loss is None else loss, failed)
            if step == cfg.steps:
                break  # the final gains are evaluated, not updated
            if rejected:
                trust *= 0.5
                theta = jnp.asarray(accepted["theta"]) + trust * jnp.asarray(accepted["updates"])
            else:
                g = jnp.asarray(grad if finite else np.zeros_like(grad))
                updates, opt_state = optimizer.update(g, opt_state, theta)
                if accepted is not None:
                    trust = min(1.0, 1.5 * trust)
                accepted = {"theta": np.asarray(theta).tolist(), "failed_cases": failed_cases,
                            "updates": np.asarray(updates).tolist()}
                theta = theta + trust * updates
            if (step + 1) % cfg.checkpoint_every == 0 or step + 1 == cfg.steps:
                _save_checkpoint(ckpt_path, step + 1, theta, opt_state, best, cfg.fingerprint(), accepted, trust)
    bar.close()
    history = [json.loads(line) for line in log_path.read_text(encoding="utf-8").splitlines() if line.strip()]
    elapsed = float(sum(h["seconds"] for h in history))  # optimiser time over all sessions of the run

    if best["loss"] is None:
        raise ValueError(f"no step gave a finite loss (see {log_path}); try other starting gains or a smaller learning rate")
    best_theta = jnp.asarray(np.array(best["theta"], dtype=float))
    Q, R = cfg.start_Q()
    tuned_ctrl = jax.tree_util.tree_map(lambda a: np.asarray(a), build_controller(best_theta, param, problem.base, Q, R))
    tuned_ctrl = NdoSmc.paper(K=tuned_ctrl.K, p=tuned_ctrl.p, c1=float(tuned_ctrl.c1), c2=float(tuned_ctrl.c2),
                              gamma=float(tuned_ctrl.gamma), Omega=float(tuned_ctrl.Omega), assignment=cfg.assignment,
                              compensation=cfg.compensation)
    log(f"best training loss {best['loss']:.6g} at step {best['step']} ({elapsed:.0f} s); comparing on train and held-out cases")
    tuned = report.write_results(out, cfg, param, train, heldout, tuned_ctrl, history, best, elapsed, log=log,
                                 command=command)
    return TuneResult(tuned=tuned, controller=tuned_ctrl, out_dir=out)


# ----------------------------------------------------------------------------- command line

_FLAG_KEYS = {"tune": "tune", "K": "K", "steps": "steps", "learning_rate": "learning_rate", "optimizer": "optimizer",
              "schedule": "schedule", "clip": "clip", "grad_mode": "grad_mode", "penalty": "penalty",
              "train_cases": "train_cases", "heldout_cases": "heldout_cases", "seed": "train_seed",
              "heldout_seed": "heldout_seed", "t_final": "t_final", "dt": "dt", "solver": "solver", "chunk": "chunk",
              "checkpoint_every": "checkpoint_every", "map_grid": "map_grid"}


def parse_weights(items) -> dict[str, float]:
    """``["phi1=1", "effort=0.01"]`` -> ``{"phi1": 1.0, "effort": 0.01}`` (``ValueError`` on bad input)."""
    out = {}
    for item in items or []:
        name, sep, value = str(item).partition("=")
        name = name.strip()
        if not sep or name not in WEIGHT_NAMES:
            raise ValueError(f"--weight must be NAME=VALUE with NAME one of {list(WEIGHT_NAMES)}; got {item!r}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ValueError(f"--weight {name} must be a number; got {value!r}") from None
    return out


def config_from_args(args) -> TuneConfig:
    """The run's configuration: the --config file (or, with --resume, DIR/config.json), then the flags."""
    data: dict[str, Any] = {}
    if args.config:
        data = load_config(args.config)
    elif args.resume and (Path(args.out) / "config.json").exists():
        data = read_json(Path(args.out) / "config.json", "--resume config")
    base = TuneConfig.from_dict(data, where=args.config or "config")
    flags = {key: getattr(args, attr) for attr, key in _FLAG_KEYS.items() if getattr(args, attr, None) is not None}
    weights = parse_weights(args.weight)
    if weights:
        flags["weights"] = {**base.weights, **weights}
    return TuneConfig.from_dict({**base.as_dict(), **flags}, where="flags")


def run_from_args(args, log: Callable[[str], None]) -> TuneResult:
    """``furuta-jax tune``: build the configuration from ``args`` and run :func:`tune`."""
    cfg = config_from_args(args)
    command = "furuta-jax tune " + " ".join(args.argv) if getattr(args, "argv", None) else None
    result = tune(cfg, args.out, resume=args.resume, progress=not args.no_progress, log=log, command=command)
    log(f"wrote {Path(args.out) / 'tuned.json'}, comparison.md, loss.png")
    return result
