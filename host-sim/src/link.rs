//! Byte links between a pendant and a robot.
//!
//! A link is named on the command line:
//!
//! | spec | what |
//! |---|---|
//! | `stdio` | standard input and output |
//! | `tcp:HOST:PORT` | connect to a TCP server (e.g. QEMU's `-serial tcp:...,server=on`) |
//! | `listen:HOST:PORT` | accept one TCP connection (port 0 picks a free port; the address is printed on stderr) |
//! | anything else | a serial device path (`/dev/ttyUSB0`, a pty), opened at `--baud` |
//!
//! Reads time out (so a pendant can retransmit); a timeout reads as `ErrorKind::TimedOut` or
//! `WouldBlock`, end of stream as `Ok(0)`.

use anyhow::{Context, bail};
use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::Duration;

/// A bidirectional byte stream with a read timeout.
pub trait Link: Read + Write + Send {
    /// Sets how long a read waits for a byte (`None`: forever).
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()>;
}

impl Link for TcpStream {
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()> {
        self.set_read_timeout(timeout)
    }
}

/// Standard input and output as a link. Timeouts are not supported: reads block.
pub struct Stdio {
    stdin: io::Stdin,
    stdout: io::Stdout,
}

impl Read for Stdio {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.stdin.read(buf)
    }
}

impl Write for Stdio {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.stdout.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.stdout.flush()
    }
}

impl Link for Stdio {
    fn set_timeout(&mut self, _timeout: Option<Duration>) -> io::Result<()> {
        Ok(())
    }
}

struct Serial(Box<dyn serialport::SerialPort>);

impl Read for Serial {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.0.read(buf)
    }
}

impl Write for Serial {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl Link for Serial {
    fn set_timeout(&mut self, timeout: Option<Duration>) -> io::Result<()> {
        // serialport has no "forever": a day is long enough.
        self.0
            .set_timeout(timeout.unwrap_or(Duration::from_secs(86_400)))
            .map_err(io::Error::other)
    }
}

/// Opens the link named by `spec` (see the module docs).
pub fn open(spec: &str, baud: u32) -> anyhow::Result<Box<dyn Link>> {
    if spec == "stdio" {
        return Ok(Box::new(Stdio {
            stdin: io::stdin(),
            stdout: io::stdout(),
        }));
    }
    if let Some(addr) = spec.strip_prefix("tcp:") {
        let stream = connect(addr)?;
        stream.set_nodelay(true)?;
        return Ok(Box::new(stream));
    }
    if let Some(addr) = spec.strip_prefix("listen:") {
        let listener =
            TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr}"))?;
        eprintln!("listening on {}", listener.local_addr()?);
        let (stream, peer) = listener.accept()?;
        eprintln!("connected to {peer}");
        stream.set_nodelay(true)?;
        return Ok(Box::new(stream));
    }
    if spec.is_empty() || spec.contains(':') && !spec.starts_with('/') {
        bail!("unknown link {spec:?}: use stdio, tcp:HOST:PORT, listen:HOST:PORT or a device path");
    }
    let port = serialport::new(spec, baud)
        .timeout(Duration::from_secs(1))
        .open()
        .with_context(|| format!("cannot open serial device {spec}"))?;
    Ok(Box::new(Serial(port)))
}

/// Connects to `addr`, retrying for a few seconds while the server is still starting (QEMU
/// opens its port a moment after it is launched).
fn connect(addr: &str) -> anyhow::Result<TcpStream> {
    let mut last = None;
    for _ in 0..50 {
        match TcpStream::connect(addr) {
            Ok(s) => return Ok(s),
            Err(e) if e.kind() == io::ErrorKind::InvalidInput => {
                bail!("bad TCP address {addr:?}: {e}")
            }
            Err(e) => last = Some(e),
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    Err(last.map_or_else(|| anyhow::anyhow!("no attempt"), anyhow::Error::from))
        .with_context(|| format!("cannot connect to {addr}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_specs_are_clear_errors() {
        let e = open("udp:1.2.3.4:5", 115_200).err().unwrap().to_string();
        assert!(e.contains("unknown link"), "{e}");
        let e = format!("{:#}", open("/nonexistent/tty", 115_200).err().unwrap());
        assert!(e.contains("cannot open serial device"), "{e}");
        let e = format!("{:#}", open("tcp:nonsense", 115_200).err().unwrap());
        assert!(e.contains("nonsense"), "{e}");
    }

    #[test]
    fn tcp_links_carry_bytes() {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = listener.local_addr().unwrap();
        let server = std::thread::spawn(move || {
            let (mut s, _) = listener.accept().unwrap();
            let mut buf = [0u8; 3];
            s.read_exact(&mut buf).unwrap();
            s.write_all(&buf).unwrap();
        });
        let mut link = open(&format!("tcp:{addr}"), 0).unwrap();
        link.set_timeout(Some(Duration::from_secs(5))).unwrap();
        link.write_all(b"abc").unwrap();
        let mut buf = [0u8; 3];
        link.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"abc");
        server.join().unwrap();
    }
}
