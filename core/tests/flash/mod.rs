//! A NOR flash in RAM for the snapshot and serving-loop tests: it can lose power after a
//! given number of word operations.
#![allow(dead_code)]

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use tutelage_core::Slots;

pub const WORD: usize = 4;
pub const ERASE: usize = 256;
pub const SLOT: u32 = 1024;

/// NOR flash in RAM that loses power after `budget` word operations (erasing or writing a
/// word each counts one); after that every operation fails and changes nothing.
pub struct FlakyFlash {
    pub mem: Vec<u8>,
    pub budget: usize,
}

#[derive(Debug)]
pub struct PowerLost;

impl NorFlashError for PowerLost {
    fn kind(&self) -> NorFlashErrorKind {
        NorFlashErrorKind::Other
    }
}

impl ErrorType for FlakyFlash {
    type Error = PowerLost;
}

impl ReadNorFlash for FlakyFlash {
    const READ_SIZE: usize = 1;
    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), PowerLost> {
        let o = offset as usize;
        bytes.copy_from_slice(&self.mem[o..o + bytes.len()]);
        Ok(())
    }
    fn capacity(&self) -> usize {
        self.mem.len()
    }
}

impl NorFlash for FlakyFlash {
    const WRITE_SIZE: usize = WORD;
    const ERASE_SIZE: usize = ERASE;
    fn erase(&mut self, from: u32, to: u32) -> Result<(), PowerLost> {
        for at in (from as usize..to as usize).step_by(WORD) {
            if self.budget == 0 {
                return Err(PowerLost);
            }
            self.budget -= 1;
            self.mem[at..at + WORD].fill(0xFF);
        }
        Ok(())
    }
    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), PowerLost> {
        for (i, chunk) in bytes.chunks(WORD).enumerate() {
            let at = offset as usize + i * WORD;
            if self.budget == 0 {
                return Err(PowerLost);
            }
            self.budget -= 1;
            for (j, &v) in chunk.iter().enumerate() {
                self.mem[at + j] &= v;
            }
        }
        Ok(())
    }
}

/// Two slots over the flash image `mem`, which loses power after `budget` word operations.
pub fn slots_over(mem: Vec<u8>, budget: usize) -> Slots<FlakyFlash> {
    Slots::new(FlakyFlash { mem, budget }, SLOT).unwrap()
}

pub fn flash() -> FlakyFlash {
    FlakyFlash {
        mem: vec![0xFF; 2 * SLOT as usize],
        budget: usize::MAX,
    }
}
