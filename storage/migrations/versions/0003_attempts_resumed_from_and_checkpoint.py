"""Where an attempt resumed from and its newest checkpoint (resumable cases): attempts.resumed_from,
attempts.checkpoint, JSON, null for attempts made before.

Revision ID: 0003
Revises: 0002
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import context, op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


COLUMNS = ("resumed_from", "checkpoint")


def upgrade() -> None:
    # a database made by create_all before schema migrations, by code that had the columns, has them
    have = set() if context.is_offline_mode() else {
        c["name"] for c in sa.inspect(op.get_bind()).get_columns("attempts")}
    with op.batch_alter_table("attempts", schema=None) as batch_op:
        for name in COLUMNS:
            if name not in have:
                batch_op.add_column(sa.Column(name, sa.JSON(none_as_null=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("attempts", schema=None) as batch_op:
        for name in reversed(COLUMNS):
            batch_op.drop_column(name)
