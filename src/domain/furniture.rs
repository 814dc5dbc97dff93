//! The kinds of furniture a target area belongs to, the names people give them, and the
//! one reader of those names in a sentence.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FurnitureKind {
    Table,
    Drawer,
    Desk,
    Shelf,
}

impl FurnitureKind {
    pub const ALL: [FurnitureKind; 4] = [Self::Table, Self::Drawer, Self::Desk, Self::Shelf];

    pub fn name(self) -> &'static str {
        match self {
            Self::Table => "table",
            Self::Drawer => "drawer",
            Self::Desk => "desk",
            Self::Shelf => "shelf",
        }
    }

    /// Tables and desks look alike and people use the words loosely; the paper's
    /// labeler let one stand for the other at times.
    pub fn is_table_like(self) -> bool {
        matches!(self, Self::Table | Self::Desk)
    }

    /// Names people use for each kind of furniture. "Desk drawer" is a drawer, not a desk.
    /// The grammar draws from them (repeats weigh the plain word) and [`find_furniture`]
    /// reads them back.
    pub fn names(self) -> &'static [&'static str] {
        match self {
            FurnitureKind::Table => &[
                "table",
                "table",
                "table",
                "dining table",
                "kitchen table",
                "coffee table",
                "side table",
                "wooden table",
                "small table",
                "round table",
                "big table",
                "low table",
                "white table",
            ],
            FurnitureKind::Desk => &[
                "desk",
                "desk",
                "desk",
                "office desk",
                "computer desk",
                "work desk",
                "writing desk",
                "study desk",
                "workstation",
                "white desk",
                "wooden desk",
            ],
            FurnitureKind::Shelf => &[
                "shelf",
                "shelf",
                "shelf",
                "bookshelf",
                "bookcase",
                "shelves",
                "shelving unit",
                "rack",
                "wall shelf",
                "cupboard shelf",
                "book shelf",
            ],
            FurnitureKind::Drawer => &[
                "drawer",
                "drawer",
                "drawer",
                "dresser drawer",
                "cabinet drawer",
                "desk drawer",
                "chest of drawers",
                "drawers",
                "kitchen drawer",
                "open drawer",
            ],
        }
    }

    /// Words people use for the kind that the grammar does not say: plurals, and the
    /// bedside table. The reader knows them and the grammar never draws them, so every
    /// generated sentence reads as it did before they were added.
    pub fn other_names(self) -> &'static [&'static str] {
        match self {
            Self::Table => &["tables", "nightstand", "night stand"],
            Self::Desk => &["desks"],
            Self::Shelf => &["shelving"],
            Self::Drawer => &[],
        }
    }
}

/// The furniture kind a text names, by its longest furniture name ("desk drawer" is
/// a drawer, not a desk; of two names of one length, the first kind of
/// [`FurnitureKind::ALL`]). The one reader of furniture names: the node's keyword
/// reading, the rule features and the data set's checks all use it.
pub fn find_furniture(text: &str) -> Option<FurnitureKind> {
    let w = super::padded_words(text);
    let mut best: Option<(FurnitureKind, usize)> = None;
    for kind in FurnitureKind::ALL {
        for name in kind.names().iter().chain(kind.other_names()) {
            if w.contains(&format!(" {name} ")) && best.is_none_or(|(_, l)| name.len() > l) {
                best = Some((kind, name.len()));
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
        assert_eq!(
            find_furniture("put it in the desk drawer"),
            Some(FurnitureKind::Drawer)
        );
        assert_eq!(
            find_furniture("Put the cup on the desk."),
            Some(FurnitureKind::Desk)
        );
        assert_eq!(find_furniture("Put away the milk"), None);
        assert_eq!(
            find_furniture("place the mug on the nightstand"),
            Some(FurnitureKind::Table)
        );
        assert_eq!(
            find_furniture("put the pens in one of the drawers"),
            Some(FurnitureKind::Drawer)
        );
    }

    #[test]
    fn the_grammar_never_says_the_other_names() {
        for kind in FurnitureKind::ALL {
            for other in kind.other_names() {
                for k in FurnitureKind::ALL {
                    assert!(!k.names().contains(other), "{other}");
                }
            }
        }
    }
}
