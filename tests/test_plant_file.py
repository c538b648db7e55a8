"""Plant files (--plant): read in every command as the plant, its friction and its rig, redesigning the controllers."""

import json

import numpy as np
import pytest

from cli_helpers import captured_config, run_cli
from furuta_jax.model.params import FurutaParams
from furuta_jax.rig import RigSettings
from furuta_jax.rig.presets import design_options, preset

HIDDEN = {"m2": 0.027, "l1": 0.09, "l2": 0.07, "J1": 2.6e-4, "J2": 4.0e-5, "g": 9.81}
FRICTION = {"b1": 8e-4, "tau_c1": 1.5e-3, "b2": 4e-5, "tau_c2": 2e-5}


@pytest.fixture
def plant_json(tmp_path):
    path = tmp_path / "plant.json"
    path.write_text(json.dumps({"params": HIDDEN, "friction": FRICTION, "preset": "qube_servo2",
                                "standard_error": {"params": {"m2": 1e-5}}}))
    return str(path)


def test_a_plant_file_is_a_preset_with_the_files_plant_and_friction_on_its_rig(plant_json):
    rig = RigSettings(plant_file=plant_json).with_preset()
    qube = preset("qube_servo2")
    assert rig.plant(None).as_dict() == pytest.approx(HIDDEN)
    assert rig.friction == tuple(FRICTION[k] for k in ("b1", "tau_c1", "b2", "tau_c2"))
    assert (rig.motor, rig.encoder_counts, rig.ts) == (qube.motor, qube.encoder_counts, qube.ts)
    assert rig.to_json()["plant_file"] == plant_json and "preset" not in rig.to_json()
    assert RigSettings.from_mapping(rig.to_json()) == rig  # a run record reads back to the same settings


def test_controllers_are_redesigned_for_the_plant_files_linearization(plant_json):
    from scipy.linalg import solve_continuous_are

    from furuta_jax.model import paper
    from furuta_jax.model.linear import linearize

    A, B = (np.asarray(m, float).reshape(4, -1) for m in linearize(FurutaParams(**HIDDEN)))
    P = solve_continuous_are(A, B, np.asarray(paper.Q), np.atleast_2d(paper.R))
    K = (np.linalg.solve(np.atleast_2d(paper.R), B.T @ P)).ravel()  # K_LQR by scipy, independent of the project's CARE
    assert np.asarray(design_options("ndo_smc", plant_json)["K"]) == pytest.approx(K, rel=1e-6)


@pytest.mark.parametrize("command", ["reproduce", "evaluate", "map", "tune"])
def test_every_command_simulates_the_plant_files_friction_and_rig(command, plant_json, monkeypatch, tmp_path):
    config = captured_config(command, monkeypatch, tmp_path, ["--plant", plant_json])
    assert (config.friction.b1, config.friction.tau_c1, config.friction.b2, config.friction.tau_c2) == \
        tuple(FRICTION[k] for k in ("b1", "tau_c1", "b2", "tau_c2"))
    assert config.sampling is not None and config.sampling.Ts == preset("qube_servo2").ts


@pytest.mark.parametrize("content, words", [
    ("{", "not valid JSON"),
    (json.dumps({"friction": FRICTION}), "missing plant field(s)"),
    (json.dumps({"params": {**HIDDEN, "m2": -1}}), "m2 must be finite and > 0"),
    (json.dumps({"params": {k: v for k, v in HIDDEN.items() if k != "J2"}}), "missing plant field(s) ['J2']"),
    (json.dumps({"params": HIDDEN, "friction": {"b1": -1}}), "b1 must be finite and >= 0"),
    (json.dumps({"params": HIDDEN, "friction": {"eps": 0.2}}), "friction.eps"),
    (json.dumps({"params": HIDDEN, "preset": "nope"}), "--preset must be one of"),
])
def test_bad_plant_files_are_refused_with_one_line_naming_the_file(tmp_path, capsys, content, words):
    path = tmp_path / "bad.json"
    path.write_text(content)
    code = run_cli(["evaluate", "--plant", str(path), "--ic", "IC1", "--out", str(tmp_path / "e.json"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err
    assert "bad.json" in err or words.startswith("--preset")


def test_plant_and_preset_together_are_refused(plant_json, tmp_path, capsys):
    code = run_cli(["evaluate", "--plant", plant_json, "--preset", "qube_servo2", "--ic", "IC1",
                    "--out", str(tmp_path / "e.json")])
    assert code == 2 and "--plant and --preset" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["evaluate", "map", "tune", "identify"])
def test_a_relative_plant_path_is_recorded_absolute_so_runs_resume_from_any_folder(command, plant_json, monkeypatch,
                                                                                 tmp_path):
    import os

    from furuta_jax.cli.parsers import build_parser
    from furuta_jax.rig import rig_from_args

    monkeypatch.chdir(tmp_path)
    extra = {"evaluate": ["--ic", "IC1"], "identify": ["--data", "run.csv"]}.get(command, []) + ["--out", "out"]
    args = build_parser().parse_args([command, "--plant", os.path.basename(plant_json), *extra])
    assert args.plant_file == plant_json  # tmp_path/plant.json, absolute
    if command != "identify":
        monkeypatch.chdir(tmp_path.parent)  # the run record reads back from another working folder
        assert RigSettings.from_mapping(rig_from_args(args).to_json()).plant(None).as_dict() == pytest.approx(HIDDEN)
