"""The brute-force C reference (benchmarks/c_ref), scalar and SIMD lanes, agrees with the NumPy
reference (RK4) and with furuta_jax's Lawson RK4 fast setting: same labels, metrics to 1e-9
relative; it is rebuilt when its source changes and refuses bad input. Skipped without a C compiler."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the benchmarks package

from benchmarks import c_ref, numpy_ref  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which(os.environ.get("CC", "cc")) is None, reason="no C compiler")

# Stabilizing, unsettled at the short horizon, and diverging initial states; disturbances on and off.
ICS = np.array([paper.IC1, paper.IC2, [0.3, 0.5, -1.3, 2.0], [-2.0, 0.0, 1.5, 0.0], [0.0, 0.0, 1.56, 0.0], [3.0, 0.0, 1.5, 0.0]])
DIST = np.array([1.0, 1.0, 0.0, 1.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def exe(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:  # a fresh build folder for this module
        mp.setenv("FURUTA_C_REF_CACHE", str(tmp_path_factory.mktemp("c_ref")))
        try:
            path = c_ref.build()
        except c_ref.CompilerMissing as e:
            pytest.skip(str(e))
        except RuntimeError as e:  # a compiler without OpenMP: skip; any other build failure fails
            if "omp" not in str(e).lower():
                raise
            pytest.skip(f"the C compiler has no OpenMP: {str(e)[:200]}")
        yield path


def _constants(varied, cfg):
    return numpy_ref.constants(fj.NdoSmc.paper(), varied, cfg)


def _close(got, want):
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-300)


@pytest.fixture(scope="module")
def numpy_rk4(varied):
    cfg = fj.SimConfig(t_final=0.1)  # RK4 at 5e-5 s, 2000 steps
    c = _constants(varied, cfg)
    st, m, fz = numpy_ref.simulate(c, ICS, DIST, cfg.dt, cfg.n_steps)
    assert set(st.tolist()) >= {numpy_ref.DIVERGED, numpy_ref.UNSETTLED}  # both kinds of label are exercised
    return c, cfg, st, m, fz


@pytest.mark.parametrize("simd", [False, True], ids=["scalar", "simd"])
def test_rk4_agrees_with_numpy_reference(exe, numpy_rk4, simd):
    c, cfg, st, m, fz = numpy_rk4
    for early_exit in (True, False):
        # 6 trajectories: one SIMD block with 2 padding lanes.
        r = c_ref.run(c, ICS, DIST, cfg.dt, cfg.n_steps, early_exit=early_exit, threads=2, simd=simd)
        np.testing.assert_array_equal(r.status, st)
        _close(r.metrics, m)
        _close(r.final_z, fz)
        assert r.threads == 2 and r.lanes == (8 if simd else 1)
        assert 0 < r.compute_s <= r.program_s < r.process_s


@pytest.fixture(scope="module")
def jax_lawson(varied):
    cfg = fj.SimConfig.fast(t_final=0.5)  # Lawson RK4 at 1e-3 s
    res = fj.simulate_batch(fj.NdoSmc.paper(), varied, ICS, cfg, disturbance_scale=DIST)
    return _constants(varied, cfg), cfg, np.asarray(res.status), np.asarray(res.metrics)


@pytest.mark.parametrize("simd", [False, True], ids=["scalar", "simd"])
def test_lawson_step_agrees_with_furuta_jax(exe, jax_lawson, simd):
    c, cfg, status, metrics = jax_lawson
    # 17 trajectories: two full SIMD blocks and one lane of a third.
    many = np.concatenate([ICS, ICS, ICS[:5]])
    r = c_ref.run(c, many, np.concatenate([DIST, DIST, DIST[:5]]), cfg.dt, cfg.n_steps, solver="lawson_rk4",
                  early_exit=False, threads=1, simd=simd)
    np.testing.assert_array_equal(r.status, np.concatenate([status, status, status[:5]]))
    _close(r.metrics, np.concatenate([metrics, metrics, metrics[:5]]))
    rk4 = c_ref.run(c, ICS, DIST, cfg.dt, cfg.n_steps, solver="rk4", simd=simd)
    assert not np.array_equal(rk4.metrics, r.metrics[: len(ICS)])  # the solver switch reaches the program


def test_rebuilt_when_the_source_changes(exe, tmp_path, monkeypatch):
    assert c_ref.build() == exe  # cached
    edited = tmp_path / "furuta_ref.c"
    edited.write_text(c_ref.SOURCE.read_text() + "\n/* edited */\n")
    monkeypatch.setattr(c_ref, "SOURCE", edited)
    rebuilt = c_ref.build()
    assert rebuilt != exe and rebuilt.exists()


def test_bad_input_is_refused(exe, varied, tmp_path):
    c = _constants(varied, fj.SimConfig(t_final=0.1))
    with pytest.raises(ValueError, match="solver"):
        c_ref.run(c, ICS, 1.0, 1e-3, 10, solver="euler")
    with pytest.raises(ValueError, match="z0"):
        c_ref.run(c, ICS[:, :3], 1.0, 1e-3, 10)
    with pytest.raises(ValueError, match="dt"):
        c_ref.run(c, ICS, 1.0, -1e-3, 10)
    short = tmp_path / "in.bin"
    short.write_bytes(np.array([1, 10, 0], np.int64).tobytes())  # a header cut short
    proc = subprocess.run([str(exe), str(short), str(tmp_path / "out.bin")], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "too short" in proc.stderr
