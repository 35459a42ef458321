//! The server's database: SQLite (one file, `omomo.db`, in the data
//! directory; the embedded default) or PostgreSQL (`--queue postgres://…`,
//! shared by API and worker processes on many machines).
//!
//! It holds two schemas side by side: apalis' queue tables (SQLite: `Jobs`,
//! `Workers`; PostgreSQL: schema `apalis`; versioned by sqlx migrations in
//! `_sqlx_migrations`) and the server's own tables (tokens, captures, jobs,
//! outputs, idempotency keys), versioned by `PRAGMA user_version` (SQLite)
//! or the `omomo_schema` table (PostgreSQL) with the steps in
//! [`SQLITE_MIGRATIONS`] / [`POSTGRES_MIGRATIONS`]. The server's
//! `synthesis_jobs` table is the source of truth for what clients see;
//! apalis' table only decides which worker runs what, when. (SQLite table
//! names ignore case, so ours cannot be called `jobs`.)
//!
//! Every query is written once, in the dialect both accept (`$1`
//! placeholders, `BIGINT`-sized integers, no upserts beyond
//! `ON CONFLICT`), and compiled for each backend by [`with_db!`]; the few
//! statements that differ (transaction locking, queue pushes) are methods of
//! the pool and transaction types in this module.
//!
//! SQLite connections use WAL with `synchronous = NORMAL`: a committed
//! transaction survives a killed process (kill -9), and the database stays
//! consistent on power loss, losing at most the last transactions.

use std::path::Path;
use std::str::FromStr;
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::postgres::{PgConnectOptions, PgPoolOptions, PgRow};
use sqlx::sqlite::{
    SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteRow, SqliteSynchronous,
};
use sqlx::{Executor, PgPool, Postgres, Row, Sqlite, SqlitePool, Transaction};
use ulid::Ulid;

/// The database file's name inside the data directory.
pub const DB_FILE: &str = "omomo.db";

/// Runs `$body` with `$pool` bound to the concrete pool of `$db`
/// (`&SqlitePool` or `&PgPool`): the same query code, compiled for each
/// backend.
#[macro_export]
macro_rules! with_db {
    ($db:expr, $pool:ident => $body:expr) => {
        match $db {
            $crate::db::Db::Sqlite($pool) => $body,
            $crate::db::Db::Postgres($pool) => $body,
        }
    };
}

/// A connection pool to the server's database.
#[derive(Debug, Clone)]
pub enum Db {
    /// The embedded single-file database.
    Sqlite(SqlitePool),
    /// A PostgreSQL server shared by several processes.
    Postgres(PgPool),
}

impl Db {
    /// `"sqlite"` or `"postgres"`.
    pub fn backend(&self) -> &'static str {
        match self {
            Self::Sqlite(_) => "sqlite",
            Self::Postgres(_) => "postgres",
        }
    }

    /// The SQLite pool, if that is the backend (tests and tools).
    pub fn as_sqlite(&self) -> Option<&SqlitePool> {
        match self {
            Self::Sqlite(pool) => Some(pool),
            Self::Postgres(_) => None,
        }
    }

    /// The PostgreSQL pool, if that is the backend.
    pub fn as_postgres(&self) -> Option<&PgPool> {
        match self {
            Self::Postgres(pool) => Some(pool),
            Self::Sqlite(_) => None,
        }
    }

    /// Round trip to the database (`/readyz`).
    pub async fn ping(&self) -> Result<(), sqlx::Error> {
        with_db!(self, pool => sqlx::query("SELECT 1").execute(pool).await.map(|_| ()))
    }

    /// Closes every connection.
    pub async fn close(&self) {
        with_db!(self, pool => pool.close().await)
    }
}

/// Begins a transaction in which the reads and writes of one tenant (or one
/// key) are serialised against other processes doing the same.
pub trait BeginLocked {
    /// The database.
    type Database: sqlx::Database;
    /// `BEGIN IMMEDIATE` on SQLite (one writer at a time); a transaction
    /// holding an advisory lock on `key` on PostgreSQL.
    fn begin_locked(
        &self,
        key: &str,
    ) -> impl Future<Output = Result<Transaction<'static, Self::Database>, sqlx::Error>> + Send;
}

impl BeginLocked for SqlitePool {
    type Database = Sqlite;
    async fn begin_locked(&self, _key: &str) -> Result<Transaction<'static, Sqlite>, sqlx::Error> {
        self.begin_with("BEGIN IMMEDIATE").await
    }
}

impl BeginLocked for PgPool {
    type Database = Postgres;
    async fn begin_locked(&self, key: &str) -> Result<Transaction<'static, Postgres>, sqlx::Error> {
        let mut tx = self.begin().await?;
        sqlx::query("SELECT pg_advisory_xact_lock(hashtext($1))")
            .bind(key)
            .execute(&mut *tx)
            .await?;
        Ok(tx)
    }
}

/// Typed column reads that work on rows of either backend.
pub trait DbRow {
    /// A `TEXT` column.
    fn text(&self, column: &str) -> Result<String, sqlx::Error>;
    /// A nullable `TEXT` column.
    fn opt_text(&self, column: &str) -> Result<Option<String>, sqlx::Error>;
    /// An integer column.
    fn int(&self, column: &str) -> Result<i64, sqlx::Error>;
    /// A nullable integer column.
    fn opt_int(&self, column: &str) -> Result<Option<i64>, sqlx::Error>;
    /// A floating-point column.
    fn real(&self, column: &str) -> Result<f64, sqlx::Error>;
}

macro_rules! impl_db_row {
    ($row:ty) => {
        impl DbRow for $row {
            fn text(&self, column: &str) -> Result<String, sqlx::Error> {
                self.try_get(column)
            }
            fn opt_text(&self, column: &str) -> Result<Option<String>, sqlx::Error> {
                self.try_get(column)
            }
            fn int(&self, column: &str) -> Result<i64, sqlx::Error> {
                self.try_get(column)
            }
            fn opt_int(&self, column: &str) -> Result<Option<i64>, sqlx::Error> {
                self.try_get(column)
            }
            fn real(&self, column: &str) -> Result<f64, sqlx::Error> {
                self.try_get(column)
            }
        }
    };
}
impl_db_row!(SqliteRow);
impl_db_row!(PgRow);

/// The server's SQLite schema, one step per `user_version`. Never edit a
/// step that shipped; append a new one.
pub const SQLITE_MIGRATIONS: &[&str] = &[
    // 1: tokens, captures, jobs, outputs, idempotency keys.
    r#"
    CREATE TABLE api_tokens (
        id            TEXT PRIMARY KEY,
        name          TEXT NOT NULL UNIQUE,
        tenant        TEXT NOT NULL,
        token_sha256  TEXT NOT NULL UNIQUE,
        created_at_ms INTEGER NOT NULL
    );
    CREATE TABLE captures (
        id              TEXT PRIMARY KEY,
        tenant          TEXT NOT NULL,
        created_at_ms   INTEGER NOT NULL,
        pose_log_name   TEXT NOT NULL,
        pose_log_bytes  INTEGER NOT NULL,
        mesh_name       TEXT NOT NULL,
        mesh_bytes      INTEGER NOT NULL,
        offset_name     TEXT,
        offset_bytes    INTEGER,
        options_json    TEXT NOT NULL,
        report_json     TEXT NOT NULL,
        frames          INTEGER NOT NULL,
        duration_s      REAL NOT NULL
    );
    CREATE INDEX captures_by_tenant ON captures (tenant, id);
    CREATE TABLE synthesis_jobs (
        id               TEXT PRIMARY KEY,
        tenant           TEXT NOT NULL,
        capture_id       TEXT NOT NULL,
        state            TEXT NOT NULL,
        spec_json        TEXT NOT NULL,
        progress_json    TEXT,
        cancel_requested INTEGER NOT NULL DEFAULT 0,
        attempts         INTEGER NOT NULL DEFAULT 0,
        error_code       TEXT,
        error_message    TEXT,
        created_at_ms    INTEGER NOT NULL,
        started_at_ms    INTEGER,
        finished_at_ms   INTEGER
    );
    CREATE INDEX jobs_by_tenant ON synthesis_jobs (tenant, id);
    CREATE INDEX jobs_by_tenant_state ON synthesis_jobs (tenant, state, id);
    CREATE INDEX jobs_by_state ON synthesis_jobs (state, id);
    CREATE INDEX jobs_by_capture ON synthesis_jobs (capture_id, state);
    CREATE TABLE job_outputs (
        job_id     TEXT NOT NULL REFERENCES synthesis_jobs (id) ON DELETE CASCADE,
        format     TEXT NOT NULL,
        sample     INTEGER NOT NULL,
        object_key TEXT NOT NULL,
        bytes      INTEGER NOT NULL,
        sha256     TEXT NOT NULL,
        PRIMARY KEY (job_id, format, sample)
    );
    CREATE TABLE idempotency_keys (
        tenant         TEXT NOT NULL,
        key            TEXT NOT NULL,
        request_sha256 TEXT NOT NULL,
        job_id         TEXT NOT NULL,
        created_at_ms  INTEGER NOT NULL,
        PRIMARY KEY (tenant, key)
    );
    "#,
    // 2: the run lease: which process runs a job, and when it last said so.
    r#"
    ALTER TABLE synthesis_jobs ADD COLUMN run_owner TEXT;
    ALTER TABLE synthesis_jobs ADD COLUMN run_seen_ms INTEGER;
    "#,
];

/// The server's PostgreSQL schema, one step per `omomo_schema.version`;
/// the same tables as [`SQLITE_MIGRATIONS`] with PostgreSQL's types (ids
/// compare bytewise, as in SQLite, so that cursors and queue order agree).
pub const POSTGRES_MIGRATIONS: &[&str] = &[r#"
    CREATE TABLE api_tokens (
        id            TEXT COLLATE "C" PRIMARY KEY,
        name          TEXT NOT NULL UNIQUE,
        tenant        TEXT NOT NULL,
        token_sha256  TEXT NOT NULL UNIQUE,
        created_at_ms BIGINT NOT NULL
    );
    CREATE TABLE captures (
        id              TEXT COLLATE "C" PRIMARY KEY,
        tenant          TEXT NOT NULL,
        created_at_ms   BIGINT NOT NULL,
        pose_log_name   TEXT NOT NULL,
        pose_log_bytes  BIGINT NOT NULL,
        mesh_name       TEXT NOT NULL,
        mesh_bytes      BIGINT NOT NULL,
        offset_name     TEXT,
        offset_bytes    BIGINT,
        options_json    TEXT NOT NULL,
        report_json     TEXT NOT NULL,
        frames          BIGINT NOT NULL,
        duration_s      DOUBLE PRECISION NOT NULL
    );
    CREATE INDEX captures_by_tenant ON captures (tenant, id);
    CREATE TABLE synthesis_jobs (
        id               TEXT COLLATE "C" PRIMARY KEY,
        tenant           TEXT NOT NULL,
        capture_id       TEXT NOT NULL,
        state            TEXT NOT NULL,
        spec_json        TEXT NOT NULL,
        progress_json    TEXT,
        cancel_requested BIGINT NOT NULL DEFAULT 0,
        attempts         BIGINT NOT NULL DEFAULT 0,
        error_code       TEXT,
        error_message    TEXT,
        created_at_ms    BIGINT NOT NULL,
        started_at_ms    BIGINT,
        finished_at_ms   BIGINT,
        run_owner        TEXT,
        run_seen_ms      BIGINT
    );
    CREATE INDEX jobs_by_tenant ON synthesis_jobs (tenant, id);
    CREATE INDEX jobs_by_tenant_state ON synthesis_jobs (tenant, state, id);
    CREATE INDEX jobs_by_state ON synthesis_jobs (state, id);
    CREATE INDEX jobs_by_capture ON synthesis_jobs (capture_id, state);
    CREATE TABLE job_outputs (
        job_id     TEXT NOT NULL REFERENCES synthesis_jobs (id) ON DELETE CASCADE,
        format     TEXT NOT NULL,
        sample     BIGINT NOT NULL,
        object_key TEXT NOT NULL,
        bytes      BIGINT NOT NULL,
        sha256     TEXT NOT NULL,
        PRIMARY KEY (job_id, format, sample)
    );
    CREATE TABLE idempotency_keys (
        tenant         TEXT NOT NULL,
        key            TEXT NOT NULL,
        request_sha256 TEXT NOT NULL,
        job_id         TEXT NOT NULL,
        created_at_ms  BIGINT NOT NULL,
        PRIMARY KEY (tenant, key)
    );
    "#];

/// Why the database could not be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DbError {
    /// The driver refused to open or migrate the database.
    #[error("database {path}: {source}")]
    Open {
        /// The database file or URL (without password).
        path: String,
        /// The driver's error.
        #[source]
        source: sqlx::Error,
    },
    /// apalis' queue migrations failed.
    #[error("database {path}: queue migrations: {source}")]
    QueueMigrations {
        /// The database file or URL (without password).
        path: String,
        /// The migrator's error.
        #[source]
        source: sqlx::migrate::MigrateError,
    },
    /// The database was written by a newer server.
    #[error("database {path} has schema version {found}, this server knows up to {known}")]
    TooNew {
        /// The database file or URL (without password).
        path: String,
        /// The version found.
        found: i64,
        /// The newest version this build knows.
        known: usize,
    },
    /// `--queue` is neither a `postgres://` nor a `sqlite:` URL.
    #[error(
        "queue URL {url:?}: use postgres://USER:PASSWORD@HOST:PORT/DATABASE \
         (or leave it out for the embedded SQLite database)"
    )]
    UnknownUrl {
        /// The URL as given (without password).
        url: String,
    },
}

/// Opens (creating if needed) the embedded SQLite database in `data_dir`
/// and brings both schemas up to date.
pub async fn open(data_dir: &Path) -> Result<Db, DbError> {
    open_sqlite(&data_dir.join(DB_FILE)).await.map(Db::Sqlite)
}

/// Opens the database `url` names (`postgres://…`, `postgresql://…` or
/// `sqlite:PATH`), or the embedded SQLite file in `data_dir` when `url` is
/// `None`, and brings both schemas up to date.
pub async fn connect(data_dir: &Path, url: Option<&str>) -> Result<Db, DbError> {
    match url {
        None => open(data_dir).await,
        Some(url) if url.starts_with("postgres://") || url.starts_with("postgresql://") => {
            open_postgres(url).await.map(Db::Postgres)
        }
        Some(url) => match url
            .strip_prefix("sqlite://")
            .or(url.strip_prefix("sqlite:"))
        {
            Some(path) if !path.is_empty() => open_sqlite(Path::new(path)).await.map(Db::Sqlite),
            _ => Err(DbError::UnknownUrl { url: redact(url) }),
        },
    }
}

/// `url` with any password replaced by `***`, for messages and logs.
pub fn redact(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_owned();
    };
    let (authority, tail) = rest.split_at(rest.find('/').unwrap_or(rest.len()));
    match authority.rsplit_once('@') {
        Some((userinfo, host)) => match userinfo.split_once(':') {
            Some((user, _)) => format!("{scheme}://{user}:***@{host}{tail}"),
            None => url.to_owned(),
        },
        None => url.to_owned(),
    }
}

async fn open_sqlite(path: &Path) -> Result<SqlitePool, DbError> {
    let shown = path.display().to_string();
    let open_err = |source| DbError::Open {
        path: shown.clone(),
        source,
    };
    let options = SqliteConnectOptions::from_str("sqlite:")
        .map_err(open_err)?
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Normal)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true);
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        .min_connections(1)
        .connect_with(options)
        .await
        .map_err(open_err)?;
    // apalis' `SqliteStorage::setup` would also switch the connection it
    // runs on to `synchronous = OFF`; run only its migrations instead.
    apalis_sqlite::SqliteStorage::migrations()
        .run(&pool)
        .await
        .map_err(|source| DbError::QueueMigrations {
            path: shown.clone(),
            source,
        })?;
    migrate_sqlite(&pool)
        .await
        .map_err(|e| e.into_db_error(&shown, SQLITE_MIGRATIONS.len()))?;
    Ok(pool)
}

async fn open_postgres(url: &str) -> Result<PgPool, DbError> {
    let shown = redact(url);
    let open_err = |source| DbError::Open {
        path: shown.clone(),
        source,
    };
    let options = PgConnectOptions::from_str(url).map_err(open_err)?;
    let pool = PgPoolOptions::new()
        .max_connections(10)
        .min_connections(1)
        .acquire_timeout(Duration::from_secs(10))
        .connect_with(options)
        .await
        .map_err(open_err)?;
    apalis_postgres::PostgresStorage::<()>::migrations()
        .run(&pool)
        .await
        .map_err(|source| DbError::QueueMigrations {
            path: shown.clone(),
            source,
        })?;
    migrate_postgres(&pool)
        .await
        .map_err(|e| e.into_db_error(&shown, POSTGRES_MIGRATIONS.len()))?;
    Ok(pool)
}

enum MigrateStep {
    Sql(sqlx::Error),
    TooNew(i64),
}

impl From<sqlx::Error> for MigrateStep {
    fn from(e: sqlx::Error) -> Self {
        Self::Sql(e)
    }
}

impl MigrateStep {
    fn into_db_error(self, path: &str, known: usize) -> DbError {
        match self {
            Self::Sql(source) => DbError::Open {
                path: path.to_owned(),
                source,
            },
            Self::TooNew(found) => DbError::TooNew {
                path: path.to_owned(),
                found,
                known,
            },
        }
    }
}

async fn migrate_sqlite(pool: &SqlitePool) -> Result<(), MigrateStep> {
    let mut conn = pool.acquire().await?;
    let version: i64 = sqlx::query_scalar("PRAGMA user_version")
        .fetch_one(&mut *conn)
        .await?;
    if version as usize > SQLITE_MIGRATIONS.len() {
        return Err(MigrateStep::TooNew(version));
    }
    for (index, step) in SQLITE_MIGRATIONS.iter().enumerate().skip(version as usize) {
        // BEGIN IMMEDIATE so that two processes opening the same fresh file
        // cannot both run a step.
        conn.execute("BEGIN IMMEDIATE").await?;
        let current: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(&mut *conn)
            .await?;
        if current as usize > index {
            conn.execute("ROLLBACK").await?;
            continue;
        }
        let result = async {
            conn.execute(*step).await?;
            conn.execute(sqlx::AssertSqlSafe(format!(
                "PRAGMA user_version = {}",
                index + 1
            )))
            .await?;
            conn.execute("COMMIT").await
        }
        .await;
        if let Err(e) = result {
            let _ = conn.execute("ROLLBACK").await;
            return Err(MigrateStep::Sql(e));
        }
    }
    Ok(())
}

/// Advisory lock key held while migrating, so that API and worker
/// processes starting together apply each step once.
const PG_MIGRATION_LOCK: i64 = 0x6f6d6f6d6f;

async fn migrate_postgres(pool: &PgPool) -> Result<(), MigrateStep> {
    let mut tx = pool.begin().await?;
    sqlx::query("SELECT pg_advisory_xact_lock($1)")
        .bind(PG_MIGRATION_LOCK)
        .execute(&mut *tx)
        .await?;
    tx.execute("CREATE TABLE IF NOT EXISTS omomo_schema (version BIGINT NOT NULL)")
        .await?;
    let version: Option<i64> = sqlx::query_scalar("SELECT version FROM omomo_schema")
        .fetch_optional(&mut *tx)
        .await?;
    let version = match version {
        Some(v) => v,
        None => {
            tx.execute("INSERT INTO omomo_schema (version) VALUES (0)")
                .await?;
            0
        }
    };
    if version as usize > POSTGRES_MIGRATIONS.len() {
        return Err(MigrateStep::TooNew(version));
    }
    // PostgreSQL's DDL is transactional: all steps commit together or not
    // at all.
    for step in POSTGRES_MIGRATIONS.iter().skip(version as usize) {
        tx.execute(*step).await?;
    }
    sqlx::query("UPDATE omomo_schema SET version = $1")
        .bind(POSTGRES_MIGRATIONS.len() as i64)
        .execute(&mut *tx)
        .await?;
    tx.commit().await?;
    Ok(())
}

/// Milliseconds since the UNIX epoch, now.
pub fn now_ms() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_millis() as i64)
        .unwrap_or(0)
}

/// RFC 3339 UTC with milliseconds for a `*_ms` column.
pub fn rfc3339(ms: i64) -> String {
    chrono::DateTime::from_timestamp_millis(ms)
        .unwrap_or_default()
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

/// Strictly increasing ULIDs for this process, so that ids created one
/// after another sort in creation order even within one millisecond.
pub fn new_ulid() -> Ulid {
    static GENERATOR: Mutex<ulid::Generator> = Mutex::new(ulid::Generator::new());
    match GENERATOR.lock() {
        Ok(mut g) => g.generate().unwrap_or_else(|_| Ulid::generate()),
        Err(_) => Ulid::generate(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn opening_twice_keeps_data_and_schema_version() {
        let dir = tempfile::tempdir().unwrap();
        let db = open(dir.path()).await.unwrap();
        let pool = db.as_sqlite().unwrap().clone();
        sqlx::query("INSERT INTO api_tokens VALUES ('t1', 'ci', 'acme', 'abc', 1)")
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
        let db = open(dir.path()).await.unwrap();
        let pool = db.as_sqlite().unwrap();
        let version: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(pool)
            .await
            .unwrap();
        assert_eq!(version as usize, SQLITE_MIGRATIONS.len());
        let tenant: String = sqlx::query_scalar("SELECT tenant FROM api_tokens WHERE id = 't1'")
            .fetch_one(pool)
            .await
            .unwrap();
        assert_eq!(tenant, "acme");
        let queue_tables: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM sqlite_master WHERE name IN ('Jobs', 'Workers')",
        )
        .fetch_one(pool)
        .await
        .unwrap();
        assert_eq!(queue_tables, 2);
    }

    #[test]
    fn ulids_are_strictly_increasing_and_times_format_as_rfc3339() {
        let ids: Vec<String> = (0..1000).map(|_| new_ulid().to_string()).collect();
        assert!(ids.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(rfc3339(1_700_000_000_123), "2023-11-14T22:13:20.123Z");
    }

    #[test]
    fn urls_are_shown_without_their_password() {
        assert_eq!(
            redact("postgres://omomo:s3cret@db:5432/omomo"),
            "postgres://omomo:***@db:5432/omomo"
        );
        assert_eq!(redact("postgres://db/omomo"), "postgres://db/omomo");
        assert_eq!(redact("sqlite:/tmp/x.db"), "sqlite:/tmp/x.db");
    }

    #[tokio::test]
    async fn an_unknown_queue_url_is_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let err = connect(dir.path(), Some("redis://localhost"))
            .await
            .unwrap_err();
        assert!(matches!(err, DbError::UnknownUrl { .. }), "{err}");
        assert!(err.to_string().contains("postgres://"), "{err}");
    }
}
