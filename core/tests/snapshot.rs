//! Snapshots survive power cuts at every point of a save, and corruption is detected.

use embedded_storage::nor_flash::{
    ErrorType, NorFlash, NorFlashError, NorFlashErrorKind, ReadNorFlash,
};
use rand_core::Rng;
use tutelage_core::learn::Hyper;
use tutelage_core::session::Session;
use tutelage_core::snapshot::{self, Slots, SnapshotError};
use tutelage_core::wire::{FromRobot, ToRobot, VERSION, WireFeedback};
use tutelage_core::world::Grid;

type Robot = Session<64, 128>;

const WORD: usize = 4;
const ERASE: usize = 256;
const SLOT: u32 = 1024;

/// NOR flash in RAM that loses power after `budget` word operations (erasing or writing a
/// word each counts one); after that every operation fails and changes nothing.
struct FlakyFlash {
    mem: Vec<u8>,
    budget: usize,
}

#[derive(Debug)]
struct PowerLost;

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
fn slots_over(mem: Vec<u8>, budget: usize) -> Slots<FlakyFlash> {
    Slots::new(FlakyFlash { mem, budget }, SLOT).unwrap()
}

fn flash() -> FlakyFlash {
    FlakyFlash {
        mem: vec![0xFF; 2 * SLOT as usize],
        budget: usize::MAX,
    }
}

fn robot() -> Box<Robot> {
    let mut r = Box::new(Robot::new(Grid::builtin(1).unwrap(), Hyper::default(), 9));
    r.handle(&ToRobot::Hello { version: VERSION });
    r
}

/// Teaches `robot` one short episode of alternating instructions and scores.
fn teach(robot: &mut Robot, start: u16, steps: u32) {
    let mut replies = robot.handle(&ToRobot::StartEpisode { start });
    for i in 0..steps {
        let Some(&FromRobot::Proposal { seq, .. }) = replies.last() else {
            break;
        };
        let feedback = if i % 2 == 0 {
            WireFeedback::Instruction((i % 4) as u8)
        } else {
            WireFeedback::Score(1.0)
        };
        replies = robot.handle(&ToRobot::Feedback { seq, feedback });
    }
    // End the episode so that the robot may be saved between episodes.
    while let Some(&FromRobot::Proposal { seq, .. }) = replies.last() {
        replies = robot.handle(&ToRobot::Feedback {
            seq,
            feedback: WireFeedback::Nothing,
        });
    }
}

/// Everything a restore must bring back, comparable bit for bit.
fn fingerprint(robot: &Robot) -> (Vec<u32>, Vec<(u16, u8)>, u32, u32, u32) {
    let l = robot.learner();
    let mut rng = l.rng().clone();
    (
        l.weights().iter().map(|w| w.to_bits()).collect(),
        l.buffer()
            .iter()
            .map(|x| (x.state, x.action as u8))
            .collect(),
        robot.episodes(),
        robot.last_seq(),
        rng.next_u32(),
    )
}

#[test]
fn a_record_round_trips() {
    let mut a = robot();
    teach(&mut a, 40, 6);
    let mut buf = vec![0u8; snapshot::max_record_len(64, 128)];
    let n = snapshot::encode(&a, 7, &mut buf).unwrap();
    let mut b = robot();
    snapshot::decode_into(&mut b, &buf[..n]).unwrap();
    assert_eq!(fingerprint(&a), fingerprint(&b));
    // Both go on to learn the same.
    b.handle(&ToRobot::Hello { version: VERSION });
    teach(&mut a, 41, 4);
    teach(&mut b, 41, 4);
    assert_eq!(fingerprint(&a), fingerprint(&b));
    // Too small a buffer is an error, not a panic.
    assert_eq!(
        snapshot::encode(&a, 1, &mut buf[..20]),
        Err(SnapshotError::TooSmall)
    );
}

#[test]
fn every_power_cut_leaves_the_old_or_the_new_snapshot() {
    let mut robot = robot();
    let mut buf = vec![0u8; SLOT as usize];
    let mut slots = Slots::new(flash(), SLOT).unwrap();
    teach(&mut robot, 40, 4);
    slots.save(&robot, &mut buf).unwrap();
    teach(&mut robot, 30, 4);
    slots.save(&robot, &mut buf).unwrap();
    let old = fingerprint(&robot);
    teach(&mut robot, 20, 6);
    let new = fingerprint(&robot);
    assert_ne!(old, new);
    let image = slots.into_inner().mem;

    // Count the operations of one uninterrupted save.
    let mut probe = slots_over(image.clone(), usize::MAX);
    probe.save(&robot, &mut buf).unwrap();
    let total = usize::MAX - probe.into_inner().budget;
    assert!(total > SLOT as usize / WORD, "erase and write both counted");

    let (mut saw_old, mut saw_new) = (0, 0);
    for budget in 0..=total {
        let mut slots = slots_over(image.clone(), budget);
        let saved = slots.save(&robot, &mut buf);
        assert_eq!(saved.is_ok(), budget == total, "budget {budget}");
        // Power back: a fresh robot restores from what the flash holds.
        let mut flash = slots.into_inner();
        flash.budget = usize::MAX;
        let mut slots = Slots::new(flash, SLOT).unwrap();
        let mut restored = self::robot();
        slots.restore(&mut restored, &mut buf).unwrap();
        let got = fingerprint(&restored);
        if got == old {
            saw_old += 1;
        } else if got == new {
            saw_new += 1;
        } else {
            panic!("budget {budget}: restored neither snapshot");
        }
    }
    assert!(saw_old > 0 && saw_new > 0, "{saw_old} old, {saw_new} new");
}

#[test]
fn bit_flips_are_detected() {
    let mut robot = robot();
    let mut buf = vec![0u8; SLOT as usize];
    let mut slots = Slots::new(flash(), SLOT).unwrap();
    teach(&mut robot, 40, 4);
    let g1 = slots.save(&robot, &mut buf).unwrap();
    let old = fingerprint(&robot);
    teach(&mut robot, 30, 4);
    let g2 = slots.save(&robot, &mut buf).unwrap();
    assert_eq!(g2, g1 + 1);
    let len = snapshot::encode(&robot, g2, &mut buf).unwrap();
    let image = slots.into_inner().mem;
    // The newest record is in slot B (the second save).
    for bit in 0..len * 8 {
        let mut mem = image.clone();
        mem[SLOT as usize + bit / 8] ^= 1 << (bit % 8);
        let mut slots = slots_over(mem, usize::MAX);
        let mut restored = self::robot();
        assert_eq!(slots.restore(&mut restored, &mut buf), Ok(g1), "bit {bit}");
        assert_eq!(fingerprint(&restored), old, "bit {bit}");
    }
    // Both slots corrupt: no snapshot, and the robot is untouched.
    let mut mem = image.clone();
    mem[20] ^= 1;
    mem[SLOT as usize + 20] ^= 1;
    let mut slots = slots_over(mem, usize::MAX);
    let mut fresh = self::robot();
    let before = fingerprint(&fresh);
    assert_eq!(
        slots.restore(&mut fresh, &mut buf),
        Err(SnapshotError::NoSnapshot)
    );
    assert_eq!(fingerprint(&fresh), before);
}

#[test]
fn autosave_saves_between_episodes_only_and_restores_the_last_save() {
    let mut robot = robot();
    let mut buf = vec![0u8; SLOT as usize];
    let slots = Slots::new(flash(), SLOT).unwrap();
    let (mut keeper, restored) = snapshot::Autosave::restore(slots, &mut *robot, &mut buf);
    assert_eq!(restored, Err(SnapshotError::NoSnapshot));
    assert_eq!(keeper.after(&*robot, &mut buf), Ok(None), "nothing changed");

    teach(&mut robot, 40, 6);
    assert_eq!(keeper.after(&*robot, &mut buf), Ok(Some(1)));
    assert_eq!(keeper.after(&*robot, &mut buf), Ok(None), "saved already");
    let saved = fingerprint(&robot);

    // Mid-episode changes are not saved.
    let replies = robot.handle(&ToRobot::StartEpisode { start: 41 });
    let Some(&FromRobot::Proposal { seq, .. }) = replies.last() else {
        panic!("{replies:?}")
    };
    robot.handle(&ToRobot::Feedback {
        seq,
        feedback: WireFeedback::Instruction(2),
    });
    assert!(robot.in_episode());
    assert_eq!(keeper.after(&*robot, &mut buf), Ok(None));
    assert_ne!(fingerprint(&robot), saved);

    // A power cut now: the new robot comes back as it was after the last episode.
    let mut again = Box::new(Robot::new(Grid::builtin(1).unwrap(), Hyper::default(), 0));
    let (_, restored) = snapshot::Autosave::restore(keeper.into_slots(), &mut *again, &mut buf);
    assert_eq!(restored, Ok(1));
    assert_eq!(fingerprint(&again), saved);
}
