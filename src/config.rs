//! The node's configuration read from disk: the areas file, and the depth images of
//! its pre-collected observations, as the values the core takes. `node::config` parses
//! and checks the file's text and `node::core` computes from the images; this is the
//! one place on the node's path that reads files for them.

use std::path::Path;

use crate::depth::DepthImage;
use crate::model::predictor::Predictor;
use crate::node::config::{AreasFile, ConfigError};
use crate::node::core::{Core, ObservationError, Settings, StartError};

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
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        path: path.to_path_buf(),
        why: e.to_string(),
    })?;
    let file = AreasFile::parse(&text, path)?;
    for (i, a) in file.areas.iter().enumerate() {
        if let Some(o) = &a.observation
            && !o.depth.is_file()
        {
            return Err(ConfigError::Key {
                path: path.to_path_buf(),
                key: format!("area[{i}] ({}).observation.depth", a.id),
                why: format!("{} is not a file", o.depth.display()),
            });
        }
    }
    Ok(file)
}

/// The depth image of each area's observation, in the file's order (None for an area
/// captured live), each checked to be `size` (what the extractor takes). An image
/// that cannot be used stops start-up, naming the area and the file.
pub fn observation_frames(
    areas: &AreasFile,
    areas_path: &Path,
    size: (u32, u32),
) -> Result<Vec<Option<DepthImage>>, StartError> {
    areas
        .areas
        .iter()
        .enumerate()
        .map(|(i, spec)| {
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
    let c = predictor.extractor_config();
    let frames = observation_frames(&areas, path, (c.frame_width, c.frame_height))?;
    Ok(Core::new(
        predictor,
        path.to_path_buf(),
        areas,
        frames,
        settings,
    )?)
}
