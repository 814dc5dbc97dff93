//! Library error types. Binaries wrap these in `anyhow` with the path or sample at hand.
//!
//! Variants that wrap an I/O or image error print it in their own message and do not
//! also expose it as `source()`, so `anyhow`'s chain does not print it twice.

use std::path::PathBuf;

/// Errors of the depth image code (decoding, encoding, validation).
#[derive(Debug, thiserror::Error)]
pub enum DepthError {
    #[error("{path}: cannot read image: {error}")]
    Read {
        path: PathBuf,
        error: image::ImageError,
    },
    #[error("{path}: expected a single-channel 16-bit image (16UC1 in mm), found {found}")]
    WrongPixelFormat { path: PathBuf, found: String },
    #[error("{path}: expected {expected_w}x{expected_h} pixels, found {w}x{h}")]
    WrongSize {
        path: PathBuf,
        expected_w: u32,
        expected_h: u32,
        w: u32,
        h: u32,
    },
    #[error("{path}: cannot write image: {error}")]
    Write {
        path: PathBuf,
        error: image::ImageError,
    },
    #[error("depth buffer holds {got} pixels, {width}x{height} needs {expected}")]
    BufferSize {
        width: u32,
        height: u32,
        expected: usize,
        got: usize,
    },
    #[error(
        "unsupported depth encoding '{encoding}' (expected 16UC1 or mono16 in mm, or 32FC1 in m)"
    )]
    UnsupportedEncoding { encoding: String },
    #[error("depth image size {width}x{height} is outside 1x1..{max}x{max}")]
    AbsurdSize { width: u32, height: u32, max: u32 },
    #[error("row step {step} bytes is less than {width} pixels x {bytes_per_pixel} bytes")]
    BadStep {
        step: u32,
        width: u32,
        bytes_per_pixel: u32,
    },
    #[error("depth data holds {got} bytes, {height} rows of {step} bytes need {expected}")]
    DataSize {
        got: usize,
        expected: usize,
        height: u32,
        step: u32,
    },
    #[error("no pixel of the {width}x{height} depth image holds a valid depth")]
    NoValidPixels { width: u32, height: u32 },
}

/// Errors of the data set generator and of reading a data set back.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("unknown preset '{0}' (expected 'paper' or 'large')")]
    UnknownPreset(String),
    #[error("unknown pairing '{0}' (expected 'independent' or 'quota')")]
    UnknownPairing(String),
    #[error("the number of samples must be at least {min}, got {got}")]
    TooFewSamples { min: usize, got: usize },
    #[error("the number of samples must be at most {max}, got {got}")]
    TooManySamples { max: usize, got: usize },
    #[error("{0} exists and is not empty; choose another --out or pass --force to replace it")]
    OutputExists(PathBuf),
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    BadRecord {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{path}: {message}")]
    BadManifest { path: PathBuf, message: String },
    #[error("sample {id}: {message}")]
    BadSample { id: String, message: String },
    #[error(transparent)]
    Depth(#[from] DepthError),
}

impl DatasetError {
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            error,
        }
    }
}

/// Errors of the paragraph-vector model: training and its files.
#[derive(Debug, thiserror::Error)]
pub enum TextError {
    #[error("the corpus has no word seen at least {min_count} times: nothing to train on")]
    EmptyCorpus { min_count: u64 },
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{path}: not a valid PV-DM model: {message}")]
    BadModel { path: PathBuf, message: String },
    #[error("{path}: not an instruction corpus: {message}")]
    BadCorpus { path: PathBuf, message: String },
}

/// Errors of the networks: their files, their inputs and the tensor library.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A weights file that is missing a tensor, has one of the wrong shape or dtype,
    /// an unreadable header or non-finite values.
    #[error("{path}: not a valid {kind} model: {message}")]
    BadModel {
        path: PathBuf,
        kind: &'static str,
        message: String,
    },
    /// A model directory whose parts do not fit together (dimensions, preprocessing).
    #[error("{dir}: {message}")]
    Mismatch { dir: PathBuf, message: String },
    /// An input the networks cannot take, named so the caller can fix it.
    #[error("bad input: {0}")]
    BadInput(String),
    /// The tensor library's message, kept as text so it is printed once.
    #[error("tensor computation failed: {0}")]
    Tensor(String),
    #[error(transparent)]
    Depth(#[from] DepthError),
    #[error(transparent)]
    Text(#[from] TextError),
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

impl From<candle_core::Error> for ModelError {
    fn from(e: candle_core::Error) -> Self {
        ModelError::Tensor(e.to_string())
    }
}
