"""Settings of the service: BURDEN_* variables, database URLs, bad settings refused at start."""

from __future__ import annotations

import subprocess
from importlib import resources

import pytest
from structlog.testing import capture_logs
from typer.testing import CliRunner

from burden.model.errors import BurdenError, InvalidInput
from burden.service.app import create_app
from burden.service.bench.server import burden_command, environment
from burden.service.cli import app as cli
from burden.service.cli.serve import setting_reason
from burden.service.config import LARGEST_PAGE, Settings, nearest_setting, unknown_variables
from burden.service.logs import MASK, masking
from burden.service.startup import close_service, open_service
from tests.service.conftest import make_client


def test_every_setting_comes_from_a_burden_variable(monkeypatch, tmp_path):
    monkeypatch.setenv("BURDEN_DB", str(tmp_path / "x.db"))
    monkeypatch.setenv("BURDEN_API_KEY", "s3cret")
    monkeypatch.setenv("BURDEN_MAX_BODY_BYTES", "4096")
    monkeypatch.setenv("BURDEN_SNAPSHOT_EVERY", "7")
    monkeypatch.setenv("BURDEN_DUMP_EFFECTS", '{"landing": "surface"}')
    s = Settings()
    assert s.db == str(tmp_path / "x.db")
    assert s.api_key.get_secret_value() == "s3cret"
    assert "s3cret" not in repr(s)
    assert (s.max_body_bytes, s.snapshot_every, s.dump_effects) == (4096, 7, {"landing": "surface"})


def test_a_path_becomes_a_sqlite_url_and_a_url_is_kept(tmp_path):
    assert Settings(db=str(tmp_path / "a.db")).database_url() == f"sqlite:///{tmp_path / 'a.db'}"
    url = "postgresql+psycopg://burden@db.plant/burden"
    assert Settings(db=url).database_url() == url


def test_misspelt_variables_are_named():
    env = {"BURDEN_API_KEYY": "x", "BURDEN_DB": "a.db", "PATH": "/bin"}
    assert unknown_variables(env) == ["BURDEN_API_KEYY"]


def test_a_misspelt_variable_is_logged_with_the_setting_it_most_likely_means(monkeypatch, tmp_path):
    assert nearest_setting("BURDEN_APIKEY") == nearest_setting("burden_api_keyy") == "BURDEN_API_KEY"
    assert nearest_setting("BURDEN_HEALTHURL") == "BURDEN_HEALTH_URL"
    assert nearest_setting("BURDEN_COLOUR") is None
    monkeypatch.setenv("BURDEN_PLOTSKEPT", "3")
    monkeypatch.setenv("BURDEN_COLOUR", "red")
    web = create_app(Settings(db=str(tmp_path / "x.db")))
    with capture_logs() as logs:
        open_service(web)
    close_service(web)
    hints = {e["variable"]: e["hint"] for e in logs if e["event"] == "unknown_setting"}
    assert hints == {"BURDEN_PLOTSKEPT": "not a BURDEN_ setting; ignored: did you mean BURDEN_PLOTS_KEPT?",
                     "BURDEN_COLOUR": "not a BURDEN_ setting; ignored"}


def test_the_health_checks_url_is_no_unknown_setting_and_a_clients_url_is():
    """``BURDEN_HEALTH_URL`` is read by the container's health check in the service's own environment;
    ``BURDEN_URL`` belongs to clients (``burden replay``, the integration tests), not to the service's."""
    env = {"BURDEN_HEALTH_URL": "http://127.0.0.1:8000/readyz", "BURDEN_URL": "http://burden:8000"}
    assert unknown_variables(env) == ["BURDEN_URL"]


def test_limits_are_checked():
    with pytest.raises(ValueError):
        Settings(max_body_bytes=0)


def test_a_busy_timeout_sqlite_would_take_as_none_is_refused():
    """SQLite reads a busy timeout over 2**31 - 1 ms as 0: a dump would fail at once on a held lock."""
    assert Settings(busy_timeout_ms=2**31 - 1).busy_timeout_ms == 2**31 - 1
    with pytest.raises(ValueError, match="less than or equal to 2147483647"):  # before a serve that would not end
        Settings(busy_timeout_ms=2**31)
    refused = CliRunner().invoke(cli, ["serve"], env={"BURDEN_BUSY_TIMEOUT_MS": "99999999999999999999"})
    assert refused.exit_code == 2
    assert "error: bad setting: BURDEN_BUSY_TIMEOUT_MS: Input should be less than or equal to 2147483647" \
        in refused.output


def test_a_bad_dump_scene_fails_at_start_with_the_models_message_and_the_setting(tmp_path):
    with pytest.raises(BurdenError, match="^bad setting: BURDEN_DUMP_EFFECTS: landing: unknown value 'sideways'; "
                                          "valid values are"):
        create_app(Settings(db=str(tmp_path / "a.db"), dump_effects={"landing": "sideways"}))


def test_a_page_larger_than_one_answer_should_hold_is_refused():
    """A page is answered whole; at 2**63 - 1 its query (``limit + 1`` rows) overflowed SQLite's integer: a 500."""
    assert Settings(max_page=LARGEST_PAGE).max_page == LARGEST_PAGE == 100_000
    with pytest.raises(ValueError, match="less than or equal to 100000"):  # before a serve that would not end
        Settings(max_page=LARGEST_PAGE + 1)
    refused = CliRunner().invoke(cli, ["serve"], env={"BURDEN_MAX_PAGE": str(2**63 - 1)})
    assert refused.exit_code == 2
    assert "error: bad setting: BURDEN_MAX_PAGE: Input should be less than or equal to 100000" in refused.output


def test_the_furnace_file_setting_is_used(tmp_path):
    text = resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()
    custom = tmp_path / "furnace.toml"
    custom.write_text(text.replace("speed_rpm = 8.0", "speed_rpm = 10.0"))
    with make_client(Settings(db=str(tmp_path / "f.db"), furnace_file=custom)) as client:
        furnace = client.get("/v1/furnace").json()
    assert furnace["source"] == str(custom) and furnace["chute"]["speed_rpm"] == pytest.approx(10.0)


def test_a_bad_furnace_file_fails_at_start_naming_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    text = resources.files("burden.model.data").joinpath("furnace_1080.toml").read_text()
    bad.write_text(text.replace("throat_diameter_m = 6.0", 'throat_diameter_m = "six"'))
    with pytest.raises(InvalidInput, match="geometry.throat_diameter_m"):
        create_app(Settings(db=str(tmp_path / "a.db"), furnace_file=bad))


def test_the_log_masks_the_api_key():
    event = masking(["s3cret"])(None, "info", {"event": "x", "header": "key=s3cret;", "n": 3})
    assert event == {"event": "x", "header": f"key={MASK};", "n": 3}


def test_burden_serve_refuses_a_bad_setting_with_status_2(tmp_path):
    env = environment({"db": str(tmp_path / "x.db"), "dump_effects": {"landing": "sideways"}})
    done = subprocess.run(burden_command() + ["serve", "--port", "1"], env=env, capture_output=True, text=True,
                          timeout=60, check=False)
    assert done.returncode == 2 and "BURDEN_DUMP_EFFECTS: landing" in done.stderr and "stock_line" in done.stderr
    port = CliRunner().invoke(cli, ["serve", "--port", "70000"])  # was named BURDEN_PORT
    assert port.exit_code == 2 and "error: bad setting: --port: Input should be less than" in port.output
    port = CliRunner().invoke(cli, ["serve"], env={"BURDEN_PORT": "70000"})
    assert port.exit_code == 2 and "error: bad setting: BURDEN_PORT: Input should be less than" in port.output


@pytest.mark.parametrize("variable, value, words", [
    ("BURDEN_BUSY_TIMEOUT_MS", "30s", "as an integer, got '30s': the setting is in ms: 30 s is 30000"),
    ("BURDEN_BUSY_TIMEOUT_MS", "1.5 min", "got '1.5 min': the setting is in ms: 1.5 min is 90000"),
    ("BURDEN_HEADER_TIMEOUT_S", "500ms", "as a number, got '500ms': the setting is in s: 500 ms is 0.5"),
    ("BURDEN_MAX_BODY_BYTES", "2MB", "got '2MB': the setting is in bytes: 2 MB is 2000000"),
    ("BURDEN_MAX_BODY_BYTES", "1m", "got '1m': the setting is in bytes: 1 m is 1048576"),
    ("BURDEN_MAX_BODY_BYTES", "1e6", "got '1e6': write it as the whole number 1000000"),
    ("BURDEN_MAX_BODY_BYTES", "4 parsecs", "as an integer, got '4 parsecs'"),
    ("BURDEN_BUSY_TIMEOUT_MS", "1e400s", "as an integer, got '1e400s'"),
    ("BURDEN_SNAPSHOT_EVERY", "-5", "Input should be greater than or equal to 0, got '-5'"),
    ("BURDEN_WHATIF_MAX_COST", "nan", "Input should be a finite number, got 'nan'"),
    ("BURDEN_LOG_LEVEL", "warn", "Input should be 'debug', 'info', 'warning' or 'error', got 'warn'"),
])
def test_a_refused_setting_names_its_value_and_a_unit_slip(variable, value, words):
    refused = CliRunner().invoke(cli, ["serve"], env={variable: value})
    assert refused.exit_code == 2
    assert f"error: bad setting: {variable}: " in refused.output and refused.output.rstrip().endswith(words)


def test_the_log_level_is_read_in_any_case():
    assert Settings(log_level="INFO").log_level == "info"
    assert Settings(log_level=" Warning ").log_level == "warning"


def test_a_refused_api_key_is_not_shown():
    """Only a validator refuses the key now, and its reason never holds it; a later limit must not show it."""
    error = {"type": "string_too_long", "loc": ("api_key",), "msg": "String should have at most 64 characters",
             "input": "s3cret"}
    assert setting_reason(error) == "String should have at most 64 characters"


def test_a_validators_message_is_printed_without_pydantics_prefix():
    refused = CliRunner().invoke(cli, ["serve"], env={"BURDEN_API_KEY": "  "})
    assert refused.exit_code == 2 and "Value error" not in refused.output
    assert "error: bad setting: BURDEN_API_KEY: is set but empty, which would refuse every dump" in refused.output


@pytest.mark.parametrize("args, env, named", [(["--host", ""], {}, "--host"),
                                              ([], {"BURDEN_HOST": " "}, "BURDEN_HOST")])
def test_an_empty_host_is_refused_not_taken_as_every_interface(args, env, named):
    refused = CliRunner().invoke(cli, ["serve", *args], env=env)
    assert refused.exit_code == 2
    assert f"error: bad setting: {named}: is empty: give an address such as 127.0.0.1, or 0.0.0.0" in refused.output


def test_the_api_keys_descriptions_name_every_route_that_needs_it():
    from burden.service.routes import ROUTERS
    from burden.service.routes.deps import KeyedWrite, api_key_header

    keyed = [f"{method} {route.path}" for router in ROUTERS for route in router.routes
             if isinstance(route, KeyedWrite) for method in route.methods]
    assert "POST /v1/dumps/{dump_id}/void" in keyed
    for description in (Settings.model_fields["api_key"].description, api_key_header.model.description):
        assert all(route in description for route in keyed), description
