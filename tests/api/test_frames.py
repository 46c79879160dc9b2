"""Tidy DataFrames from the client and Parquet export beside CSV and JSON."""

from __future__ import annotations

import io

import pytest

from gelsweep.api.client import Client

pd = pytest.importorskip("pandas", reason="the frames extra (pip install -e '.[test]')")
pytest.importorskip("pyarrow", reason="the frames extra (pip install -e '.[test]')")


@pytest.fixture
def api(client):
    c = Client("http://testserver")
    c.http = client
    return c


@pytest.fixture
def study(api, worker):
    sid = api.submit({"scenario": "fake", "sweep": {"cor": [0.2, 0.6]}, "seeds": 2})
    worker.run_once()
    assert api.wait(sid, progress=False, poll_s=0.01, timeout_s=5)["status"] == "done"
    return sid


def test_results_frame_one_row_per_case_units_in_names(api, study):
    df = api.results(study, as_frame=True)
    assert len(df) == 4 and df["case_id"].is_unique
    assert df.columns.is_unique
    # inputs carry their unit in brackets, metrics end in theirs, as in the CSV header
    assert {"cor [-]", "seed", "status", "modulus_Pa", "peak_stress_Pa", "wall_time_s"} <= set(df.columns)
    assert list(df.columns) == api.csv(study).splitlines()[0].split(",")
    assert df["modulus_Pa"].dtype.kind == "f"
    # fake: E = 1000 cor (1 + seed) [Pa]
    assert sorted(df["modulus_Pa"]) == [200.0, 400.0, 600.0, 1200.0]


def test_curves_frame_one_row_per_point(api, study):
    df = api.curves(study, as_frame=True)
    assert list(df.columns) == ["case_id", "strain [-]", "stress_Pa"]
    assert len(df) == 4 * 3 and df.groupby("case_id").size().tolist() == [3, 3, 3, 3]
    one = df[df["case_id"] == f"{study}-0002"]
    assert one["stress_Pa"].tolist() == [0.0, 6.0, 12.0]  # cor 0.6, seed 0: σ = 600 ε


def test_parquet_export_matches_the_frames(api, client, study):
    r = client.get(f"/studies/{study}/results", params={"format": "parquet"})
    assert r.status_code == 200 and r.headers["content-type"] == "application/vnd.apache.parquet"
    assert r.headers["content-disposition"].endswith('.parquet"')
    pd.testing.assert_frame_equal(pd.read_parquet(io.BytesIO(r.content)), api.results(study, as_frame=True))
    curves = pd.read_parquet(io.BytesIO(api.parquet(study, "stress_strain")))
    pd.testing.assert_frame_equal(curves, api.curves(study, as_frame=True))


def test_a_null_metric_is_nan_and_a_duplicated_header_is_refused():
    from gelsweep.api.frames import table_frame

    t = {
        "table": "cases",
        "columns": [
            {"name": "case_id", "unit": "-", "header": "case_id"},
            {"name": "modulus_Pa", "unit": "Pa", "header": "modulus_Pa"},
        ],
        "rows": [{"case_id": "a", "modulus_Pa": 1.5}, {"case_id": "b", "modulus_Pa": None}],
    }
    df = table_frame(t)
    assert df["modulus_Pa"].dtype.kind == "f" and df["modulus_Pa"].isna().tolist() == [False, True]
    t["columns"].append({"name": "modulus_Pa_2", "unit": "Pa", "header": "modulus_Pa"})
    with pytest.raises(ValueError, match="duplicated columns: modulus_Pa"):
        table_frame(t)
