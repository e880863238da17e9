"""Retries with the model's next alternative: a job's place in its chain of tries, copied to its outcome

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18 15:50:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0006'
down_revision = '0005'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('alternative', sa.Integer(), server_default='0', nullable=False))
        batch_op.add_column(sa.Column('retries', sa.Integer(), server_default='0', nullable=False))
        batch_op.add_column(sa.Column('retry_of', sa.Integer(), nullable=True))
        batch_op.add_column(sa.Column('retried_as', sa.Integer(), nullable=True))
        batch_op.create_foreign_key(batch_op.f('fk_jobs_retry_of_jobs'), 'jobs', ['retry_of'], ['id'])
        batch_op.create_foreign_key(batch_op.f('fk_jobs_retried_as_jobs'), 'jobs', ['retried_as'], ['id'])
        batch_op.create_index(batch_op.f('ix_jobs_state_alternative'), ['state', 'alternative'], unique=False)
    with op.batch_alter_table('outcomes', schema=None) as batch_op:
        batch_op.add_column(sa.Column('alternative', sa.Integer(), server_default='0', nullable=False))


def downgrade() -> None:
    with op.batch_alter_table('outcomes', schema=None) as batch_op:
        batch_op.drop_column('alternative')
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_jobs_state_alternative'))
        batch_op.drop_constraint(batch_op.f('fk_jobs_retried_as_jobs'), type_='foreignkey')
        batch_op.drop_constraint(batch_op.f('fk_jobs_retry_of_jobs'), type_='foreignkey')
        batch_op.drop_column('retried_as')
        batch_op.drop_column('retry_of')
        batch_op.drop_column('retries')
        batch_op.drop_column('alternative')
