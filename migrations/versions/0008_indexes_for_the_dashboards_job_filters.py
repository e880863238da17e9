"""Indexes for the dashboard's job filters and options: task category, object class and task instance

Every dashboard page lists the distinct values of these for its filter form, and GET /v1/jobs and the
dashboard filter jobs by them; a job's row is large (its parameters hold up to 24 alternatives), so without
an index each of those read every row.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-23 17:20:00
"""

from __future__ import annotations

from alembic import op

revision = '0008'
down_revision = '0007'
branch_labels = None
depends_on = None

COLUMNS = ('task_category', 'object_class', 'task_instance')


def upgrade() -> None:
    for column in COLUMNS:
        op.create_index(op.f(f'ix_jobs_{column}'), 'jobs', [column], unique=False)


def downgrade() -> None:
    for column in COLUMNS:
        op.drop_index(op.f(f'ix_jobs_{column}'), table_name='jobs')
