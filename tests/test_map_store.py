"""Map run folders: resume, damaged chunks, package versions (``furuta_jax.maps.store``, ``furuta_jax.output.rundir``)."""

import dataclasses
import json

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import maps
from cli_helpers import run_cli
from map_cases import LQR, LQR_ARGS, lqr_map  # noqa: F401 (lqr_map: a fixture)


def test_resume_equals_uninterrupted(tmp_path, lqr_map):
    chunks = tmp_path / "chunks"

    def stop(i, n):
        if i == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        maps.compute_map(LQR, "lqr", chunk_dir=chunks, progress=False, on_chunk=stop)
    assert sorted(f.name for f in chunks.glob("chunk_*.npz")) == ["chunk_00000.npz", "chunk_00001.npz"]
    assert not list(chunks.glob(".*"))  # nothing half written
    resumed = maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False)
    assert resumed.computed_points == 8  # only the two missing chunks ran
    for k in ("status", "itse", "final_z", "t_event"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(lqr_map, k), err_msg=k)

    # Resume really reads the chunk files: a marked chunk comes back as saved ...
    path = chunks / "chunk_00000.npz"
    with np.load(path) as f:
        saved = {k: f[k] for k in f.files}
    np.savez(path, **{**saved, "status": np.full_like(saved["status"], fj.sim.simulation.NONFINITE)})
    marked = maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False)
    assert marked.computed_points == 0 and np.all(marked.status[0, :4] == fj.sim.simulation.NONFINITE)
    # ... and without resume everything is recomputed.
    fresh = maps.compute_map(LQR, "lqr", chunk_dir=chunks, progress=False)
    assert fresh.computed_points == 16
    np.testing.assert_array_equal(fresh.status, lqr_map.status)

    # Chunks of another configuration are refused.
    with pytest.raises(ValueError, match="--resume"):
        maps.compute_map(dataclasses.replace(LQR, t_final=2.0), "lqr", chunk_dir=chunks, resume=True, progress=False)


def _flip_a_bit_in_the_data_of(path, member="status.npy"):
    import zipfile

    with zipfile.ZipFile(path) as z:
        info = z.getinfo(member)
    raw = bytearray(path.read_bytes())
    name_len, extra_len = int.from_bytes(raw[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(raw[info.header_offset + 28:info.header_offset + 30], "little")
    at = info.header_offset + 30 + name_len + extra_len + info.compress_size // 2
    raw[at] ^= 0x10
    path.write_bytes(bytes(raw))


def test_damaged_chunks_are_reported_in_one_line_and_recomputed(tmp_path, lqr_map):
    chunks = tmp_path / "chunks"
    maps.compute_map(LQR, "lqr", chunk_dir=chunks, progress=False)
    c0, c1, c2 = (chunks / f"chunk_{i:05d}.npz" for i in range(3))
    c0.write_bytes(c0.read_bytes()[: c0.stat().st_size // 2])  # truncated (killed while copying, full disk)
    _flip_a_bit_in_the_data_of(c1)  # bit rot
    with np.load(c2) as f:  # readable, right fingerprint, but not this map's shapes
        saved = {k: f[k] for k in f.files}
    np.savez(c2, **{**saved, "itse": saved["itse"][:2]})
    lines = []
    resumed = maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False, log=lines.append)
    assert resumed.computed_points == 12  # the three damaged chunks, not the good one
    for k in ("status", "itse", "final_z", "t_event"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(lqr_map, k), err_msg=k)
    assert len(lines) == 3 and all("is damaged" in line and "recomputing" in line for line in lines), lines
    assert [str(c) in line for c, line in zip((c0, c1, c2), lines)] == [True] * 3
    assert "wrong shape of itse" in lines[2]
    # The recomputed chunks were saved again: a second resume computes nothing and reports nothing.
    again = maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False, log=lines.append)
    assert again.computed_points == 0 and len(lines) == 3


def test_damaged_chunk_via_cli_is_one_stderr_line_not_a_traceback(tmp_path, capsys):
    out = tmp_path / "m"
    assert run_cli(["map", "--out", str(out), *LQR_ARGS]) == 0
    capsys.readouterr()
    chunk = out / "lqr" / "chunks" / "chunk_00003.npz"
    chunk.write_bytes(b"PK\x03\x04 not a zip any more")
    assert run_cli(["map", "--out", str(out), *LQR_ARGS, "--resume"]) == 0
    err = capsys.readouterr().err
    damaged = [line for line in err.splitlines() if "is damaged" in line]
    assert len(damaged) == 1 and str(chunk) in damaged[0] and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["lqr"]["computed_points"] == 4


def test_resume_refuses_chunks_of_another_package_version(tmp_path, monkeypatch):
    from furuta_jax.output import rundir

    chunks = tmp_path / "chunks"
    maps.compute_map(LQR, "lqr", chunk_dir=chunks, progress=False)
    monkeypatch.setattr(rundir, "package_version", lambda: "999.0")
    with pytest.raises(ValueError, match="--resume: .*package version"):
        maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False)


def test_cli_resume_after_interrupt_writes_the_same_map(tmp_path, lqr_map, capsys):
    out = tmp_path / "m"

    def stop(i, n):
        if i == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        maps.run_map(out, LQR, progress=False, on_chunk=stop)
    assert not (out / "lqr" / "map.npz").exists() and not (out / "summary.json").exists()
    assert run_cli(["map", "--out", str(out), *LQR_ARGS, "--resume"]) == 0
    m = maps.load_map(out / "lqr" / "map.npz")
    np.testing.assert_array_equal(m["status"], lqr_map.grid(lqr_map.status))
    np.testing.assert_array_equal(m["itse_phi2"], lqr_map.grid(lqr_map.itse[..., 1]))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controllers"]["lqr"]["computed_points"] == 4
