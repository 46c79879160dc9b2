"""Persistence: SQLAlchemy 2.0 models and a session factory; migrations under migrations/."""

from .models import (
    Base,
    Case,
    CaseStatus,
    Diagnosis,
    DiagnosisFile,
    DiagnosisStatus,
    Result,
    Study,
    StudyStatus,
    StudyTag,
)
from .session import Database, make_engine, migrate

__all__ = [
    "Base",
    "Case",
    "CaseStatus",
    "Diagnosis",
    "DiagnosisFile",
    "DiagnosisStatus",
    "Result",
    "Study",
    "StudyStatus",
    "StudyTag",
    "Database",
    "make_engine",
    "migrate",
]
