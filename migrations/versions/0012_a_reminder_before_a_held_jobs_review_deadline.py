"""A reminder before a held job's review deadline

A held job with a `review_by` further off than IRMKG_JOB_REVIEW_REMIND_S gets `review_remind_at`, that long
before its deadline: then a job.review_due webhook goes out, once, and the column is cleared. Jobs held before
this migration get no reminder; their deadline and its job.cancelled stay as they were.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-25 09:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0012'
down_revision = '0011'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('review_remind_at', sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_column('review_remind_at')
