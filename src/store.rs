//! Where prepared scenes and batch outputs are kept: a folder or an S3
//! bucket, through the `object_store` crate.
//!
//! Takes a URL (`file:///abs/path`, a plain path, or `s3://bucket/prefix`
//! with feature `aws`, its endpoint and credentials from the usual AWS
//! environment variables); gives a [`Store`] with blocking `get`, `put`
//! (create-only or overwriting) and `list` on keys relative to the URL.
//! This is an edge: the only module that does network or store I/O.
//!
//! - Writes to `file://` are atomic: `object_store` writes a temporary file
//!   beside the target and renames it, so a reader (or a worker killed
//!   mid-write) never leaves a half-written object under its key.
//! - [`Store::put_create`] is create-only (`PutMode::Create`): an object
//!   already there is left as it is and reported as
//!   [`Put::AlreadyThere`], which a batch counts as done by another
//!   worker.
//! - Each error says whether it may pass on retry ([`StoreError::is_transient`]):
//!   a refused or unreachable endpoint may; a bad URL, a missing
//!   feature, a denied permission does not.

use std::sync::Arc;
#[cfg(feature = "aws")]
use std::time::Duration;

use object_store::path::Path as StorePath;
use object_store::{ObjectStore, PutMode, PutOptions, PutPayload};

/// Why a store cannot be opened or used.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// The URL is not a store's.
    #[error(
        "{url:?} is not a store URL: {why} (give file:///ABS/PATH, a path, or s3://BUCKET/PREFIX)"
    )]
    Url {
        /// As given.
        url: String,
        /// Why.
        why: String,
    },
    /// `s3://` without the `aws` feature.
    #[error("{0}: this wayglass was built without s3:// (feature aws)")]
    NoS3(String),
    /// A key that is not a store path.
    #[error("{key:?} is not a store key: {why}")]
    Key {
        /// The key.
        key: String,
        /// Why.
        why: String,
    },
    /// The store refused or failed an operation.
    #[error("{op} {location}: {source}")]
    Op {
        /// What was being done (`get`, `put`, `list`).
        op: &'static str,
        /// The object's URL.
        location: String,
        /// Why.
        source: object_store::Error,
    },
    /// An object larger than the caller allows.
    #[error("{location} is {bytes} bytes, over the {limit} read")]
    TooLarge {
        /// The object's URL.
        location: String,
        /// Its size.
        bytes: u64,
        /// The limit.
        limit: u64,
    },
    /// The runtime behind the blocking calls could not be made.
    #[error("cannot start the store's I/O runtime: {0}")]
    Runtime(std::io::Error),
}

impl StoreError {
    /// Whether the same call may pass if tried again (a batch worker
    /// exits 1 for these, 2 for the others).
    pub fn is_transient(&self) -> bool {
        match self {
            StoreError::Op { source, .. } => matches!(
                source,
                object_store::Error::Generic { .. } | object_store::Error::JoinError { .. }
            ),
            StoreError::Runtime(_) => true,
            _ => false,
        }
    }

    /// Whether this is an object that is not there.
    pub fn is_not_found(&self) -> bool {
        matches!(
            self,
            StoreError::Op {
                source: object_store::Error::NotFound { .. },
                ..
            }
        )
    }
}

/// What [`Store::put_create`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Put {
    /// The object was written.
    Written,
    /// An object was there already and was left as it is.
    AlreadyThere,
}

/// A store opened from a URL (see the module's doc).
#[derive(Clone)]
pub struct Store {
    inner: Arc<dyn ObjectStore>,
    prefix: StorePath,
    url: String,
    runtime: Arc<tokio::runtime::Runtime>,
}

impl std::fmt::Debug for Store {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Store").field("url", &self.url).finish()
    }
}

/// How long one request to a remote store may take, and its retries:
/// short, so that an unreachable endpoint fails in seconds, not minutes.
#[cfg(feature = "aws")]
const REQUEST_TIMEOUT: Duration = Duration::from_secs(30);
#[cfg(feature = "aws")]
const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
#[cfg(feature = "aws")]
const RETRIES: usize = 3;
#[cfg(feature = "aws")]
const RETRY_TIMEOUT: Duration = Duration::from_secs(20);

impl Store {
    /// Opens the store at `url`. A plain path (or `file://`) is made as a
    /// folder if it is not there.
    pub fn open(url: &str) -> Result<Self, StoreError> {
        let bad = |why: String| StoreError::Url {
            url: url.to_owned(),
            why,
        };
        let runtime = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(StoreError::Runtime)?;
        let (inner, prefix, shown): (Arc<dyn ObjectStore>, StorePath, String) =
            if let Some(rest) = url.strip_prefix("s3://") {
                if rest.is_empty() || rest.starts_with('/') {
                    return Err(bad("no bucket".into()));
                }
                let (store, prefix) = open_s3(url)?;
                (store, prefix, url.trim_end_matches('/').to_owned())
            } else {
                let path = match url.strip_prefix("file://") {
                    Some(p) => {
                        if !p.starts_with('/') {
                            return Err(bad("a file:// URL needs an absolute path".into()));
                        }
                        std::path::PathBuf::from(p)
                    }
                    None if url.contains("://") => {
                        return Err(bad(format!(
                            "unknown scheme {:?}",
                            url.split("://").next().unwrap_or("")
                        )))
                    }
                    None if url.is_empty() => return Err(bad("empty".into())),
                    None => std::path::PathBuf::from(url),
                };
                std::fs::create_dir_all(&path)
                    .map_err(|e| bad(format!("cannot make the folder: {e}")))?;
                let path = std::fs::canonicalize(&path)
                    .map_err(|e| bad(format!("cannot resolve the folder: {e}")))?;
                let local = object_store::local::LocalFileSystem::new_with_prefix(&path)
                    .map_err(|e| bad(e.to_string()))?;
                (
                    Arc::new(local),
                    StorePath::default(),
                    format!("file://{}", path.display()),
                )
            };
        Ok(Self {
            inner,
            prefix,
            url: shown,
            runtime: Arc::new(runtime),
        })
    }

    /// The store's URL (a folder's made absolute).
    pub fn url(&self) -> &str {
        &self.url
    }

    /// The URL of the object at `key`.
    pub fn location(&self, key: &str) -> String {
        format!("{}/{}", self.url, key)
    }

    fn path(&self, key: &str) -> Result<StorePath, StoreError> {
        let rel = StorePath::parse(key).map_err(|e| StoreError::Key {
            key: key.to_owned(),
            why: e.to_string(),
        })?;
        if rel.as_ref().is_empty() {
            return Err(StoreError::Key {
                key: key.to_owned(),
                why: "empty".into(),
            });
        }
        Ok(self.prefix.parts().chain(rel.parts()).collect())
    }

    fn op(&self, op: &'static str, key: &str, source: object_store::Error) -> StoreError {
        StoreError::Op {
            op,
            location: self.location(key),
            source,
        }
    }

    /// The object at `key`, or `None` where there is none; refused where
    /// it is over `limit` bytes (checked from its size before it is read).
    pub fn get(&self, key: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        let path = self.path(key)?;
        self.runtime.block_on(async {
            let got = match self.inner.get(&path).await {
                Ok(g) => g,
                Err(object_store::Error::NotFound { .. }) => return Ok(None),
                Err(e) => return Err(self.op("get", key, e)),
            };
            let size = got.meta.size;
            if size > limit {
                return Err(StoreError::TooLarge {
                    location: self.location(key),
                    bytes: size,
                    limit,
                });
            }
            let bytes = got.bytes().await.map_err(|e| self.op("get", key, e))?;
            Ok(Some(bytes.to_vec()))
        })
    }

    /// Whether there is an object at `key`.
    pub fn exists(&self, key: &str) -> Result<bool, StoreError> {
        let path = self.path(key)?;
        self.runtime.block_on(async {
            match self.inner.head(&path).await {
                Ok(_) => Ok(true),
                Err(object_store::Error::NotFound { .. }) => Ok(false),
                Err(e) => Err(self.op("head", key, e)),
            }
        })
    }

    /// Writes `bytes` at `key` unless an object is there already.
    pub fn put_create(&self, key: &str, bytes: Vec<u8>) -> Result<Put, StoreError> {
        let path = self.path(key)?;
        self.runtime.block_on(async {
            let opts = PutOptions {
                mode: PutMode::Create,
                ..PutOptions::default()
            };
            match self
                .inner
                .put_opts(&path, PutPayload::from(bytes), opts)
                .await
            {
                Ok(_) => Ok(Put::Written),
                Err(object_store::Error::AlreadyExists { .. })
                | Err(object_store::Error::Precondition { .. }) => Ok(Put::AlreadyThere),
                Err(e) => Err(self.op("put", key, e)),
            }
        })
    }

    /// Writes `bytes` at `key`, over whatever is there (logs, summaries
    /// made again from the same outputs).
    pub fn put(&self, key: &str, bytes: Vec<u8>) -> Result<(), StoreError> {
        let path = self.path(key)?;
        self.runtime.block_on(async {
            self.inner
                .put(&path, PutPayload::from(bytes))
                .await
                .map(|_| ())
                .map_err(|e| self.op("put", key, e))
        })
    }

    /// The keys under `prefix` (relative to the store), sorted.
    pub fn list(&self, prefix: &str) -> Result<Vec<String>, StoreError> {
        use futures::TryStreamExt;
        let path = self.path(prefix)?;
        let base: Vec<String> = self.prefix.parts().map(|p| p.as_ref().to_owned()).collect();
        self.runtime.block_on(async {
            let metas: Vec<object_store::ObjectMeta> = self
                .inner
                .list(Some(&path))
                .try_collect()
                .await
                .map_err(|e| self.op("list", prefix, e))?;
            let mut keys: Vec<String> = metas
                .into_iter()
                .map(|m| {
                    m.location
                        .parts()
                        .skip(base.len())
                        .map(|p| p.as_ref().to_owned())
                        .collect::<Vec<_>>()
                        .join("/")
                })
                .collect();
            keys.sort();
            Ok(keys)
        })
    }
}

#[cfg(feature = "aws")]
fn open_s3(url: &str) -> Result<(Arc<dyn ObjectStore>, StorePath), StoreError> {
    use object_store::aws::AmazonS3Builder;
    let bad = |why: String| StoreError::Url {
        url: url.to_owned(),
        why,
    };
    // The AWS CLI's name for a custom endpoint, where object_store's own
    // (AWS_ENDPOINT) is not set; plain http is allowed for such an
    // endpoint (a local server), or with AWS_ALLOW_HTTP=true.
    let endpoint = std::env::var("AWS_ENDPOINT")
        .or_else(|_| std::env::var("AWS_ENDPOINT_URL"))
        .ok();
    let allow_http = endpoint
        .as_deref()
        .is_some_and(|e| e.starts_with("http://"))
        || std::env::var("AWS_ALLOW_HTTP").is_ok_and(|v| v == "true");
    // Client options first: the builder keeps allow-http among them.
    let client = object_store::ClientOptions::new()
        .with_timeout(REQUEST_TIMEOUT)
        .with_connect_timeout(CONNECT_TIMEOUT)
        .with_allow_http(allow_http);
    let retry = object_store::RetryConfig {
        max_retries: RETRIES,
        retry_timeout: RETRY_TIMEOUT,
        ..Default::default()
    };
    let mut b = AmazonS3Builder::from_env()
        .with_client_options(client)
        .with_retry(retry)
        .with_url(url);
    if let Some(e) = endpoint {
        b = b.with_endpoint(e);
    }
    if std::env::var("AWS_REGION").is_err() && std::env::var("AWS_DEFAULT_REGION").is_err() {
        b = b.with_region("us-east-1");
    }
    let store = b.build().map_err(|e| bad(e.to_string()))?;
    let rest = url.trim_start_matches("s3://");
    let prefix = rest.split_once('/').map_or("", |(_, p)| p);
    let prefix = StorePath::parse(prefix).map_err(|e| bad(e.to_string()))?;
    Ok((Arc::new(store), prefix))
}

#[cfg(not(feature = "aws"))]
fn open_s3(url: &str) -> Result<(Arc<dyn ObjectStore>, StorePath), StoreError> {
    Err(StoreError::NoS3(url.to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn create_only_leaves_what_is_there() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path().to_str().unwrap()).unwrap();
        assert_eq!(
            s.put_create("a/b.txt", b"one".to_vec()).unwrap(),
            Put::Written
        );
        assert_eq!(
            s.put_create("a/b.txt", b"two".to_vec()).unwrap(),
            Put::AlreadyThere
        );
        assert_eq!(s.get("a/b.txt", 10).unwrap().unwrap(), b"one");
        assert_eq!(s.get("a/none", 10).unwrap(), None);
        assert!(s
            .get("a/b.txt", 2)
            .unwrap_err()
            .to_string()
            .contains("over the 2"));
        assert_eq!(s.list("a").unwrap(), ["a/b.txt"]);
        assert!(s.exists("a/b.txt").unwrap() && !s.exists("a/c").unwrap());
        // No temporary file is left beside it.
        let names: Vec<_> = std::fs::read_dir(dir.path().join("a"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["b.txt"]);
    }

    #[test]
    fn bad_urls_say_why() {
        for (url, why) in [
            ("file://rel/path", "absolute"),
            ("gs://bucket", "unknown scheme"),
            ("", "empty"),
            ("s3://", "no bucket"),
        ] {
            let e = Store::open(url).unwrap_err().to_string();
            assert!(e.contains(why), "{url}: {e}");
        }
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path().to_str().unwrap()).unwrap();
        assert!(s.get("../escape", 10).is_err());
    }
}
