"""Reading the whole dump log through ``GET /v1/dumps``, page by page, as a client would."""

from __future__ import annotations

import httpx

PAGE = 200


def whole_log(client: httpx.Client) -> list[dict]:
    """Every logged dump summary, oldest first, following ``next_before``."""
    dumps, before = [], None
    while True:
        params = {"limit": PAGE, **({"before": before} if before is not None else {})}
        page = client.get("/v1/dumps", params=params)
        page.raise_for_status()
        data = page.json()
        dumps += data["dumps"]
        before = data["next_before"]
        if before is None:
            return dumps[::-1]
