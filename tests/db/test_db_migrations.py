"""Migrations build the schema the models describe; SQLite runs in WAL mode with a busy timeout."""

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect, text
from sqlalchemy.exc import StatementError

from gelsweep.db import Base, Case, Database, Diagnosis, DiagnosisFile, Result, Study, StudyTag
from gelsweep.db.session import make_engine, migrate

HEAD = "0003_metric_names"


def test_migrations_create_every_table_and_match_the_models(tmp_path):
    d = Database(f"sqlite:///{tmp_path / 'a.db'}")
    assert {"studies", "study_tags", "cases", "results", "diagnoses", "diagnosis_files", "alembic_version"} <= set(
        inspect(d.engine).get_table_names()
    )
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
        assert s.execute(text("select version_num from alembic_version")).scalar() == HEAD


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
        st.cases.append(
            Case(
                id="c1",
                index=0,
                scenario="x",
                params={"cor": 0.5},
                seed=0,
                batch_key="k",
                params_hash="h",
                engine_version="0",
            )
        )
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
        with pytest.raises(
            StatementError, match="not JSON compliant"
        ):  # json.dumps(allow_nan=False)'s ValueError, wrapped
            s.commit()


def _downgrade(engine, revision: str) -> None:
    from alembic import command
    from alembic.config import Config

    from gelsweep.db.session import MIGRATIONS

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, revision)


def test_0002_adds_the_diagnoses_to_a_0001_store_and_goes_back(tmp_path):
    """A store made by 0001 (studies and cases in it) gains the diagnosis tables and keeps its rows."""
    url = f"sqlite:///{tmp_path / 'a.db'}"
    engine = make_engine(url)
    migrate(engine, "0001")
    assert "diagnoses" not in inspect(engine).get_table_names()
    with engine.begin() as c:
        c.execute(
            text(
                "insert into studies (id, name, scenario, status, spec, swept, case_count, engine_version, created_at)"
                " values ('s1', '', 'x', 'queued', '{}', '[]', 0, '0', '2026-01-01 00:00:00')"
            )
        )
    d = Database(url)  # to head
    with d.session() as s:
        assert s.get(Study, "s1") is not None
        assert s.execute(text("select version_num from alembic_version")).scalar() == HEAD
        s.add(
            Diagnosis(
                id="d1",
                options={"seeds": 2},
                measured={"tests": []},
                measured_format="csv",
                measured_text="x",
                engine_version="0",
                files=[DiagnosisFile(name="report.md", media_type="text/markdown", size=2, content=b"# ")],
            )
        )
        s.commit()
        got = s.get(Diagnosis, "d1")
        assert (got.status, got.attempts, got.progress, got.progress_message) == ("queued", 0, 0.0, "")
        assert got.updated_at is not None and got.files[0].content == b"# "
        s.delete(got)
        s.commit()
        assert s.get(DiagnosisFile, ("d1", "report.md")) is None  # files go with their diagnosis
    d.dispose()
    _downgrade(engine, "0001")
    assert (
        "diagnoses" not in inspect(engine).get_table_names()
        and "diagnosis_files" not in inspect(engine).get_table_names()
    )
    with engine.connect() as c:
        assert c.execute(text("select count(*) from studies")).scalar() == 1
    engine.dispose()


def test_0003_renames_measured_metrics_in_stored_results_and_goes_back(tmp_path):
    """Results stored under the old names (porosity, particles, water_content: the inputs' names)
    get the measured quantities' own names; other metrics and the inputs are left as they are."""
    import json

    url = f"sqlite:///{tmp_path / 'a.db'}"
    engine = make_engine(url)
    migrate(engine, "0002")
    old = {"modulus_Pa": 2000.0, "porosity": 0.19, "particles": 204, "water_content": 0.0, "particles_trimmed": 9}
    with engine.begin() as c:
        c.execute(
            text(
                "insert into studies (id, name, scenario, status, spec, swept, case_count, engine_version, created_at)"
                " values ('s1', '', 'compression', 'done', '{}', '[]', 3, '0', '2026-01-01 00:00:00')"
            )
        )
        for cid, metrics in (
            ("c1", old),
            ("c2", {"repose_angle_deg": 30.0, "particles": 92}),
            ("c3", {"measured_cor": 0.5}),
        ):
            c.execute(
                text(
                    'insert into cases (id, study_id, "index", scenario, params, seed, batch_key, params_hash,'
                    " engine_version, status, attempts, progress, cached, created_at) values (:id, 's1', 0, 'x',"
                    " :params, 0, 'k', 'h', '0', 'done', 0, 1.0, 0, '2026-01-01 00:00:00')"
                ),
                {"id": cid, "params": json.dumps({"porosity": 0.35, "particles": 0})},
            )
            c.execute(
                text("insert into results (case_id, metrics, series, created_at) values (:id, :m, '{}', '2026-01-01')"),
                {"id": cid, "m": json.dumps(metrics)},
            )
    migrate(engine)  # to head
    d = Database(url, apply_migrations=False)
    with d.session() as s:
        assert s.get(Result, "c1").metrics == {
            "modulus_Pa": 2000.0,
            "porosity_reached": 0.19,
            "particle_count": 204,
            "water_content_used": 0.0,
            "particles_trimmed": 9,
        }
        assert list(s.get(Result, "c1").metrics)[:2] == ["modulus_Pa", "porosity_reached"]  # the order stays
        assert s.get(Result, "c2").metrics == {"repose_angle_deg": 30.0, "particle_count": 92}
        assert s.get(Result, "c3").metrics == {"measured_cor": 0.5}
        assert s.get(Case, "c1").params == {"porosity": 0.35, "particles": 0}  # the inputs keep their names
    d.dispose()
    _downgrade(engine, "0002")
    with engine.connect() as c:
        assert json.loads(c.execute(text("select metrics from results where case_id = 'c1'")).scalar()) == old
    engine.dispose()
