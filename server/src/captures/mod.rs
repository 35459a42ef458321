//! Captures: an uploaded pose log, mesh and optional rig offset, checked by
//! ingesting them once at upload time, stored as uploaded.
//!
//! The files go to the object store first and the `captures` row is
//! written last, so a row never points at missing files (a crash in between
//! leaves unreferenced blobs, never a broken capture).

pub mod ingest;
pub mod upload;

use bytes::Bytes;

use crate::api::{CaptureResponse, UploadedFile};
use crate::auth::Tenant;
use crate::config::LimitsConfig;
use crate::db::{self, BeginLocked, Db, DbRow};
use crate::error::AppError;
use crate::store::{BlobStore, CapturePart};
use crate::with_db;
use ingest::CaptureFiles;
use upload::CaptureUpload;

/// Capture operations on behalf of tenants.
#[derive(Debug, Clone)]
pub struct CaptureService {
    db: Db,
    store: BlobStore,
    limits: LimitsConfig,
}

impl CaptureService {
    /// A service over `db` and `store`.
    pub fn new(db: Db, store: BlobStore, limits: LimitsConfig) -> Self {
        Self { db, store, limits }
    }

    /// Ingests and stores an upload.
    pub async fn create(
        &self,
        tenant: &Tenant,
        upload: CaptureUpload,
    ) -> Result<CaptureResponse, AppError> {
        let files = CaptureFiles {
            pose_log_name: upload.pose_log.file_name,
            pose_log: upload.pose_log.bytes,
            mesh_name: upload.mesh.file_name,
            mesh: upload.mesh.bytes,
            offset: upload.offset.as_ref().map(|o| o.bytes.clone()),
            options: upload.options,
        };
        let limits = self.limits.clone();
        let (files, ingested) = tokio::task::spawn_blocking(move || {
            let result = ingest::ingest(&files, &limits);
            (files, result)
        })
        .await
        .map_err(AppError::internal)?;
        let ingested = ingested?;
        let id = format!("cap_{}", db::new_ulid());
        self.store
            .put(
                &BlobStore::capture_key(&id, CapturePart::PoseLog),
                files.pose_log.clone(),
            )
            .await?;
        self.store
            .put(
                &BlobStore::capture_key(&id, CapturePart::Mesh),
                files.mesh.clone(),
            )
            .await?;
        if let Some(offset) = &files.offset {
            self.store
                .put(
                    &BlobStore::capture_key(&id, CapturePart::Offset),
                    offset.clone(),
                )
                .await?;
        }
        let offset_name = upload.offset.as_ref().map(|o| o.file_name.clone());
        const SQL: &str = "INSERT INTO captures (id, tenant, created_at_ms, pose_log_name, \
             pose_log_bytes, mesh_name, mesh_bytes, offset_name, offset_bytes, options_json, \
             report_json, frames, duration_s) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)";
        with_db!(&self.db, pool => sqlx::query(SQL)
            .bind(&id)
            .bind(&tenant.0)
            .bind(db::now_ms())
            .bind(&files.pose_log_name)
            .bind(files.pose_log.len() as i64)
            .bind(&files.mesh_name)
            .bind(files.mesh.len() as i64)
            .bind(&offset_name)
            .bind(files.offset.as_ref().map(|o| o.len() as i64))
            .bind(files.options.to_string())
            .bind(ingested.report.to_string())
            .bind(ingested.frames as i64)
            .bind(ingested.duration_s)
            .execute(pool)
            .await
            .map(|_| ())?);
        self.get(tenant, &id).await
    }

    /// The capture `id` of `tenant`.
    pub async fn get(&self, tenant: &Tenant, id: &str) -> Result<CaptureResponse, AppError> {
        const SQL: &str = "SELECT id, created_at_ms, pose_log_name, pose_log_bytes, mesh_name, \
             mesh_bytes, offset_name, offset_bytes, options_json, report_json, frames, duration_s \
             FROM captures WHERE id = $1 AND tenant = $2";
        with_db!(&self.db, pool => {
            let row = sqlx::query(SQL)
                .bind(id)
                .bind(&tenant.0)
                .fetch_optional(pool)
                .await?
                .ok_or_else(|| not_found(id))?;
            capture_from_row(&row)
        })
    }

    /// Deletes a capture and its files. Refused while a queued or running
    /// job uses it; finished jobs keep their outputs.
    pub async fn delete(&self, tenant: &Tenant, id: &str) -> Result<(), AppError> {
        with_db!(&self.db, pool => {
            let mut tx = pool.begin_locked(&tenant.0).await?;
            let exists: Option<i32> =
                sqlx::query_scalar("SELECT 1 FROM captures WHERE id = $1 AND tenant = $2")
                    .bind(id)
                    .bind(&tenant.0)
                    .fetch_optional(&mut *tx)
                    .await?;
            if exists.is_none() {
                return Err(not_found(id));
            }
            let active: i64 = sqlx::query_scalar(
                "SELECT COUNT(*) FROM synthesis_jobs WHERE capture_id = $1 AND state IN ('queued', 'running')",
            )
            .bind(id)
            .fetch_one(&mut *tx)
            .await?;
            if active > 0 {
                return Err(AppError::Conflict {
                    code: "capture_in_use",
                    detail: format!(
                        "{active} queued or running job(s) use capture {id}; cancel them first"
                    ),
                });
            }
            sqlx::query("DELETE FROM captures WHERE id = $1")
                .bind(id)
                .execute(&mut *tx)
                .await?;
            tx.commit().await?;
        });
        self.store.delete_prefix(&format!("captures/{id}")).await?;
        Ok(())
    }
}

fn capture_from_row(row: &impl DbRow) -> Result<CaptureResponse, AppError> {
    let json = |col: &str| -> Result<serde_json::Value, AppError> {
        serde_json::from_str(&row.text(col)?).map_err(AppError::internal)
    };
    let offset_name = row.opt_text("offset_name")?;
    let offset_bytes = row.opt_int("offset_bytes")?;
    Ok(CaptureResponse {
        id: row.text("id")?,
        created_at: db::rfc3339(row.int("created_at_ms")?),
        pose_log: UploadedFile {
            name: row.text("pose_log_name")?,
            bytes: row.int("pose_log_bytes")? as u64,
        },
        mesh: UploadedFile {
            name: row.text("mesh_name")?,
            bytes: row.int("mesh_bytes")? as u64,
        },
        offset: offset_name.map(|name| UploadedFile {
            name,
            bytes: offset_bytes.unwrap_or(0) as u64,
        }),
        options: json("options_json")?,
        frames: row.int("frames")? as u64,
        duration_s: row.real("duration_s")?,
        report: json("report_json")?,
    })
}

/// The stored files of capture `id` (any tenant: for job runs), or `None`
/// when it was deleted.
pub async fn load_files(
    db: &Db,
    store: &BlobStore,
    id: &str,
) -> Result<Option<CaptureFiles>, AppError> {
    const SQL: &str =
        "SELECT pose_log_name, mesh_name, offset_name, options_json FROM captures WHERE id = $1";
    let row: Option<(String, String, Option<String>, String)> =
        with_db!(db, pool => sqlx::query_as(SQL).bind(id).fetch_optional(pool).await?);
    let Some((pose_log_name, mesh_name, offset_name, options)) = row else {
        return Ok(None);
    };
    let offset: Option<Bytes> = match offset_name {
        Some(_) => Some(
            store
                .get(&BlobStore::capture_key(id, CapturePart::Offset))
                .await?,
        ),
        None => None,
    };
    Ok(Some(CaptureFiles {
        pose_log_name,
        pose_log: store
            .get(&BlobStore::capture_key(id, CapturePart::PoseLog))
            .await?,
        mesh_name,
        mesh: store
            .get(&BlobStore::capture_key(id, CapturePart::Mesh))
            .await?,
        offset,
        options: serde_json::from_str(&options).map_err(AppError::internal)?,
    }))
}

fn not_found(id: &str) -> AppError {
    AppError::not_found("capture_not_found", format!("no capture {id}"))
}
