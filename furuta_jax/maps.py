"""Batched stability-region maps over a grid of initial conditions (``furuta-jax map``).

A map labels every point of a grid over two of the four initial states
(``AXIS_NAMES``; the other two are fixed, 0 by default) with the status of the core
simulator (``furuta_jax.STATUS_NAMES``) and its ITSE of phi1 and phi2. With
``param_samples = M`` every point is simulated on M plants drawn around the base plant
(each physical field scaled uniformly in [1 - spread/100, 1 + spread/100], seeded) and
the map holds the fraction of draws that stabilize; the draws are a ``vmap`` axis, not a
Python loop.

Scale:

- The points are processed in chunks of ``chunk_size`` simulations (default: 512 per CPU
  device, 8192 per GPU/TPU device, resolved once and recorded); each chunk is padded
  to a multiple of the device count and sharded over ``jax.devices()`` with
  ``shard_map`` on a one-axis ``Mesh`` (``"points"``). Every chunk has the same padded
  shape, so each controller compiles once.
- Finished chunks are saved atomically to ``DIR/<controller>/chunks/chunk_NNNNN.npz``
  with a fingerprint of the configuration; ``resume=True`` reuses the ones whose
  fingerprint matches, so an interrupted run continues where it stopped and gives the
  same map as an uninterrupted one.
- Several hosts: call ``jax.distributed.initialize()`` before importing ``furuta_jax``
  (docs/maps.md has a launcher); every process builds the same grid, feeds its
  addressable shards, the results are gathered with ``process_allgather`` and only
  process 0 writes files.

Layout of ``map.npz``: ``x``, ``y`` (axis values, lengths nx, ny), ``axes`` (the two
names), ``ics`` (nx ny, 4) with ``ics.reshape(ny, nx, 4)[i, j]`` the state at
(x[j], y[i]); ``status`` int8 codes (ny, nx) (``(M, ny, nx)`` with draws) and
``status_names``; ``itse_phi1``, ``itse_phi2`` (rad^2 s^2), ``t_event`` (s, NaN if none) of the same shape and
``final_z`` (..., 4), the state at the horizon or at the event;
``stabilized_fraction`` (ny, nx) (fraction of draws that stabilize; 0 or 1 without
draws); ``draw_factors`` (M, 5) for the fields ``DRAW_FIELDS``; ``config`` (a JSON string).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import sys
import time
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence, TextIO

import jax
import jax.numpy as jnp
import numpy as np

from furuta_jax import paper
from furuta_jax.controllers import COMPENSATIONS, DEFAULT_OMEGA, CoupledSmc, NdoSmc, StateFeedback
from furuta_jax.io import atomic_path, write_json
from furuta_jax.observer import ASSIGNMENTS
from furuta_jax.linear import lqr
from furuta_jax.params import FIELDS, PAPER_VARIATION, FurutaParams
from furuta_jax.simulation import FAST_DT, NONFINITE, SINGULAR, SOLVERS, STABILIZED, STATUS_NAMES, SimConfig, rollout, validate_inputs

__all__ = [
    "AXIS_NAMES", "AXIS_UNITS", "DEFAULT_RANGES", "MAP_CONTROLLERS", "DRAW_FIELDS", "MapSpec", "MapResult",
    "DEFAULT_CHUNK", "DEFAULT_CHUNK_ACCELERATOR", "compute_map", "run_map", "parse_number", "parse_ranges", "parse_grid", "parse_fixed", "parse_ic", "edge_profile",
    "map_summary", "plot_map", "plot_maps", "load_map", "Progress",
]

AXIS_NAMES = ("phi1", "phi1dot", "phi2", "phi2dot")
AXIS_UNITS = {"phi1": "rad", "phi1dot": "rad/s", "phi2": "rad", "phi2dot": "rad/s"}
AXIS_LABELS = {"phi1": r"arm angle $\varphi_1(0)$", "phi1dot": r"arm rate $\dot\varphi_1(0)$",
               "phi2": r"pendulum angle $\varphi_2(0)$", "phi2dot": r"pendulum rate $\dot\varphi_2(0)$"}
DEFAULT_RANGES = {"phi1": (-math.pi, math.pi), "phi1dot": (-10.0, 10.0),
                  "phi2": (-math.pi / 2, math.pi / 2), "phi2dot": (-10.0, 10.0)}
"""Default axis ranges: the full arm circle, the upper half-plane of the pendulum, +-10 rad/s."""
MAP_CONTROLLERS = ("ndo_smc", "coupled_smc", "lqr")
CONTROLLER_CHOICES = MAP_CONTROLLERS + ("all",)
DRAW_FIELDS = ("m2", "l1", "l2", "J1", "J2")
"""Fields varied by the Monte-Carlo draws (g is not a plant uncertainty)."""
STATUS_COLORS = ("#1b9e77", "#d95f02", "#7570b3", "#404040")
DEFAULT_CHUNK = 512
"""Simulations per chunk and CPU device (throughput per core saturates near 256-512 on a CPU)."""
DEFAULT_CHUNK_ACCELERATOR = 8192
"""Simulations per chunk and GPU/TPU device."""
_FINGERPRINT_KEYS = ("controller", "axes", "x_range", "y_range", "grid", "fixed", "ics", "variations", "disturbance",
                     "t_final", "dt", "solver", "Omega", "assignment", "compensation", "K", "param_samples",
                     "spread", "seed", "chunk_size", "plant", "draw_fields")


# ----------------------------------------------------------------------------- parsing

_PI_RE = re.compile(r"^([+-]?)(\d*\.?\d*(?:e[+-]?\d+)?)\s*\*?\s*pi(?:\s*/\s*(\d*\.?\d+))?$", re.IGNORECASE)


def parse_number(text: str, option: str) -> float:
    """A finite float from ``text``; also accepts multiples of pi: ``pi``, ``-pi/2``, ``0.5pi``, ``2*pi/3``."""
    s = str(text).strip()
    try:
        value = float(s)
    except ValueError:
        m = _PI_RE.match(s)
        if not m:
            raise ValueError(f"{option}: {text!r} is not a number (use e.g. 1.2, -pi/2, 0.5pi)") from None
        sign, factor, div = m.groups()
        value = (-1.0 if sign == "-" else 1.0) * (float(factor) if factor else 1.0) * math.pi
        if div:
            if float(div) == 0:
                raise ValueError(f"{option}: {text!r} divides by zero")
            value /= float(div)
    if not math.isfinite(value):
        raise ValueError(f"{option}: {text!r} is not finite")
    return value


def _split_assignment(item: str, option: str) -> tuple[str, str]:
    if "=" not in item:
        raise ValueError(f"{option}: expected NAME=VALUE with NAME in {list(AXIS_NAMES)}; got {item!r}")
    name, value = (s.strip() for s in item.split("=", 1))
    if name not in AXIS_NAMES:
        raise ValueError(f"{option}: unknown state {name!r}; allowed: {list(AXIS_NAMES)}")
    return name, value


def parse_ranges(items: Sequence[str] | None, option: str = "--range") -> dict[str, tuple[float, float]]:
    """``["phi2=-pi/2:pi/2", "phi2dot=-8:8"]`` -> ``{"phi2": (lo, hi), ...}`` (ValueError naming ``option``)."""
    out: dict[str, tuple[float, float]] = {}
    for item in items or ():
        name, value = _split_assignment(item, option)
        if value.count(":") != 1:
            raise ValueError(f"{option}: expected {name}=LO:HI; got {item!r}")
        lo, hi = (parse_number(v, option) for v in value.split(":"))
        out[name] = (lo, hi)
    return out


def parse_fixed(items: Sequence[str] | None, option: str = "--fixed") -> dict[str, float]:
    """``["phi1=1.1"]`` -> ``{"phi1": 1.1}``: values of the states that are not map axes."""
    out = {}
    for item in items or ():
        name, value = _split_assignment(item, option)
        out[name] = parse_number(value, option)
    return out


def parse_grid(text: str, option: str = "--grid") -> int | tuple[int, int]:
    """``"128"`` -> 128, ``"64,32"`` -> (64, 32) (nx, ny); the range check is in ``MapSpec.validate``."""
    parts = str(text).split(",")
    try:
        values = [int(p.strip()) for p in parts]
    except ValueError:
        raise ValueError(f"{option}: expected N or NX,NY (integers >= 2); got {text!r}") from None
    if len(values) == 1:
        return values[0]
    if len(values) == 2:
        return (values[0], values[1])
    raise ValueError(f"{option}: expected N or NX,NY (integers >= 2); got {text!r}")


def parse_ic(text: str, option: str = "--ic") -> tuple[float, float, float, float]:
    """``"IC1"``, ``"IC2"`` (the paper's) or four comma-separated numbers phi1,phi1dot,phi2,phi2dot."""
    key = str(text).strip().upper().replace("-", "").replace("(", "").replace(")", "")
    if key in paper.INITIAL_CONDITIONS:
        return tuple(float(v) for v in paper.INITIAL_CONDITIONS[key])
    parts = [p for p in str(text).split(",")]
    if len(parts) != 4:
        raise ValueError(f"{option}: expected IC1, IC2 or 4 comma-separated numbers phi1,phi1dot,phi2,phi2dot; got {text!r}")
    return tuple(parse_number(p, option) for p in parts)


# ----------------------------------------------------------------------------- spec


@lru_cache(maxsize=32)
def _lqr_gain() -> np.ndarray:
    return np.asarray(lqr(paper.A, paper.B, paper.Q, paper.R)[0])


@lru_cache(maxsize=32)
def _controller(name: str, K: str = "printed", Omega: float = DEFAULT_OMEGA, assignment: str = "as_printed",
                compensation: str = "consistent"):
    # Controllers are immutable; the LQR design (an eager CARE solve, ~1 s) is done once.
    if name == "ndo_smc":
        return NdoSmc.paper(K=paper.K if K == "printed" else _lqr_gain(), Omega=Omega, assignment=assignment,
                            compensation=compensation)
    if name == "coupled_smc":
        return CoupledSmc.paper()
    return StateFeedback(K=jnp.asarray(_lqr_gain())).validate()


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
        controller: ``"ndo_smc"``, ``"coupled_smc"``, ``"lqr"`` or ``"all"``.
        variations: simulate the plant with the paper's variations (else the nominal one).
        disturbance: switch the paper's external disturbances on.
        t_final, dt, solver: horizon (s), step (s) and integrator (see ``SimConfig``).
        Omega, assignment, compensation, K: NDO-SMC settings as in ``reproduce``.
        param_samples: Monte-Carlo draws M >= 1 per point (``None``: no draws, the base plant only).
        spread: maximum relative change of each field in ``DRAW_FIELDS`` (percent, in [0, 100)).
        seed: seed of the draws.
        chunk_size: simulations (points x draws) per chunk (before padding to the device count);
            ``None``: ``DEFAULT_CHUNK`` per device (CPU) or ``DEFAULT_CHUNK_ACCELERATOR`` (GPU, TPU).
    """

    axes: tuple[str, str] = ("phi1", "phi2")
    ranges: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)
    grid: int | tuple[int, int] = 128
    fixed: Mapping[str, float] = dataclasses.field(default_factory=dict)
    ics: tuple[tuple[float, float, float, float], ...] | None = None
    controller: str = "ndo_smc"
    variations: bool = True
    disturbance: bool = True
    t_final: float = 10.0
    dt: float = FAST_DT
    solver: str = "lawson_rk4"
    Omega: float = DEFAULT_OMEGA
    assignment: str = "as_printed"
    compensation: str = "consistent"
    K: str = "printed"
    param_samples: int | None = None
    spread: float = 10.0
    seed: int = 0
    chunk_size: int | None = None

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
        for name, value in dict(self.fixed).items():
            if name not in AXIS_NAMES:
                _fail("--fixed", f"unknown state {name!r}; allowed: {list(AXIS_NAMES)}")
            if name in axes and self.ics is None:
                _fail("--fixed", f"{name} is a map axis; its values come from --range")
            if not math.isfinite(float(value)):
                _fail("--fixed", f"{name} must be finite; got {value!r}")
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
        if self.controller not in CONTROLLER_CHOICES:
            _fail("--controller", f"must be one of {list(CONTROLLER_CHOICES)}; got {self.controller!r}")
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
        try:
            self.sim_config()
        except ValueError as e:
            _fail("--dt", str(e))
        return dataclasses.replace(self, axes=axes)

    # -- derived pieces
    @property
    def grid_shape(self) -> tuple[int, int]:
        g = self.grid
        return (g, g) if isinstance(g, (int, np.integer)) else tuple(g)

    @property
    def n_draws(self) -> int:
        return int(self.param_samples) if self.param_samples else 1

    def axis_range(self, name: str) -> tuple[float, float]:
        lo, hi = dict(self.ranges).get(name, DEFAULT_RANGES[name])
        return float(lo), float(hi)

    def controller_names(self) -> tuple[str, ...]:
        return MAP_CONTROLLERS if self.controller == "all" else (self.controller,)

    def sim_config(self) -> SimConfig:
        config = SimConfig(t_final=float(self.t_final), dt=float(self.dt), solver=self.solver).validate()
        return dataclasses.replace(config, disturbance=dataclasses.replace(config.disturbance, enabled=float(self.disturbance)))

    def build_controller(self, name: str):
        """The controller ``name`` with this spec's settings (the same designs as ``reproduce``)."""
        if name not in MAP_CONTROLLERS:
            _fail("--controller", f"must be one of {list(MAP_CONTROLLERS)}; got {name!r}")
        if name == "ndo_smc":
            return _controller(name, self.K, float(self.Omega), self.assignment, self.compensation)
        return _controller(name)

    def plant(self) -> FurutaParams:
        """The base plant: the paper's varied plant (default) or the nominal one."""
        nominal = FurutaParams.paper()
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
        nx, ny = self.grid_shape
        out = {
            "axes": list(self.axes), "x_range": list(self.axis_range(self.axes[0])), "y_range": list(self.axis_range(self.axes[1])),
            "grid": [int(nx), int(ny)], "fixed": {n: float(dict(self.fixed).get(n, 0.0)) for n in AXIS_NAMES if n not in self.axes},
            "ics": None if self.ics is None else np.asarray(self.ics, dtype=float).tolist(),
            "controller": self.controller, "variations": bool(self.variations), "disturbance": bool(self.disturbance),
            "t_final": float(self.t_final), "dt": float(self.dt), "solver": self.solver, "Omega": float(self.Omega),
            "assignment": self.assignment, "compensation": self.compensation, "K": self.K,
            "param_samples": None if self.param_samples is None else int(self.param_samples), "spread": float(self.spread), "seed": int(self.seed),
            "chunk_size": None if self.chunk_size is None else int(self.chunk_size), "plant": self.plant().as_dict(), "draw_fields": list(DRAW_FIELDS),
            "status_criteria": {k: float(v) for k, v in dataclasses.asdict(SimConfig().criteria).items()},
            "dtype": "float64",
        }
        return out

    def fingerprint(self, controller: str) -> str:
        cfg = self.to_json()
        cfg["controller"] = controller
        text = json.dumps({k: cfg[k] for k in _FINGERPRINT_KEYS}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


# ----------------------------------------------------------------------------- evaluation


def _block(controller, params, z0, config):
    """(P, 4) initial states x M plants -> status (P, M) int8, ITSE (P, M, 2), final z (P, M, 4), t_event (P, M)."""

    def per_point(z):
        def per_draw(p):
            r = rollout(controller, p, z, config)
            return r.status.astype(jnp.int8), r.metrics[:, 3], r.final_z, r.t_event

        return jax.vmap(per_draw)(params)

    return jax.vmap(per_point)(z0)


@lru_cache(maxsize=8)
def _evaluator(devices: tuple):
    from jax.sharding import Mesh, PartitionSpec as P

    mesh = Mesh(np.array(devices), ("points",))
    sharded = jax.shard_map(_block, mesh=mesh, in_specs=(P(), P(), P("points"), P()), out_specs=P("points"),
                            check_vma=False)
    return mesh, jax.jit(sharded)


def _replicate(tree, mesh):
    from jax.sharding import NamedSharding, PartitionSpec as P

    sharding = NamedSharding(mesh, P())
    return jax.tree_util.tree_map(lambda a: jax.device_put(np.asarray(a), sharding), tree)


def _gather(x) -> np.ndarray:
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        return np.asarray(multihost_utils.process_allgather(x, tiled=True))
    return np.asarray(x)


def _evaluate_chunk(fn, mesh, controller, params, config, z0: np.ndarray, padded: int):
    from jax.sharding import NamedSharding, PartitionSpec as P

    n = z0.shape[0]
    zpad = np.concatenate([z0, np.repeat(z0[:1], padded - n, axis=0)]) if padded > n else z0
    zarr = jax.make_array_from_callback(zpad.shape, NamedSharding(mesh, P("points")), lambda idx: zpad[idx])
    return tuple(_gather(a)[:n] for a in fn(controller, params, zarr, config))


class Progress:
    """A one-line progress bar on stderr: points done, points/s and ETA.

    ``update(done, computed)`` takes the total points done (including resumed chunks) and
    those computed in this run (for the rate). On a terminal the line is redrawn in
    place; otherwise one line is printed at most every ``interval`` seconds and at the end.
    """

    def __init__(self, total: int, label: str = "", *, file: TextIO | None = None, enabled: bool = True,
                 interval: float = 5.0, draws: int = 1):
        self.total, self.label, self.enabled, self.draws = int(total), label, enabled, draws
        self.file = sys.stderr if file is None else file
        self.tty = bool(getattr(self.file, "isatty", lambda: False)())
        self.interval = 0.0 if self.tty else interval
        self.start = time.perf_counter()
        self._last = -math.inf
        self.line = ""

    def format(self, done: int, computed: int, elapsed: float) -> str:
        rate = computed / elapsed if elapsed > 0 and computed > 0 else float("nan")
        pct = 100.0 * done / self.total if self.total else 100.0
        width = 24
        fill = int(round(width * done / self.total)) if self.total else width
        bar = "#" * fill + "-" * (width - fill)
        remaining = self.total - done
        eta = remaining / rate if rate == rate and rate > 0 else float("nan")
        eta_s = _hms(eta) if eta == eta else "?"
        rate_s = f"{rate:,.1f} points/s" if rate == rate else "- points/s"
        if self.draws > 1 and rate == rate:
            rate_s += f" ({rate * self.draws:,.0f} sims/s)"
        prefix = f"{self.label}: " if self.label else ""
        return f"{prefix}[{bar}] {done}/{self.total} points ({pct:5.1f} %) | {rate_s} | ETA {eta_s} | {_hms(elapsed)} elapsed"

    def update(self, done: int, computed: int, final: bool = False) -> None:
        now = time.perf_counter()
        self.line = self.format(done, computed, now - self.start)
        if not self.enabled or (not final and now - self._last < self.interval):
            return
        self._last = now
        if self.tty:
            self.file.write("\r" + self.line + ("\n" if final else ""))
        else:
            self.file.write(self.line + "\n")
        self.file.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


@dataclasses.dataclass
class MapResult:
    """One controller's map; the arrays keep the draw axis first.

    status (M, N) int8, itse (M, N, 2) [phi1, phi2], final_z (M, N, 4) (the state at the
    horizon or at the event), t_event (M, N) (s, NaN without event).
    """

    controller: str
    spec: MapSpec
    ics: np.ndarray
    status: np.ndarray
    itse: np.ndarray
    final_z: np.ndarray
    t_event: np.ndarray
    draw_factors: np.ndarray
    wall_s: float
    computed_points: int
    compute_s: float
    n_devices: int

    @property
    def shape(self) -> tuple[int, ...]:
        if self.spec.ics is not None:
            return (self.ics.shape[0],)
        nx, ny = self.spec.grid_shape
        return (ny, nx)

    @property
    def fraction(self) -> np.ndarray:
        """Fraction of draws that stabilize per point, grid-shaped."""
        return np.mean(self.status == STABILIZED, axis=0).reshape(self.shape)

    def grid(self, a: np.ndarray) -> np.ndarray:
        """(M, N, ...) -> (ny, nx, ...) without draws, (M, ny, nx, ...) with draws."""
        out = a.reshape(a.shape[0], *self.shape, *a.shape[2:])
        return out[0] if not self.spec.param_samples else out

    @property
    def balanced(self) -> np.ndarray:
        """(M, N): no event and the pendulum inside the settle box at the horizon, whatever the arm does."""
        crit = SimConfig().criteria
        z = self.final_z
        ok = ~np.isfinite(self.t_event) & (np.abs(z[..., 2]) <= crit.settle_phi2) & (np.abs(z[..., 3]) <= crit.settle_rate)
        return ok & (self.status != SINGULAR) & (self.status != NONFINITE)

    @property
    def points_per_s(self) -> float | None:
        return self.computed_points / self.compute_s if self.compute_s > 0 and self.computed_points else None


def _clear_chunks(folder: Path) -> None:
    if folder.is_dir():
        for f in folder.glob("chunk_*.npz"):
            f.unlink()
        meta = folder / "meta.json"
        if meta.exists():
            meta.unlink()


_CHUNK_ARRAYS = ("status", "itse", "final_z", "t_event")


def _chunk_shapes(n: int, m: int):
    return {"status": (n, m), "itse": (n, m, 2), "final_z": (n, m, 4), "t_event": (n, m)}


def _load_chunk(path: Path, fingerprint: str, n: int, m: int):
    """The arrays of a finished chunk, or ``None`` if missing, unreadable or from another configuration."""
    try:
        with np.load(path, allow_pickle=False) as f:
            if str(f["fingerprint"]) != fingerprint:
                return None
            arrays = tuple(f[k] for k in _CHUNK_ARRAYS)
    except (OSError, KeyError, ValueError, EOFError):
        return None
    shapes = _chunk_shapes(n, m)
    if any(a.shape != shapes[k] for a, k in zip(arrays, _CHUNK_ARRAYS)):
        return None
    return arrays


def _save_npz(path: Path, **arrays) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)


def compute_map(spec: MapSpec, controller: str, *, chunk_dir: str | os.PathLike | None = None, resume: bool = False,
                devices: Sequence[Any] | None = None, progress: bool | TextIO = True,
                on_chunk: Callable[[int, int], None] | None = None, log: Callable[[str], None] | None = None) -> MapResult:
    """Evaluate one controller's map chunk by chunk over ``devices`` (default: all).

    Args:
        spec: the map (validated here).
        controller: one of ``MAP_CONTROLLERS``.
        chunk_dir: folder for per-chunk files (``None``: keep nothing on disk, no resume).
        resume: reuse chunk files whose fingerprint matches ``spec`` (else they are deleted).
        devices: devices to shard over (default ``jax.devices()``, every host's).
        progress: ``True`` (stderr), ``False`` or a text stream for the progress bar.
        on_chunk: called as ``on_chunk(i, n_chunks)`` after chunk i is finished and saved.
    """
    devices = tuple(jax.devices() if devices is None else devices)
    spec = spec.resolved(devices)
    if controller not in MAP_CONTROLLERS:
        _fail("--controller", f"must be one of {list(MAP_CONTROLLERS)}; got {controller!r}")
    start = time.perf_counter()
    ctrl = spec.build_controller(controller)
    factors, params = spec.draws()
    config = spec.sim_config()
    ics = spec.initial_conditions()
    validate_inputs(ctrl, params, ics[0], config)
    if log and controller == "ndo_smc" and spec.compensation == "as_printed" and spec.solver == "lawson_rk4":
        log("warning: compensation=as_printed is not accurate with the lawson_rk4 solver; use --solver rk4 --dt 5e-5")

    mesh, fn = _evaluator(devices)
    n_dev = len(devices)
    n, m = ics.shape[0], factors.shape[0]
    per_chunk = spec.chunk_points()
    padded = -(-per_chunk // n_dev) * n_dev if n >= per_chunk else -(-n // n_dev) * n_dev
    bounds = [(i, min(i + per_chunk, n)) for i in range(0, n, per_chunk)]
    fingerprint = spec.fingerprint(controller)

    folder = Path(chunk_dir) if chunk_dir is not None else None
    writer = jax.process_index() == 0
    if folder is not None and writer:
        folder.mkdir(parents=True, exist_ok=True)
        meta_path = folder / "meta.json"
        if not resume:
            _clear_chunks(folder)
        elif meta_path.exists():
            try:
                old = json.loads(meta_path.read_text())
            except (OSError, json.JSONDecodeError):
                old = {}
            if old.get("fingerprint") != fingerprint:
                raise ValueError(f"--resume: the chunks in {folder} were computed with another configuration "
                                 f"(fingerprint {old.get('fingerprint')} != {fingerprint}); rerun without --resume")
        write_json(meta_path, {"fingerprint": fingerprint, "controller": controller, "n_points": n,
                               "chunk_points": per_chunk, "n_chunks": len(bounds), "config": spec.to_json()})

    out = {k: np.zeros(shape, np.int8 if k == "status" else float) for k, shape in _chunk_shapes(n, m).items()}
    bar = Progress(n, controller, file=None if progress is True else (progress or None), enabled=bool(progress), draws=m)
    done = computed = 0
    compute_s = 0.0
    replicated = None
    cached: dict[int, tuple[np.ndarray, ...]] = {}
    if resume and folder is not None and writer:
        for i, (a, b) in enumerate(bounds):
            path = folder / f"chunk_{i:05d}.npz"
            loaded = _load_chunk(path, fingerprint, b - a, m) if path.exists() else None
            if loaded is not None:
                cached[i] = loaded
    if jax.process_count() > 1:
        # Every process must run the same chunks (the computation is collective): process 0 decides.
        from jax.experimental import multihost_utils

        mask = np.zeros(len(bounds), np.int32)
        mask[list(cached)] = 1
        mask = np.asarray(multihost_utils.broadcast_one_to_all(mask))
        skip = {i for i in range(len(bounds)) if mask[i]}
    else:
        skip = set(cached)
    for i, (a, b) in enumerate(bounds):
        path = folder / f"chunk_{i:05d}.npz" if folder is not None else None
        if i not in skip:
            if replicated is None:
                replicated = _replicate((ctrl, params, config), mesh)
            t0 = time.perf_counter()
            arrays = _evaluate_chunk(fn, mesh, *replicated, ics[a:b], padded)
            compute_s += time.perf_counter() - t0
            computed += b - a
            if path is not None and writer:
                _save_npz(path, **dict(zip(_CHUNK_ARRAYS, arrays)), fingerprint=np.array(fingerprint), start=a, stop=b)
        else:  # resumed (on processes other than 0 the values stay 0: only process 0 writes files)
            arrays = cached.get(i) or tuple(np.zeros(sh) for sh in _chunk_shapes(b - a, m).values())
        for k, v in zip(_CHUNK_ARRAYS, arrays):
            out[k][a:b] = v
        done += b - a
        bar.update(done, computed, final=i == len(bounds) - 1)
        if on_chunk is not None:
            on_chunk(i, len(bounds))
    draw_first = {k: np.ascontiguousarray(np.moveaxis(v, 1, 0)) for k, v in out.items()}
    return MapResult(controller=controller, spec=spec, ics=ics, status=draw_first["status"], itse=draw_first["itse"],
                     final_z=draw_first["final_z"], t_event=draw_first["t_event"], draw_factors=factors, wall_s=time.perf_counter() - start, computed_points=computed,
                     compute_s=compute_s, n_devices=n_dev)


# ----------------------------------------------------------------------------- statistics


def _finite_stat(values: np.ndarray, fn) -> float | None:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(fn(v)) if v.size else None


def edge_profile(result: MapResult, which: str = "stabilized") -> dict[str, Any] | None:
    """Where the stabilized region around y = 0 ends, for every x column of a grid map.

    ``which="balanced"`` uses :attr:`MapResult.balanced` (pendulum caught, arm anywhere)
    instead of the ``stabilized`` status.
    For each column the stabilized interval containing the y value nearest 0 (a point
    counts as stabilized when at least half of its draws are) is followed up and down; its
    last stabilized y values are the column's edges. Returns min/median/max of the upper
    and lower edge over the columns (``None`` for columns where y ~ 0 is not stabilized),
    the number of columns whose stabilized set differs from the column nearest x = 0, and
    the grid spacing dy (the edges are exact to within dy). ``None`` for IC lists or when 0
    is outside the y range.
    """
    if result.spec.ics is not None:
        return None
    x, y = result.spec.axis_values()
    if not (y[0] <= 0 <= y[-1]) or not (x.size and y.size):
        return None
    if which not in ("stabilized", "balanced"):
        raise ValueError(f"which must be 'stabilized' or 'balanced'; got {which!r}")
    hits = result.status == STABILIZED if which == "stabilized" else result.balanced
    ok = np.mean(hits, axis=0).reshape(result.shape) >= 0.5  # (ny, nx)
    i0 = int(np.argmin(np.abs(y)))
    upper, lower = np.full(x.size, np.nan), np.full(x.size, np.nan)
    for j in range(x.size):
        col = ok[:, j]
        if not col[i0]:
            continue
        hi = i0
        while hi + 1 < y.size and col[hi + 1]:
            hi += 1
        lo = i0
        while lo - 1 >= 0 and col[lo - 1]:
            lo -= 1
        upper[j], lower[j] = y[hi], y[lo]
    j0 = int(np.argmin(np.abs(x)))
    differ = int(np.sum(np.any(ok != ok[:, [j0]], axis=0)))

    def stats(v):
        return {"min": _finite_stat(v, np.min), "median": _finite_stat(v, np.median), "max": _finite_stat(v, np.max)}

    return {"x_axis": result.spec.axes[0], "y_axis": result.spec.axes[1], "upper": stats(upper), "lower": stats(lower),
            "columns_without_region": int(np.sum(~np.isfinite(upper))),
            "columns_differing_from_x0": differ, "x0": float(x[j0]), "n_columns": int(x.size),
            "dy": float(y[1] - y[0]) if y.size > 1 else None}


def map_summary(result: MapResult) -> dict[str, Any]:
    """JSON-ready statistics of one map; never NaN (non-finite values are left out)."""
    status = result.status
    ok = status == STABILIZED
    itse = result.itse
    out: dict[str, Any] = {
        "stabilized_fraction": float(np.mean(ok)) if status.size else 0.0,
        "counts": {name: int(np.sum(status == code)) for code, name in enumerate(STATUS_NAMES)},
        "n_points": int(result.ics.shape[0]), "n_draws": int(status.shape[0]),
        "pendulum_balanced_fraction": float(np.mean(result.balanced)) if status.size else 0.0,
        "itse_median_stabilized": {a: _finite_stat(itse[..., k][ok], np.median) for k, a in enumerate(("phi1", "phi2"))},
        "wall_s": round(result.wall_s, 3), "computed_points": int(result.computed_points),
        "points_per_s": None if result.points_per_s is None else round(result.points_per_s, 3),
        "devices": int(result.n_devices),
    }
    if result.spec.param_samples:
        frac = result.fraction
        out["fraction_of_points_stabilized_by_all_draws"] = float(np.mean(frac == 1.0))
        out["fraction_of_points_stabilized_by_no_draw"] = float(np.mean(frac == 0.0))
    edge = edge_profile(result)
    if edge is not None:
        out["edge"] = edge
        out["edge_balanced"] = edge_profile(result, "balanced")
    return out


# ----------------------------------------------------------------------------- figures


def _label(name: str) -> str:
    return f"{AXIS_LABELS[name]} ({AXIS_UNITS[name]})"


def _plane_markers(spec: MapSpec):
    """[(label, x, y, in_plane)]: the paper's ICs projected on the map's axes."""
    ix, iy = AXIS_NAMES.index(spec.axes[0]), AXIS_NAMES.index(spec.axes[1])
    fixed = spec.to_json()["fixed"]
    out = []
    for key, label in (("IC1", "IC-(1)"), ("IC2", "IC-(2)")):
        ic = paper.INITIAL_CONDITIONS[key]
        in_plane = all(abs(ic[AXIS_NAMES.index(n)] - v) < 1e-12 for n, v in fixed.items())
        out.append((label, float(ic[ix]), float(ic[iy]), in_plane))
    return out


def _draw(ax, result: MapResult, *, title: str | None = None, legend: bool = True):
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.patches import Patch
    from furuta_jax.reproduce import CONTROLLER_LABELS

    spec = result.spec
    x, y = spec.axis_values()
    handles = []
    if spec.param_samples:
        mesh = ax.pcolormesh(x, y, result.fraction, shading="nearest", cmap="viridis", vmin=0.0, vmax=1.0)
        cbar = ax.figure.colorbar(mesh, ax=ax, fraction=0.046, pad=0.03)
        cbar.set_label(f"fraction of {spec.param_samples} plant draws stabilized (spread {spec.spread:g} %)")
    else:
        codes = result.grid(result.status).astype(float)
        cmap = ListedColormap(STATUS_COLORS)
        ax.pcolormesh(x, y, codes, shading="nearest", cmap=cmap, norm=BoundaryNorm(np.arange(-0.5, len(STATUS_NAMES)), cmap.N))
        n = codes.size
        for code, name in enumerate(STATUS_NAMES):
            count = int(np.sum(codes == code))
            handles.append(Patch(color=STATUS_COLORS[code], label=f"{name} ({100.0 * count / n:.1f} %)"))
        balanced = result.grid(result.balanced)
        if np.any(balanced != (codes == STABILIZED)) and balanced.any() and min(balanced.shape) >= 2:
            # Where the arm had not settled by the horizon but the pendulum was caught.
            from matplotlib.lines import Line2D

            ax.contour(x, y, balanced.astype(float), levels=[0.5], colors="white", linestyles="--", linewidths=1.3)
            handles.append(Line2D([], [], color="white", ls="--", lw=1.3,
                                  label=f"pendulum balanced ({100.0 * float(np.mean(balanced)):.1f} %)"))
    for label, px, py, in_plane in _plane_markers(spec):
        inside = x[0] <= px <= x[-1] and y[0] <= py <= y[-1]
        if not inside:
            continue
        ax.plot(px, py, marker="*", ms=13, mfc="white" if in_plane else "none", mec="black", mew=1.2, ls="none")
        ax.annotate(label + ("" if in_plane else " (proj.)"), (px, py), xytext=(6, 6), textcoords="offset points",
                    fontsize=8, color="black", bbox=dict(boxstyle="round,pad=0.15", fc="white", alpha=0.75, lw=0))
    ax.set_xlabel(_label(spec.axes[0]))
    ax.set_ylabel(_label(spec.axes[1]))
    ax.set_title(title or CONTROLLER_LABELS[result.controller], fontsize=10)
    if legend and handles:
        ax.legend(handles=handles, loc="upper right", fontsize=7, framealpha=0.85, title="status", title_fontsize=7)
    return handles


def _subtitle(spec: MapSpec) -> str:
    fixed = ", ".join(f"{n}(0) = {v:g}" for n, v in spec.to_json()["fixed"].items())
    nx, ny = spec.grid_shape
    return (f"{'varied' if spec.variations else 'nominal'} plant, disturbances {'on' if spec.disturbance else 'off'}, "
            f"{spec.t_final:g} s horizon, {spec.solver} dt = {spec.dt:g} s, {nx} x {ny} grid, {fixed}")


def _save_fig(fig, path: Path, dpi: int = 120) -> Path:
    import matplotlib.pyplot as plt

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return path


def plot_map(result: MapResult, path: str | os.PathLike) -> Path:
    """A labelled heatmap of one controller's map (statuses, or the stabilized fraction with draws)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from furuta_jax.reproduce import CONTROLLER_LABELS

    fig, ax = plt.subplots(figsize=(7.2, 5.6))
    _draw(ax, result, title=f"{CONTROLLER_LABELS[result.controller]}: stability region")
    fig.suptitle(_subtitle(result.spec), fontsize=8, y=0.995)
    fig.tight_layout()
    return _save_fig(fig, Path(path))


def plot_maps(results: Sequence[MapResult], path: str | os.PathLike) -> Path:
    """The controllers' maps side by side, one status legend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    from furuta_jax.reproduce import CONTROLLER_LABELS

    k = len(results)
    fig, axes = plt.subplots(1, k, figsize=(5.0 * k + 0.6, 4.9), squeeze=False, sharey=True)
    statuses, balanced = False, False
    for ax, r in zip(axes[0], results):
        handles = _draw(ax, r, legend=False,
                        title=f"{CONTROLLER_LABELS[r.controller]} ({100.0 * float(np.mean(r.status == STABILIZED)):.1f} % stabilized)")
        statuses |= any(isinstance(h, Patch) for h in handles)
        balanced |= any(isinstance(h, Line2D) for h in handles)
    for ax in axes[0][1:]:
        ax.set_ylabel("")
    legend = [Patch(color=c, label=name) for c, name in zip(STATUS_COLORS, STATUS_NAMES)] if statuses else []
    if balanced:
        legend.append(Line2D([], [], color="0.35", ls="--", lw=1.3, label="pendulum balanced at the horizon (arm anywhere)"))
    if legend:
        fig.legend(handles=legend, loc="lower center", ncol=len(legend), fontsize=8, frameon=False)
    fig.suptitle(_subtitle(results[0].spec), fontsize=9)
    fig.tight_layout(rect=(0, 0.06 if legend else 0, 1, 0.97))
    return _save_fig(fig, Path(path))


# ----------------------------------------------------------------------------- files


def _write_map_npz(result: MapResult, path: Path) -> Path:
    spec = result.spec
    arrays: dict[str, Any] = {
        "ics": result.ics, "status": result.grid(result.status), "status_names": np.array(STATUS_NAMES),
        "itse_phi1": result.grid(result.itse[..., 0]), "itse_phi2": result.grid(result.itse[..., 1]),
        "final_z": result.grid(result.final_z), "t_event": result.grid(result.t_event),
        "stabilized_fraction": result.fraction, "draw_factors": result.draw_factors,
        "draw_fields": np.array(DRAW_FIELDS), "controller": np.array(result.controller),
        "config": np.array(json.dumps({**spec.to_json(), "controller": result.controller})),
    }
    if spec.ics is None:
        x, y = spec.axis_values()
        arrays.update(x=x, y=y, axes=np.array(spec.axes))
    _save_npz(path, **arrays)
    return path


def load_map(path: str | os.PathLike) -> dict[str, Any]:
    """The arrays of a ``map.npz`` as a dict (``config`` parsed from JSON)."""
    with np.load(path, allow_pickle=False) as f:
        out = {k: f[k] for k in f.files}
    out["config"] = json.loads(str(out["config"]))
    return out


def _points_records(result: MapResult) -> list[dict[str, Any]]:
    recs = []
    for i, ic in enumerate(result.ics):
        s = result.status[:, i]
        ok = s == STABILIZED
        recs.append({"ic": [float(v) for v in ic], "stabilized_fraction": float(np.mean(ok)),
                     "counts": {name: int(np.sum(s == c)) for c, name in enumerate(STATUS_NAMES)},
                     "itse_median_stabilized": {a: _finite_stat(result.itse[ok, i, k], np.median) for k, a in enumerate(("phi1", "phi2"))}})
    return recs


def run_map(out_dir: str | os.PathLike, spec: MapSpec, *, resume: bool = False, devices: Sequence[Any] | None = None,
            progress: bool | TextIO = True, log: Callable[[str], None] | None = None,
            on_chunk: Callable[[int, int], None] | None = None, figures: bool = True) -> dict[str, Any]:
    """Compute the map of every selected controller and write its files.

    Returns summary.json's content plus ``"written"`` (False on processes other than 0,
    which compute their shards but write nothing).

    Writes ``DIR/<controller>/map.npz`` and ``map.png`` (``points.json`` instead for an IC
    list), ``DIR/map_all.png`` for ``controller="all"``, and ``DIR/summary.json``.
    """
    devices = tuple(jax.devices() if devices is None else devices)
    spec = spec.resolved(devices)
    log = log or (lambda _m: None)
    out = Path(out_dir)
    writer = jax.process_index() == 0
    start = time.perf_counter()
    results: list[MapResult] = []
    n = spec.initial_conditions().shape[0]
    ndev = len(devices)
    for name in spec.controller_names():
        log(f"{name}: {n} points x {spec.n_draws} plant(s), {spec.t_final:g} s horizon, {spec.solver} dt = {spec.dt:g} s, "
            f"{ndev} device(s)")
        folder = out / name
        r = compute_map(spec, name, chunk_dir=folder / "chunks", resume=resume, devices=devices, progress=progress,
                        on_chunk=on_chunk, log=log)
        results.append(r)
        if writer:
            if spec.ics is None:
                _write_map_npz(r, folder / "map.npz")
                if figures:
                    plot_map(r, folder / "map.png")
            else:
                write_json(folder / "points.json", _points_records(r))
        log(f"{name}: {100.0 * float(np.mean(r.status == STABILIZED)):.1f} % stabilized in {r.wall_s:.1f} s")
    if writer and figures and spec.ics is None and len(results) > 1:
        plot_maps(results, out / "map_all.png")
    per = {r.controller: map_summary(r) for r in results}
    summary = {
        "stabilized_fraction": {k: v["stabilized_fraction"] for k, v in per.items()},
        "config": spec.to_json(),
        "wall_s": round(time.perf_counter() - start, 3),
        "controllers": per,
    }
    if writer:
        write_json(out / "summary.json", summary)
    return {**summary, "written": writer}
