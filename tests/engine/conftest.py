"""Shared helpers for engine tests: devices, and a scenario-free runner for small worlds."""

from __future__ import annotations

import pytest


def available_devices() -> list[str]:
    """Every device this machine has; GELSWEEP_TEST_DEVICES=cuda (comma list) narrows it."""
    import os

    import warp as wp

    wp.config.quiet = True
    devs = ["cpu"]
    if wp.is_cuda_available():
        devs.append("cuda")
    only = os.environ.get("GELSWEEP_TEST_DEVICES")
    if only:
        devs = [d for d in devs if d in only.split(",")]
    return devs


DEVICES = available_devices()


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
