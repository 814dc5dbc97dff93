//! Sentence vectors: the PV-DM paragraph-vector model (Le & Mikolov 2014) that gives
//! the paper's x_inst and x_c (its subsection on multimodal inputs), and its vocabulary.

pub mod pvdm;
#[cfg(feature = "train")]
pub mod real;
pub mod vocab;
