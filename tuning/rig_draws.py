"""Rig draws per training case: friction coefficients and sensor-noise seeds.

With ``draws = D > 0`` every training case (an initial condition and a plant-parameter
draw) is simulated on D rig draws, so the tuning objective reduces (mean, CVaR, smooth
max; :mod:`tuning.reductions`) over N x D rollouts. Draw j of case i (row i D + j):

- friction (``friction_spread = s`` in [0, 1], needs rig friction, ``--friction`` or a
  preset's): each coefficient c of (b1, tau_c1, b2, tau_c2) becomes c (1 + s u), u uniform
  in [-1, 1], drawn per row and coefficient;
- sensor noise (``noise_seeds``, needs ``--ts`` and ``--noise-std`` > 0): each row gets its
  own noise seed, an integer in [0, 2**31);
- one-sample delay (``delay_fraction = p`` in [0, 1], needs ``--ts`` without ``--delay``): each
  row is delayed with probability p.

The draws are ``numpy.random.default_rng([seed, RIG_DRAW_SEED_OFFSET])`` of the training
seed, so a run reproduces them. Friction coefficients and the noise seed are leaves of
the :class:`~furuta_jax.sim.simulation.SimConfig`, so the objective vmaps the rollout over
them (one compile per batch shape). The one-sample delay is a static setting (a different
program): the objective splits the rows into an undelayed and a delayed group (two vmapped
rollouts, one compile per pair of group sizes) and puts the losses back in row order. u_max
is not drawn (the budget is a setting of the run).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from furuta_jax._internal.pytree import replace_unchecked
from furuta_jax.rig.friction import Friction

__all__ = ["RigDrawSpec", "RigDraws", "RIG_DRAW_SEED_OFFSET", "draw_rig", "expand_cases", "apply_draw", "delayed_config"]

RIG_DRAW_SEED_OFFSET = 2000
"""Second word of the rig draws' seed sequence (the first is the training seed)."""


@dataclasses.dataclass(frozen=True)
class RigDrawSpec:
    """How rig variations are drawn per training case (all off by default).

    Attributes:
        draws: rig draws per training case (integer >= 0; 0: off, each case runs on the run's rig).
        friction_spread: relative spread s of every friction coefficient, in [0, 1] (dimensionless).
        noise_seeds: give each draw its own sensor-noise seed.
        delay_fraction: probability in [0, 1] that a draw applies each torque one sample late.
    """

    draws: int = 0
    friction_spread: float = 0.0
    noise_seeds: bool = False
    delay_fraction: float = 0.0

    @property
    def active(self) -> bool:
        """Whether rig draws are on (``draws >= 1``)."""
        return self.draws > 0

    def validate(self, rig) -> "RigDrawSpec":
        """Raise ``ValueError`` naming the option unless the settings are in range and fit ``rig``
        (:class:`~furuta_jax.rig.RigSettings`, with its preset applied)."""
        if isinstance(self.draws, bool) or not isinstance(self.draws, (int, np.integer)) or self.draws < 0:
            raise ValueError(f"--rig-draws (rig_draws) must be an integer >= 0; got {self.draws!r}")
        s = self.friction_spread
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not math.isfinite(s) or not 0 <= s <= 1:
            raise ValueError(f"--friction-spread (friction_spread) must be a number in [0, 1]; got {s!r}")
        if not isinstance(self.noise_seeds, bool):
            raise ValueError(f"--noise-seeds (noise_seeds) must be true or false; got {self.noise_seeds!r}")
        p = self.delay_fraction
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p) or not 0 <= p <= 1:
            raise ValueError(f"--delay-fraction (delay_fraction) must be a number in [0, 1]; got {p!r}")
        if not self.active and (s != 0 or self.noise_seeds or p != 0):
            raise ValueError("--friction-spread, --noise-seeds and --delay-fraction need --rig-draws >= 1 "
                             "(rig draws per training case)")
        if p > 0 and (rig.ts is None or rig.delay):
            raise ValueError("--delay-fraction needs sampled-data control (--ts) without --delay (which delays every case)")
        if s > 0 and not (rig.friction is not None and any(v > 0 for v in rig.friction)):
            raise ValueError("--friction-spread needs rig friction to vary (--friction B1,TC1,B2,TC2 or a --preset with friction)")
        if self.noise_seeds and not (rig.ts is not None and (rig.noise_std or 0) > 0):
            raise ValueError("--noise-seeds needs sensor noise to vary (--ts and --noise-std > 0)")
        return self

    def to_json(self) -> dict[str, Any]:
        """The settings for config.json, ``{}`` when off (fingerprints of runs without draws do not change)."""
        if not self.active:
            return {}
        out = {"rig_draws": int(self.draws), "friction_spread": float(self.friction_spread), "noise_seeds": self.noise_seeds}
        if self.delay_fraction:  # only when on: runs made before the setting keep their fingerprints
            out["delay_fraction"] = float(self.delay_fraction)
        return out


class RigDraws(NamedTuple):
    """Per-row rig values (leading axis N D): friction (N D, 4) (b1 N m s/rad, tau_c1 N m, b2 N m s/rad,
    tau_c2 N m) or ``None`` (the run's friction), noise seed (N D,) integers or ``None`` (the run's seed),
    delay (N D,) booleans or ``None`` (the run's delay setting)."""

    friction: Any = None
    seed: Any = None
    delay: Any = None


def draw_rig(spec: RigDrawSpec, rig, n_cases: int, seed: int) -> RigDraws:
    """The seeded draws of ``n_cases`` training cases (rows case-major: row i D + j is draw j of case i)."""
    rng = np.random.default_rng([int(seed), RIG_DRAW_SEED_OFFSET])
    rows = n_cases * spec.draws
    u = rng.uniform(-1.0, 1.0, size=(rows, 4))
    seeds = rng.integers(0, 2**31, size=rows)
    friction = None
    if rig.friction is not None and any(v > 0 for v in rig.friction):
        friction = np.asarray(rig.friction, float)[None, :] * (1.0 + spec.friction_spread * u)
    delayed = rng.uniform(size=rows) < spec.delay_fraction  # drawn last: the other draws do not depend on it
    return RigDraws(friction=friction, seed=seeds.astype(np.int64) if spec.noise_seeds else None,
                    delay=delayed if spec.delay_fraction > 0 else None)


def expand_cases(params, z0, disturbance, draws: int):
    """(params, z0, disturbance) with every case repeated ``draws`` times (case-major), to pair with :func:`draw_rig`."""
    import jax

    return jax.tree_util.tree_map(lambda a: np.repeat(np.asarray(a), draws, axis=0), (params, z0, disturbance))


def delayed_config(config):
    """``config`` with the one-sample delay on (a static change; ``config.sampling`` must be set)."""
    return replace_unchecked(config, sampling=replace_unchecked(config.sampling, delay=True))


def apply_draw(config, draw: RigDraws):
    """``config`` (:class:`~furuta_jax.sim.simulation.SimConfig`) with one row's friction and noise seed (traceable)."""
    if draw.friction is not None:
        f = draw.friction
        friction = Friction(b1=f[0], tau_c1=f[1], b2=f[2], tau_c2=f[3], eps=config.friction.eps)  # traced: active
        config = replace_unchecked(config, friction=friction)
    if draw.seed is not None:
        sensors = replace_unchecked(config.sampling.sensors, seed=draw.seed)
        config = replace_unchecked(config, sampling=replace_unchecked(config.sampling, sensors=sensors))
    return config
