//! Blob storage for uploads and job outputs, through `object_store`.
//!
//! The default is a `LocalFileSystem` rooted at `<data dir>/objects`; any
//! other `ObjectStore` (S3, GCS, memory) fits behind [`BlobStore::new`].
//! Keys are built only here, from server-made ids, never from client input:
//! `captures/<id>/<part>` and `jobs/<id>/sample-<n>.<ext>`. A local `put`
//! writes a temporary file and renames it, so a killed process leaves either
//! the old object or the new one, never half a file.

use std::ops::Range;
use std::path::Path;
use std::sync::Arc;

use bytes::Bytes;
use futures::TryStreamExt;
use object_store::local::LocalFileSystem;
use object_store::path::Path as ObjectPath;
use object_store::{ObjectStore, ObjectStoreExt, PutPayload};

use crate::api::OutputFormat;

/// The part of a capture upload a blob holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapturePart {
    /// The pose log as uploaded.
    PoseLog,
    /// The mesh as uploaded.
    Mesh,
    /// The rig offset JSON as uploaded.
    Offset,
}

impl CapturePart {
    fn name(self) -> &'static str {
        match self {
            Self::PoseLog => "pose_log",
            Self::Mesh => "mesh",
            Self::Offset => "offset",
        }
    }
}

/// Shared handle to the object store.
#[derive(Debug, Clone)]
pub struct BlobStore {
    inner: Arc<dyn ObjectStore>,
}

impl BlobStore {
    /// Wraps any object store.
    pub fn new(inner: Arc<dyn ObjectStore>) -> Self {
        Self { inner }
    }

    /// A local store under `<data_dir>/objects`, created if missing.
    pub fn local(data_dir: &Path) -> Result<Self, object_store::Error> {
        let root = data_dir.join("objects");
        std::fs::create_dir_all(&root).map_err(|source| object_store::Error::Generic {
            store: "LocalFileSystem",
            source: Box::new(source),
        })?;
        Ok(Self::new(Arc::new(LocalFileSystem::new_with_prefix(root)?)))
    }

    /// Key of one part of a capture.
    pub fn capture_key(capture_id: &str, part: CapturePart) -> ObjectPath {
        ObjectPath::from(format!("captures/{capture_id}/{}", part.name()))
    }

    /// Key of one output file of a job.
    pub fn output_key(job_id: &str, sample: u32, format: OutputFormat) -> ObjectPath {
        ObjectPath::from(format!("jobs/{job_id}/sample-{sample}.{}", format.ext()))
    }

    /// The store `url` names (`s3://BUCKET/PREFIX`, `file:///DIR`), or the
    /// local store under `data_dir` when `url` is `None`. S3 credentials,
    /// region and endpoint come from the standard `AWS_*` variables
    /// (`AWS_ENDPOINT` and `AWS_ALLOW_HTTP=true` for a local S3-compatible
    /// server).
    pub fn open(data_dir: &Path, url: Option<&str>) -> Result<Self, object_store::Error> {
        let Some(url) = url else {
            return Self::local(data_dir);
        };
        let generic = |message: String| object_store::Error::Generic {
            store: "storage URL",
            source: message.into(),
        };
        if let Some(rest) = url.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            if bucket.is_empty() {
                return Err(generic(format!(
                    "{url:?} names no bucket; use s3://BUCKET/PREFIX"
                )));
            }
            let s3 = object_store::aws::AmazonS3Builder::from_env()
                .with_bucket_name(bucket)
                .build()?;
            let prefix = prefix.trim_matches('/');
            return Ok(if prefix.is_empty() {
                Self::new(Arc::new(s3))
            } else {
                Self::new(Arc::new(object_store::prefix::PrefixStore::new(s3, prefix)))
            });
        }
        if let Some(dir) = url.strip_prefix("file://") {
            std::fs::create_dir_all(dir).map_err(|source| object_store::Error::Generic {
                store: "LocalFileSystem",
                source: Box::new(source),
            })?;
            return Ok(Self::new(Arc::new(LocalFileSystem::new_with_prefix(dir)?)));
        }
        Err(generic(format!(
            "{url:?}: use s3://BUCKET/PREFIX or file:///DIR (or leave it out for the data directory)"
        )))
    }

    /// Stores `bytes` at `key`, replacing what was there.
    pub async fn put(&self, key: &ObjectPath, bytes: Bytes) -> Result<(), object_store::Error> {
        self.inner.put(key, PutPayload::from(bytes)).await?;
        Ok(())
    }

    /// The whole object at `key`.
    pub async fn get(&self, key: &ObjectPath) -> Result<Bytes, object_store::Error> {
        self.inner.get(key).await?.bytes().await
    }

    /// Bytes `range` of the object at `key`.
    pub async fn get_range(
        &self,
        key: &ObjectPath,
        range: Range<u64>,
    ) -> Result<Bytes, object_store::Error> {
        self.inner.get_range(key, range).await
    }

    /// Deletes every object whose key starts with `prefix/` (a capture's or a
    /// job's folder). Missing objects are not an error.
    pub async fn delete_prefix(&self, prefix: &str) -> Result<(), object_store::Error> {
        let prefix = ObjectPath::from(prefix);
        let keys: Vec<ObjectPath> = self
            .inner
            .list(Some(&prefix))
            .map_ok(|meta| meta.location)
            .try_collect()
            .await?;
        for key in keys {
            match self.inner.delete(&key).await {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Writes and reads back a probe object (for `/readyz`).
    pub async fn probe(&self) -> Result<(), object_store::Error> {
        let key = ObjectPath::from("probe/readyz");
        self.put(&key, Bytes::from_static(b"ok")).await?;
        self.get(&key).await.map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn local_store_round_trips_ranges_and_deletes_folders() {
        let dir = tempfile::tempdir().unwrap();
        let store = BlobStore::local(dir.path()).unwrap();
        let key = BlobStore::output_key("job_1", 0, OutputFormat::Glb);
        assert_eq!(key.as_ref(), "jobs/job_1/sample-0.glb");
        store
            .put(&key, Bytes::from_static(b"0123456789"))
            .await
            .unwrap();
        assert_eq!(&store.get(&key).await.unwrap()[..], b"0123456789");
        assert_eq!(&store.get_range(&key, 2..5).await.unwrap()[..], b"234");
        assert!(dir.path().join("objects/jobs/job_1/sample-0.glb").exists());
        store.delete_prefix("jobs/job_1").await.unwrap();
        assert!(matches!(
            store.get(&key).await,
            Err(object_store::Error::NotFound { .. })
        ));
        store.delete_prefix("jobs/never-existed").await.unwrap();
        store.probe().await.unwrap();
    }

    #[test]
    fn storage_urls_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let shared = dir.path().join("shared");
        let url = format!("file://{}", shared.display());
        BlobStore::open(dir.path(), Some(&url)).unwrap();
        assert!(shared.is_dir());
        for bad in ["ftp://x/y", "s3:///prefix", "objects"] {
            let err = BlobStore::open(dir.path(), Some(bad)).unwrap_err();
            assert!(err.to_string().contains("s3://BUCKET"), "{bad}: {err}");
        }
    }
}
