"""The brute-force C reference (``benchmarks/c_ref/furuta_ref.c``): build it, run it on initial states.

The C program is the closed loop of ``numpy_ref`` / ``numba_ref`` (same constants vector, statuses,
metrics, early stop, RK4 and Lawson RK4 steps), one trajectory per OpenMP loop iteration with its
state in locals (or, ``simd=True``, eight per iteration in one SIMD vector), compiled with
``cc -O3 -march=native -fopenmp``. :func:`build` compiles it into a
cache folder (``$FURUTA_C_REF_CACHE``, else ``$XDG_CACHE_HOME/furuta-jax/c_ref`` or
``~/.cache/furuta-jax/c_ref``) under a name carrying the hash of the source and the command, so an
edited source is rebuilt; :func:`run` writes the inputs to a file, runs the program as a fresh
process and reads its labels, metrics and timings back.

    from benchmarks import c_ref, numpy_ref
    c = numpy_ref.constants(controller, plant, config)
    r = c_ref.run(c, z0, 1.0, 5e-5, 200_000, threads=2)   # r.status, r.metrics (N, 2, 4), r.compute_s
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.numpy_ref import N_CONSTANTS, propagators

SOURCE = Path(__file__).resolve().parent / "c_ref" / "furuta_ref.c"
FLAGS = ("-O3", "-march=native", "-fopenmp", "-std=c99")
LIBS = ("-lmvec", "-lm")
SOLVERS = ("rk4", "lawson_rk4")


class CompilerMissing(RuntimeError):
    """No C compiler (``$CC`` or ``cc``) on PATH."""


@dataclasses.dataclass(frozen=True)
class CResult:
    """One run of the C program.

    status: (N,) int64 codes of ``numpy_ref`` (0 stabilized, 1 diverged, 3 non-finite, 4 unsettled).
    metrics: (N, 2, 4) [phi1, phi2] x [IAE, ITAE, ISE, ITSE]. final_z: (N, 4) last good plant state.
    compute_s: wall seconds of the trajectory loop alone, measured inside the program; table_s: of
    its disturbance table; program_s: its main() from start to output written; process_s: the
    process from spawn to exit, seen from Python (file writing and reading excluded); threads:
    OpenMP threads used; lanes: trajectories per SIMD vector (1: scalar); mvec: glibc's vector
    math was used for the lanes.
    """

    status: np.ndarray
    metrics: np.ndarray
    final_z: np.ndarray
    compute_s: float
    table_s: float
    program_s: float
    process_s: float
    threads: int
    lanes: int
    mvec: bool


def cache_dir() -> Path:
    """The folder of the compiled programs."""
    chosen = os.environ.get("FURUTA_C_REF_CACHE")
    if chosen:
        return Path(chosen)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "furuta-jax" / "c_ref"


def compiler() -> str:
    """The C compiler's path (``$CC`` or ``cc``); :class:`CompilerMissing` if there is none."""
    name = os.environ.get("CC", "cc")
    path = shutil.which(name)
    if path is None:
        raise CompilerMissing(f"no C compiler {name!r} on PATH (set CC or install cc with OpenMP) for {SOURCE.name}")
    return path


def build() -> Path:
    """The compiled program, built now if the source or the command changed since the last build.

    Links glibc's vector math (``-lmvec``) for the SIMD lanes where it exists, else builds without
    it (``-DFURUTA_NO_MVEC``: the lanes then call scalar libm). Raises :class:`CompilerMissing`
    without a compiler, ``RuntimeError`` with the compiler's message when the build fails (e.g. no
    OpenMP support)."""
    cc = compiler()
    key = hashlib.sha256(SOURCE.read_bytes() + "\0".join([cc, *FLAGS, *LIBS]).encode()).hexdigest()[:16]
    folder = cache_dir()
    exe = folder / f"furuta_ref-{key}"
    if exe.exists():
        return exe
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".build-")
    os.close(fd)
    errors = []
    for extra, libs in (((), LIBS), (("-DFURUTA_NO_MVEC",), ("-lm",))):
        cmd = [cc, *FLAGS, *extra, str(SOURCE), "-o", tmp, *libs]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode == 0:
            os.replace(tmp, exe)  # atomic: a parallel build never sees a half-written program
            return exe
        errors.append(f"{' '.join(cmd)}:\n{proc.stderr.strip()}")
    os.unlink(tmp)
    raise RuntimeError(f"building {SOURCE.name} failed:\n" + "\n".join(errors))


def run(c, z0, enabled, dt: float, n_steps: int, *, early_exit: bool = True, solver: str = "rk4",
        threads: int | None = None, simd: bool = False) -> CResult:
    """Run the C program on the (N, 4) initial states ``z0`` for ``n_steps`` steps of ``dt`` (s).

    c: the (44,) constants of ``numpy_ref.constants``. enabled: disturbance switch, scalar or (N,).
    solver: ``"rk4"`` or ``"lawson_rk4"``. threads: OpenMP threads (``None``: OpenMP's default,
    ``$OMP_NUM_THREADS`` or every core). simd: 8 trajectories per SIMD vector (vector math of
    libmvec, ulp-level differences to the scalar libm) instead of one trajectory per loop iteration.
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {list(SOLVERS)}; got {solver!r}")
    c = np.ascontiguousarray(c, dtype=np.float64)
    if c.shape != (N_CONSTANTS,):
        raise ValueError(f"c must be the ({N_CONSTANTS},) vector of numpy_ref.constants; got shape {c.shape}")
    z0 = np.ascontiguousarray(z0, dtype=np.float64)
    if z0.ndim != 2 or z0.shape[1] != 4 or z0.shape[0] < 1:
        raise ValueError(f"z0 must have shape (N, 4) with N >= 1; got {z0.shape}")
    n = z0.shape[0]
    enabled = np.ascontiguousarray(np.broadcast_to(np.asarray(enabled, dtype=np.float64), (n,)))
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0 (s); got {dt!r}")
    if int(n_steps) < 1:
        raise ValueError(f"n_steps must be >= 1; got {n_steps!r}")
    if threads is not None and int(threads) < 1:
        raise ValueError(f"threads must be >= 1 or None; got {threads!r}")
    H, F = propagators(c, float(dt)) if solver == "lawson_rk4" else (np.zeros(8), np.zeros(8))
    exe = build()
    header = np.array([n, int(n_steps), SOLVERS.index(solver), int(bool(early_exit)), int(threads or 0), N_CONSTANTS,
                       8 if simd else 1], np.int64)
    with tempfile.TemporaryDirectory() as work:
        src, dst = Path(work) / "in.bin", Path(work) / "out.bin"
        src.write_bytes(header.tobytes() + np.array([dt], np.float64).tobytes() + c.tobytes() + H.tobytes()
                        + F.tobytes() + z0.tobytes() + enabled.tobytes())
        t0 = time.perf_counter()
        proc = subprocess.run([str(exe), str(src), str(dst)], capture_output=True, text=True)
        process_s = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{exe.name} failed (exit {proc.returncode}): {proc.stderr.strip()}")
        raw = dst.read_bytes()
    status = np.frombuffer(raw, np.int64, n).copy()
    rest = np.frombuffer(raw, np.float64, offset=8 * n)
    times = dict(item.split("=") for item in proc.stdout.split())
    return CResult(status, rest[: 8 * n].reshape(n, 2, 4).copy(), rest[8 * n: 12 * n].reshape(n, 4).copy(),
                   float(times["compute_s"]), float(times["table_s"]), float(times["total_s"]), process_s,
                   int(times["threads"]), int(times["lanes"]), times["mvec"] == "1")
