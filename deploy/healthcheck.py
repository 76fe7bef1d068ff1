"""The image's HEALTHCHECK: healthy once ``/ready`` answers 200 (a model is loaded), on the port uvicorn serves."""

import os
import sys
import urllib.error
import urllib.request

port = os.environ.get("UVICORN_PORT", "8000")
try:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/ready", timeout=3) as response:
        sys.exit(0 if response.status == 200 else 1)
except (urllib.error.URLError, OSError) as error:
    print(f"/ready: {error}", file=sys.stderr)
    sys.exit(1)
