"""Let the schema fuzz the app: schemathesis draws requests for every operation of the live OpenAPI schema (in
process, no server) and checks that none gets a 5xx and every answer matches the schema (documented status,
content type, body and headers). Uploads come from :mod:`tests.fuzz_inputs` (random, valid, truncated and
overwritten files), so some requests reach the detector. Bounded and seeded; ``make fuzz`` runs the long version.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import schemathesis
from fastapi import FastAPI
from hypothesis import HealthCheck, given, settings
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_headers_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from app.api.reload import load_service_state
from app.config import Settings
from app.main import create_app
from tests.fuzz_inputs import uploads

schemathesis.openapi.format("binary", uploads())

#: What every fuzzed answer must pass. Not ``positive_data_acceptance``: a schema-valid upload is still random
#: bytes, which the service rightly refuses with a 422.
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    response_headers_conformance,
]
#: Cases per operation in ``make test``; benchmarks/fuzz.py runs many more.
EXAMPLES_PER_OPERATION = 40


def fuzzed_app(store: Path, data_root: Path) -> FastAPI:
    """The app on ``store`` with its model loaded (as the lifespan would) and ``/train`` open on an empty root."""
    app_settings = Settings(model_store_dir=store, data_roots=(data_root,), reload_interval_s=0)
    app = create_app(app_settings)
    app.state.service = load_service_state(app_settings)
    return app


@pytest.fixture(scope="module")
def fuzzed_schema(served_store: Path, tmp_path_factory: pytest.TempPathFactory) -> schemathesis.BaseSchema:
    store = tmp_path_factory.mktemp("fuzz") / "store"
    shutil.copytree(served_store, store)  # activation requests may change its latest pointer
    data_root = tmp_path_factory.mktemp("fuzz-data")
    return schemathesis.openapi.from_asgi("/openapi.json", fuzzed_app(store, data_root))


def _operations() -> list[tuple[str, str]]:
    """(path, method) of every operation the app documents (read at collection, from a store-less app)."""
    spec = create_app(Settings(model_store_dir=Path("no-store"))).openapi()
    return [(path, method.upper()) for path, item in spec["paths"].items() for method in item]


# One test per operation, each drawing its cases through Hypothesis (schemathesis's pytest fixture loader does not
# run on pytest 9: "'Function' object has no attribute '_nodeid'").
@pytest.mark.parametrize(("path", "method"), _operations(), ids=lambda part: str(part))
def test_no_request_gets_a_server_error_or_an_undocumented_answer(
    fuzzed_schema: schemathesis.BaseSchema, path: str, method: str
) -> None:
    @given(case=fuzzed_schema[path][method].as_strategy())
    @settings(
        max_examples=EXAMPLES_PER_OPERATION,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much, HealthCheck.data_too_large],
    )
    def fuzz(case: schemathesis.Case) -> None:
        case.call_and_validate(checks=CHECKS)

    fuzz()
