"""Container health check: exit 0 when ``GET /readyz`` answers 2xx, 1 otherwise.

The slim Python image has no curl, so the check is this standard-library script. The URL comes
from the first argument, else ``BURDEN_HEALTH_URL``, else the image's own port.
"""

import os
import sys
import urllib.request

DEFAULT_URL = "http://127.0.0.1:8000/readyz"


def healthy(url: str, timeout: float = 3.0) -> bool:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as answer:
            return 200 <= answer.status < 300
    except OSError:
        return False


if __name__ == "__main__":
    target = sys.argv[1] if len(sys.argv) > 1 else os.environ.get("BURDEN_HEALTH_URL", DEFAULT_URL)
    sys.exit(0 if healthy(target) else 1)
