"""POST /diagnoses with the engine's real measured-data parser (gelsweep.engine.diagnosis.measured): SI stored, 422 names the column."""

import pytest

pytest.importorskip("gelsweep.engine.diagnosis.measured")

CSV = "test_id,strain [%],stress [kPa]\n" + "".join(
    f"{t},{e},{k * e / 10}\n" for t, k in (("A", 1.0), ("B", 1.2)) for e in (0, 2, 4, 6, 8)
)


def post(client, text, fmt="csv", **options):
    return client.post(
        "/diagnoses", json={"measured": {"format": fmt, "text": text, "source": "lab.csv"}, "options": options}
    )


def test_real_parser_accepts_lab_units_and_the_store_keeps_si(client):
    r = post(client, CSV)
    assert r.status_code == 201, r.text
    did = r.json()["id"]
    m = client.get(f"/diagnoses/{did}/measured").json()
    assert [t["id"] for t in m["tests"]] == ["A", "B"]
    assert m["tests"][0]["strain"] == pytest.approx([0.0, 0.02, 0.04, 0.06, 0.08])  # % → fraction
    assert m["tests"][0]["stress"] == pytest.approx([0.0, 200.0, 400.0, 600.0, 800.0])  # kPa → Pa
    assert post(client, CSV.replace("test_id,", "test_id,", 1), fmt="json").status_code == 422


def test_real_parser_errors_name_the_column_test_and_row(client):
    r = post(client, CSV.replace("stress [kPa]", "stress [furlong]"))
    assert r.status_code == 422
    (e,) = r.json()["detail"]
    assert e["loc"] == ["body", "measured", "stress"] and "furlong" in e["msg"]
    bad = CSV.replace("A,4,0.4", "A,4,abc")
    (e,) = post(client, bad).json()["detail"]
    assert e["loc"] == ["body", "measured", "stress"] and e["ctx"]["test_id"] == "A" and e["ctx"]["row"] == 4
    assert "test 'A': row 4: not a number" in e["msg"]
