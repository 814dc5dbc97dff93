//! The placement domain, which the node, the generator, training and evaluation share:
//! the furniture kinds and their names, the objects to carry, what the two sentences
//! mean, the classes A1-A4 with the ranking by p(A1)+p(A2), the placement rule with
//! its thresholds, and the facts of a sample the language heads and probes predict.
//! It depends on nothing else of the crate but the tokenizer, so a change to the
//! renderer cannot move the deployed node's inputs.

pub mod class;
pub mod facts;
pub mod furniture;
pub mod language;
pub mod objects;
pub mod rule;

/// The text's tokens joined by single spaces, with a space at each end, so that a
/// name is found as `" {name} "` and never inside another word.
fn padded_words(text: &str) -> String {
    let t: Vec<String> = crate::text::vocab::tokens(text);
    format!(" {} ", t.join(" "))
}
