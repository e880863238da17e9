"""Pruned model artifacts: when a version's artifact was dropped to free space (its row stays)

`irmkg models prune --keep N` empties the artifact of every version but the newest N and the active one; the
version keeps its metrics, lineage and checksum, and cannot be activated or loaded any more.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-25 01:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0009'
down_revision = '0008'
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table('model_versions', schema=None) as batch_op:
        batch_op.add_column(sa.Column('artifact_pruned_at', sa.DateTime(timezone=True), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table('model_versions', schema=None) as batch_op:
        batch_op.drop_column('artifact_pruned_at')
