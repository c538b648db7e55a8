"""Files read back and run folders: chunks, stored step limits, tune checkpoints and logs, locks, links, modes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax import maps
from cli_helpers import run_cli
from map_cases import LQR, LQR_ARGS, lqr_map  # noqa: F401 (lqr_map: a fixture)

ROOT = Path(__file__).resolve().parents[1]
TINY = {"t_final": 1.0, "dt": 1e-3, "chunk": 500, "train_cases": 1, "heldout_cases": 1, "checkpoint_every": 1,
        "steps": 4, "search": "adam"}


# ----------------------------------------------------------------------------- map chunks


def _chunk(path):
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("damage, why", [
    (lambda c, other: other, "it holds points 0:4, not 4:8"),  # another chunk copied over this one
    (lambda c, other: {**c, "status": np.full_like(c["status"], 77)}, "status codes outside"),
    (lambda c, other: {**c, "status": c["status"].astype(float)}, "status codes outside"),
    (lambda c, other: {**c, "itse": np.full_like(c["itse"], np.nan)}, "non-finite or negative"),
    (lambda c, other: {**c, "itse": -c["itse"] - 1.0}, "non-finite or negative"),
    (lambda c, other: {**c, "t_event": np.where(np.isfinite(c["t_event"]), np.nan, 1.0)}, "t_event does not match"),
    (lambda c, other: {**c, "start": np.array(4.0), "stop": np.array(8.0)}, "it holds points"),
])
def test_wrong_chunks_are_recomputed_never_merged(tmp_path, lqr_map, damage, why):
    chunks = tmp_path / "chunks"
    maps.compute_map(LQR, "lqr", chunk_dir=chunks, progress=False)
    c0, c1 = chunks / "chunk_00000.npz", chunks / "chunk_00001.npz"
    np.savez(c1, **damage(_chunk(c1), _chunk(c0)))
    lines = []
    resumed = maps.compute_map(LQR, "lqr", chunk_dir=chunks, resume=True, progress=False, log=lines.append)
    assert resumed.computed_points == 4, lines  # chunk 1 only
    assert len(lines) == 1 and str(c1) in lines[0] and why in lines[0] and "recomputing" in lines[0], lines
    for k in ("status", "itse", "final_z", "t_event"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(lqr_map, k), err_msg=k)


def test_resume_removes_the_temporary_files_of_a_killed_run(tmp_path):
    out = tmp_path / "m"
    assert run_cli(["map", "--out", str(out), *LQR_ARGS]) == 0
    stale = [out / ".summary.json.partial-1a2b3c4d.json", out / "lqr" / ".map.npz.partial-0badf00d.npz",
             out / "lqr" / "chunks" / ".chunk_00001.npz.partial-deadbeef.npz",
             out / "lqr" / ".map.npz.k3j2h1g0.npz"]  # an earlier release's name
    for p in stale:
        p.write_bytes(b"half a file")  # what SIGKILL during a write leaves
    folder = out / ".figures.partial-5e6f7a8b"
    folder.mkdir()
    (folder / "fig3_ic1.png").write_bytes(b"\x89PNG")
    assert run_cli(["map", "--out", str(out), *LQR_ARGS, "--resume"]) == 0
    left = sorted(str(p) for p in out.rglob("*") if ".partial-" in str(p) or p in stale)
    assert left == [], left
    assert (out / "lqr" / "map.npz").is_file() and (out / "summary.json").is_file()


# ----------------------------------------------------------------------------- links, locks, modes


def test_map_never_deletes_through_a_linked_chunks_folder(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "chunk_00000.npz").write_bytes(b"somebody's file")
    out = tmp_path / "m"
    (out / "lqr").mkdir(parents=True)
    (out / "lqr" / "chunks").symlink_to(elsewhere)
    assert run_cli(["map", "--out", str(out), *LQR_ARGS]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "symbolic link" in err[0] and str(out / "lqr" / "chunks") in err[0], err
    assert (elsewhere / "chunk_00000.npz").read_bytes() == b"somebody's file"


def test_map_refuses_a_linked_controller_folder(tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "m"
    out.mkdir()
    (out / "lqr").symlink_to(elsewhere)
    assert run_cli(["map", "--out", str(out), *LQR_ARGS]) == 1
    assert "symbolic link" in capsys.readouterr().err
    assert list(elsewhere.iterdir()) == []


def _holder(folder: Path) -> subprocess.Popen:
    """Another process holding ``folder``'s lock (as a running furuta-jax would)."""
    code = ("import fcntl, os, sys, time; fd = os.open(sys.argv[1], os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX); "
            "print('locked', flush=True); time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "locked"
    return proc


@pytest.mark.parametrize("command", ["tune", "map"])
def test_a_second_run_into_one_folder_is_refused_in_one_line(tmp_path, capsys, command):
    out = tmp_path / "run"
    out.mkdir()
    argv = {"tune": ["tune", "--out", str(out), "--t-final", "1", "--steps", "2", "--no-progress"],
            "map": ["map", "--out", str(out), *LQR_ARGS]}[command]
    other = _holder(out)
    try:
        code, err = run_cli(argv), capsys.readouterr().err
    finally:
        other.kill()
        other.wait()
    lines = err.strip().splitlines()
    assert code == 1 and len(lines) == 1, err
    assert "another furuta-jax run" in lines[0] and str(out) in lines[0], err
    assert list(out.iterdir()) == []  # nothing written


def test_the_lock_goes_with_the_process(tmp_path):
    from furuta_jax._internal.folders import hold

    other = _holder(tmp_path)
    other.kill()
    other.wait()
    with hold(tmp_path):  # a killed holder leaves no stale lock
        with hold(tmp_path):  # and this process may hold its own folder twice
            pass


def test_a_dangling_log_link_is_replaced_never_followed(tmp_path, monkeypatch):
    import types

    import jax.numpy as jnp

    from furuta_jax.tuning import loop, report
    from furuta_jax.tuning.config import TuneConfig

    def fake_value_and_grad(theta, problem, param, mode):  # no simulation: only the files matter here
        status = np.full(problem.cases.z0.shape[0], fj.sim.simulation.STABILIZED)
        return (jnp.asarray(1.0), types.SimpleNamespace(status=status)), jnp.zeros_like(theta)

    monkeypatch.setattr(loop, "value_and_grad", fake_value_and_grad)
    monkeypatch.setattr(report, "write_results", lambda *a, **k: {})
    out, target = tmp_path / "run", tmp_path / "outside" / "log.jsonl"
    out.mkdir()
    (out / "log.jsonl").symlink_to(target)
    loop.tune(TuneConfig.from_dict({**TINY, "steps": 2}), out, progress=False)
    assert not target.exists() and not (tmp_path / "outside").exists()
    assert not (out / "log.jsonl").is_symlink() and len((out / "log.jsonl").read_text().splitlines()) == 3


def test_appending_never_follows_a_link(tmp_path):
    from furuta_jax._internal.folders import open_append

    (tmp_path / "log.jsonl").symlink_to(tmp_path / "target")
    with pytest.raises(OSError, match="symbolic link"):
        open_append(tmp_path / "log.jsonl")
    assert not (tmp_path / "target").exists()


def test_file_modes_come_from_the_kernel_the_umask_is_never_touched(tmp_path, monkeypatch):
    import builtins

    from furuta_jax.output import io

    mask = os.umask(0o027)
    os.umask(mask)

    def no_umask(*a):
        raise AssertionError("the process umask was changed (every thread would see it)")

    real_open = builtins.open

    def no_proc(file, *a, **k):  # as on a system without /proc
        if str(file).startswith("/proc/"):
            raise OSError("no /proc")
        return real_open(file, *a, **k)

    monkeypatch.setattr(os, "umask", no_umask)
    monkeypatch.setattr(builtins, "open", no_proc)
    path = io.write_json(tmp_path / "a.json", {"x": 1})
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_a_tuning_folder_in_the_working_directory_is_never_imported(tmp_path):
    (tmp_path / "tuning").mkdir()
    marker = tmp_path / "executed"
    (tmp_path / "tuning" / "__init__.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    env = dict(os.environ, PYTHONPATH=str(ROOT), FURUTA_JAX_CACHE_DIR="")
    code = "import furuta_jax.tuning as t, sys; print(t.__file__)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert not marker.exists() and Path(proc.stdout.strip()).parent == ROOT / "tuning"


# ----------------------------------------------------------------------------- stored step limits


@pytest.mark.parametrize("edit", [
    lambda d: {**d, "limit": 1e9},
    lambda d: json.dumps({**d, "limit": float("inf")}),
    lambda d: json.dumps({**d, "limit": float("nan")}),
    lambda d: {**d, "limit": -d["limit"]},
    lambda d: {**d, "key": "0" * 64},  # another key's file copied over this one
    lambda d: "1e9",  # the old plain-number file
    lambda d: "{not json",
])
def test_a_stored_step_limit_is_believed_only_when_intact(tmp_path, monkeypatch, edit):
    import jax

    from furuta_jax.sim import step_checks

    controller, config = fj.NdoSmc.paper(), fj.SimConfig(t_final=1.0, solver="lawson_rk4", dt=1e-2)
    plant = fj.FurutaParams.paper()
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        fresh = step_checks.step_limit(controller, plant, config)
        (stored,) = (tmp_path / "furuta_jax_step_limits").iterdir()
        edited = edit(json.loads(stored.read_text()))
        stored.write_text(edited if isinstance(edited, str) else json.dumps(edited))
        calls = []
        real = step_checks._step_limit
        monkeypatch.setattr(step_checks, "_step_limit", lambda *a: calls.append(1) or real(*a))
        assert step_checks.step_limit(controller, plant, config) == fresh
        assert calls == [1]  # computed again, not read
        assert step_checks.step_limit(controller, plant, config) == fresh and calls == [1]  # and stored again
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


# ----------------------------------------------------------------------------- tune checkpoints and logs


def _tune_folder(tmp_path, settings=TINY):
    """A run folder with config.json and a checkpoint that loads (a real optimiser state), before step 2."""
    from furuta_jax.tuning import checkpoint, loop
    from furuta_jax.tuning.config import TuneConfig
    from furuta_jax.tuning.parametrization import to_unconstrained

    cfg = TuneConfig.from_dict(settings)
    param = cfg.parametrization()
    theta = to_unconstrained(cfg.start_values(), param)
    state = loop.make_optimizer(cfg).init(theta)
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(cfg.as_dict()))
    t = np.asarray(theta).tolist()
    ckpt = {"fingerprint": cfg.fingerprint(), "step": 2, "theta": t, "opt_state": checkpoint._state_to_json(state),
            "best": {"step": 1, "loss": 2.0, "theta": t}, "accepted": None, "trust": 1.0}
    gains = {n: 1.0 for n in param.names}
    log = [{"step": s, "loss": loss, "failed": 0, "rejected": False, "trust": 1.0, "grad_norm": 1.0,
            "grad_finite": True, "gains": gains, "seconds": 0.5} for s, loss in ((0, 3.0), (1, 2.0))]
    return cfg, out, ckpt, log


def _write(out, ckpt, log):
    (out / "checkpoint.json").write_text(json.dumps(ckpt))
    (out / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in log))


def _leaf_dtype(ckpt, dtype):
    state = [dict(leaf) for leaf in ckpt["opt_state"]]
    k = next(i for i, leaf in enumerate(state) if leaf["dtype"] == "float64")
    state[k] = {**state[k], "dtype": dtype}
    return {**ckpt, "opt_state": state}


def _leaf_data(ckpt, value):
    state = [dict(leaf) for leaf in ckpt["opt_state"]]
    k = next(i for i, leaf in enumerate(state) if leaf["dtype"] == "int32")
    state[k] = {**state[k], "data": [value] * len(state[k]["data"])}
    return {**ckpt, "opt_state": state}


@pytest.mark.parametrize("damage, message", [
    (lambda c: {**c, "step": 10**9}, "step must be an integer from 0 to 4"),
    (lambda c: {**c, "step": True}, "step must be an integer"),
    (lambda c: {**c, "best": {"loss": -1e308, "step": "x", "theta": c["theta"]}}, "best step must be an integer"),
    (lambda c: {**c, "best": {**c["best"], "step": 2}}, "best step 2 is not before step 2"),
    (lambda c: {**c, "best": {**c["best"], "loss": None}}, "loss must be null exactly when step is -1"),
    (lambda c: {**c, "trust": 5.0}, "trust must be a number in (0, 1]"),
    (lambda c: _leaf_dtype(c, "int8"), "has dtype 'int8', expected 'float64'"),
    (lambda c: _leaf_dtype(c, "object"), "has dtype 'object'"),
    (lambda c: _leaf_data(c, 10**40), "cannot be read"),
    (lambda c: _leaf_data(c, -3), "non-finite or negative"),
    (lambda c: {**c, "opt_state": [5] + c["opt_state"][1:]}, "must be an object with dtype, shape and data"),
    (lambda c: {**c, "accepted": {"theta": c["theta"], "updates": c["theta"], "failed_cases": ["x"]}},
     "failed_cases must be a list of true/false"),
])
def test_a_damaged_checkpoint_is_refused_in_one_line(tmp_path, capsys, damage, message):
    cfg, out, ckpt, log = _tune_folder(tmp_path)
    _write(out, damage(ckpt), log)
    code, err = run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]), capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert str(out / "checkpoint.json") in lines[0] and message in lines[0], err
    assert "Traceback" not in err


@pytest.mark.parametrize("damage, message", [
    (lambda log: [log[0], {**log[1], "loss": -1e308}], "has loss -1e+308 at step 1"),
    (lambda log: [log[0], {**log[1], "seconds": "x"}], "bad seconds"),
    (lambda log: [log[0], {**log[1], "gains": {"p1": "x"}}], "bad gains"),
    (lambda log: [{**log[0], "loss": 0.5}, log[1]], "below the checkpoint's best"),
    (lambda log: [log[1], log[0]], "step 0 after step 1"),
    (lambda log: [log[0], "[1, 2]", log[1]], "integer step"),
])
def test_a_damaged_log_line_is_refused_naming_the_file(tmp_path, capsys, damage, message):
    cfg, out, ckpt, log = _tune_folder(tmp_path)
    _write(out, ckpt, [])
    damaged = damage(log)
    (out / "log.jsonl").write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in damaged))
    code, err = run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]), capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert str(out / "log.jsonl") in lines[0] and message in lines[0], err


def test_log_lines_kept_on_resume(tmp_path):
    from furuta_jax.tuning.checkpoint import log_records

    cfg, out, ckpt, log = _tune_folder(tmp_path)
    path = out / "log.jsonl"
    path.write_text("".join(json.dumps(r) + "\n" for r in log) + json.dumps({**log[1], "step": 2}) + "\n" + '{"step": 3, "lo')
    assert log_records(path, 2, ckpt["best"]) == log  # later steps dropped, the line cut short by a kill ignored
    path.write_text('{"step": 0, "lo\n' + json.dumps(log[1]) + "\n")  # a damaged line that is not the last
    with pytest.raises(ValueError, match="line 1 is damaged"):
        log_records(path, 2, ckpt["best"])
    path.unlink()
    path.symlink_to(tmp_path / "elsewhere.jsonl")
    with pytest.raises(OSError, match="symbolic link"):
        log_records(path, 2, ckpt["best"])
