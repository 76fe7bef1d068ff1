"""The OpenAPI schema as the service answers: FastAPI documents its request-validation 422 as
``HTTPValidationError`` (``detail`` a list of problems), but :mod:`app.api.errors` answers every error, that one
included, as ``ErrorResponse`` (``{"detail": str, "code": str}``). The schema is rewritten to say so, once, when
it is first built; schemathesis checks every answer against it (tests/api/test_fuzz_schema.py)."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI

from app.api.schemas import ErrorResponse

_FASTAPI_422 = "#/components/schemas/HTTPValidationError"
_OURS = f"#/components/schemas/{ErrorResponse.__name__}"
_REF_TEMPLATE = "#/components/schemas/{model}"


def _error_shape_for_validation(spec: dict[str, Any]) -> dict[str, Any]:
    for item in spec.get("paths", {}).values():
        for operation in item.values():
            content = operation.get("responses", {}).get("422", {}).get("content", {})
            for media in content.values():
                if media.get("schema", {}).get("$ref") == _FASTAPI_422:
                    media["schema"] = {"$ref": _OURS}
    schemas = spec.setdefault("components", {}).setdefault("schemas", {})
    schemas.pop("HTTPValidationError", None)
    schemas.pop("ValidationError", None)
    schemas.setdefault(ErrorResponse.__name__, ErrorResponse.model_json_schema(ref_template=_REF_TEMPLATE))
    return spec


def install_openapi(app: FastAPI) -> None:
    """Make ``app.openapi()`` build the rewritten schema (cached on the app, as FastAPI's own is)."""

    build = app.openapi  # FastAPI's own, which caches what it builds in app.openapi_schema

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = _error_shape_for_validation(build())
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
