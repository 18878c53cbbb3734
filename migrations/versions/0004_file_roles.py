"""file roles from the format registry: recording_files.role holds the metadata key that names
the file ('gps_files.carrier_phase.antenna_1', GET /formats) or 'metadata' / 'other', so the
column is widened from 16 to 128 characters

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-17 05:00:00.000000
"""
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = '0004'
down_revision: str | None = '0003'
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table('recording_files', schema=None) as batch_op:
        batch_op.alter_column('role', existing_type=sa.String(length=16),
                              type_=sa.String(length=128), existing_nullable=False)


def downgrade() -> None:
    # roles that do not fit the old column become 'other' (the file itself is unchanged)
    op.execute("UPDATE recording_files SET role = 'other' WHERE length(role) > 16")
    with op.batch_alter_table('recording_files', schema=None) as batch_op:
        batch_op.alter_column('role', existing_type=sa.String(length=128),
                              type_=sa.String(length=16), existing_nullable=False)
