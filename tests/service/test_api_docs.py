"""Every `curl` command of docs/service.md works when pasted against a real ``burden serve``."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from burden.service.bench.server import running_server

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "service.md"
DOCUMENTED_URL = "http://127.0.0.1:8000"


def curl_commands() -> list[str]:
    """The commands of the ``## curl`` section, continuation lines joined, in order."""
    section = DOCS.read_text().split("\n## curl\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```sh\n(.*?)```", section, flags=re.DOTALL)
    return [block.strip() for block in blocks if block.strip().startswith("curl ")]


def test_the_readme_shows_the_same_commands():
    blocks = re.findall(r"```sh\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.DOTALL)
    assert [b.strip() for b in blocks if b.strip().startswith("curl ")] == curl_commands()


def test_the_curl_section_covers_every_endpoint():
    text = "\n".join(curl_commands())
    for path in ("/healthz", "/readyz", "/metrics", "/v1/furnace", "/v1/state", "/v1/trajectories",
                 "/v1/corrections", "-X POST http://127.0.0.1:8000/v1/dumps", "/v1/dumps?limit",
                 "/v1/dumps/charge-1-ore", "/plot.png", "/v1/corrections/table", "/void"):
        assert path in text, path


def test_every_curl_command_works_against_a_real_server(tmp_path):
    with running_server(tmp_path / "server", api_key="documented-key") as server:
        for command in curl_commands():
            pasted = command.replace(DOCUMENTED_URL, server.url).replace("curl -s", "curl -sS --fail-with-body", 1)
            done = subprocess.run(["bash", "-c", pasted], cwd=tmp_path, capture_output=True, text=True, check=False,
                                  env={"PATH": "/usr/bin:/bin", "BURDEN_API_KEY": "documented-key"})
            assert done.returncode == 0, f"{command}\n{done.stdout}\n{done.stderr}"
    assert (tmp_path / "charge-1-ore.png").read_bytes().startswith(b"\x89PNG")
