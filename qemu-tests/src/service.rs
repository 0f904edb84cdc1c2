//! What the CAN hub and the board launcher both are: a thread of the test process that
//! serves a loopback port until it is dropped.

use crate::{Error, Result};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A non-blocking listener on a free port of the host's loopback, and the port;
/// `what` names it in errors.
pub fn loopback_listener(what: &str) -> Result<(TcpListener, u16)> {
    let listener = TcpListener::bind("127.0.0.1:0").map_err(Error::io(format!("bind {what}")))?;
    let port = listener
        .local_addr()
        .map_err(Error::io(format!("{what} address")))?
        .port();
    listener
        .set_nonblocking(true)
        .map_err(Error::io(format!("{what} non-blocking")))?;
    Ok((listener, port))
}

/// A thread that runs until its stop flag is set: on drop the flag is set and the
/// thread joined. The thread's body looks at the flag at least every few hundred ms.
#[derive(Debug)]
pub struct Service {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Service {
    /// Runs `body` with the stop flag on a new thread.
    pub fn spawn(body: impl FnOnce(&AtomicBool) + Send + 'static) -> Service {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        Service {
            stop,
            thread: Some(std::thread::spawn(move || body(&flag))),
        }
    }
}

impl Drop for Service {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
