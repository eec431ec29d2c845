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

use std::io::{self, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::Duration;

/// Why a link could not be named or opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The text names no kind of link.
    #[error("unknown link {spec:?}: use stdio, tcp:HOST:PORT, listen:HOST:PORT or a device path")]
    UnknownSpec {
        /// The text.
        spec: String,
    },
    /// The address could not be bound.
    #[error("cannot listen on {addr}")]
    Listen {
        /// The address.
        addr: String,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// No connection could be accepted.
    #[error("cannot accept a connection")]
    Accept(#[source] io::Error),
    /// The TCP address is not an address.
    #[error("bad TCP address {addr:?}")]
    BadAddress {
        /// The address.
        addr: String,
        /// Why.
        #[source]
        source: io::Error,
    },
    /// Nothing answered at the address, even after retrying.
    #[error("cannot connect to {addr}")]
    Connect {
        /// The address.
        addr: String,
        /// The last attempt's error.
        #[source]
        source: io::Error,
    },
    /// The serial device could not be opened.
    #[error("cannot open serial device {path}")]
    Serial {
        /// The device path.
        path: String,
        /// Why.
        #[source]
        source: serialport::Error,
    },
    /// An opened link could not be set up.
    #[error("cannot set up the link")]
    Setup(#[source] io::Error),
}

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

/// A link as named on the command line (see the module docs), parsed but not opened.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkSpec {
    /// Standard input and output.
    Stdio,
    /// Connect to a TCP server at this address.
    Tcp(String),
    /// Accept TCP connections on this address (port 0: any free port).
    Listen(String),
    /// A serial device path.
    Serial(String),
}

impl std::str::FromStr for LinkSpec {
    type Err = LinkError;

    fn from_str(spec: &str) -> Result<Self, LinkError> {
        if spec == "stdio" {
            return Ok(LinkSpec::Stdio);
        }
        if let Some(addr) = spec.strip_prefix("tcp:") {
            return Ok(LinkSpec::Tcp(addr.to_string()));
        }
        if let Some(addr) = spec.strip_prefix("listen:") {
            return Ok(LinkSpec::Listen(addr.to_string()));
        }
        if spec.is_empty() || spec.contains(':') && !spec.starts_with('/') {
            return Err(LinkError::UnknownSpec {
                spec: spec.to_string(),
            });
        }
        Ok(LinkSpec::Serial(spec.to_string()))
    }
}

impl std::fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LinkSpec::Stdio => f.write_str("stdio"),
            LinkSpec::Tcp(a) => write!(f, "tcp:{a}"),
            LinkSpec::Listen(a) => write!(f, "listen:{a}"),
            LinkSpec::Serial(p) => f.write_str(p),
        }
    }
}

/// A bound TCP server socket that hands out one link per accepted connection.
pub struct Listener(TcpListener);

impl Listener {
    /// Binds `addr` and says on stderr where it listens (with port 0, the port picked).
    pub fn bind(addr: &str) -> Result<Self, LinkError> {
        let listen = |source| LinkError::Listen {
            addr: addr.to_string(),
            source,
        };
        let listener = TcpListener::bind(addr).map_err(listen)?;
        eprintln!("listening on {}", listener.local_addr().map_err(listen)?);
        Ok(Listener(listener))
    }

    /// The address it listens on (with port 0, the port picked).
    pub fn local_addr(&self) -> io::Result<std::net::SocketAddr> {
        self.0.local_addr()
    }

    /// Waits for the next connection; says nothing.
    pub fn accept_stream(&self) -> Result<(TcpStream, std::net::SocketAddr), LinkError> {
        self.0.accept().map_err(LinkError::Accept)
    }

    /// Waits for the next connection.
    pub fn accept(&self) -> Result<Box<dyn Link>, LinkError> {
        let (stream, peer) = self.0.accept().map_err(LinkError::Accept)?;
        eprintln!("connected to {peer}");
        stream.set_nodelay(true).map_err(LinkError::Setup)?;
        Ok(Box::new(stream))
    }
}

/// Opens the link `spec` (a `listen:` link accepts one connection).
pub fn open(spec: &LinkSpec, baud: u32) -> Result<Box<dyn Link>, LinkError> {
    match spec {
        LinkSpec::Stdio => Ok(Box::new(Stdio {
            stdin: io::stdin(),
            stdout: io::stdout(),
        })),
        LinkSpec::Tcp(addr) => {
            let stream = connect(addr)?;
            stream.set_nodelay(true).map_err(LinkError::Setup)?;
            Ok(Box::new(stream))
        }
        LinkSpec::Listen(addr) => Listener::bind(addr)?.accept(),
        LinkSpec::Serial(path) => {
            let port = serialport::new(path, baud)
                .timeout(Duration::from_secs(1))
                .open()
                .map_err(|source| LinkError::Serial {
                    path: path.clone(),
                    source,
                })?;
            Ok(Box::new(Serial(port)))
        }
    }
}

/// Connects to `addr`, retrying for a few seconds while the server is still starting (QEMU
/// opens its port a moment after it is launched).
fn connect(addr: &str) -> Result<TcpStream, LinkError> {
    let mut attempts = 50;
    loop {
        match TcpStream::connect(addr) {
            Ok(s) => return Ok(s),
            Err(source) if source.kind() == io::ErrorKind::InvalidInput => {
                return Err(LinkError::BadAddress {
                    addr: addr.to_string(),
                    source,
                });
            }
            Err(source) if attempts <= 1 => {
                return Err(LinkError::Connect {
                    addr: addr.to_string(),
                    source,
                });
            }
            Err(_) => attempts -= 1,
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_specs_are_clear_errors() {
        let e = "udp:1.2.3.4:5".parse::<LinkSpec>().unwrap_err();
        assert!(
            matches!(&e, LinkError::UnknownSpec { spec } if spec == "udp:1.2.3.4:5"),
            "{e}"
        );
        assert!(e.to_string().contains("unknown link"), "{e}");
        let spec: LinkSpec = "/nonexistent/tty".parse().unwrap();
        let e = open(&spec, 115_200).err().unwrap();
        assert!(
            matches!(&e, LinkError::Serial { path, .. } if path == "/nonexistent/tty"),
            "{e}"
        );
        assert!(e.to_string().contains("cannot open serial device"), "{e}");
        let spec: LinkSpec = "tcp:nonsense".parse().unwrap();
        let e = open(&spec, 115_200).err().unwrap();
        assert!(
            matches!(&e, LinkError::BadAddress { addr, .. } | LinkError::Connect { addr, .. } if addr == "nonsense"),
            "{e}"
        );
        for text in ["stdio", "tcp:1.2.3.4:5", "listen:0.0.0.0:0", "/dev/ttyUSB0"] {
            assert_eq!(text.parse::<LinkSpec>().unwrap().to_string(), text);
        }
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
        let mut link = open(&LinkSpec::Tcp(addr.to_string()), 0).unwrap();
        link.set_timeout(Some(Duration::from_secs(5))).unwrap();
        link.write_all(b"abc").unwrap();
        let mut buf = [0u8; 3];
        link.read_exact(&mut buf).unwrap();
        assert_eq!(&buf, b"abc");
        server.join().unwrap();
    }
}
