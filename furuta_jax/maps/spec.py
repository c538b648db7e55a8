"""What a map is: the :class:`MapSpec` record (the option parsers are in :mod:`furuta_jax.maps.parse`).

Axis values are in rad (angles) and rad/s (rates); the grid runs x fastest.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache
from typing import Any, Mapping, Sequence

import jax
import numpy as np

from furuta_jax.output.figure import QUANTITIES, symbol
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA
from furuta_jax.disturbances import NoDisturbance, Sinusoids
from furuta_jax.rig.presets import make_controller
from furuta_jax.controllers.registry import BUILTIN_CONTROLLERS, controller_entry, controller_names
from furuta_jax.rig import RIG_KEYS, RigSettings
from furuta_jax.controllers.observer import ASSIGNMENTS
from furuta_jax.model.params import FIELDS, PAPER_VARIATION, FurutaParams
from furuta_jax.output.rundir import fingerprint as run_fingerprint
from furuta_jax.sim.simulation import DEFAULT_DT, FAST_DT, SOLVERS, SimConfig
from furuta_jax.maps.parse import (AXIS_NAMES, MAX_STATE, parse_fixed, parse_grid, parse_ic, parse_number,  # noqa: F401 (re-exported)
                                   parse_ranges)

__all__ = ["AXIS_NAMES", "AXIS_UNITS", "AXIS_LABELS", "DEFAULT_RANGES", "MAP_CONTROLLERS", "CONTROLLER_CHOICES",
           "DRAW_FIELDS", "DEFAULT_CHUNK", "DEFAULT_CHUNK_ACCELERATOR", "MapSpec", "parse_number", "parse_ranges",
           "parse_fixed", "parse_grid", "parse_ic"]

AXIS_UNITS = {name: QUANTITIES[name][2] for name in AXIS_NAMES}
"""Unit of each state."""
AXIS_LABELS = {name: f"{QUANTITIES[name][0]} {symbol(name, '(0)')}" for name in AXIS_NAMES}
"""Axis labels without units, in the shared style (:func:`furuta_jax.output.figure.label`): ``arm angle $\varphi_1(0)$``."""
DEFAULT_RANGES = {"phi1": (-math.pi, math.pi), "phi1dot": (-10.0, 10.0),
                  "phi2": (-math.pi / 2, math.pi / 2), "phi2dot": (-10.0, 10.0)}
"""Default axis ranges: the full arm circle, the upper half-plane of the pendulum, +-10 rad/s."""
MAP_CONTROLLERS = BUILTIN_CONTROLLERS
"""The controllers of ``--controller all``; any registered name maps on its own."""
CONTROLLER_CHOICES = MAP_CONTROLLERS + ("all",)
DRAW_FIELDS = ("m2", "l1", "l2", "J1", "J2")
"""Fields varied by the Monte-Carlo draws (g is not a plant uncertainty)."""
DEFAULT_CHUNK = 512
"""Simulations per chunk and CPU device (throughput per core saturates near 256-512 on a CPU)."""
DEFAULT_CHUNK_ACCELERATOR = 8192
"""Simulations per chunk and GPU/TPU device."""
_FINGERPRINT_KEYS = ("controller", "gains", "axes", "x_range", "y_range", "grid", "fixed", "ics", "variations", "disturbance",
                     "t_final", "dt", "solver", "Omega", "assignment", "compensation", "K", "param_samples",
                     "spread", "seed", "chunk_size", "plant", "draw_fields") + RIG_KEYS
# The rig settings enter only when set (RigSettings.to_json), so the fingerprints of maps
# made before them, or without them, are unchanged.


# ----------------------------------------------------------------------------- parsing

_DESIGN_DEFAULTS = {"K": "printed", "Omega": DEFAULT_OMEGA, "assignment": "as_printed", "compensation": "consistent"}
"""The map's design settings (``--K``, ``--omega``, ``--assignment``, ``--compensation``) at their defaults."""


@lru_cache(maxsize=32)
def _controller(name: str, K: str = "printed", Omega: float = DEFAULT_OMEGA, assignment: str = "as_printed",
                compensation: str = "consistent", preset: str | None = None):
    # A controller takes the design settings its registry entry lists, those set away from their
    # defaults only (so a user's law that names an option "K" is not handed "printed").
    # Controllers are immutable: one object per setting keeps the jit caches warm.
    settings = {"K": K, "Omega": Omega, "assignment": assignment, "compensation": compensation}
    accepted = controller_entry(name).options
    given = {k: v for k, v in settings.items() if k in accepted and v != _DESIGN_DEFAULTS[k]}
    return make_controller(name, preset, **given)


@lru_cache(maxsize=32)
def _gains_controller(gains_json: str, preset: str | None):
    import json

    from furuta_jax.sim.gains import controller_from_gains

    nominal = RigSettings(preset=preset).plant(FurutaParams.paper()) if preset else None
    return controller_from_gains(json.loads(gains_json), nominal, preset=preset)


def _gains_json(gains: Mapping[str, Any]) -> Any:
    import json

    return json.loads(json.dumps(dict(gains), default=lambda v: np.asarray(v).tolist()))


def _gains_key(gains: Mapping[str, Any]) -> str:
    import json

    return json.dumps(_gains_json(gains), sort_keys=True)


def _fail(option: str, message: str) -> None:
    raise ValueError(f"{option}: {message}")


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """Everything that defines a map (a frozen record; :meth:`validate` checks it).

    Attributes:
        axes: the two initial states on the x and y axes (``AXIS_NAMES``).
        ranges: ``{name: (lo, hi)}`` overriding ``DEFAULT_RANGES`` for the axes (rad, rad/s).
        grid: points per axis, an int (square) or ``(nx, ny)``; >= 2 each.
        fixed: values of the two non-axis states (default 0).
        ics: an explicit list of initial conditions (K, 4) instead of the grid (``None``: grid).
        controller: a registered controller name (``"ndo_smc"``, ``"coupled_smc"``, ``"lqr"``, ``"swing_up"``
            or a user's) or ``"all"`` (the built-in three); with ``gains``, the controller the file names.
        gains: a gains file's contents (:mod:`furuta_jax.sim.gains`: GAINS.json, a tuning result,
            an evaluate output) or ``None`` (the design of ``controller`` with the NDO-SMC settings below).
        variations: simulate the plant with the paper's variations (else the nominal one).
        disturbance: switch the paper's external disturbances on.
        t_final, dt, solver: horizon (s), step (s) and integrator (see ``SimConfig``); ``dt=None``:
            the step-size rule's step for ``lawson_rk4`` (:func:`furuta_jax.sim.stepsize.auto_dt` over
            the controllers mapped, 1e-2 s for the paper's setup), ``DEFAULT_DT`` for ``rk4``
            (resolved by :meth:`validate`).
        Omega, assignment, compensation, K: NDO-SMC settings as in ``reproduce``.
        param_samples: Monte-Carlo draws M >= 1 per point (``None``: no draws, the base plant only).
        spread: maximum relative change of each field in ``DRAW_FIELDS`` (percent, in [0, 100)).
        seed: seed of the draws.
        chunk_size: simulations (points x draws) per chunk (before padding to the device count);
            ``None``: ``DEFAULT_CHUNK`` per device (CPU) or ``DEFAULT_CHUNK_ACCELERATOR`` (GPU, TPU).
        rig: the rig in the loop (:class:`furuta_jax.rig.RigSettings`; default: all off); a
            preset replaces the paper's plant and redesigns the controllers.
    """

    axes: tuple[str, str] = ("phi1", "phi2")
    ranges: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    grid: int | tuple[int, int] = 128
    fixed: Mapping[str, float] = dataclasses.field(default_factory=dict)
    ics: tuple[tuple[float, float, float, float], ...] | None = None
    controller: str = "ndo_smc"
    gains: Mapping[str, Any] | None = None
    variations: bool = True
    disturbance: bool = True
    t_final: float = 10.0
    dt: float | None = None
    solver: str = "lawson_rk4"
    Omega: float = DEFAULT_OMEGA
    assignment: str = "as_printed"
    compensation: str = "consistent"
    K: str = "printed"
    param_samples: int | None = None
    spread: float = 10.0
    seed: int = 0
    chunk_size: int | None = None
    rig: RigSettings = RigSettings()

    # -- checks
    def validate(self) -> "MapSpec":
        """Raise ``ValueError`` naming the CLI option of the first bad setting."""
        axes = tuple(self.axes) if not isinstance(self.axes, str) else tuple(a.strip() for a in self.axes.split(","))
        if len(axes) != 2:
            _fail("--axes", f"expected two state names separated by a comma; got {','.join(map(str, axes))!r}")
        for a in axes:
            if a not in AXIS_NAMES:
                _fail("--axes", f"unknown axis {a!r}; allowed: {list(AXIS_NAMES)}")
        if axes[0] == axes[1]:
            _fail("--axes", f"the two axes must differ; got {axes[0]!r} twice")
        for name, rng in dict(self.ranges).items():
            if name not in AXIS_NAMES:
                _fail("--range", f"unknown state {name!r}; allowed: {list(AXIS_NAMES)}")
            if name not in axes:
                _fail("--range", f"{name} is not one of the map axes {list(axes)} (use --fixed for the other states)")
            if len(rng) != 2 or not all(math.isfinite(float(v)) for v in rng):
                _fail("--range", f"{name} needs two finite numbers LO:HI; got {rng!r}")
            lo, hi = (float(v) for v in rng)
            if not lo < hi:
                _fail("--range", f"{name}={lo:g}:{hi:g} is {'empty' if lo == hi else 'inverted'} (need LO < HI)")
            if max(abs(lo), abs(hi)) > MAX_STATE:
                _fail("--range", f"{name}={lo:g}:{hi:g} is beyond the states a map can span, "
                                 f"-{MAX_STATE:g} to {MAX_STATE:g} (rad or rad/s)")
        if self.ics is not None and (self.ranges or self.fixed):
            _fail("--fixed" if self.fixed else "--range", "applies to the grid only; with --ic give each initial "
                                                         "condition in full (phi1,phi1dot,phi2,phi2dot)")
        for name, value in dict(self.fixed).items():
            if name not in AXIS_NAMES:
                _fail("--fixed", f"unknown state {name!r}; allowed: {list(AXIS_NAMES)}")
            if name in axes and self.ics is None:
                _fail("--fixed", f"{name} is a map axis; its values come from --range")
            if not math.isfinite(float(value)) or abs(float(value)) > MAX_STATE:
                _fail("--fixed", f"{name} must be finite, from -{MAX_STATE:g} to {MAX_STATE:g} (rad or rad/s); got {value!r}")
        try:
            grid = self.grid_shape
        except TypeError:
            grid = (self.grid,)
        if self.ics is None:
            if len(grid) != 2 or not all(isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 2 for n in grid):
                _fail("--grid", f"needs an integer >= 2 points per axis; got {self.grid!r}")
        else:
            ics = np.asarray(self.ics, dtype=float)
            if ics.ndim != 2 or ics.shape[1] != 4 or ics.shape[0] < 1:
                _fail("--ic", f"needs one or more initial conditions of 4 numbers; got shape {ics.shape}")
            if not np.all(np.isfinite(ics)):
                _fail("--ic", "initial conditions must be finite")
        spec = self
        if self.gains is not None:
            from furuta_jax.sim.gains import gains_controller_name, gains_from_file

            try:
                named = gains_controller_name(self.gains)
                gains = gains_from_file(self.gains)
                _gains_controller(_gains_key(gains), self.rig.preset)
            except ValueError as e:
                _fail("--gains", str(e))
            spec = dataclasses.replace(self, controller=named, gains=gains)
        elif self.controller not in controller_names() + ("all",):
            _fail("--controller", f"must be one of {list(controller_names() + ('all',))}; got {self.controller!r}")
        if self.solver not in SOLVERS:
            _fail("--solver", f"must be one of {list(SOLVERS)}; got {self.solver!r}")
        if self.assignment not in ASSIGNMENTS:
            _fail("--assignment", f"must be one of {list(ASSIGNMENTS)}; got {self.assignment!r}")
        if self.compensation not in COMPENSATIONS:
            _fail("--compensation", f"must be one of {list(COMPENSATIONS)}; got {self.compensation!r}")
        if self.K not in ("printed", "lqr"):
            _fail("--K", f"must be 'printed' or 'lqr'; got {self.K!r}")
        if not (math.isfinite(self.Omega) and self.Omega > 0):
            _fail("--omega", f"must be finite and > 0; got {self.Omega!r}")
        for option, value in (("--t-final", self.t_final), ("--dt", self.dt)):
            if option == "--dt" and value is None:
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                _fail(option, f"must be finite and > 0 (s); got {value!r}")
        m = self.param_samples
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1):
            _fail("--param-samples", f"M must be an integer >= 1; got {m!r}")
        if not (isinstance(self.spread, (int, float)) and math.isfinite(self.spread)):
            _fail("--spread", f"must be a finite number of percent; got {self.spread!r}")
        if self.spread < 0:
            _fail("--spread", f"must be >= 0 (percent); got {self.spread:g}")
        if self.spread >= 100:
            _fail("--spread", f"must be below 100 percent (parameters must stay > 0); got {self.spread:g}")
        c = self.chunk_size
        if c is not None and (isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1):
            _fail("--chunk-size", f"must be an integer >= 1; got {c!r}")
        if not isinstance(self.rig, RigSettings):
            _fail("rig", f"must be a RigSettings; got {type(self.rig).__name__}")
        self.rig.validate(dt=self.dt, t_final=self.t_final)  # its messages name the options
        spec = dataclasses.replace(spec, axes=axes)
        if spec.dt is None:
            spec = dataclasses.replace(spec, dt=spec._rule_dt())
        try:
            spec.sim_config()
        except ValueError as e:
            _fail("--dt", str(e))
        return spec

    def _rule_dt(self) -> float:
        """The step of ``dt=None``: the step-size rule's (Lawson RK4) or the RK4 reference's."""
        from furuta_jax.solvers import solver_named

        if not solver_named(self.solver).sized_by_rule:
            return solver_named(self.solver).dt
        from furuta_jax.sim.stepsize import auto_dt

        try:
            return auto_dt([self.build_controller(n) for n in self.controller_names()], self.draws()[1], self.solver,
                           float(self.t_final), **self.rig.sim_kwargs())
        except ValueError:  # no step fits (a bad --ts or --t-final): the checks at FAST_DT name the option
            return FAST_DT

    # -- derived pieces
    @property
    def grid_shape(self) -> tuple[int, int]:
        """(nx, ny): points along x and y."""
        g = self.grid
        return (g, g) if isinstance(g, (int, np.integer)) else tuple(g)

    @property
    def n_draws(self) -> int:
        """M: plants simulated per point (1 without draws)."""
        return int(self.param_samples) if self.param_samples else 1

    def axis_range(self, name: str) -> tuple[float, float]:
        """(lo, hi) of state ``name`` (rad or rad/s): ``ranges`` or ``DEFAULT_RANGES``."""
        lo, hi = dict(self.ranges).get(name, DEFAULT_RANGES[name])
        return float(lo), float(hi)

    def controller_names(self) -> tuple[str, ...]:
        """The controllers mapped (``MAP_CONTROLLERS`` for ``"all"``)."""
        return MAP_CONTROLLERS if self.controller == "all" else (self.controller,)

    def sim_config(self) -> SimConfig:
        """The simulation settings (horizon, step, solver, disturbance switch)."""
        dt = self.dt if self.dt is not None else self._rule_dt()
        return SimConfig(t_final=float(self.t_final), dt=float(dt), solver=self.solver,
                         disturbance=Sinusoids() if self.disturbance else NoDisturbance(),
                         **self.rig.sim_kwargs()).validate()

    def build_controller(self, name: str):
        """The controller ``name`` with this spec's settings (the same designs as ``reproduce``)."""
        if name not in controller_names():
            _fail("--controller", f"must be one of {list(controller_names())}; got {name!r}")
        if self.gains is not None:
            return _gains_controller(_gains_key(self.gains), self.rig.preset)
        return _controller(name, self.K, float(self.Omega), self.assignment, self.compensation, self.rig.preset)

    def _criteria(self):
        """The status rules of the (first) controller mapped (:meth:`~furuta_jax.controllers.Controller.status_criteria`)."""
        return self.build_controller(self.controller_names()[0]).status_criteria(SimConfig().criteria)

    def plant(self) -> FurutaParams:
        """The base plant: the (paper's or preset's) nominal plant with the paper's variations (default) or without."""
        nominal = self.rig.plant(FurutaParams.paper())
        return nominal.scaled(PAPER_VARIATION) if self.variations else nominal

    def draws(self) -> tuple[np.ndarray, FurutaParams]:
        """(factors (M, 5), plant batch with fields of shape (M,)); M = 1 and factors 1 without draws."""
        base = self.plant()
        m = self.n_draws
        if self.param_samples:
            s = self.spread / 100.0
            factors = np.random.default_rng(self.seed).uniform(1.0 - s, 1.0 + s, size=(m, len(DRAW_FIELDS)))
        else:
            factors = np.ones((1, len(DRAW_FIELDS)))
        scale = {f: factors[:, i] for i, f in enumerate(DRAW_FIELDS)}
        fields = {f: np.asarray(getattr(base, f), dtype=float) * scale.get(f, np.ones(m)) for f in FIELDS}
        return factors, FurutaParams(**fields)

    def axis_values(self) -> tuple[np.ndarray, np.ndarray]:
        """(x (nx,), y (ny,)): the grid's axis values (rad or rad/s)."""
        nx, ny = self.grid_shape
        (x0, x1), (y0, y1) = self.axis_range(self.axes[0]), self.axis_range(self.axes[1])
        return np.linspace(x0, x1, nx), np.linspace(y0, y1, ny)

    def initial_conditions(self) -> np.ndarray:
        """(N, 4): the grid, x fastest (``reshape(ny, nx, 4)``), or the explicit ``ics``."""
        if self.ics is not None:
            return np.asarray(self.ics, dtype=float).reshape(-1, 4)
        x, y = self.axis_values()
        base = np.zeros(4)
        for name, value in dict(self.fixed).items():
            base[AXIS_NAMES.index(name)] = float(value)
        X, Y = np.meshgrid(x, y)  # (ny, nx), x fastest
        ics = np.tile(base, (X.size, 1))
        ics[:, AXIS_NAMES.index(self.axes[0])] = X.ravel()
        ics[:, AXIS_NAMES.index(self.axes[1])] = Y.ravel()
        return ics

    def chunk_points(self) -> int:
        """Grid points per chunk (chunk_size simulations shared among M draws, at least 1)."""
        if self.chunk_size is None:
            raise ValueError("chunk_size is not resolved; call MapSpec.resolved(devices) first")
        return max(1, int(self.chunk_size) // self.n_draws)

    def resolved(self, devices: Sequence[Any] | None = None) -> "MapSpec":
        """A validated copy with ``chunk_size`` fixed for ``devices`` (default: all) if it was ``None``."""
        spec = self.validate()
        if spec.chunk_size is not None:
            return spec
        devices = tuple(jax.devices() if devices is None else devices)
        per = DEFAULT_CHUNK if devices[0].platform == "cpu" else DEFAULT_CHUNK_ACCELERATOR
        return dataclasses.replace(spec, chunk_size=per * len(devices))

    def to_json(self) -> dict[str, Any]:
        """The spec as a JSON-ready dict (ranges resolved, the plant and status criteria included)."""
        nx, ny = self.grid_shape
        out = {
            "axes": list(self.axes), "x_range": list(self.axis_range(self.axes[0])), "y_range": list(self.axis_range(self.axes[1])),
            "grid": [int(nx), int(ny)], "fixed": {n: float(dict(self.fixed).get(n, 0.0)) for n in AXIS_NAMES if n not in self.axes},
            "ics": None if self.ics is None else np.asarray(self.ics, dtype=float).tolist(),
            "controller": self.controller, **({"gains": _gains_json(self.gains)} if self.gains is not None else {}),
            "variations": bool(self.variations), "disturbance": bool(self.disturbance),
            "t_final": float(self.t_final), "dt": float(self.dt if self.dt is not None else self._rule_dt()), "solver": self.solver, "Omega": float(self.Omega),
            "assignment": self.assignment, "compensation": self.compensation, "K": self.K,
            "param_samples": None if self.param_samples is None else int(self.param_samples), "spread": float(self.spread), "seed": int(self.seed),
            "chunk_size": None if self.chunk_size is None else int(self.chunk_size), "plant": self.plant().as_dict(), "draw_fields": list(DRAW_FIELDS),
            "status_criteria": {k: float(v) for k, v in dataclasses.asdict(self._criteria()).items()},
            "dtype": "float64", **self.rig.to_json(),
        }
        return out

    def fingerprint(self, controller: str) -> str:
        """16 hex digits identifying this map of ``controller`` (see ``furuta_jax.output.rundir.fingerprint``)."""
        cfg = self.to_json()
        cfg["controller"] = controller
        return run_fingerprint({k: cfg[k] for k in _FINGERPRINT_KEYS if k in cfg})
