//! Snapshots survive power cuts at every point of a save, and corruption is detected.

use rand_core::Rng;
use tutelage_core::wire::{FromRobot, ToRobot, VERSION, WireFeedback};
use tutelage_core::{
    Autosave, Colour, Damaged, Grid, Hyper, Restored, Session, SlotHolds, Slots, SnapshotError,
};

type TestSession = Session<64, 128>;

mod flash;

use flash::{SLOT, WORD, flash, slots_over};

fn robot() -> Box<TestSession> {
    let mut r = Box::new(TestSession::new(
        Grid::builtin(1).unwrap(),
        Hyper::default(),
        9,
    ));
    r.handle(&ToRobot::Hello { version: VERSION });
    r
}

/// Teaches `robot` one short episode of alternating instructions and scores.
fn teach(robot: &mut TestSession, start: u16, steps: u32) {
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
        replies = robot.handle(&ToRobot::Feedback {
            seq,
            feedback,
            teacher: 0,
        });
    }
    // End the episode so that the robot may be saved between episodes.
    while let Some(&FromRobot::Proposal { seq, .. }) = replies.last() {
        replies = robot.handle(&ToRobot::Feedback {
            seq,
            feedback: WireFeedback::Nothing,
            teacher: 0,
        });
    }
}

/// Everything a restore must bring back, comparable bit for bit.
fn fingerprint(robot: &TestSession) -> (Vec<u32>, Vec<(u16, u8)>, u32, u32, u32) {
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

/// The length of the record at the start of `slot`, from its header (the record's layout is in
/// the snapshot module's docs: magic, generation, body length L, body, CRC).
fn record_len(slot: &[u8]) -> usize {
    assert_eq!(&slot[..4], b"TUTL", "a record starts the slot");
    12 + u32::from_le_bytes(slot[8..12].try_into().unwrap()) as usize + 4
}

#[test]
fn a_record_round_trips() {
    let mut a = robot();
    teach(&mut a, 40, 6);
    let mut buf = vec![0u8; SLOT as usize];
    let mut slots = Slots::new(flash(), SLOT).unwrap();
    assert_eq!(slots.save(&a, &mut buf), Ok(1));
    let mut b = robot();
    assert_eq!(
        slots.restore(&mut b, &mut buf),
        Ok(Restored::Snapshot { generation: 1 })
    );
    assert_eq!(fingerprint(&a), fingerprint(&b));
    // Both go on to learn the same.
    b.handle(&ToRobot::Hello { version: VERSION });
    teach(&mut a, 41, 4);
    teach(&mut b, 41, 4);
    assert_eq!(fingerprint(&a), fingerprint(&b));
    // Too small a buffer is an error, not a panic.
    assert_eq!(slots.save(&a, &mut buf[..20]), Err(SnapshotError::TooSmall));
    // A record for a larger grid than the session holds is refused.
    let one_cell = Grid::<49>::new(1, 1, &[Colour::Green]).unwrap();
    let mut smaller = Box::new(Session::<49, 128>::new(one_cell, Hyper::default(), 9));
    assert_eq!(
        slots.restore(&mut smaller, &mut buf),
        Err(SnapshotError::Incompatible)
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
    let image = slots.into_inner().mem;
    // The newest record is in slot B (the second save).
    let len = record_len(&image[SLOT as usize..]);
    assert!(len > 100 && len <= SLOT as usize, "{len}");
    for bit in 0..len * 8 {
        let mut mem = image.clone();
        mem[SLOT as usize + bit / 8] ^= 1 << (bit % 8);
        let mut slots = slots_over(mem, usize::MAX);
        let mut restored = self::robot();
        assert_eq!(
            slots.restore(&mut restored, &mut buf),
            Ok(Restored::Snapshot { generation: g1 }),
            "bit {bit}"
        );
        assert_eq!(fingerprint(&restored), old, "bit {bit}");
    }
    // Both slots corrupt: nothing to restore, and the flash is not erased, so it is refused
    // (not taken for a new robot), the robot and the flash untouched.
    let mut mem = image.clone();
    mem[20] ^= 1;
    mem[SLOT as usize + 20] ^= 1;
    let mut slots = slots_over(mem.clone(), usize::MAX);
    let mut fresh = self::robot();
    let before = fingerprint(&fresh);
    assert_eq!(
        slots.restore(&mut fresh, &mut buf),
        Err(SnapshotError::NotErased)
    );
    assert_eq!(fingerprint(&fresh), before);
    assert_eq!(slots.into_inner().mem, mem);
}

/// `survey` tells what each slot holds: after a restore that fell back to the older record,
/// that the other slot is damaged, and what its header (and, while it parses, its fixed part)
/// says it held: what the fall-back lost.
#[test]
fn a_survey_tells_a_damaged_newest_slot_and_what_it_claimed() {
    let mut robot = robot();
    let mut buf = vec![0u8; SLOT as usize];
    let mut slots = Slots::new(flash(), SLOT).unwrap();
    assert_eq!(
        slots.survey(&mut buf),
        Ok([SlotHolds::Erased, SlotHolds::Erased])
    );
    teach(&mut robot, 40, 4);
    let g1 = slots.save(&robot, &mut buf).unwrap();
    assert_eq!(
        slots.survey(&mut buf),
        Ok([SlotHolds::Record { generation: g1 }, SlotHolds::Erased])
    );
    teach(&mut robot, 30, 4);
    let g2 = slots.save(&robot, &mut buf).unwrap();
    let (episodes, buffered) = (robot.episodes(), robot.learner().buffer().len() as u32);
    let image = slots.into_inner().mem;
    // The newest record (slot B) loses a byte near its end: its CRC fails, its header and
    // fixed part still read.
    let len = record_len(&image[SLOT as usize..]);
    let mut mem = image.clone();
    mem[SLOT as usize + len - 6] ^= 0x40;
    let mut slots = slots_over(mem.clone(), usize::MAX);
    let claimed = Damaged {
        generation: Some(g2),
        episodes: Some(episodes),
        buffered: Some(buffered),
    };
    assert_eq!(
        slots.survey(&mut buf),
        Ok([
            SlotHolds::Record { generation: g1 },
            SlotHolds::Damaged(claimed)
        ])
    );
    let mut restored = self::robot();
    assert_eq!(
        slots.restore(&mut restored, &mut buf),
        Ok(Restored::Snapshot { generation: g1 })
    );
    assert!(restored.episodes() < episodes);
    // A slot whose magic is gone says nothing of itself, but is not erased.
    mem[SLOT as usize] ^= 1;
    let mut slots = slots_over(mem.clone(), usize::MAX);
    assert_eq!(
        slots.survey(&mut buf),
        Ok([
            SlotHolds::Record { generation: g1 },
            SlotHolds::Damaged(Damaged::default())
        ])
    );
    // A survey changes nothing.
    assert_eq!(slots.into_inner().mem, mem);
}

#[test]
fn only_an_erased_flash_is_a_new_robot() {
    let mut buf = vec![0u8; SLOT as usize];
    let mut fresh = robot();
    let before = fingerprint(&fresh);
    let mut blank = Slots::new(flash(), SLOT).unwrap();
    assert_eq!(blank.restore(&mut fresh, &mut buf), Ok(Restored::Blank));
    assert_eq!(fingerprint(&fresh), before);

    // One record, then cut short (a file truncated mid-record, a half-written image): no
    // valid record, not erased.
    let mut taught = robot();
    teach(&mut taught, 40, 4);
    let mut slots = Slots::new(flash(), SLOT).unwrap();
    slots.save(&taught, &mut buf).unwrap();
    let mut mem = slots.into_inner().mem;
    for b in &mut mem[40..SLOT as usize] {
        *b = 0xFF;
    }
    let keep = mem.clone();
    // A scratch buffer smaller than a slot still sees every byte of both slots.
    let mut small = vec![0u8; 100];
    let mut slots = slots_over(mem, usize::MAX);
    assert_eq!(
        slots.restore(&mut fresh, &mut buf),
        Err(SnapshotError::NotErased)
    );
    assert_eq!(
        Slots::new(slots_over(keep.clone(), 0).into_inner(), SLOT)
            .unwrap()
            .restore(&mut fresh, &mut small),
        Err(SnapshotError::NotErased)
    );
    // A robot that keeps snapshots refuses such a flash, and writes nothing to it.
    let opened = Autosave::open(slots_over(keep.clone(), 0), &mut buf, &mut *fresh);
    assert_eq!(opened.err(), Some(SnapshotError::NotErased));
    assert_eq!(fingerprint(&fresh), before);
    // Erasing is the explicit way to start over.
    let mut slots = slots_over(keep, usize::MAX);
    slots.erase().unwrap();
    assert_eq!(slots.restore(&mut fresh, &mut buf), Ok(Restored::Blank));
}

/// A record written by the release before the snapshot format got its own record type (same
/// format 2): a robot's flash from then restores exactly. The expected values are those that
/// release's session held when it wrote the record (`teach` 40/6 then 41/5 on a `robot()`).
#[test]
fn a_format_2_record_of_an_earlier_release_restores() {
    let record = include_bytes!("fixtures/snapshot-format-2.bin");
    let mut buf = vec![0u8; SLOT as usize];
    // The record in slot A of an otherwise erased flash, as that release saved it.
    let mut mem = flash().mem;
    mem[..record.len()].copy_from_slice(record);
    let mut slots = slots_over(mem, usize::MAX);
    let mut b = robot();
    assert_eq!(
        slots.restore(&mut b, &mut buf),
        Ok(Restored::Snapshot { generation: 7 })
    );
    assert_eq!(
        fingerprint(&b),
        (
            vec![1016843942, 1036027536, 942048070, 3186069739, 914824706],
            vec![(40, 0), (20, 2), (20, 0), (41, 0), (40, 2), (40, 0)],
            2,
            200,
            183454448
        )
    );
    let s = b.settings();
    assert_eq!((s.buffer_limit(), s.max_steps()), (128, 100));
    assert_eq!(*s.hyper(), Hyper::PAPER);
    // The code writes it back as format 3 (into slot B, generation 8): the format, then one
    // byte more (no fits), the rest byte for byte; and that record restores to the same robot.
    assert_eq!(slots.save(&b, &mut buf), Ok(8));
    let image = slots.into_inner().mem;
    let buf = &image[SLOT as usize..];
    let n = record_len(buf);
    assert_eq!(n, record.len() + 1);
    assert_eq!(buf[4..8], 8u32.to_le_bytes(), "the generation");
    assert_eq!(
        (record[12], buf[12]),
        (2, 3),
        "the format, a one-byte varint"
    );
    let at = (13..n).find(|&i| buf[i] != record[i]).unwrap();
    assert_eq!(buf[at], 0, "the fits' count");
    assert_eq!(&buf[at + 1..n - 4], &record[at..record.len() - 4]);
    let mut c = robot();
    assert_eq!(
        slots_over(image.clone(), usize::MAX).restore(&mut c, &mut vec![0u8; SLOT as usize]),
        Ok(Restored::Snapshot { generation: 8 })
    );
    assert_eq!(fingerprint(&c), fingerprint(&b));
}

#[test]
fn autosave_saves_between_episodes_only_and_restores_the_last_save() {
    let mut robot = robot();
    let mut buf = vec![0u8; SLOT as usize];
    let slots = Slots::new(flash(), SLOT).unwrap();
    let (mut keeper, restored) = Autosave::open(slots, &mut buf, &mut *robot).unwrap();
    assert_eq!(restored, Restored::Blank);
    assert_eq!(keeper.after(&*robot), Ok(None), "nothing changed");

    teach(&mut robot, 40, 6);
    assert_eq!(keeper.after(&*robot), Ok(Some(1)));
    assert_eq!(keeper.after(&*robot), Ok(None), "saved already");
    let saved = fingerprint(&robot);

    // Mid-episode changes are not saved.
    let replies = robot.handle(&ToRobot::StartEpisode { start: 41 });
    let Some(&FromRobot::Proposal { seq, .. }) = replies.last() else {
        panic!("{replies:?}")
    };
    robot.handle(&ToRobot::Feedback {
        seq,
        feedback: WireFeedback::Instruction(2),
        teacher: 0,
    });
    assert!(robot.in_episode());
    assert_eq!(keeper.after(&*robot), Ok(None));
    assert_ne!(fingerprint(&robot), saved);

    // A power cut now: the new robot comes back as it was after the last episode.
    let mut again = Box::new(TestSession::new(
        Grid::builtin(1).unwrap(),
        Hyper::default(),
        0,
    ));
    let slots = keeper.into_slots();
    let mut buf = vec![0u8; SLOT as usize];
    let (_, restored) = Autosave::open(slots, &mut buf, &mut *again).unwrap();
    assert_eq!(restored, Restored::Snapshot { generation: 1 });
    assert_eq!(fingerprint(&again), saved);
}
