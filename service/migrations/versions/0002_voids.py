"""Void records: a dump declared void stays in the log and leaves the burden state.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade():
    op.create_table(
        "voids",
        sa.Column("dump_seq", sa.Integer(), sa.ForeignKey("dumps.seq"), primary_key=True),
        sa.Column("reason", sa.Text(), nullable=False),
        sa.Column("voided_at", sa.String(64), nullable=False),
    )


def downgrade():
    op.drop_table("voids")
