//! The robot's serving loop: the one call a firmware (and `host-sim robot`) makes to be taught
//! over a link.
//!
//! ```text
//! link bytes (embedded_io::Read) -> wire::Decoder (limit: Session::max_body)
//!   -> Session::handle_frame -> Persist (a snapshot, before any answer leaves)
//!   -> Session::write_reply -> link (embedded_io::Write)
//! ```
//!
//! [`Server::serve`] runs until the pendant sends `Shutdown` or the link ends; [`Server::feed`]
//! does the same work for bytes the caller already has (an interrupt-driven UART, a test).
//!
//! ## When a save fails
//!
//! One policy, on every robot: **fail-stop**. If the snapshot that must precede an answer
//! cannot be written, the answer is not sent and the loop returns [`ServeError::Save`]; the
//! caller reports it and stops serving. Answering anyway would report learning that a power
//! cut can take back (and, with a key, could reuse a session number: recorded frames would be
//! accepted again); holding answers and serving on would leave a pendant retrying a robot whose
//! flash is broken without being told. A robot restarted after the failure restores its last
//! good snapshot, which is everything the pendant saw acknowledged.

use crate::session::Session;
use crate::snapshot::{Autosave, SnapshotError};
use crate::wire::{self, Decoder, WireError};
use core::fmt;
use embedded_io::{Read, Write};
use embedded_storage::nor_flash::NorFlash;

/// The longest frame body (payload and CRC) a robot of this build may receive: the
/// authenticated one with the feature `auth`. A session without a key accepts only
/// [`wire::MAX_BODY`] (the decoder's limit is set per session).
#[cfg(feature = "auth")]
pub(crate) const RX_BODY: usize = wire::auth::MAX_SEALED_BODY;
/// The longest frame body (payload and CRC) a robot of this build may receive.
#[cfg(not(feature = "auth"))]
pub(crate) const RX_BODY: usize = wire::MAX_BODY;

/// The longest frame a robot of this build sends.
#[cfg(feature = "auth")]
pub(crate) const TX_FRAME: usize = wire::auth::MAX_SEALED_FRAME;
/// The longest frame a robot of this build sends.
#[cfg(not(feature = "auth"))]
pub(crate) const TX_FRAME: usize = wire::MAX_FRAME;

/// Where a robot keeps its snapshots: [`Autosave`] over a NOR flash, or [`Volatile`].
pub trait Persist<const N: usize, const B: usize> {
    /// Called after every message, before its answers are sent: saves what must be saved now
    /// (see [`Autosave::after`]).
    fn persist(&mut self, session: &Session<N, B>) -> Result<(), SnapshotError>;
}

/// No flash: the robot forgets everything when it stops.
#[derive(Clone, Copy, Debug, Default)]
pub struct Volatile;

impl<const N: usize, const B: usize> Persist<N, B> for Volatile {
    fn persist(&mut self, _: &Session<N, B>) -> Result<(), SnapshotError> {
        Ok(())
    }
}

impl<const N: usize, const B: usize, F: NorFlash, S: AsMut<[u8]>> Persist<N, B> for Autosave<F, S> {
    fn persist(&mut self, session: &Session<N, B>) -> Result<(), SnapshotError> {
        self.after(session).map(|_| ())
    }
}

/// A borrowed store persists like the store (so a robot that serves one link after another
/// keeps its one store).
impl<const N: usize, const B: usize, P: Persist<N, B> + ?Sized> Persist<N, B> for &mut P {
    fn persist(&mut self, session: &Session<N, B>) -> Result<(), SnapshotError> {
        (**self).persist(session)
    }
}

/// Why [`Server::serve`] returned normally.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stopped {
    /// The pendant ended the session ([`crate::wire::ToRobot::Shutdown`], answered `Done`).
    Shutdown,
    /// The link ended (a read returned no bytes: e.g. the other end closed a TCP link).
    LinkClosed,
}

/// Why serving stopped on an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ServeError<E> {
    /// Reading from or writing to the link failed.
    Link(E),
    /// A snapshot could not be saved: the answers were withheld (see the module docs).
    Save(SnapshotError),
    /// An answer could not be framed (with a key: the session's counter is used up).
    Reply(WireError),
}

impl<E: fmt::Debug> fmt::Display for ServeError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ServeError::Link(e) => write!(f, "the link failed: {e:?}"),
            ServeError::Save(e) => write!(f, "cannot save the snapshot ({e}): answers withheld"),
            ServeError::Reply(e) => write!(f, "cannot frame an answer: {e}"),
        }
    }
}

impl<E: fmt::Debug> core::error::Error for ServeError<E> {}

/// The serving loop: a robot at work, with its session, the link it is taught over, and where
/// it keeps its snapshots.
pub struct Server<'a, L, P, const N: usize, const B: usize> {
    session: &'a mut Session<N, B>,
    link: L,
    persist: P,
    decoder: Decoder<RX_BODY>,
    out: [u8; TX_FRAME],
    frames: u64,
}

impl<'a, L, P, const N: usize, const B: usize> Server<'a, L, P, N, B>
where
    L: Read + Write,
    P: Persist<N, B>,
{
    /// Serves `session` over `link`, persisting with `persist`. Give the session its key
    /// (`Session::require_key`, feature `auth`) before: the longest frame accepted is fixed here.
    pub fn new(session: &'a mut Session<N, B>, link: L, persist: P) -> Self {
        let mut decoder = Decoder::new();
        decoder.set_limit(session.max_body());
        Server {
            session,
            link,
            persist,
            decoder,
            out: [0; TX_FRAME],
            frames: 0,
        }
    }

    /// Reads and answers frames until the pendant shuts the session down or the link ends.
    pub fn serve(&mut self) -> Result<Stopped, ServeError<L::Error>> {
        let mut chunk = [0u8; 64];
        loop {
            let n = self.link.read(&mut chunk).map_err(ServeError::Link)?;
            let Some(bytes) = chunk.get(..n).filter(|b| !b.is_empty()) else {
                return Ok(Stopped::LinkClosed);
            };
            if let Some(stopped) = self.feed(bytes)? {
                return Ok(stopped);
            }
        }
    }

    /// Answers the frames that `bytes` completes (a frame may span calls). Returns
    /// `Some(Stopped::Shutdown)` once the pendant has shut the session down; bytes after that
    /// are ignored.
    pub fn feed(&mut self, bytes: &[u8]) -> Result<Option<Stopped>, ServeError<L::Error>> {
        for &b in bytes {
            let Some(frame) = self.decoder.feed(b) else {
                continue;
            };
            // The payload borrows the decoder; answer it before the next byte is fed.
            let replies = self.session.handle_frame(frame);
            self.frames += 1;
            self.persist
                .persist(self.session)
                .map_err(ServeError::Save)?;
            for reply in &replies {
                let n = self
                    .session
                    .write_reply(reply, &mut self.out)
                    .map_err(ServeError::Reply)?;
                let frame = self.out.get(..n).unwrap_or(&[]);
                self.link.write_all(frame).map_err(ServeError::Link)?;
            }
            self.link.flush().map_err(ServeError::Link)?;
            if self.session.is_shut_down() {
                return Ok(Some(Stopped::Shutdown));
            }
        }
        Ok(None)
    }

    /// Frames answered so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The session served.
    pub fn session(&self) -> &Session<N, B> {
        self.session
    }

    /// The link and the persistence, back.
    pub fn into_parts(self) -> (L, P) {
        (self.link, self.persist)
    }
}
