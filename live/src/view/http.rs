//! The view's HTTP server: `hyper` (HTTP/1.1, one request per connection) on a small tokio
//! runtime. Bounded: a request head of at most [`MAX_HEAD`] bytes and [`MAX_HEADERS`] headers
//! (hyper answers a longer one 431 and reads no further, a malformed one 400), the head within
//! [`HEAD_TIMEOUT`] (else the connection is closed), a connection done within
//! [`CONNECTION_TIMEOUT`], at most [`MAX_CONNECTIONS`] connections at once (more are answered 503
//! and closed), a refused accept (EMFILE, ENFILE) waited out rather than fatal; only GET and
//! HEAD, no request body is read; and the `Host` header checked against the address the server
//! is bound to (a page of another name — DNS rebinding — gets 421).
//! (`tiny_http` 0.12 was tried first: its request line reader grows without bound, it starts
//! a thread per connection without limit and its accept thread ends at the first EMFILE.)

use std::convert::Infallible;
use std::net::{IpAddr, SocketAddr, TcpListener};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use hyper::header::{CACHE_CONTROL, CONTENT_TYPE, HOST};
use hyper::{Method, Response, StatusCode};
use hyper_util::rt::{TokioIo, TokioTimer};

/// Largest request head (request line and headers); hyper's smallest read buffer.
pub const MAX_HEAD: usize = 8 * 1024;
/// Most connections served at once.
pub const MAX_CONNECTIONS: usize = 64;
/// Most headers in a request.
const MAX_HEADERS: usize = 32;
/// Time a client has to send its request head.
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);
/// Time a connection may take in all (head, the answer's long poll, its reading).
const CONNECTION_TIMEOUT: Duration = Duration::from_secs(30);
/// How often the accept loop looks at the stop flag.
const STOP_POLL: Duration = Duration::from_millis(100);

/// One request: its path (without the query) and query.
pub struct Request {
    pub path: String,
    pub query: String,
}

/// An answer: status, content type, body.
pub type Answer = (StatusCode, &'static str, String);

/// Serves `listener` until `stop` is set, answering each well-formed request with `handle` (on
/// a blocking thread: it may wait).
pub fn serve<H>(listener: TcpListener, stop: &AtomicBool, handle: H) -> anyhow::Result<()>
where
    H: Fn(&Request) -> Answer + Send + Sync + 'static,
{
    listener.set_nonblocking(true)?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .max_blocking_threads(MAX_CONNECTIONS)
        .thread_name("swarm-view-http")
        .enable_all()
        .build()?;
    rt.block_on(accept(listener, stop, Arc::new(handle)))
}

async fn accept<H>(listener: TcpListener, stop: &AtomicBool, handle: Arc<H>) -> anyhow::Result<()>
where
    H: Fn(&Request) -> Answer + Send + Sync + 'static,
{
    let bound = listener.local_addr()?;
    let listener = tokio::net::TcpListener::from_std(listener)?;
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    let mut last_warning: Option<Instant> = None;
    while !stop.load(Ordering::SeqCst) {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            () = tokio::time::sleep(STOP_POLL) => continue,
        };
        let stream = match accepted {
            Ok((stream, _)) => stream,
            Err(e) => {
                // out of file descriptors or the like: this connection is lost, the server is not
                if last_warning.is_none_or(|t| t.elapsed() > Duration::from_secs(10)) {
                    eprintln!(
                        "swarm view: refusing connections for now: {e} (close idle connections or raise `ulimit -n`)"
                    );
                    last_warning = Some(Instant::now());
                }
                tokio::time::sleep(STOP_POLL).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            // as much of the refusal as the socket takes now; then closed
            let _ = stream.try_write(busy().as_bytes());
            continue;
        };
        let handle = handle.clone();
        tokio::spawn(async move {
            let service = hyper::service::service_fn(move |req| answer(req, bound, handle.clone()));
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(TokioTimer::new())
                .header_read_timeout(HEAD_TIMEOUT)
                .max_buf_size(MAX_HEAD)
                .max_header_size(MAX_HEAD)
                .max_headers(MAX_HEADERS)
                .keep_alive(false)
                .serve_connection(TokioIo::new(stream), service);
            let _ = tokio::time::timeout(CONNECTION_TIMEOUT, conn).await;
            drop(slot);
        });
    }
    Ok(())
}

fn busy() -> String {
    let body = format!("too many connections (at most {MAX_CONNECTIONS}); close some and retry\n");
    format!(
        "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
}

/// The answer to a request whose head hyper parsed within the bounds.
async fn answer<H>(
    req: hyper::Request<Incoming>,
    bound: SocketAddr,
    handle: Arc<H>,
) -> Result<Response<Full<Bytes>>, Infallible>
where
    H: Fn(&Request) -> Answer + Send + Sync + 'static,
{
    let (status, kind, body) = if req.method() != Method::GET && req.method() != Method::HEAD {
        (StatusCode::METHOD_NOT_ALLOWED, "text/plain", "only GET is served here\n".into())
    } else {
        let host = req.headers().get(HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
        if !host_matches(host, bound) {
            let shown: String = host.chars().filter(|c| c.is_ascii_graphic()).take(100).collect();
            let body = format!(
                "Host `{shown}` is not this server; open http://{bound}/ (or http://localhost:{}/)\n",
                bound.port()
            );
            (StatusCode::MISDIRECTED_REQUEST, "text/plain", body)
        } else {
            let r = Request { path: req.uri().path().to_string(), query: req.uri().query().unwrap_or("").to_string() };
            tokio::task::spawn_blocking(move || handle(&r)).await.unwrap_or_else(|e| {
                (StatusCode::INTERNAL_SERVER_ERROR, "text/plain", format!("the answer failed: {e}\n"))
            })
        }
    };
    let mut res = Response::new(Full::new(Bytes::from(body)));
    *res.status_mut() = status;
    res.headers_mut().insert(CONTENT_TYPE, hyper::header::HeaderValue::from_static(kind));
    res.headers_mut().insert(CACHE_CONTROL, hyper::header::HeaderValue::from_static("no-store"));
    Ok(res)
}

/// Whether `host` (a Host header: `name[:port]`) names the server bound to `bound`: its port,
/// and either `localhost` (on a loopback bind), the bound address itself, or, on an unspecified
/// bind (0.0.0.0, ::), any address literal. A name resolved by someone else's DNS never does.
pub fn host_matches(host: &str, bound: SocketAddr) -> bool {
    let (name, port) = match host.rsplit_once(':') {
        Some((n, p)) if !n.ends_with(':') && (n.starts_with('[') || !n.contains(':')) => (n, p.parse::<u16>().ok()),
        _ => (host, Some(80)),
    };
    if port != Some(bound.port()) {
        return false;
    }
    let name = name.trim_start_matches('[').trim_end_matches(']');
    if name.eq_ignore_ascii_case("localhost") {
        return bound.ip().is_loopback() || bound.ip().is_unspecified();
    }
    match name.parse::<IpAddr>() {
        Ok(ip) => ip == bound.ip() || bound.ip().is_unspecified() || (ip.is_loopback() && bound.ip().is_loopback()),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::host_matches;

    #[test]
    fn the_host_must_name_the_bound_address() {
        let lo: std::net::SocketAddr = "127.0.0.1:8080".parse().unwrap();
        for ok in ["127.0.0.1:8080", "localhost:8080", "LOCALHOST:8080", "[::1]:8080"] {
            assert!(host_matches(ok, lo), "{ok}");
        }
        for bad in ["evil.example:8080", "127.0.0.1:8081", "127.0.0.1", "", "localhost", "10.0.0.1:8080", "a:b:c"] {
            assert!(!host_matches(bad, lo), "{bad}");
        }
        let any: std::net::SocketAddr = "0.0.0.0:80".parse().unwrap();
        assert!(host_matches("192.168.1.5", any) && host_matches("192.168.1.5:80", any));
        assert!(!host_matches("rebind.example", any));
        let lan: std::net::SocketAddr = "192.168.1.5:8080".parse().unwrap();
        assert!(host_matches("192.168.1.5:8080", lan) && !host_matches("localhost:8080", lan));
    }
}
