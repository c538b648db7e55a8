"""Does a tuned result beat the objective's own noise? Paired repeat evaluations of two gain sets.

With sensor noise, friction spread or other rig draws, the objective of one gain set is a random
variable: the same gains give another loss on another noise seed. To tell a tuned improvement from
that noise, the starting and the tuned gains are evaluated on the same R seeds (paired), and

- :func:`paired_improvement`: the mean of the R paired differences d_r = a_r - b_r (start minus
  tuned: positive is better), its standard error sd(d) / sqrt(R) (ddof 1) and whether the mean
  exceeds two standard errors;
- :func:`heldout_verdict`: per seed, the held-out cases the starting gains stabilize and the tuned
  ones do not (lost), and the paired improvement of the per-seed means over the cases both
  stabilize on that seed. The tuned gains beat the noise when the improvement of J exceeds two
  standard errors and no case is lost on any seed.

Pure NumPy on plain records (``{"status", "J", ...}`` per case, the records of
:func:`tuning.report.evaluate_controller`), so the verdict can be recomputed from a JSON file.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

__all__ = ["paired_improvement", "heldout_verdict"]


def paired_improvement(a: Sequence[float], b: Sequence[float]) -> dict:
    """The paired improvement of b over a (R >= 2 values each, one per seed; lower is better).

    Returns ``{"mean_improvement", "standard_error", "relative" (mean / mean(a)), "in_standard_errors"
    (mean / SE, ``None`` when SE = 0), "beats_noise" (mean > 2 SE)}``; ``ValueError`` unless a and b are
    finite, of one length >= 2."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"a and b must be two sequences of one length >= 2 (one value per seed); got {a.shape}, {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("a and b must be finite (a seed on which no case is stabilized has no mean)")
    d = a - b
    mean, se = float(np.mean(d)), float(np.std(d, ddof=1) / math.sqrt(d.size))
    return {"mean_improvement": mean, "standard_error": se, "relative": mean / float(np.mean(a)),
            "in_standard_errors": mean / se if se > 0 else None, "beats_noise": bool(mean > 2 * se)}


def heldout_verdict(start: Sequence[Sequence[Mapping]], tuned: Sequence[Sequence[Mapping]],
                    keys: Sequence[str] = ("J",)) -> dict:
    """The held-out verdict from per-seed, per-case records of the starting and the tuned gains.

    Args:
        start: R lists (one per seed) of N records each (one per held-out case), each with ``"status"``
            and the keys in ``keys``: the starting gains.
        tuned: the same for the tuned gains (the same seeds and cases in the same order).
        keys: the per-case values to compare (lower is better); the first decides the verdict.

    Returns ``{"means": {key: {"start": [R], "tuned": [R]}}, "improvement": {key: paired_improvement},
    "lost_per_seed": [[case indices] per seed], "failed_per_seed": {"start": [R], "tuned": [R]},
    "beats_noise": bool}``; ``ValueError`` when the seeds or cases do not pair up, or on a seed where no
    case is stabilized by both."""
    if len(start) != len(tuned) or any(len(s) != len(t) for s, t in zip(start, tuned)):
        raise ValueError("start and tuned must hold the same seeds and cases (paired records)")
    means = {k: {"start": [], "tuned": []} for k in keys}
    lost, failed = [], {"start": [], "tuned": []}
    for r, (s, t) in enumerate(zip(start, tuned)):
        ok = [(x["status"] == "stabilized", y["status"] == "stabilized") for x, y in zip(s, t)]
        common = [i for i, (x, y) in enumerate(ok) if x and y]
        if not common:
            raise ValueError(f"seed {r}: no held-out case is stabilized by both gain sets")
        lost.append([i for i, (x, y) in enumerate(ok) if x and not y])
        failed["start"].append(sum(not x for x, _ in ok))
        failed["tuned"].append(sum(not y for _, y in ok))
        for k in keys:
            means[k]["start"].append(float(np.mean([s[i][k] for i in common])))
            means[k]["tuned"].append(float(np.mean([t[i][k] for i in common])))
    improvement = {k: paired_improvement(means[k]["start"], means[k]["tuned"]) for k in keys}
    return {"means": means, "improvement": improvement, "lost_per_seed": lost, "failed_per_seed": failed,
            "beats_noise": bool(improvement[keys[0]]["beats_noise"] and not any(lost))}
