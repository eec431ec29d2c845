//! `host-sim robot`: the core's serving loop ([`tutelage_core::Server`], the very loop
//! the firmware runs) over a std link, with its snapshots in a file flash.
//!
//! The only code here is glue: an `embedded-io` view of a [`Link`], the flash file, and the
//! sizes of a host robot. Everything a robot decides (what to answer, when to save, what to do
//! when a save fails) is the core's, so the host tests exercise exactly what the firmware runs.

use crate::flash::{FileFlash, FlashError};
use crate::link::Link;
use std::io::ErrorKind;
use std::path::{Path, PathBuf};
use tutelage_core::Session;
use tutelage_core::wire::{self, WireError};
use tutelage_core::{
    Autosave, Persist, Restored, ServeError, Server, Slots, SnapshotError, Stopped, Volatile,
    max_record_len,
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

/// Opens the flash file at `path` and restores the newest snapshot into `session`. Returns the
/// store and a line saying what was restored. A file that holds no valid snapshot and is not
/// an erased flash is refused, unchanged (see `tutelage_core::snapshot`).
pub fn open_flash(path: &Path, session: &mut HostSession) -> Result<(Store, String), RobotError> {
    let snapshot = |error| RobotError::Snapshot {
        path: path.to_path_buf(),
        error,
    };
    let flash = FileFlash::open(path, 2 * SLOT)?;
    let slots = Slots::new(flash, SLOT as u32).map_err(snapshot)?;
    match Autosave::open(slots, vec![0u8; SLOT], session) {
        Ok((store, Restored::Snapshot { generation })) => {
            let said = format!(
                "restored snapshot {generation} from {}: {} episodes, {} instructions",
                path.display(),
                session.episodes(),
                session.learner().buffer().len()
            );
            Ok((store, said))
        }
        Ok((store, Restored::Blank)) => Ok((
            store,
            format!("no snapshot in {}: a new robot", path.display()),
        )),
        Err(SnapshotError::NotErased) => Err(RobotError::NotARobotsFlash {
            path: path.to_path_buf(),
        }),
        Err(e) => Err(snapshot(e)),
    }
}

/// Erases the flash file at `path` (both slots): a new robot.
pub fn erase_flash(path: &Path) -> Result<(), RobotError> {
    let erase = |error| RobotError::Erase {
        path: path.to_path_buf(),
        error,
    };
    let flash = FileFlash::open(path, 2 * SLOT)?;
    let mut slots = Slots::new(flash, SLOT as u32).map_err(erase)?;
    slots.erase().map_err(erase)
}

/// A std [`Link`] as the `embedded-io` byte stream the core's loop reads: blocking reads (a
/// read timeout or an interrupted call is retried), end of stream as 0 bytes.
struct Blocking<'a>(&'a mut dyn Link);

impl embedded_io::ErrorType for Blocking<'_> {
    type Error = std::io::Error;
}

impl embedded_io::Read for Blocking<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        loop {
            match self.0.read(buf) {
                Err(e)
                    if matches!(
                        e.kind(),
                        ErrorKind::Interrupted | ErrorKind::TimedOut | ErrorKind::WouldBlock
                    ) => {}
                other => return other,
            }
        }
    }
}

impl embedded_io::Write for Blocking<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

/// How a served link ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Served {
    /// Why.
    pub stopped: Stopped,
    /// Frames answered.
    pub frames: u64,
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
    link.set_timeout(None).map_err(RobotError::Link)?;
    let mut robot = Server::new(session, Blocking(link), persist);
    let (result, frames) = (robot.serve(), robot.frames());
    let stopped = match result {
        Ok(stopped) => stopped,
        Err(ServeError::Link(e)) if gone(&e) => Stopped::LinkClosed,
        Err(ServeError::Link(e)) => return Err(RobotError::Link(e)),
        Err(ServeError::Save(e)) => return Err(RobotError::SaveFailed(e)),
        Err(ServeError::Reply(e)) => return Err(RobotError::Reply(e)),
    };
    Ok(Served { stopped, frames })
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
