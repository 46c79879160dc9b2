"""Study specs: their model and expansion live in ``gelsweep.engine.spec`` (the CLI runs the same specs);
here the service's own request bodies beside them.

Errors are :class:`SpecError` with the field's path (``["sweep", "cor", 2]``) and reason.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from gelsweep.engine.spec import (  # noqa: F401  (the service's names for them)
    CaseSpec,
    LoneSurrogate,
    RangeAxis,
    Scalar,
    SpecError,
    StudySpec,
    UnicodeBody,
    axis_length,
    axis_values,
    count_cases,
    expand,
    locate,
    lone_surrogate,
)


class MeasuredUpload(BaseModel):
    """Measured compression curves, as a file's text; the engine's parser reads them (units in the columns)."""

    model_config = ConfigDict(extra="forbid")
    format: Literal["csv", "json"] = Field(description="how ``text`` is written")
    text: str = Field(description="the file's content")
    source: str = Field("upload", max_length=200, description="a name for messages and the report (the file name)")


class DiagnosisRequest(UnicodeBody):
    """A diagnosis: measured curves and the options of the analysis (see gelsweep.engine.diagnosis.DiagnosisOptions)."""

    model_config = ConfigDict(extra="forbid")
    measured: MeasuredUpload
    options: dict[str, Any] = Field(default_factory=dict, description="DiagnosisOptions fields: calibrate, seeds, ...")
    device: str | None = Field(
        None,
        pattern="^(cpu|cuda(:[0-9]+)?)$",
        description="run only on a worker of this device (cuda: any CUDA device); none: any worker",
    )
