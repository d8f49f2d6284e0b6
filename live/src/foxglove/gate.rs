//! The front door of the live Foxglove server: the SDK's server (foxglove 0.30) reads a
//! client's WebSocket handshake with no time limit, accepts any number of connections, ends its
//! accept loop on the first accept error (EMFILE) and, on stop, joins every connection task — one
//! idle TCP connection kept `swarm run` from ever exiting. So the SDK listens on a private
//! loopback port and this gate owns the public one: it takes at most [`MAX_CLIENTS`]
//! connections, gives each [`HANDSHAKE_TIMEOUT`] to send a complete HTTP upgrade request of at
//! most [`MAX_HANDSHAKE`] bytes, then splices the bytes both ways; a refused accept (EMFILE)
//! waits and goes on. Stopping ends every splice at once.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{watch, Semaphore};

/// Most clients at once (more are closed on accept).
pub const MAX_CLIENTS: usize = 32;
/// Time a client has to send its complete handshake request.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest handshake request (request line and headers).
pub const MAX_HANDSHAKE: usize = 8 * 1024;

/// Serves `listener` until `stop` turns true, passing each complete handshake on to `inner`.
pub async fn serve(listener: TcpListener, inner: SocketAddr, mut stop: watch::Receiver<bool>) {
    let slots = Arc::new(Semaphore::new(MAX_CLIENTS));
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = stop.changed() => return,
        };
        let stream = match accepted {
            Ok((s, _)) => s,
            Err(e) => {
                // EMFILE, ENFILE, ECONNABORTED…: this connection is lost, the server is not
                tracing::warn!("foxglove: refused a connection: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        let Ok(slot) = slots.clone().try_acquire_owned() else {
            drop(stream); // full: closed at once
            continue;
        };
        let mut stop = stop.clone();
        tokio::spawn(async move {
            let _slot = slot;
            tokio::select! {
                _ = splice(stream, inner) => (),
                _ = stop.changed() => (),
            }
        });
    }
}

/// Reads the handshake (bounded in size and time), then copies bytes both ways with `inner`.
async fn splice(mut client: TcpStream, inner: SocketAddr) -> std::io::Result<()> {
    let head = match tokio::time::timeout(HANDSHAKE_TIMEOUT, read_head(&mut client)).await {
        Ok(Ok(Some(head))) => head,
        Ok(Ok(None)) => {
            let _ =
                client.write_all(b"HTTP/1.1 431 Request Header Fields Too Large\r\nConnection: close\r\n\r\n").await;
            return Ok(());
        }
        Ok(Err(e)) => return Err(e),
        Err(_) => return Ok(()), // too slow: closed
    };
    let mut server = TcpStream::connect(inner).await?;
    server.write_all(&head).await?;
    tokio::io::copy_bidirectional(&mut client, &mut server).await?;
    Ok(())
}

/// The bytes up to and including the blank line ending the request head; None if it is longer
/// than [`MAX_HANDSHAKE`].
async fn read_head(client: &mut TcpStream) -> std::io::Result<Option<Vec<u8>>> {
    let mut head = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        let n = client.read(&mut chunk).await?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        head.extend_from_slice(&chunk[..n]);
        if head.windows(4).any(|w| w == b"\r\n\r\n") {
            return Ok(Some(head));
        }
        if head.len() > MAX_HANDSHAKE {
            return Ok(None);
        }
    }
}
