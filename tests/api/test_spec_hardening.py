"""Spec validation edge cases: exact range end points, lone surrogates in free text."""

from __future__ import annotations

import pytest

from api.spec import axis_values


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
