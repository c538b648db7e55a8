"""Lawson RK4 with the printed compensation (15) is warned about at run time, in the API and every command."""

import warnings

import numpy as np
import pytest

import furuta_jax as fj
from furuta_jax.model import paper
from furuta_jax.sim.simulation import validate_inputs

from cli_helpers import GAINS, captured_config

PRINTED = fj.NdoSmc.paper(compensation="as_printed")
TINY = dict(t_final=0.01)


def _warnings(fn):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fn()
    return [w for w in caught if issubclass(w.category, fj.AccuracyWarning)]


def test_simulate_and_simulate_batch_warn_for_lawson_with_the_printed_compensation(varied, monkeypatch):
    from furuta_jax.sim import simulation

    # The warning comes from the checks before the compiled run: the run itself is stubbed out.
    monkeypatch.setattr(simulation, "_run_jit", lambda *a, **k: None)
    monkeypatch.setattr(simulation, "_run_batch_jit", lambda *a, **k: None)
    fast = fj.SimConfig.fast(**TINY)
    one = _warnings(lambda: fj.simulate(PRINTED, varied, paper.IC1, fast))
    batch = _warnings(lambda: fj.simulate_batch(PRINTED, varied, np.stack([paper.IC1, paper.IC2]), fast))
    assert len(one) == 1 and len(batch) == 1
    assert "as_printed" in str(one[0].message) and "rk4" in str(one[0].message)
    assert one[0].filename == __file__  # points at the caller's line


@pytest.mark.parametrize("controller, config", [
    (PRINTED, fj.SimConfig(solver="rk4", **TINY)),  # the reference: accurate
    (fj.NdoSmc.paper(), fj.SimConfig.fast(**TINY)),  # consistent compensation: accurate with Lawson
    (fj.NdoSmc.paper(compensation="unweighted"), fj.SimConfig.fast(**TINY)),
])
def test_no_warning_where_the_solver_is_accurate(controller, config, varied):
    assert fj.accuracy_warning(controller, config) is None
    assert _warnings(lambda: validate_inputs(controller, varied, np.asarray(paper.IC1), config)) == []
    # sampled-data control: the controller is updated at the samples, not integrated by the solver
    sampled = fj.SimConfig.fast(sampling=fj.Sampling(Ts=1e-3), **TINY)
    assert fj.accuracy_warning(PRINTED, sampled) is None


@pytest.mark.parametrize("command, kwargs", [
    ("reproduce", dict(flags=["--solver", "lawson_rk4", "--compensation", "as_printed"])),
    ("map", dict(flags=["--compensation", "as_printed"])),  # lawson_rk4 is map's default
    ("evaluate", dict(flags=[], gains=dict(GAINS, compensation="as_printed"))),
    ("tune", dict(flags=[], tune_settings={"compensation": "as_printed"})),
])
def test_every_command_warns_in_one_line(command, kwargs, monkeypatch, tmp_path, capsys):
    captured_config(command, monkeypatch, tmp_path, **kwargs)
    lines = [line for line in capsys.readouterr().err.splitlines() if "as_printed" in line]
    assert len(lines) == 1 and lines[0].startswith("warning: compensation=as_printed is not accurate")


def test_commands_do_not_warn_with_the_reference_solver(monkeypatch, tmp_path, capsys):
    captured_config("map", monkeypatch, tmp_path, ["--compensation", "as_printed", "--solver", "rk4", "--dt", "5e-5"])
    assert "warning" not in capsys.readouterr().err
