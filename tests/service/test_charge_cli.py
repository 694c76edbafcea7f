"""``burden charge``, the charge presenters and the charge figure, as a process engineer uses them."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from burden.model import BurdenChain, Scene
from burden.model.charging import ChargingMatrix
from burden.model.descent import flat_bed
from burden.service import plots, present
from burden.service.cli import app
from tests.paper import CONFIG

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
    assert out.exit_code == 2 and "stock_line" in out.output
    out = run("charge", "--stock-line", "2.0", "--cells", "2")
    assert out.exit_code == 2 and "grid_cells" in out.output


def test_the_console_script_charges():
    burden = Path(sys.executable).with_name("burden")
    done = subprocess.run([str(burden), "charge", "--stock-line", "2.0", "--cells", "30", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["ratio_profile"]["ore_fraction"]


def one_dump(material, bed):
    chain = BurdenChain(CONFIG, Scene.build("improved", {}, ("angles", "ratio_profile", "layers")))
    matrix = ChargingMatrix({material: CONFIG.matrix.gears[material]}, (material,))
    return chain.run(2.0, matrix=matrix, batches=[(material, CONFIG.batch_mass[material])], bed=bed)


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
