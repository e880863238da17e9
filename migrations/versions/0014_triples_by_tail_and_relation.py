"""Triples found by tail and relation

A task's description is read by relation into given tails (its object's components, their categories and
materials). With an index on the tail alone SQLite took the relation's index instead and read every triple of
the relation: on a graph 25 times the seed's (106,000 triples) a known task's description took 6–10 ms, with
(tail_id, relation_name) 2 ms. The new index also serves every lookup by tail, so the tail-only one goes.

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-25 12:30:00
"""

from __future__ import annotations

from alembic import op

revision = '0014'
down_revision = '0013'
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_index(op.f('ix_triples_tail_id_relation_name'), 'triples', ['tail_id', 'relation_name'], unique=False)
    op.drop_index(op.f('ix_triples_tail_id'), table_name='triples')


def downgrade() -> None:
    op.create_index(op.f('ix_triples_tail_id'), 'triples', ['tail_id'], unique=False)
    op.drop_index(op.f('ix_triples_tail_id_relation_name'), table_name='triples')
