"""docs/model.md, "How to add an effect, an output or a material", held to the code.

Nothing is added to the project here: each test checks one place the note names, so that an
effect, an output or a material added by the note's recipe has nowhere left to go missing.
"""

from __future__ import annotations

import dataclasses
from importlib import resources

import pytest

from burden.model import BurdenChain, Scene, default_furnace, load_furnace
from burden.model.effects import Effects
from burden.model.scene import OUTPUTS, STAGES, ChainResult, RunState
from burden.service import answers, present
from burden.service.schemas import EffectsRequest

EFFECTS = [f.name for f in dataclasses.fields(Effects)]


def test_every_effect_is_a_request_field_and_an_answer_field():
    assert set(EffectsRequest.model_fields) == set(EFFECTS)
    assert set(answers.ModelsAnswer.model_fields) == {"preset", "correction", *EFFECTS}


def test_every_output_has_its_stage_a_result_field_and_an_answer_key():
    stage_names = [s.name for s in STAGES]
    result_fields = {f.name for f in dataclasses.fields(ChainResult)}
    assert set(OUTPUTS.values()) <= set(stage_names)
    for output in OUTPUTS:
        if output != "angles":
            assert output in result_fields and output in answers.CorrectionAnswer.model_fields, output


def test_every_stage_needs_only_stages_that_run_before_it():
    for i, stage in enumerate(STAGES):
        assert set(stage.needs) <= {s.name for s in STAGES[:i]}, stage.name


def test_every_stage_fills_run_state_fields_and_declares_what_it_reports():
    state_fields = {f.name for f in dataclasses.fields(RunState)}
    assert {"corrections", "angles", "paths", "profile", "ratio", "layers", "bed_after"} <= state_fields
    for effects in ({}, {"landing": "surface", "coriolis": True}):
        result = BurdenChain(default_furnace(), Scene.build(effects=effects, outputs=tuple(OUTPUTS))).run(3.0)
        for stage in result.diagnostics.stages:
            assert set(stage.tolerances) <= set(answers.StageTolerances.model_fields), stage.name
            assert set(stage.residuals) <= set(answers.StageResiduals.model_fields), stage.name
        present.correction_answer(result, tuple(OUTPUTS))  # extra keys would be refused here


@pytest.fixture
def furnace_with_a_new_material(tmp_path):
    """The default furnace file with a new ore material, charged instead of the ore blend."""
    base = resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()
    added = base + """
[materials.lump]
kind = "ore"
blend = { sinter = 0.5, pellet = 0.5 }
friction = 0.45
bulk_density_kg_m3 = 2000.0
repose = { inner_deg = 30.0, outer_intercept_deg = 21.0, outer_per_chute = 0.3 }
"""
    path = tmp_path / "furnace.toml"
    path.write_text(added.replace('sequence = ["coke", "ore"]', 'sequence = ["coke", "lump"]')
                    .replace("batch_mass_kg = { ore = 36000.0, coke = 8800.0 }",
                             "batch_mass_kg = { lump = 36000.0, coke = 8800.0 }")
                    .replace("\nore = [", "\nlump = ["))
    return path


def test_a_material_added_in_the_furnace_file_alone_is_charged(furnace_with_a_new_material):
    config = load_furnace(furnace_with_a_new_material)
    chain = BurdenChain(config, Scene.build(outputs=("angles", "ratio_profile")))
    result = chain.run(3.0)
    assert {a.material for a in result.angles} == {"coke", "lump"}
    assert result.ratio_profile.ore_material == "lump"
    run = chain.trajectories("lump", [0.6], 2.0)
    assert run.trajectories.status == ["ok"]
