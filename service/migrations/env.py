"""Alembic environment: migrates the connection handed over by ``burden.service.db.Database.upgrade``,
or the database named by ``BURDEN_DB`` when run from the ``alembic`` command."""

from alembic import context

from burden.service.config import Settings
from burden.service.db import Base, Database


def run_migrations(connection):
    context.configure(connection=connection, target_metadata=Base.metadata, render_as_batch=True,
                      transactional_ddl=True, transaction_per_migration=True)
    with context.begin_transaction():
        context.run_migrations()


connection = context.config.attributes.get("connection")
if connection is not None:
    run_migrations(connection)
else:
    database = Database(Settings().database_url())
    with database.writer.connect() as connection:
        run_migrations(connection)
        connection.commit()
    database.dispose()
