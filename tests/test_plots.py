"""Every figure function of femchute.plots writes its PNG, from a tiny chute run."""
import math
from pathlib import Path

import numpy as np
import pytest

from femchute import plots
from femchute.cases import load_case
from femchute.cli import main
from femchute.run import run_case

ROOT = Path(__file__).resolve().parents[1]
TINY = ["mesh.nx=20", "mesh.nz=6", "time.end=0.25", "output.every=0.05"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny Coulomb and a tiny no-slip chute (~1 s each); flow reaches x = 0.1 and 0.3."""
    base = tmp_path_factory.mktemp("plotruns")
    out = []
    for name in ("coulomb-d25-coarse", "no-slip-coarse"):
        case = load_case(ROOT / "cases" / "paper" / f"{name}.toml", TINY)
        run_case(case, base / name)
        out.append(base / name)
    return out


def _check_png(path):
    path = Path(path)
    assert path.exists() and path.stat().st_size > 2000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name", ["fig5"])
def test_time_series_figure(runs, tmp_path, name):
    _check_png(getattr(plots, name)(runs, tmp_path / f"{name}.png"))


@pytest.mark.parametrize("name", ["fig6", "fig7", "fig8", "fig9", "fig11", "fig12", "fig13",
                                  "fig14", "fig15", "fig16"])
def test_profile_and_field_figures(runs, tmp_path, name):
    _check_png(getattr(plots, name)(runs, tmp_path / f"{name}.png"))
    # at an earlier time too (t/T = 0.5)
    _check_png(getattr(plots, name)(runs, tmp_path / f"{name}-early.png", 0.5))


def test_snapshots(runs, tmp_path):
    for r in runs:
        run = plots.Run(r)
        n = plots.snapshot_figure_number(run)
        assert n == (22 if run.law == "coulomb" else 20)
        _check_png(plots.snapshots(run, tmp_path / f"fig{n}.png", times=(0.2, 0.5, 0.75)))


def test_run_scales_and_labels(runs):
    r = plots.Run(runs[0])
    assert r.label == "Coulomb δ = 25°"
    assert math.isclose(r.U, math.sqrt(9.81)) and math.isclose(r.T, math.sqrt(1 / 9.81))
    assert math.isclose(r.P, 9.81 * 0.15)
    t, X, Z, F, fluid = r.field()
    assert X.shape == (21, 7) and fluid.shape == (20, 6) and fluid.any()
    fr = plots.froude_unity(r)
    assert set(fr) == {"t_hat", "bed", "surface", "depth_mean"}


def test_parameter_study_figures(tmp_path):
    rows = [{"basal.friction_angle_deg": d, "status": "finished",
             "h_channel_mean_hat": 0.19 * math.tan(math.radians(d)) ** 1.3 + 0.38,
             "gamma_mean_hat": 0.01 * d} for d in (10, 15, 20, 25, 30, 35, 40)]
    fit = plots.fig10({"Coulomb": rows}, tmp_path / "fig10.png")
    _check_png(tmp_path / "fig10.png")
    assert fit["a"] == pytest.approx(0.19, rel=1e-4)
    assert fit["b"] == pytest.approx(0.38, rel=1e-4)
    assert fit["n"] == pytest.approx(1.3, rel=1e-4)
    rows2 = [{"material.viscosity": v, "status": "finished", "gamma_mean_hat": 1 / v,
              "h_channel_mean_hat": v} for v in (0.005, 0.01, 0.02)]
    plots.parameter_study({"Coulomb δ = 25°": rows2, "no-slip": rows2}, "material.viscosity",
                          tmp_path / "fig18.png", title="test")
    _check_png(tmp_path / "fig18.png")


def test_plot_command(runs, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", *map(str, runs), "--out", str(out), "--time", "0.7",
                 "--snapshot-times", "0.3,0.6"]) == 0
    names = {p.name for p in out.glob("*.png")}
    for stem in plots.FIGURES:
        assert f"{stem}.png" in names
    assert "fig22_snapshots_coulomb-d25-coarse.png" in names
    assert "fig20_snapshots_no-slip-coarse.png" in names
    assert main(["plot", str(tmp_path / "nowhere")]) == 2


def test_plot_without_fields_skips_field_figures(tmp_path, capsys):
    case = load_case(ROOT / "cases" / "paper" / "free-slip-coarse.toml",
                     TINY + ["output.fields=false"])
    run_case(case, tmp_path / "run")
    written = plots.plot_all([tmp_path / "run"], tmp_path / "figs")
    names = {p.name for p in written}
    assert "fig08_mean_velocity.png" in names and "fig11_pressure.png" not in names
    assert "skipped fig11_pressure" in capsys.readouterr().out
    gif = tmp_path / "anim.gif"
    assert main(["plot", "--animate", str(tmp_path / "run"), "--out", str(gif)]) == 2
    err = capsys.readouterr().err.strip()
    assert "no fields to animate" in err and len(err.splitlines()) == 1
    assert not gif.exists()


# ------------------------------------------------------- surface and animation
def _surface_lines(ax):
    return [ln for ln in ax.get_lines() if ln.get_gid() == "surface"]


def test_snapshot_draws_the_surface_of_profiles(runs, tmp_path, monkeypatch):
    """Each snapshot panel draws z = h(x) of profiles.csv at its time: the column centres'
    depths, extended flat to x = 0 and x = L (hat scaling x/L, z/H)."""
    figs = []
    monkeypatch.setattr(plots, "_save", lambda fig, out, runs=(): figs.append(fig) or Path(out))
    run = plots.Run(runs[0])
    times = (0.2, 0.5, 0.75)
    plots.snapshots(run, tmp_path / "snap.png", times=times)
    axes = [ax for ax in figs[0].axes if ax.get_visible() and ax.get_title(loc="left")]
    assert len(axes) == len(times)
    for ax, th in zip(axes, times):
        t = run.field(th)[0]
        p = run.rows_at("profiles", t)
        (line,) = _surface_lines(ax)
        x, z = line.get_xdata() * run.L, line.get_ydata() * run.H
        assert x[0] == 0 and x[-1] == pytest.approx(run.L)
        assert x[1:-1] == pytest.approx(p["x"], abs=1e-12)
        assert z[1:-1] == pytest.approx(p["h"], abs=1e-12)
        assert z[0] == z[1] and z[-1] == z[-2]
        assert p["h"].max() > 0
    plots._mpl().close(figs[0])


def test_field_masked_above_the_surface(runs):
    """A field figure draws the sub-cells that reach below h(x) (clipped at the line), so
    every point below the surface is coloured and no whole-cell staircase is drawn."""
    run = plots.Run(runs[0])
    t, X, Z, F, fluid = run.field()
    Xs, Zs, C = plots.below_surface(run, t, X, Z, F["u"])
    assert C.shape == (4 * fluid.shape[0], 4 * fluid.shape[1])
    he = np.interp(Xs[:, 0], *plots.surface_line(run, t))
    top = np.maximum(he[:-1], he[1:])[:, None]
    bottom = Zs[:-1, :-1]
    shown = ~np.ma.getmaskarray(C)
    assert shown.any() and not shown.all()
    assert np.array_equal(shown, bottom < top)
    centre = 0.5 * (Zs[:-1, :-1] + Zs[:-1, 1:])
    hc = np.interp(0.5 * (Xs[1:, 0] + Xs[:-1, 0]), *plots.surface_line(run, t))
    assert np.all(shown[centre < hc[:, None]])


def test_animate_writes_one_frame_per_field_output(runs, tmp_path, capsys):
    from PIL import Image
    run = plots.Run(runs[0])
    gif = tmp_path / "anim" / "flow.gif"
    assert main(["plot", "--animate", str(runs[0]), "--out", str(gif), "--fps", "5"]) == 0
    assert gif.read_bytes()[:6] == b"GIF89a"
    with Image.open(gif) as im:
        assert im.n_frames == len(run.field_times) == run.field_count == 6
        assert im.size[0] > 400 and im.size[1] > 150
    assert f"wrote {gif} (6 frames)" in capsys.readouterr().out
    # a directory: one animation_<RUN_DIR>.gif per run
    assert main(["plot", "--animate", *map(str, runs), "--out", str(tmp_path / "d")]) == 0
    for r in runs:
        assert (tmp_path / "d" / f"animation_{Path(r).name}.gif").is_file()
    # several runs into one file: refused
    assert main(["plot", "--animate", *map(str, runs), "--out", str(gif)]) == 2
    assert "give a directory" in capsys.readouterr().err


def test_animate_velocity_vector_field(runs, tmp_path, monkeypatch):
    """Runs writing the point field 'velocity' (3 components) instead of u, w animate too."""
    run = plots.Run(runs[0])
    steps = list(run.field_steps())
    real = plots._Grid.step

    def vector_only(self, r, t, pd, cd):
        pd = dict(pd)
        if "u" in pd:
            u, w = pd.pop("u"), pd.pop("w")
            pd["velocity"] = np.column_stack([u, w, np.zeros_like(u)])
        cd = {"fluid_fraction": cd["fluid_fraction" if "fluid_fraction" in cd else "fluid"]}
        return real(self, r, t, pd, cd)
    monkeypatch.setattr(plots._Grid, "step", vector_only)
    got = list(plots.Run(runs[0]).field_steps())
    assert len(got) == len(steps)
    for a, b in zip(got, steps):
        assert np.array_equal(a[3]["u"], b[3]["u"]) and np.array_equal(a[3]["w"], b[3]["w"])
        assert np.array_equal(a[4], b[4])
    out = plots.animate(runs[0], tmp_path / "v.gif", fps=4)
    from PIL import Image
    with Image.open(out) as im:
        assert im.n_frames == len(steps)


def test_a_figure_names_the_scheme_and_mesh_that_made_it():
    """The footnote of a run figure says which surface, Coulomb model, pair and mesh made
    it, and calls the staircase with the paper's law the paper's method."""
    from types import SimpleNamespace

    from femchute.cases import load_case
    from femchute.plots import scheme_note
    root = Path(__file__).resolve().parents[1] / "cases" / "paper"
    default = SimpleNamespace(case=load_case(root / "coulomb-d25.toml"))
    method = SimpleNamespace(case=load_case(root / "method" / "coulomb-d25.toml"))
    assert scheme_note([default]) == "cut cells, stick bed, taylor-hood-q2q1, 100 × 25"
    assert scheme_note([method, method]) == ("paper's method: whole cells (MAC staircase), "
                                             "paper's law (12), taylor-hood-q2q1, 100 × 25")
