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

/// Errors of the data set generator and of reading a data set back (`train` only).
#[cfg(feature = "train")]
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

#[cfg(feature = "train")]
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
    /// A D asked for by method that the model directory does not hold (the caller's
    /// choice, not the directory's fault).
    #[error("{dir}: {message}")]
    NoSuchDiscriminator { dir: PathBuf, message: String },
    /// An input the networks cannot take, named so the caller can fix it.
    #[error("bad input: {0}")]
    BadInput(String),
    /// The tensor library's error (training's candle networks), printed in this
    /// message and not also as `source()` (the module's rule), so it is printed once.
    #[cfg(feature = "train")]
    #[error("tensor computation failed: {0}")]
    Tensor(candle_core::Error),
    #[error(transparent)]
    Depth(#[from] DepthError),
    #[error(transparent)]
    Text(#[from] TextError),
    #[cfg(feature = "train")]
    #[error(transparent)]
    Dataset(#[from] DatasetError),
}

#[cfg(feature = "train")]
impl From<candle_core::Error> for ModelError {
    fn from(e: candle_core::Error) -> Self {
        ModelError::Tensor(e)
    }
}

/// Why the node could not take an area's observation (a live capture or a capture
/// request). [`CaptureError::is_missing_input`] separates "not seen" from "refused
/// what was seen", which the answer reports as different reasons.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CaptureError {
    #[error("no depth frame received yet")]
    NoFrame,
    #[error("the last depth frame is {age_s:.2} s old (max_frame_age_s {max_s})")]
    StaleFrame { age_s: f64, max_s: f64 },
    #[error("no joint states with the head joints received yet")]
    NoHead,
    #[error("the last joint states are {age_s:.2} s old (max_joint_age_s {max_s})")]
    StaleJoints { age_s: f64, max_s: f64 },
    #[error(
        "no camera height: no fresh camera height message, and arm_lift_joint is not in /joint_states"
    )]
    NoCameraHeight,
    #[error(
        "camera height {height_m} m from the kinematics (arm lift {lift_m} m, tilt {tilt_rad} rad) is outside [0, {max_m}] m"
    )]
    DerivedCameraHeight {
        height_m: f64,
        lift_m: f64,
        tilt_rad: f64,
        max_m: f64,
    },
    #[error("target height estimate: {0}")]
    TargetHeight(PlaneError),
    /// The extractor refused the frame or its metadata: the model's message (the
    /// core's errors are plain values, `Clone` and `PartialEq`, which `ModelError`,
    /// holding I/O errors, is not; what a capture meets is `BadInput`: a frame or
    /// metadata E refused).
    #[error("{0}")]
    Extractor(String),
    #[error("capture message could not be decoded: {0}")]
    Undecodable(String),
    #[error("capture: no area {id:?} (known: {known})")]
    UnknownArea { id: String, known: String },
    #[error(
        "capture: area {id:?} has no capture pose in {areas_file}; its observation is the pre-collected one (add capture = {{ head_pan = .., head_tilt = .. }} to capture it live)"
    )]
    NoCapturePose { id: String, areas_file: PathBuf },
}

impl CaptureError {
    /// An input the capture needs has not arrived (the area was not seen), as opposed
    /// to one that arrived and was refused (stale, out of range, no plane, ...).
    pub fn is_missing_input(&self) -> bool {
        matches!(
            self,
            CaptureError::NoFrame | CaptureError::NoHead | CaptureError::NoCameraHeight
        )
    }
}

/// Why an instruction was answered with an error status; the answer's message is its
/// text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InstructionError {
    #[error("instruction could not be decoded: {0}")]
    Undecodable(String),
    /// Not scored by the node's decision (too long, shutting down); the reason given.
    #[error("{0}")]
    Refused(String),
    #[error("no candidate areas: the areas file {areas_file} names none")]
    NoAreas { areas_file: PathBuf },
    #[error("no area has an observation yet ({configured} configured, all live and not captured)")]
    NoObservation { configured: usize },
    /// The sentences were refused by the models (empty, too long, no known word...).
    #[error("{0}")]
    BadSentence(String),
    /// The networks failed on valid input (a defect, not the caller's); the models'
    /// own message (text, as for [`CaptureError::Extractor`]: this is a plain value).
    #[error("{0}")]
    Model(String),
}

/// Why no support plane was found in a depth frame (`node::plane`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaneError {
    #[error("frame is {width}x{height}, the camera model {model_width}x{model_height}")]
    FrameSize {
        width: u32,
        height: u32,
        model_width: u32,
        model_height: u32,
    },
    #[error("camera height {value} m is outside ({min}, {max}] m")]
    CameraHeight { value: f64, min: f64, max: f64 },
    #[error("camera tilt {0} rad is outside [-pi/2, pi/2]")]
    Tilt(f64),
    #[error("only {0} valid points above the floor")]
    FewPoints(usize),
    #[error(
        "no horizontal surface: the most populated height ({height_m:.2} m) has {points} sampled points, fewer than {min}"
    )]
    NoSurface {
        height_m: f64,
        points: usize,
        min: usize,
    },
    #[error("the surface at {height_m:.2} m is tilted {tilt_deg:.0} deg from horizontal")]
    Tilted { height_m: f64, tilt_deg: f64 },
    /// A step of the fit that cannot fail on finite input did (no height bins, no
    /// eigenvalues): named, not hidden.
    #[error("{0}")]
    Degenerate(&'static str),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The answer's unscored reason depends on this split, which used to be read off
    /// the message's first word.
    #[test]
    fn capture_errors_split_not_seen_from_refused() {
        for e in [
            CaptureError::NoFrame,
            CaptureError::NoHead,
            CaptureError::NoCameraHeight,
        ] {
            assert!(e.is_missing_input(), "{e}");
        }
        let stale = CaptureError::StaleFrame {
            age_s: 1.234,
            max_s: 0.5,
        };
        assert!(!stale.is_missing_input());
        assert_eq!(
            stale.to_string(),
            "the last depth frame is 1.23 s old (max_frame_age_s 0.5)"
        );
        assert!(!CaptureError::TargetHeight(PlaneError::FewPoints(0)).is_missing_input());
    }
}
