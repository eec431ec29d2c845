//! Snapshots: the whole learning state of a [`Session`] in a fixed-size record, and two slots
//! in NOR flash so that a power cut during a save never loses the previous snapshot.
//!
//! ## The record
//!
//! ```text
//! offset  size  field
//! 0       4     magic "TUTL"
//! 4       4     generation (u32 LE): one more than the newest valid slot's at save time
//! 8       4     body length L (u32 LE)
//! 12      L     body
//! 12+L    4     CRC-32/ISO-HDLC of bytes 4 .. 12+L (u32 LE)
//! ```
//!
//! The body is the postcard serialisation of [`Fixed`] (format version [`FORMAT`], the
//! hyper-parameters, the weights, the learner's random stream, counters, sizes), then the grid's
//! colour digits (one byte per cell) and the buffered instructions, oldest first (state as u16
//! LE, action index as u8). The record is padded with `0xFF` to the flash's write size.
//!
//! ## Two slots
//!
//! [`Slots`] keeps records in two equal regions A and B. A save always overwrites the slot that
//! does *not* hold the newest valid record, so until the new record is complete the old one is
//! untouched; a torn or corrupted record fails its CRC and is ignored. Restoring picks the valid
//! record with the highest generation.

use crate::buffer::Instruction;
use crate::learn::{Hyper, Weights};
use crate::plan::Config;
use crate::session::Session;
use crate::wire::WireHyper;
use crate::world::{Action, Colour, Grid};
use core::fmt;
use crc::{CRC_32_ISO_HDLC, Crc};
use embedded_storage::nor_flash::NorFlash;
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};

/// The body format version. A record of another version is not restored.
pub const FORMAT: u16 = 2;

/// The first bytes of every record.
pub const MAGIC: &[u8; 4] = b"TUTL";
const HEADER: usize = 12;
const CRC_LEN: usize = 4;
const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);
/// Bytes per buffered instruction in the body.
const ENTRY: usize = 3;
/// Upper bound of `Fixed`'s postcard size (the test `fixed_part_fits_its_bound` checks it with
/// every field at its longest).
const FIXED_MAX: usize = 112;

/// The largest record a `Session<N, B>` can produce, before padding.
pub const fn max_record_len(cells: usize, capacity: usize) -> usize {
    HEADER + FIXED_MAX + cells + ENTRY * capacity + CRC_LEN
}

/// The fixed-size part of the body.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fixed {
    /// [`FORMAT`].
    pub format: u16,
    /// Hyper-parameters, buffer limit and episode length.
    pub hyper: WireHyper,
    /// Reward weights.
    pub weights: Weights,
    /// The learner's random stream.
    pub rng: XorShiftRng,
    /// Episodes completed.
    pub episodes: u32,
    /// Sequence number of the latest proposal.
    pub seq: u32,
    /// Grid rows.
    pub rows: u16,
    /// Grid columns.
    pub cols: u16,
    /// Buffered instructions that follow the cells.
    pub buffered: u32,
    /// Authenticated sessions opened ([`Session::sessions`]).
    pub sessions: u32,
}

/// Why a snapshot could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SnapshotError {
    /// The output buffer, or a flash slot, is too small for the record.
    TooSmall,
    /// No slot holds a valid record.
    NoSnapshot,
    /// The record's magic or CRC is wrong.
    Corrupt,
    /// The record has another format version.
    Format,
    /// The record's contents do not fit this session (grid or buffer too large, bad values).
    Incompatible,
    /// The flash reported an error.
    Flash,
}

impl fmt::Display for SnapshotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SnapshotError::TooSmall => "buffer or slot too small for the snapshot",
            SnapshotError::NoSnapshot => "no valid snapshot",
            SnapshotError::Corrupt => "snapshot corrupt (magic or CRC)",
            SnapshotError::Format => "snapshot of another format version",
            SnapshotError::Incompatible => "snapshot does not fit this robot",
            SnapshotError::Flash => "flash error",
        })
    }
}

impl core::error::Error for SnapshotError {}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn bytes(&mut self, b: &[u8]) -> Result<(), SnapshotError> {
        let end = self.at + b.len();
        self.out
            .get_mut(self.at..end)
            .ok_or(SnapshotError::TooSmall)?
            .copy_from_slice(b);
        self.at = end;
        Ok(())
    }
}

/// Writes the record of `session` with `generation` into `out`; returns its length (unpadded).
pub fn encode<const N: usize, const B: usize>(
    session: &Session<N, B>,
    generation: u32,
    out: &mut [u8],
) -> Result<usize, SnapshotError> {
    let learner = session.learner();
    let grid = learner.grid();
    let fixed = Fixed {
        format: FORMAT,
        hyper: session.wire_hyper(),
        weights: *learner.weights(),
        rng: learner.rng().state(),
        episodes: session.episodes(),
        seq: session.last_seq(),
        rows: grid.rows() as u16,
        cols: grid.cols() as u16,
        buffered: learner.buffer().len() as u32,
        sessions: session.sessions(),
    };
    let mut w = Writer { out, at: HEADER };
    let body = w.out.get_mut(HEADER..).ok_or(SnapshotError::TooSmall)?;
    w.at += postcard::to_slice(&fixed, body)
        .map_err(|_| SnapshotError::TooSmall)?
        .len();
    for c in grid.cells() {
        w.bytes(&[c.index() as u8])?;
    }
    for x in learner.buffer().iter() {
        let s = x.state.to_le_bytes();
        w.bytes(&[s[0], s[1], x.action.index() as u8])?;
    }
    let body_len = (w.at - HEADER) as u32;
    let end = w.at;
    w.at = 0;
    w.bytes(MAGIC)?;
    w.bytes(&generation.to_le_bytes())?;
    w.bytes(&body_len.to_le_bytes())?;
    let crc = CRC32.checksum(w.out.get(4..end).ok_or(SnapshotError::TooSmall)?);
    w.at = end;
    w.bytes(&crc.to_le_bytes())?;
    Ok(w.at)
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at + 4)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Checks a record's magic and CRC; returns its generation and body.
pub fn check(record: &[u8]) -> Result<(u32, &[u8]), SnapshotError> {
    if record.get(..4) != Some(&MAGIC[..]) {
        return Err(SnapshotError::Corrupt);
    }
    let generation = u32_at(record, 4).ok_or(SnapshotError::Corrupt)?;
    let len = u32_at(record, 8).ok_or(SnapshotError::Corrupt)? as usize;
    let end = HEADER.checked_add(len).ok_or(SnapshotError::Corrupt)?;
    let crc = u32_at(record, end).ok_or(SnapshotError::Corrupt)?;
    let covered = record.get(4..end).ok_or(SnapshotError::Corrupt)?;
    if CRC32.checksum(covered) != crc {
        return Err(SnapshotError::Corrupt);
    }
    Ok((
        generation,
        record.get(HEADER..end).ok_or(SnapshotError::Corrupt)?,
    ))
}

/// Restores `session` from a record (see [`check`]). On error the session is unchanged.
pub fn decode_into<const N: usize, const B: usize>(
    session: &mut Session<N, B>,
    record: &[u8],
) -> Result<(), SnapshotError> {
    let (_, body) = check(record)?;
    let (fixed, rest): (Fixed, &[u8]) =
        postcard::take_from_bytes(body).map_err(|_| SnapshotError::Format)?;
    if fixed.format != FORMAT {
        return Err(SnapshotError::Format);
    }
    let cells = usize::from(fixed.rows) * usize::from(fixed.cols);
    let (cell_bytes, entries) = rest
        .split_at_checked(cells)
        .ok_or(SnapshotError::Incompatible)?;
    if entries.len() != ENTRY * fixed.buffered as usize || cells > N {
        return Err(SnapshotError::Incompatible);
    }
    let mut colours = [Colour::White; N];
    for (c, &d) in colours.iter_mut().zip(cell_bytes) {
        *c = Colour::from_index(usize::from(d)).ok_or(SnapshotError::Incompatible)?;
    }
    let grid = Grid::new(
        usize::from(fixed.rows),
        usize::from(fixed.cols),
        colours.get(..cells).unwrap_or(&[]),
    )
    .map_err(|_| SnapshotError::Incompatible)?;
    let h = fixed.hyper;
    let plan = Config::new(h.gamma, h.beta, h.horizon).map_err(|_| SnapshotError::Incompatible)?;
    let hyper = Hyper::new(plan, h.alpha, h.gradient_steps, h.batch)
        .map_err(|_| SnapshotError::Incompatible)?;
    let instructions = entries.chunks_exact(ENTRY).map(|e| Instruction {
        state: u16::from_le_bytes([
            e.first().copied().unwrap_or(0),
            e.get(1).copied().unwrap_or(0),
        ]),
        action: e
            .get(2)
            .and_then(|&a| Action::from_index(usize::from(a)))
            .unwrap_or(Action::Stay),
    });
    if entries
        .chunks_exact(ENTRY)
        .any(|e| e.get(2).is_none_or(|&a| usize::from(a) >= 5))
    {
        return Err(SnapshotError::Incompatible);
    }
    session
        .restore_parts(
            grid,
            hyper,
            fixed.weights,
            fixed.rng,
            h.buffer_limit as usize,
            h.max_steps,
            fixed.episodes,
            fixed.seq,
            fixed.sessions,
            instructions,
        )
        .map_err(|_| SnapshotError::Incompatible)
}

/// Two snapshot slots in a NOR flash: A at offset 0, B at offset `slot_size`.
pub struct Slots<F> {
    flash: F,
    slot_size: u32,
}

impl<F: NorFlash> Slots<F> {
    /// Uses the first `2 * slot_size` bytes of `flash`. `slot_size` must be a multiple of the
    /// erase size and the two slots must fit.
    pub fn new(flash: F, slot_size: u32) -> Result<Self, SnapshotError> {
        let erase = F::ERASE_SIZE as u32;
        if slot_size == 0
            || erase == 0
            || !slot_size.is_multiple_of(erase)
            || u64::from(slot_size) * 2 > flash.capacity() as u64
        {
            return Err(SnapshotError::TooSmall);
        }
        Ok(Slots { flash, slot_size })
    }

    /// The flash, back.
    pub fn into_inner(self) -> F {
        self.flash
    }

    /// The flash.
    pub fn flash(&mut self) -> &mut F {
        &mut self.flash
    }

    fn read_slot<'b>(&mut self, slot: u32, buf: &'b mut [u8]) -> Result<&'b [u8], SnapshotError> {
        let len = (self.slot_size as usize).min(buf.len());
        let buf = buf.get_mut(..len).ok_or(SnapshotError::TooSmall)?;
        self.flash
            .read(slot * self.slot_size, buf)
            .map_err(|_| SnapshotError::Flash)?;
        Ok(buf)
    }

    /// The generation of the valid record in `slot`, if any.
    fn generation(&mut self, slot: u32, buf: &mut [u8]) -> Option<u32> {
        let record = self.read_slot(slot, buf).ok()?;
        check(record).ok().map(|(g, _)| g)
    }

    /// The slot holding the newest valid record and its generation.
    fn newest(&mut self, buf: &mut [u8]) -> Option<(u32, u32)> {
        match (self.generation(0, buf), self.generation(1, buf)) {
            (Some(a), Some(b)) if b > a => Some((1, b)),
            (Some(a), _) => Some((0, a)),
            (None, Some(b)) => Some((1, b)),
            (None, None) => None,
        }
    }

    /// Saves `session` into the slot that does not hold the newest record. `buf` is scratch
    /// space of at least one slot (or the record's padded length). Returns the generation.
    pub fn save<const N: usize, const B: usize>(
        &mut self,
        session: &Session<N, B>,
        buf: &mut [u8],
    ) -> Result<u32, SnapshotError> {
        let (target, generation) = match self.newest(buf) {
            Some((slot, g)) => (1 - slot, g.wrapping_add(1)),
            None => (0, 1),
        };
        let len = encode(session, generation, buf)?;
        let write = F::WRITE_SIZE.max(1);
        let padded = len.div_ceil(write) * write;
        if padded > self.slot_size as usize {
            return Err(SnapshotError::TooSmall);
        }
        let record = buf.get_mut(..padded).ok_or(SnapshotError::TooSmall)?;
        if let Some(pad) = record.get_mut(len..) {
            pad.fill(0xFF);
        }
        let start = target * self.slot_size;
        self.flash
            .erase(start, start + self.slot_size)
            .map_err(|_| SnapshotError::Flash)?;
        self.flash
            .write(start, record)
            .map_err(|_| SnapshotError::Flash)?;
        Ok(generation)
    }

    /// Restores `session` from the newest valid record; returns its generation. On error the
    /// session is unchanged.
    pub fn restore<const N: usize, const B: usize>(
        &mut self,
        session: &mut Session<N, B>,
        buf: &mut [u8],
    ) -> Result<u32, SnapshotError> {
        let (slot, generation) = self.newest(buf).ok_or(SnapshotError::NoSnapshot)?;
        let record = self.read_slot(slot, buf)?;
        decode_into(session, record)?;
        Ok(generation)
    }
}

/// Keeps a session's snapshot current: what a robot does after every message it handles.
///
/// It remembers the [`Session::revision`] of the last save, and saves again only when the
/// revision changed and no episode is running (so a save happens at every episode's end and
/// after every change between episodes), or when an authenticated session was opened (even
/// mid-episode: its number must be in flash before the answer goes out). Call
/// [`Autosave::after`] before sending the answers of a message: then whatever the pendant sees
/// acknowledged between episodes is already in flash.
pub struct Autosave<F> {
    slots: Slots<F>,
    saved: u32,
    saved_sessions: u32,
}

impl<F: NorFlash> Autosave<F> {
    /// Restores `session` from the newest snapshot in `slots`, if there is one, and starts
    /// keeping it. Returns the result of the restore (its generation, or why nothing was
    /// restored: [`SnapshotError::NoSnapshot`] for an empty flash); on error the session is
    /// unchanged and is saved as it is at the next change.
    pub fn restore<const N: usize, const B: usize>(
        mut slots: Slots<F>,
        session: &mut Session<N, B>,
        buf: &mut [u8],
    ) -> (Self, Result<u32, SnapshotError>) {
        let restored = slots.restore(session, buf);
        let keeper = Autosave {
            slots,
            saved: session.revision(),
            saved_sessions: session.sessions(),
        };
        (keeper, restored)
    }

    /// Saves `session` if it changed since the last save and no episode is running. Returns
    /// the new snapshot's generation, `None` if nothing needed saving; on error the next call
    /// tries again.
    pub fn after<const N: usize, const B: usize>(
        &mut self,
        session: &Session<N, B>,
        buf: &mut [u8],
    ) -> Result<Option<u32>, SnapshotError> {
        let new_session = session.sessions() != self.saved_sessions;
        if session.revision() == self.saved || (session.in_episode() && !new_session) {
            return Ok(None);
        }
        let generation = self.slots.save(session, buf)?;
        self.saved = session.revision();
        self.saved_sessions = session.sessions();
        Ok(Some(generation))
    }

    /// The slots, back.
    pub fn into_slots(self) -> Slots<F> {
        self.slots
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::SeedableRng;

    #[test]
    fn fixed_part_fits_its_bound() {
        // Varints are longest for the largest values; floats and the format are fixed-size.
        let h = WireHyper {
            gamma: 0.9,
            beta: 10.0,
            horizon: u16::MAX,
            alpha: 0.001,
            gradient_steps: u16::MAX,
            batch: u16::MAX,
            buffer_limit: u32::MAX,
            max_steps: u16::MAX,
        };
        let mut rng = XorShiftRng::seed_from_u64(0);
        // Find a state whose four words all need five varint bytes.
        while postcard::to_slice(&rng, &mut [0u8; 19]).is_ok() {
            rng = XorShiftRng::seed_from_u64(rand_core::Rng::next_u64(&mut rng));
        }
        let fixed = Fixed {
            format: u16::MAX,
            hyper: h,
            weights: [f32::MAX; 5],
            rng,
            episodes: u32::MAX,
            seq: u32::MAX,
            rows: u16::MAX,
            cols: u16::MAX,
            buffered: u32::MAX,
            sessions: u32::MAX,
        };
        let mut buf = [0u8; 256];
        let len = postcard::to_slice(&fixed, &mut buf).unwrap().len();
        assert!(len <= FIXED_MAX, "{len} > {FIXED_MAX}");
        assert!(len > FIXED_MAX - 16, "{len}: the bound is loose");
    }
}
