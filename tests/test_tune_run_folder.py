"""Tune run folders: malformed or foreign checkpoints, and the all-cases-fail warning."""

import json

import jax.numpy as jnp
import numpy as np
import pytest

import furuta_jax as fj
from cli_helpers import run_cli
from furuta_jax.tuning.config import TuneConfig


TINY_SETTINGS = {"t_final": 1.0, "dt": 1e-3, "chunk": 500, "train_cases": 1, "heldout_cases": 1, "checkpoint_every": 1,
                 "search": "adam"}


def _good_checkpoint(cfg):
    n = len(cfg.parametrization().names)
    theta = [0.0] * n
    return {"fingerprint": cfg.fingerprint(), "step": 1, "theta": theta, "opt_state": [],
            "best": {"step": 0, "loss": 1.0, "theta": theta}, "accepted": None, "trust": 1.0}


@pytest.mark.parametrize("damage, message", [
    (lambda c: [], "expected a JSON object, got list"),
    (lambda c: {k: v for k, v in c.items() if k != "step"}, "missing 'step'"),
    (lambda c: {**c, "theta": c["theta"][:3]}, "theta has 3 entries; the configuration tunes 7 gain(s)"),
    (lambda c: {**c, "step": "two"}, "step must be an integer from 0 to"),
    (lambda c: {**c, "best": {"step": 0, "loss": 1.0, "theta": [1.0]}}, "best theta has 1 entries"),
    (lambda c: {**c, "opt_state": [{"dtype": "float64"}]}, "opt_state does not match"),
])
def test_malformed_checkpoint_is_one_line_naming_the_file(tmp_path, capsys, damage, message):
    from furuta_jax.tuning.config import TuneConfig as Cfg

    cfg = Cfg.from_dict(TINY_SETTINGS)
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(cfg.as_dict()))
    ckpt = out / "checkpoint.json"
    ckpt.write_text(json.dumps(damage(_good_checkpoint(cfg))))
    before = ckpt.read_text()
    code, err = run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]), capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("furuta-jax tune: error: --resume:"), err
    assert str(ckpt) in lines[0] and message in lines[0], err
    assert ckpt.read_text() == before and not (out / "log.jsonl").exists()  # nothing touched


def test_checkpoint_of_another_package_version_is_refused(tmp_path, capsys, monkeypatch):
    from furuta_jax.output import rundir

    cfg = TuneConfig.from_dict(TINY_SETTINGS)
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(cfg.as_dict()))
    (out / "checkpoint.json").write_text(json.dumps({**_good_checkpoint(cfg), "version": "0.0.1"}))
    monkeypatch.setattr(rundir, "package_version", lambda: "999.0")
    code, err = run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]), capsys.readouterr().err
    assert code == 2 and "does not belong to" in err and "written by furuta-jax 0.0.1, this is 999.0" in err, err


@pytest.mark.parametrize("stabilized, warned", [(0, True), (1, False)])
def test_warning_when_every_training_case_fails_at_the_start(tmp_path, monkeypatch, stabilized, warned):
    import types

    from furuta_jax.tuning import loop, report

    def fake_value_and_grad(theta, problem, param, mode):  # no simulation: only the statuses matter here
        status = np.full(problem.cases.z0.shape[0], fj.sim.simulation.DIVERGED)
        status[:stabilized] = fj.sim.simulation.STABILIZED
        return (jnp.asarray(1e4), types.SimpleNamespace(status=status)), jnp.zeros_like(theta)

    monkeypatch.setattr(loop, "value_and_grad", fake_value_and_grad)
    monkeypatch.setattr(report, "write_results", lambda *a, **k: {})
    lines = []
    loop.tune(TuneConfig.from_dict({**TINY_SETTINGS, "steps": 2}), tmp_path / "run", progress=False, log=lines.append)
    assert lines.count(loop.ALL_FAIL_WARNING) == (1 if warned else 0), lines  # once, at the first step only
    assert "lengthen --t-final" in loop.ALL_FAIL_WARNING


# ----------------------------------------------------------------------------- the default search and stored configs


def _recorded_tune(monkeypatch):
    from furuta_jax import tuning

    seen = {}
    monkeypatch.setattr(tuning, "tune", lambda cfg, out, **kw: seen.update(cfg=cfg, resume=kw.get("resume")))
    return seen


def test_the_default_search_is_multistart_and_config_json_names_it(tmp_path, monkeypatch):
    seen = _recorded_tune(monkeypatch)
    assert run_cli(["tune", "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    assert seen["cfg"].search == "multistart" and not seen["resume"]
    assert TuneConfig().search == "multistart" and TuneConfig().as_dict()["search"] == "multistart"
    # A settings file without "search" gets the default; a stored config.json without it was an adam run.
    adam = TuneConfig.from_dict(TINY_SETTINGS)
    old = {k: v for k, v in adam.as_dict().items() if k != "search"}
    assert TuneConfig.from_dict(old).search == "multistart"
    assert TuneConfig.from_stored(old) == adam and TuneConfig.from_stored(old).fingerprint() == adam.fingerprint()


def test_fingerprints_of_adam_runs_leave_the_search_out(monkeypatch):
    from furuta_jax.tuning import config

    hashed = []
    monkeypatch.setattr(config, "run_fingerprint", lambda d: hashed.append(d) or str(len(hashed)))
    adam = TuneConfig.from_dict(TINY_SETTINGS)
    adam.fingerprint(), adam.replace(search="multistart").fingerprint()
    assert "search" not in hashed[0]  # as before the setting existed: old adam folders still resume
    assert hashed[1] == {**hashed[0], "search": "multistart"}


def test_resume_of_a_folder_without_search_is_an_adam_run(tmp_path, monkeypatch):
    seen = _recorded_tune(monkeypatch)
    out = tmp_path / "run"
    out.mkdir()
    old = {k: v for k, v in TuneConfig.from_dict(TINY_SETTINGS).as_dict().items() if k != "search"}
    (out / "config.json").write_text(json.dumps(old))
    assert run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert seen["cfg"].search == "adam" and seen["resume"]


def test_the_default_space_is_design_and_a_stored_config_without_it_is_a_gains_run(tmp_path, monkeypatch):
    from furuta_jax.tuning import config

    seen = _recorded_tune(monkeypatch)
    assert run_cli(["tune", "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    assert seen["cfg"].space == "design" and TuneConfig().as_dict()["space"] == "design"
    gains = TuneConfig.from_dict({**TINY_SETTINGS, "space": "gains"})
    assert gains.as_dict()["space"] == "gains"  # config.json always names it
    old = {k: v for k, v in gains.as_dict().items() if k != "space"}  # config.json of a run made before the setting
    assert TuneConfig.from_dict(old).space == "design"  # a settings file without it gets the default
    assert TuneConfig.from_stored(old) == gains and TuneConfig.from_stored(old).fingerprint() == gains.fingerprint()
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(old))
    assert run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]) == 0
    assert seen["cfg"].space == "gains" and seen["resume"]
    hashed = []
    monkeypatch.setattr(config, "run_fingerprint", lambda d: hashed.append(d) or str(len(hashed)))
    gains.fingerprint(), gains.replace(space="design").fingerprint()
    assert "space" not in hashed[0]  # as before the setting existed: old folders keep their fingerprints
    assert hashed[1] == {**hashed[0], "space": "design"}


@pytest.mark.parametrize("search", ["multistart", "cmaes+adam"])
def test_resume_of_a_batched_search_is_refused_naming_search(tmp_path, capsys, search):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text(json.dumps(TuneConfig.from_dict({**TINY_SETTINGS, "search": search}).as_dict()))
    code, err = run_cli(["tune", "--out", str(out), "--resume", "--no-progress"]), capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("furuta-jax tune: error: --resume"), err
    assert "--search adam" in lines[0] and f"search is {search}" in lines[0], err
    assert [p.name for p in out.iterdir()] == ["config.json"]  # nothing written


def test_resume_into_a_folder_without_a_run_says_so(tmp_path, capsys):
    code, err = run_cli(["tune", "--out", str(tmp_path / "none"), "--resume", "--no-progress"]), capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "--resume: no checkpoint in" in lines[0], err
