//! API tokens and the [`Tenant`] every request acts for.
//!
//! A token is `omomo_` + 64 hex digits (32 random bytes). Only its SHA-256
//! is stored (`api_tokens.token_sha256`); the plain token is shown once, by
//! `omomo token create`. Every capture and job row carries its tenant, and
//! every query filters on it, so another tenant's ids answer 404 exactly
//! like ids that never existed.
//!
//! In development mode (`--dev`, loopback only) a request without an
//! `Authorization` header acts as tenant [`DEV_TENANT`]; a request that does
//! send a token is still checked.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::extract::FromRequestParts;
use axum::http::header::AUTHORIZATION;
use axum::http::request::Parts;
use sha2::{Digest, Sha256};

use crate::AppState;
use crate::db::{self, Db};
use crate::error::AppError;
use crate::with_db;

/// The tenant of unauthenticated requests in development mode.
pub const DEV_TENANT: &str = "dev";

/// How long a verified token stays in the in-memory cache.
const CACHE_TTL: Duration = Duration::from_secs(60);

/// The tenant a request acts for; extracting it authenticates the request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tenant(pub String);

/// Verifies bearer tokens against the database, with a short cache so that
/// polling clients cost one hash, not one query, per request.
#[derive(Debug)]
pub struct Authenticator {
    db: Db,
    dev: bool,
    cache: Mutex<HashMap<String, (String, Instant)>>,
}

impl Authenticator {
    /// Checks tokens in `db`; `dev` lets requests without a token through.
    pub fn new(db: Db, dev: bool) -> Self {
        Self {
            db,
            dev,
            cache: Mutex::new(HashMap::new()),
        }
    }

    /// The tenant of an `Authorization` header value (or of its absence).
    pub async fn authenticate(&self, header: Option<&str>) -> Result<Tenant, AppError> {
        let Some(header) = header else {
            if self.dev {
                return Ok(Tenant(DEV_TENANT.to_owned()));
            }
            return Err(unauthorized(
                "send an API token as `Authorization: Bearer <token>`",
            ));
        };
        let token = header
            .strip_prefix("Bearer ")
            .or_else(|| header.strip_prefix("bearer "))
            .map(str::trim)
            .filter(|t| !t.is_empty())
            .ok_or_else(|| unauthorized("the Authorization header must be `Bearer <token>`"))?;
        let digest = sha256_hex(token.as_bytes());
        if let Some(tenant) = self.cached(&digest) {
            return Ok(Tenant(tenant));
        }
        const SQL: &str = "SELECT tenant FROM api_tokens WHERE token_sha256 = $1";
        let tenant: Option<String> = with_db!(&self.db, pool => sqlx::query_scalar(SQL)
            .bind(&digest)
            .fetch_optional(pool)
            .await?);
        let tenant = tenant.ok_or_else(|| unauthorized("unknown API token"))?;
        if let Ok(mut cache) = self.cache.lock() {
            if cache.len() > 10_000 {
                cache.clear();
            }
            cache.insert(digest, (tenant.clone(), Instant::now()));
        }
        Ok(Tenant(tenant))
    }

    fn cached(&self, digest: &str) -> Option<String> {
        let cache = self.cache.lock().ok()?;
        let (tenant, at) = cache.get(digest)?;
        (at.elapsed() < CACHE_TTL).then(|| tenant.clone())
    }
}

fn unauthorized(detail: &str) -> AppError {
    AppError::Unauthorized {
        detail: detail.to_owned(),
    }
}

impl FromRequestParts<AppState> for Tenant {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, AppError> {
        let header = match parts.headers.get(AUTHORIZATION) {
            None => None,
            Some(v) => Some(
                v.to_str()
                    .map_err(|_| unauthorized("the Authorization header is not ASCII"))?,
            ),
        };
        state.auth.authenticate(header).await
    }
}

/// A token just created; `token` is shown once and never stored.
#[derive(Debug, Clone)]
pub struct NewToken {
    /// Token id (`tok_` + ULID), safe to log.
    pub id: String,
    /// The secret bearer token.
    pub token: String,
}

/// Why a token could not be created.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TokenError {
    /// Another token already has this name.
    #[error("a token named {name:?} already exists")]
    NameTaken {
        /// The requested name.
        name: String,
    },
    /// The name or tenant is empty or not printable ASCII.
    #[error("{field} must be 1–64 characters of letters, digits, '-', '_' or '.', got {value:?}")]
    BadName {
        /// `name` or `tenant`.
        field: &'static str,
        /// The refused value.
        value: String,
    },
    /// The operating system's random source failed.
    #[error("no randomness for the token: {0}")]
    Random(String),
    /// The database failed.
    #[error("token database: {0}")]
    Db(#[from] sqlx::Error),
}

/// Creates a token called `name` for `tenant` and returns it (once).
pub async fn create_token(db: &Db, name: &str, tenant: &str) -> Result<NewToken, TokenError> {
    for (field, value) in [("name", name), ("tenant", tenant)] {
        let ok = (1..=64).contains(&value.len())
            && value
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
        if !ok {
            return Err(TokenError::BadName {
                field,
                value: value.to_owned(),
            });
        }
    }
    let mut secret = [0u8; 32];
    getrandom::fill(&mut secret).map_err(|e| TokenError::Random(e.to_string()))?;
    let token = format!("omomo_{}", hex(&secret));
    let id = format!("tok_{}", db::new_ulid());
    const SQL: &str = "INSERT INTO api_tokens (id, name, tenant, token_sha256, created_at_ms) \
                       VALUES ($1, $2, $3, $4, $5)";
    let digest = sha256_hex(token.as_bytes());
    let result = with_db!(db, pool => sqlx::query(SQL)
        .bind(&id)
        .bind(name)
        .bind(tenant)
        .bind(&digest)
        .bind(db::now_ms())
        .execute(pool)
        .await
        .map(|_| ()));
    match result {
        Ok(_) => Ok(NewToken { id, token }),
        Err(sqlx::Error::Database(e)) if e.is_unique_violation() => Err(TokenError::NameTaken {
            name: name.to_owned(),
        }),
        Err(e) => Err(e.into()),
    }
}

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lowercase hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut out = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        out.push(DIGITS[(b >> 4) as usize] as char);
        out.push(DIGITS[(b & 15) as usize] as char);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn tokens_authenticate_their_tenant_and_are_stored_hashed() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::open(dir.path()).await.unwrap();
        let new = create_token(&pool, "ci", "acme").await.unwrap();
        assert!(new.token.starts_with("omomo_") && new.token.len() == 6 + 64);
        let stored: String = sqlx::query_scalar("SELECT token_sha256 FROM api_tokens")
            .fetch_one(pool.as_sqlite().unwrap())
            .await
            .unwrap();
        assert_ne!(stored, new.token);
        assert_eq!(stored, sha256_hex(new.token.as_bytes()));

        let auth = Authenticator::new(pool.clone(), false);
        let header = format!("Bearer {}", new.token);
        assert_eq!(
            auth.authenticate(Some(&header)).await.unwrap(),
            Tenant("acme".into())
        );
        // Second time from the cache.
        assert_eq!(
            auth.authenticate(Some(&header)).await.unwrap(),
            Tenant("acme".into())
        );
        for bad in [
            None,
            Some("Bearer omomo_nope"),
            Some("Basic abc"),
            Some("Bearer "),
        ] {
            let err = auth.authenticate(bad).await.unwrap_err();
            assert_eq!(err.code(), "unauthorized", "{bad:?}");
        }
        assert!(matches!(
            create_token(&pool, "ci", "other").await,
            Err(TokenError::NameTaken { .. })
        ));
        assert!(matches!(
            create_token(&pool, "has space", "x").await,
            Err(TokenError::BadName { field: "name", .. })
        ));
    }

    #[tokio::test]
    async fn dev_mode_lets_tokenless_requests_in_but_still_checks_tokens() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::open(dir.path()).await.unwrap();
        let auth = Authenticator::new(pool, true);
        assert_eq!(auth.authenticate(None).await.unwrap().0, DEV_TENANT);
        assert!(auth.authenticate(Some("Bearer wrong")).await.is_err());
    }

    #[test]
    fn sha256_matches_the_standard_test_vector() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
