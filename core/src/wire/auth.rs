//! Frame authentication (feature `auth`): HMAC-SHA256 tags, sessions and counters.
//!
//! An authenticated frame is an ordinary frame (see [`super::write_frame`]) whose payload is the
//! message followed by a [`TRAILER`]:
//!
//! ```text
//! payload = message ++ session (u32 LE) ++ counter (u32 LE) ++ tag (16 bytes)
//! tag     = HMAC-SHA256(key, "tutelage-auth-v1" ++ dir ++ session LE ++ counter LE
//!                            ++ challenge LE ++ message)[..16]
//! ```
//!
//! `dir` is `b'P'` on frames the pendant sends and `b'R'` on frames the robot sends;
//! `challenge` is the nonce of the pendant's handshake that opened the session (0 outside any
//! session). A [`Channel`] at each end seals outgoing payloads and opens incoming ones; it
//! keeps the session and the counters, so a frame is accepted at most once, in order, and only
//! in the session it was made for. `docs/protocol.md` describes the handshake and the threat
//! model.
//!
//! ```
//! use tutelage_core::wire::{self, ToRobot, FromRobot, VERSION, auth::{self, Channel, Key}};
//!
//! let key = Key::new([7; auth::KEY_LEN]);
//! let mut pendant = Channel::pendant(key.clone());
//! let mut robot = Channel::robot(key, 0);
//! let mut payload = [0u8; auth::MAX_SEALED_PAYLOAD];
//!
//! // The pendant's handshake: a fresh random nonce per connection.
//! pendant.begin(0x5eed_1234);
//! let n = auth::seal_message(&ToRobot::Hello { version: VERSION }, &mut pendant, &mut payload)?;
//! let opened = robot.open(&payload[..n])?;
//! assert!(opened.handshake);
//! assert!(matches!(wire::decode_to_robot(opened.message)?, ToRobot::Hello { .. }));
//! // (A robot stores `robot.sessions()` in its snapshot here, before it answers.)
//!
//! let answer = FromRobot::Done;
//! let n = auth::seal_message(&answer, &mut robot, &mut payload)?;
//! let opened = pendant.open(&payload[..n])?;
//! assert!(opened.handshake);
//! assert_eq!(wire::decode_from_robot(opened.message)?, answer);
//! assert_eq!(pendant.session(), robot.session());
//! # Ok::<(), Box<dyn core::error::Error>>(())
//! ```

use core::fmt;

use hmac::{Hmac, KeyInit, Mac};
use serde::Serialize;
use sha2::Sha256;

use super::{ErrorCode, MAX_PAYLOAD, frame};

/// Length of a [`Key`] in bytes.
pub const KEY_LEN: usize = 32;

/// Length of the tag that ends an authenticated payload: HMAC-SHA256 truncated to its first
/// 16 bytes.
pub const TAG_LEN: usize = 16;

/// Bytes an authenticated payload adds after the message: session, counter and tag.
pub const TRAILER: usize = 4 + 4 + TAG_LEN;

/// Largest authenticated payload: a message of at most [`MAX_PAYLOAD`] bytes and its trailer.
pub const MAX_SEALED_PAYLOAD: usize = MAX_PAYLOAD + TRAILER;

/// Largest authenticated frame on the wire, delimiter included: the size of an output buffer
/// for [`write_sealed`].
pub const MAX_SEALED_FRAME: usize = frame::encoded_len(MAX_SEALED_PAYLOAD);

/// Receive buffer size for a [`super::Decoder`] of authenticated frames: payload and CRC.
pub const MAX_SEALED_BODY: usize = MAX_SEALED_PAYLOAD + frame::CRC_LEN;

/// Separates these tags from any other use of the same key, and names the version of this
/// layout so that a later one cannot be confused with it.
const DOMAIN: &[u8; 16] = b"tutelage-auth-v1";

type HmacSha256 = Hmac<Sha256>;

/// The secret shared by a robot and the pendants paired with it.
///
/// `Debug` prints no key bytes, and the bytes are erased when the key is dropped (`zeroize`,
/// whose writes the compiler may not optimise away), so a key does not linger in freed memory
/// or on a stack.
#[derive(Clone)]
pub struct Key([u8; KEY_LEN]);

impl Drop for Key {
    fn drop(&mut self) {
        zeroize::Zeroize::zeroize(&mut self.0);
    }
}

impl Key {
    /// The key made of these bytes. A key must be random (e.g. 32 bytes from the operating
    /// system's random source); it is never derived from a password here.
    pub const fn new(bytes: [u8; KEY_LEN]) -> Self {
        Key(bytes)
    }

    /// Parses exactly `2 * KEY_LEN` (64) hexadecimal digits, upper or lower case, with nothing
    /// else (no prefix, no whitespace: trim a line read from a file first).
    ///
    /// The digits are decoded in constant time (`base16ct`): how long parsing takes, and which
    /// error it returns, depend on the text's length only, never on the key's digits.
    pub fn from_hex(hex: &str) -> Result<Self, KeyError> {
        let digits = hex.as_bytes();
        if digits.len() != 2 * KEY_LEN {
            return Err(KeyError::Length(digits.len()));
        }
        let mut key = Key([0u8; KEY_LEN]);
        match base16ct::mixed::decode(digits, &mut key.0) {
            Ok(decoded) if decoded.len() == KEY_LEN => Ok(key),
            _ => Err(KeyError::NotHex),
        }
    }

    /// A key of zeros: what a session without authentication holds in place of a key (never
    /// used to seal or open a frame).
    pub(crate) const ZERO: Key = Key([0; KEY_LEN]);

    /// A MAC keyed with this key.
    fn mac(&self) -> HmacSha256 {
        // HMAC pads a key shorter than the hash's block with zeros (RFC 2104), so the key
        // zero-padded to the 64-byte block is the same key, and a block-sized key can go
        // through the infallible `KeyInit::new` instead of `new_from_slice`, whose `Result`
        // would need an error path that can never be taken.
        let mut block = hmac::digest::Key::<HmacSha256>::default();
        for (b, k) in block.iter_mut().zip(self.0.iter()) {
            *b = *k;
        }
        let mac = HmacSha256::new(&block);
        // The block is the key: erase it as `Key`'s drop erases the key, so no copy stays on
        // the stack (the MAC keeps only the padded key's hash states, not the key).
        zeroize::Zeroize::zeroize(block.as_mut_slice());
        mac
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("Key(..)")
    }
}

/// Why a hexadecimal key was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeyError {
    /// The text is not 64 bytes long; it has this many.
    Length(usize),
    /// A character is not a hexadecimal digit (which one is not said: the check is constant
    /// time).
    NotHex,
}

impl fmt::Display for KeyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            KeyError::Length(n) => write!(
                f,
                "a key is {} hexadecimal digits ({KEY_LEN} bytes), this one has {n} characters",
                2 * KEY_LEN
            ),
            KeyError::NotHex => f.write_str("a key has only hexadecimal digits (0-9, a-f)"),
        }
    }
}

impl core::error::Error for KeyError {}

/// Which end of the link a [`Channel`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// The robot: answers handshakes and numbers the sessions. (The first variant, so that a
    /// robot's channel with no key is all zero bytes: see `Channel::placeholder`.)
    Robot,
    /// The teaching pendant: starts each session with a handshake.
    Pendant,
}

impl Side {
    /// The `dir` byte of the frames this side sends.
    fn dir(self) -> u8 {
        match self {
            Side::Pendant => b'P',
            Side::Robot => b'R',
        }
    }

    fn other(self) -> Side {
        match self {
            Side::Pendant => Side::Robot,
            Side::Robot => Side::Pendant,
        }
    }
}

/// Why a payload was not sealed or not opened. A [`Channel`] that returns an error is
/// unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AuthError {
    /// The payload is shorter than the [`TRAILER`].
    Short,
    /// The tag does not match: another key, a tampered frame, a frame of the other direction
    /// sent back, or (pendant) an answer to another handshake's nonce.
    BadTag,
    /// The frame names a session other than the current one (an older session, or frames
    /// outside any session, which a pendant never accepts). The tag of such a frame is not
    /// checked (a robot knows only the current session's challenge), so it may be a forgery.
    WrongSession,
    /// The counter is not above the last one accepted in this session and direction: a
    /// replayed, duplicated or reordered frame.
    Replayed,
    /// There is no session: a pendant that has not called [`Channel::begin`], or a robot
    /// given a session frame before any handshake (e.g. after it restarted).
    NoSession,
    /// The counter or the session number would wrap: a new handshake is needed (for a robot
    /// whose session numbers are used up, nothing more can be accepted).
    Exhausted,
    /// The buffer cannot hold the message and its trailer (or the frame, for [`write_sealed`]).
    BufferTooSmall,
    /// The message is longer than [`MAX_PAYLOAD`].
    TooLarge,
}

impl AuthError {
    /// The error code a robot answers this error with.
    pub fn code(self) -> ErrorCode {
        match self {
            AuthError::Short | AuthError::BadTag => ErrorCode::Unauthenticated,
            AuthError::WrongSession | AuthError::Replayed => ErrorCode::Replayed,
            // Both tell the pendant to make a (new) handshake.
            AuthError::NoSession | AuthError::Exhausted => ErrorCode::NoHandshake,
            // Sealing errors: opening never returns them.
            AuthError::BufferTooSmall | AuthError::TooLarge => ErrorCode::Malformed,
        }
    }
}

impl fmt::Display for AuthError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            AuthError::Short => "payload shorter than the authentication trailer",
            AuthError::BadTag => "authentication tag mismatch",
            AuthError::WrongSession => "frame of another session",
            AuthError::Replayed => "replayed or reordered frame",
            AuthError::NoSession => "no authenticated session (handshake needed)",
            AuthError::Exhausted => "counter or session number exhausted (handshake needed)",
            AuthError::BufferTooSmall => "buffer too small for the authenticated frame",
            AuthError::TooLarge => "message too large",
        })
    }
}

impl core::error::Error for AuthError {}

/// A payload that passed [`Channel::open`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Opened<'a> {
    /// The message bytes, trailer removed: give them to [`super::decode_to_robot`] or
    /// [`super::decode_from_robot`].
    pub message: &'a [u8],
    /// This frame started a new session (robot: it was a pendant's handshake frame; the
    /// caller must persist [`Channel::sessions`] before it sends anything) or completed one
    /// (pendant: it was the robot's first answer to [`Channel::begin`]).
    pub handshake: bool,
}

/// One end of an authenticated link: the key, the session and the counters of both
/// directions.
///
/// Deliberately not `Clone`: two copies would seal different frames with the same counter.
#[derive(Debug)]
pub struct Channel {
    key: Key,
    side: Side,
    /// The current session, 0 if none.
    session: u32,
    /// The nonce of the handshake that opened the session (pendant: also while it is pending).
    challenge: u32,
    /// The counter of the last frame sealed in this session.
    sent: u32,
    /// The counter of the last frame accepted in this session.
    seen: u32,
    /// Robot: handshakes accepted in its lifetime, the last session's number. Pendant: 0.
    sessions: u32,
    /// Pendant: [`Channel::begin`] was called and the robot has not answered yet.
    pending: bool,
}

/// Session, counter and challenge of a frame.
#[derive(Clone, Copy)]
struct Header {
    session: u32,
    counter: u32,
    challenge: u32,
}

impl Channel {
    /// A pendant's end, with no session until [`Channel::begin`].
    pub fn pendant(key: Key) -> Self {
        Self::new(key, Side::Pendant, 0)
    }

    /// A robot's end that has accepted `sessions` handshakes so far (restore it from the
    /// snapshot; 0 for a new robot). Its next session is number `sessions + 1`.
    pub fn robot(key: Key, sessions: u32) -> Self {
        Self::new(key, Side::Robot, sessions)
    }

    /// A robot's channel with the zero key, all of whose bytes are zero: what a session
    /// without authentication holds (so that a `static` session costs no flash), never used.
    pub(crate) const fn placeholder() -> Self {
        Self::new(Key::ZERO, Side::Robot, 0)
    }

    const fn new(key: Key, side: Side, sessions: u32) -> Self {
        Channel {
            key,
            side,
            session: 0,
            challenge: 0,
            sent: 0,
            seen: 0,
            sessions,
            pending: false,
        }
    }

    /// Robot: starts again as [`Channel::robot`]`(key, sessions)` would, with no session (after
    /// its state was restored from a snapshot). Does nothing on a pendant.
    pub fn restart(&mut self, sessions: u32) {
        if self.side == Side::Robot {
            let key = self.key.clone();
            *self = Self::new(key, Side::Robot, sessions);
        }
    }

    /// Which end this is.
    pub fn side(&self) -> Side {
        self.side
    }

    /// The current session's number, 0 if there is none (also while a pendant's handshake is
    /// pending).
    pub fn session(&self) -> u32 {
        self.session
    }

    /// Robot: the number of handshakes accepted, which the robot must persist before it sends
    /// anything after [`Opened::handshake`]. Pendant: 0.
    pub fn sessions(&self) -> u32 {
        self.sessions
    }

    /// Pendant: starts a handshake with `nonce`, which must be random and fresh for every
    /// connection. The current session (if any) ends; the frames sealed until the robot
    /// answers carry session 0 and counter `nonce` (send the `Hello` in them; resending it is
    /// fine). A robot channel ignores this call.
    pub fn begin(&mut self, nonce: u32) {
        if self.side == Side::Pendant {
            self.session = 0;
            self.challenge = nonce;
            self.sent = 0;
            self.seen = 0;
            self.pending = true;
        }
    }

    /// The header of the next frame this end seals.
    fn next(&self) -> Result<Header, AuthError> {
        match self.side {
            Side::Pendant if self.pending => Ok(Header {
                session: 0,
                counter: self.challenge,
                challenge: self.challenge,
            }),
            Side::Pendant if self.session == 0 => Err(AuthError::NoSession),
            // The robot seals with session 0 and challenge 0 before its first handshake.
            Side::Pendant | Side::Robot => Ok(Header {
                session: self.session,
                counter: self.sent.checked_add(1).ok_or(AuthError::Exhausted)?,
                challenge: self.challenge,
            }),
        }
    }

    /// Records that the frame with header `h` was sealed.
    fn commit(&mut self, h: Header) {
        // A handshake frame is resent as it is, so it uses up no counter.
        if !(self.side == Side::Pendant && self.pending) {
            self.sent = h.counter;
        }
    }

    /// Appends the trailer to the message `buf[..len]` in place and returns the sealed
    /// payload's length, `len + TRAILER`. Every call uses a new counter, so a message sent
    /// again must be sealed again (a pendant's handshake frames, all alike, are the exception).
    /// `BufferTooSmall` if `buf` is shorter than that, `NoSession` on a pendant before
    /// [`Channel::begin`], `Exhausted` when the counter would wrap.
    pub fn seal(&mut self, buf: &mut [u8], len: usize) -> Result<usize, AuthError> {
        let (sealed, h) = self.seal_uncommitted(buf, len)?;
        self.commit(h);
        Ok(sealed)
    }

    /// [`Channel::seal`] without recording the counter as used, so that a caller can still
    /// fail afterwards and leave the channel unchanged.
    fn seal_uncommitted(&self, buf: &mut [u8], len: usize) -> Result<(usize, Header), AuthError> {
        let h = self.next()?;
        let sealed = len.checked_add(TRAILER).ok_or(AuthError::BufferTooSmall)?;
        let (message, rest) = buf
            .split_at_mut_checked(len)
            .ok_or(AuthError::BufferTooSmall)?;
        let trailer = rest
            .first_chunk_mut::<TRAILER>()
            .ok_or(AuthError::BufferTooSmall)?;
        *trailer = self.trailer(self.side, h, message);
        Ok((sealed, h))
    }

    /// The trailer of `message` sent by `from` with header `h`.
    fn trailer(&self, from: Side, h: Header, message: &[u8]) -> [u8; TRAILER] {
        let tag = self.mac(from, h, message).finalize().into_bytes();
        let mut trailer = [0u8; TRAILER];
        let fields = h
            .session
            .to_le_bytes()
            .into_iter()
            .chain(h.counter.to_le_bytes())
            .chain(tag.into_iter().take(TAG_LEN));
        for (t, b) in trailer.iter_mut().zip(fields) {
            *t = b;
        }
        trailer
    }

    /// The MAC of `message` sent by `from` with header `h`, not yet finalised.
    fn mac(&self, from: Side, h: Header, message: &[u8]) -> HmacSha256 {
        let mut mac = self.key.mac();
        mac.update(DOMAIN);
        mac.update(&[from.dir()]);
        mac.update(&h.session.to_le_bytes());
        mac.update(&h.counter.to_le_bytes());
        mac.update(&h.challenge.to_le_bytes());
        mac.update(message);
        mac
    }

    /// Whether `tag` is the tag of `message` sent by the other end with header `h`, compared
    /// in constant time.
    fn verify(&self, h: Header, message: &[u8], tag: &[u8; TAG_LEN]) -> Result<(), AuthError> {
        self.mac(self.side.other(), h, message)
            .verify_truncated_left(tag)
            .map_err(|_| AuthError::BadTag)
    }

    /// Checks and strips the trailer of a received payload (a decoded frame's payload).
    ///
    /// Robot: a frame with session 0 whose tag verifies with challenge = its counter is a
    /// pendant's handshake: it opens session [`Channel::sessions`] + 1 with both counters at 0
    /// and is returned with `handshake` set, unless it is the current session's own handshake
    /// again (same nonce: resent or duplicated), which is returned without `handshake` and
    /// changes nothing. Any other frame must be of the current session
    /// (`NoSession` before the first handshake, `WrongSession` otherwise), carry a valid tag
    /// (`BadTag`) and a counter above the last accepted one (`Replayed`).
    ///
    /// Pendant: before the robot's answer to [`Channel::begin`], only a frame of a session
    /// other than 0 whose tag verifies with the handshake's nonce is accepted; it sets the
    /// session (`handshake` is set). After that, frames must verify, be of that session and
    /// have increasing counters. Frames of session 0 are never accepted (`WrongSession`).
    ///
    /// A payload that fails any check changes nothing.
    pub fn open<'a>(&mut self, payload: &'a [u8]) -> Result<Opened<'a>, AuthError> {
        let (message, trailer) = payload
            .split_last_chunk::<TRAILER>()
            .ok_or(AuthError::Short)?;
        let &[s0, s1, s2, s3, c0, c1, c2, c3, ref tag @ ..] = trailer;
        let session = u32::from_le_bytes([s0, s1, s2, s3]);
        let counter = u32::from_le_bytes([c0, c1, c2, c3]);
        match self.side {
            Side::Robot => self.open_robot(session, counter, message, tag),
            Side::Pendant => self.open_pendant(session, counter, message, tag),
        }
    }

    fn open_robot<'a>(
        &mut self,
        session: u32,
        counter: u32,
        message: &'a [u8],
        tag: &[u8; TAG_LEN],
    ) -> Result<Opened<'a>, AuthError> {
        if session == 0 {
            let h = Header {
                session,
                counter,
                challenge: counter,
            };
            self.verify(h, message, tag)?;
            // The current session's own handshake again (the pendant resent its Hello, or
            // the link duplicated it): answer in the same session. Opening another would
            // leave the pendant in whichever session's answer reached it first.
            if self.session != 0 && counter == self.challenge {
                return Ok(Opened {
                    message,
                    handshake: false,
                });
            }
            let next = self.sessions.checked_add(1).ok_or(AuthError::Exhausted)?;
            self.sessions = next;
            self.session = next;
            self.challenge = counter;
            self.sent = 0;
            self.seen = 0;
            return Ok(Opened {
                message,
                handshake: true,
            });
        }
        // Only the current session's challenge is known, so other sessions' tags cannot be
        // checked: refuse those frames before looking at the tag.
        if self.session == 0 {
            return Err(AuthError::NoSession);
        }
        if session != self.session {
            return Err(AuthError::WrongSession);
        }
        self.accept(counter, message, tag)
    }

    fn open_pendant<'a>(
        &mut self,
        session: u32,
        counter: u32,
        message: &'a [u8],
        tag: &[u8; TAG_LEN],
    ) -> Result<Opened<'a>, AuthError> {
        if !self.pending && self.session == 0 {
            return Err(AuthError::NoSession);
        }
        if session == 0 {
            // The robot's frames outside any session are never for this pendant.
            return Err(AuthError::WrongSession);
        }
        if self.pending {
            let h = Header {
                session,
                counter,
                challenge: self.challenge,
            };
            self.verify(h, message, tag)?;
            self.session = session;
            self.sent = 0;
            self.seen = counter;
            self.pending = false;
            return Ok(Opened {
                message,
                handshake: true,
            });
        }
        if session != self.session {
            return Err(AuthError::WrongSession);
        }
        self.accept(counter, message, tag)
    }

    /// Accepts a frame of the current session if its tag verifies and its counter is new.
    fn accept<'a>(
        &mut self,
        counter: u32,
        message: &'a [u8],
        tag: &[u8; TAG_LEN],
    ) -> Result<Opened<'a>, AuthError> {
        let h = Header {
            session: self.session,
            counter,
            challenge: self.challenge,
        };
        self.verify(h, message, tag)?;
        if counter <= self.seen {
            return Err(AuthError::Replayed);
        }
        self.seen = counter;
        Ok(Opened {
            message,
            handshake: false,
        })
    }
}

/// Serialises `msg` into `buf` and seals it with `channel`; returns the sealed payload's
/// length. `buf` of [`MAX_SEALED_PAYLOAD`] bytes holds any message. `TooLarge` if the message
/// is longer than [`MAX_PAYLOAD`], otherwise the errors of [`Channel::seal`].
pub fn seal_message<T: Serialize>(
    msg: &T,
    channel: &mut Channel,
    buf: &mut [u8],
) -> Result<usize, AuthError> {
    let len = serialise(msg, buf)?;
    channel.seal(buf, len)
}

/// Serialises `msg`, seals it with `channel` and frames it into `out`, as
/// [`super::write_message`] does for unauthenticated frames; returns the frame's length (delimiter
/// included). `out` of [`MAX_SEALED_FRAME`] bytes holds any message. `TooLarge` if the message
/// is longer than [`MAX_PAYLOAD`], `BufferTooSmall` if the frame does not fit `out`, otherwise
/// the errors of [`Channel::seal`]. On any error the channel is unchanged.
pub fn write_sealed<T: Serialize>(
    msg: &T,
    channel: &mut Channel,
    out: &mut [u8],
) -> Result<usize, AuthError> {
    let mut payload = [0u8; MAX_SEALED_PAYLOAD];
    let len = serialise(msg, &mut payload)?;
    let (sealed, h) = channel.seal_uncommitted(&mut payload, len)?;
    let sealed = payload.get(..sealed).ok_or(AuthError::BufferTooSmall)?;
    let n = frame::write_frame(sealed, out).map_err(|_| AuthError::BufferTooSmall)?;
    channel.commit(h);
    Ok(n)
}

/// Writes the postcard bytes of `msg` at the start of `buf`, at most [`MAX_PAYLOAD`] of them,
/// and returns their length.
fn serialise<T: Serialize>(msg: &T, buf: &mut [u8]) -> Result<usize, AuthError> {
    let room = buf.len().min(MAX_PAYLOAD);
    match buf.get_mut(..room).map(|b| postcard::to_slice(msg, b)) {
        Some(Ok(used)) => Ok(used.len()),
        // Distinguish a message over the protocol's limit from a buffer below it.
        _ if room < MAX_PAYLOAD => Err(AuthError::BufferTooSmall),
        _ => Err(AuthError::TooLarge),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key() -> Key {
        Key::new(core::array::from_fn(|i| i as u8))
    }

    #[test]
    fn tag_matches_an_independent_hmac() {
        // Computed with Python's standard library, independently of this crate:
        //   python3 -c 'import hmac,hashlib,struct; k=bytes(range(32));
        //     d=b"tutelage-auth-v1"+b"P"+struct.pack("<III",7,9,0xdeadbeef)+b"\x03";
        //     print(hmac.new(k,d,hashlib.sha256).hexdigest()[:32])'
        let want: [u8; TAG_LEN] = [
            0x7b, 0xed, 0x44, 0xd2, 0xad, 0x84, 0xad, 0xa8, 0x0e, 0xe5, 0x15, 0x55, 0x7c, 0x7f,
            0xca, 0xfa,
        ];
        let ch = Channel::pendant(key());
        let h = Header {
            session: 7,
            counter: 9,
            challenge: 0xdead_beef,
        };
        let trailer = ch.trailer(Side::Pendant, h, &[3]);
        assert_eq!(&trailer[..8], &[7, 0, 0, 0, 9, 0, 0, 0]);
        assert_eq!(&trailer[8..], &want);
    }

    #[test]
    fn keys_parse_from_hex_in_either_case() {
        let lower = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        assert_eq!(Key::from_hex(lower).unwrap().0, key().0);
        let upper = lower.to_ascii_uppercase();
        assert_eq!(Key::from_hex(&upper).unwrap().0, key().0);
        let mixed = "fFeEdDcCbBaA99887766554433221100fFeEdDcCbBaA99887766554433221100";
        let k = Key::from_hex(mixed).unwrap();
        assert_eq!(&k.0[..6], &[0xff, 0xee, 0xdd, 0xcc, 0xbb, 0xaa]);
    }

    #[test]
    fn bad_hex_keys_say_what_is_wrong() {
        let good = "000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        assert_eq!(Key::from_hex("").map(|_| ()), Err(KeyError::Length(0)));
        assert_eq!(
            Key::from_hex(&good[1..]).map(|_| ()),
            Err(KeyError::Length(63))
        );
        let mut long = [b'0'; 65];
        long[64] = b'1';
        let long = core::str::from_utf8(&long).unwrap();
        assert_eq!(Key::from_hex(long).map(|_| ()), Err(KeyError::Length(65)));
        let mut bad = *b"000102030405060708090a0b0c0d0e0f101112131415161718191a1b1c1d1e1f";
        for (at, c) in [(0, b'g'), (5, b' '), (63, b'x'), (40, b'-')] {
            let mut b = bad;
            b[at] = c;
            let b = core::str::from_utf8(&b).unwrap();
            assert_eq!(Key::from_hex(b).map(|_| ()), Err(KeyError::NotHex), "{at}");
        }
        // A multi-byte character counts its bytes.
        bad[..2].copy_from_slice("é".as_bytes());
        let b = core::str::from_utf8(&bad).unwrap();
        assert_eq!(Key::from_hex(b).map(|_| ()), Err(KeyError::NotHex));
    }

    /// Writes `args` into `buf` (there is no allocator here) and returns the text.
    fn show<'b, const N: usize>(buf: &'b mut [u8; N], args: fmt::Arguments<'_>) -> &'b str {
        struct W<'a>(&'a mut [u8], usize);
        impl fmt::Write for W<'_> {
            fn write_str(&mut self, s: &str) -> fmt::Result {
                let end = self.1 + s.len();
                let dst = self.0.get_mut(self.1..end).ok_or(fmt::Error)?;
                dst.copy_from_slice(s.as_bytes());
                self.1 = end;
                Ok(())
            }
        }
        let mut w = W(buf, 0);
        fmt::write(&mut w, args).unwrap();
        let n = w.1;
        core::str::from_utf8(&buf[..n]).unwrap()
    }

    #[test]
    fn debug_shows_no_key_bytes() {
        let k = Key::new([0xab; KEY_LEN]);
        let mut buf = [0u8; 16];
        assert_eq!(show(&mut buf, format_args!("{k:?}")), "Key(..)");
        let ch = Channel::robot(k, 0);
        let mut buf = [0u8; 512];
        let text = show(&mut buf, format_args!("{ch:?}"));
        assert!(text.contains("key: Key(..)"), "{text}");
        assert!(!text.contains("171") && !text.contains("ab"), "{text}");
    }

    #[test]
    fn counters_do_not_wrap() {
        let mut robot = Channel::robot(key(), 0);
        robot.sent = u32::MAX - 1;
        let mut buf = [0u8; 64];
        assert_eq!(robot.seal(&mut buf, 1), Ok(1 + TRAILER));
        assert_eq!(&buf[5..9], &u32::MAX.to_le_bytes());
        assert_eq!(robot.seal(&mut buf, 1), Err(AuthError::Exhausted));
        assert_eq!(robot.sent, u32::MAX);

        // A pendant whose counter ran out must make a new handshake.
        let mut pendant = Channel::pendant(key());
        pendant.begin(5);
        let mut robot = Channel::robot(key(), 0);
        let n = pendant.seal(&mut buf, 1).unwrap();
        robot.open(&buf[..n]).unwrap();
        let n = robot.seal(&mut buf, 1).unwrap();
        pendant.open(&buf[..n]).unwrap();
        pendant.sent = u32::MAX - 1;
        let n = pendant.seal(&mut buf, 1).unwrap();
        assert!(robot.open(&buf[..n]).is_ok());
        assert_eq!(pendant.seal(&mut buf, 1), Err(AuthError::Exhausted));
        // Having accepted counter u32::MAX, the robot accepts nothing more in this session.
        pendant.sent = 0;
        let n = pendant.seal(&mut buf, 1).unwrap();
        assert_eq!(robot.open(&buf[..n]), Err(AuthError::Replayed));
        pendant.begin(6);
        let n = pendant.seal(&mut buf, 1).unwrap();
        assert!(robot.open(&buf[..n]).unwrap().handshake);
    }

    #[test]
    fn begin_does_nothing_on_a_robot() {
        let mut robot = Channel::robot(key(), 4);
        robot.begin(9);
        assert_eq!((robot.session, robot.challenge, robot.sessions), (0, 0, 4));
        assert!(!robot.pending);
        assert_eq!(robot.side(), Side::Robot);
    }
}
