//! `host-sim study`: the study file's checks.

use std::path::Path;

#[test]
fn the_example_study_file_reads() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/examples/study.toml");
    let study = host_sim::study::config::Study::load(&path).unwrap();
    assert_eq!(study.conditions.len(), 2);
    let follows = study.condition("follows").unwrap();
    assert!(follows.run_options(0).follow_instructions);
    assert!(
        !study
            .condition("announced")
            .unwrap()
            .run_options(0)
            .follow_instructions
    );
    // The seed rule: participant k has the condition's seed plus k.
    assert_eq!(follows.run_options(3).seed, 103);
    assert_eq!(study.questionnaire.episode.len(), 1);
    assert_eq!(study.questionnaire.end.len(), 2);
}
