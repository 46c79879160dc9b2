"""Measured compression curves: units → SI, several tests per file, paths, JSON, errors."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from gelsweep.engine.diagnosis.measured import (
    MeasuredDataError,
    MeasuredSet,
    MeasuredTest,
    load_measured,
    parse_measured,
    write_measured_csv,
)


def csv_text(*lines: str) -> str:
    return "\n".join(lines) + "\n"


# a two-test file in lab units: kPa, %, mm/s, mm
TWO_TESTS = csv_text(
    "# gel A, 2 % alginate",  # preamble comment
    "test_id,time [s],strain [%],stress [kPa],path,platen_speed [mm/s],radius [mm],notes",
    "A,0,0,0,loading,0.1,0.2,first",
    "A,1,5,1.5,loading,0.1,0.2,",
    "A,2,10,3.5,loading,0.1,0.2,",
    "B,0,0,0,load,0.2,,",
    "A,3,8,2.0,unloading,0.1,0.2,",
    "B,1,2,0.5,load,0.2,,",
    "B,2,4,1.25,load,0.2,,",
    "A,4,4,0.5,unload,,0.2,",
)


def test_units_to_si_and_several_tests(tmp_path):
    f = tmp_path / "gel.csv"
    f.write_text(TWO_TESTS)
    ms = load_measured(f)
    assert ms.source == "gel.csv"
    assert [t.id for t in ms.tests] == ["A", "B"]  # order of first appearance
    a, b = ms.by_id("A"), ms.by_id("B")
    # 0, 5, 10, 8, 4 % → 0, 0.05, 0.10, 0.08, 0.04 (file order kept, rows of B in between)
    np.testing.assert_allclose(a.strain, [0, 0.05, 0.10, 0.08, 0.04], rtol=1e-15)
    # 1.5 kPa → 1500 Pa, 3.5 kPa → 3500 Pa
    np.testing.assert_allclose(a.stress, [0, 1500, 3500, 2000, 500], rtol=1e-15)
    assert a.strain.dtype == np.float64 and a.stress.dtype == np.float64
    assert list(a.path) == ["loading", "loading", "loading", "unloading", "unloading"]
    # 0.1 mm/s → 1e-4 m/s; 0.2 mm → 2e-4 m; a blank cell = the test's value
    assert a.conditions == pytest.approx({"platen_speed": 1e-4, "radius": 2e-4}, rel=1e-15)
    # B: 0.2 mm/s → 2e-4 m/s, radius blank on every row → absent; "load" → loading
    assert b.conditions == pytest.approx({"platen_speed": 2e-4}, rel=1e-15)
    assert list(b.path) == ["loading"] * 3
    np.testing.assert_allclose(b.strain, [0, 0.02, 0.04])
    np.testing.assert_allclose(b.stress, [0, 500, 1250])
    assert a.max_strain == pytest.approx(0.10)
    assert len(ms) == 2 and [t.id for t in ms] == ["A", "B"]
    with pytest.raises(KeyError, match="C"):
        ms.by_id("C")


def test_loading_split():
    a = parse_measured(TWO_TESTS, "csv").by_id("A")
    la = a.loading()
    np.testing.assert_allclose(la.strain, [0, 0.05, 0.10])
    np.testing.assert_allclose(la.stress, [0, 1500, 3500])
    assert list(la.path) == ["loading"] * 3
    assert la.conditions == a.conditions and la.conditions is not a.conditions
    assert a.strain.size == 5  # the original keeps its unloading points
    assert la.max_strain == pytest.approx(0.10)


def test_suffix_units_and_single_test():
    # no test_id → one test "1"; no path → all loading; strain without a unit → fraction
    ms = parse_measured(
        csv_text(
            "strain,stress_Pa,platen_speed_mm_per_min,strain_rate_per_s,thickness_um,temperature_C",
            "0.0,0,6,0.01,500,37",
            "0.01,100,6,0.01,500,37",
            "0.02,250,6,0.01,500,37",
        ),
        "csv",
    )
    (t,) = ms.tests
    assert t.id == "1" and list(t.path) == ["loading"] * 3
    np.testing.assert_allclose(t.strain, [0, 0.01, 0.02])
    np.testing.assert_allclose(t.stress, [0, 100, 250])
    # 6 mm/min = 6e-3 m / 60 s → 1e-4 m/s; 500 µm → 5e-4 m; temperature stays in °C
    assert t.conditions == pytest.approx(
        {"platen_speed": 1e-4, "strain_rate": 0.01, "thickness": 5e-4, "temperature_C": 37.0}, rel=1e-15
    )


@pytest.mark.parametrize(
    "header, value, key, expected",
    [
        ("stress [MPa]", "0.002", "stress", 2000.0),  # 0.002 MPa → 2000 Pa
        ("stress [N/mm^2]", "0.002", "stress", 2000.0),  # N/mm² = MPa
        ("stress [N/m^2]", "2000", "stress", 2000.0),
        ("stress (kPa)", "2", "stress", 2000.0),
        ("platen_speed [um/s]", "100", "platen_speed", 1e-4),  # 100 µm/s → 1e-4 m/s
        ("platen_speed [µm/s]", "100", "platen_speed", 1e-4),
        ("platen_speed_m_per_s", "1e-4", "platen_speed", 1e-4),
        ("platen speed [mm/min]", "6", "platen_speed", 1e-4),  # 6 mm/min → 1e-4 m/s
        ("strain_rate [s^-1]", "0.01", "strain_rate", 0.01),
        ("strain_rate [%/s]", "1", "strain_rate", 0.01),  # 1 %/s → 0.01 1/s
        ("radius [µm]", "200", "radius", 2e-4),  # 200 µm → 2e-4 m
        ("width [m]", "0.02", "width", 0.02),
        ("height_mm", "10", "height", 0.01),  # 10 mm → 0.01 m
        ("temperature [K]", "310.15", "temperature_C", 37.0),  # 310.15 K → 37 °C
        ("relative_humidity [%]", "50", "relative_humidity", 0.5),  # 50 % → 0.5
        ("normal_stress [kPa]", "0.09", "seating_stress", 90.0),  # a shear test's normal stress
        ("seating_stress_Pa", "30", "seating_stress", 30.0),
    ],
)
def test_unit_table(header, value, key, expected):
    rows = ["strain [mm/mm]," + ("stress [Pa]," if key != "stress" else "") + header]
    for e, s in ((0.0, 1.0), (0.01, 2.0), (0.02, 3.0)):
        rows.append(
            f"{e}," + (f"{s}," if key != "stress" else "") + (value if key != "stress" else str(float(value) * s))
        )
    t = parse_measured(csv_text(*rows), "csv").tests[0]
    if key == "stress":
        np.testing.assert_allclose(t.stress, [expected * s for s in (1, 2, 3)], rtol=1e-12)
    else:
        assert t.conditions[key] == pytest.approx(expected, rel=1e-12)


def test_semicolon_delimiter_and_blank_lines():
    t = parse_measured("strain [%];stress [kPa]\n\n0;0\n1;1\n\n2;2,5\n".replace("2,5", "2.5"), "csv").tests[0]
    np.testing.assert_allclose(t.strain, [0, 0.01, 0.02])
    np.testing.assert_allclose(t.stress, [0, 1000, 2500])


def test_csv_round_trip(tmp_path):
    ms = parse_measured(TWO_TESTS, "csv", source="gel.csv")
    out = write_measured_csv(ms, tmp_path / "si.csv")
    assert out == tmp_path / "si.csv"
    header = out.read_text().splitlines()[0]
    assert header == "test_id,path,strain [-],stress [Pa],platen_speed [m/s],radius [m]"
    back = load_measured(out)
    assert [t.id for t in back] == [t.id for t in ms]
    for t0, t1 in zip(ms, back):
        np.testing.assert_array_equal(t0.strain, t1.strain)  # repr → bit for bit
        np.testing.assert_array_equal(t0.stress, t1.stress)
        assert list(t0.path) == list(t1.path)
        assert t0.conditions == t1.conditions


def test_round_trip_temperature_and_humidity(tmp_path):
    t = MeasuredTest("x", [0, 0.1, 0.2], [0, 10, 20], conditions={"temperature_C": 25.0, "relative_humidity": 0.4})
    back = load_measured(write_measured_csv(MeasuredSet([t]), tmp_path / "t.csv")).tests[0]
    assert back.conditions == {"temperature_C": 25.0, "relative_humidity": 0.4}


def test_json_round_trip():
    ms = parse_measured(TWO_TESTS, "csv")
    doc = ms.to_json()
    back = parse_measured(json.dumps(doc), "json")
    for t0, t1 in zip(ms, back):
        assert t0.id == t1.id
        np.testing.assert_array_equal(t0.strain, t1.strain)
        np.testing.assert_array_equal(t0.stress, t1.stress)
        assert list(t0.path) == list(t1.path)
        assert t0.conditions == t1.conditions
    assert doc["units"]["stress"] == "Pa" and doc["units"]["platen_speed"] == "m/s"


def test_json_both_shapes_and_unit_override(tmp_path):
    tests = [
        {
            "id": "A",
            "strain": [0, 5, 10, 6],
            "stress": [0, 1.5, 3.0, 1.0],
            "path": ["loading", "loading", "loading", "unloading"],
            "conditions": {"platen_speed": 0.1},
        },
        # overrides the top-level stress unit; id defaults to the position ("2")
        {"units": {"stress": "Pa"}, "strain": [0, 1, 2], "stress": [0, 100, 200], "conditions": {"radius": 0.2}},
    ]
    wrapped = {"units": {"strain": "%", "stress": "kPa", "platen_speed": "mm/s", "radius": "mm"}, "tests": tests}
    f = tmp_path / "m.json"
    f.write_text(json.dumps(wrapped))
    ms = load_measured(f)
    a, b = ms.tests
    assert (a.id, b.id) == ("A", "2")
    np.testing.assert_allclose(a.strain, [0, 0.05, 0.10, 0.06])  # 5 % → 0.05
    np.testing.assert_allclose(a.stress, [0, 1500, 3000, 1000])  # 1.5 kPa → 1500 Pa
    assert list(a.loading().strain) == pytest.approx([0, 0.05, 0.10])
    assert a.conditions == pytest.approx({"platen_speed": 1e-4})  # 0.1 mm/s → 1e-4 m/s
    np.testing.assert_allclose(b.stress, [0, 100, 200])  # Pa, not kPa
    np.testing.assert_allclose(b.strain, [0, 0.01, 0.02])
    assert b.conditions == pytest.approx({"radius": 2e-4})
    assert list(b.path) == ["loading"] * 3

    # a bare list: units per test
    bare = [{"id": 7, "units": {"strain": "-", "stress": "MPa"}, "strain": [0, 0.1, 0.2], "stress": [0, 0.001, 0.002]}]
    (t,) = parse_measured(json.dumps(bare), "json").tests
    assert t.id == "7"
    np.testing.assert_allclose(t.stress, [0, 1000, 2000])


def test_error_message_format():
    e = MeasuredDataError("stress", "not a number")
    assert str(e) == "stress: not a number" and e.field == "stress" and e.reason == "not a number"
    assert isinstance(e, ValueError)
    with pytest.raises(MeasuredDataError) as info:
        parse_measured(csv_text("test_id,strain,stress [Pa]", "A,0,0", "A,0.1,abc", "A,0.2,2"), "csv", source="d.csv")
    assert str(info.value) == "d.csv: test 'A': row 3: stress: not a number ('abc')"
    assert (info.value.source, info.value.test_id, info.value.row) == ("d.csv", "A", 3)
    again = pickle.loads(pickle.dumps(info.value))
    assert str(again) == str(info.value)


GOOD = ["0,0", "0.1,10", "0.2,20"]


@pytest.mark.parametrize(
    "text, field, word",
    [
        ("", "file", "empty"),
        ("\n# only a comment\n\n", "file", "empty"),
        ("strain,stress [Pa]\n", "file", "no data"),
        (csv_text("strain [-],force [N]", *GOOD), "stress", "missing"),
        (csv_text("displacement [mm],stress [Pa]", *GOOD), "strain", "missing"),
        (csv_text("strain,stress", *GOOD), "stress", "no unit in the header"),
        (csv_text("strain,stress [psi]", *GOOD), "stress", "unknown"),
        (csv_text("strain,stress_psi", *GOOD), "stress", "kPa"),  # lists the accepted units
        (csv_text("strain,stress [mPa]", *GOOD), "stress", "millipascal"),
        (csv_text("strain [mm],stress [Pa]", *GOOD), "strain", "unknown"),
        (
            csv_text("strain,stress [Pa],platen_speed [furlong/s]", "0,0,1", "0.1,1,1", "0.2,2,1"),
            "platen_speed",
            "unknown",
        ),
        (csv_text("strain,stress [Pa],platen_speed", "0,0,1", "0.1,1,1", "0.2,2,1"), "platen_speed", "no unit"),
        (csv_text("strain,stress [Pa],radius [in]", "0,0,1", "0.1,1,1", "0.2,2,1"), "radius", "unknown"),
        (csv_text("strain,stress [Pa],stress_kPa", "0,0,0", "0.1,1,1", "0.2,2,2"), "stress", "duplicate"),
        (csv_text("strain,strain,stress [Pa]", "0,0,0", "0.1,0.1,1", "0.2,0.2,2"), "strain", "duplicate"),
        (csv_text("strain,stress [Pa]", "0,0", "0.1,x", "0.2,2"), "stress", "not a number"),
        (csv_text("strain,stress [Pa]", "0,0", "0.1,nan", "0.2,2"), "stress", "not finite"),
        (csv_text("strain,stress [Pa]", "0,0", "inf,1", "0.2,2"), "strain", "not finite"),
        (csv_text("strain,stress [Pa]", "0,0", ",1", "0.2,2"), "strain", "empty"),
        (csv_text("strain,stress [Pa]", "0,0", "0.1,1"), "strain", "at least 3"),
        (
            csv_text("strain,stress [Pa],path", "0,0,loading", "0.1,1,loading", "0.2,2,unloading"),
            "strain",
            "at least 3",
        ),
        (csv_text("strain,stress [Pa]", "0,0", "0.1,1", "0.1,2"), "strain", "strictly increasing"),
        (csv_text("strain,stress [Pa]", "0,0", "0.2,1", "0.1,2"), "strain", "strictly increasing"),
        (
            csv_text(
                "strain,stress [Pa],path",
                "0,0,loading",
                "0.1,1,loading",
                "0.2,2,loading",
                "0.15,1,unloading",
                "0.16,1,unloading",
            ),
            "strain",
            "unloading strain increases",
        ),
        (csv_text("strain,stress [Pa]", "-0.01,0", "0.1,1", "0.2,2"), "strain", "negative"),
        (csv_text("strain,stress [Pa]", "0,0", "0.1,-1", "0.2,-2"), "stress", "positive"),
        (csv_text("strain,stress [Pa],path", "0,0,loading", "0.1,1,up", "0.2,2,loading"), "path", "unknown value"),
        (csv_text("test_id,strain,stress [Pa]", "A,0,0", ",0.1,1", "A,0.2,2"), "test_id", "empty"),
        (
            csv_text("test_id,strain,stress [Pa],platen_speed [mm/s]", "A,0,0,0.1", "A,0.1,1,0.1", "A,0.2,2,0.2"),
            "platen_speed",
            "not constant",
        ),
    ],
)
def test_csv_errors(text, field, word):
    with pytest.raises(MeasuredDataError) as info:
        parse_measured(text, "csv", source="bad.csv")
    msg = str(info.value)
    assert info.value.field == field
    assert f"{field}: " in msg and word in msg and msg.startswith("bad.csv: ")


def test_condition_error_names_test_and_row():
    text = csv_text(
        "test,strain,stress [Pa],radius [mm]",
        "T1,0,0,0.2",
        "T1,0.1,1,0.2",
        "T1,0.2,2,0.2",
        "T2,0,0,0.3",
        "T2,0.1,1,0.3",
        "T2,0.2,2,0.4",
    )
    with pytest.raises(MeasuredDataError, match=r"test 'T2': row 7: radius: not constant"):
        parse_measured(text, "csv")


def test_unknown_columns_ignored():
    t = parse_measured(
        csv_text("sample,strain,stress [Pa],force [N],comment", "x,0,0,1,a", "x,0.1,1,2,", "x,0.2,2,3,b"), "csv"
    ).tests[0]
    assert t.conditions == {}
    np.testing.assert_allclose(t.stress, [0, 1, 2])


def j(*tests, units=None) -> str:
    return json.dumps({"units": units or {"stress": "Pa"}, "tests": list(tests)})


OK = {"strain": [0, 0.1, 0.2], "stress": [0, 1, 2]}


@pytest.mark.parametrize(
    "text, field, word",
    [
        ("", "file", "empty"),
        ("{not json", "file", "JSON"),
        ('"a string"', "file", "expected"),
        ('{"units": {}}', "tests", "missing"),
        ("[]", "tests", "empty"),
        ("[1]", "tests", "not an object"),
        (j({"stress": [0, 1, 2]}), "strain", "missing"),
        (j({"strain": [0, 0.1, 0.2]}), "stress", "missing"),
        (j({"strain": "0,1", "stress": [0, 1]}), "strain", "not a list"),
        (json.dumps([OK]), "stress", "no unit"),
        (j(OK, units={"stress": "bar"}), "stress", "unknown"),
        (j({**OK, "units": {"strain": "inch"}}), "strain", "unknown"),
        (j({"strain": [0, 0.1, 0.2], "stress": [0, 1]}), "stress", "values but strain has"),
        (j({"strain": [0, 0.1, 0.2], "stress": [0, None, 2]}), "stress", "not a number"),
        (j({"strain": [0, 0.1, 0.2], "stress": [0, "1", 2]}), "stress", "not a number"),
        (j({"strain": [0, 0.1, 0.2], "stress": [0, True, 2]}), "stress", "not a number"),
        (j({"strain": [0, 0.1], "stress": [0, 1]}), "strain", "at least 3"),
        (j({"strain": [0, 0.2, 0.1], "stress": [0, 1, 2]}), "strain", "strictly increasing"),
        (j({"strain": [0, -0.1, 0.2], "stress": [0, 1, 2]}), "strain", "negative"),
        (j({**OK, "path": ["loading"] * 2}), "path", "one per point"),
        (j({**OK, "path": ["loading", "loading", "sideways"]}), "path", "unknown value"),
        (
            j(
                {
                    "strain": [0, 0.1, 0.2, 0.1, 0.15],
                    "stress": [0, 1, 2, 1, 0],
                    "path": ["loading"] * 3 + ["unloading"] * 2,
                }
            ),
            "strain",
            "unloading strain increases",
        ),
        (j({**OK, "conditions": {"platen_speed": 0.1}}), "platen_speed", "no unit"),
        (j({**OK, "conditions": {"platen_sped": 0.1}}), "platen_sped", "unknown condition"),
        (j({**OK, "conditions": {"radius": "big"}}, units={"stress": "Pa", "radius": "mm"}), "radius", "not a number"),
        (j({**OK, "conditions": []}), "conditions", "not an object"),
        (j({**OK, "id": "A"}, {**OK, "id": "A"}), "id", "duplicate"),
    ],
)
def test_json_errors(text, field, word):
    with pytest.raises(MeasuredDataError) as info:
        parse_measured(text, "json", source="bad.json")
    msg = str(info.value)
    assert info.value.field == field
    assert f"{field}: " in msg and word in msg and msg.startswith("bad.json: ")


def test_json_point_in_message():
    with pytest.raises(MeasuredDataError, match=r"test 'A': point 2: stress: not a number \(null\)"):
        parse_measured(j({"id": "A", "strain": [0, 0.1, 0.2], "stress": [0, None, 2]}), "json")


def test_load_measured_file_errors(tmp_path):
    with pytest.raises(MeasuredDataError, match="file: unknown extension"):
        load_measured(tmp_path / "data.txt")
    with pytest.raises(MeasuredDataError, match="file: not found"):
        load_measured(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(MeasuredDataError, match=r"^empty\.csv: file: empty"):
        load_measured(tmp_path / "empty.csv")
    with pytest.raises(MeasuredDataError, match="file: unknown format"):
        parse_measured("x", "xlsx")


def test_cp1252_micro_sign(tmp_path):
    f = tmp_path / "win.csv"
    f.write_bytes("strain,stress [Pa],radius [\u00b5m]\n0,0,200\n0.1,1,200\n0.2,2,200\n".encode("cp1252"))
    assert load_measured(f).tests[0].conditions["radius"] == pytest.approx(2e-4)


def test_measured_test_coerces():
    t = MeasuredTest("a", [0, 1], [0, 2])
    assert t.strain.dtype == np.float64 and list(t.path) == ["loading", "loading"]
    with pytest.raises(MeasuredDataError, match="stress"):
        MeasuredTest("a", [0, 1], [0])
    with pytest.raises(MeasuredDataError, match="path"):
        MeasuredTest("a", [0, 1], [0, 1], ["loading", "load"])
