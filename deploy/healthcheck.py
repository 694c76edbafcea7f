"""Container health check: exit 0 when ``GET /readyz`` answers 2xx, 1 otherwise.

The slim Python image has no curl, so the check is this standard-library script. The URL comes
from the first argument, else ``BURDEN_HEALTH_URL``, else the service's own ``BURDEN_HOST`` and
``BURDEN_PORT`` (as ``burden serve`` reads them; a wildcard host is asked on the loopback).
"""

import os
import sys
import urllib.request

LOOPBACK = {"": "127.0.0.1", "0.0.0.0": "127.0.0.1", "::": "::1"}


def default_url(environ=os.environ) -> str:
    """``/readyz`` where ``burden serve`` listens with these variables (its defaults otherwise)."""
    host = environ.get("BURDEN_HOST", "127.0.0.1").strip()
    host = LOOPBACK.get(host, host)
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{environ.get('BURDEN_PORT', '8000').strip()}/readyz"


def healthy(url: str, timeout: float = 3.0) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as answer:
            return 200 <= answer.status < 300
    except OSError:
        return False


if __name__ == "__main__":
    target = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("BURDEN_HEALTH_URL") or default_url()
    sys.exit(0 if healthy(target) else 1)
