//! Tokenisation and the vocabulary of the paragraph-vector model.

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

/// Lower-case word tokens: runs of letters, digits and inner apostrophes ("robot's").
/// Punctuation separates words and is dropped; the same rule serves training and the
/// node, so a sentence always splits the same way.
pub fn tokens(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let chars: Vec<char> = text.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        let inner_apostrophe =
            c == '\'' && !cur.is_empty() && chars.get(i + 1).is_some_and(|n| n.is_alphanumeric());
        if c.is_alphanumeric() || inner_apostrophe {
            cur.extend(c.to_lowercase());
        } else if !cur.is_empty() {
            out.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// Words kept for training (those seen at least `min_count` times), most frequent
/// first (ties by spelling, so the order does not depend on hashing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vocab {
    pub words: Vec<String>,
    pub counts: Vec<u64>,
    #[serde(skip)]
    index: HashMap<String, u32>,
}

impl Vocab {
    pub fn build<'a>(sentences: impl IntoIterator<Item = &'a [String]>, min_count: u64) -> Self {
        let mut freq: HashMap<&str, u64> = HashMap::new();
        for s in sentences {
            for w in s {
                *freq.entry(w.as_str()).or_default() += 1;
            }
        }
        let mut kept: Vec<(&str, u64)> =
            freq.into_iter().filter(|(_, c)| *c >= min_count).collect();
        kept.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
        Self::from_parts(
            kept.iter().map(|(w, _)| w.to_string()).collect(),
            kept.iter().map(|(_, c)| *c).collect(),
        )
    }

    pub fn from_parts(words: Vec<String>, counts: Vec<u64>) -> Self {
        let index = words
            .iter()
            .enumerate()
            .map(|(i, w)| (w.clone(), i as u32))
            .collect();
        Self {
            words,
            counts,
            index,
        }
    }

    pub fn len(&self) -> usize {
        self.words.len()
    }

    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    pub fn get(&self, word: &str) -> Option<u32> {
        self.index.get(word).copied()
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_split_and_lower() {
        assert_eq!(
            tokens("Put the milk in the robot's gripper, please!"),
            vec![
                "put", "the", "milk", "in", "the", "robot's", "gripper", "please"
            ]
        );
        assert_eq!(tokens("  'quoted'  -- 2 cups"), vec!["quoted", "2", "cups"]);
        assert!(tokens("").is_empty());
        assert!(tokens("?!.").is_empty());
    }

    #[test]
    fn vocab_orders_by_frequency_then_spelling() {
        let s: Vec<Vec<String>> = ["b a", "a c", "c a"].iter().map(|t| tokens(t)).collect();
        let v = Vocab::build(s.iter().map(|x| x.as_slice()), 1);
        assert_eq!(v.words, vec!["a", "c", "b"]);
        assert_eq!(v.counts, vec![3, 2, 1]);
        assert_eq!(v.get("c"), Some(1));
        assert_eq!(v.get("zebra"), None);
        let v2 = Vocab::build(s.iter().map(|x| x.as_slice()), 2);
        assert_eq!(v2.words, vec!["a", "c"]);
    }
}
