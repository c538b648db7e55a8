"""Figures: one save helper (png/svg/pdf, dpi honoured), one option pair on every plotting command,
one symbol style in every label, phase portraits from every step."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from PIL import Image

from furuta_jax.output import figure as _figure
from furuta_jax.output.figure import QUANTITIES, FigureOptions, label, save_figure, subplots

from cli_helpers import run_cli

SHARED_LABELS = {label(n) for n in QUANTITIES} | {label(n, suffix="(0)") for n in QUANTITIES} | {
    label(n, description=False) for n in QUANTITIES}


def _check_file(path, fmt):
    data = path.read_bytes()
    if fmt == "svg":
        root = ET.fromstring(data)
        assert root.tag.endswith("svg")
    elif fmt == "pdf":
        assert data.startswith(b"%PDF") and b"%%EOF" in data[-64:]
    else:
        assert data.startswith(b"\x89PNG")


@pytest.mark.parametrize("fmt", ["png", "svg", "pdf"])
def test_save_figure_writes_the_format_of_the_suffix(fmt, tmp_path):
    fig, ax = subplots(figsize=(4, 3))
    ax.plot([0, 1], [1, 0])
    ax.set_xlabel(label("phi1"))
    path = save_figure(fig, tmp_path / f"f.{fmt}", dpi=50)
    _check_file(path, fmt)


def test_png_dpi_is_honoured(tmp_path):
    fig, ax = subplots(figsize=(4, 3))
    ax.plot([0, 1], [1, 0])
    for dpi in (40, 75):
        with Image.open(save_figure(fig, tmp_path / f"d{dpi}.png", dpi=dpi)) as im:
            assert im.size == (4 * dpi, 3 * dpi)


def test_bad_figure_options_are_refused(tmp_path):
    fig, _ = subplots()
    with pytest.raises(ValueError, match=r"\.png"):
        save_figure(fig, tmp_path / "f.jpg")
    with pytest.raises(ValueError, match="format"):
        FigureOptions("eps")
    with pytest.raises(ValueError, match="dpi"):
        FigureOptions("png", 5)
    assert FigureOptions("pdf").path(tmp_path, "fig3") == tmp_path / "fig3.pdf"
    assert not list(tmp_path.iterdir())


def test_label_style():
    assert label("phi1") == r"arm angle $\varphi_1$ (rad)"
    assert label("phi2dot", description=False) == r"$\dot\varphi_2$ (rad/s)"
    assert label("sigma") == r"sliding variable $\sigma$"


def _capture(monkeypatch, *modules):
    figures = []
    real = _figure.save_figure

    def spy(fig, path, **kw):
        figures.append((path, fig))
        return real(fig, path, **kw)

    for module in modules:
        monkeypatch.setattr(module, "save_figure", spy)
    return figures


def _texts(fig):
    for ax in fig.axes:
        yield from (t for t in (ax.get_xlabel(), ax.get_ylabel(), ax.get_title()) if t)


_PLAIN_SYMBOL = re.compile(r"(^|[^\\a-z])(phi\d|phi\ddot|sigma)\b")  # "phi1" written as text, not $\varphi_1$


def _recorded(n, t_final=0.1):
    """A synthetic batched SimResult (IC-(1), IC-(2)) with n samples over t_final (no simulation)."""
    from furuta_jax.sim.result import SimResult, Trajectory

    t = np.linspace(0.0, t_final, n)
    z = np.stack([1.1 + t, np.ones_like(t), 0.5 * np.cos(20 * t), -10 * np.sin(20 * t)], -1)
    tr = Trajectory(*(np.stack([a, a]) for a in (t, z, np.zeros((n, 4)), np.sin(t), np.cos(t))))
    return SimResult(np.zeros(2, int), np.full(2, np.nan), np.zeros((2, 2, 4)), np.zeros(2), np.zeros(2), np.zeros(2),
                     z[None, -1].repeat(2, 0), tr)


def test_reproduce_figures_use_shared_labels_and_the_fine_phase_run(monkeypatch, tmp_path):
    from furuta_jax.reproduce import pipeline as rep
    from furuta_jax.reproduce import figures as figs

    figures = _capture(monkeypatch, _figure)
    opts = rep.ReproduceOptions(t_final=0.1, dt=1e-3, solver="lawson_rk4", sensitivity=False)
    coarse = {name: _recorded(11) for name in ("ndo_smc", "coupled_smc")}
    fine = {name: _recorded(101) for name in ("ndo_smc", "coupled_smc")}
    monkeypatch.setattr(figs, "phase_results", lambda o, names: {n: fine[n] for n in names})
    rows = [{"controller": c, "ic": ic, "status": "stabilized", "t_event": None} for c in coarse for ic in rep.IC_NAMES]
    written = figs.figures(tmp_path, opts, coarse, rows, FigureOptions("svg", 40))
    assert written == ["fig3_ic1.svg", "fig4_ic2.svg", "fig5_estimates.svg", "fig6_phase.svg"]
    for name in written:
        _check_file(tmp_path / name, "svg")
    for path, fig in figures:
        for ax in fig.axes:
            for text in (ax.get_xlabel(), ax.get_ylabel()):
                assert not text or text in SHARED_LABELS, (path.name, text)
        for text in _texts(fig):
            assert not _PLAIN_SYMBOL.search(text), (path.name, text)
    by_name = {p.name: f for p, f in figures}
    assert len(by_name["fig3_ic1.svg"].axes[0].lines[0].get_xdata()) == 11
    assert len(by_name["fig6_phase.svg"].axes[0].lines[0].get_xdata()) == 101  # the fine run, not the 0.01 s samples


def test_phase_run_records_every_step_up_to_the_sample_cap(monkeypatch):
    from furuta_jax.reproduce import pipeline as rep
    from furuta_jax.reproduce import figures as figs

    opts = rep.ReproduceOptions(t_final=0.1, dt=1e-3, solver="lawson_rk4")
    t = np.asarray(figs.phase_results(opts, ("lqr",))["lqr"].trajectory.t)
    assert t.shape == (2, 101)
    np.testing.assert_allclose(np.diff(t[0]), opts.dt, rtol=1e-9)
    assert figs.phase_stride(400_000) == 2 and figs.phase_stride(figs.PHASE_SAMPLES) == 1
    monkeypatch.setattr(figs, "PHASE_SAMPLES", 40)
    assert figs.phase_stride(100) == 3  # 34 samples


@pytest.fixture(scope="module")
def small_map():
    from furuta_jax.maps import MapSpec, compute_map

    return compute_map(MapSpec(controller="lqr", grid=3, t_final=0.1), "lqr", progress=False)


@pytest.mark.parametrize("fmt", ["svg", "pdf"])
def test_map_figures_in_vector_formats_with_shared_labels(fmt, small_map, tmp_path, monkeypatch):
    from furuta_jax.maps import plots

    figures = _capture(monkeypatch, plots)
    plots.plot_map(small_map, tmp_path / f"m.{fmt}", dpi=50)
    plots.plot_maps([small_map, small_map], tmp_path / f"all.{fmt}")
    _check_file(tmp_path / f"m.{fmt}", fmt)
    _check_file(tmp_path / f"all.{fmt}", fmt)
    ax = figures[0][1].axes[0]
    assert ax.get_xlabel() == label("phi1", suffix="(0)") and ax.get_ylabel() == label("phi2", suffix="(0)")


def test_cli_map_and_tune_take_format_and_dpi(tmp_path):
    out = tmp_path / "m"
    assert run_cli(["map", "--out", str(out), "--controller", "lqr", "--grid", "2", "--t-final", "0.1",
                    "--format", "pdf", "--no-progress"]) == 0
    _check_file(out / "lqr" / "map.pdf", "pdf")
    assert not (out / "lqr" / "map.png").exists()
    assert run_cli(["map", "--out", str(out), "--controller", "lqr", "--grid", "2", "--t-final", "0.1",
                    "--dpi", "30", "--no-progress"]) == 0
    with Image.open(out / "lqr" / "map.png") as im:
        assert im.size == (round(7.2 * 30), round(5.6 * 30))


@pytest.mark.parametrize("command", ["reproduce", "map", "tune"])
@pytest.mark.parametrize("extra, option", [(["--format", "eps"], "--format"), (["--dpi", "5"], "--dpi"),
                                           (["--dpi", "x"], "--dpi")])
def test_bad_format_or_dpi_is_one_line(command, extra, option, tmp_path, capsys):
    code = run_cli([command, "--out", str(tmp_path / "o"), *extra])
    err = capsys.readouterr().err.splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith(f"furuta-jax {command}: error: {option}"), err


def test_tune_loss_figure_in_pdf(tmp_path):
    from furuta_jax.tuning.report import plot_history

    history = [{"step": s, "loss": 10.0 / (s + 1), "failed": 0, "gains": {"p1": 1.0 + s, "c1": 2.0}} for s in range(4)]
    _check_file(plot_history(history, ["p1", "c1"], tmp_path / "loss.pdf"), "pdf")
    with Image.open(plot_history(history, ["p1", "c1"], tmp_path / "loss.png", dpi=20)) as im:
        assert im.size == (7 * 20, round(6.5 * 20))


# ----------------------------------------------------------------------------- the settings line


def _figure_texts(fig) -> list[str]:
    return [t.get_text() for t in fig.texts] + [ax.get_title() for ax in fig.axes]


def _limit_lines(ax):
    from furuta_jax.output.figure import TORQUE_LIMIT_LABEL

    legend = ax.get_legend()
    labelled = [ln for ln in ax.lines if ln.get_label() == TORQUE_LIMIT_LABEL]
    if labelled:
        assert legend is not None and TORQUE_LIMIT_LABEL in [t.get_text() for t in legend.get_texts()]
        assert all(ln.get_linestyle() == "--" for ln in labelled)
    return [ln for ln in ax.lines if ln.get_linestyle() == "--" and len(set(ln.get_ydata())) == 1 and ln.get_xdata()[0] == 0]


def test_run_subtitle_names_the_settings_that_are_on():
    from furuta_jax.output.figure import run_subtitle
    from furuta_jax.reproduce.runs import BUDGET
    from furuta_jax.rig import RigSettings

    assert run_subtitle() == "paper plant (varied), unlimited torque"
    line = run_subtitle(BUDGET, variations=False, disturbance=True)
    for part in ("paper plant (nominal)", "disturbances on", "u_max 2 N m", "Ts 1 ms", "4096 counts/rev",
                 "noise std 0.00153 rad"):
        assert part in line, (part, line)
    assert "unlimited" not in line
    only = run_subtitle(RigSettings(u_max=0.5))
    assert "u_max 0.5 N m" in only and not any(w in only for w in ("Ts", "counts", "noise"))
    sampled = run_subtitle(RigSettings(ts=0.002, encoder_counts=1024))
    assert "unlimited torque" in sampled and "Ts 2 ms" in sampled and "1024 counts/rev" in sampled and "noise" not in sampled
    preset = run_subtitle(RigSettings(preset="qube_servo2").with_preset(), variations="scaled per case")
    assert preset.startswith("preset qube_servo2 plant (scaled per case)") and "unlimited" not in preset  # its motor limits


def test_budget_figures_name_the_budget_rig_and_draw_its_torque_limit(monkeypatch, tmp_path):
    from furuta_jax.reproduce import pipeline as rep
    from furuta_jax.reproduce import figures as figs
    from furuta_jax.output.figure import run_subtitle
    from furuta_jax.reproduce.runs import BUDGET

    figures = _capture(monkeypatch, _figure)
    opts = rep.ReproduceOptions(t_final=0.1, dt=1e-3, solver="lawson_rk4", sensitivity=False)
    results = {name: _recorded(11) for name in ("ndo_smc", "coupled_smc")}
    rows = [{"controller": c, "ic": ic, "status": "stabilized", "t_event": None} for c in results for ic in rep.IC_NAMES]
    figs.budget_figures(tmp_path, opts, results, rows, FigureOptions("png", 20))
    line = run_subtitle(BUDGET, variations=True, disturbance=True)
    assert len(figures) == 4
    for path, fig in figures:
        assert any(line in text for text in _figure_texts(fig)), (path.name, _figure_texts(fig))
    fig3 = figures[0][1]
    assert fig3.axes[2].get_ylabel() == label("u")
    limits = _limit_lines(fig3.axes[2])
    assert sorted(float(ln.get_ydata()[0]) for ln in limits) == [-BUDGET.u_max, BUDGET.u_max]


def test_reproduce_figures_without_a_limit_say_unlimited_torque(monkeypatch, tmp_path):
    from furuta_jax.reproduce import pipeline as rep
    from furuta_jax.reproduce import figures as figs

    figures = _capture(monkeypatch, _figure)
    opts = rep.ReproduceOptions(t_final=0.1, dt=1e-3, solver="lawson_rk4", sensitivity=False, variations=False)
    results = {name: _recorded(11) for name in ("ndo_smc", "coupled_smc")}
    rows = [{"controller": c, "ic": ic, "status": "stabilized", "t_event": None} for c in results for ic in rep.IC_NAMES]
    figs.figures(tmp_path, opts, results, rows, FigureOptions("png", 20), phase=results)
    title = figures[0][1].texts[0].get_text()
    assert "paper plant (nominal), disturbances on, unlimited torque" in title and "Ts" not in title
    assert _limit_lines(figures[0][1].axes[2]) == []


@pytest.fixture(scope="module")
def budget_map():
    from furuta_jax.maps import MapSpec, compute_map
    from furuta_jax.rig import RigSettings

    rig = RigSettings(u_max=0.5, ts=0.01, encoder_counts=1024, noise_std=1e-3, noise_seed=3)
    return compute_map(MapSpec(controller="lqr", grid=3, t_final=0.1, rig=rig).validate(), "lqr", progress=False)


def test_map_figures_name_the_rig_and_keep_the_legend_outside(budget_map, small_map, tmp_path, monkeypatch):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from furuta_jax.output.figure import run_subtitle
    from furuta_jax.maps import plots

    figures = _capture(monkeypatch, plots)
    plots.plot_map(budget_map, tmp_path / "m.png", dpi=30)
    plots.plot_maps([budget_map, budget_map], tmp_path / "all.png", dpi=30)
    plots.plot_map(small_map, tmp_path / "plain.png", dpi=30)
    line = run_subtitle(budget_map.spec.rig, variations=True, disturbance=True)
    for part in ("u_max 0.5 N m", "Ts 10 ms", "1024 counts/rev", "noise std 0.001 rad"):
        assert part in line
    for _, fig in figures[:2]:
        assert any(line in text for text in _figure_texts(fig))
    assert "unlimited torque" in figures[2][1].texts[0].get_text()
    fig = figures[0][1]
    FigureCanvasAgg(fig).draw()
    ax = fig.axes[0]
    legend = ax.get_legend()
    assert legend is not None
    assert legend.get_window_extent().x0 >= ax.get_window_extent().x1  # right of the map, not on it


def test_tune_loss_figure_names_the_rig(tmp_path, monkeypatch):
    import dataclasses

    from furuta_jax.tuning import TuneConfig
    from furuta_jax.tuning import report
    from furuta_jax.rig import RigSettings

    figures = _capture(monkeypatch, report)
    cfg = dataclasses.replace(TuneConfig(), rig=RigSettings(u_max=1.5, ts=2e-3, encoder_counts=2048, noise_std=2e-3))
    line = report.tuning_subtitle(cfg)
    assert line.startswith("paper plant (scaled per case), u_max 1.5 N m, Ts 2 ms, 2048 counts/rev, noise std 0.002 rad")
    history = [{"step": s, "loss": 10.0 / (s + 1), "failed": 0, "gains": {"p1": 1.0 + s}} for s in range(3)]
    report.plot_history(history, ["p1"], tmp_path / "loss.png", dpi=20, subtitle=line)
    assert any(line in text for text in _figure_texts(figures[0][1]))
