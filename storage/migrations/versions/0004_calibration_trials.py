"""Calibration studies: the trials table, studies.calibration_state and studies.calibration_info (null for a
sweep).

Revision ID: 0004
Revises: 0003
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import context, op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    # a database made by create_all before schema migrations, by code that had them, has them
    inspector = None if context.is_offline_mode() else sa.inspect(op.get_bind())
    have = set() if inspector is None else {c["name"] for c in inspector.get_columns("studies")}
    if "calibration_state" not in have:
        with op.batch_alter_table("studies", schema=None) as batch_op:
            batch_op.add_column(sa.Column("calibration_state", sa.String(length=16), nullable=True))
            batch_op.create_index("ix_studies_calibration_state", ["calibration_state"], unique=False)
    if "calibration_info" not in have:
        with op.batch_alter_table("studies", schema=None) as batch_op:
            batch_op.add_column(sa.Column("calibration_info", sa.JSON(none_as_null=True), nullable=True))
    if inspector is None or not inspector.has_table("trials"):
        op.create_table(
            "trials",
            sa.Column("id", sa.Integer(), nullable=False),
            sa.Column("study_id", sa.Integer(), nullable=False),
            sa.Column("number", sa.Integer(), nullable=False),
            sa.Column("params", sa.JSON(), nullable=False),
            sa.Column("state", sa.String(length=16), nullable=False),
            sa.Column("misfit", sa.Float(), nullable=True),
            sa.Column("parts", sa.JSON(), nullable=False),
            sa.Column("reason", sa.Text(), nullable=True),
            sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
            sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
            sa.ForeignKeyConstraint(["study_id"], ["studies.id"]),
            sa.PrimaryKeyConstraint("id"),
            sa.UniqueConstraint("study_id", "number", name="uq_trials_study_number"),
        )
        op.create_index("ix_trials_study_id", "trials", ["study_id"], unique=False)


def downgrade() -> None:
    op.drop_index("ix_trials_study_id", table_name="trials")
    op.drop_table("trials")
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_column("calibration_info")
        batch_op.drop_index("ix_studies_calibration_state")
        batch_op.drop_column("calibration_state")
