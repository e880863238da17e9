"""A held job's review deadline: one not released by `review_by` is cancelled

A method-irmkg job held for review gets `review_by` (its `review_within_s`, or IRMKG_JOB_REVIEW_WITHIN_S, after
it was held); past it, the job is cancelled with a job.cancelled webhook (reason review_expired). Jobs held
before this migration have none and wait until released or cancelled, as they did.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-25 07:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0011'
down_revision = '0010'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('review_by', sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_column('review_by')
