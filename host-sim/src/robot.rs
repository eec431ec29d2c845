//! `host-sim robot`: the core's serving loop ([`tutelage_core::Server`], the very loop
//! the firmware runs) over a std link, with its snapshots in a file flash.
//!
//! The only code here is glue: an `embedded-io` view of a [`Link`], the flash file, and the
//! sizes of a host robot. Everything a robot decides (what to answer, when to save, what to do
//! when a save fails) is the core's, so the host tests exercise exactly what the firmware runs.

use crate::flash::{FileFlash, FlashError};
use crate::link::Link;
use std::io::ErrorKind;
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tutelage_core::Session;
use tutelage_core::wire::auth::Key;
use tutelage_core::wire::{self, ErrorCode, FromRobot, WireError};
use tutelage_core::{
    Autosave, Damaged, Persist, Restored, ServeError, Server, SlotHolds, Slots, SnapshotError,
    Stopped, Volatile, max_record_len,
};

/// Why a host robot could not start or stopped serving.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The flash file could not be opened, or is of another size.
    #[error(transparent)]
    Flash(#[from] FlashError),
    /// The file holds no valid snapshot and is not erased.
    #[error(
        "{} is not a robot's flash file, or a damaged one (no valid snapshot, not erased); \
         nothing was changed",
        path.display()
    )]
    NotARobotsFlash {
        /// The file.
        path: PathBuf,
    },
    /// The snapshots in the file could not be read.
    #[error("{}: {error}; nothing was changed", path.display())]
    Snapshot {
        /// The file.
        path: PathBuf,
        /// Why.
        error: SnapshotError,
    },
    /// The flash file could not be erased.
    #[error("{}: cannot erase ({error})", path.display())]
    Erase {
        /// The file.
        path: PathBuf,
        /// Why.
        error: SnapshotError,
    },
    /// The link failed (not by the pendant leaving).
    #[error("link failed")]
    Link(#[source] std::io::Error),
    /// A snapshot could not be saved: the robot stopped without answering.
    #[error("cannot save the robot's snapshot ({0}): stopped without answering")]
    SaveFailed(SnapshotError),
    /// An answer could not be framed.
    #[error("cannot frame an answer: {0}")]
    Reply(WireError),
}

/// Cells of a host robot's grid: the most a world on the wire can have.
pub const ROBOT_CELLS: usize = wire::MAX_WIRE_CELLS;
/// Instruction capacity of a host robot: more than the 10,000 a paper run can give.
pub const ROBOT_BUFFER: usize = 16_384;

/// The session a host robot runs.
pub type HostSession = Session<ROBOT_CELLS, ROBOT_BUFFER>;

/// One snapshot slot of a host robot's flash: large enough for a [`HostSession`].
pub const SLOT: usize =
    max_record_len(ROBOT_CELLS, ROBOT_BUFFER).next_multiple_of(crate::flash::SECTOR);

/// A host robot's snapshots: two slots in a file flash, saved as the firmware saves them.
pub type Store = Autosave<FileFlash, Vec<u8>>;

/// Opens the flash file at `path`, taking its lock (a second robot on the same file is
/// refused, [`FlashError::InUse`]), erases it first if `erase` (a new robot), and restores the
/// newest snapshot into `session`. Returns the store and the lines that say what was found:
/// what was restored, and if the slot it did not restore is damaged, that, and what was lost
/// with it. A file that holds no valid snapshot and is not an erased flash is refused,
/// unchanged (see `tutelage_core::snapshot`).
pub fn open_flash(
    path: &Path,
    session: &mut HostSession,
    erase: bool,
) -> Result<(Store, Vec<String>), RobotError> {
    let snapshot = |error| RobotError::Snapshot {
        path: path.to_path_buf(),
        error,
    };
    let flash = FileFlash::open(path, 2 * SLOT)?;
    let mut slots = Slots::new(flash, SLOT as u32).map_err(snapshot)?;
    let mut said = Vec::new();
    if erase {
        slots.erase().map_err(|error| RobotError::Erase {
            path: path.to_path_buf(),
            error,
        })?;
        said.push(format!(
            "erased {}: this robot starts new (what it learnt is gone)",
            path.display()
        ));
    }
    let mut scratch = vec![0u8; SLOT];
    let holds = slots.survey(&mut scratch).map_err(snapshot)?;
    match Autosave::open(slots, scratch, session) {
        Ok((store, Restored::Snapshot { generation })) => {
            let (episodes, buffered) = (session.episodes(), session.learner().buffer().len());
            said.push(format!(
                "restored snapshot {generation} from {}: {episodes} episodes, {buffered} \
                 instructions",
                path.display(),
            ));
            let damaged = holds.iter().find_map(|h| match h {
                SlotHolds::Damaged(d) => Some(*d),
                _ => None,
            });
            if let Some(d) = damaged {
                said.push(damage(path, generation, (episodes, buffered), d));
            }
            Ok((store, said))
        }
        Ok((store, Restored::Blank)) => {
            said.push(format!("no snapshot in {}: a new robot", path.display()));
            Ok((store, said))
        }
        Err(SnapshotError::NotErased) => Err(RobotError::NotARobotsFlash {
            path: path.to_path_buf(),
        }),
        Err(e) => Err(snapshot(e)),
    }
}

/// The line that says that the slot beside the restored snapshot `generation` (which holds
/// `held` episodes and instructions) is damaged, and what that lost.
fn damage(path: &Path, generation: u32, held: (u32, usize), d: Damaged) -> String {
    let path = path.display();
    match d.generation {
        Some(newer) if newer > generation => {
            let claimed = match (d.episodes, d.buffered) {
                (Some(e), Some(b)) => format!(
                    "it says it held {e} episodes and {b} instructions, where snapshot \
                     {generation} holds {} and {}",
                    held.0, held.1
                ),
                _ => "what it held cannot be read".to_string(),
            };
            format!(
                "the newest snapshot in {path}, {newer} by its header, is damaged (its CRC \
                 fails: a save cut short, or the file was changed): restored the one before it, \
                 {generation}; what snapshot {newer} added is lost ({claimed}); the next save \
                 overwrites it"
            )
        }
        Some(older) => format!(
            "the other slot of {path} is damaged (snapshot {older} by its header, older than \
             {generation}): nothing newer was lost; the next save overwrites it"
        ),
        None => format!(
            "the other slot of {path} is damaged and says nothing of itself (no record header): \
             if it held a snapshot newer than {generation}, what that one added is lost; the \
             next save overwrites it"
        ),
    }
}

/// How long a robot waits for a connection that says nothing before it drops it, so that one
/// silent client (a pendant that hung, a port scanner, `nc`) cannot hold a robot that serves
/// one connection at a time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Patience {
    /// Until the connection's first frame (a pendant greets at once).
    pub first_frame: Duration,
    /// Between bytes after it (`None`: forever). A pendant is silent while its teacher thinks,
    /// so this is long.
    pub idle: Option<Duration>,
}

impl Patience {
    /// Never drop a connection (a serial link, standard input: the robot's only link).
    pub const FOREVER: Patience = Patience {
        first_frame: Duration::MAX,
        idle: None,
    };

    /// What `host-sim robot` listening on TCP waits by default: 10 s for the first frame,
    /// 10 minutes between bytes after it.
    pub const LISTENING: Patience = Patience {
        first_frame: Duration::from_secs(10),
        idle: Some(Duration::from_secs(600)),
    };

    /// At most `idle` for the first frame, and `idle` between bytes after it.
    pub fn idle(idle: Duration) -> Patience {
        Patience {
            first_frame: Self::LISTENING.first_frame.min(idle),
            idle: Some(idle),
        }
    }
}

/// A std [`Link`] as the `embedded-io` byte stream the core's loop reads: blocking reads (a
/// read timeout or an interrupted call is retried), end of stream as 0 bytes; a link silent for
/// longer than its [`Patience`] reads as an error, and `silent` says for how long.
struct Blocking<'a> {
    link: &'a mut dyn Link,
    patience: Patience,
    /// When the last byte came (or the link was opened).
    last: Instant,
    /// Whether a whole frame came (bytes, then a `0x00`), and whether bytes of one are pending.
    framed: bool,
    partial: bool,
    /// The silence after which the link was dropped.
    silent: Option<Duration>,
}

impl embedded_io::ErrorType for Blocking<'_> {
    type Error = std::io::Error;
}

impl embedded_io::Read for Blocking<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        loop {
            let limit = if self.framed {
                self.patience.idle
            } else {
                Some(self.patience.first_frame)
            };
            let left = limit.map(|l| l.saturating_sub(self.last.elapsed()));
            if left.is_some_and(|l| l.is_zero()) {
                self.silent = limit;
                return Err(std::io::Error::new(
                    ErrorKind::TimedOut,
                    "the link said nothing for too long",
                ));
            }
            // A zero timeout is refused by sockets; `None` waits forever.
            let wait = left.filter(|l| *l < Duration::from_secs(86_400));
            self.link
                .set_timeout(wait.map(|l| l.max(Duration::from_millis(1))))?;
            match self.link.read(buf) {
                Ok(n) => {
                    if n > 0 {
                        self.last = Instant::now();
                    }
                    for &b in buf.get(..n).unwrap_or(&[]) {
                        if b == 0 {
                            self.framed |= self.partial;
                            self.partial = false;
                        } else {
                            self.partial = true;
                        }
                    }
                    return Ok(n);
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::Interrupted | ErrorKind::TimedOut | ErrorKind::WouldBlock
                    ) => {}
                Err(e) => return Err(e),
            }
        }
    }
}

impl embedded_io::Write for Blocking<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.link.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.link.flush()
    }
}

/// How a served link ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Served {
    /// Why.
    pub stopped: Stopped,
    /// Frames answered.
    pub frames: u64,
    /// The robot dropped the link: nothing came on it for this long (see [`Patience`]).
    pub silent: Option<Duration>,
}

/// Serves `session` over `link` until the pendant shuts the session down or the link ends
/// (closed, reset or broken: that ends this link, not the robot), saving into `store` before
/// answering. A save that fails ends serving with an error, the answers withheld (the core's
/// fail-stop policy).
pub fn serve(
    link: &mut dyn Link,
    session: &mut HostSession,
    store: Option<&mut Store>,
) -> Result<Served, RobotError> {
    let mut volatile = Volatile;
    let persist: &mut dyn Persist<ROBOT_CELLS, ROBOT_BUFFER> = match store {
        Some(store) => store,
        None => &mut volatile,
    };
    serve_with(link, session, persist)
}

/// [`serve()`] with any persistence (e.g. a [`PowerCut`] around a store).
pub fn serve_with(
    link: &mut dyn Link,
    session: &mut HostSession,
    persist: &mut dyn Persist<ROBOT_CELLS, ROBOT_BUFFER>,
) -> Result<Served, RobotError> {
    serve_patiently(link, session, persist, Patience::FOREVER)
}

/// [`serve_with()`], dropping the link when it stays silent beyond `patience` (then
/// [`Served::silent`] says for how long; the robot serves on, e.g. the next connection).
pub fn serve_patiently(
    link: &mut dyn Link,
    session: &mut HostSession,
    persist: &mut dyn Persist<ROBOT_CELLS, ROBOT_BUFFER>,
    patience: Patience,
) -> Result<Served, RobotError> {
    let blocking = Blocking {
        link,
        patience,
        last: Instant::now(),
        framed: false,
        partial: false,
        silent: None,
    };
    let mut robot = Server::new(session, blocking, persist);
    let (result, frames) = (robot.serve(), robot.frames());
    let silent = robot.into_parts().0.silent;
    let stopped = match result {
        Ok(stopped) => stopped,
        Err(ServeError::Link(_)) if silent.is_some() => Stopped::LinkClosed,
        Err(ServeError::Link(e)) if gone(&e) => Stopped::LinkClosed,
        Err(ServeError::Link(e)) => return Err(RobotError::Link(e)),
        Err(ServeError::Save(e)) => return Err(RobotError::SaveFailed(e)),
        Err(ServeError::Reply(e)) => return Err(RobotError::Reply(e)),
    };
    Ok(Served {
        stopped,
        frames,
        silent,
    })
}

/// How long a connection that comes while another is served waits for that one to end before
/// it is refused as busy: the served pendant may be leaving just then.
pub const BUSY_GRACE: Duration = Duration::from_millis(500);

/// How long a busy robot keeps a refused connection open, answering each of its frames
/// `Busy`, before it closes it (if the pendant has not closed it first).
pub const BUSY_LINGER: Duration = Duration::from_secs(2);

/// Serves the pendants that connect to `listener`, one at a time, until one sends `Shutdown`.
/// A connection that comes while one is served is answered (unless the served one ends within
/// [`BUSY_GRACE`]) with `Error { Busy }`
/// (sealed outside any session with `key`, as a keyed robot's errors before a handshake are)
/// and closed ([`refuse_busy`]); a connection silent beyond `patience` is dropped. `said` hears
/// each line the robot has to say. Returns the frames answered.
pub fn serve_listener(
    listener: crate::link::Listener,
    session: &mut HostSession,
    persist: &mut dyn Persist<ROBOT_CELLS, ROBOT_BUFFER>,
    key: Option<Key>,
    patience: Patience,
    mut said: impl FnMut(&str),
) -> Result<u64, RobotError> {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    // The serving loop claims a connection by clearing `idle`; it sets it again once that
    // connection is over, so exactly one connection is served at a time.
    let idle = Arc::new(AtomicBool::new(true));
    let (tx, rx) = std::sync::mpsc::sync_channel::<(TcpStream, SocketAddr)>(1);
    let claimed = Arc::clone(&idle);
    std::thread::spawn(move || {
        loop {
            match listener.accept_stream() {
                Ok((stream, peer)) => {
                    if claimed.swap(false, Ordering::AcqRel) {
                        if tx.send((stream, peer)).is_err() {
                            return;
                        }
                    } else {
                        // The served pendant may just be leaving (a script's next pendant, a
                        // pendant reconnecting after its link failed): wait a moment for it.
                        let (claimed, tx, key) = (Arc::clone(&claimed), tx.clone(), key.clone());
                        std::thread::spawn(move || {
                            let until = Instant::now() + BUSY_GRACE;
                            while Instant::now() < until {
                                if claimed.swap(false, Ordering::AcqRel) {
                                    let _ = tx.send((stream, peer));
                                    return;
                                }
                                std::thread::sleep(Duration::from_millis(5));
                            }
                            eprintln!("refused {peer}: busy, teaching another pendant");
                            refuse_busy(stream, key.as_ref());
                        });
                    }
                }
                Err(e) => {
                    eprintln!("cannot accept a connection: {e}");
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        }
    });
    let mut frames = 0;
    while let Ok((mut stream, peer)) = rx.recv() {
        said(&format!("connected to {peer}"));
        stream.set_nodelay(true).map_err(RobotError::Link)?;
        let served = serve_patiently(&mut stream, session, persist, patience);
        drop(stream);
        idle.store(true, Ordering::Release);
        let served = served?;
        frames += served.frames;
        match served {
            Served {
                stopped: Stopped::Shutdown,
                ..
            } => break,
            Served {
                silent: Some(silent),
                frames: n,
                ..
            } => said(&format!(
                "dropped the connection from {peer}: it said nothing for {} (after {n} \
                 frames); waiting for the next one",
                span(silent)
            )),
            Served { frames: n, .. } => said(&format!(
                "the pendant left after {n} frames; waiting for the next one"
            )),
        }
    }
    Ok(frames)
}

/// A duration in words: whole seconds as such, anything else in milliseconds.
fn span(d: Duration) -> String {
    if d.subsec_millis() == 0 {
        format!("{} s", d.as_secs())
    } else {
        format!("{} ms", d.as_millis())
    }
}

/// Answers a connection that came while the robot serves another: `Error { code: Busy, seq:
/// 0 }` at once, and again for every frame that comes within [`BUSY_LINGER`], then closes it.
/// (Reading what the pendant sends before closing keeps the refusal from being lost to a TCP
/// reset.) With `key`, the frame is sealed outside any session.
pub fn refuse_busy(mut stream: TcpStream, key: Option<&Key>) {
    use std::io::{Read, Write};
    let busy = FromRobot::Error {
        code: ErrorCode::Busy,
        seq: 0,
    };
    let mut frame = [0u8; wire::auth::MAX_SEALED_FRAME];
    let len = match key {
        Some(key) => {
            let mut outside = wire::auth::Channel::robot(key.clone(), 0);
            wire::auth::write_sealed(&busy, &mut outside, &mut frame).map_err(|_| ())
        }
        None => wire::write_message(&busy, &mut frame).map_err(|_| ()),
    };
    let Some(frame) = len.ok().and_then(|n| frame.get(..n)) else {
        return;
    };
    if stream.write_all(frame).is_err() {
        return;
    }
    let until = Instant::now() + BUSY_LINGER;
    let mut chunk = [0u8; 64];
    let mut partial = false;
    while let Some(left) = until
        .checked_duration_since(Instant::now())
        .filter(|l| !l.is_zero())
    {
        if stream.set_read_timeout(Some(left)).is_err() {
            return;
        }
        match stream.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => {
                for &b in chunk.get(..n).unwrap_or(&[]) {
                    if b == 0 && partial && stream.write_all(frame).is_err() {
                        return;
                    }
                    partial = b != 0;
                }
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(_) => return,
        }
    }
    let _ = stream.shutdown(std::net::Shutdown::Write);
}

/// A power cut for tests: after `frames` frames the robot process dies on the spot, at the
/// moment it has handled the next frame in RAM and has neither saved nor answered it (the
/// worst moment for what it was taught). What it saved before is in its flash.
pub struct PowerCut<'a> {
    /// Frames to survive.
    pub frames: u64,
    /// The store it saves in until then.
    pub store: Option<&'a mut Store>,
}

impl Persist<ROBOT_CELLS, ROBOT_BUFFER> for PowerCut<'_> {
    fn persist(&mut self, session: &HostSession) -> Result<(), SnapshotError> {
        if self.frames == 0 {
            // 137: what a shell reports for a process killed by SIGKILL.
            std::process::exit(137);
        }
        self.frames -= 1;
        match self.store.as_deref_mut() {
            Some(store) => store.persist(session),
            None => Ok(()),
        }
    }
}

/// Whether a link error means the other end went away.
fn gone(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        ErrorKind::ConnectionReset
            | ErrorKind::ConnectionAborted
            | ErrorKind::BrokenPipe
            | ErrorKind::UnexpectedEof
    )
}
