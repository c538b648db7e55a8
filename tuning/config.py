"""The configuration of a tuning run: :class:`TuneConfig`, settings files and command-line flags.

Times are in seconds (``t_final``, ``dt``), gains in the paper's units; see
:class:`TuneConfig` for every setting. :meth:`TuneConfig.fingerprint` identifies a run
for resuming (``furuta_jax.output.rundir``): every setting except ``steps`` and
``checkpoint_every``, plus the package version.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from furuta_jax.model import paper
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA, NdoSmc
from furuta_jax.model.linear import paper_lqr_gain
from furuta_jax.rig.presets import design_options, make_controller
from furuta_jax.rig import RIG_KEYS, RigSettings
from furuta_jax.controllers.observer import ASSIGNMENTS
from furuta_jax.output.rundir import fingerprint as run_fingerprint
from furuta_jax.sim.simulation import FAST_DT, SOLVERS, SimConfig
from furuta_jax.tuning.cases import HARD, CaseSpec, training_and_heldout
from furuta_jax.tuning.config_file import load_config  # noqa: F401 (re-exported: tuning.config.load_config)
from furuta_jax.tuning.objective import GRAD_MODES
from furuta_jax.tuning.parametrization import Parametrization, expand_names, gains_of
from furuta_jax.tuning.reductions import check_reduction
from furuta_jax.tuning.rig_draws import RigDrawSpec
from furuta_jax.tuning.search_config import ALWAYS_STORED, SEARCH_DEFAULTS, check_search

__all__ = ["TuneConfig", "OPTIMIZERS", "SCHEDULES", "WEIGHT_NAMES", "RESUME_MUTABLE", "load_config", "parse_weights"]

OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop")
"""The optax optimisers of ``TuneConfig.optimizer``."""
SCHEDULES = ("constant", "cosine", "exponential", "warmup_cosine")
"""Learning-rate schedules of ``TuneConfig.schedule``."""
WEIGHT_NAMES = ("phi1", "phi2", "effort", "chattering")
_DRAW_KEYS = ("rig_draws", "friction_spread", "noise_seeds", "delay_fraction")
RESUME_MUTABLE = ("steps", "checkpoint_every", "max_rollouts", "max_seconds")
"""Settings that may change when a run is resumed."""
_FINGERPRINT_CHUNK = 1000


def _is_number(v) -> bool:
    try:  # an integer beyond float range is not a number a run can use
        return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)
    except OverflowError:
        return False


MAX_LEARNING_RATE = 10.0
"""Largest learning rate (log-gain units per step: one step may multiply a gain by e^10 = 2.2e4)."""
MAX_LOSS_SCALE = 1e12
"""Largest penalty and objective weight: losses stay finite, so the log and tuned.json can be written as JSON."""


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
        objective: reduction of the per-case losses (``tuning.reductions.REDUCTIONS``): ``"mean"``,
            ``"cvar"`` (mean of the worst ``alpha`` fraction, 0 < alpha <= 1) or ``"smoothmax"``
            (log-sum-exp at ``temperature`` > 0, in loss units).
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
        rig: the rig in the loop (:class:`furuta_jax.rig.RigSettings`; default: all off). In
            settings files and config.json its keys (``u_max``, ``ts``, ``preset``, ...) sit at
            the top level, only those that are on; a preset redesigns the starting NDO-SMC.
        rig_draws, friction_spread, noise_seeds, delay_fraction: rig draws per training case (integer
            >= 0; 0: off), relative friction spread in [0, 1], per-draw sensor-noise seeds and the
            probability in [0, 1] that a draw has the one-sample delay (``tuning.rig_draws``); in
            config.json and the fingerprint only when ``rig_draws >= 1``.
        space, search, starts, sigma, tol, window, patience, max_rollouts, max_seconds, classify:
            the coordinates (default ``"design"``), the search strategy (default ``"multistart"``) and its
            stopping rule (:mod:`tuning.search_config`).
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
    objective: str = "mean"
    alpha: float = 0.25
    temperature: float = 100.0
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
    chunk: int = 100
    map_grid: int = 0
    guard: bool = True
    reference_check: bool = False
    rig: RigSettings = RigSettings()
    rig_draws: int = 0
    friction_spread: float = 0.0
    noise_seeds: bool = False
    delay_fraction: float = 0.0
    space: str = SEARCH_DEFAULTS["space"]
    search: str = SEARCH_DEFAULTS["search"]
    starts: int = 8
    sigma: float = 0.5
    tol: float = 0.0
    window: int = 20
    patience: int = 0
    max_rollouts: int = 0
    max_seconds: float = 0.0
    classify: bool = False

    # -- construction
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "config") -> "TuneConfig":
        """A validated config from a settings mapping (``ValueError`` naming ``where`` and the setting)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: must be an object/table of settings")
        names = ({f.name for f in dataclasses.fields(cls)} - {"rig"}) | set(RIG_KEYS)
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{where}: unknown setting(s) {unknown}; allowed: {sorted(names)}")
        data = dict(data)
        data["rig"] = RigSettings.from_mapping({k: data.pop(k) for k in RIG_KEYS if k in data}, where)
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

    @classmethod
    def from_stored(cls, data: Mapping[str, Any], where: str = "config") -> "TuneConfig":
        """``from_dict`` of a stored configuration (a run folder's config.json, an experiment's settings):
        without a ``search`` key it was run with :data:`~furuta_jax.tuning.search_config.STORED_SEARCH`, without
        a ``space`` key in :data:`~furuta_jax.tuning.search_config.STORED_SPACE` (``ALWAYS_STORED``)."""
        if not isinstance(data, Mapping):
            return cls.from_dict(data, where)
        return cls.from_dict({**ALWAYS_STORED, **data}, where)

    def replace(self, **changes) -> "TuneConfig":
        """A validated copy with ``changes`` (``None`` values are ignored)."""
        return TuneConfig.from_dict({**self.as_dict(), **{k: v for k, v in changes.items() if v is not None}})

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings (config.json); ``from_dict`` of it gives this config back."""
        out = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name == "rig":
                out.update(v.to_json())  # only the settings that are on
                continue
            if f.name in _DRAW_KEYS or (f.name in SEARCH_DEFAULTS and f.name not in ALWAYS_STORED and v == SEARCH_DEFAULTS[f.name]):
                continue  # draws: only when on, below; search settings: only when not at their defaults

            out[f.name] = list(v) if isinstance(v, tuple) else (dict(v) if isinstance(v, Mapping) else v)
        out.update(self.rig_draw_spec().to_json())  # {} when off: runs without draws keep their fingerprints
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
        for key, cap in (("learning_rate", MAX_LEARNING_RATE), ("penalty", MAX_LOSS_SCALE)):
            if getattr(self, key) > cap:
                raise ValueError(f"{key} must be at most {cap:g} (a larger one makes the losses or gains overflow); "
                                 f"got {getattr(self, key):g}")
        for key in WEIGHT_NAMES:
            if self.weights[key] > MAX_LOSS_SCALE:
                raise ValueError(f"weights.{key} must be at most {MAX_LOSS_SCALE:g} (a larger one makes the losses "
                                 f"overflow); got {self.weights[key]:g}")
        check_reduction(self.objective, self.alpha, self.temperature)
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
        check_search(self)
        self.case_sets()
        self.sim_config()
        self.rig_draw_spec().validate(self.rig)
        if self.solver == "rk4" and self.dt > 1e-4:
            raise ValueError(f"dt must be at most 1e-4 s with solver rk4 (the observer's stiff pole); got {self.dt:g}")
        if self.sim_config().n_steps % self.chunk:
            raise ValueError(f"chunk ({self.chunk}) must divide the number of steps t_final / dt = {self.sim_config().n_steps}")
        self.parametrization()
        return dataclasses.replace(self, tune=names)

    def case_spec(self, group: str = "cases") -> CaseSpec:
        """The case distribution ``group`` (``"cases"`` or ``"hard_cases"``), validated."""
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

    def rig_draw_spec(self) -> RigDrawSpec:
        """The rig draws per training case (``tuning.rig_draws.RigDrawSpec``; not validated)."""
        return RigDrawSpec(draws=self.rig_draws, friction_spread=self.friction_spread, noise_seeds=self.noise_seeds,
                           delay_fraction=self.delay_fraction)

    def sim_config(self) -> SimConfig:
        """The simulation settings (reverse mode re-runs each chunk of ``chunk`` steps; not each step as well,
        which measured 1.4x slower as ``tune`` runs it, BENCHMARKS.md)."""
        if not _is_number(self.t_final) or not self.t_final > 0:
            raise ValueError(f"t_final must be a finite number > 0 (s); got {self.t_final!r}")
        if not _is_number(self.dt) or not self.dt > 0:
            raise ValueError(f"dt must be a finite number > 0 (s); got {self.dt!r}")
        self.rig.validate(dt=float(self.dt), t_final=float(self.t_final))
        return SimConfig(t_final=float(self.t_final), dt=float(self.dt), solver=self.solver, chunk=int(self.chunk),
                         **self.rig.sim_kwargs()).validate()

    # -- derived objects
    def nominal(self):
        """The nominal plant the cases' scale factors multiply: the paper's, or the preset's."""
        from furuta_jax.model.params import FurutaParams

        return self.rig.plant(FurutaParams.paper())

    def start_K(self) -> np.ndarray:
        """Starting sliding surface K (4,)."""
        if isinstance(self.K, list):
            return np.asarray(self.K, dtype=float)
        if self.K == "lqr":
            return np.array(_lqr_gain(tuple(float(q) for q in self.Q), float(self.R)))
        return np.asarray(paper.K, dtype=float)

    def paper_controller(self) -> NdoSmc:
        """The paper's gains (printed K) with this run's Omega and modes: the reference."""
        return make_controller("ndo_smc", self.rig.preset, Omega=self.Omega, assignment=self.assignment,
                               compensation=self.compensation)

    def start_controller(self) -> NdoSmc:
        """The starting controller: the paper's gains with ``K`` and ``start`` applied."""
        s = dict(self.start)
        design = design_options("ndo_smc", self.rig.preset, self.assignment)  # {} without a preset
        p = [s.get(f"p{i + 1}", design.get("p", paper.P_GAINS)[i]) for i in range(4)]
        K = self.start_K() if self.rig.preset is None or isinstance(self.K, list) else design["K"]
        K = np.array([s.get(f"K{i + 1}", K[i]) for i in range(4)])
        return make_controller("ndo_smc", self.rig.preset, K=K, p=p, c1=s.get("c1", paper.C1), c2=s.get("c2", paper.C2),
                               gamma=s.get("gamma", paper.GAMMA), Omega=s.get("Omega", self.Omega),
                               assignment=self.assignment, compensation=self.compensation)

    def start_Q(self):
        """Starting LQR weights (Q (4, 4) diagonal, R) with ``start`` applied."""
        s = dict(self.start)
        return np.diag([s.get(f"q{i + 1}", q) for i, q in enumerate(self.Q)]), float(s.get("r", self.R))

    def parametrization(self) -> Parametrization:
        """The unconstrained coordinates of the tuned gains (theta has one entry per name)."""
        start = self.start_controller()
        return Parametrization.create(self.tune, K_start=start.K, space=self.space, assignment=self.assignment,
                                      A=start.A, B=start.B)

    def start_values(self) -> dict[str, float]:
        """Starting values of every gain name (the tuned ones are read from it)."""
        Q, R = self.start_Q()
        return gains_of(self.start_controller(), Q, R)

    def fingerprint(self) -> str:
        """16 hex digits identifying the run (all settings but ``RESUME_MUTABLE``, and the package version)."""
        # Rig settings that are off are not in as_dict: runs made before them keep their fingerprints.
        # Likewise the reduction settings at their defaults (runs made before them keep their fingerprints).
        # The search and the space are left out when they are those of runs made before them (not the defaults).
        defaults = {"objective": "mean", "alpha": 0.25, "temperature": 100.0, **SEARCH_DEFAULTS, **ALWAYS_STORED}
        # chunk only sets how the gradient is checkpointed (the losses are the same): every run
        # is fingerprinted with the 1000 that was the default before it moved to 100.
        return run_fingerprint({k: (_FINGERPRINT_CHUNK if k == "chunk" else v) for k, v in self.as_dict().items()
                                if k not in RESUME_MUTABLE and not (k in defaults and v == defaults[k])})


@functools.lru_cache(maxsize=16)
def _lqr_gain(Q_diag: tuple, R: float) -> tuple:
    """K_LQR of the paper's (A, B) for diagonal Q (cached: validation asks for it often)."""
    return tuple(float(k) for k in paper_lqr_gain(Q=np.diag(Q_diag), R=R))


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
        if not math.isfinite(out[name]):
            raise ValueError(f"--weight {name} must be finite; got {value!r}")
    return out
