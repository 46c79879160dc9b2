"""measured quantities get their own metric names: porosity → porosity_reached, particles →
particle_count, water_content → water_content_used in stored results

A metric named as a parameter replaced the input in the per-case tables (JSON, client,
DataFrame) and doubled its CSV column; results stored before the rename are renamed here.

Revision ID: 0003_metric_names
Revises: 0002
Create Date: 2026-12-17 21:40:00
"""

import sqlalchemy as sa
from alembic import op

revision = "0003_metric_names"
down_revision = "0002"
branch_labels = None
depends_on = None

# old metric name → new; the same in engine/scenarios (compression, repose, extrusion)
RENAMES = {"porosity": "porosity_reached", "particles": "particle_count", "water_content": "water_content_used"}

results = sa.table("results", sa.column("case_id", sa.String), sa.column("metrics", sa.JSON))


def _rename(mapping: dict[str, str]) -> None:
    conn = op.get_bind()
    # only rows that may hold an old name are read (a text match on the JSON; the exact key
    # test is below), so a large store is not rewritten
    text = sa.cast(results.c.metrics, sa.Text)
    hit = sa.or_(*(text.like(f'%"{old}"%') for old in mapping))
    for case_id, metrics in conn.execute(sa.select(results.c.case_id, results.c.metrics).where(hit)).all():
        if not isinstance(metrics, dict) or not any(old in metrics for old in mapping):
            continue
        # a name already taken (a row written after the engine's rename) is kept as it is
        renamed = {mapping.get(k, k) if mapping.get(k, k) not in metrics else k: v for k, v in metrics.items()}
        conn.execute(results.update().where(results.c.case_id == case_id).values(metrics=renamed))


def upgrade() -> None:
    _rename(RENAMES)


def downgrade() -> None:
    _rename({new: old for old, new in RENAMES.items()})
