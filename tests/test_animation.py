"""``furuta_jax.output.animation`` and ``furuta-jax animate``: the drawn geometry is the model's, GIFs have
the frames they should, bad input is refused with a message naming it."""

import numpy as np
import pytest
from PIL import Image

import furuta_jax as fj
from furuta_jax.output.animation import MAX_PANELS, animate, arm_and_pendulum, frame_times
from furuta_jax.model.dynamics import mass_matrix
from furuta_jax.sim.result import SimResult, Trajectory

from cli_helpers import run_cli


def _positions_com(params, q):
    z = np.array([q[0], 0.0, q[1], 0.0])
    joint, tip = arm_and_pendulum(params, z)
    return joint, tip, (joint + tip) / 2.0


def test_drawn_pendulum_has_the_models_inertia_matrix_and_potential(varied, rng):
    # Independent of the drawing code's formula: the kinetic energy of the drawn bodies (arm J1 about
    # the vertical axis, pendulum mass m2 at the rod's middle plus J2 about the arm's axis), from
    # finite-difference velocities of the drawn centre of mass, must be the model's qdot^T D(q) qdot / 2,
    # and the drawn centre's height its potential m2 g l2 cos(phi2). A mirrored lean flips D12's sign.
    p = varied
    m2, l1, l2, J1, J2, g = (float(getattr(p, f)) for f in ("m2", "l1", "l2", "J1", "J2", "g"))
    # Central differences of the centre (|com| and its q-derivatives of any order <= r = l1 + l2, each
    # coordinate computed to 3 eps r): each Jacobian entry is off by at most d = 3 eps r / h (rounding)
    # + h^2 r / 6 (truncation), smallest near h = (9 eps)^(1/3) ~ 1e-5; m2 jac^T jac then by 6 m2 r d.
    r = l1 + l2
    h = 1e-5
    tol = 2 * 6 * m2 * r * (3 * np.finfo(float).eps * r / h + h**2 * r / 6)  # 1e-11, twice the bound
    for q in rng.uniform(-np.pi, np.pi, size=(8, 2)):
        joint, tip, com = _positions_com(p, q)
        assert np.linalg.norm(joint[:2]) == pytest.approx(l1) and joint[2] == 0.0
        assert np.linalg.norm(tip - joint) == pytest.approx(2 * l2)
        assert np.dot(tip - joint, joint) == pytest.approx(0.0, abs=1e-12)  # swings in the plane normal to the arm
        jac = np.stack([(_positions_com(p, q + h * e)[2] - _positions_com(p, q - h * e)[2]) / (2 * h) for e in np.eye(2)], -1)
        drawn = np.diag([J1, J2]) + m2 * jac.T @ jac
        np.testing.assert_allclose(drawn, np.asarray(mass_matrix(p, q[1])), rtol=0, atol=tol)
        assert m2 * g * com[2] == pytest.approx(m2 * g * l2 * np.cos(q[1]), abs=1e-12)


def test_drawn_tip_at_known_poses(nominal):
    l1, l2 = float(nominal.l1), float(nominal.l2)
    poses = {(0.0, 0.0): (l1, 0.0, 2 * l2), (np.pi / 2, 0.0): (0.0, l1, 2 * l2),
             (0.0, np.pi / 2): (l1, 2 * l2, 0.0), (0.0, np.pi): (l1, 0.0, -2 * l2)}
    for (phi1, phi2), expected in poses.items():
        _, tip = arm_and_pendulum(nominal, [phi1, 0.0, phi2, 0.0])
        np.testing.assert_allclose(tip, expected, atol=1e-12)


def _synthetic(t_final=0.5, n=51, status=0, t_event=np.nan, trajectory=True):
    t = np.linspace(0.0, t_final, n)
    z = np.stack([0.8 * t, 0.8 + 0 * t, 0.6 * np.cos(4 * t), -2.4 * np.sin(4 * t)], -1)
    tr = Trajectory(t, z, np.zeros((n, 4)), np.sin(3 * t), np.cos(3 * t)) if trajectory else None
    return SimResult(np.array(status), np.array(t_event), np.zeros((2, 4)), np.array(0.0), np.array(0.0), np.array(0.0),
                     z[-1], tr)


def _frames(path):
    with Image.open(path) as im:
        frames = []
        for i in range(im.n_frames):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB"), dtype=np.int16))
        return im.n_frames, im.size, frames


def test_animate_writes_a_gif_with_one_frame_per_step_of_1_over_fps(tmp_path, nominal):
    results = {"moving": _synthetic(), "diverged": _synthetic(status=1, t_event=0.2)}
    path = animate(results, tmp_path / "a.gif", params=nominal, fps=10, dpi=30)
    n, size, frames = _frames(path)
    assert n == len(frame_times(0.5, 10)) == 6
    assert size[0] % 2 == 0 and size[1] % 2 == 0 and 100 < size[0] < 400
    assert all(np.abs(a - b).max() > 0 for a, b in zip(frames, frames[1:]))  # every frame moves
    # half the speed: twice the frames for the same run
    n_slow, _, _ = _frames(animate(results, tmp_path / "slow.gif", params=nominal, fps=10, dpi=20, speed=0.5))
    assert n_slow == 11


def test_animate_refuses_unrecorded_batched_and_unknown_outputs(tmp_path, nominal, monkeypatch):
    good = {"a": _synthetic()}
    cases = [
        ({"a": _synthetic(trajectory=False)}, tmp_path / "a.gif", {}, "save_every"),
        ({}, tmp_path / "a.gif", {}, "non-empty"),
        ({str(i): _synthetic() for i in range(MAX_PANELS + 1)}, tmp_path / "a.gif", {}, f"at most {MAX_PANELS}"),
        (good, tmp_path / "a.avi", {}, ".gif or .mp4"),
        (good, tmp_path / "a.gif", {"fps": 0}, "fps"),
        (good, tmp_path / "a.gif", {"dpi": 2}, "dpi"),
        (good, tmp_path / "a.gif", {"speed": -1.0}, "speed"),
    ]
    batch = _synthetic()
    batch = batch._replace(status=np.zeros(2, int), trajectory=Trajectory(*(np.stack([a, a]) for a in batch.trajectory)))
    cases.append(({"b": batch}, tmp_path / "a.gif", {}, "batch"))
    for results, path, kwargs, words in cases:
        with pytest.raises(ValueError, match=words.replace(".", r"\.")):
            animate(results, path, params=nominal, **kwargs)
    from matplotlib.animation import writers

    monkeypatch.setattr(writers, "is_available", lambda name: False)
    with pytest.raises(ValueError, match="ffmpeg"):
        animate(good, tmp_path / "a.mp4", params=nominal)
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_cli_animate_writes_the_frames_of_its_horizon(tmp_path):
    out = tmp_path / "lqr.gif"
    code = run_cli(["animate", "--out", str(out), "--controller", "lqr", "--ic", "0.2,0,0.1,0", "--t-final", "0.3",
                    "--fps", "10", "--dpi", "20", "--no-progress"])
    assert code == 0
    n, _, frames = _frames(out)
    assert n == 4
    assert np.abs(frames[0] - frames[-1]).max() > 0


BAD = [
    (["--fps", "0"], "--fps"), (["--fps", "x"], "--fps"), (["--dpi", "5"], "--dpi"), (["--ic", "1,2"], "--ic"),
    (["--ic", "IC3"], "--ic"), (["--controller", "pid"], "--controller"),
    (["--controller", "lqr", "lqr"], "--controller"), (["--controller", "lqr,pid"], "--controller"), (["--t-final", "-1"], "--t-final"), (["--speed", "0"], "--speed"),
    (["--out", "{dir}/a.avi"], "--out"), (["--out", "{dir}/a.mp4"], "--out"), (["--out", "{dir}"], "--out"),
    (["--t-final", "500", "--fps", "100"], "--t-final"), (["--delay"], "--delay"), (["--dt", "0.3"], "--dt"),
]


@pytest.mark.parametrize("extra, option", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_cli_animate_bad_input_is_one_line_naming_the_option(extra, option, tmp_path, capsys, monkeypatch):
    from matplotlib.animation import writers

    monkeypatch.setattr(writers, "is_available", lambda name: False)
    extra = [a.replace("{dir}", str(tmp_path)) for a in extra]
    code = run_cli(["animate", "--out", str(tmp_path / "a.gif"), "--t-final", "0.2", *extra])
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("furuta-jax animate: error: ") and option in err[0], err[0]
    assert not (tmp_path / "a.gif").exists()


def test_animate_writes_mp4_where_ffmpeg_exists(tmp_path, nominal):
    from matplotlib.animation import FFMpegWriter, writers

    if not writers.is_available("ffmpeg"):
        pytest.skip("ffmpeg not on PATH")
    import subprocess

    path = animate({"a": _synthetic()}, tmp_path / "a.mp4", params=nominal, fps=10, dpi=30)
    probe = subprocess.run([FFMpegWriter.bin_path(), "-i", str(path), "-f", "null", "-"], capture_output=True, text=True)
    assert probe.returncode == 0 and "h264" in probe.stderr
    import re

    assert int(re.findall(r"frame=\s*(\d+)", probe.stderr)[-1]) == 6


def test_status_criteria_are_the_swing_ups_for_a_swing_up_and_the_base_otherwise():
    from furuta_jax.controllers.swing_up import status_criteria, swing_up_criteria

    base = fj.StatusCriteria(rate_max=150.0)
    swing = fj.controllers.registry.make_controller("swing_up")
    assert status_criteria(swing, base) == swing_up_criteria(base)
    assert status_criteria(fj.controllers.registry.make_controller("lqr"), base) is base
    assert status_criteria(swing) == swing_up_criteria()


def test_cli_animate_labels_a_swing_up_run_as_evaluate_does(tmp_path, monkeypatch):
    # From hanging (phi2 = pi) under a torque limit: the default criteria would call it diverged at once.
    import json

    from furuta_jax.output import animation
    from furuta_jax.output.figure import TORQUE_LIMIT_LABEL

    scenes = []

    class Spy(animation._Scene):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            scenes.append(self)

    monkeypatch.setattr(animation, "_Scene", Spy)
    flags = ["--u-max", "0.5", "--t-final", "0.2"]
    assert run_cli(["animate", "--out", str(tmp_path / "a.gif"), "--controller", "swing_up", "--ic", "0,0,3.14159,0",
                    "--fps", "5", "--dpi", "20", *flags]) == 0
    (tmp_path / "g.json").write_text(json.dumps({"controller": "swing_up"}))
    (tmp_path / "c.json").write_text(json.dumps([{"ic": [0, 0, 3.14159, 0]}]))
    assert run_cli(["evaluate", "--gains", str(tmp_path / "g.json"), "--cases", str(tmp_path / "c.json"),
                    "--out", str(tmp_path / "e.json"), "--no-progress", *flags]) == 0
    record = json.loads((tmp_path / "e.json").read_text())["results"][0]
    assert record["status"] != "diverged"
    at = "" if record["t_event"] is None else f" at t = {record['t_event']:.3g} s"
    fig = scenes[0].fig
    assert fig.axes[0].get_title() == f"{fj.controllers.registry.controller_label('swing_up')}: {record['status']}{at}"
    texts = [t.get_text() for t in fig.texts]
    assert any("paper plant (varied), disturbances on, u_max 0.5 N m" in t for t in texts), texts
    u_ax = scenes[0].u_ax
    limits = [ln for ln in u_ax.lines if ln.get_linestyle() == "--" and list(ln.get_xdata()) == [0, 1]]
    assert sorted(float(ln.get_ydata()[0]) for ln in limits) == [-0.5, 0.5]
    assert TORQUE_LIMIT_LABEL in [t.get_text() for t in u_ax.get_legend().get_texts()]
