// Reading tests/independent/model_golden.txt, the golden values one `[title]` section each:
// shared by core/tests/golden.rs and tests/tests/model_golden.rs (each `#[path]`s it in), so
// that the values and the way they are read are written down once.

/// The golden values file.
pub const GOLDEN: &str = include_str!("model_golden.txt");

/// The lines of the golden file's section `[title]`.
pub fn golden(title: &str) -> Vec<&'static str> {
    let head = format!("[{title}]");
    let mut lines = GOLDEN.lines().skip_while(|l| *l != head);
    assert!(
        lines.next().is_some(),
        "model_golden.txt has no section {head}"
    );
    lines.take_while(|l| !l.starts_with('[')).collect()
}

/// `k / n` from the section line `LABEL k/n`, computed as the metrics compute it.
pub fn fraction(lines: &[&str], label: &str) -> f32 {
    let line = lines
        .iter()
        .find_map(|l| l.strip_prefix(label))
        .unwrap_or_else(|| panic!("no line {label:?} in {lines:?}"));
    let (k, n) = line.trim().split_once('/').expect("k/n");
    k.parse::<u32>().unwrap() as f32 / n.parse::<u32>().unwrap() as f32
}
