"""The deployment files cannot be built here (no Docker engine, no podman), so their key lines are
checked as text and structure, and the commands they run are run outside the container."""

from __future__ import annotations

import configparser
import importlib.util
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml  # comes with schemathesis, a dev dependency

from burden.service.bench.server import (
    READY_TIMEOUT_S,
    STOP_TIMEOUT_S,
    burden_command,
    environment,
    logged_port,
)
from burden.service.config import Settings, unknown_variables

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"


def dockerfile_stages() -> dict[str, list[tuple[str, str]]]:
    """``{stage: [(INSTRUCTION, arguments)]}`` in file order, continuation lines joined."""
    text = (DEPLOY / "Dockerfile").read_text().replace("\\\n", " ")
    stages, current = {}, None
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        keyword, _, args = line.partition(" ")
        if keyword.upper() == "FROM":
            current = args.split()[-1]
            stages[current] = []
        if current is not None:
            stages[current].append((keyword.upper(), " ".join(args.split())))
    return stages


def instruction(stage, keyword) -> list[str]:
    return [args for k, args in stage if k == keyword]


def exec_form(args: str) -> list[str]:
    """An exec-form argument list; a shell-form one fails here."""
    value = json.loads(args.removeprefix("CMD "))
    assert isinstance(value, list) and all(isinstance(v, str) for v in value), args
    return value


def serve_options(argv: list[str]) -> dict[str, str]:
    assert argv[1:2] == ["serve"], argv
    return dict(zip(argv[2::2], argv[3::2]))


SERVE_OPTIONS = {"--host": "BURDEN_HOST", "--port": "BURDEN_PORT", "--db": "BURDEN_DB",
                 "--furnace": "BURDEN_FURNACE_FILE"}
"""``burden serve``'s options and the variables they override."""


def stage_environment(stage) -> dict[str, str]:
    """A stage's ``ENV key=value ...`` instructions (values without spaces), in order."""
    return dict(pair.split("=", 1) for args in instruction(stage, "ENV") for pair in args.split())


def unit_environment() -> dict[str, str]:
    """The unit's ``Environment=`` lines (configparser would keep only the last of them)."""
    lines = re.findall(r"^Environment=(.*)$", (DEPLOY / "burden.service").read_text(), re.MULTILINE)
    return dict(pair.split("=", 1) for line in lines for pair in shlex.split(line))


def deployed(source: str) -> tuple[list[str], dict[str, str]]:
    """A deployed command and the environment it sets: the image's ``CMD`` and ``ENV``, or the unit's
    ``ExecStart`` and ``Environment=``."""
    if source == "Dockerfile":
        runtime = dockerfile_stages()["runtime"]
        return exec_form(instruction(runtime, "CMD")[-1]), stage_environment(runtime)
    return shlex.split(unit()["Service"]["ExecStart"]), unit_environment()


def deployed_settings(source: str) -> dict[str, str]:
    """``BURDEN_*`` settings that a deployed command runs with: its environment, then its options."""
    argv, env = deployed(source)
    settings = {k: v for k, v in env.items() if k.startswith("BURDEN_")}
    settings.update({SERVE_OPTIONS[option]: value for option, value in serve_options(argv).items()})
    return settings


def image_settings() -> dict[str, str]:
    return deployed_settings("Dockerfile")


def unit_settings() -> dict[str, str]:
    return deployed_settings("burden.service")


def compose() -> dict:
    return yaml.safe_load((DEPLOY / "compose.yaml").read_text())


def rig() -> str:
    """deploy/rig.sh, continuation lines joined."""
    return (DEPLOY / "rig.sh").read_text().replace("\\\n", " ")


def rig_variables() -> dict[str, str]:
    """The rig's plain ``name=value`` assignments (several may share a line)."""
    return dict(re.findall(r"(?:^|\s)([a-z_]+)=([^\s$()]+)(?=\s|$)", rig(), re.MULTILINE))


def unit() -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str
    parser.read_string((DEPLOY / "burden.service").read_text())
    return parser


def test_the_runtime_image_is_the_default_stage_on_python_slim():
    stages = dockerfile_stages()
    assert list(stages)[-1] == "runtime"
    assert "ARG PYTHON_IMAGE=python:3.11-slim" in (DEPLOY / "Dockerfile").read_text()
    parents = {name: instruction(stage, "FROM")[0].split()[0] for name, stage in stages.items()}
    assert parents == {"base": "${PYTHON_IMAGE}", "integration": "base", "runtime": "base"}


def test_the_project_is_installed_from_its_own_files():
    stages = dockerfile_stages()
    copied = {args.split()[0] for args in instruction(stages["base"], "COPY")}
    assert {"pyproject.toml", "model", "service"} <= copied
    assert instruction(stages["runtime"], "RUN")[0].startswith('pip install --no-cache-dir ".[service]" ')


def test_the_service_runs_as_a_non_root_user_with_its_database_on_a_volume():
    runtime = dockerfile_stages()["runtime"]
    users = instruction(runtime, "USER")
    assert users and users[-1] not in ("root", "0")
    argv = exec_form(instruction(runtime, "CMD")[-1])
    assert argv[0] == "burden"
    settings = image_settings()
    assert settings["BURDEN_HOST"] == "0.0.0.0"
    volumes = exec_form(instruction(runtime, "VOLUME")[-1])
    assert str(Path(settings["BURDEN_DB"]).parent) in volumes
    assert any(f"chown {users[-1]}" in r and str(Path(settings["BURDEN_DB"]).parent) in r
               for r in instruction(runtime, "RUN"))


@pytest.mark.parametrize("source", ["Dockerfile", "burden.service"])
def test_the_deployed_settings_are_variables_that_the_plant_can_override(source):
    """An option wins over its variable, so a host, port or database given as an option in the
    image's CMD or the unit's ExecStart would make -e BURDEN_DB=... (or burden.env) silently moot."""
    argv, env = deployed(source)
    assert set(serve_options(argv)) & set(SERVE_OPTIONS) == set(), argv
    burden_variables = {k: v for k, v in env.items() if k.startswith("BURDEN_")}
    assert {"BURDEN_HOST", "BURDEN_PORT", "BURDEN_DB"} <= set(burden_variables)
    assert unknown_variables(burden_variables) == []
    Settings(**{k.removeprefix("BURDEN_").lower(): v for k, v in burden_variables.items()})  # valid values


def test_the_health_check_needs_no_curl_and_shutdown_is_sigterm():
    runtime = dockerfile_stages()["runtime"]
    check = instruction(runtime, "HEALTHCHECK")[-1]
    argv = exec_form(check[check.index("CMD "):])
    assert argv[0] == "python" and "curl" not in check
    script = argv[1]
    assert any(a.split()[-1] == script for a in instruction(runtime, "COPY"))
    # No URL: the script asks where the image's BURDEN_HOST and BURDEN_PORT (or the run's -e) say.
    assert argv[2:] == []
    assert healthcheck_module().default_url(image_settings()) == f"http://127.0.0.1:{image_settings()['BURDEN_PORT']}/readyz"
    assert instruction(runtime, "STOPSIGNAL") == ["SIGTERM"]


def test_the_integration_image_runs_the_integration_tests_against_the_service():
    stage = dockerfile_stages()["integration"]
    assert exec_form(instruction(stage, "CMD")[-1])[:1] == ["pytest"]
    assert "tests/integration" in exec_form(instruction(stage, "CMD")[-1])
    assert {a.split()[0] for a in instruction(stage, "COPY")} >= {"tests", "deploy"}


def test_compose_builds_both_stages_and_the_rig_waits_for_a_healthy_service():
    services = compose()["services"]
    stages = dockerfile_stages()
    for name, target in (("burden", "runtime"), ("integration", "integration")):
        build = services[name]["build"]
        assert (DEPLOY / build["context"] / build["dockerfile"]).resolve() == DEPLOY / "Dockerfile"
        assert build["target"] in stages and build["target"] == target
    rig = services["integration"]
    assert rig["depends_on"]["burden"]["condition"] == "service_healthy"
    port = image_settings()["BURDEN_PORT"]
    assert rig["environment"]["BURDEN_URL"] == f"http://burden:{port}"


def test_compose_keeps_the_database_on_a_named_volume():
    spec = compose()
    runtime = dockerfile_stages()["runtime"]
    volume_path = exec_form(instruction(runtime, "VOLUME")[-1])[0]
    mounts = dict(m.split(":", 1) for m in spec["services"]["burden"]["volumes"])
    assert mounts == {"burden-data": volume_path}
    assert "burden-data" in spec["volumes"]
    assert spec["services"]["burden"]["stop_signal"] == "SIGTERM"


def test_the_podman_rig_builds_both_stages_from_the_python_image_argument():
    text, stages = rig(), dockerfile_stages()
    built = re.findall(r"^build (\S+) (\S+)$", text, re.MULTILINE)
    assert sorted(target for target, _ in built) == sorted(set(stages) - {"base"})
    (build,) = re.findall(r"^\s*podman build .*$", text, re.MULTILINE)
    assert '-f "$root/deploy/Dockerfile"' in build and build.split()[-1] == '"$root"'
    assert '--target "$1"' in build and '--build-arg PYTHON_IMAGE="$python_image"' in build
    # Without the Docker image format the HEALTHCHECK is dropped and the rig would wait in vain.
    assert "--format docker" in build
    assert "--ignorefile \"$root/deploy/Dockerfile.dockerignore\"" in build
    default = re.search(r"^ARG PYTHON_IMAGE=(\S+)$", (DEPLOY / "Dockerfile").read_text(), re.MULTILINE)[1]
    assert "python_image=${PYTHON_IMAGE:-" + default + "}" in text


def test_the_podman_rig_runs_the_integration_stage_against_the_service_by_name_and_port():
    text, stages, names = rig(), dockerfile_stages(), rig_variables()
    images = dict(re.findall(r"^build (\S+) (\S+)$", text, re.MULTILINE))
    port = image_settings()["BURDEN_PORT"]
    url = dict(e.split("=", 1) for e in instruction(stages["integration"], "ENV"))["BURDEN_URL"]
    assert url == f"http://{names['service']}:{port}"
    assert "BURDEN_URL" not in text.split("set -euo pipefail", 1)[1]   # the image's own URL is used
    runs = re.findall(r"^\s*podman run .*$", text, re.MULTILINE)
    service = next(r for r in runs if r.endswith(images["runtime"] + " >/dev/null"))
    integration = next(r for r in runs if images["integration"] in r)
    for run in (service, integration):
        assert '--network "$network"' in run and "api_key[@]" in run
    assert '--name "$service"' in service
    volume_path = exec_form(instruction(stages["runtime"], "VOLUME")[-1])[0]
    assert f'--volume "$volume:{volume_path}"' in service
    assert re.search(r'podman healthcheck run "\$service"', text)
    assert "status=${PIPESTATUS[0]}" in text and text.rstrip().endswith('exit "$status"')
    # the service answers to the name the rig reaches it by, and to no other site's
    assert '--env BURDEN_ALLOWED_HOSTS="$service"' in service


def test_compose_and_the_rig_let_the_service_answer_to_the_name_the_rig_reaches_it_by():
    """The integration tests run with the Host check on, as a plant that lists its server's names runs."""
    service = compose()["services"]["burden"]
    rig_host = compose()["services"]["integration"]["environment"]["BURDEN_URL"].split("//")[1].split(":")[0]
    listed = Settings(allowed_hosts=service["environment"]["BURDEN_ALLOWED_HOSTS"]).allowed_hosts
    assert listed == [rig_host] == [rig_variables()["service"]]


def test_the_podman_rig_stops_the_service_and_restarts_it_on_the_same_volume():
    """After the tests: SIGTERM with a grace period, uvicorn's graceful shutdown in the log, and a
    new container on the same volume that has logged as many dumps as the old one had."""
    text = rig()
    after_tests = text[text.index("status=${PIPESTATUS[0]}"):]
    steps = ["before=$(dumps_logged)", 'podman stop --time 30 "$service"', "Application shutdown complete.",
             'podman rm "$service"', "start_service", "wait_healthy", "after=$(dumps_logged)",
             '[[ $after != "$before" ]]']
    assert all(step in after_tests for step in steps)
    assert [after_tests.index(step) for step in steps] == sorted(after_tests.index(step) for step in steps)
    assert "grep -q" not in text   # with pipefail, grep -q's early exit fails the pipeline (SIGPIPE)
    assert after_tests.count("status=1") == 2 and text.rstrip().endswith('exit "$status"')


def test_the_podman_rig_always_cleans_up_and_keeps_the_volume_only_when_asked():
    text = rig()
    assert "trap cleanup EXIT" in text
    cleanup = text[text.index("cleanup() {"):text.index("\n}\n", text.index("cleanup() {"))]
    assert "podman rm --force" in cleanup and 'podman network rm --force "$network"' in cleanup
    assert re.search(r'if \$keep_volume; .*\n.*else podman volume rm --force "\$volume"', cleanup)
    assert "--keep-volume) keep_volume=true" in text
    assert text.index("trap cleanup EXIT") < text.index("podman build")


def test_the_podman_rig_is_valid_bash_and_says_so_when_podman_is_missing(tmp_path):
    script = DEPLOY / "rig.sh"
    assert os.access(script, os.X_OK) and script.read_text().startswith("#!/usr/bin/env bash\n")
    assert "set -euo pipefail" in script.read_text()
    bash = shutil.which("bash")
    assert subprocess.run([bash, "-n", str(script)], capture_output=True, text=True, check=False).stderr == ""
    usage = subprocess.run([bash, str(script), "--help"], capture_output=True, text=True, timeout=30, check=False)
    assert usage.returncode == 0 and "--keep-volume" in usage.stdout and "PYTHON_IMAGE" in usage.stdout
    # A PATH with no podman on it (an empty directory): the script stops before doing anything.
    missing = subprocess.run([bash, str(script)], capture_output=True, text=True, timeout=30,
                             env={"PATH": str(tmp_path)}, check=False)
    assert missing.returncode == 2 and "podman is not installed" in missing.stderr


def test_the_systemd_unit_runs_burden_serve_as_its_own_user_with_state_under_var_lib():
    service = unit()["Service"]
    argv = shlex.split(service["ExecStart"])
    assert Path(argv[0]).name == "burden"
    assert Path(unit_settings()["BURDEN_DB"]).parent == Path("/var/lib") / service["StateDirectory"]
    assert service["User"] not in ("root", "0")
    assert service["KillSignal"] == "SIGTERM" and service["Restart"] == "on-failure"
    assert service["ProtectSystem"] == "strict"
    assert unit()["Install"]["WantedBy"] == "multi-user.target"


def test_the_unit_and_its_docs_install_the_service_extra_as_the_image_does():
    """A bare ``pip install .`` has the model only: its ``burden`` command fails on a missing typer."""
    runtime_install = instruction(dockerfile_stages()["runtime"], "RUN")[0]
    extra = re.match(r'pip install --no-cache-dir "(\.\[\w+\])"', runtime_install)[1]
    texts = [(DEPLOY / "burden.service").read_text()]
    docs = ROOT / "docs" / "deploy.md"
    if docs.exists():  # the integration image has tests/ and deploy/ only
        text = docs.read_text()
        texts.append(text[text.index("## systemd"):].split("```sh\n", 1)[1].split("```", 1)[0])
    for text in texts:
        installs = re.findall(r"/opt/burden/venv/bin/pip install (\"[^\"]*\"|[^\s)]+)", text)
        assert installs and all(shlex.split(i) == [extra] for i in installs), installs


def test_the_unit_gives_the_connection_cap_room_below_its_descriptor_limit():
    """Connections beyond BURDEN_MAX_CONNECTIONS are refused, so they cannot exhaust the
    descriptors, as long as the limit leaves room for the database's and the interpreter's."""
    assert int(unit()["Service"]["LimitNOFILE"]) >= Settings.model_fields["max_connections"].default + 1024


def test_the_traces_are_what_their_generator_writes():
    spec = importlib.util.spec_from_file_location("generate_traces", DEPLOY / "traces" / "generate.py")
    generate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generate)
    written = generate.traces()
    assert sorted(written) == sorted(p.name for p in (DEPLOY / "traces").glob("*.csv"))
    for name, text in written.items():
        assert (DEPLOY / "traces" / name).read_text() == text, name


def healthcheck_module():
    spec = importlib.util.spec_from_file_location("healthcheck", DEPLOY / "healthcheck.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def healthcheck(url: str | None = None, env: dict[str, str] | None = None) -> int:
    """The image's health check script, run as the container runs it (no URL: from ``env``)."""
    return subprocess.run([sys.executable, str(DEPLOY / "healthcheck.py"), *([url] if url else [])], timeout=30,
                          env=env, check=False).returncode


def test_the_health_checks_variables_are_known_to_the_service():
    """The check runs in the service's environment: a variable it reads must not be warned about at
    the service's start as a misspelt setting."""
    names = set(re.findall(r"BURDEN_[A-Z_]+", (DEPLOY / "healthcheck.py").read_text()))
    assert "BURDEN_HEALTH_URL" in names and unknown_variables(dict.fromkeys(names, "set")) == []


def test_the_health_check_asks_where_the_variables_say_the_service_listens():
    default_url = healthcheck_module().default_url
    assert default_url({}) == "http://127.0.0.1:8000/readyz"
    assert default_url({"BURDEN_HOST": "0.0.0.0", "BURDEN_PORT": "9000"}) == "http://127.0.0.1:9000/readyz"
    assert default_url({"BURDEN_HOST": "::"}) == "http://[::1]:8000/readyz"
    assert default_url({"BURDEN_HOST": "10.1.2.3", "BURDEN_PORT": "8080"}) == "http://10.1.2.3:8080/readyz"


def deployed_commands() -> dict[str, tuple[list[str], dict[str, str]]]:
    """Each deployed command and the ``BURDEN_*`` settings it runs with."""
    return {source: (deployed(source)[0], deployed_settings(source)) for source in ("Dockerfile", "burden.service")}


@pytest.mark.parametrize("source", ["Dockerfile", "burden.service"])
def test_the_deployed_command_serves_passes_the_health_check_and_stops_on_sigterm(source, tmp_path):
    """The same command and settings, outside a container: only the port and the database path
    are moved, through the variables, as ``-e`` or burden.env would move them. The port is one the
    system picks (``BURDEN_PORT=0``), and the health check is given the one the service names."""
    argv, settings = deployed_commands()[source]
    settings.update({"BURDEN_PORT": "0", "BURDEN_DB": str(tmp_path / Path(settings["BURDEN_DB"]).name)})
    env = {**environment({}), **settings}
    with open(tmp_path / "serve.log", "wb") as log:
        process = subprocess.Popen(burden_command() + argv[1:], stdout=log, stderr=subprocess.STDOUT, env=env)
    try:
        port = logged_port(process, tmp_path / "serve.log")
        assert port, (tmp_path / "serve.log").read_text()
        env["BURDEN_PORT"] = str(port)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while healthcheck(env=env) != 0:
            assert process.poll() is None and time.monotonic() < deadline, (tmp_path / "serve.log").read_text()
            time.sleep(0.2)
        process.send_signal(signal.SIGTERM)
        # uvicorn shuts down, then re-raises the signal: killed by SIGTERM, a clean stop for systemd.
        # As a container's PID 1 the re-raised signal is ignored and the status is 0.
        assert process.wait(STOP_TIMEOUT_S) in (0, -signal.SIGTERM)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    events = [json.loads(line).get("event") for line in (tmp_path / "serve.log").read_text().splitlines()
              if line.startswith("{")]
    assert "Application shutdown complete." in events
    assert healthcheck(env=env) == 1
    assert (tmp_path / "burden.db").exists()
