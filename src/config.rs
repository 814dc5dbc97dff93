//! The node's configuration read from disk: the areas file, and the depth images of
//! its pre-collected observations, as the values the core takes. `node::config` parses
//! and checks the file's text and `node::core` computes from the images; this is the
//! one place on the node's path that reads files for them.

use std::path::Path;

use crate::depth::DepthImage;
use crate::model::predictor::Predictor;
use crate::node::config::{AreasFile, ConfigError};
use crate::node::core::{self, Core, ObservationError, Settings, StartError};

/// Why a core could not be made from files.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Areas(#[from] ConfigError),
    #[error(transparent)]
    Start(#[from] StartError),
}

/// Reads and checks the areas file at `path`, and that every observation it names is
/// a file. Every error names the file and the key.
pub fn load_areas(path: &Path) -> Result<AreasFile, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
        path: path.to_path_buf(),
        error,
    })?;
    AreasFile::parse(&text, path, Path::is_file)
}

/// The depth image of each area's observation, in the file's order (None for an area
/// captured live), each checked to be the size `predictor`'s extractor takes. An area
/// these models cannot score (no map entry, where they read it) or an image that
/// cannot be used stops start-up, naming the area and the file, area by area in the
/// order `Core::new` checks them.
pub fn observation_frames(
    predictor: &Predictor,
    areas: &AreasFile,
    areas_path: &Path,
) -> Result<Vec<Option<DepthImage>>, StartError> {
    let c = predictor.extractor_config();
    let size = (c.frame_width, c.frame_height);
    areas
        .areas
        .iter()
        .enumerate()
        .map(|(i, spec)| {
            if let Some(e) = core::missing_map(predictor, areas_path, i, spec) {
                return Err(e);
            }
            let Some(o) = &spec.observation else {
                return Ok(None);
            };
            DepthImage::read_png_checked(&o.depth, size.0, size.1)
                .map(Some)
                .map_err(|e| StartError::Observation {
                    path: areas_path.to_path_buf(),
                    index: i,
                    id: spec.id.clone(),
                    depth: o.depth.clone(),
                    error: Box::new(ObservationError::Depth(e)),
                })
        })
        .collect()
}

/// The core on the areas file at `path` with `predictor`: the file read and checked,
/// its observations' images read, their x_v computed.
pub fn core_from_files(
    predictor: Predictor,
    path: &Path,
    settings: Settings,
) -> Result<Core, LoadError> {
    let areas = load_areas(path)?;
    let frames = observation_frames(&predictor, &areas, path)?;
    Ok(Core::new(
        predictor,
        path.to_path_buf(),
        areas,
        frames,
        settings,
    )?)
}
