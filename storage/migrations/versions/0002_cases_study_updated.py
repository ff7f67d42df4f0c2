"""The index a study's version is read from: cases (study_id, updated_at).

Revision ID: 0002
Revises: 0001
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import context, op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None

INDEX = "ix_cases_study_updated"


def upgrade() -> None:
    # a database made by create_all after the release, before schema migrations, has it already
    if not context.is_offline_mode() and INDEX in {i["name"] for i in sa.inspect(op.get_bind()).get_indexes("cases")}:
        return
    op.create_index(INDEX, "cases", ["study_id", "updated_at"], unique=False)


def downgrade() -> None:
    op.drop_index(INDEX, table_name="cases")
