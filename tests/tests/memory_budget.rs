//! memory-budget.md states the sizes of the core's types; this test keeps it true. (The
//! firmware's sections, stack and instruction counts are checked by tests/firmware.rs.)

use std::collections::BTreeMap;
use std::mem::size_of;
use tutelage_core::wire::{Decoder, MAX_BODY};
use tutelage_core::{InstructionBuffer, Learner, Planner, Session, StreamRng};

/// The `key = value` lines of memory-budget.md's ```text blocks.
pub fn measured() -> BTreeMap<String, u64> {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../memory-budget.md"))
        .expect("memory-budget.md");
    let mut out = BTreeMap::new();
    let mut in_block = false;
    for line in doc.lines() {
        if line.starts_with("```") {
            in_block = line.trim() == "```text";
            continue;
        }
        if let (true, Some((k, v))) = (in_block, line.split_once('=')) {
            let v = v.trim().replace(['_', ','], "");
            if let Ok(n) = v.parse() {
                out.insert(k.trim().to_owned(), n);
            }
        }
    }
    out
}

#[test]
fn sizes_in_the_budget_are_the_real_ones() {
    let doc = measured();
    let actual: [(&str, usize); 9] = [
        ("size.planner_f32_50", size_of::<Planner<f32, 50>>()),
        ("size.planner_f32_64", size_of::<Planner<f32, 64>>()),
        ("size.buffer_1024", size_of::<InstructionBuffer<1024>>()),
        (
            "size.learner_50_1024",
            size_of::<Learner<50, 1024, StreamRng>>(),
        ),
        (
            "size.learner_64_1024",
            size_of::<Learner<64, 1024, StreamRng>>(),
        ),
        ("size.session_50_1024", size_of::<Session<50, 1024>>()),
        ("size.session_64_1024", size_of::<Session<64, 1024>>()),
        ("size.session_50_256", size_of::<Session<50, 256>>()),
        ("size.decoder", size_of::<Decoder<MAX_BODY>>()),
    ];
    let mut wrong = Vec::new();
    for (key, size) in actual {
        if doc.get(key) != Some(&(size as u64)) {
            wrong.push(format!(
                "{key} = {size}   (memory-budget.md: {:?})",
                doc.get(key)
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "update memory-budget.md:\n{}",
        wrong.join("\n")
    );
}
