"""``burden charge``, the charge presenters and the charge figure, as a process engineer uses them."""

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import cbook
from matplotlib.text import Text
from typer.testing import CliRunner

from burden.model import BurdenChain, Scene
from burden.model.charging import ChargingMatrix
from burden.model.descent import flat_bed
from burden.model.errors import InvalidInput
from burden.service import plots, present
from burden.service.cli import app
from tests.paper import CONFIG, furnace_file
from tests.service.figure_checks import drawn, overlaps, tick_labels

runner = CliRunner()
PNG = b"\x89PNG\r\n\x1a\n"


def run(*args):
    return runner.invoke(app, list(args))


def test_charge_json_carries_the_profile_ratio_and_layers():
    out = run("charge", "--stock-line", "3.0", "--cells", "60", "--json")
    assert out.exit_code == 0, out.output
    data = json.loads(out.output)
    ratio = data["ratio_profile"]
    for key in ("r_m", "r_over_R", "ore_fraction", "ore_to_coke", "ore_thickness_m", "coke_thickness_m"):
        assert len(ratio[key]) == 61
    assert ratio["min_coke_thickness_m"] == 0.01
    assert all(f is None or 0 <= f <= 1 for f in ratio["ore_fraction"])
    batches = data["profile"]["batches"]
    assert [b["material"] for b in batches] == ["coke", "ore"]
    assert [sum(r["rings"] for r in b["rings"]) for b in batches] == [16, 14]
    assert [len(b["rings"]) for b in batches] == [6, 5]  # one nested heap per gear
    assert batches[1]["laid_volume_m3"] == pytest.approx(20.0, rel=1e-6)
    assert [layer["kind"] for layer in data["layers"]["layers"]][-2:] == ["coke", "ore"]
    stages = [s["name"] for s in data["diagnostics"]["stages"]]
    assert stages == ["correction", "charge", "trajectories", "ratio", "layers"]


def test_charge_table_prints_profile_ratio_layers_and_stages():
    out = run("charge", "--stock-line", "4.0", "--ore", "42,40,38,35,31/3,3,3,3,2", "--ore-mass", "30000")
    assert out.exit_code == 0, out.output
    for text in ("burden profile", "radial ore/coke ratio", "layers kept", "stages", "30,000 kg", "warm-up"):
        assert text in out.output
    assert "charge " in out.output and "ms" in out.output


def test_charge_plot_writes_a_png(tmp_path):
    target = tmp_path / "charge.png"
    out = run("charge", "--stock-line", "3.0", "--plot", str(target))
    assert out.exit_code == 0, out.output
    data = target.read_bytes()
    assert data.startswith(PNG) and len(data) > 20_000


def test_charge_errors_exit_with_status_2_and_name_the_field():
    out = run("charge", "--stock-line", "99")
    assert out.exit_code == 2 and out.output.startswith("error: --stock-line: ")
    out = run("charge", "--stock-line", "2.0", "--cells", "2")
    assert out.exit_code == 2 and out.output.startswith("error: --cells: ")


@pytest.mark.parametrize(("args", "words"), [
    (["--ore-mass", "nan"], "error: --ore-mass: must be a positive finite mass, got nan"),  # was batches[1].mass
    (["--coke-mass", "-8800"], "error: --coke-mass: must be a positive finite mass, got -8800.0"),
    (["--coke-mass", "8.8"], "error: --coke-mass: 8.8 kg of coke lies outside"),
    (["--coke-mass", "8.8"], "; did you mean t? The mass is in kg: 8.8 t is 8,800 kg"),
    (["--ore-mass", "36e6"], ("36,000,000 kg of ore lies outside 0.25-4 times the furnace file's nominal 36,000 kg "
                             "batch (9,000-144,000 kg); did you mean g? The mass is in kg: 36,000,000 g is 36,000 kg")),
    (["--ore-mass", "1e20"], ("1e+20 kg of ore lies outside 0.25-4 times the furnace file's nominal 36,000 kg batch "
                             "(9,000-144,000 kg); the mass is in kg")),
])
def test_a_batch_mass_option_is_named_by_the_option(args, words):
    out = run("charge", "--stock-line", "3", *args)
    assert out.exit_code == 2 and words in out.output, out.output


def sinter_furnace(tmp_path) -> Path:
    """The default furnace charging sinter where it charges ore: ore has no nominal batch there."""
    return furnace_file(tmp_path / "sinter.toml", ('sequence = ["coke", "ore"]', 'sequence = ["coke", "sinter"]'),
                        ("{ ore = 36000.0,", "{ sinter = 36000.0,"), ("\nore = [", "\nsinter = ["))


def burden_charge(*args) -> subprocess.CompletedProcess:
    return subprocess.run([str(Path(sys.executable).with_name("burden")), "charge", *map(str, args)],
                          capture_output=True, text=True, timeout=120, check=False)


def test_a_batch_mass_of_a_material_the_matrix_does_not_charge_is_refused(tmp_path):
    """Was ignored: --ore-mass on a furnace charging sinter changed nothing."""
    furnace = sinter_furnace(tmp_path)
    out = run("charge", "--stock-line", "3", "--furnace", str(furnace), "--ore-mass", "20000")
    assert out.exit_code == 2 and "error: --ore-mass: this matrix charges no ore, only coke, sinter" in out.output
    out = run("charge", "--stock-line", "3", "--furnace", str(furnace), "--ore", "40/3")
    assert out.exit_code == 2 and "error: --ore-mass: give the mass [kg] of the ore batch" in out.output
    out = run("charge", "--stock-line", "3", "--furnace", str(furnace), "--ore", "40/3", "--ore-mass", "20000")
    assert out.exit_code == 0 and "ore: 20,000 kg" in out.output


@pytest.mark.parametrize("mass", ["nan", "inf", "-20000", "0"])
def test_a_mass_for_a_material_of_no_nominal_batch_is_refused_naming_the_option(tmp_path, mass):
    """Was 'error: batches[2].mass: ...': the model's name of the batch, which no option has."""
    furnace = sinter_furnace(tmp_path)
    done = burden_charge("--stock-line", "3", "--furnace", furnace, "--ore", "40/3", "--ore-mass", mass)
    assert (done.returncode, done.stdout) == (2, ""), done.stderr
    assert done.stderr == f"error: --ore-mass: must be a positive finite mass, got {float(mass)!r}\n"


def test_a_mass_that_does_not_fit_is_said_in_a_line_not_in_hundreds_of_digits(tmp_path):
    """The heap's height and the mass were printed in full: 300 digits each for 1e300 kg."""
    done = burden_charge("--stock-line", "3", "--furnace", sinter_furnace(tmp_path), "--ore", "40/3",
                         "--ore-mass", "1e300")
    assert (done.returncode, done.stdout) == (2, ""), done.stderr
    assert done.stderr.count("\n") == 1 and len(done.stderr) < 300, done.stderr
    assert "would reach z = -1.9649e+295 m" in done.stderr and "1e+300 kg of ore does not fit" in done.stderr


def test_the_console_script_charges():
    burden = Path(sys.executable).with_name("burden")
    done = subprocess.run([str(burden), "charge", "--stock-line", "2.0", "--cells", "30", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["ratio_profile"]["ore_fraction"]


def one_dump(material, bed, effects=None, stock_line=2.0):
    chain = BurdenChain(CONFIG, Scene.build("improved", effects, ("angles", "profile", "ratio_profile", "layers")))
    matrix = ChargingMatrix({material: CONFIG.matrix.gears[material]}, (material,))
    return chain.run(stock_line, matrix=matrix, batches=[(material, CONFIG.batch_mass[material])], bed=bed)


def stream_labels(figure):
    """The labels of the streams: annotations of the profile axes, by their text."""
    return {a.get_text(): a for a in figure.axes[0].texts}


def test_the_figure_works_for_single_dumps():
    coke = one_dump("coke", flat_bed(CONFIG.furnace, 2.0, 60))
    ore = one_dump("ore", coke.bed)
    for result in (coke, ore):
        figure = plots.charge_figure(result, CONFIG)
        profile_axes = figure.axes[0]
        assert len(profile_axes.patches) == len(result.bed.kinds)
        assert len(profile_axes.lines) > 5  # wall, surface, stock lines and the trajectories
        assert plots.png_bytes(figure).startswith(PNG)
    assert figure.axes[1].get_lines()[0].get_ydata() == pytest.approx(ore.ratio_profile.ore_fraction,
                                                                       nan_ok=True)


def test_each_stream_is_labelled_with_its_gear_and_angles_and_ends_on_the_flat_stock_line():
    ore = one_dump("ore", one_dump("coke", flat_bed(CONFIG.furnace, 2.0, 60)).bed)
    figure = plots.charge_figure(ore, CONFIG)
    labels = stream_labels(figure)
    assert sorted(labels) == sorted(f"{g.gear}: {math.degrees(g.chute_angle):g}°→{math.degrees(g.corrected_angle):.2f}°"
                                    for g in ore.angles)
    assert [label.xy[1] for label in labels.values()] == pytest.approx([2.0] * len(ore.angles), abs=1e-12)
    assert sorted(label.xy[0] for label in labels.values()) == pytest.approx(
        sorted(g.falling_point for g in ore.angles), abs=1e-9)
    nominal = [line for line in figure.axes[0].get_lines() if line.get_linestyle() == "--" and line.get_alpha()]
    assert len(nominal) == len(ore.angles)  # every gear was moved: 2 m is not the reference
    assert not overlaps(list(labels.values()), drawn(figure))


def test_with_surface_landing_each_stream_ends_inside_the_layer_it_laid():
    bed = one_dump("coke", flat_bed(CONFIG.furnace, 2.0, 60), {"landing": "surface"}).bed
    ore = one_dump("ore", bed, {"landing": "surface"})
    labels = stream_labels(plots.charge_figure(ore, CONFIG)).values()
    base, top = ore.layers.depth[-2], ore.layers.depth[-1]  # the surface the ore was laid on, and after
    for r, z in (label.xy for label in labels):
        radius = ore.layers.radius[-1]
        assert np.interp(r, radius, top) - 1e-6 <= z <= np.interp(r, radius, base) + 1e-6
    assert max(z for _, z in (label.xy for label in labels)) < 2.0 - 0.05  # not drawn down to the stock line


def test_the_title_names_the_stock_line_and_the_effects_and_the_layers_have_a_legend():
    bed = flat_bed(CONFIG.furnace, 2.5, 60)
    for material in ("coke", "ore", "coke"):
        bed = one_dump(material, bed, stock_line=2.5).bed
    result = one_dump("ore", bed, {"coriolis": True}, 2.5)
    figure = plots.charge_figure(result, CONFIG)
    title = figure.get_suptitle()
    assert "stock line 2.5 m, reference 1.4 m" in title and "improved model" in title
    assert "Coriolis side-wall friction" in title and "landing on the flat stock line" in title
    legend = [t.get_text() for t in figure.axes[0].get_legend().get_texts()]
    assert legend[:2] == ["ore layers, newest to oldest", "coke layers, newest to oldest"]
    newest_ore, _, older_ore, _ = figure.axes[0].patches  # drawn newest first
    assert sum(older_ore.get_facecolor()[:3]) > sum(newest_ore.get_facecolor()[:3])  # older is paler


def test_the_ratio_legend_lies_below_its_panel_where_no_curve_runs():
    result = one_dump("ore", one_dump("coke", flat_bed(CONFIG.furnace, 3.0, 60), stock_line=3.0).bed, stock_line=3.0)
    figure = plots.charge_figure(result, CONFIG)
    figure.draw_without_rendering()  # lays the figure out (constrained layout), as saving it does
    panel = next(ax for ax in figure.axes if ax.get_legend() is not None and "ore fraction" in ax.get_ylabel())
    legend = panel.get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["ore fraction t_o/(t_o+t_c)", "ore/coke t_o/t_c"]
    assert legend.get_window_extent().y1 < panel.get_window_extent().y0  # was upper left, over the curves


def test_no_tick_reads_minus_zero():
    for line in (1.6, 2.0, 2.6, 3.0):
        result = one_dump("ore", one_dump("coke", flat_bed(CONFIG.furnace, line, 60), stock_line=line).bed,
                          stock_line=line)
        figure = plots.charge_figure(result, CONFIG)
        drawn(figure)
        assert not [t for t in tick_labels(figure) if t.lstrip("\u2212-") in ("0", "0.0", "0.00") and t[0] in "\u2212-"]
        assert figure.axes[2].get_ylim()[0] == 0.0  # the ore/coke axis starts at zero


def test_the_correction_figure_draws_nominal_and_corrected_streams_of_every_gear():
    chain = BurdenChain(CONFIG, Scene.build("improved", {}, ("angles",)))
    result = chain.run(4.0)
    figure = plots.correction_figure(result, CONFIG)
    coke, ore = figure.axes
    assert [coke.get_title(), ore.get_title()] == ["coke", "ore"]
    for ax, material in ((coke, "coke"), (ore, "ore")):
        gears = [g for g in result.angles if g.material == material]
        assert len([line for line in ax.get_lines()
                    if line.get_linestyle() == "--" and np.size(line.get_xdata()) > 2]) == len(gears)
        assert sorted(t.get_text() for t in ax.texts) == sorted(
            f"{g.gear}: {math.degrees(g.chute_angle):g}°→{math.degrees(g.corrected_angle):.2f}°" for g in gears)
        assert not overlaps(ax.texts, drawn(figure))
    assert "at a 4 m stock line (reference 1.4 m)" in figure.get_suptitle()


@pytest.mark.parametrize("stock_line", [0.3, 4.0])
def test_the_correction_figures_labels_hang_below_both_stock_lines_inside_the_axes(stock_line):
    result = BurdenChain(CONFIG, Scene.build("improved", {}, ("angles",))).run(stock_line)
    figure = plots.correction_figure(result, CONFIG)
    renderer = drawn(figure)
    for ax in figure.axes:
        line = ax.transData.transform((0.0, max(stock_line, result.reference_stock_line)))[1]
        boxes = [Text.get_window_extent(t, renderer) for t in ax.texts]  # the text, not its arrow
        assert boxes and all(box.y1 < line for box in boxes)  # under the deeper line: clear of L and L' (y is up)
        assert all(box.y0 >= ax.bbox.y0 for box in boxes)  # and not cut by the axes' bottom


@pytest.mark.parametrize("stock_line", [1.4, 6.0])
def test_the_charge_figures_stream_labels_stay_inside_the_axes(stock_line):
    chain = BurdenChain(CONFIG, Scene.build("improved", {}, ("angles", "profile", "ratio_profile", "layers")))
    figure = plots.charge_figure(chain.run(stock_line), CONFIG)
    renderer, profile_axes = drawn(figure), figure.axes[0]
    assert all(Text.get_window_extent(t, renderer).y0 >= profile_axes.bbox.y0 for t in profile_axes.texts)


@pytest.mark.parametrize("name", [r"BF $\frac{1}$ 5", "BF $5 and $6"])
def test_a_furnace_name_with_dollars_is_drawn_as_typed(name):
    """The first failed every plot with a traceback (ParseSyntaxException: Expected \\frac{num}{den});
    the second was drawn as mathtext, "5 and " in italics."""
    config = dataclasses.replace(CONFIG, name=name)
    chain = BurdenChain(config, Scene.build("improved", {}, ("angles", "profile", "ratio_profile", "layers")))
    result = chain.run(3.0)
    for figure in (plots.charge_figure(result, config), plots.correction_figure(result, config),
                   plots.correction_table_figure(chain.correction_table([2.0, 3.0]), config, chain.scene)):
        drawn(figure)
        title = figure.get_suptitle()
        assert not cbook.is_math_text(title) and title.replace(r"\$", "$").startswith(f"{name}: ")


def test_the_figure_needs_the_charge_profile():
    chain = BurdenChain(CONFIG, Scene.build("improved", {}, ("angles", "layers")))
    with pytest.raises(InvalidInput, match="profile"):
        plots.charge_figure(chain.run(2.0), CONFIG)


def test_presenters_are_json_safe_with_nulls_where_undefined():
    result = one_dump("ore", one_dump("coke", flat_bed(CONFIG.furnace, 2.0, 60)).bed)
    r = result.ratio_profile
    bare = type(r)(**{**vars(r), "coke_thickness": np.where(np.arange(r.radius.size) < 3, 0.0, r.coke_thickness),
                      "ore_to_coke": np.where(np.arange(r.radius.size) < 3, np.nan, r.ore_to_coke)})
    text = json.dumps({"ratio": present.ratio_profile(bare).model_dump(mode="json"),
                       "layers": present.layers(result.layers).model_dump(mode="json")}, allow_nan=False)
    data = json.loads(text)
    assert data["ratio"]["ore_to_coke"][:3] == [None, None, None]
    assert data["layers"]["layers"][-1]["material"] == "ore"
    assert len(data["layers"]["boundaries"]) == 3


def test_the_help_gives_the_numerics_defaults_and_ranges():
    from burden.model.scene import Numerics

    shown = " ".join(run("charge", "--help").output.split())
    assert f"4 to 4096 [default: {Numerics().grid_cells}]" in shown
    assert f"0 to 20 [default: {Numerics().warmup_charges}]" in shown
    for refused in (("--cells", "3"), ("--cells", "4097"), ("--warmup", "21")):
        assert run("charge", "--stock-line", "3", *refused).exit_code == 2
