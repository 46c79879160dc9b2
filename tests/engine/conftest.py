"""Shared helpers for engine tests: devices, and a scenario-free runner for small worlds."""

from __future__ import annotations

import numpy as np
import pytest


def available_devices() -> list[str]:
    import warp as wp

    wp.config.quiet = True
    devs = ["cpu"]
    if wp.is_cuda_available():
        devs.append("cuda")
    return devs


DEVICES = available_devices()


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param
