"""Jobs held for review: a method-irmkg job the model is not sure enough of waits for a person to release it

A job submitted with `review_below` (or under IRMKG_JOB_REVIEW_BELOW) whose probability that all three choices
are right is lower is stored `held` with the reason; releasing it queues it as it is, or with the person's
parameters (the model's plan is kept beside them).

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-25 04:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0010'
down_revision = '0009'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('review_below', sa.Float(), nullable=True))
        batch_op.add_column(sa.Column('held_reason', sa.Text(), nullable=True))
        batch_op.add_column(sa.Column('released_at', sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column('released_by', sa.String(length=200), nullable=True))
        batch_op.add_column(sa.Column('model_parameters', sa.JSON(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        for column in ('model_parameters', 'released_by', 'released_at', 'held_reason', 'review_below'):
            batch_op.drop_column(column)
