//! The SQLite database: one file, `omomo.db`, in the data directory.
//!
//! It holds two schemas side by side: apalis' queue tables (`Jobs`,
//! `Workers`, versioned by sqlx migrations in `_sqlx_migrations`) and the
//! server's own tables (tokens, captures, jobs, outputs, idempotency keys),
//! versioned by `PRAGMA user_version` with the steps in [`MIGRATIONS`].
//! The server's `synthesis_jobs` table is the source of truth for what
//! clients see; apalis' `Jobs` table only decides which worker runs what,
//! when. (SQLite table names ignore case, so ours cannot be called `jobs`.)
//!
//! Connections use WAL with `synchronous = NORMAL`: a committed transaction
//! survives a killed process (kill -9), and the database stays consistent
//! on power loss, losing at most the last transactions.

use std::path::Path;
use std::str::FromStr;
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Executor, SqlitePool};
use ulid::Ulid;

/// The database file's name inside the data directory.
pub const DB_FILE: &str = "omomo.db";

/// The server's schema, one step per `user_version`. Never edit a step
/// that shipped; append a new one.
const MIGRATIONS: &[&str] = &[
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
];

/// Why the database could not be opened.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DbError {
    /// SQLite refused to open or migrate the file.
    #[error("database {path}: {source}")]
    Open {
        /// The database file.
        path: String,
        /// The driver's error.
        #[source]
        source: sqlx::Error,
    },
    /// apalis' queue migrations failed.
    #[error("database {path}: queue migrations: {source}")]
    QueueMigrations {
        /// The database file.
        path: String,
        /// The migrator's error.
        #[source]
        source: sqlx::migrate::MigrateError,
    },
    /// The file was written by a newer server.
    #[error("database {path} has schema version {found}, this server knows up to {known}")]
    TooNew {
        /// The database file.
        path: String,
        /// `user_version` in the file.
        found: i64,
        /// The newest version this build knows.
        known: usize,
    },
}

/// Opens (creating if needed) the database in `data_dir` and brings both
/// schemas up to date.
pub async fn open(data_dir: &Path) -> Result<SqlitePool, DbError> {
    let path = data_dir.join(DB_FILE);
    let shown = path.display().to_string();
    let open_err = |source| DbError::Open {
        path: shown.clone(),
        source,
    };
    let options = SqliteConnectOptions::from_str("sqlite:")
        .map_err(open_err)?
        .filename(&path)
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
    migrate(&pool).await.map_err(|e| match e {
        MigrateStep::Sql(source) => DbError::Open {
            path: shown.clone(),
            source,
        },
        MigrateStep::TooNew(found) => DbError::TooNew {
            path: shown.clone(),
            found,
            known: MIGRATIONS.len(),
        },
    })?;
    Ok(pool)
}

enum MigrateStep {
    Sql(sqlx::Error),
    TooNew(i64),
}

async fn migrate(pool: &SqlitePool) -> Result<(), MigrateStep> {
    let mut conn = pool.acquire().await.map_err(MigrateStep::Sql)?;
    let version: i64 = sqlx::query_scalar("PRAGMA user_version")
        .fetch_one(&mut *conn)
        .await
        .map_err(MigrateStep::Sql)?;
    if version as usize > MIGRATIONS.len() {
        return Err(MigrateStep::TooNew(version));
    }
    for (index, step) in MIGRATIONS.iter().enumerate().skip(version as usize) {
        // BEGIN IMMEDIATE so that two processes opening the same fresh file
        // cannot both run a step.
        conn.execute("BEGIN IMMEDIATE")
            .await
            .map_err(MigrateStep::Sql)?;
        let current: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(&mut *conn)
            .await
            .map_err(MigrateStep::Sql)?;
        if current as usize > index {
            conn.execute("ROLLBACK").await.map_err(MigrateStep::Sql)?;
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
        let pool = open(dir.path()).await.unwrap();
        sqlx::query("INSERT INTO api_tokens VALUES ('t1', 'ci', 'acme', 'abc', 1)")
            .execute(&pool)
            .await
            .unwrap();
        pool.close().await;
        let pool = open(dir.path()).await.unwrap();
        let version: i64 = sqlx::query_scalar("PRAGMA user_version")
            .fetch_one(&pool)
            .await
            .unwrap();
        assert_eq!(version as usize, MIGRATIONS.len());
        let tenant: String = sqlx::query_scalar("SELECT tenant FROM api_tokens WHERE id = 't1'")
            .fetch_one(&pool)
            .await
            .unwrap();
        assert_eq!(tenant, "acme");
        let queue_tables: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM sqlite_master WHERE name IN ('Jobs', 'Workers')",
        )
        .fetch_one(&pool)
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
}
