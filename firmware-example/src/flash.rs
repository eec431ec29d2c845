//! The board's snapshot flash. The mps2-an386 has no flash QEMU persists, so here it is a host
//! file reached through semihosting file calls, behaving as a NOR flash: erase sets whole
//! sectors to `0xFF`, writes go in aligned words, and what was written survives QEMU being
//! killed (each call is a host `write`, nothing is cached in the firmware).
//!
//! On a real board this module would drive the MCU's flash controller behind the same
//! `embedded-storage` traits; the snapshot code above it does not change.

use crate::semihost;
use embedded_storage::nor_flash::{
    self, ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};

/// Bytes in a sector (the erase unit). One snapshot slot is one sector.
pub const SECTOR: u32 = 4096;
/// Two slots (see `tutelage_core::Slots`).
pub const CAPACITY: usize = 2 * SECTOR as usize;

/// A flash operation failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlashError {
    /// Outside the flash or not aligned to the write or erase size.
    Bounds(NorFlashErrorKind),
    /// The host file could not be read or written.
    Io,
}

impl NorFlashError for FlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            FlashError::Bounds(kind) => *kind,
            FlashError::Io => NorFlashErrorKind::Other,
        }
    }
}

/// The flash in a host file, opened by [`FileFlash::open`].
pub struct FileFlash {
    handle: usize,
}

impl FileFlash {
    /// Opens the file at `path` (created erased if it does not exist, extended with erased
    /// bytes if it is shorter than [`CAPACITY`]).
    pub fn open(path: &[u8]) -> Result<Self, FlashError> {
        let handle = semihost::open(path, semihost::Mode::ReadWrite)
            .or_else(|| semihost::open(path, semihost::Mode::Create))
            .ok_or(FlashError::Io)?;
        let flash = FileFlash { handle };
        let len = semihost::file_len(handle).ok_or(FlashError::Io)?;
        if len < CAPACITY {
            flash.fill_erased(len, CAPACITY)?;
        }
        Ok(flash)
    }

    fn fill_erased(&self, from: usize, to: usize) -> Result<(), FlashError> {
        const ERASED: [u8; 256] = [0xFF; 256];
        if !semihost::seek(self.handle, from) {
            return Err(FlashError::Io);
        }
        let mut at = from;
        while at < to {
            let n = (to - at).min(ERASED.len());
            if !semihost::write(self.handle, ERASED.get(..n).unwrap_or(&[])) {
                return Err(FlashError::Io);
            }
            at += n;
        }
        Ok(())
    }
}

impl ErrorType for FileFlash {
    type Error = FlashError;
}

impl ReadNorFlash for FileFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FlashError> {
        nor_flash::check_read(self, offset, bytes.len()).map_err(FlashError::Bounds)?;
        if semihost::seek(self.handle, offset as usize) && semihost::read(self.handle, bytes) {
            Ok(())
        } else {
            Err(FlashError::Io)
        }
    }

    fn capacity(&self) -> usize {
        CAPACITY
    }
}

impl NorFlash for FileFlash {
    const WRITE_SIZE: usize = 4;
    const ERASE_SIZE: usize = SECTOR as usize;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), FlashError> {
        nor_flash::check_erase(self, from, to).map_err(FlashError::Bounds)?;
        self.fill_erased(from as usize, to as usize)
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FlashError> {
        nor_flash::check_write(self, offset, bytes.len()).map_err(FlashError::Bounds)?;
        if semihost::seek(self.handle, offset as usize) && semihost::write(self.handle, bytes) {
            Ok(())
        } else {
            Err(FlashError::Io)
        }
    }
}
