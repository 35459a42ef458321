//! Captures: an uploaded pose log, mesh and optional rig offset, checked by
//! ingesting them once at upload time, stored as uploaded.
//!
//! The files go to the object store first and the `captures` row is
//! written last, so a row never points at missing files (a crash in between
//! leaves unreferenced blobs, never a broken capture).

pub mod ingest;
pub mod upload;

use bytes::Bytes;
use sqlx::{Row, SqlitePool};

use crate::api::{CaptureResponse, UploadedFile};
use crate::auth::Tenant;
use crate::config::LimitsConfig;
use crate::db;
use crate::error::AppError;
use crate::store::{BlobStore, CapturePart};
use ingest::CaptureFiles;
use upload::CaptureUpload;

/// Capture operations on behalf of tenants.
#[derive(Debug, Clone)]
pub struct CaptureService {
    db: SqlitePool,
    store: BlobStore,
    limits: LimitsConfig,
}

impl CaptureService {
    /// A service over `db` and `store`.
    pub fn new(db: SqlitePool, store: BlobStore, limits: LimitsConfig) -> Self {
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
        sqlx::query(
            "INSERT INTO captures (id, tenant, created_at_ms, pose_log_name, pose_log_bytes, \
             mesh_name, mesh_bytes, offset_name, offset_bytes, options_json, report_json, frames, duration_s) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&id)
        .bind(&tenant.0)
        .bind(db::now_ms())
        .bind(&files.pose_log_name)
        .bind(files.pose_log.len() as i64)
        .bind(&files.mesh_name)
        .bind(files.mesh.len() as i64)
        .bind(offset_name)
        .bind(files.offset.as_ref().map(|o| o.len() as i64))
        .bind(files.options.to_string())
        .bind(ingested.report.to_string())
        .bind(ingested.frames as i64)
        .bind(ingested.duration_s)
        .execute(&self.db)
        .await?;
        self.get(tenant, &id).await
    }

    /// The capture `id` of `tenant`.
    pub async fn get(&self, tenant: &Tenant, id: &str) -> Result<CaptureResponse, AppError> {
        let row = sqlx::query(
            "SELECT id, created_at_ms, pose_log_name, pose_log_bytes, mesh_name, mesh_bytes, \
             offset_name, offset_bytes, options_json, report_json, frames, duration_s \
             FROM captures WHERE id = ? AND tenant = ?",
        )
        .bind(id)
        .bind(&tenant.0)
        .fetch_optional(&self.db)
        .await?
        .ok_or_else(|| not_found(id))?;
        let json = |col: &str| -> Result<serde_json::Value, AppError> {
            let text: String = row.try_get(col)?;
            serde_json::from_str(&text).map_err(AppError::internal)
        };
        let offset_name: Option<String> = row.try_get("offset_name")?;
        let offset_bytes: Option<i64> = row.try_get("offset_bytes")?;
        Ok(CaptureResponse {
            id: row.try_get("id")?,
            created_at: db::rfc3339(row.try_get("created_at_ms")?),
            pose_log: UploadedFile {
                name: row.try_get("pose_log_name")?,
                bytes: row.try_get::<i64, _>("pose_log_bytes")? as u64,
            },
            mesh: UploadedFile {
                name: row.try_get("mesh_name")?,
                bytes: row.try_get::<i64, _>("mesh_bytes")? as u64,
            },
            offset: offset_name.map(|name| UploadedFile {
                name,
                bytes: offset_bytes.unwrap_or(0) as u64,
            }),
            options: json("options_json")?,
            frames: row.try_get::<i64, _>("frames")? as u64,
            duration_s: row.try_get("duration_s")?,
            report: json("report_json")?,
        })
    }

    /// Deletes a capture and its files. Refused while a queued or running
    /// job uses it; finished jobs keep their outputs.
    pub async fn delete(&self, tenant: &Tenant, id: &str) -> Result<(), AppError> {
        let mut tx = self.db.begin_with("BEGIN IMMEDIATE").await?;
        let exists: Option<i64> =
            sqlx::query_scalar("SELECT 1 FROM captures WHERE id = ? AND tenant = ?")
                .bind(id)
                .bind(&tenant.0)
                .fetch_optional(&mut *tx)
                .await?;
        if exists.is_none() {
            return Err(not_found(id));
        }
        let active: i64 = sqlx::query_scalar(
            "SELECT COUNT(*) FROM synthesis_jobs WHERE capture_id = ? AND state IN ('queued', 'running')",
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
        sqlx::query("DELETE FROM captures WHERE id = ?")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        self.store.delete_prefix(&format!("captures/{id}")).await?;
        Ok(())
    }
}

/// The stored files of capture `id` (any tenant: for job runs), or `None`
/// when it was deleted.
pub async fn load_files(
    db: &SqlitePool,
    store: &BlobStore,
    id: &str,
) -> Result<Option<CaptureFiles>, AppError> {
    let Some(row) = sqlx::query(
        "SELECT pose_log_name, mesh_name, offset_name, options_json FROM captures WHERE id = ?",
    )
    .bind(id)
    .fetch_optional(db)
    .await?
    else {
        return Ok(None);
    };
    let offset_name: Option<String> = row.try_get("offset_name")?;
    let offset: Option<Bytes> = match offset_name {
        Some(_) => Some(
            store
                .get(&BlobStore::capture_key(id, CapturePart::Offset))
                .await?,
        ),
        None => None,
    };
    let options: String = row.try_get("options_json")?;
    Ok(Some(CaptureFiles {
        pose_log_name: row.try_get("pose_log_name")?,
        pose_log: store
            .get(&BlobStore::capture_key(id, CapturePart::PoseLog))
            .await?,
        mesh_name: row.try_get("mesh_name")?,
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
