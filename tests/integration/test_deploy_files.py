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
    free_port,
)
from burden.service.config import Settings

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
    options = serve_options(argv)
    assert options["--host"] == "0.0.0.0"
    volumes = exec_form(instruction(runtime, "VOLUME")[-1])
    assert str(Path(options["--db"]).parent) in volumes
    assert any(f"chown {users[-1]}" in r and str(Path(options["--db"]).parent) in r
               for r in instruction(runtime, "RUN"))


def test_the_health_check_needs_no_curl_and_shutdown_is_sigterm():
    runtime = dockerfile_stages()["runtime"]
    check = instruction(runtime, "HEALTHCHECK")[-1]
    argv = exec_form(check[check.index("CMD "):])
    assert argv[0] == "python" and "curl" not in check
    script = argv[1]
    assert any(a.split()[-1] == script for a in instruction(runtime, "COPY"))
    port = serve_options(exec_form(instruction(runtime, "CMD")[-1]))["--port"]
    assert argv[2] == f"http://127.0.0.1:{port}/readyz"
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
    port = serve_options(exec_form(instruction(stages["runtime"], "CMD")[-1]))["--port"]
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
    port = serve_options(exec_form(instruction(stages["runtime"], "CMD")[-1]))["--port"]
    url = dict(e.split("=", 1) for e in instruction(stages["integration"], "ENV"))["BURDEN_URL"]
    assert url == f"http://{names['service']}:{port}"
    assert "BURDEN_URL" not in text.split("set -euo pipefail", 1)[1]   # the image's own URL is used
    runs = re.findall(r"^podman run .*$", text, re.MULTILINE)
    service = next(r for r in runs if r.endswith(images["runtime"] + " >/dev/null"))
    integration = next(r for r in runs if images["integration"] in r)
    for run in (service, integration):
        assert '--network "$network"' in run and "api_key[@]" in run
    assert '--name "$service"' in service
    volume_path = exec_form(instruction(stages["runtime"], "VOLUME")[-1])[0]
    assert f'--volume "$volume:{volume_path}"' in service
    assert re.search(r'podman healthcheck run "\$service"', text)
    assert "status=${PIPESTATUS[0]}" in text and text.rstrip().endswith('exit "$status"')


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
    options = serve_options(argv)
    assert Path(options["--db"]).parent == Path("/var/lib") / service["StateDirectory"]
    assert service["User"] not in ("root", "0")
    assert service["KillSignal"] == "SIGTERM" and service["Restart"] == "on-failure"
    assert service["ProtectSystem"] == "strict"
    assert unit()["Install"]["WantedBy"] == "multi-user.target"


def test_the_unit_and_its_docs_install_the_service_extra_as_the_image_does():
    """A bare ``pip install .`` has the model only: its ``burden`` command fails on a missing typer."""
    runtime_install = instruction(dockerfile_stages()["runtime"], "RUN")[0]
    extra = re.match(r'pip install --no-cache-dir "(\.\[\w+\])"', runtime_install)[1]
    docs = (ROOT / "docs" / "deploy.md").read_text()
    systemd_block = docs[docs.index("## systemd"):].split("```sh\n", 1)[1].split("```", 1)[0]
    for text in (systemd_block, (DEPLOY / "burden.service").read_text()):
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


def healthcheck(url: str) -> int:
    """The image's health check script, run as the container runs it."""
    return subprocess.run([sys.executable, str(DEPLOY / "healthcheck.py"), url], timeout=30, check=False).returncode


def deployed_commands() -> dict[str, list[str]]:
    return {"Dockerfile": exec_form(instruction(dockerfile_stages()["runtime"], "CMD")[-1]),
            "burden.service": shlex.split(unit()["Service"]["ExecStart"])}


@pytest.mark.parametrize("source", ["Dockerfile", "burden.service"])
def test_the_deployed_command_serves_passes_the_health_check_and_stops_on_sigterm(source, tmp_path):
    """The same arguments, outside a container: only the port and the database path are moved."""
    options = serve_options(deployed_commands()[source])
    port = free_port()
    options.update({"--port": str(port), "--db": str(tmp_path / Path(options["--db"]).name)})
    url = f"http://127.0.0.1:{port}/readyz"
    with open(tmp_path / "serve.log", "wb") as log:
        process = subprocess.Popen(burden_command() + ["serve", *[x for kv in options.items() for x in kv]],
                                   stdout=log, stderr=subprocess.STDOUT, env=environment({}))
    try:
        deadline = time.monotonic() + READY_TIMEOUT_S
        while healthcheck(url) != 0:
            assert process.poll() is None and time.monotonic() < deadline, (tmp_path / "serve.log").read_text()
            time.sleep(0.2)
        process.send_signal(signal.SIGTERM)
        # uvicorn shuts down, then re-raises the signal: a clean exit for systemd and Docker (143).
        assert process.wait(STOP_TIMEOUT_S) in (0, -signal.SIGTERM)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    events = [json.loads(line).get("event") for line in (tmp_path / "serve.log").read_text().splitlines()
              if line.startswith("{")]
    assert "Application shutdown complete." in events
    assert healthcheck(url) == 1
    assert (tmp_path / "burden.db").exists()
