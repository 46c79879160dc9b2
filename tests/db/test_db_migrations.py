"""Migrations build the schema the models describe; SQLite runs in WAL mode with a busy timeout."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text

from db import Base, Case, Database, Result, Study, StudyTag


def test_migrations_create_every_table_and_match_the_models(tmp_path):
    d = Database(f"sqlite:///{tmp_path / 'a.db'}")
    assert {"studies", "study_tags", "cases", "results", "alembic_version"} <= set(inspect(d.engine).get_table_names())
    with d.engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    assert diff == [], f"models and migrations differ; add a migration: {diff}"


def test_migrating_twice_is_harmless_and_keeps_rows(tmp_path):
    url = f"sqlite:///{tmp_path / 'a.db'}"
    d = Database(url)
    with d.session() as s:
        s.add(Study(id="s1", scenario="x", spec={}, case_count=0, engine_version="0", tags=[StudyTag(tag="t")]))
        s.commit()
    again = Database(url)
    with again.session() as s:
        assert s.get(Study, "s1").tag_names == ["t"]
        assert s.execute(text("select version_num from alembic_version")).scalar() == "0001"


def test_sqlite_pragmas(tmp_path):
    d = Database(f"sqlite:///{tmp_path / 'a.db'}")
    with d.engine.connect() as c:
        assert c.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert c.exec_driver_sql("PRAGMA busy_timeout").scalar() >= 1000
        assert c.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1


def test_deleting_a_study_removes_its_cases_and_results(tmp_path):
    d = Database(f"sqlite:///{tmp_path / 'a.db'}")
    with d.session() as s:
        st = Study(id="s1", scenario="x", spec={}, case_count=1, engine_version="0")
        st.cases.append(Case(id="c1", index=0, scenario="x", params={"cor": 0.5}, seed=0, batch_key="k",
                             params_hash="h", engine_version="0"))
        s.add(st)
        s.add(Result(case_id="c1", metrics={"modulus_Pa": 1.0}, series={"stress_strain": {"strain": [0.0]}}))
        s.commit()
        assert s.get(Case, "c1").result.metrics == {"modulus_Pa": 1.0}
        s.delete(s.get(Study, "s1"))
        s.commit()
        assert s.get(Case, "c1") is None and s.get(Result, "c1") is None


def test_json_columns_are_compact_and_refuse_nan(tmp_path):
    import pytest

    d = Database(f"sqlite:///{tmp_path / 'a.db'}")
    with d.session() as s:
        s.add(Study(id="s1", scenario="x", spec={"a": [1, 2]}, case_count=0, engine_version="0"))
        s.commit()
        assert s.execute(text("select spec from studies")).scalar() == '{"a":[1,2]}'
        s.add(Study(id="s2", scenario="x", spec={"a": float("nan")}, case_count=0, engine_version="0"))
        with pytest.raises(Exception):
            s.commit()
