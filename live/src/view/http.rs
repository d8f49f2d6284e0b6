//! The view's HTTP server: the request head parsed by `httparse` from a buffer of at most
//! [`MAX_HEAD`] bytes (a longer request line or head is answered 431 and closed, never read
//! further), at most [`MAX_CONNECTIONS`] connections at once (more are answered 503), a refused
//! accept (EMFILE, ENFILE) waited out rather than fatal, and the `Host` header checked against
//! the address the server is bound to (a page of another name — DNS rebinding — gets 421).
//! (`tiny_http` 0.12 was tried first: its request line reader grows without bound, it starts
//! a thread per connection without limit and its accept thread ends at the first EMFILE.)

use std::io::{Read, Write};
use std::net::{IpAddr, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Largest request head (request line and headers).
pub const MAX_HEAD: usize = 8 * 1024;
/// Most connections served at once.
pub const MAX_CONNECTIONS: usize = 64;
/// Most headers in a request.
const MAX_HEADERS: usize = 32;
/// Time a client has to send its request head.
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// One request: its path (without the query) and query.
pub struct Request {
    pub path: String,
    pub query: String,
}

/// An answer: status line text, content type, body.
pub type Answer = (&'static str, &'static str, String);

/// Serves `listener` until `stop` is set, answering each well-formed request with `handle`.
pub fn serve<H>(listener: TcpListener, stop: &AtomicBool, handle: H) -> anyhow::Result<()>
where
    H: Fn(&Request) -> Answer + Send + Sync + 'static,
{
    let bound = listener.local_addr()?;
    listener.set_nonblocking(true)?;
    let handle = Arc::new(handle);
    let open = Arc::new(AtomicUsize::new(0));
    let mut last_warning: Option<Instant> = None;
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((mut stream, _)) => {
                if open.load(Ordering::SeqCst) >= MAX_CONNECTIONS {
                    let _ = stream.set_nonblocking(true);
                    let _ = write_answer(&mut stream, ("503 Service Unavailable", "text/plain", busy()));
                    continue;
                }
                open.fetch_add(1, Ordering::SeqCst);
                let (handle, open2) = (handle.clone(), open.clone());
                let spawned = std::thread::Builder::new().name("swarm-view-http".into()).spawn(move || {
                    let _ = answer(stream, bound, &*handle);
                    open2.fetch_sub(1, Ordering::SeqCst);
                });
                if spawned.is_err() {
                    open.fetch_sub(1, Ordering::SeqCst); // no thread: the connection is dropped
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => {
                // out of file descriptors or the like: this connection is lost, the server is not
                if last_warning.is_none_or(|t| t.elapsed() > Duration::from_secs(10)) {
                    eprintln!(
                        "swarm view: refusing connections for now: {e} (close idle connections or raise `ulimit -n`)"
                    );
                    last_warning = Some(Instant::now());
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
    Ok(())
}

fn busy() -> String {
    format!("too many connections (at most {MAX_CONNECTIONS}); close some and retry\n")
}

/// Reads one request head from `stream` and answers it.
fn answer(mut stream: TcpStream, bound: SocketAddr, handle: &dyn Fn(&Request) -> Answer) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_write_timeout(Some(HEAD_TIMEOUT))?;
    // the whole head within HEAD_TIMEOUT, however slowly it trickles in
    let deadline = Instant::now() + HEAD_TIMEOUT;
    let mut buf = vec![0u8; MAX_HEAD];
    let mut len = 0;
    let answer = loop {
        if len == MAX_HEAD {
            break too_large();
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(());
        }
        stream.set_read_timeout(Some(left))?;
        let n = stream.read(&mut buf[len..])?;
        if n == 0 {
            return Ok(());
        }
        len += n;
        let mut headers = [httparse::EMPTY_HEADER; MAX_HEADERS];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(&buf[..len]) {
            Ok(httparse::Status::Complete(_)) => break respond(&req, bound, handle),
            Ok(httparse::Status::Partial) => continue,
            Err(httparse::Error::TooManyHeaders) => break too_large(),
            Err(e) => break ("400 Bad Request", "text/plain", format!("not an HTTP request: {e}\n")),
        }
    };
    write_answer(&mut stream, answer)
}

fn too_large() -> Answer {
    let body = format!("request head longer than {MAX_HEAD} bytes or more than {MAX_HEADERS} headers\n");
    ("431 Request Header Fields Too Large", "text/plain", body)
}

/// The answer to a parsed request.
fn respond(req: &httparse::Request, bound: SocketAddr, handle: &dyn Fn(&Request) -> Answer) -> Answer {
    if req.method != Some("GET") && req.method != Some("HEAD") {
        return ("405 Method Not Allowed", "text/plain", "only GET is served here\n".into());
    }
    let host = req.headers.iter().find(|h| h.name.eq_ignore_ascii_case("host")).map(|h| h.value);
    let host = host.and_then(|h| std::str::from_utf8(h).ok()).unwrap_or("");
    if !host_matches(host, bound) {
        let shown: String = host.chars().filter(|c| c.is_ascii_graphic()).take(100).collect();
        let body = format!(
            "Host `{shown}` is not this server; open http://{bound}/ (or http://localhost:{}/)\n",
            bound.port()
        );
        return ("421 Misdirected Request", "text/plain", body);
    }
    let target = req.path.unwrap_or("/");
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    handle(&Request { path: path.to_string(), query: query.to_string() })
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

fn write_answer(stream: &mut TcpStream, (status, kind, body): Answer) -> std::io::Result<()> {
    write!(
        stream,
        "HTTP/1.1 {status}\r\nContent-Type: {kind}\r\nContent-Length: {}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    stream.flush()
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
