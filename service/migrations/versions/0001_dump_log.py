"""The dump log and the burden-state snapshots.

Revision ID: 0001
Revises:
Create Date: 2026-12-12
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade():
    op.create_table(
        "dumps",
        sa.Column("seq", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("dump_id", sa.String(128), nullable=False, unique=True),
        sa.Column("material", sa.String(32), nullable=False),
        sa.Column("stock_line_m", sa.Float(), nullable=False),
        sa.Column("batch_mass_kg", sa.Float(), nullable=False),
        sa.Column("measured_at", sa.String(64), nullable=True),
        sa.Column("logged_at", sa.String(64), nullable=False),
        sa.Column("request_sha256", sa.String(64), nullable=False),
        sa.Column("request_json", sa.Text(), nullable=False),
        sa.Column("answer_json", sa.Text(), nullable=False),
        sqlite_autoincrement=True,
    )
    op.create_table(
        "snapshots",
        sa.Column("seq", sa.Integer(), sa.ForeignKey("dumps.seq"), primary_key=True),
        sa.Column("state_key", sa.String(64), primary_key=True),
        sa.Column("created_at", sa.String(64), nullable=False),
        sa.Column("bed_json", sa.Text(), nullable=False),
    )


def downgrade():
    op.drop_table("snapshots")
    op.drop_table("dumps")
