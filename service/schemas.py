"""Request and answer models of the REST service.

Requests carry units in their field names (``stock_line_m``, ``angle_deg``, ``batch_mass_kg``),
forbid unknown fields (a misspelt field must never be silently ignored by a control system) and
accept finite numbers only (never ``true`` or ``false`` for one). Ranges that do not depend on the
furnace are checked here; the rest (the stock line against the furnace's geometry, materials of the
furnace file) by the model.
Answers are :mod:`burden.service.answers`.
"""

from __future__ import annotations

import unicodedata
from datetime import UTC, datetime
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationInfo, model_validator
from pydantic_core import PydanticCustomError

from burden.model.charging import repeated_gears
from burden.model.correction import CORRECTIONS
from burden.model.effects import ATTENUATION_MODELS, CONSTANT_K_RANGE, LANDINGS, ROTATION_TERMS
from burden.model.plausible import GEAR_LABELS
from burden.model.scene import MAX_TABLE_LINES, OUTPUTS, PRESETS


def _no_boolean(kind: str) -> BeforeValidator:
    """Refuse ``true`` and ``false`` where a number belongs, as pydantic's ``kind`` error: its lax mode
    (the what-ifs') would read them as 1 and 0, and ``"reference_stock_line_m": false`` as 0 m."""
    def refuse(value):
        if isinstance(value, bool):
            raise PydanticCustomError(kind, "must be a JSON number, not true or false")
        return value

    return BeforeValidator(refuse)


NOT_BOOLEAN_FLOAT, NOT_BOOLEAN_INT = _no_boolean("float_type"), _no_boolean("int_type")


def _plus_zero(value: float) -> float:
    """-0.0 as 0.0: a depth or an angle of minus zero is zero, and is logged and echoed as ``0.0``."""
    return value + 0.0


PLUS_ZERO = AfterValidator(_plus_zero)
# each after its Field: constraints after a validator are not in the JSON schema
ChuteAngle = Annotated[float, Field(ge=0.0, le=90.0, allow_inf_nan=False, description="[deg] from the vertical"),
                       NOT_BOOLEAN_FLOAT, PLUS_ZERO]
StockLine = Annotated[float, Field(allow_inf_nan=False, description="[m] below the zero stock line; "
                                                                     "the furnace's range is checked by the model"),
                      NOT_BOOLEAN_FLOAT, PLUS_ZERO]
MAX_GEARS = 32
MAX_ANGLES = 1000
MAX_BATCH_MASS_KG = 1.0e6
DUMP_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:-]{0,127}$"
PATTERN_RULES = {DUMP_ID_PATTERN: "must be 1 to 128 letters, digits and . _ : - (it appears in URLs), the first a "
                                  "letter or a digit"}
"""The rule of each pattern in words, for a refusal: the pattern itself stays in the OpenAPI schema."""
FROM_LOG = "from_log"
"""Validation context key: the body is one the log holds (see :meth:`DumpRequest.from_log`)."""
MATRIX_EXAMPLE = {
    "ore": [{"gear": 9, "angle_deg": 42.0, "rings": 3}, {"gear": 8, "angle_deg": 40.0, "rings": 3},
            {"gear": 7, "angle_deg": 38.0, "rings": 3}, {"gear": 6, "angle_deg": 35.0, "rings": 3},
            {"gear": 5, "angle_deg": 31.0, "rings": 2}],
    "coke": [{"gear": 9, "angle_deg": 41.0, "rings": 3}, {"gear": 8, "angle_deg": 39.0, "rings": 3},
             {"gear": 7, "angle_deg": 37.0, "rings": 3}, {"gear": 6, "angle_deg": 34.0, "rings": 3},
             {"gear": 5, "angle_deg": 30.0, "rings": 2}, {"gear": 4, "angle_deg": 25.0, "rings": 2}],
}


def names(table) -> Any:
    """A ``Literal`` of a model dispatch table's keys, so the valid names have one source."""
    return Literal[tuple(table)]


class RequestModel(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GearRow(RequestModel):
    """One gear of a charging matrix."""

    gear: Annotated[int, Field(ge=GEAR_LABELS.start, le=GEAR_LABELS.stop - 1,
                               description="The gear's label (9 is the outermost in the paper)."),
                    NOT_BOOLEAN_INT]
    angle_deg: ChuteAngle
    rings: Annotated[int, Field(ge=1, le=100, description="Chute revolutions at this gear."), NOT_BOOLEAN_INT]


def _distinct_gears(rows: list[GearRow]) -> list[GearRow]:
    repeats = repeated_gears([row.gear for row in rows])
    if repeats:
        raise ValueError(repeats)
    return rows


Gears = Annotated[list[GearRow], Field(min_length=1, max_length=MAX_GEARS), AfterValidator(_distinct_gears)]


class DumpGearRow(GearRow):
    """A gear of a dump: exact JSON types (``"gear": 9``, not ``9.0``, ``true`` or ``"9"``)."""

    model_config = ConfigDict(strict=True)


DumpGears = Annotated[list[DumpGearRow], Field(min_length=1, max_length=MAX_GEARS),
                      AfterValidator(_distinct_gears)]


def _aware_time(text: str, info: ValidationInfo) -> str:
    """``text`` if it is an ISO 8601 time with a UTC offset (kept as written)."""
    try:
        moment = datetime.fromisoformat(text)
    except ValueError:
        raise PydanticCustomError("datetime_parsing", "must be an ISO 8601 time such as 2026-12-12T08:00:00Z "
                                                      "or 2026-12-12T09:00:00+01:00") from None
    if moment.tzinfo is None and not (info.context or {}).get(FROM_LOG):
        raise PydanticCustomError("timezone_aware", "needs a UTC offset (Z or +01:00): without one the "
                                                    "instant is ambiguous, e.g. 2026-12-12T08:00:00Z")
    try:
        moment.astimezone(UTC)  # the log keeps the instant in UTC (utc_instant)
    except OverflowError:
        raise PydanticCustomError("datetime_range", "lies outside the years 1-9999 once taken to UTC") from None
    return text


MeasuredAt = Annotated[str, Field(max_length=64, json_schema_extra={"format": "date-time"}),
                       AfterValidator(_aware_time)]


def utc_instant(text: str | None) -> str | None:
    """An ISO 8601 time as the same instant in UTC (``...Z``); a time without an offset as it is."""
    if text is None:
        return None
    moment = datetime.fromisoformat(text)
    if moment.tzinfo is None:
        return moment.isoformat()
    return moment.astimezone(UTC).isoformat().replace("+00:00", "Z")


class Matrix(RequestModel):
    """Gears per material; a material left out is charged with the furnace file's gears."""

    ore: Gears | None = None
    coke: Gears | None = None

    @model_validator(mode="after")
    def _not_empty(self):
        if not self.rows():
            raise ValueError("must name at least one material: ore, coke")
        return self

    def rows(self) -> dict[str, list[GearRow]]:
        return {m: rows for m, rows in (("coke", self.coke), ("ore", self.ore)) if rows is not None}


class OverridesRequest(RequestModel):
    """Settings of a scene's part given in a request, each left out (``None``) to keep the model's own."""

    def overrides(self) -> dict[str, Any]:
        """The settings given, by name."""
        return self.model_dump(exclude_none=True)


class EffectsRequest(OverridesRequest):
    """Effects to override (docs/model.md, "Scenes: effects and outputs"); unset ones keep the preset's."""

    initial_velocity: bool | None = None
    attenuation: names(ATTENUATION_MODELS) | None = None
    constant_k: Annotated[float, Field(gt=CONSTANT_K_RANGE[0], le=CONSTANT_K_RANGE[1], allow_inf_nan=False),
                          NOT_BOOLEAN_FLOAT] | None = None
    chute_rotation: names(ROTATION_TERMS) | None = None
    coriolis: bool | None = None
    landing: names(LANDINGS) | None = None


class TrajectoryScene(RequestModel):
    preset: names(PRESETS) = "improved"
    effects: EffectsRequest = Field(default_factory=EffectsRequest)


class TableScene(TrajectoryScene):
    correction: names(CORRECTIONS) | None = Field(
        None, description="The chute-angle correction: eq12 (the paper's), path_line or ratio_profile (not for a "
                          "table); the furnace file's when omitted.")


class WhatIfNumerics(OverridesRequest):
    warmup_charges: Annotated[int, Field(ge=0, le=20), NOT_BOOLEAN_INT] | None = Field(
        None, description="Charges of the matrix laid on a fresh bed before a what-if's own (2 when omitted); more "
                          "settle the surface a deep stock line leaves (the warning warmup_not_settled).")


class CorrectionScene(TableScene):
    outputs: list[names(OUTPUTS)] = Field(["angles"], min_length=1, max_length=len(OUTPUTS))
    numerics: WhatIfNumerics = Field(default_factory=WhatIfNumerics,
                                     description="Read only by outputs that charge (profile, ratio_profile, layers).")


class TrajectoryRequest(RequestModel):
    material: str = Field(min_length=1, max_length=64, description="A material of the furnace file.")
    stock_line_m: StockLine
    angles_deg: list[ChuteAngle] = Field(min_length=1, max_length=MAX_ANGLES)
    points: bool = Field(False, description="Include the points of each trajectory.")
    scene: TrajectoryScene = Field(default_factory=TrajectoryScene)

    model_config = ConfigDict(json_schema_extra={"examples": [
        {"material": "sinter", "stock_line_m": 2.0, "angles_deg": [20, 25, 30, 35, 40, 45]}]})


class CorrectionRequest(RequestModel):
    stock_line_m: StockLine
    reference_stock_line_m: StockLine | None = Field(None, description="The furnace file's when omitted.")
    matrix: Matrix
    scene: CorrectionScene = Field(default_factory=CorrectionScene)

    model_config = ConfigDict(json_schema_extra={"examples": [
        {"stock_line_m": 3.0, "matrix": MATRIX_EXAMPLE, "scene": {"outputs": ["angles", "ratio_profile"]}}]})


class CorrectionTableRequest(RequestModel):
    stock_lines_m: list[StockLine] = Field(min_length=1, max_length=MAX_TABLE_LINES,
                                           description="The stock lines of the table's rows [m].")
    reference_stock_line_m: StockLine | None = Field(None, description="The furnace file's when omitted.")
    matrix: Matrix
    scene: TableScene = Field(default_factory=TableScene)

    model_config = ConfigDict(json_schema_extra={"examples": [
        {"stock_lines_m": [1.4, 1.6, 1.8, 2.0, 2.5, 3.0, 3.5, 4.0], "matrix": MATRIX_EXAMPLE}]})


def _said(text: str) -> str:
    if not text.strip():
        raise PydanticCustomError("blank", "is blank: say why the dump is void, e.g. 'coke dump logged as ore'")
    control = next((c for c in text if unicodedata.category(c) == "Cc" and c not in "\t\n"), None)
    if control is not None:  # a NUL or an escape sequence in the log, for people to read
        raise PydanticCustomError("control_character", f"holds the control character U+{ord(control):04X}: "
                                                       "write the reason as plain text (tabs and line ends allowed)")
    return text


class VoidRequest(RequestModel):
    reason: Annotated[str, AfterValidator(_said)] = Field(
        min_length=1, max_length=500, json_schema_extra={"pattern": r"\S"},
        description="Why the dump is void, for the log (e.g. 'coke dump logged as ore').")

    model_config = ConfigDict(json_schema_extra={"examples": [{"reason": "batch mass typed in t, not kg"}]})


class DumpRequest(RequestModel):
    """A dump, as the log keeps it: strict JSON types (no ``true`` for a number, no ``"3.0"``; a
    number where a float belongs may be written ``3``) and ``measured_at`` with its UTC offset."""

    dump_id: str = Field(pattern=DUMP_ID_PATTERN, description="Unique per dump; a retry reuses it.")
    material: Literal["ore", "coke"]
    stock_line_m: StockLine
    batch_mass_kg: Annotated[float, Field(gt=0.0, le=MAX_BATCH_MASS_KG, allow_inf_nan=False), NOT_BOOLEAN_FLOAT]
    matrix: DumpGears
    measured_at: MeasuredAt | None = Field(None, description="When the stock line was measured: ISO 8601 with a "
                                                             "UTC offset (Z or +01:00).")

    model_config = ConfigDict(strict=True, json_schema_extra={"examples": [
        {"dump_id": "2026-12-12T08:00:00Z-coke", "material": "coke", "stock_line_m": 1.6,
         "batch_mass_kg": 8800.0, "matrix": MATRIX_EXAMPLE["coke"], "measured_at": "2026-12-12T08:00:00Z"}]})

    @classmethod
    def from_log(cls, text: str) -> DumpRequest:
        """A logged request (``request_json``); an earlier version may have logged a time without an offset."""
        return cls.model_validate_json(text, context={FROM_LOG: True})

    def canonical(self) -> dict[str, Any]:
        """The body as logged and compared for retries: validated, defaults filled, ``measured_at``
        as the same instant in UTC (so a retry in another offset is the same body)."""
        return canonical_body(self.model_dump(mode="json"))


def canonical_body(body: dict[str, Any]) -> dict[str, Any]:
    """A dump body (validated, or as an earlier version logged it) with ``measured_at`` in UTC."""
    return {**body, "measured_at": utc_instant(body.get("measured_at"))}
