"""The index every sweep reads the running attempts from: attempts (outcome, heartbeat_at), so that
finding the stale ones does not read every attempt ever made.

Revision ID: 0005
Revises: 0004
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import context, op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None

INDEX = "ix_attempts_outcome_heartbeat"


def upgrade() -> None:
    # a database made by create_all from these models, before it was stamped, has it already
    if not context.is_offline_mode():
        if INDEX in {i["name"] for i in sa.inspect(op.get_bind()).get_indexes("attempts")}:
            return
    op.create_index(INDEX, "attempts", ["outcome", "heartbeat_at"], unique=False)


def downgrade() -> None:
    op.drop_index(INDEX, table_name="attempts")
