//! The web app at `/`: upload a capture, watch its job, see the person move
//! the object in 3D.
//!
//! The app is plain ES modules under `web/app/`, served as they are (no
//! build step), plus three.js from `web/node_modules/three` (installed by
//! `npm ci --prefix web`, never committed). The page imports `three` and
//! `three/addons/` through an import map that points at the `/vendor/three/`
//! routes below, so the browser needs nothing from outside this server.
//!
//! Routes (all `GET`/`HEAD`, no token: the files are public, the API calls
//! they make carry the token):
//! - `/` — `web/app/index.html`, or, when three.js is not installed, a 503
//!   page saying to run `npm ci --prefix web` once.
//! - `/app/{path}` — the app's modules and style sheet.
//! - `/vendor/three/build/{path}`, `/vendor/three/examples/jsm/{path}` —
//!   three.js itself and its add-ons (GLTFLoader, OrbitControls); nothing
//!   else of `node_modules` is reachable.
//!
//! Every answer says `Cache-Control: no-cache`: browsers revalidate with the
//! `ETag`/`Last-Modified` that `ServeDir` sends, so an edited file shows on
//! the next reload and an unchanged one costs a 304.
//!
//! Mount it with `Router::merge` (it has no fallback of its own), before
//! the API's fallback: `router.merge(web::router(web_dir))`.

use std::path::{Path, PathBuf};

use axum::Router;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use tower_http::services::ServeDir;

/// The three.js module every page needs; its absence means `npm ci` was not
/// run.
const THREE_MODULE: &str = "node_modules/three/build/three.module.js";

/// The web app's routes over the `web/` directory `web_dir` (the one with
/// `app/` and `package.json`). Generic over the state so it merges into any
/// router.
pub fn router<S>(web_dir: PathBuf) -> Router<S>
where
    S: Clone + Send + Sync + 'static,
{
    let three = web_dir.join("node_modules").join("three");
    let files = Router::new()
        .nest_service("/app", ServeDir::new(web_dir.join("app")))
        .nest_service("/vendor/three/build", ServeDir::new(three.join("build")))
        .nest_service(
            "/vendor/three/examples/jsm",
            ServeDir::new(three.join("examples").join("jsm")),
        );
    Router::new()
        .route("/", get(index).with_state(web_dir))
        .merge(files)
        .layer(axum::middleware::map_response(revalidate))
}

/// `web/` of this checkout: next to the working directory if it holds the
/// app, else next to the workspace the binary was built in
/// ([`checkout_path`]).
pub fn default_web_dir() -> PathBuf {
    checkout_path(Path::new("web"), |dir| {
        dir.join("app").join("index.html").is_file()
    })
}

/// `relative` (a path of this repository, such as `web` or
/// `models/default`) where `usable` holds: under the working directory,
/// else under an ancestor of the running binary (a `target/` inside the
/// checkout), else under the crate's source checkout.
pub fn checkout_path(relative: &Path, usable: impl Fn(&Path) -> bool) -> PathBuf {
    if usable(relative) {
        return relative.to_path_buf();
    }
    let from_exe = std::env::current_exe().ok().and_then(|exe| {
        exe.ancestors()
            .map(|dir| dir.join(relative))
            .find(|candidate| usable(candidate))
    });
    from_exe.unwrap_or_else(|| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(relative)
    })
}

/// `GET /`: the page, read on every request so edits show at once.
async fn index(State(web_dir): State<PathBuf>) -> Response {
    let page = web_dir.join("app").join("index.html");
    let html = match tokio::fs::read_to_string(&page).await {
        Ok(html) => html,
        Err(err) => {
            return problem_page(
                StatusCode::NOT_FOUND,
                "The web app is not here",
                &format!(
                    "{} could not be read ({err}). Start the server from the repository root, \
                     or pass the directory that holds app/index.html.",
                    page.display()
                ),
            );
        }
    };
    if !tokio::fs::try_exists(web_dir.join(THREE_MODULE))
        .await
        .unwrap_or(false)
    {
        return problem_page(
            StatusCode::SERVICE_UNAVAILABLE,
            "three.js is not installed",
            &format!(
                "The viewer needs three.js from npm. Run `npm ci --prefix web` once in the \
                 repository root (it installs into {}), then reload this page.",
                web_dir.join("node_modules").display()
            ),
        );
    }
    Html(html).into_response()
}

/// A small self-contained HTML page explaining why the app cannot load.
fn problem_page(status: StatusCode, title: &str, detail: &str) -> Response {
    let body = format!(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\">\
         <link rel=\"icon\" href=\"data:,\"><title>omomo: {title}</title></head>\
         <body style=\"font-family: system-ui, sans-serif; max-width: 40rem; margin: 3rem auto\">\
         <h1>{title}</h1><p id=\"problem\">{detail}</p></body></html>",
        title = escape_html(title),
        detail = escape_html(detail),
    );
    (status, Html(body)).into_response()
}

fn escape_html(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

async fn revalidate(mut response: Response) -> Response {
    let headers = response.headers_mut();
    headers.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `web/` directory with the page, one module and, optionally, three.js.
    fn web_dir(with_three: bool) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let app = dir.path().join("app");
        std::fs::create_dir_all(&app).unwrap();
        std::fs::write(
            app.join("index.html"),
            "<!doctype html><title>omomo</title>",
        )
        .unwrap();
        std::fs::write(app.join("main.js"), "export const answer = 42;").unwrap();
        std::fs::write(dir.path().join("package.json"), "{}").unwrap();
        if with_three {
            let three = dir.path().join("node_modules/three");
            std::fs::create_dir_all(three.join("build")).unwrap();
            std::fs::create_dir_all(three.join("examples/jsm/loaders")).unwrap();
            std::fs::write(
                three.join("build/three.module.js"),
                "export const REVISION = '1';",
            )
            .unwrap();
            std::fs::write(
                three.join("examples/jsm/loaders/GLTFLoader.js"),
                "export class GLTFLoader {}",
            )
            .unwrap();
            std::fs::write(three.join("package.json"), "{}").unwrap();
        }
        dir
    }

    /// Serves `router` on a free loopback port; returns its base URL.
    async fn serve(dir: &Path) -> String {
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = listener.local_addr().unwrap();
        let app: Router = router(dir.to_path_buf());
        tokio::spawn(async move { axum::serve(listener, app).await.unwrap() });
        format!("http://{addr}")
    }

    #[tokio::test]
    async fn serves_the_page_the_modules_and_three() {
        let dir = web_dir(true);
        let base = serve(dir.path()).await;
        let page = reqwest::get(format!("{base}/")).await.unwrap();
        assert_eq!(page.status(), 200);
        assert_eq!(page.headers()["cache-control"], "no-cache");
        assert!(page.text().await.unwrap().contains("<title>omomo</title>"));
        let module = reqwest::get(format!("{base}/app/main.js")).await.unwrap();
        assert_eq!(module.status(), 200);
        assert_eq!(module.headers()["content-type"], "text/javascript");
        assert!(
            module.headers().contains_key("etag") || module.headers().contains_key("last-modified")
        );
        let three = reqwest::get(format!("{base}/vendor/three/build/three.module.js"))
            .await
            .unwrap();
        assert_eq!(three.status(), 200);
        assert_eq!(three.text().await.unwrap(), "export const REVISION = '1';");
        let loader = reqwest::get(format!(
            "{base}/vendor/three/examples/jsm/loaders/GLTFLoader.js"
        ))
        .await
        .unwrap();
        assert_eq!(loader.status(), 200);
    }

    #[tokio::test]
    async fn without_three_the_page_says_to_run_npm_ci() {
        let dir = web_dir(false);
        let base = serve(dir.path()).await;
        let page = reqwest::get(format!("{base}/")).await.unwrap();
        assert_eq!(page.status(), 503);
        assert!(page.text().await.unwrap().contains("npm ci --prefix web"));
    }

    #[tokio::test]
    async fn nothing_outside_app_and_three_is_reachable() {
        let dir = web_dir(true);
        let base = serve(dir.path()).await;
        for path in [
            "/app/../package.json",
            "/app/%2e%2e/package.json",
            "/app/..%2fpackage.json",
            "/vendor/three/package.json",
            "/vendor/three/build/../package.json",
            "/vendor/three/build/..%2f..%2fpackage.json",
            "/package.json",
            "/node_modules/three/build/three.module.js",
        ] {
            let status = raw_get_status(&base, path).await;
            assert_eq!(status, 404, "{path}");
        }
    }

    /// The status of `GET path` sent byte for byte (an HTTP client would
    /// normalise the dot segments away before sending).
    async fn raw_get_status(base: &str, path: &str) -> u16 {
        use tokio::io::{AsyncReadExt, AsyncWriteExt};
        let addr = base.trim_start_matches("http://");
        let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
        let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
        stream.write_all(request.as_bytes()).await.unwrap();
        let mut answer = Vec::new();
        stream.read_to_end(&mut answer).await.unwrap();
        let answer = String::from_utf8_lossy(&answer);
        let status_line = answer.lines().next().unwrap_or_default();
        status_line
            .split(' ')
            .nth(1)
            .unwrap_or_default()
            .parse()
            .unwrap()
    }

    #[tokio::test]
    async fn a_missing_app_directory_is_explained() {
        let dir = tempfile::tempdir().unwrap();
        let base = serve(dir.path()).await;
        let page = reqwest::get(format!("{base}/")).await.unwrap();
        assert_eq!(page.status(), 404);
        assert!(page.text().await.unwrap().contains("app/index.html"));
    }

    #[test]
    fn problem_text_is_escaped() {
        assert_eq!(
            escape_html("<a href=\"x\">&</a>"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&lt;/a&gt;"
        );
    }
}
