//! Areas-file fixtures: the default observations as fixed areas, live-capture areas at
//! the head poses the observations were taken from. Included by path where
//! `tests/common/mod.rs` is not (`benches/replay.rs`).

#![allow(dead_code)] // each test binary uses its own subset

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// "fixed": a table with the pre-collected observation table-1-near-left.png;
/// with `pose`, a map pose too (so the node publishes markers).
pub fn fixed_table(pose: bool) -> String {
    let obs = root().join("config/observations/table-1-near-left.png");
    let mut a = format!(
        "[[area]]\nid = \"fixed\"\nfurniture = \"table\"\ntarget_height = 0.72\nsize = [0.45, 0.55]\nreach = 0.22\n\
         observation = {{ depth = {obs:?}, camera_height = 1.108915, camera_angle = -0.525594 }}\n"
    );
    if pose {
        a += "pose = { x = 1.5, y = 0.0, z = 0.72 }\n";
    }
    a
}

/// "live-desk": captured live with the head at pan 0.5, tilt -0.515 (where
/// desk-3-left.png was taken); `target_height` is TOML (`0.74`, `"estimate"`).
pub fn live_desk(target_height: &str) -> String {
    format!(
        "[[area]]\nid = \"live-desk\"\nfurniture = \"desk\"\ntarget_height = {target_height}\nsize = [0.45, 0.55]\nreach = 0.22\n\
         capture = {{ head_pan = 0.5, head_tilt = -0.515294 }}\n"
    )
}

/// "live-shelf": captured live with the head at pan -0.8, tilt 0.195.
pub fn live_shelf() -> String {
    "[[area]]\nid = \"live-shelf\"\nfurniture = \"shelf\"\ntarget_height = 1.45\nsize = [0.33, 0.9]\nclearance = 0.38\nreach = 0.17\n\
     capture = { head_pan = -0.8, head_tilt = 0.195 }\n"
        .to_string()
}

/// `dir/areas.toml` holding `areas`.
pub fn write(dir: &Path, areas: &[String]) -> PathBuf {
    let p = dir.join("areas.toml");
    std::fs::write(&p, areas.concat()).unwrap();
    p
}
