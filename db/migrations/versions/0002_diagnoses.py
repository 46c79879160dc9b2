"""diagnoses (measured-data analyses, leased like cases) and their report files

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 05:41:15.640367
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "diagnoses",
        sa.Column("id", sa.String(length=32), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("options", sa.JSON(), nullable=False),
        sa.Column("measured", sa.JSON(), nullable=False),
        sa.Column("measured_format", sa.String(length=8), nullable=False),
        sa.Column("measured_text", sa.Text(), nullable=False),
        sa.Column("measured_source", sa.String(length=200), nullable=False),
        sa.Column("device", sa.String(length=16), nullable=True),
        sa.Column("engine_version", sa.String(length=32), nullable=False),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("cause", sa.String(length=200), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("report_error", sa.Text(), nullable=True),
        sa.Column("progress", sa.Float(), nullable=False),
        sa.Column("progress_message", sa.String(length=500), nullable=False),
        sa.Column("lease_owner", sa.String(length=120), nullable=True),
        sa.Column("claim_token", sa.String(length=32), nullable=True),
        sa.Column("heartbeat_at", sa.DateTime(), nullable=True),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("wall_time_s", sa.Float(), nullable=True),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("updated_at", sa.DateTime(), nullable=False),
        sa.Column("started_at", sa.DateTime(), nullable=True),
        sa.Column("finished_at", sa.DateTime(), nullable=True),
        sa.PrimaryKeyConstraint("id"),
    )
    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.create_index("ix_diagnoses_claim", ["status", "created_at"], unique=False)
        batch_op.create_index(batch_op.f("ix_diagnoses_claim_token"), ["claim_token"], unique=False)
        batch_op.create_index(batch_op.f("ix_diagnoses_created_at"), ["created_at"], unique=False)

    op.create_table(
        "diagnosis_files",
        sa.Column("diagnosis_id", sa.String(length=32), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("media_type", sa.String(length=64), nullable=False),
        sa.Column("size", sa.Integer(), nullable=False),
        sa.Column("content", sa.LargeBinary(), nullable=False),
        sa.ForeignKeyConstraint(["diagnosis_id"], ["diagnoses.id"], ondelete="CASCADE"),
        sa.PrimaryKeyConstraint("diagnosis_id", "name"),
    )


def downgrade() -> None:
    op.drop_table("diagnosis_files")
    with op.batch_alter_table("diagnoses", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_diagnoses_created_at"))
        batch_op.drop_index(batch_op.f("ix_diagnoses_claim_token"))
        batch_op.drop_index("ix_diagnoses_claim")

    op.drop_table("diagnoses")
