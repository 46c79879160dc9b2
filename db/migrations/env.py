"""Alembic environment: runs on the connection that gelsweep.db.session.migrate passes in."""

from alembic import context
from sqlalchemy import create_engine

from gelsweep.db.models import Base

config = context.config
target_metadata = Base.metadata


def run() -> None:
    conn = config.attributes.get("connection")
    if conn is None:  # `alembic -x url=... upgrade head` from a shell
        url = context.get_x_argument(as_dictionary=True).get("url", "sqlite:///gelsweep.db")
        with create_engine(url).begin() as c:
            context.configure(connection=c, target_metadata=target_metadata, render_as_batch=True)
            with context.begin_transaction():
                context.run_migrations()
        return
    context.configure(connection=conn, target_metadata=target_metadata, render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


run()
