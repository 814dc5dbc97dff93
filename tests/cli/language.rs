//! The instruction grammar against real human pick-and-place commands (ALFRED goal
//! annotations in ../shared/data/instructions, present on developers' machines and CI).

use std::path::PathBuf;

use mmcgan::dataset::language::{coverage, read_alfred_goals};

#[test]
fn grammar_covers_how_people_phrase_placing_commands() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data/instructions/alfred/alfred_goals.tsv");
    // The data is part of the test's contract (CI has it beside the clone): a missing
    // file is a failure that names it, never a silent pass.
    let tsv = std::fs::read_to_string(&path).unwrap_or_else(|e| {
        panic!(
            "{} cannot be read ({e}): this test needs ../shared/data beside the repository",
            path.display()
        )
    });
    let real = read_alfred_goals(&tsv);
    assert!(real.len() > 5000, "{} goals", real.len());
    let c = coverage(&real);
    println!("{c:?}");
    // Leading verbs: nearly all real commands open with a verb the grammar uses.
    assert!(c.leading_verb > 0.9, "leading verbs {}", c.leading_verb);
    // Furniture words: our synonyms find the real target in most goals (the rest name
    // other things, or the source as well as the target).
    assert!(c.furniture_found > 0.8, "furniture {}", c.furniture_found);
    assert!(c.word_coverage > 0.6, "words {}", c.word_coverage);
}
