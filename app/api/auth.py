"""The operator's API key (``GRASP_API_KEY``): which routes need it, and the check.

Changing the model store (``/train``, activation) always needs the key once one is set; reading it and serving
grasps (``/grasp``, ``/health``, ``/ready``, ``GET /models``) need it only with ``GRASP_API_KEY_ALL=true``. Without
a configured key every route is open, as a service on a trusted network.
"""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Security
from fastapi.security import APIKeyHeader

from app.api.deps import SettingsDep
from app.config import Settings
from app.errors import ApiKeyInvalid, ApiKeyMissing

API_KEY_HEADER = "X-API-Key"


def check_api_key(settings: Settings, supplied: str | None) -> None:
    """Raise unless ``supplied`` is the configured key (a constant-time comparison); nothing to check without one."""
    if settings.api_key is None:
        return
    if not supplied:
        raise ApiKeyMissing(f"this endpoint needs the {API_KEY_HEADER} header")
    expected = settings.api_key.get_secret_value().encode()
    if not hmac.compare_digest(supplied.encode(), expected):
        raise ApiKeyInvalid(f"the {API_KEY_HEADER} header does not hold the configured key")


# auto_error off: a missing key is this module's ApiKeyMissing (401, the service's error body), and only where a key
# is configured; the scheme still shows in the OpenAPI document, so /docs can send it.
KeyHeader = Annotated[str | None, Security(APIKeyHeader(name=API_KEY_HEADER, auto_error=False))]


async def require_api_key(settings: SettingsDep, x_api_key: KeyHeader = None) -> None:
    """For routes that change the store: the key, whenever one is configured."""
    check_api_key(settings, x_api_key)


async def require_api_key_if_all(settings: SettingsDep, x_api_key: KeyHeader = None) -> None:
    """For routes that read or serve: the key only with ``api_key_all``."""
    if settings.api_key_all:
        check_api_key(settings, x_api_key)


ApiKeyRequired = Depends(require_api_key)
ApiKeyIfAll = Depends(require_api_key_if_all)
