"""Knowledge graph store: schema (entity types, relations), entities, triples, learning sessions.

Revision ID: 0001
Revises: 
Create Date: 2026-12-13 05:29:41.921231
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = '0001'
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table('entity_types',
    sa.Column('name', sa.String(length=64), nullable=False),
    sa.Column('description', sa.Text(), nullable=False),
    sa.Column('closed', sa.Boolean(), nullable=False),
    sa.PrimaryKeyConstraint('name', name=op.f('pk_entity_types'))
    )
    op.create_table('learning_sessions',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('kind', sa.String(length=16), nullable=False),
    sa.Column('status', sa.String(length=16), nullable=False),
    sa.Column('note', sa.Text(), nullable=False),
    sa.Column('source_sha256', sa.String(length=64), nullable=True),
    sa.Column('triple_count', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_learning_sessions'))
    )
    op.create_table('entities',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('name', sa.String(length=200), nullable=False),
    sa.Column('type_name', sa.String(length=64), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['session_id'], ['learning_sessions.id'], name=op.f('fk_entities_session_id_learning_sessions')),
    sa.ForeignKeyConstraint(['type_name'], ['entity_types.name'], name=op.f('fk_entities_type_name_entity_types')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_entities')),
    sa.UniqueConstraint('name', name=op.f('uq_entities_name'))
    )
    with op.batch_alter_table('entities', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_entities_type_name'), ['type_name'], unique=False)

    op.create_table('relations',
    sa.Column('name', sa.String(length=64), nullable=False),
    sa.Column('domain_type', sa.String(length=64), nullable=False),
    sa.Column('range_type', sa.String(length=64), nullable=False),
    sa.Column('is_parameter', sa.Boolean(), nullable=False),
    sa.Column('description', sa.Text(), nullable=False),
    sa.ForeignKeyConstraint(['domain_type'], ['entity_types.name'], name=op.f('fk_relations_domain_type_entity_types')),
    sa.ForeignKeyConstraint(['range_type'], ['entity_types.name'], name=op.f('fk_relations_range_type_entity_types')),
    sa.PrimaryKeyConstraint('name', name=op.f('pk_relations'))
    )
    op.create_table('triples',
    sa.Column('id', sa.Integer(), autoincrement=True, nullable=False),
    sa.Column('head_id', sa.Integer(), nullable=False),
    sa.Column('relation_name', sa.String(length=64), nullable=False),
    sa.Column('tail_id', sa.Integer(), nullable=False),
    sa.Column('session_id', sa.Integer(), nullable=False),
    sa.Column('created_at', sa.DateTime(timezone=True), nullable=False),
    sa.ForeignKeyConstraint(['head_id'], ['entities.id'], name=op.f('fk_triples_head_id_entities')),
    sa.ForeignKeyConstraint(['relation_name'], ['relations.name'], name=op.f('fk_triples_relation_name_relations')),
    sa.ForeignKeyConstraint(['session_id'], ['learning_sessions.id'], name=op.f('fk_triples_session_id_learning_sessions')),
    sa.ForeignKeyConstraint(['tail_id'], ['entities.id'], name=op.f('fk_triples_tail_id_entities')),
    sa.PrimaryKeyConstraint('id', name=op.f('pk_triples')),
    sa.UniqueConstraint('head_id', 'relation_name', 'tail_id', name=op.f('uq_triples_head_id_relation_name_tail_id'))
    )
    with op.batch_alter_table('triples', schema=None) as batch_op:
        batch_op.create_index(batch_op.f('ix_triples_relation_name'), ['relation_name'], unique=False)
        batch_op.create_index(batch_op.f('ix_triples_session_id'), ['session_id'], unique=False)
        batch_op.create_index(batch_op.f('ix_triples_tail_id'), ['tail_id'], unique=False)



def downgrade() -> None:
    with op.batch_alter_table('triples', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_triples_tail_id'))
        batch_op.drop_index(batch_op.f('ix_triples_session_id'))
        batch_op.drop_index(batch_op.f('ix_triples_relation_name'))

    op.drop_table('triples')
    op.drop_table('relations')
    with op.batch_alter_table('entities', schema=None) as batch_op:
        batch_op.drop_index(batch_op.f('ix_entities_type_name'))

    op.drop_table('entities')
    op.drop_table('learning_sessions')
    op.drop_table('entity_types')
