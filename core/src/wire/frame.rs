//! Framing: `COBS(payload ++ CRC-32(payload) as 4 little-endian bytes) ++ 0x00`.
//!
//! COBS (Consistent Overhead Byte Stuffing) removes every `0x00` from the frame body, so `0x00`
//! marks the end of a frame and a receiver that joins mid-stream, or meets garbage, is back in
//! step at the next `0x00`. The CRC is CRC-32/ISO-HDLC (the common "CRC-32" of zlib and
//! Ethernet). The encoder writes the canonical COBS form (no code byte after a final full
//! block of 254 bytes).
//!
//! COBS is written here rather than taken from a crate so that the decoder works one byte at a
//! time straight into its fixed buffer and has no panic path (the firmware links only without
//! any), and so that the CRC is checked before anything is deserialised.

use core::fmt;
use crc::{CRC_32_ISO_HDLC, Crc};

/// The frame check sequence (and the snapshots' and the world digest's).
#[cfg(not(feature = "small-crc"))]
pub(crate) const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);
/// The frame check sequence (and the snapshots' and the world digest's), the same checksums
/// computed a bit at a time: no 1 KiB table.
#[cfg(feature = "small-crc")]
pub(crate) const CRC32: Crc<u32, crc::NoTable> = Crc::<u32, crc::NoTable>::new(&CRC_32_ISO_HDLC);

/// The CRC-32 of `bytes` (frames and snapshots).
// With `small-crc`, one copy of the loop instead of one per call site; without, inlined as a
// direct call was (an ordinary call's inlining gives another, 1 KB smaller but other firmware).
#[cfg_attr(feature = "small-crc", inline(never))]
#[cfg_attr(not(feature = "small-crc"), inline(always))]
pub(crate) fn crc32(bytes: &[u8]) -> u32 {
    CRC32.checksum(bytes)
}

/// Length of the CRC that ends every frame body.
pub(crate) const CRC_LEN: usize = 4;

/// The encoded length of a frame carrying `payload` bytes: the COBS overhead (one code byte per
/// started 254-byte block), the CRC and the delimiter.
pub(crate) const fn encoded_len(payload: usize) -> usize {
    let body = payload + CRC_LEN;
    body + body / 254 + 1 + 1
}

/// Why a frame was rejected. The decoder is ready for the next frame after each error.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The frame was longer than the receive buffer; it was discarded up to its delimiter.
    Oversize,
    /// The bytes are not valid COBS (a block ended early at the delimiter).
    Cobs,
    /// The frame is shorter than its CRC.
    TooShort,
    /// The CRC does not match the payload.
    Crc,
    /// The output buffer is too small for the encoded frame.
    BufferTooSmall,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FrameError::Oversize => "frame longer than the receive buffer",
            FrameError::Cobs => "invalid COBS encoding",
            FrameError::TooShort => "frame shorter than its CRC",
            FrameError::Crc => "CRC mismatch",
            FrameError::BufferTooSmall => "output buffer too small",
        })
    }
}

impl core::error::Error for FrameError {}

/// Writes the frame of `payload` (COBS body and the `0x00` delimiter) into `out`, returning its
/// length.
pub fn write_frame(payload: &[u8], out: &mut [u8]) -> Result<usize, FrameError> {
    let crc = crc32(payload).to_le_bytes();
    let mut enc = Encoder {
        out,
        code_at: 0,
        next: 1,
        code: 1,
    };
    let total = payload.len() + CRC_LEN;
    for (i, &b) in payload.iter().chain(crc.iter()).enumerate() {
        enc.push(b, i + 1 < total)?;
    }
    enc.put(enc.code_at, enc.code)?;
    let end = enc.next;
    enc.put(end, 0)?;
    Ok(end + 1)
}

struct Encoder<'a> {
    out: &'a mut [u8],
    code_at: usize,
    next: usize,
    code: u8,
}

impl Encoder<'_> {
    fn put(&mut self, i: usize, b: u8) -> Result<(), FrameError> {
        *self.out.get_mut(i).ok_or(FrameError::BufferTooSmall)? = b;
        Ok(())
    }

    fn push(&mut self, b: u8, more: bool) -> Result<(), FrameError> {
        if b == 0 {
            self.close_block()
        } else {
            self.put(self.next, b)?;
            self.next += 1;
            self.code += 1;
            // A full block (254 data bytes) needs no implied zero; only start a new one if more
            // data follows, which keeps the encoding canonical.
            if self.code == 0xFF && more {
                self.close_block()
            } else {
                Ok(())
            }
        }
    }

    fn close_block(&mut self) -> Result<(), FrameError> {
        self.put(self.code_at, self.code)?;
        self.code_at = self.next;
        self.next += 1;
        self.code = 1;
        Ok(())
    }
}

/// A streaming frame decoder with a body buffer of `M` bytes (payload plus CRC).
///
/// Feed it every received byte; at each `0x00` it yields the payload of the frame that ended
/// (CRC checked and removed) or the reason the frame was rejected. Runs of delimiters (empty
/// frames) are ignored, so a sender may prefix frames with `0x00` to flush a receiver's state.
#[derive(Clone, Debug)]
pub struct Decoder<const M: usize> {
    buf: [u8; M],
    /// The longest body accepted (at most `M`): see [`Decoder::set_limit`].
    limit: usize,
    len: usize,
    /// Data bytes still expected in the current COBS block.
    remaining: u8,
    /// Code byte of the current block (`0` before the first one).
    code: u8,
    overflow: bool,
}

impl<const M: usize> Default for Decoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const M: usize> Decoder<M> {
    /// A decoder waiting for the start of a frame.
    pub const fn new() -> Self {
        Decoder {
            buf: [0; M],
            limit: M,
            len: 0,
            remaining: 0,
            code: 0,
            overflow: false,
        }
    }

    fn reset(&mut self) {
        self.len = 0;
        self.remaining = 0;
        self.code = 0;
        self.overflow = false;
    }

    /// Accepts bodies (payload and CRC) of at most `limit` bytes (at most `M`): a longer frame
    /// is rejected as [`FrameError::Oversize`] whatever it holds, exactly as if the buffer were
    /// that size. A receiver whose largest valid frame depends on its mode (e.g. plain or
    /// authenticated) keeps one buffer and sets the limit.
    pub fn set_limit(&mut self, limit: usize) {
        self.limit = limit.min(M);
    }

    fn store(&mut self, b: u8) {
        match self.buf.get_mut(self.len).filter(|_| self.len < self.limit) {
            Some(slot) => {
                *slot = b;
                self.len += 1;
            }
            None => self.overflow = true,
        }
    }

    /// Takes one byte. Returns `None` while a frame is incomplete, and at a delimiter the
    /// frame's payload or why it was rejected.
    pub fn feed(&mut self, byte: u8) -> Option<Result<&[u8], FrameError>> {
        if byte != 0 {
            if !self.overflow {
                if self.remaining == 0 {
                    // A code byte: the previous block, unless full, ended with an implied zero.
                    if self.code != 0 && self.code != 0xFF {
                        self.store(0);
                    }
                    self.code = byte;
                    self.remaining = byte - 1;
                } else {
                    self.store(byte);
                    self.remaining -= 1;
                }
            }
            return None;
        }
        let started = self.code != 0 || self.overflow;
        let result = if self.overflow {
            Err(FrameError::Oversize)
        } else if self.remaining != 0 {
            Err(FrameError::Cobs)
        } else if self.len < CRC_LEN {
            Err(FrameError::TooShort)
        } else {
            Ok(self.len - CRC_LEN)
        };
        self.reset();
        if !started {
            return None;
        }
        Some(match result {
            Err(e) => Err(e),
            Ok(n) => {
                let (payload, rest) = self.buf.split_at(n.min(M));
                let mut crc = [0u8; CRC_LEN];
                for (c, r) in crc.iter_mut().zip(rest) {
                    *c = *r;
                }
                if crc32(payload) == u32::from_le_bytes(crc) {
                    Ok(payload)
                } else {
                    Err(FrameError::Crc)
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CRC-32/ISO-HDLC's check value, with or without `small-crc`: the same checksums.
    #[test]
    fn the_crc_is_crc32_iso_hdlc() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        let mut digest = CRC32.digest();
        digest.update(b"1234");
        digest.update(b"56789");
        assert_eq!(digest.finalize(), 0xCBF4_3926);
    }

    /// COBS of `data` alone (no CRC, no delimiter), by the frame encoder's block logic, to
    /// compare with the published COBS examples.
    fn cobs_only(data: &[u8]) -> ([u8; 600], usize) {
        let mut out = [0u8; 600];
        let mut enc = Encoder {
            out: &mut out,
            code_at: 0,
            next: 1,
            code: 1,
        };
        for (i, &b) in data.iter().enumerate() {
            enc.push(b, i + 1 < data.len()).unwrap();
        }
        enc.put(enc.code_at, enc.code).unwrap();
        let n = enc.next;
        (out, n)
    }

    #[test]
    fn cobs_matches_the_published_examples() {
        let cases: [(&[u8], &[u8]); 6] = [
            (&[0x00], &[0x01, 0x01]),
            (&[0x00, 0x00], &[0x01, 0x01, 0x01]),
            (&[0x00, 0x11, 0x00], &[0x01, 0x02, 0x11, 0x01]),
            (&[0x11, 0x22, 0x00, 0x33], &[0x03, 0x11, 0x22, 0x02, 0x33]),
            (&[0x11, 0x22, 0x33, 0x44], &[0x05, 0x11, 0x22, 0x33, 0x44]),
            (&[0x11, 0x00, 0x00, 0x00], &[0x02, 0x11, 0x01, 0x01, 0x01]),
        ];
        for (data, want) in cases {
            let (out, n) = cobs_only(data);
            assert_eq!(&out[..n], want);
        }
        // 254 non-zero bytes: one full block, no trailing code byte.
        let data: [u8; 254] = core::array::from_fn(|i| i as u8 + 1);
        let (out, n) = cobs_only(&data);
        assert_eq!(n, 255);
        assert_eq!(out[0], 0xFF);
        assert_eq!(&out[1..255], &data[..]);
        // 255 non-zero bytes: a full block, then a block of one.
        let data: [u8; 255] = core::array::from_fn(|i| i as u8 + 1);
        let (out, n) = cobs_only(&data);
        assert_eq!(n, 257);
        assert_eq!((out[0], out[255], out[256]), (0xFF, 0x02, 0xFF));
    }

    fn round_trip(payload: &[u8]) {
        let mut out = [0u8; 700];
        let n = write_frame(payload, &mut out).unwrap();
        assert!(n <= encoded_len(payload.len()));
        assert_eq!(out[n - 1], 0);
        assert!(out[..n - 1].iter().all(|&b| b != 0));
        let mut d = Decoder::<600>::new();
        for &b in &out[..n - 1] {
            assert!(d.feed(b).is_none());
        }
        assert_eq!(d.feed(0), Some(Ok(payload)));
    }

    #[test]
    fn frames_round_trip() {
        round_trip(&[]);
        round_trip(&[0]);
        round_trip(&[1, 2, 3, 0, 0, 4]);
        let long: [u8; 520] = core::array::from_fn(|i| (i * 7 % 256) as u8);
        round_trip(&long);
        let nonzero: [u8; 300] = core::array::from_fn(|i| (i % 255) as u8 + 1);
        round_trip(&nonzero);
        for n in 250..=260 {
            round_trip(&nonzero[..n]);
        }
    }

    #[test]
    fn bad_frames_are_rejected_and_the_next_one_is_read() {
        let mut out = [0u8; 64];
        let n = write_frame(b"hello", &mut out).unwrap();
        let mut d = Decoder::<32>::new();
        // Flipped bit: CRC error (or COBS error if it hit a code byte).
        let mut bad = out;
        bad[3] ^= 0x10;
        let mut last = None;
        for &b in &bad[..n] {
            last = d.feed(b).map(|r| r.map(|_| ()));
        }
        assert_eq!(last, Some(Err(FrameError::Crc)));
        // Truncated: delimiter in the middle of a block.
        for &b in &out[..3] {
            assert!(d.feed(b).is_none());
        }
        assert_eq!(d.feed(0), Some(Err(FrameError::Cobs)));
        // Too short.
        assert_eq!(d.feed(0x02), None);
        assert_eq!(d.feed(0x05), None);
        assert_eq!(d.feed(0), Some(Err(FrameError::TooShort)));
        // Oversize: discarded up to the delimiter, once.
        let mut big = [0u8; 128];
        let m = write_frame(&[7u8; 60], &mut big).unwrap();
        let mut seen = 0;
        for &b in &big[..m] {
            if let Some(r) = d.feed(b) {
                assert_eq!(r, Err(FrameError::Oversize));
                seen += 1;
            }
        }
        assert_eq!(seen, 1);
        // Idle delimiters are ignored, then a good frame decodes.
        assert_eq!(d.feed(0), None);
        let mut got = None;
        for &b in &out[..n] {
            if let Some(r) = d.feed(b) {
                got = Some(r.map(|p| p.len()));
            }
        }
        assert_eq!(got, Some(Ok(5)));
    }

    #[test]
    fn small_output_buffers_are_an_error() {
        let mut out = [0u8; 6];
        assert_eq!(
            write_frame(b"hello", &mut out),
            Err(FrameError::BufferTooSmall)
        );
    }
}
