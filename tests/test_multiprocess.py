"""Several processes (``jax.distributed``, gloo collectives on CPU) started through the launcher
``python -m furuta_jax.cli.distributed``: two processes on localhost give the map and the tuning
step (loss, gradient) of one process."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli

HERE = Path(__file__).resolve().parent
MAP_ARGS = ["map", "--grid", "6,4", "--t-final", "0.5", "--controller", "lqr", "--no-progress"]
TIMEOUT_S = 600  # the processes share a loaded CI machine; a hang fails the test instead of the run


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _two_processes(argv_of, tmp_path):
    """Run ``argv_of(i)`` as processes 0 and 1 of two (one CPU device each); their outputs."""
    env = {**os.environ, "JAX_NUM_CPU_DEVICES": "1", "FURUTA_JAX_COORDINATOR": f"localhost:{_free_port()}",
           "FURUTA_JAX_NUM_PROCESSES": "2", "JAX_ENABLE_X64": "1",
           "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    procs = [subprocess.Popen([sys.executable, *argv_of(i)], env={**env, "FURUTA_JAX_PROCESS_ID": str(i)},
                              cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for i in range(2)]
    try:
        outs = [p.communicate(timeout=TIMEOUT_S)[0] for p in procs]
    finally:
        for p in procs:
            p.kill()
    for i, (p, out) in enumerate(zip(procs, outs)):
        assert p.returncode == 0, f"process {i} exited with {p.returncode}:\n{out[-3000:]}"
    return outs


@pytest.mark.slow
def test_two_process_map_equals_one_process(tmp_path):
    _two_processes(lambda i: ["-m", "furuta_jax.cli.distributed", *MAP_ARGS, "--out", str(tmp_path / f"multi{i}")],
                   tmp_path)
    assert not (tmp_path / "multi1").exists()  # only process 0 writes
    assert run_cli([*MAP_ARGS, "--out", str(tmp_path / "single")]) == 0
    multi, single = (np.load(tmp_path / name / "lqr" / "map.npz") for name in ("multi0", "single"))
    assert set(multi.files) == set(single.files)
    multi, single = ({k: m[k] for k in m.files if k != "config"} for m in (multi, single))  # config: the devices
    assert np.array_equal(multi["status"], single["status"])
    assert len(np.unique(single["status"])) > 1  # the grid crosses the region's edge: the labels can differ
    for key in single:
        if np.issubdtype(single[key].dtype, np.floating):
            # lane by lane the same arithmetic: equal to rounding (the devices' vector widths may differ)
            np.testing.assert_allclose(multi[key], single[key], rtol=1e-12, atol=1e-300, err_msg=key)
        else:
            assert np.array_equal(multi[key], single[key]), key


@pytest.mark.slow
def test_two_process_tuning_step_equals_one_process(tmp_path):
    import jax

    from furuta_jax.tuning import objective as obj
    from tuning_step import problem_and_theta

    _two_processes(lambda i: [str(HERE / "multiprocess_worker.py"), str(tmp_path / f"step{i}.json")], tmp_path)
    multi = json.loads((tmp_path / "step0.json").read_text())
    assert (multi["processes"], multi["devices"]) == (2, 2)
    problem, theta, param = problem_and_theta()
    (value, aux), grad = obj.value_and_grad(theta, problem, param)
    # The mean over 4 cases summed in another order (two partial sums): rounding-level differences.
    eps = np.finfo(float).eps
    np.testing.assert_allclose(multi["loss"], np.asarray(aux.loss), rtol=100 * eps)
    np.testing.assert_allclose(multi["value"], float(value), rtol=100 * eps)
    scale = np.max(np.abs(np.asarray(grad)))
    np.testing.assert_allclose(multi["grad"], np.asarray(grad), rtol=1e-10, atol=1e-12 * scale)
    assert scale > 0 and jax.process_count() == 1


@pytest.mark.parametrize("env, named", [
    ({"FURUTA_JAX_COORDINATOR": "localhost:1"}, "FURUTA_JAX_NUM_PROCESSES, FURUTA_JAX_PROCESS_ID"),
    ({"FURUTA_JAX_COORDINATOR": "localhost:1", "FURUTA_JAX_NUM_PROCESSES": "2", "FURUTA_JAX_PROCESS_ID": "2"}, "0 .. "),
    ({"FURUTA_JAX_COORDINATOR": "localhost:1", "FURUTA_JAX_NUM_PROCESSES": "two", "FURUTA_JAX_PROCESS_ID": "0"}, "integers"),
])
def test_launcher_names_a_bad_or_missing_variable(env, named, monkeypatch, capsys):
    from furuta_jax.cli import distributed

    with pytest.raises(ValueError, match=named):
        distributed.initialize(env)
    for name in distributed.ENV:
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    assert distributed.main(["map", "--grid", "2"]) == 2  # before JAX starts: one line, no traceback
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("furuta-jax: ")
