//! The instruction and context grammar (the paper's subsection on instructions and
//! contexts): instructions that name a target piece of furniture (I_Y) or none (I_N),
//! and context sentences about the carried object.
//!
//! The phrasings were written here after studying how people phrase household
//! carry-and-place commands (the ALFRED goal annotations and the RoboCup@Home GPSR
//! grammars in ../shared/data/instructions/): imperative verbs with and without
//! particles ("put away", "put ... down"), polite and question forms, lower-case and
//! unpunctuated typing, a room before the furniture, fronted locatives, "that goes on
//! the ..." statements, and synonyms for both objects and furniture. No sentence from
//! those sources is reproduced; the same grammar also feeds the paragraph-vector
//! corpus.

use crate::domain::furniture::{FurnitureKind, find_furniture};
use crate::domain::language::{ContextType, InstructionType, LanguageSpec};
use crate::domain::objects::CARRIED;
use crate::rng::Rng;

const POLITE: &[(&str, bool)] = &[
    ("", false),
    ("", false),
    ("", false),
    ("please ", false),
    ("please ", false),
    ("could you ", true),
    ("can you ", true),
    ("would you ", true),
    ("would you please ", true),
    ("could you please ", true),
    ("robot, ", false),
    ("hey robot, ", false),
    ("i'd like you to ", false),
    ("i want you to ", false),
    ("kindly ", false),
    ("go ahead and ", false),
    ("hsr, ", false),
];

const PUT: &[&str] = &[
    "put", "place", "set", "leave", "lay", "drop", "stick", "rest",
];
const MOVE: &[&str] = &[
    "move", "bring", "take", "carry", "transfer", "deliver", "relocate",
];
const PUT_DOWN: &[&str] = &[
    "put it down",
    "set it down",
    "place it",
    "leave it",
    "drop it off",
    "put it",
];
const PUT_AWAY_FRONT: &[&str] = &[
    "put away",
    "tidy up",
    "clean up",
    "store",
    "stow",
    "clear away",
    "find a place for",
    "find a spot for",
    "find somewhere for",
    "deal with",
    "pack away",
];
const SOMEWHERE: &[&str] = &[
    "somewhere",
    "somewhere suitable",
    "somewhere safe",
    "where it belongs",
    "wherever it fits",
    "in a good spot",
    "in a free spot",
    "somewhere with room",
];
const ROOMS: &[&str] = &[
    "kitchen",
    "living room",
    "dining room",
    "bedroom",
    "office",
    "study",
    "hallway",
    "lab",
    "meeting room",
    "corridor",
];

fn pick(rng: &mut Rng, words: &[&'static str]) -> &'static str {
    words[rng.below(words.len())]
}

/// A preposition that fits the furniture ("on" a table, "in" a drawer).
fn prep(kind: FurnitureKind, name: &str, rng: &mut Rng) -> &'static str {
    match kind {
        FurnitureKind::Drawer => pick(rng, &["in", "in", "into", "inside", "inside of"]),
        FurnitureKind::Shelf if name == "bookcase" || name == "cupboard shelf" => {
            pick(rng, &["in", "on", "into"])
        }
        _ => pick(rng, &["on", "on", "on", "onto", "on top of", "over on"]),
    }
}

/// Locative preposition for a context sentence (static position, no motion).
fn at_prep(kind: FurnitureKind) -> &'static str {
    match kind {
        FurnitureKind::Drawer => "in",
        _ => "on",
    }
}

fn object_name(spec: &LanguageSpec, rng: &mut Rng) -> &'static str {
    pick(rng, CARRIED[spec.object].names)
}

/// Capitalises, sometimes leaves it lower case and unpunctuated as people type.
fn finish(mut s: String, question: bool, rng: &mut Rng) -> String {
    if rng.chance(0.15) && s.starts_with(|c: char| c.is_ascii_lowercase()) {
        // typed all lower case, often without a full stop
        if rng.chance(0.5) {
            s.push(if question { '?' } else { '.' });
        }
        return s;
    }
    let mut c = s.chars();
    let first = c.next().map(|f| f.to_ascii_uppercase()).unwrap_or(' ');
    let mut out: String = std::iter::once(first).chain(c).collect();
    out = out
        .replace(" i'd ", " I'd ")
        .replace(" i want ", " I want ");
    if out.starts_with("Hsr,") {
        out = out.replacen("Hsr,", "HSR,", 1);
    }
    out.push(if question {
        '?'
    } else if rng.chance(0.1) {
        '!'
    } else {
        '.'
    });
    out
}

/// Renders an instruction for the spec. Every call may phrase it differently.
pub fn instruction(spec: &LanguageSpec, rng: &mut Rng) -> String {
    let (polite, question) = *rng.pick(POLITE);
    let obj = object_name(spec, rng);
    let the = if rng.chance(0.12) {
        article(obj)
    } else {
        "the"
    };
    let room = *rng.pick(ROOMS);
    let tail_please = !polite.contains("please") && rng.chance(0.12);
    let mut s = match (spec.instruction, spec.instruction_furniture) {
        (InstructionType::Named, Some(kind)) => {
            let f = *rng.pick(kind.names());
            let p = prep(kind, f, rng);
            let fthe = if rng.chance(0.1) { article(f) } else { "the" };
            match rng.below(11) {
                0 | 1 => format!("{polite}{} {the} {obj} {p} {fthe} {f}", rng.pick(PUT)),
                2 if question || rng.chance(0.85) => {
                    format!("{polite}{} {the} {obj} to {fthe} {f}", rng.pick(MOVE))
                }
                // The goal-statement style people also write ("To put the ... in ...").
                2 => format!("to {} {the} {obj} {p} {fthe} {f}", rng.pick(PUT)),
                3 => format!(
                    "{polite}{} {the} {obj} to the {room} and {} {p} {fthe} {f}",
                    rng.pick(MOVE),
                    rng.pick(PUT_DOWN)
                ),
                4 if !question => format!("{p} {fthe} {f}, {polite}{} {the} {obj}", rng.pick(PUT)),
                5 if rng.chance(0.5) => format!(
                    "{polite}{} {the} {obj} {p} {fthe} {f} in the {room}",
                    rng.pick(PUT)
                ),
                5 => format!(
                    "{polite}{} {the} {obj} from the {room} to {fthe} {f}",
                    rng.pick(MOVE)
                ),
                6 => format!(
                    "{polite}{} {the} {obj} over to {fthe} {f} and {}",
                    rng.pick(MOVE),
                    rng.pick(&[
                        "leave it there",
                        "put it down there",
                        "set it there",
                        "drop it there"
                    ])
                ),
                7 if !question => format!(
                    "{}the {obj} {} {p} {fthe} {f}",
                    if rng.chance(0.5) { "" } else { "i think " },
                    rng.pick(&["goes", "belongs", "should go", "needs to go"])
                ),
                8 => format!("{polite}{} {the} {obj} back {p} {fthe} {f}", rng.pick(PUT)),
                9 => format!(
                    "{polite}{} the {obj} and {} it {p} {fthe} {f}",
                    rng.pick(&["pick up", "grab", "take", "get"]),
                    rng.pick(PUT)
                ),
                _ => format!(
                    "{polite}{} {p} {fthe} {f}",
                    rng.pick(&["put it", "place it", "leave it", "set it down", "drop it"])
                )
                .replace(" it ", &format!(" the {obj} ")),
            }
        }
        _ => match rng.below(9) {
            0..=2 => format!("{polite}{} {the} {obj}", rng.pick(PUT_AWAY_FRONT)),
            3 => format!("{polite}put {the} {obj} away"),
            4 => format!(
                "{polite}{} {the} {obj} to the {room} and {}",
                rng.pick(MOVE),
                rng.pick(PUT_DOWN)
            ),
            5 => format!(
                "{polite}{} {the} {obj} {}",
                rng.pick(PUT),
                rng.pick(SOMEWHERE)
            ),
            6 => format!(
                "{polite}{} {the} {obj} down",
                rng.pick(&["put", "set", "lay"])
            ),
            7 if !question => format!(
                "{} {the} {obj}, {}",
                rng.pick(&[
                    "i'm done with",
                    "i don't need",
                    "we are finished with",
                    "no more need for"
                ]),
                rng.pick(&[
                    "put it away",
                    "store it somewhere",
                    "find a place for it",
                    "tidy it up"
                ])
            ),
            _ => format!(
                "{polite}{} the {obj} and put it away",
                rng.pick(&["pick up", "grab", "take", "get"])
            ),
        },
    };
    if tail_please && !question {
        s.push_str(", please");
    }
    finish(s, question, rng)
}

fn article(noun: &str) -> &'static str {
    if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    }
}

/// Renders a context sentence for the spec.
pub fn context(spec: &LanguageSpec, rng: &mut Rng) -> String {
    let obj = object_name(spec, rng);
    let s = match (spec.context, spec.context_furniture) {
        (ContextType::OnFurniture, Some(kind)) => {
            let f = *rng.pick(kind.names());
            let at = at_prep(kind);
            match rng.below(8) {
                0 | 1 => format!("the {obj} is already {at} the {f}"),
                2 => format!("the {obj} can be found {at} the {f}"),
                3 => format!("the {obj} is sitting {at} the {f}"),
                4 => format!("the {obj} was left {at} the {f}"),
                5 => format!("there is {} {obj} {at} the {f}", article(obj)),
                6 => format!("the {obj} is {at} the {f} right now"),
                _ => format!("somebody put the {obj} {at} the {f}"),
            }
        }
        (ContextType::Elsewhere, _) => {
            let room = *rng.pick(ROOMS);
            match rng.below(5) {
                0 => format!("the {obj} is on the floor"),
                1 => format!("the {obj} is somewhere in the {room}"),
                2 => format!("the {obj} was left in the {room}"),
                3 => format!("a person is holding the {obj}"),
                _ => format!("the {obj} is next to the door"),
            }
        }
        _ => match rng.below(8) {
            0 | 1 => format!("the robot is holding the {obj}"),
            2 => format!("the {obj} is held by the robot"),
            3 => format!("the robot has the {obj} in its hand"),
            4 => format!("the {obj} is in the robot's gripper"),
            5 => format!("the robot carries the {obj}"),
            6 => format!("the robot already picked up the {obj}"),
            _ => format!("you are holding the {obj}"),
        },
    };
    let mut c = s.chars();
    let first = c.next().map(|f| f.to_ascii_uppercase()).unwrap_or(' ');
    let mut out: String = std::iter::once(first).chain(c).collect();
    out.push('.');
    out
}

/// Draws a random spec over all objects and furniture kinds (for the text corpus).
pub fn random_spec(rng: &mut Rng) -> LanguageSpec {
    let named = rng.chance(0.5);
    let on = rng.chance(0.35);
    let elsewhere = !on && rng.chance(0.15);
    LanguageSpec {
        object: rng.below(CARRIED.len()),
        instruction: if named {
            InstructionType::Named
        } else {
            InstructionType::Unnamed
        },
        instruction_furniture: named.then(|| *rng.pick(&FurnitureKind::ALL)),
        context: if on {
            ContextType::OnFurniture
        } else if elsewhere {
            ContextType::Elsewhere
        } else {
            ContextType::Holding
        },
        context_furniture: on.then(|| *rng.pick(&FurnitureKind::ALL)),
    }
}

/// Writes `n` sentences (instructions and contexts alternating) from the grammar, one
/// per line: the corpus for training the paragraph vectors.
pub fn write_corpus(out: &mut impl std::io::Write, n: usize, seed: u64) -> std::io::Result<()> {
    let mut rng = Rng::for_stream(seed, &[0xC0C0]);
    for i in 0..n {
        let spec = random_spec(&mut rng);
        let line = if i % 2 == 0 {
            instruction(&spec, &mut rng)
        } else {
            context(&spec, &mut rng)
        };
        writeln!(out, "{line}")?;
    }
    Ok(())
}

/// How well the grammar covers real human phrasings (`mmcgan dataset language-stats`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Coverage {
    pub sentences: usize,
    /// Share of sentences whose leading verb the grammar also uses.
    pub leading_verb: f64,
    /// Sentences whose target furniture is one of our kinds...
    pub furniture_sentences: usize,
    /// ...and the share of them in which our furniture words find that kind.
    pub furniture_found: f64,
    /// Share of all words of the sentences that the grammar's vocabulary has.
    pub word_coverage: f64,
    /// The most frequent leading verbs the grammar lacks, with counts.
    pub missing_verbs: Vec<(String, usize)>,
}

fn words(text: &str) -> Vec<String> {
    text.to_ascii_lowercase()
        .split(|c: char| !c.is_ascii_alphabetic() && c != '\'')
        .filter(|w| !w.is_empty())
        .map(|w| w.to_string())
        .collect()
}

/// The vocabulary of the grammar, read off a large sample of its output.
pub fn grammar_vocabulary(seed: u64, sentences: usize) -> std::collections::HashSet<String> {
    let mut rng = Rng::for_stream(seed, &[0x70CA]);
    let mut vocab = std::collections::HashSet::new();
    for _ in 0..sentences {
        let spec = random_spec(&mut rng);
        vocab.extend(words(&instruction(&spec, &mut rng)));
        vocab.extend(words(&context(&spec, &mut rng)));
    }
    vocab
}

/// Measures the grammar against real sentences, each with the furniture kind it
/// targets where known.
pub fn coverage(real: &[(String, Option<FurnitureKind>)]) -> Coverage {
    let vocab = grammar_vocabulary(1, 200_000);
    let skip = ["please", "to", "you", "then", "and", "go", "now"];
    let (mut lead, mut total_words, mut known_words) = (0usize, 0usize, 0usize);
    let (mut furn, mut found) = (0usize, 0usize);
    let mut missing: std::collections::HashMap<String, usize> = Default::default();
    for (text, target) in real {
        let w = words(text);
        total_words += w.len();
        known_words += w.iter().filter(|x| vocab.contains(*x)).count();
        if let Some(first) = w.iter().find(|x| !skip.contains(&x.as_str())) {
            if vocab.contains(first) {
                lead += 1;
            } else {
                *missing.entry(first.clone()).or_default() += 1;
            }
        }
        if let Some(kind) = target {
            furn += 1;
            if find_furniture(text) == Some(*kind) {
                found += 1;
            }
        }
    }
    let mut missing_verbs: Vec<(String, usize)> = missing.into_iter().collect();
    missing_verbs.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    missing_verbs.truncate(10);
    let n = real.len().max(1) as f64;
    Coverage {
        sentences: real.len(),
        leading_verb: lead as f64 / n,
        furniture_sentences: furn,
        furniture_found: found as f64 / furn.max(1) as f64,
        word_coverage: known_words as f64 / total_words.max(1) as f64,
        missing_verbs,
    }
}

/// Reads the ALFRED goal table (`alfred_goals.tsv`): the pick-and-place goals, with
/// the receptacle mapped to our furniture kinds where it is one.
pub fn read_alfred_goals(tsv: &str) -> Vec<(String, Option<FurnitureKind>)> {
    let mut lines = tsv.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split('\t').collect();
    let col = |name: &str| header.iter().position(|h| *h == name);
    let (Some(tt), Some(pt), Some(desc)) =
        (col("task_type"), col("parent_target"), col("task_desc"))
    else {
        return Vec::new();
    };
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let task = *f.get(tt)?;
            if !task.starts_with("pick_and_place") && !task.starts_with("pick_two_obj") {
                return None;
            }
            let kind = match *f.get(pt)? {
                "DiningTable" | "SideTable" | "CoffeeTable" => Some(FurnitureKind::Table),
                "Desk" => Some(FurnitureKind::Desk),
                "Drawer" => Some(FurnitureKind::Drawer),
                "Shelf" => Some(FurnitureKind::Shelf),
                _ => None,
            };
            Some((f.get(desc)?.to_string(), kind))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_instructions_name_their_furniture_and_unnamed_ones_none() {
        let mut rng = Rng::new(5);
        for _ in 0..3000 {
            let spec = random_spec(&mut rng);
            let text = instruction(&spec, &mut rng);
            assert!(!text.is_empty() && text.len() < 200, "{text}");
            assert_eq!(find_furniture(&text), spec.instruction_furniture, "{text}");
            let obj = CARRIED[spec.object];
            let lower = text.to_ascii_lowercase();
            assert!(
                obj.names
                    .iter()
                    .any(|n| lower.contains(&n.to_ascii_lowercase())),
                "{text}"
            );
            let ctx = context(&spec, &mut rng);
            assert_eq!(find_furniture(&ctx), spec.context_furniture, "{ctx}");
        }
    }

    #[test]
    fn the_grammar_is_varied() {
        let mut rng = Rng::new(1);
        let mut seen = std::collections::HashSet::new();
        for _ in 0..5000 {
            let spec = random_spec(&mut rng);
            seen.insert(instruction(&spec, &mut rng));
        }
        assert!(seen.len() > 4000, "only {} distinct of 5000", seen.len());
    }

    #[test]
    fn corpus_is_deterministic() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        write_corpus(&mut a, 500, 3).expect("write");
        write_corpus(&mut b, 500, 3).expect("write");
        assert_eq!(a, b);
        assert_eq!(a.iter().filter(|c| **c == b'\n').count(), 500);
    }
}
