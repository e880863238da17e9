"""A job's joint probability as a column

`jobs.joint_probability`: the product of the gripper's, force's and component's probabilities of the job's
plan. The confidence panel bands the outcomes by it; reading it out of every job's parameters (a plan with
retries holds 24 alternatives besides) took a third of the outcomes page over a long history. Filled in here
from the stored plans, a few thousand jobs per statement, on SQLite and PostgreSQL alike.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-25 10:00:00
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from alembic import op

revision = '0013'
down_revision = '0012'
branch_labels = None
depends_on = None

BATCH = 2000


def upgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.add_column(sa.Column('joint_probability', sa.Float(), nullable=True))
    jobs = sa.table('jobs', sa.column('id', sa.Integer), sa.column('parameters', sa.Text),
                    sa.column('joint_probability', sa.Float))
    connection = op.get_bind()
    after = 0
    while True:  # in id order, a batch at a time, so a long history never sits in memory at once
        rows = connection.execute(sa.select(jobs.c.id, jobs.c.parameters).where(jobs.c.id > after)
                                  .order_by(jobs.c.id).limit(BATCH)).all()
        if not rows:
            break
        after = rows[-1].id
        values = [{"job_id": row.id, "p": p} for row in rows if (p := _joint(row.parameters)) is not None]
        if values:
            connection.execute(jobs.update().where(jobs.c.id == sa.bindparam("job_id"))
                               .values(joint_probability=sa.bindparam("p")), values)


def _joint(parameters) -> float | None:
    """As app.jobs.service.joint_probability, on the stored JSON (text on SQLite, a json value on PostgreSQL)."""
    plan = json.loads(parameters) if isinstance(parameters, str) else parameters
    p = [((plan or {}).get("probabilities") or {}).get(k) for k in ("gripper", "force", "component")]
    return None if None in p else p[0] * p[1] * p[2]


def downgrade() -> None:
    with op.batch_alter_table('jobs', schema=None) as batch_op:
        batch_op.drop_column('joint_probability')
