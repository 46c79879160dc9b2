"""Property-based fuzzing: no request the API's own OpenAPI schema allows (or nearly allows) gets a 5xx.

A real uvicorn on a loopback port (the real ASGI stack, middleware included), the engine's
scenarios plus the fake one, no worker. Three passes, counted:

1. schemathesis, every operation of /openapi.json, schema-valid (positive) and schema-invalid
   (negative) requests; path ids are swapped for ids that exist about half the time, so the
   routes behind the 404 are fuzzed too; every response must conform to the schema: its status
   code is one the operation documents, its body validates against the documented schema (dates
   as RFC 3339 ``date-time``), and its headers and content type are those documented;
2. hypothesis, study specs aimed at the real scenarios: real parameter names, hostile values;
3. hypothesis, the pages (not in the schema) with existing and random ids and series names;
4. hypothesis, diagnosis uploads aimed at the engine's measured-data parser: real column names
   and units, hostile cells, odd JSON.

POST /diagnoses may answer 503 only while a module it needs (gelsweep.engine.diagnosis.measured,
.candidates) is not installed (gelsweep.api.diagnosis.engine_missing); those are counted apart.

GELSWEEP_FUZZ_EXAMPLES (default 80) is the hypothesis budget per operation and mode; the
default run sends ~1,500 requests in well under a minute. The run asserts >= 1,000.
"""

from __future__ import annotations

import json
import os
import threading
import time

import pytest

if os.environ.get("CI"):  # CI installs the test extra: a missing schemathesis is an error there
    import schemathesis
else:
    schemathesis = pytest.importorskip("schemathesis")
import httpx  # noqa: E402
from fake_scenario import FakeScenario  # noqa: E402
from hypothesis import HealthCheck, given  # noqa: E402
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from hypothesis.errors import Unsatisfiable  # noqa: E402

EXAMPLES = int(os.environ.get("GELSWEEP_FUZZ_EXAMPLES", "80"))
MIN_REQUESTS = 1000
FUZZ = hsettings(
    max_examples=EXAMPLES, deadline=None, database=None, derandomize=True, suppress_health_check=list(HealthCheck)
)
THROWAWAY = {"scenario": "fake", "sweep": {"cor": [0.2, 0.4]}, "seeds": 2}
SENT = {"n": 0, "by_status": {}, "engine_missing": 0}


def count(status: int) -> None:
    SENT["n"] += 1
    SENT["by_status"][status] = SENT["by_status"].get(status, 0) + 1


def engine_missing_503(method: str, path: str, r) -> bool:
    """A 503 from POST /diagnoses while the diagnosis engine is really missing here: expected, counted apart."""
    from gelsweep.api.diagnosis import engine_missing

    if not (r.status_code == 503 and method.upper() == "POST" and path.rstrip("/") == "/diagnoses"):
        return False
    if engine_missing() is None or "diagnosis engine is not installed" not in r.text:
        return False
    SENT["n"] += 1
    SENT["engine_missing"] += 1
    return True


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """(base url, app, existing ids) of a loopback uvicorn serving the app."""
    import uvicorn

    from gelsweep.api.main import create_app
    from gelsweep.api.registry import Registry
    from gelsweep.api.settings import Settings
    from gelsweep.engine import scenarios

    d = tmp_path_factory.mktemp("fuzz")
    settings = Settings(
        database_url=f"sqlite:///{d / 'fuzz.db'}",
        worker=False,
        engine_process=False,
        max_cases=200,
        max_body_bytes=100_000,
        events_poll_s=0.05,
        events_max_s=0.2,
    )  # a progress stream ends soon
    registry = Registry({**dict(scenarios.registry()), "fake": FakeScenario()})
    app = create_app(settings, registry)
    port = _free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="error", lifespan="on"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    url = f"http://127.0.0.1:{port}"
    t0 = time.monotonic()
    while not server.started:
        assert time.monotonic() - t0 < 30, "uvicorn did not start"
        time.sleep(0.02)
    with httpx.Client(base_url=url) as c:
        sid = c.post(
            "/studies", json={"scenario": "fake", "sweep": {"cor": [0.2, 0.4, 0.6]}, "seeds": 2, "tags": ["fuzz"]}
        ).json()["id"]
        sid2 = c.post("/studies", json={"scenario": "collision", "sweep": {"cor": [0.5]}}).json()["id"]
        # one finished case with a result, so the result and plot routes have something to render
        from gelsweep.api.worker import Worker

        w = Worker(app.state.db, settings.model_copy(update={"batch_size": 2}), Registry({"fake": FakeScenario()}))
        assert w.run_once()
    done_id, queued_id = _diagnoses(app)
    yield (
        url,
        app,
        {
            "study_id": [sid, sid2],
            "case_id": [f"{sid}-0000", f"{sid}-0005", f"{sid2}-0000"],
            "diagnosis_id": [done_id, queued_id],
            "name": ["report.md", "plots/fit.png", "compression", "fake"],
        },
    )
    server.should_exit = True
    thread.join(10)


def _diagnoses(app) -> tuple[str, str]:
    """A done diagnosis (result and report files, as the fake engine makes them) and a queued one, stored directly."""
    import fake_diagnosis

    from gelsweep.api.claims import claim_diagnosis, write_diagnosis
    from gelsweep.api.store import create_diagnosis
    from gelsweep.engine.jsonsafe import plain

    measured = fake_diagnosis.parse_measured(fake_diagnosis.CSV, "csv", "fuzz.csv")
    with app.state.db.session() as s:
        ids = [
            create_diagnosis(
                s,
                options={"seeds": 2},
                measured=measured.to_json(),
                fmt="csv",
                text=fake_diagnosis.CSV,
                source="fuzz.csv",
                device="cpu",
                engine_version="0",
            ).id
            for _ in range(2)
        ]
        d = claim_diagnosis(s, "fuzz", "cpu")

        class Opts:
            seeds, calibrate, seed_offset = 2, {}, 0

        result = fake_diagnosis.run_diagnosis(measured, Opts())
        import tempfile
        from pathlib import Path

        with tempfile.TemporaryDirectory() as tmp:
            paths = fake_diagnosis.write_report(plain(result), tmp)
            files = [
                (
                    Path(p).relative_to(tmp).as_posix(),
                    "image/png" if str(p).endswith(".png") else "text/plain",
                    Path(p).read_bytes(),
                )
                for p in paths
            ]
        assert write_diagnosis(s, d.id, d.claim_token, plain(result), files, None, 0.1)
    return ids[0], ids[1]


def test_fuzz_every_operation_of_the_openapi_schema(live):
    import requests
    from schemathesis.generation.modes import GenerationMode
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        response_headers_conformance,
        response_schema_conformance,
        status_code_conformance,
    )

    checks = [
        status_code_conformance,
        response_schema_conformance,
        content_type_conformance,
        response_headers_conformance,
    ]

    url, app, ids = live
    schema = schemathesis.openapi.from_dict(httpx.get(url + "/openapi.json").json())
    session = requests.Session()
    operations = [r.ok() for r in schema.get_all_operations()]
    assert len(operations) >= 9
    failures, skipped = [], []
    for op in operations:
        for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):

            @FUZZ
            @given(case=op.as_strategy(generation_mode=mode), pick=st.integers(0, 7))
            def one(case, pick):
                for name, known in ids.items():  # about half the time, an id that exists
                    if case.path_parameters and name in case.path_parameters and pick < 4:
                        case.path_parameters[name] = known[pick % len(known)]
                        if op.method.upper() == "DELETE":  # a throwaway study: the others' ids stay valid
                            case.path_parameters[name] = httpx.post(url + "/studies", json=THROWAWAY).json()["id"]
                r = case.call(base_url=url, session=session, timeout=30)
                if engine_missing_503(op.method, op.path, r):
                    return
                count(r.status_code)
                if r.status_code >= 500:
                    failures.append(f"{op.method.upper()} {op.path} -> {r.status_code}: {case.as_curl_command()}")
                assert r.status_code < 500, failures[-1]
                try:
                    case.validate_response(r, checks=checks)
                except AssertionError as e:  # the schema does not describe what the server answered
                    failures.append(f"{op.method.upper()} {op.path} -> {r.status_code}: {str(e)[:600]}")
                    raise

            try:
                one()
            except Unsatisfiable:  # nothing in this operation can be made schema-invalid (no parameters)
                assert mode == GenerationMode.NEGATIVE, op.path
                skipped.append(f"{op.method.upper()} {op.path}")
    assert not failures
    print(f"\nno negative requests possible for: {', '.join(skipped)}")


HOSTILE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.integers(min_value=2**63 - 2, max_value=2**80),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from([1e308, -1e308, 5e-324, 0, -1, 1, 0.5]),
    st.text(max_size=20),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=5), st.integers(), max_size=2),
)


def spec_strategy(registry):
    names = registry.names()

    def for_scenario(name):
        params = [p.name for p in registry.get(name).params] + ["nope"]
        axis = st.one_of(
            st.lists(HOSTILE, min_size=0, max_size=4),
            st.fixed_dictionaries({"start": HOSTILE, "stop": HOSTILE, "num": HOSTILE}),
            HOSTILE,
        )
        return st.fixed_dictionaries(
            {"scenario": st.just(name)},
            optional={
                "base": st.dictionaries(st.sampled_from(params), HOSTILE, max_size=4),
                "sweep": st.dictionaries(st.sampled_from(params), axis, max_size=2),
                "combine": st.sampled_from(["grid", "zip", "x"]),
                "seeds": HOSTILE,
                "name": st.text(max_size=30),
                "tags": st.lists(st.text(max_size=10), max_size=3),
            },
        )

    return st.sampled_from(names).flatmap(for_scenario)


def test_fuzz_study_specs_with_real_parameter_names(live):
    url, app, _ = live
    failures = []
    with httpx.Client(base_url=url, timeout=30) as c:

        @hsettings(FUZZ, max_examples=EXAMPLES * 5)
        @given(spec=spec_strategy(app.state.registry))
        def one(spec):
            r = c.post("/studies", json=spec)
            count(r.status_code)
            if r.status_code >= 500:
                failures.append(f"POST /studies {spec!r} -> {r.status_code} {r.text[:200]}")
            assert r.status_code < 500, failures[-1]
            assert r.status_code in (202, 422), (spec, r.status_code, r.text)

        one()
    assert not failures


def test_fuzz_pages(live):
    url, _, ids = live
    from urllib.parse import quote

    seg = st.one_of(
        st.sampled_from(ids["study_id"] + ids["case_id"]),
        st.text(min_size=1, max_size=20).map(lambda t: quote(t, safe="")),
    )
    dseg = st.one_of(
        st.sampled_from(ids["diagnosis_id"]), st.text(min_size=1, max_size=20).map(lambda t: quote(t, safe=""))
    )
    page = st.one_of(
        st.builds(lambda s: f"/ui/studies/{s}", seg),
        st.builds(lambda s: f"/ui/studies/{s}/curves.svg", seg),
        st.builds(lambda s, v: f"/ui/studies/{s}/metrics.svg?v={quote(v)}", seg, st.text(max_size=5)),
        st.builds(lambda s: f"/ui/cases/{s}", seg),
        st.builds(lambda s, t: f"/ui/cases/{s}/{t}.svg", seg, st.sampled_from(["stress_strain", "nope", "x"])),
        st.builds(lambda s: f"/ui/diagnoses/{s}", dseg),
        st.builds(lambda s: f"/ui/diagnoses/{s}/curves.svg", dseg),
        st.builds(lambda s: f"/diagnoses/{s}/report", dseg),
        st.builds(
            lambda s, n: f"/diagnoses/{s}/files/{n}",
            dseg,
            st.one_of(
                st.sampled_from(["report.md", "plots/fit.png", "../report.md", "plots/../report.md"]),
                st.text(min_size=1, max_size=20).map(lambda t: quote(t, safe="/")),
            ),
        ),
        st.builds(lambda e: "/?" + httpx.QueryParams({"error": e}).__str__(), st.text(max_size=40)),
        st.builds(lambda s: f"/ui/studies/{s}/metrics.json", seg),
        st.builds(lambda s: f"/ui/studies/{s}/events", seg),
        st.builds(
            lambda where, a, m, x: (
                f"/ui/compare{where}?" + str(httpx.QueryParams({"study": a, "metric": m, "param": x}))
            ),
            st.sampled_from(["", "/data.json"]),
            st.lists(st.one_of(st.sampled_from(ids["study_id"]), st.text(max_size=8)), max_size=3),
            st.one_of(st.sampled_from(["modulus_Pa", "measured_cor", "seed"]), st.text(max_size=8)),
            st.one_of(st.sampled_from(["cor", "friction", "nope"]), st.text(max_size=8)),
        ),
    )
    failures = []
    with httpx.Client(base_url=url, timeout=30) as c:

        @hsettings(FUZZ, max_examples=EXAMPLES * 2)
        @given(path=page, post=st.booleans())
        def one(path, post):
            action = ("/cancel", "/rerun")[len(path) % 2] if "/ui/studies/" in path else ""  # no delete: the ids stay
            target = path.replace(".svg", action).replace(".json", action).replace("/events", action).split("?")[0]
            r = c.post(target) if post and action and target.endswith(action) else c.get(path)
            count(r.status_code)
            if r.status_code >= 500:
                failures.append(f"{path} -> {r.status_code}")
            assert r.status_code < 500, failures[-1]

        one()
    assert not failures


MEASURED_COLUMNS = [
    "test_id",
    "test",
    "strain [-]",
    "strain [%]",
    "strain",
    "stress [kPa]",
    "stress_Pa",
    "stress [mPa]",
    "stress",
    "path",
    "time [s]",
    "platen_speed [mm/s]",
    "strain_rate [1/s]",
    "radius [mm]",
    "temperature_C",
    "porosity [%]",
    "nope [x]",
    "",
    "strain [-]",
]
CELLS = st.one_of(
    st.sampled_from(["0", "0.1", "-1", "1e400", "nan", "inf", "", "A", "loading", "unload", "1,5", '"']),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(max_size=6),
)


def measured_strategy():
    def csv_text(header, rows, sep):
        return "\n".join([sep.join(header), *(sep.join(r) for r in rows)]) + "\n"

    header = st.lists(st.sampled_from(MEASURED_COLUMNS), min_size=0, max_size=5)
    csv_body = header.flatmap(
        lambda h: st.builds(
            csv_text,
            st.just(h),
            st.lists(st.lists(CELLS, min_size=len(h), max_size=len(h)), max_size=8),
            st.sampled_from([",", ";", "\t"]),
        )
    )
    num = st.one_of(
        st.floats(allow_nan=False, allow_infinity=False), st.integers(-10, 10), st.text(max_size=3), st.none()
    )
    test = st.fixed_dictionaries(
        {},
        optional={
            "id": st.one_of(st.text(max_size=4), st.integers()),
            "strain": st.lists(num, max_size=6),
            "stress": st.lists(num, max_size=6),
            "units": st.dictionaries(
                st.sampled_from(["strain", "stress", "x"]), st.sampled_from(["-", "%", "kPa", "Pa", "?", ""])
            ),
            "path": st.lists(st.sampled_from(["loading", "unloading", "x"]), max_size=6),
            "conditions": st.dictionaries(st.sampled_from(["platen_speed", "radius", "nope"]), num, max_size=2),
        },
    )
    json_body = st.one_of(
        st.builds(lambda ts: json.dumps({"tests": ts}), st.lists(test, max_size=3)),
        st.builds(json.dumps, HOSTILE),
        st.text(max_size=30),
    )
    return st.one_of(
        st.tuples(st.just("csv"), csv_body),
        st.tuples(st.just("json"), json_body),
        st.tuples(st.sampled_from(["csv", "json"]), st.text(max_size=60)),
    )


def test_fuzz_diagnosis_uploads_against_the_measured_parser(live):
    url, _, _ = live
    failures = []
    options = st.one_of(
        st.just({}),
        st.fixed_dictionaries(
            {},
            optional={
                "seeds": HOSTILE,
                "calibrate": st.one_of(
                    HOSTILE,
                    st.dictionaries(st.sampled_from(["modulus", "x"]), st.lists(HOSTILE, max_size=3), max_size=2),
                ),
                "holdout": HOSTILE,
                "fixed": HOSTILE,
                "nope": HOSTILE,
            },
        ),
    )
    with httpx.Client(base_url=url, timeout=30) as c:

        @hsettings(FUZZ, max_examples=EXAMPLES * 3)
        @given(measured=measured_strategy(), options=options)
        def one(measured, options):
            fmt, text = measured
            r = c.post("/diagnoses", json={"measured": {"format": fmt, "text": text}, "options": options})
            if engine_missing_503("POST", "/diagnoses", r):
                return
            count(r.status_code)
            if r.status_code >= 500:
                failures.append(f"POST /diagnoses {fmt} {text!r} {options!r} -> {r.status_code} {r.text[:200]}")
            assert r.status_code in (201, 422), failures[-1] if failures else (r.status_code, r.text)

        one()
    assert not failures


def test_fuzzing_sent_enough_requests():
    """Runs last in this module: the three passes together sent at least MIN_REQUESTS requests."""
    if SENT["n"] == 0:
        pytest.skip("the fuzzing tests were deselected")
    print(
        f"\nfuzzing: {SENT['n']} requests, by status {dict(sorted(SENT['by_status'].items()))}, "
        f"{SENT['engine_missing']} answered 503 while the diagnosis engine is missing"
    )
    assert SENT["n"] >= MIN_REQUESTS or EXAMPLES < 60, SENT
    assert not any(s >= 500 for s in SENT["by_status"]), SENT
