//! Snapshots: a robot's [`State`] in a record of its own format, and two slots in NOR flash so
//! that a power cut during a save never loses the previous snapshot.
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
//! The body is the postcard serialisation of the record's fixed part (format version
//! [`FORMAT`], the settings, the weights, the learner's random stream, counters, sizes), then
//! the teachers' fits (format 3: their number as a u8, then each fit's weights and random
//! stream, postcard), then the grid's colour digits (one byte per cell) and the buffered
//! instructions, oldest first (state as u16 LE, then one byte: the action index in bits 0-3,
//! the teacher's id in bits 4-7). The record is padded with `0xFF` to the flash's write size.
//!
//! A format-2 record (before teachers were told apart: no fits, every teacher byte 0) is read
//! as well, so a robot's flash survives the upgrade; it is rewritten as format 3 at the next
//! save.
//!
//! The record is this module's own: it does not store the wire protocol's structs, so a change
//! of the protocol cannot change the flash format unnoticed. (Format 2's settings happen to be
//! laid out like the wire's `WireHyper` of protocol version 1; `core/tests/snapshot.rs` reads a
//! format-2 record written by an earlier release.) The number of teachers is the fits' count,
//! not a setting of the record.
//!
//! ## Two slots
//!
//! [`Slots`] keeps records in two equal regions A and B. A save always overwrites the slot that
//! does *not* hold the newest valid record, so until the new record is complete the old one is
//! untouched; a torn or corrupted record fails its CRC and is ignored. Restoring picks the valid
//! record with the highest generation.
//!
//! ## Blank, or damaged
//!
//! A flash with no valid record is a new robot only if it is *provably erased*: every byte of
//! both slots is `0xFF`. Anything else ([`SnapshotError::NotErased`]: a record cut short, a
//! foreign image, bit rot over both slots) might still be repaired by hand, so nothing restores
//! it and a robot must not serve (its first save would overwrite it); starting anew is an
//! explicit act ([`Slots::erase`]). A valid record of another format or for a larger robot is
//! refused the same way ([`SnapshotError::Format`], [`SnapshotError::Incompatible`]).

use crate::buffer::Instruction;
use crate::learn::{Hyper, Weights};
use crate::plan::Config;
use crate::session::{Session, Settings, State};
use crate::teachers::{Fit, Fits, MAX_FITS, Teacher};
use crate::wire::frame::crc32;
use crate::world::{Action, Colour, Grid};
use core::fmt;
use embedded_storage::nor_flash::NorFlash;
use rand_xorshift::XorShiftRng;
use serde::{Deserialize, Serialize};

/// The body format version written. A record of another version is not restored, except
/// format 2 (read as a robot with one teacher).
pub(crate) const FORMAT: u16 = 3;

/// The format before the teachers' fits.
const FORMAT_ONE_TEACHER: u16 = 2;

/// The first bytes of every record.
pub(crate) const MAGIC: &[u8; 4] = b"TUTL";
const HEADER: usize = 12;
const CRC_LEN: usize = 4;
/// Bytes per buffered instruction in the body.
const ENTRY: usize = 3;
/// Upper bound of `Fixed`'s postcard size (the test `fixed_part_fits_its_bound` checks it with
/// every field at its longest).
const FIXED_MAX: usize = 112;
/// Upper bound of the fits' postcard size: the count, then per fit 5 `f32` and a random
/// stream of four varint `u32` (at most 5 bytes each).
const FITS_MAX: usize = 1 + MAX_FITS * (4 * 5 + 4 * 5);

/// The largest record a `Session<N, B>` can produce, before padding.
pub const fn max_record_len(cells: usize, capacity: usize) -> usize {
    HEADER + FIXED_MAX + FITS_MAX + cells + ENTRY * capacity + CRC_LEN
}

/// The settings as the record stores them (field order and types are the format).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct SettingsRecord {
    gamma: f32,
    beta: f32,
    horizon: u16,
    alpha: f32,
    gradient_steps: u16,
    batch: u16,
    buffer_limit: u32,
    max_steps: u16,
}

impl From<&Settings> for SettingsRecord {
    fn from(s: &Settings) -> Self {
        let (h, plan) = (s.hyper(), s.hyper().plan());
        SettingsRecord {
            gamma: plan.gamma(),
            beta: plan.beta(),
            horizon: plan.horizon(),
            alpha: h.alpha(),
            gradient_steps: h.gradient_steps(),
            batch: h.batch(),
            buffer_limit: s.buffer_limit(),
            max_steps: s.max_steps(),
        }
    }
}

impl SettingsRecord {
    fn settings(&self) -> Option<Settings> {
        let plan = Config::new(self.gamma, self.beta, self.horizon).ok()?;
        let hyper = Hyper::new(plan, self.alpha, self.gradient_steps, self.batch).ok()?;
        Settings::new(hyper, self.buffer_limit, self.max_steps).ok()
    }
}

/// The fixed-size part of the body.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Fixed {
    format: u16,
    settings: SettingsRecord,
    weights: Weights,
    rng: XorShiftRng,
    episodes: u32,
    seq: u32,
    rows: u16,
    cols: u16,
    /// Buffered instructions that follow the cells.
    buffered: u32,
    sessions: u32,
}

/// Why a snapshot could not be written or read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SnapshotError {
    /// The output buffer, or a flash slot, is too small for the record.
    TooSmall,
    /// No slot holds a valid record, and the flash is not erased: it holds something this
    /// robot cannot read (a damaged or foreign image). Nothing was written.
    NotErased,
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
            SnapshotError::NotErased => {
                "no valid snapshot, and the flash is not erased (damaged or not a robot's)"
            }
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
    fn postcard<T: Serialize>(&mut self, value: &T) -> Result<(), SnapshotError> {
        let rest = self.out.get_mut(self.at..).ok_or(SnapshotError::TooSmall)?;
        self.at += postcard::to_slice(value, rest)
            .map_err(|_| SnapshotError::TooSmall)?
            .len();
        Ok(())
    }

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

/// Writes the record of `state` with `generation` into `out`; returns its length (unpadded).
pub(crate) fn write_record<const N: usize, I>(
    state: &State<N, I>,
    generation: u32,
    out: &mut [u8],
) -> Result<usize, SnapshotError>
where
    I: Iterator<Item = Instruction> + Clone,
{
    let grid = &state.grid;
    let buffered = state.instructions.clone().count();
    let fixed = Fixed {
        format: FORMAT,
        settings: SettingsRecord::from(&state.settings),
        weights: state.weights,
        rng: state.rng.clone(),
        episodes: state.episodes,
        seq: state.seq,
        rows: u16::try_from(grid.rows()).map_err(|_| SnapshotError::Incompatible)?,
        cols: u16::try_from(grid.cols()).map_err(|_| SnapshotError::Incompatible)?,
        buffered: u32::try_from(buffered).map_err(|_| SnapshotError::Incompatible)?,
        sessions: state.sessions,
    };
    let mut w = Writer { out, at: HEADER };
    w.postcard(&fixed)?;
    // The count fits in a u8: at most MAX_FITS fits.
    w.bytes(&[state.fits.iter().count() as u8])?;
    for fit in state.fits.iter() {
        w.postcard(&(fit.weights, &fit.rng))?;
    }
    w.bytes(grid.kinds())?;
    for x in state.instructions.clone() {
        let s = x.state.to_le_bytes();
        w.bytes(&[s[0], s[1], x.action.index() as u8 | x.teacher.id() << 4])?;
    }
    let body_len = u32::try_from(w.at - HEADER).map_err(|_| SnapshotError::TooSmall)?;
    let end = w.at;
    w.at = 0;
    w.bytes(MAGIC)?;
    w.bytes(&generation.to_le_bytes())?;
    w.bytes(&body_len.to_le_bytes())?;
    let crc = crc32(w.out.get(4..end).ok_or(SnapshotError::TooSmall)?);
    w.at = end;
    w.bytes(&crc.to_le_bytes())?;
    Ok(w.at)
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let b = bytes.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

/// Checks a record's magic and CRC; returns its generation and body.
fn open_record(record: &[u8]) -> Result<(u32, &[u8]), SnapshotError> {
    if record.get(..4) != Some(&MAGIC[..]) {
        return Err(SnapshotError::Corrupt);
    }
    let generation = u32_at(record, 4).ok_or(SnapshotError::Corrupt)?;
    let len = u32_at(record, 8).ok_or(SnapshotError::Corrupt)? as usize;
    let end = HEADER.checked_add(len).ok_or(SnapshotError::Corrupt)?;
    let crc = u32_at(record, end).ok_or(SnapshotError::Corrupt)?;
    let covered = record.get(4..end).ok_or(SnapshotError::Corrupt)?;
    if crc32(covered) != crc {
        return Err(SnapshotError::Corrupt);
    }
    Ok((
        generation,
        record.get(HEADER..end).ok_or(SnapshotError::Corrupt)?,
    ))
}

/// The buffered instructions of a record, oldest first, read from its bytes.
#[derive(Clone, Debug)]
pub(crate) struct Entries<'a> {
    entries: core::slice::ChunksExact<'a, u8>,
}

impl Iterator for Entries<'_> {
    type Item = Instruction;

    fn next(&mut self) -> Option<Instruction> {
        let e = self.entries.next()?;
        // `read_record` checked every entry's byte, so the fallbacks are never taken.
        match e {
            &[lo, hi, b] => {
                let (action, teacher) = entry_byte(b).unwrap_or((Action::Stay, Teacher::FIRST));
                Some(Instruction {
                    state: u16::from_le_bytes([lo, hi]),
                    action,
                    teacher,
                })
            }
            _ => None,
        }
    }
}

/// An instruction's last byte: the action (bits 0-3) and the teacher (bits 4-7).
fn entry_byte(b: u8) -> Option<(Action, Teacher)> {
    Some((
        Action::from_index(usize::from(b & 0x0f))?,
        Teacher::new(b >> 4)?,
    ))
}

/// Reads the fits that follow the fixed part of a format-3 body.
fn read_fits<'a>(
    mut rest: &'a [u8],
    spare: &XorShiftRng,
) -> Result<(Fits<XorShiftRng>, &'a [u8]), SnapshotError> {
    let (&count, after) = rest.split_first().ok_or(SnapshotError::Incompatible)?;
    if usize::from(count) > MAX_FITS || count == 1 {
        return Err(SnapshotError::Incompatible);
    }
    rest = after;
    let mut fits = [const { None }; MAX_FITS];
    for slot in fits.iter_mut().take(usize::from(count)) {
        let ((weights, rng), after): ((Weights, XorShiftRng), &[u8]) =
            postcard::take_from_bytes(rest).map_err(|_| SnapshotError::Incompatible)?;
        *slot = Some(Fit { weights, rng });
        rest = after;
    }
    let fits = Fits::from_fits(fits.into_iter().flatten(), spare)
        .map_err(|_| SnapshotError::Incompatible)?;
    Ok((fits, rest))
}

/// Reads a record (see [`write_record`]): its generation and the state it holds, for a session
/// of up to `N` cells (the instructions are read from `record` as they are iterated).
pub(crate) fn read_record<const N: usize>(
    record: &[u8],
) -> Result<(u32, State<N, Entries<'_>>), SnapshotError> {
    let (generation, body) = open_record(record)?;
    let (fixed, rest): (Fixed, &[u8]) =
        postcard::take_from_bytes(body).map_err(|_| SnapshotError::Format)?;
    let (fits, rest) = match fixed.format {
        FORMAT => read_fits(rest, &fixed.rng)?,
        FORMAT_ONE_TEACHER => (Fits::none(&fixed.rng), rest),
        _ => return Err(SnapshotError::Format),
    };
    if !fits.all_finite() {
        return Err(SnapshotError::Incompatible);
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
    let teachers = fits.teachers();
    if entries.chunks_exact(ENTRY).any(|e| {
        e.get(2)
            .and_then(|&b| entry_byte(b))
            .is_none_or(|(_, t)| t.index() >= teachers)
    }) {
        return Err(SnapshotError::Incompatible);
    }
    let settings = fixed
        .settings
        .settings()
        .ok_or(SnapshotError::Incompatible)?;
    Ok((
        generation,
        State {
            grid,
            settings,
            weights: fixed.weights,
            rng: fixed.rng,
            episodes: fixed.episodes,
            seq: fixed.seq,
            sessions: fixed.sessions,
            fits,
            instructions: Entries {
                entries: entries.chunks_exact(ENTRY),
            },
        },
    ))
}

/// What [`Slots::restore`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Restored {
    /// The newest valid record, of this generation, was restored.
    Snapshot {
        /// Its generation.
        generation: u32,
    },
    /// The flash is erased: a new robot (the session is unchanged).
    Blank,
}

/// What one slot holds, as [`Slots::survey`] finds it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SlotHolds {
    /// Nothing: every byte is `0xFF`.
    Erased,
    /// A valid record (magic and CRC) of this generation.
    Record {
        /// Its generation.
        generation: u32,
    },
    /// Neither: a save cut short by a power cut, or damage. Restoring ignores it; the next save
    /// overwrites it.
    Damaged(Damaged),
}

/// What a damaged slot still says of itself, where it can be read: its header's generation
/// (if its magic is intact) and its fixed part's counts (if they still parse). Unverified: the
/// CRC that would vouch for them fails.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Damaged {
    /// The generation in its header.
    pub generation: Option<u32>,
    /// The episodes it says it holds.
    pub episodes: Option<u32>,
    /// The buffered instructions it says it holds.
    pub buffered: Option<u32>,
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

    fn read_slot<'b>(&mut self, slot: u32, buf: &'b mut [u8]) -> Result<&'b [u8], SnapshotError> {
        let len = (self.slot_size as usize).min(buf.len());
        let buf = buf.get_mut(..len).ok_or(SnapshotError::TooSmall)?;
        self.flash
            .read(slot * self.slot_size, buf)
            .map_err(|_| SnapshotError::Flash)?;
        Ok(buf)
    }

    /// The generation of the valid record in `slot`, if any.
    fn generation(&mut self, slot: u32, buf: &mut [u8]) -> Result<Option<u32>, SnapshotError> {
        let record = self.read_slot(slot, buf)?;
        Ok(open_record(record).ok().map(|(g, _)| g))
    }

    /// The slot holding the newest valid record and its generation.
    fn newest(&mut self, buf: &mut [u8]) -> Result<Option<(u32, u32)>, SnapshotError> {
        Ok(match (self.generation(0, buf)?, self.generation(1, buf)?) {
            (Some(a), Some(b)) if b > a => Some((1, b)),
            (Some(a), _) => Some((0, a)),
            (None, Some(b)) => Some((1, b)),
            (None, None) => None,
        })
    }

    /// Whether every byte of both slots is `0xFF` (read through `buf`, a chunk at a time).
    fn erased(&mut self, buf: &mut [u8]) -> Result<bool, SnapshotError> {
        self.erased_from(0, 2 * self.slot_size, buf)
    }

    /// Whether every byte in `at..end` is `0xFF`, read through `buf`.
    fn erased_from(
        &mut self,
        mut at: u32,
        end: u32,
        buf: &mut [u8],
    ) -> Result<bool, SnapshotError> {
        let chunk = buf.len().min(self.slot_size as usize);
        if chunk == 0 {
            return Err(SnapshotError::TooSmall);
        }
        while at < end {
            let n = chunk.min((end - at) as usize);
            let part = buf.get_mut(..n).ok_or(SnapshotError::TooSmall)?;
            self.flash
                .read(at, part)
                .map_err(|_| SnapshotError::Flash)?;
            if part.iter().any(|&b| b != 0xFF) {
                return Ok(false);
            }
            at += n as u32;
        }
        Ok(true)
    }

    /// What each slot (A, then B) holds: a way to tell, after [`Slots::restore`], whether the
    /// slot it did not restore was damaged, and if its header says it was the newer one, what
    /// that record claimed (what the restore lost). Reads through `buf`; changes nothing.
    pub fn survey(&mut self, buf: &mut [u8]) -> Result<[SlotHolds; 2], SnapshotError> {
        let mut holds = [SlotHolds::Erased; 2];
        for (slot, held) in (0u32..).zip(holds.iter_mut()) {
            let record = self.read_slot(slot, buf)?;
            *held = match open_record(record) {
                Ok((generation, _)) => SlotHolds::Record { generation },
                Err(_) => {
                    let mut damaged = Damaged::default();
                    if record.get(..4) == Some(&MAGIC[..]) {
                        damaged.generation = u32_at(record, 4);
                        if let Some(Ok((fixed, _))) =
                            record.get(HEADER..).map(postcard::take_from_bytes::<Fixed>)
                            && matches!(fixed.format, FORMAT | FORMAT_ONE_TEACHER)
                        {
                            damaged.episodes = Some(fixed.episodes);
                            damaged.buffered = Some(fixed.buffered);
                        }
                    }
                    let start = slot * self.slot_size;
                    if damaged == Damaged::default()
                        && self.erased_from(start, start + self.slot_size, buf)?
                    {
                        SlotHolds::Erased
                    } else {
                        SlotHolds::Damaged(damaged)
                    }
                }
            };
        }
        Ok(holds)
    }

    /// Saves `session`'s state into the slot that does not hold the newest record. `buf` is
    /// scratch space of at least one slot (or the record's padded length). Returns the
    /// generation.
    pub fn save<const N: usize, const B: usize>(
        &mut self,
        session: &Session<N, B>,
        buf: &mut [u8],
    ) -> Result<u32, SnapshotError> {
        let (target, generation) = match self.newest(buf)? {
            Some((slot, g)) => (1 - slot, g.wrapping_add(1)),
            None => (0, 1),
        };
        let len = write_record(&session.state(), generation, buf)?;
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

    /// Restores `session` from the newest valid record, or finds the flash erased (see the
    /// module docs: anything else is an error and nothing is changed, in the session or the
    /// flash).
    pub fn restore<const N: usize, const B: usize>(
        &mut self,
        session: &mut Session<N, B>,
        buf: &mut [u8],
    ) -> Result<Restored, SnapshotError> {
        let Some((slot, _)) = self.newest(buf)? else {
            return if self.erased(buf)? {
                Ok(Restored::Blank)
            } else {
                Err(SnapshotError::NotErased)
            };
        };
        let record = self.read_slot(slot, buf)?;
        let (generation, state) = read_record::<N>(record)?;
        session
            .restore(state)
            .map_err(|_| SnapshotError::Incompatible)?;
        Ok(Restored::Snapshot { generation })
    }

    /// Erases both slots: the flash then holds a new robot. This is how a robot whose flash
    /// [`Slots::restore`] refused starts over (what it held is lost).
    pub fn erase(&mut self) -> Result<(), SnapshotError> {
        self.flash
            .erase(0, 2 * self.slot_size)
            .map_err(|_| SnapshotError::Flash)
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
pub struct Autosave<F, S> {
    slots: Slots<F>,
    scratch: S,
    saved: u32,
    saved_sessions: u32,
}

impl<F: NorFlash, S: AsMut<[u8]>> Autosave<F, S> {
    /// Restores `session` from `slots` ([`Slots::restore`]) and starts keeping it, with
    /// `scratch` (at least one slot's size: a `&'static mut [u8]` on a microcontroller, a
    /// `Vec<u8>` on a host) to read and write records. Fails, leaving session and flash
    /// untouched, when the flash holds something it cannot restore: such a robot must not
    /// serve.
    pub fn open<const N: usize, const B: usize>(
        mut slots: Slots<F>,
        mut scratch: S,
        session: &mut Session<N, B>,
    ) -> Result<(Self, Restored), SnapshotError> {
        let restored = slots.restore(session, scratch.as_mut())?;
        let keeper = Autosave {
            slots,
            scratch,
            saved: session.revision(),
            saved_sessions: session.sessions(),
        };
        Ok((keeper, restored))
    }

    /// Saves `session` if it changed since the last save and no episode is running (or an
    /// authenticated session was opened). Returns the new snapshot's generation, `None` if
    /// nothing needed saving; on error the next call tries again.
    pub fn after<const N: usize, const B: usize>(
        &mut self,
        session: &Session<N, B>,
    ) -> Result<Option<u32>, SnapshotError> {
        let new_session = session.sessions() != self.saved_sessions;
        if session.revision() == self.saved || (session.in_episode() && !new_session) {
            return Ok(None);
        }
        let generation = self.slots.save(session, self.scratch.as_mut())?;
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
        let h = SettingsRecord {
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
            settings: h,
            weights: [f32::MAX; 5],
            rng: rng.clone(),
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

        let mut fit = [0u8; 64];
        let one = postcard::to_slice(&([f32::MAX; 5], &rng), &mut fit)
            .unwrap()
            .len();
        assert_eq!(1 + MAX_FITS * one, FITS_MAX);
    }
}
