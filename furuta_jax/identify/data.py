"""Recorded runs: reading and checking a rig's CSV, turning volts into torque, smoothing and differentiating.

A run is a CSV file with a header row and one row per sample, uniformly sampled in time:

| column | unit | meaning |
|---|---|---|
| t | s | sample time, increasing by one sample period (1 % tolerance) |
| u | N m | torque applied to the arm over [t, t + Ts) (zero-order hold) |
| V | V | instead of ``u``, for a motor-driven rig: the motor voltage (needs the motor) |
| phi1 | rad | arm angle |
| phi2 | rad | pendulum angle, 0 upright, pi hanging (the project's convention) |

Angles read modulo one turn are unwrapped (a jump of more than pi between two samples is taken as a wrap).
| phi1dot | rad/s | optional arm rate (used to start the fit's segments) |
| phi2dot | rad/s | optional pendulum rate |
"""

from __future__ import annotations

import csv
import math
from typing import NamedTuple

import numpy as np

__all__ = ["Run", "read_run", "motor_torque_model", "savgol", "MIN_SAMPLES", "DT_TOLERANCE"]

MIN_SAMPLES = 20
"""Fewest samples of a run (the smoothing window and a segment need them)."""
DT_TOLERANCE = 0.01
"""Largest relative deviation of a sample step from the run's first step."""
_NEEDED = ("t", "phi1", "phi2")


class Run(NamedTuple):
    """One recorded run (arrays of shape (N,), float64).

    Attributes:
        name: the file it came from (for messages and the report).
        t: sample times (s). u: applied arm torque (N m), held over each sample period.
        phi1, phi2: arm and pendulum angles (rad; phi2 = 0 upright).
        rates: (N, 2) measured (phi1dot, phi2dot) (rad/s), or ``None``.
        b_emf: the motor's back-EMF damping gear^2 kt ke / R (N m s/rad) when ``u`` came from volts
            (the arm torque is then u - b_emf phi1dot; 0 for a torque column).
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    phi1: np.ndarray
    phi2: np.ndarray
    rates: np.ndarray | None
    b_emf: float

    @property
    def dt(self) -> float:
        """The sample period (s)."""
        return float((self.t[-1] - self.t[0]) / (len(self.t) - 1))


def motor_torque_model(motor) -> tuple[float, float]:
    """(gain N m/V, b_emf N m s/rad) of a DC motor (R ohm, kt N m/A, ke V s/rad, gear, v_max V):
    the arm torque is gain V - b_emf phi1dot, gain = gear kt / R, b_emf = gear^2 kt ke / R."""
    R, kt, ke, gear, _ = (float(v) for v in motor)
    return gear * kt / R, gear**2 * kt * ke / R


def read_run(path, *, motor=None) -> Run:
    """Read and check a run's CSV (columns in the module docstring).

    Args:
        path: the CSV file.
        motor: (R, kt, ke, gear, v_max) of the rig's motor, needed for a ``V`` column (``--preset``).

    Raises:
        ValueError: one line naming the file and, where it applies, the row (the header is row 1):
            a missing column, a value that is not a finite number, t not increasing or not uniform,
            too few samples, volts without a motor.
    """
    name = str(path)
    try:
        with open(path, newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise ValueError(f"--data: {name}: no such file") from None
    except IsADirectoryError:
        raise ValueError(f"--data: {name}: is a folder; expected a CSV file") from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise ValueError(f"--data: {name}: not a readable CSV file ({' '.join(str(e).split())})") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if not rows:
        raise ValueError(f"--data: {name}: empty file; expected a header row t,u,phi1,phi2")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in _NEEDED if c not in header]
    if "u" not in header and "V" not in header:
        missing.insert(1, "u (or V)")
    if missing:
        raise ValueError(f"--data: {name}: row 1: missing column(s) {', '.join(missing)}; the header must name "
                         f"t,u,phi1,phi2 (s, N m, rad, rad), optionally phi1dot,phi2dot (rad/s), V (volts) for u")
    wanted = [c for c in ("t", "u", "V", "phi1", "phi2", "phi1dot", "phi2dot") if c in header]
    index = {c: header.index(c) for c in wanted}
    values = np.empty((len(rows) - 1, len(wanted)))
    for i, row in enumerate(rows[1:]):
        for j, c in enumerate(wanted):
            cell = row[index[c]].strip() if index[c] < len(row) else ""
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(f"--data: {name}: row {i + 2}: column {c} is {cell or 'empty'!r}, not a finite number")
            values[i, j] = v
    col = {c: values[:, j] for j, c in enumerate(wanted)}
    n = len(values)
    if n < MIN_SAMPLES:
        raise ValueError(f"--data: {name}: {n} sample(s); at least {MIN_SAMPLES} are needed")
    steps = np.diff(col["t"])
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        raise ValueError(f"--data: {name}: row {bad[0] + 3}: t = {col['t'][bad[0] + 1]:g} s does not increase "
                         f"(previous row {col['t'][bad[0]]:g} s); rows must be sorted by time")
    off = np.flatnonzero(np.abs(steps - steps[0]) > DT_TOLERANCE * steps[0])
    if off.size:
        k = off[0]
        raise ValueError(f"--data: {name}: row {k + 3}: time step {steps[k]:g} s differs from the first step "
                         f"{steps[0]:g} s; the samples must be uniform (within {DT_TOLERANCE:.0%})")
    b_emf = 0.0
    if "u" in col:
        u = col["u"]
    else:
        if motor is None:
            raise ValueError(f"--data: {name}: column V (volts) needs the rig's motor: give --preset NAME "
                             f"(or a --plant file that names its rig), or record the torque u in N m")
        gain, b_emf = motor_torque_model(motor)
        u = gain * col["V"]
    rates = np.stack([col["phi1dot"], col["phi2dot"]], axis=1) if "phi1dot" in col and "phi2dot" in col else None
    # an angle read modulo one turn jumps by ~2 pi where it wraps; no joint turns by pi within one sample
    return Run(name=name, t=col["t"], u=u, phi1=np.unwrap(col["phi1"]), phi2=np.unwrap(col["phi2"]), rates=rates,
               b_emf=b_emf)


def savgol(y: np.ndarray, dt: float, *, half_width: int = 15, order: int = 3) -> np.ndarray:
    """Savitzky-Golay smoothing: (3, N) value, first and second derivative of ``y`` (N,) sampled at ``dt``
    (s), each from a least-squares polynomial of ``order`` over 2 ``half_width`` + 1 samples (at the ends:
    the nearest full window's polynomial, evaluated off its centre)."""
    y = np.asarray(y, dtype=float)
    n = len(y)
    m = max(1, min(half_width, (n - 1) // 2))
    order = min(order, 2 * m)
    V = np.vander(np.arange(-m, m + 1, dtype=float), order + 1, increasing=True)  # (2m+1, order+1)
    P = np.linalg.pinv(V)  # row j: the window's polynomial coefficient of x^j
    c = np.stack([np.convolve(y, P[j, ::-1], mode="valid") for j in range(order + 1)])  # (order+1, n-2m)
    i = np.arange(n)
    w = np.clip(i - m, 0, n - 2 * m - 1)  # the window used for sample i
    x = (i - (w + m)).astype(float)  # its offset from that window's centre (0 inside)
    coef = c[:, w]
    powers = np.arange(order + 1)[:, None]
    value = np.sum(coef * x**powers, axis=0)
    d1 = np.sum(coef[1:] * powers[1:] * x ** (powers[1:] - 1), axis=0)
    d2 = np.sum(coef[2:] * powers[2:] * (powers[2:] - 1) * x ** np.maximum(powers[2:] - 2, 0), axis=0) if order >= 2 else 0 * x
    return np.stack([value, d1 / dt, d2 / dt**2])
