"""Acceptance: the paper's Table 7 and Tables 3-5 (docs/model.md, "Acceptance data", which says why
each tolerance is what it is)."""

import numpy as np
import pytest

from burden.model import BurdenChain, Scene, default_furnace

ANGLES = np.radians([20, 25, 30, 35, 40, 45])
IMPROVED = [0.82, 1.22, 1.62, 2.02, 2.39, 2.75]
ORIGINAL = [0.84, 1.26, 1.70, 2.15, 2.61, 3.07]
DEM = [0.82, 1.22, 1.61, 2.03, 2.42, 2.74]


def falling_points(preset):
    """Eq. 3's free falling points on the flat 2 m stock line: Table 7 ignores the wall (the
    original model's 45 deg stream, 3.07 m out, meets the stack wall 3.04 m from the axis there)."""
    chain = BurdenChain(default_furnace(), Scene.build(preset, outputs=("trajectories",)))
    return chain.trajectories("sinter", ANGLES, 2.0).trajectories.free_falling_point


def test_table_7_improved_model_within_3_cm():
    assert falling_points("improved") == pytest.approx(IMPROVED, abs=0.03)


def test_table_7_improved_model_within_2_percent_of_dem():
    assert falling_points("improved") == pytest.approx(DEM, rel=0.02)


def test_table_7_original_model_within_3_cm():
    assert falling_points("original") == pytest.approx(ORIGINAL, abs=0.03)


def test_table_7_improved_model_is_closer_to_dem_than_the_original():
    dem = np.array(DEM)
    assert np.abs(falling_points("improved") - dem).max() < np.abs(falling_points("original") - dem).max()


@pytest.mark.parametrize("material, v_b", [
    ("pellet", [11.47, 11.07, 10.82, 10.63, 10.50, 10.40]),   # Table 3
    ("sinter", [11.39, 11.03, 10.79, 10.60, 10.47, 10.36]),   # Table 4
    ("coke", [11.48, 11.10, 10.84, 10.65, 10.50, 10.40]),     # Table 5
])
def test_tables_3_to_5_impact_speed_within_1_percent(material, v_b):
    chain = BurdenChain(default_furnace(), Scene.build(outputs=("trajectories",)))
    speeds = chain.trajectories(material, ANGLES, 2.0).trajectories.impact_speed
    assert speeds == pytest.approx(v_b, rel=0.01)
