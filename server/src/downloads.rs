//! Serving stored output files: `ETag`, `If-None-Match`, `If-Range`,
//! single-range `Range` requests (RFC 9110 §14), content types and
//! `Content-Disposition` file names.

use std::ops::Range;

use axum::body::Body;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::Response;
use object_store::path::Path as ObjectPath;

use crate::error::AppError;
use crate::jobs::rows::OutputRow;
use crate::store::BlobStore;

/// What a `Range` header asks of a file of `size` bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RangeRequest {
    /// No usable range: send everything (also for multi-range and
    /// malformed headers, which RFC 9110 lets a server ignore).
    Full,
    /// Bytes `start..end` (end exclusive).
    Partial(Range<u64>),
    /// The range lies outside the file (416).
    Unsatisfiable,
}

/// Parses a `Range` header value for a file of `size` bytes.
pub fn parse_range(value: &str, size: u64) -> RangeRequest {
    let Some(spec) = value.trim().strip_prefix("bytes=") else {
        return RangeRequest::Full;
    };
    if spec.contains(',') {
        return RangeRequest::Full;
    }
    let Some((first, last)) = spec.trim().split_once('-') else {
        return RangeRequest::Full;
    };
    let (first, last) = (first.trim(), last.trim());
    if first.is_empty() {
        // Suffix range: the last `n` bytes.
        let Ok(n) = last.parse::<u64>() else {
            return RangeRequest::Full;
        };
        if n == 0 || size == 0 {
            return RangeRequest::Unsatisfiable;
        }
        return RangeRequest::Partial(size.saturating_sub(n)..size);
    }
    let Ok(start) = first.parse::<u64>() else {
        return RangeRequest::Full;
    };
    let end = if last.is_empty() {
        size
    } else {
        match last.parse::<u64>() {
            Ok(l) if l >= start => l.saturating_add(1).min(size),
            _ => return RangeRequest::Full,
        }
    };
    if start >= size {
        return RangeRequest::Unsatisfiable;
    }
    RangeRequest::Partial(start..end)
}

/// Whether an `If-None-Match` value matches `etag` (weak comparison).
pub fn etag_matches(if_none_match: &str, etag: &str) -> bool {
    let strip = |t: &str| t.trim().trim_start_matches("W/").to_owned();
    if_none_match.trim() == "*" || if_none_match.split(',').any(|t| strip(t) == strip(etag))
}

/// The response for a `GET` of `output` of job `job_id`.
pub async fn respond(
    store: &BlobStore,
    job_id: &str,
    output: &OutputRow,
    headers: &HeaderMap,
) -> Result<Response, AppError> {
    let etag = format!("\"{}\"", output.sha256);
    let header_str = |name: header::HeaderName| headers.get(name).and_then(|v| v.to_str().ok());
    let mut builder = Response::builder()
        .header(header::ETAG, &etag)
        .header(header::ACCEPT_RANGES, "bytes")
        .header(
            header::CACHE_CONTROL,
            "private, max-age=31536000, immutable",
        );
    if header_str(header::IF_NONE_MATCH).is_some_and(|v| etag_matches(v, &etag)) {
        return builder
            .status(StatusCode::NOT_MODIFIED)
            .body(Body::empty())
            .map_err(AppError::internal);
    }
    let range_allowed = header_str(header::IF_RANGE).is_none_or(|v| v.trim() == etag);
    let range = match header_str(header::RANGE) {
        Some(v) if range_allowed => parse_range(v, output.bytes),
        _ => RangeRequest::Full,
    };
    let file_name = format!("{job_id}-sample{}.{}", output.sample, output.format.ext());
    builder = builder
        .header(header::CONTENT_TYPE, output.format.content_type())
        .header(
            header::CONTENT_DISPOSITION,
            HeaderValue::from_str(&format!("attachment; filename=\"{file_name}\""))
                .map_err(AppError::internal)?,
        );
    let key = ObjectPath::from(output.object_key.as_str());
    match range {
        RangeRequest::Unsatisfiable => Err(AppError::RangeNotSatisfiable { size: output.bytes }),
        RangeRequest::Full => {
            let bytes = store.get(&key).await?;
            // The store may be another node's S3 bucket: serve only what the
            // worker wrote.
            if crate::auth::sha256_hex(&bytes) != output.sha256 {
                return Err(AppError::internal(format!(
                    "stored output {} does not match its recorded SHA-256",
                    output.object_key
                )));
            }
            builder
                .status(StatusCode::OK)
                .header(header::CONTENT_LENGTH, bytes.len())
                .body(Body::from(bytes))
                .map_err(AppError::internal)
        }
        RangeRequest::Partial(r) => {
            let bytes = store.get_range(&key, r.clone()).await?;
            builder
                .status(StatusCode::PARTIAL_CONTENT)
                .header(
                    header::CONTENT_RANGE,
                    format!("bytes {}-{}/{}", r.start, r.end - 1, output.bytes),
                )
                .header(header::CONTENT_LENGTH, bytes.len())
                .body(Body::from(bytes))
                .map_err(AppError::internal)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_follow_rfc_9110() {
        use RangeRequest::*;
        let cases = [
            ("bytes=0-9", 100, Partial(0..10)),
            ("bytes=90-", 100, Partial(90..100)),
            ("bytes=90-200", 100, Partial(90..100)),
            ("bytes=-10", 100, Partial(90..100)),
            ("bytes=-500", 100, Partial(0..100)),
            ("bytes=100-", 100, Unsatisfiable),
            ("bytes=-0", 100, Unsatisfiable),
            ("bytes=5-2", 100, Full),
            ("bytes=0-1,5-6", 100, Full),
            ("items=0-1", 100, Full),
            ("bytes=a-b", 100, Full),
        ];
        for (header, size, want) in cases {
            assert_eq!(parse_range(header, size), want, "{header}");
        }
    }

    #[test]
    fn etags_compare_weakly_and_in_lists() {
        assert!(etag_matches("\"abc\"", "\"abc\""));
        assert!(etag_matches("W/\"abc\"", "\"abc\""));
        assert!(etag_matches("\"x\", \"abc\"", "\"abc\""));
        assert!(etag_matches("*", "\"abc\""));
        assert!(!etag_matches("\"abd\"", "\"abc\""));
    }
}
