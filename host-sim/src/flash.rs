//! A NOR flash in a file, so that a host robot keeps its snapshots across restarts exactly as
//! the firmware does (`tutelage_core::snapshot`): erase sets whole sectors to `0xFF`, writes go
//! in aligned words, and every write is flushed to the disk before it returns. The file may be
//! shorter than the flash: the bytes past its end read as erased, and opening changes nothing.
//! An open flash holds the file's OS lock, so that two robots never share one file.

use embedded_storage::nor_flash::{
    self, ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Bytes in a sector, the erase unit.
pub const SECTOR: usize = 4096;

/// A flash file could not be opened, or a flash operation failed.
#[derive(Debug, thiserror::Error)]
pub enum FlashError {
    /// The capacity asked for is not a whole number of sectors.
    #[error("flash capacity {capacity} is not a whole number of {SECTOR}-byte sectors")]
    Capacity {
        /// The capacity asked for, in bytes.
        capacity: usize,
    },
    /// The file could not be opened or created.
    #[error("cannot open the flash file {}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// Another process (another robot) holds the file's lock.
    #[error(
        "{} is in use by another robot (it holds the file's lock): two robots must not share a \
         flash file; stop the other one, or give this one its own --flash file",
        path.display()
    )]
    InUse {
        /// The file.
        path: PathBuf,
    },
    /// The file is longer than the flash: it was made for a robot of another size.
    #[error("{} holds {len} bytes, more than this robot's {capacity}-byte flash", path.display())]
    TooLong {
        /// The file.
        path: PathBuf,
        /// Its length.
        len: usize,
        /// The flash's capacity.
        capacity: usize,
    },
    /// Outside the flash or not aligned to the write or erase size.
    #[error("flash access outside the flash or not aligned ({0:?})")]
    Bounds(NorFlashErrorKind),
    /// The file could not be read or written.
    #[error("cannot read or write the flash file {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
}

impl NorFlashError for FlashError {
    fn kind(&self) -> NorFlashErrorKind {
        match self {
            FlashError::Bounds(kind) => *kind,
            _ => NorFlashErrorKind::Other,
        }
    }
}

/// A flash of `capacity` bytes in a file.
pub struct FileFlash {
    file: File,
    path: PathBuf,
    capacity: usize,
}

impl FileFlash {
    /// Opens (or creates, empty) the file at `path` as a flash of `capacity` bytes, a
    /// multiple of [`SECTOR`], and takes its lock: an OS advisory lock on the whole file
    /// (`flock` on Unix), held as long as this value lives and released by the OS when the
    /// process ends however it ends (a `kill -9` included). A file another process holds is
    /// refused ([`FlashError::InUse`]), and so is a file longer than the flash (it was made for
    /// a robot of another size).
    pub fn open(path: &Path, capacity: usize) -> Result<Self, FlashError> {
        if !capacity.is_multiple_of(SECTOR) {
            return Err(FlashError::Capacity { capacity });
        }
        let open = |source| FlashError::Open {
            path: path.to_path_buf(),
            source,
        };
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(open)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(FlashError::InUse {
                    path: path.to_path_buf(),
                });
            }
            Err(std::fs::TryLockError::Error(source)) => return Err(open(source)),
        }
        let len = file.metadata().map_err(open)?.len() as usize;
        if len > capacity {
            return Err(FlashError::TooLong {
                path: path.to_path_buf(),
                len,
                capacity,
            });
        }
        Ok(FileFlash {
            file,
            path: path.to_path_buf(),
            capacity,
        })
    }

    fn io(&self, source: std::io::Error) -> FlashError {
        FlashError::Io {
            path: self.path.clone(),
            source,
        }
    }

    fn len(&self) -> std::io::Result<usize> {
        Ok(self.file.metadata()?.len() as usize)
    }

    /// Writes `bytes` at `offset`, first filling any gap past the file's end with erased
    /// bytes (the OS would fill it with zeros).
    fn put(&mut self, offset: usize, bytes: &[u8]) -> std::io::Result<()> {
        let len = self.len()?;
        let (at, mut data) = if offset > len {
            (len, vec![0xFF; offset - len])
        } else {
            (offset, Vec::new())
        };
        data.extend_from_slice(bytes);
        self.file.seek(SeekFrom::Start(at as u64))?;
        self.file.write_all(&data)?;
        self.file.sync_data()
    }
}

impl ErrorType for FileFlash {
    type Error = FlashError;
}

impl ReadNorFlash for FileFlash {
    const READ_SIZE: usize = 1;

    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), FlashError> {
        nor_flash::check_read(self, offset, bytes.len()).map_err(FlashError::Bounds)?;
        bytes.fill(0xFF);
        let len = self.len().map_err(|e| self.io(e))?;
        let offset = offset as usize;
        let stored = len.saturating_sub(offset).min(bytes.len());
        if stored > 0 {
            let read = self
                .file
                .seek(SeekFrom::Start(offset as u64))
                .and_then(|_| self.file.read_exact(&mut bytes[..stored]));
            read.map_err(|e| self.io(e))?;
        }
        Ok(())
    }

    fn capacity(&self) -> usize {
        self.capacity
    }
}

impl NorFlash for FileFlash {
    const WRITE_SIZE: usize = 4;
    const ERASE_SIZE: usize = SECTOR;

    fn erase(&mut self, from: u32, to: u32) -> Result<(), FlashError> {
        nor_flash::check_erase(self, from, to).map_err(FlashError::Bounds)?;
        self.put(from as usize, &vec![0xFF; (to - from) as usize])
            .map_err(|e| self.io(e))
    }

    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), FlashError> {
        nor_flash::check_write(self, offset, bytes.len()).map_err(FlashError::Bounds)?;
        self.put(offset as usize, bytes).map_err(|e| self.io(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn behaves_as_a_nor_flash_and_persists() {
        let path = std::env::temp_dir().join(format!("tutelage-hostflash-{}", std::process::id()));
        let _ = std::fs::remove_file(&path);
        {
            let mut f = FileFlash::open(&path, 2 * SECTOR).unwrap();
            let mut b = [0u8; 8];
            f.read(0, &mut b).unwrap();
            assert_eq!(b, [0xFF; 8], "a new flash is erased");
            f.write(SECTOR as u32, &[1, 2, 3, 4]).unwrap();
            f.read(0, &mut b).unwrap();
            assert_eq!(b, [0xFF; 8], "the gap before a write is erased, not zeros");
            assert!(matches!(
                f.write(1, &[1, 2, 3, 4]),
                Err(FlashError::Bounds(_))
            ));
            assert!(matches!(f.erase(0, 100), Err(FlashError::Bounds(_))));
            assert!(matches!(
                f.write(2 * SECTOR as u32, &[0; 4]),
                Err(FlashError::Bounds(_))
            ));
        }
        let mut f = FileFlash::open(&path, 2 * SECTOR).unwrap();
        // While it is open, the file is locked: a second opening is refused.
        assert!(
            matches!(
                FileFlash::open(&path, 2 * SECTOR),
                Err(FlashError::InUse { .. })
            ),
            "a flash file in use is refused"
        );
        let mut b = [0u8; 4];
        f.read(SECTOR as u32, &mut b).unwrap();
        assert_eq!(b, [1, 2, 3, 4], "written words survive a reopen");
        f.erase(SECTOR as u32, 2 * SECTOR as u32).unwrap();
        f.read(SECTOR as u32, &mut b).unwrap();
        assert_eq!(b, [0xFF; 4]);
        drop(f);
        assert!(
            matches!(
                FileFlash::open(&path, SECTOR),
                Err(FlashError::TooLong { len, capacity: SECTOR, .. }) if len == 2 * SECTOR
            ),
            "a larger file is refused"
        );
        assert!(matches!(
            FileFlash::open(&path, 100),
            Err(FlashError::Capacity { capacity: 100 })
        ));
        std::fs::remove_file(&path).unwrap();
    }
}
