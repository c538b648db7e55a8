"""Training and held-out cases: initial conditions, plant-parameter draws, disturbance.

A case is a ``furuta-jax evaluate`` CASES.json entry, ``{"ic": [4 numbers], "scale":
{field: factor}, "disturbance": bool}``, so the sets written into ``tuned.json`` can be
re-run with ``furuta-jax evaluate --cases``.

Random cases (seeded, ``numpy.random.default_rng``): |phi1(0)| uniform in
[phi1_min, phi1_max] and |phi2(0)| uniform in [phi2_min, phi2_max], each with a random
sign, both rates uniform in [-rate_max, rate_max]; each physical field f in
``PAPER_VARIATION`` scaled by a factor uniform in [1 - spread v_f, 1 + spread v_f], v_f the
paper's variation of f (0.5 for m2, 0.1 for l1 and l2, 0.05 for J1 and J2), so
``spread = 1`` covers the paper's variations in both directions. With ``stratified`` the n
cases are a Latin hypercube of the same ranges: each of those uniform numbers falls into
every one of n equal slices of its range exactly once, so a small set reaches the ends of
every range (the lightest pendulum, the largest angle) instead of leaving them to chance.
The paper's cases are IC-(1) and IC-(2) on the paper's varied plant.

Two groups: the ``cases`` distribution (default: |phi1| <= pi, |phi2| <= 1) and a
``hard`` one around IC-(2) (default: |phi1| in [2.5, pi], |phi2| in [0.95, 1.12],
|rates| <= 0.2), the corner of the state space where the paper's gains are at the edge
of their basin; training and held-out sets draw from both with disjoint seeds.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from furuta_jax.model import paper
from furuta_jax.sim.evaluate import parse_cases
from furuta_jax.model.params import PAPER_VARIATION

__all__ = ["CaseSpec", "HARD", "paper_cases", "random_cases", "training_and_heldout", "as_arrays"]


@dataclasses.dataclass(frozen=True)
class CaseSpec:
    """Distribution of random cases (see module docstring); angles in rad, rates in rad/s."""

    phi1_max: float = math.pi
    phi2_max: float = 1.0
    rate_max: float = 0.5
    spread: float = 1.0
    disturbance: bool = True
    phi1_min: float = 0.0
    phi2_min: float = 0.0
    stratified: bool = False

    def validate(self, where: str = "cases") -> "CaseSpec":
        for name in ("phi1_min", "phi1_max", "phi2_min", "phi2_max", "rate_max", "spread"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"{where}.{name} must be a finite number >= 0; got {v!r}")
        for a in ("phi1", "phi2"):
            if getattr(self, f"{a}_min") > getattr(self, f"{a}_max"):
                raise ValueError(f"{where}.{a}_min must not exceed {where}.{a}_max")
        if self.phi2_max >= math.pi / 2:
            raise ValueError(f"{where}.phi2_max must be below pi/2 (the pendulum's divergence bound); got {self.phi2_max:g}")
        if self.spread >= 1.0 / max(v - 1.0 for v in PAPER_VARIATION.values()):
            raise ValueError(f"{where}.spread must keep every scale factor > 0 (below 2); got {self.spread:g}")
        for name in ("disturbance", "stratified"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{where}.{name} must be true or false; got {getattr(self, name)!r}")
        return self


def paper_cases(disturbance: bool = True) -> list[dict[str, Any]]:
    """IC-(1) and IC-(2) on the paper's varied plant."""
    scale = dict(PAPER_VARIATION)
    return [{"ic": [float(v) for v in ic], "scale": scale, "disturbance": disturbance} for ic in (paper.IC1, paper.IC2)]


def random_cases(n: int, seed: int, spec: CaseSpec = CaseSpec()) -> list[dict[str, Any]]:
    """n seeded random cases drawn from ``spec`` (a Latin hypercube with ``spec.stratified``)."""
    rng = np.random.default_rng(seed)
    width = 4 + len(PAPER_VARIATION)
    if spec.stratified:  # column j: one uniform point in each of n slices of [-1, 1], in random order
        slices = np.stack([rng.permutation(n) for _ in range(width)], axis=1)
        table = -1.0 + 2.0 * (slices + rng.uniform(size=(n, width))) / n
    out = []
    for row in range(n):
        u = table[row] if spec.stratified else rng.uniform(-1.0, 1.0, size=width)

        def angle(x, lo, hi):  # |angle| uniform in [lo, hi], sign of x
            return float(np.sign(x) * (lo + (hi - lo) * abs(x))) if lo > 0 else hi * x

        ic = [angle(u[0], spec.phi1_min, spec.phi1_max), spec.rate_max * u[1],
              angle(u[2], spec.phi2_min, spec.phi2_max), spec.rate_max * u[3]]
        scale = {f: 1.0 + spec.spread * (v - 1.0) * u[4 + i] for i, (f, v) in enumerate(PAPER_VARIATION.items())}
        out.append({"ic": [float(x) for x in ic], "scale": {k: float(v) for k, v in scale.items()}, "disturbance": spec.disturbance})
    return out


def _key(case) -> tuple:
    return tuple(np.round(case["ic"], 12)) + tuple(round(case["scale"].get(f, 1.0), 12) for f in sorted(PAPER_VARIATION))


HARD = CaseSpec(phi1_min=2.5, phi1_max=math.pi, phi2_min=0.95, phi2_max=1.12, rate_max=0.2)
"""Default distribution of the ``hard`` group (around IC-(2))."""
HARD_SEED_OFFSET = 1000


def training_and_heldout(n_train: int, n_heldout: int, *, train_seed: int = 0, heldout_seed: int = 1,
                         include_paper: bool = True, spec: CaseSpec = CaseSpec(), n_hard_train: int = 0,
                         n_hard_heldout: int = 0, hard: CaseSpec = HARD):
    """(training cases, held-out cases): seeded and disjoint.

    The training set holds the paper's two cases (when ``include_paper``), ``n_train - 2``
    random ones from ``spec`` and ``n_hard_train`` from ``hard``; the held-out set
    ``n_heldout`` from ``spec`` and ``n_hard_heldout`` from ``hard``, all from other seeds
    (the hard group's seeds are offset by 1000).
    """
    spec.validate()
    hard.validate("hard_cases")
    for name, n, low in (("train_cases", n_train, 1), ("heldout_cases", n_heldout, 1),
                         ("hard_train_cases", n_hard_train, 0), ("hard_heldout_cases", n_hard_heldout, 0)):
        if isinstance(n, bool) or not isinstance(n, int) or n < low:
            raise ValueError(f"{name} must be an integer >= {low}; got {n!r}")
    if train_seed == heldout_seed:
        raise ValueError(f"heldout_seed must differ from train_seed (both {train_seed}) so the sets are disjoint")
    fixed = paper_cases(spec.disturbance)[: min(2, n_train)] if include_paper else []
    train = fixed + random_cases(n_train - len(fixed), train_seed, spec)
    train += random_cases(n_hard_train, train_seed + HARD_SEED_OFFSET, hard)
    heldout = random_cases(n_heldout, heldout_seed, spec) + random_cases(n_hard_heldout, heldout_seed + HARD_SEED_OFFSET, hard)
    overlap = {_key(c) for c in train} & {_key(c) for c in heldout}
    if overlap:
        raise ValueError(f"training and held-out cases overlap ({len(overlap)} case(s)); choose other seeds")
    return train, heldout


def as_arrays(cases, nominal=None):
    """(FurutaParams batch, z0 (N, 4), disturbance (N,)) of a case list (validated); the scale
    factors multiply ``nominal`` (``FurutaParams``; default: the paper's plant)."""
    return parse_cases(cases, nominal)
