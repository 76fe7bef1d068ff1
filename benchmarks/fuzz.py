"""Long fuzz run (``make fuzz``): schemathesis cases for every operation of the live OpenAPI schema, posted over
HTTP to uvicorn serving a copy of the shipped model store; writes reports/fuzz.json.

The same checks as tests/api/test_fuzz_schema.py (no 5xx; status, content type, body and headers as the schema
documents them) on many more cases: ``--grasp-cases`` for ``POST /grasp`` and ``--cases`` for each other operation
with inputs (one without inputs gets its one case). Uploads come from :mod:`tests.fuzz_inputs`. The server's
resident memory is sampled every 100 cases. Hypothesis does not shrink here: every failing case is recorded as
drawn, with the check that failed.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections import Counter
from pathlib import Path

import schemathesis
from hypothesis import HealthCheck, Phase, given, seed, settings
from schemathesis.core.failures import FailureGroup

from benchmarks.serving import serve
from benchmarks.timing import benchmark_parser, machine, write_report
from tests.api.test_fuzz_schema import CHECKS
from tests.fuzz_inputs import uploads

schemathesis.openapi.format("binary", uploads())


def run(store: Path, grasp_cases: int, cases: int, random_seed: int, out: Path) -> dict:
    work = Path(tempfile.mkdtemp(prefix="fuzz-"))
    try:
        copy = work / "store"
        shutil.copytree(store, copy, ignore=shutil.ignore_patterns(".jobs"))
        (work / "data").mkdir()
        env = {"GRASP_DATA_ROOTS": str(work / "data"), "GRASP_RELOAD_INTERVAL_S": "0"}
        with serve(copy, env=env) as served:
            schema = schemathesis.openapi.from_url(f"{served.url}/openapi.json")
            statuses: Counter[str] = Counter()
            failures: list[dict] = []
            rss_mb: list[tuple[int, float]] = [(0, served.rss_mb())]
            done = 0
            start = time.perf_counter()
            for result in schema.get_all_operations():
                operation = result.ok()
                wanted = grasp_cases if operation.label == "POST /grasp" else cases

                @seed(random_seed)
                @settings(
                    max_examples=wanted,
                    deadline=None,
                    database=None,
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=list(HealthCheck),
                )
                @given(case=operation.as_strategy())
                def fuzz(case: schemathesis.Case) -> None:
                    nonlocal done
                    label = case.operation.label
                    try:
                        response = case.call_and_validate(base_url=served.url, checks=CHECKS, timeout=60)
                        statuses[f"{label} {response.status_code}"] += 1
                    except FailureGroup as group:
                        statuses[f"{label} failed-check"] += 1
                        failures.append({"operation": label, "failures": [type(f).__name__ for f in group.exceptions],
                                         "message": str(group)[:400]})  # fmt: skip
                    done += 1
                    if done % 100 == 0:
                        rss_mb.append((done, served.rss_mb()))

                fuzz()
            seconds = time.perf_counter() - start
            rss_mb.append((done, served.rss_mb()))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    server_errors = sum(n for key, n in statuses.items() if key.rsplit(" ", 1)[1].startswith("5"))
    after_100 = next(mb for n, mb in rss_mb if n >= 100)
    report = {
        "what": "schemathesis cases over HTTP against uvicorn on a copy of the shipped model store",
        "store": str(store),
        "seed": random_seed,
        "cases": done,
        "seconds": round(seconds, 1),
        "server_errors_5xx": server_errors,
        "failed_checks": len(failures),
        "statuses": dict(sorted(statuses.items())),
        "failures": failures[:50],
        "server_rss_mb": {
            "at_start": rss_mb[0][1],
            "after_100": after_100,
            "at_end": rss_mb[-1][1],
            "max_sampled": max(mb for _, mb in rss_mb),
            "samples_every_100_cases": rss_mb,
        },
        "machine": machine(),
    }
    return write_report(report, out)


def main(argv: list[str] | None = None) -> int:
    parser = benchmark_parser(__doc__, "reports/fuzz.json")
    parser.add_argument("--grasp-cases", type=int, default=6000)
    parser.add_argument("--cases", type=int, default=1000, help="cases for each other operation with inputs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    report = run(args.store, args.grasp_cases, args.cases, args.seed, args.out)
    print(
        f"{report['cases']} cases in {report['seconds']} s: {report['server_errors_5xx']} × 5xx, "
        f"{report['failed_checks']} failed checks; server RSS {report['server_rss_mb']['after_100']} MB after 100, "
        f"{report['server_rss_mb']['at_end']} MB at the end, max {report['server_rss_mb']['max_sampled']} MB"
    )
    print(f"wrote {args.out}")
    return 0 if report["server_errors_5xx"] == 0 and report["failed_checks"] == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
