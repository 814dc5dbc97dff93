//! The objects a user asks the robot to carry: the names people use for them, their
//! sizes (which decide the space a placement needs), and the reader of those names.

use serde::Serialize;

/// An object the user asks the robot to put away, with the names people use for it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Carried {
    pub key: &'static str,
    pub names: &'static [&'static str],
    /// Footprint when set down (x, y) and height, m.
    pub size: [f64; 3],
}

const fn ca(key: &'static str, names: &'static [&'static str], size: [f64; 3]) -> Carried {
    Carried { key, names, size }
}

/// Objects to carry. Sizes decide how much free space a placement needs.
pub const CARRIED: [Carried; 24] = [
    ca(
        "milk",
        &[
            "milk",
            "milk carton",
            "milk box",
            "carton of milk",
            "milk pack",
        ],
        [0.07, 0.07, 0.20],
    ),
    ca(
        "coke",
        &[
            "coke bottle",
            "coke",
            "cola",
            "bottle of coke",
            "soda bottle",
        ],
        [0.07, 0.07, 0.25],
    ),
    ca(
        "towel",
        &["towel", "hand towel", "folded towel", "bath towel"],
        [0.22, 0.16, 0.05],
    ),
    ca(
        "cup",
        &["cup", "mug", "coffee cup", "tea cup"],
        [0.09, 0.09, 0.10],
    ),
    ca(
        "book",
        &["book", "paperback", "novel", "textbook"],
        [0.16, 0.23, 0.04],
    ),
    ca(
        "cereal",
        &["cereal box", "cereal", "box of cereal", "corn flakes"],
        [0.07, 0.19, 0.27],
    ),
    ca(
        "apple",
        &["apple", "red apple", "green apple"],
        [0.08, 0.08, 0.08],
    ),
    ca(
        "sponge",
        &["sponge", "dish sponge", "kitchen sponge"],
        [0.07, 0.10, 0.04],
    ),
    ca(
        "water",
        &["water bottle", "bottle of water", "water", "mineral water"],
        [0.07, 0.07, 0.23],
    ),
    ca(
        "juice",
        &["juice", "juice box", "orange juice", "apple juice"],
        [0.06, 0.10, 0.17],
    ),
    ca(
        "remote",
        &["remote", "remote control", "tv remote", "controller"],
        [0.05, 0.17, 0.02],
    ),
    ca(
        "tea",
        &["tea box", "box of tea", "tea bags", "green tea"],
        [0.07, 0.14, 0.08],
    ),
    ca(
        "teddy",
        &["teddy bear", "stuffed animal", "plush toy", "doll"],
        [0.14, 0.16, 0.22],
    ),
    ca(
        "glasses",
        &["glasses case", "spectacle case", "eyeglasses", "sunglasses"],
        [0.06, 0.16, 0.04],
    ),
    ca(
        "chips",
        &[
            "chips",
            "bag of chips",
            "crisps",
            "snack bag",
            "potato chips",
        ],
        [0.15, 0.22, 0.07],
    ),
    ca(
        "case",
        &[
            "case",
            "NICT case",
            "plastic case",
            "container",
            "storage case",
        ],
        [0.16, 0.22, 0.12],
    ),
    ca(
        "tissues",
        &["tissues", "tissue box", "box of tissues", "kleenex"],
        [0.12, 0.24, 0.09],
    ),
    ca(
        "can",
        &["can", "soda can", "beer", "can of beer", "coffee can"],
        [0.066, 0.066, 0.12],
    ),
    ca(
        "notebook",
        &["notebook", "notepad", "diary", "folder"],
        [0.18, 0.25, 0.02],
    ),
    ca(
        "phone",
        &["phone", "cell phone", "smartphone", "mobile"],
        [0.075, 0.15, 0.01],
    ),
    ca(
        "bowl",
        &["bowl", "salad bowl", "soup bowl"],
        [0.16, 0.16, 0.07],
    ),
    ca(
        "candle",
        &["candle", "scented candle", "candle holder"],
        [0.08, 0.08, 0.10],
    ),
    ca(
        "keys",
        &["keys", "key ring", "car keys"],
        [0.06, 0.09, 0.02],
    ),
    ca(
        "soap",
        &["soap", "bar of soap", "hand soap", "soap bottle"],
        [0.07, 0.09, 0.15],
    ),
];

/// Footprint assumed when no object name is found: the catalogue's median.
pub const UNKNOWN_OBJECT: [f64; 3] = [0.10, 0.10, 0.15];

/// The longest catalogue name found in the text (so "water bottle" beats "water"):
/// an index into [`CARRIED`].
pub fn find_object(text: &str) -> Option<usize> {
    let w = super::padded_words(text);
    let mut best: Option<(usize, usize)> = None;
    for (i, o) in CARRIED.iter().enumerate() {
        for name in o.names {
            if w.contains(&format!(" {name} ")) && best.is_none_or(|(_, l)| name.len() > l) {
                best = Some((i, name.len()));
            }
        }
    }
    best.map(|b| b.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_name_decides() {
        let w = find_object("bring the water bottle").unwrap();
        assert_eq!(CARRIED[w].key, "water");
        assert_eq!(find_object("move it"), None);
    }
}
