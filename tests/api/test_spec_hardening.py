"""Spec validation edge cases: exact range end points, lone surrogates in free text."""

from __future__ import annotations

import pytest

from gelsweep.api.spec import axis_values


@pytest.mark.parametrize("start", [0.1, 0.2])
def test_range_axis_end_points_are_exact_for_every_num(start):
    for num in range(2, 2001):
        v = axis_values("cor", {"start": start, "stop": 1.0, "num": num})
        assert len(v) == num
        assert v[0] == start and v[-1] == 1.0, num
        assert all(start <= x <= 1.0 for x in v), num
        assert all(a < b for a, b in zip(v, v[1:])), num


def test_a_range_up_to_a_bound_is_accepted(client):
    r = client.post("/studies", json={"scenario": "fake", "sweep": {"cor": {"start": 0.2, "stop": 1.0, "num": 4}}})
    assert r.status_code == 202, r.text


SURROGATE = "\\ud800"  # a JSON escape of a lone surrogate: valid JSON text, no Unicode character
STUDY_BODIES = {
    ("name",): f'{{"scenario": "fake", "name": "{SURROGATE}"}}',
    ("tags", 0): f'{{"scenario": "fake", "tags": ["{SURROGATE}"]}}',
    ("base", "<key>"): f'{{"scenario": "fake", "base": {{"{SURROGATE}": 1}}}}',
    ("base", "cor"): f'{{"scenario": "fake", "base": {{"cor": "{SURROGATE}"}}}}',
    ("sweep", "cor", 0): f'{{"scenario": "fake", "sweep": {{"cor": ["{SURROGATE}"]}}}}',
    ("<key>",): f'{{"scenario": "fake", "{SURROGATE}": 1}}',
    ("scenario",): f'{{"scenario": "{SURROGATE}"}}',
}
DIAGNOSIS_BODIES = {
    ("measured", "text"): f'{{"measured": {{"format": "csv", "text": "{SURROGATE}"}}}}',
    ("measured", "source"): f'{{"measured": {{"format": "csv", "text": "a", "source": "{SURROGATE}"}}}}',
    (
        "options",
        "holdout",
    ): f'{{"measured": {{"format": "csv", "text": "a"}}, "options": {{"holdout": "{SURROGATE}"}}}}',
    ("<key>",): f'{{"measured": {{"format": "csv", "text": "a"}}, "{SURROGATE}": 1}}',
}


@pytest.mark.parametrize(
    "path,body",
    [("/studies", b) for b in STUDY_BODIES.values()] + [("/diagnoses", b) for b in DIAGNOSIS_BODIES.values()],
)
def test_a_lone_surrogate_in_any_free_text_field_is_a_422_naming_it(client, path, body):
    loc = {**{v: k for k, v in STUDY_BODIES.items()}, **{v: k for k, v in DIAGNOSIS_BODIES.items()}}[body]
    r = client.post(path, content=body.encode(), headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert [tuple(e["loc"]) for e in r.json()["detail"]] == [("body", *loc)]
    assert "lone surrogate" in r.json()["detail"][0]["msg"]
    assert client.get("/studies").json()["count"] == 0  # nothing stored
