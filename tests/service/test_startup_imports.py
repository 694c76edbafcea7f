"""What a command imports before it does anything: ``burden --help`` stays cheap, the core stays pure.

Each check runs in a fresh interpreter, as a user's shell would start it.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("numpy", "scipy", "fastapi", "sqlalchemy", "matplotlib", "httpx", "uvicorn")
SERVICE_STACK = ("fastapi", "starlette", "sqlalchemy", "alembic", "uvicorn", "pydantic", "typer", "matplotlib",
                 "httpx", "structlog", "prometheus_client")
COMMANDS = ("", "trajectory", "correct", "charge", "replay", "serve", "bench", "bench accuracy", "bench speed")


def loaded_after(code: str) -> set[str]:
    """The top-level modules loaded once ``code`` has run (a SystemExit is allowed)."""
    probe = f"""
import json, sys
try:
{chr(10).join('    ' + line for line in code.strip().splitlines())}
except SystemExit:
    pass
print(json.dumps(sorted({{name.split('.')[0] for name in sys.modules}})))
"""
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return set(json.loads(done.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("command", COMMANDS)
def test_help_loads_none_of_the_heavy_modules(command):
    argv = ["burden", *command.split(), "--help"]
    loaded = loaded_after(f"import sys\nsys.argv = {argv!r}\nfrom burden.service.console import main\nmain()")
    assert "typer" in loaded  # the probe did run the command line
    assert loaded.isdisjoint(HEAVY), sorted(loaded & set(HEAVY))


def test_the_core_loads_without_the_service_stack():
    loaded = loaded_after("""
import burden.model
from burden.model import BurdenChain, default_furnace
BurdenChain(default_furnace()).run(3.0)
""")
    assert "numpy" in loaded
    assert loaded.isdisjoint(SERVICE_STACK), sorted(loaded & set(SERVICE_STACK))


def test_scipy_loads_only_when_the_coriolis_effect_runs():
    run = """
from burden.model import BurdenChain, Scene, default_furnace
BurdenChain(default_furnace(), Scene.build(effects={effects}, outputs=("angles", "ratio_profile"))).run(3.0)
"""
    assert "scipy" not in loaded_after(run.format(effects={}))
    assert "scipy" in loaded_after(run.format(effects={"coriolis": True}))


def test_the_plot_of_a_dump_not_in_the_log_is_a_404_before_matplotlib_loads(tmp_path):
    """A plot is drawn only for a dump the log holds: a wrong dump_id does not pay matplotlib's import
    (about half a second the first time)."""
    loaded = loaded_after(f"""
from fastapi.testclient import TestClient
from burden.service.app import create_app
from burden.service.config import Settings
with TestClient(create_app(Settings(db={str(tmp_path / "p.db")!r})), base_url="http://localhost") as client:
    assert client.get("/v1/dumps/nope/plot.png").status_code == 404
""")
    assert "fastapi" in loaded and "matplotlib" not in loaded


def test_without_the_service_extra_the_command_says_which_install_brings_it():
    # pip install burden (no extra) has no typer: the script ends with a sentence, not a traceback
    probe = ("import sys\nsys.modules['typer'] = None\nsys.argv = ['burden', '--help']\n"
             "from burden.service.console import main\nmain()")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=False)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == ("error: the burden command line needs the service extra, which brings typer: "
                           'pip install "burden[service]"\n')


def test_the_console_script_is_the_one_that_names_the_extra():
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())["project"]
    assert project["scripts"] == {"burden": "burden.service.console:main"}
