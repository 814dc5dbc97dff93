//! The free-space measurement of a target area from its depth frame and the camera's
//! pose: the frame is back-projected onto the target plane, the area's window is laid
//! on it (aligned to the furniture's front and side edges where the frame shows them),
//! and the largest free squares (unseen cells counted free, occupied, or free unless a
//! flat object the sensor loses lies there) and the share in view are read off it. D reads these as its map features, E without a map
//! as its plane features, and the geometric baseline ([`crate::baseline`]) puts them
//! through the placement rule. The constants here shape the models' inputs: models
//! record the grid's cell and stride, and are refused on another.

use crate::depth::Metres;
use crate::domain::furniture::FurnitureKind;
use crate::geometry::{CameraPose, Intrinsics, Meta, Vec3};

/// Grid cell on the target plane, m. 1 cm, not 2: the rule's classes turn on the free
/// square against the object's size, and a 2 cm step put many samples a cell from the
/// A2/A3 line (validation on `out/large40k-s3`: the baseline 82.1 % against 81.6 %, the
/// rule on the true facts but this measurement 82.7 against 82.2 %, D 85.1 against
/// 84.3 %). Models record it (`map_cell_m`), since a D learnt on one step reads another
/// step's features wrongly.
pub const CELL_M: f64 = 0.01;
/// The grid cell of models whose manifest does not name one.
pub const LEGACY_CELL_M: f64 = 0.02;
/// Pixels (along a row and down the columns) between the points [`PlaneGrid::build`]
/// puts on the grid. Every pixel, not every second one: on a far or nearly edge-on
/// surface the points of every second pixel lie more than a 1 cm cell apart along
/// the view (1.2 cm on a shelf level 20 cm below the camera and 80 cm ahead), and
/// the cells between them read unseen, which lowers the seen square and the visible
/// share. Validation on `out/large40k-s3`: the baseline
/// 82.8 % against 82.1 %, the rule on the true facts but this measurement 83.3
/// against 82.7 %. The edge searches and the flat holes keep every second pixel
/// (the edges moved no sample on validation). Models record it (`map_stride_px`).
pub const GRID_STRIDE_PX: u32 = 1;
/// Free squares above this are all "plenty", m: E's space head and the plane and
/// map features scale free squares by it.
pub const SPACE_HEAD_MAX_M: f64 = 0.6;
/// The stride of models whose manifest does not name one.
pub const LEGACY_STRIDE_PX: u32 = 2;
/// The window's border in cells, counted occupied: the rule's margin, as the labels'
/// free square counts it ([`crate::domain::rule::EDGE_MARGIN`]).
fn border_cells() -> usize {
    (crate::domain::rule::EDGE_MARGIN / CELL_M).round() as usize
}
/// Points this close to the target height are the surface. 1 cm keeps the 2-3 cm flat
/// clutter (plates, laptops, keyboards) out of the surface; validation of the baseline
/// on a 6,000-sample large set: 83.7 % against 82.7 % with 2 cm.
const SURFACE_BAND_M: f64 = 0.01;
/// How far before the expected front edge [`PlaneGrid::build`] looks for it, m.
const EDGE_SEARCH_M: f64 = 0.25;
/// The largest correction of the aim point the front edge may make, m.
const EDGE_SHIFT_MAX_M: f64 = 0.2;
/// How far on either side of where the map puts a side edge [`PlaneGrid::build`]
/// looks for it, m.
const SIDE_SEARCH_M: f64 = 0.15;
/// The largest correction across the view that the side edges may make, m.
const SIDE_SHIFT_MAX_M: f64 = 0.12;
/// Points between the surface band and this height above it are obstacles.
const OBSTACLE_TOP_M: f64 = 0.6;
/// [`flat_holes`]: a hole this many half-resolution pixels wide along its row and down
/// its column (8 px of the frame, 1.4 cm at a metre) is wider than the sensor's edge
/// bands.
const FLAT_HOLE_RUN_PX: usize = 4;
/// [`flat_holes`]: its row's hole ends on both sides at points within the surface band
/// below and this height above the target plane (the flat clutter is 2-3 cm tall).
const FLAT_HOLE_TOP_M: f64 = 0.05;
/// [`flat_holes`]: nothing but flat surface within this many half-resolution pixels
/// (20 px of the frame): nearer to something taller, a hole is its shadow, edge band or
/// silhouette.
const FLAT_HOLE_CLEAR_PX: usize = 10;
/// A flat hole counts on the plane only where its pixel's ray meets the plane at less
/// than this incidence (degrees): past it the Xtion loses the bare surface too (its
/// grazing dropout starts at 75 degrees), as on a shelf level seen edge on.
const FLAT_HOLE_INCIDENCE_DEG: f64 = 70.0;
/// A flat hole counts on the plane only within this distance of where the bottom of
/// its column's hole meets it, m: what stands there stands at the bottom of its
/// silhouette, and the rays above meet the plane behind it.
const FLAT_HOLE_DEPTH_M: f64 = 0.08;

/// The measurement's constants beyond the grid's cell and stride (which manifests
/// record on their own), by name, as model manifests record them.
pub fn constants() -> Vec<(&'static str, serde_json::Value)> {
    use serde_json::json;
    vec![
        ("surface_band_m", json!(SURFACE_BAND_M)),
        ("edge_search_m", json!(EDGE_SEARCH_M)),
        ("edge_shift_max_m", json!(EDGE_SHIFT_MAX_M)),
        ("side_search_m", json!(SIDE_SEARCH_M)),
        ("side_shift_max_m", json!(SIDE_SHIFT_MAX_M)),
        ("obstacle_top_m", json!(OBSTACLE_TOP_M)),
        ("flat_hole_run_px", json!(FLAT_HOLE_RUN_PX)),
        ("flat_hole_top_m", json!(FLAT_HOLE_TOP_M)),
        ("flat_hole_clear_px", json!(FLAT_HOLE_CLEAR_PX)),
        ("flat_hole_incidence_deg", json!(FLAT_HOLE_INCIDENCE_DEG)),
        ("flat_hole_depth_m", json!(FLAT_HOLE_DEPTH_M)),
        ("plane_windows_m", json!(PLANE_WINDOWS_M)),
        ("plane_grid_m", json!(PLANE_GRID_M)),
        ("plane_top_m", json!(PLANE_TOP_M)),
        ("map_scale_m", json!(MAP_SCALE_M)),
        ("space_head_max_m", json!(SPACE_HEAD_MAX_M)),
    ]
}

/// What the map knows about an area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AreaMap {
    pub furniture: FurnitureKind,
    /// Extent along the view direction and across it, m.
    pub size_m: [f64; 2],
    /// Free height above the surface (infinite when open above).
    pub clearance_m: f64,
    /// Distance of the area's centre beyond the furniture's front edge, m.
    pub reach_depth_m: f64,
    /// Where the furniture's side edges lie across the view from the area's centre, m:
    /// [right (negative), left (positive)]; None when the map does not say. On a table
    /// or desk the measurement aligns its window to whichever of them the frame shows.
    pub side_edges_m: Option<[f64; 2]>,
}

/// Cells of the target plane around the point the camera is aimed at: which hold a
/// point of the surface, which a point standing on it.
struct PlaneGrid {
    nx: usize,
    ny: usize,
    surface: Vec<bool>,
    blocked: Vec<bool>,
    /// Cells under a hole that no shadow or depth edge explains ([`flat_holes`]).
    flat_hole: Vec<bool>,
}

impl PlaneGrid {
    /// Back-projects the pixels of `frame` ([`GRID_STRIDE_PX`] apart) with the camera
    /// pose of `meta` into a grid of `size_m` (along the view, across it) centred where the optical
    /// axis meets the target plane. Points within [`SURFACE_BAND_M`] of the target
    /// height are surface; points above it and below `top_m` block their cell; with
    /// `with_flat_holes`, the [`flat_holes`] mark theirs where their rays meet the
    /// plane, if at under [`FLAT_HOLE_INCIDENCE_DEG`] and within [`FLAT_HOLE_DEPTH_M`]
    /// of where the bottom of their column's hole meets it. None when the camera does
    /// not look down at the plane.
    ///
    /// With `front` (the area's centre beyond the furniture's front edge, m) the grid
    /// is moved along the view so that the front edge seen in the frame lies where
    /// the map puts it: the head's aim is off by the controller's tilt error (0.04
    /// rad is 5-10 cm on the table), and a window that misses the area by that much
    /// counts the neighbouring table top as free. The edge is the nearest 1 % of the
    /// surface points ahead of the camera; where those lie on the image's bottom rows
    /// the edge is outside the view: the aim is kept, unless the surface seen there
    /// already reaches nearer than the map's edge (then the edge is at least that near,
    /// and the grid moves towards the robot by that much, within the same bound).
    fn build(
        frame: &Metres,
        meta: Meta,
        size_m: [f64; 2],
        top_m: f64,
        front: Option<f64>,
        sides: Option<[f64; 2]>,
        with_flat_holes: bool,
    ) -> Option<Self> {
        let k = Intrinsics::XTION;
        let h = meta.camera_height_m;
        let target = meta.target_height_m;
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, h), 0.0, meta.camera_angle_rad);
        // The head is aimed at the area: its centre is where the optical axis meets the
        // target plane. A camera not looking down at the plane sees no free space on it.
        // Written so that NaN metadata also returns None.
        if !(pose.forward.z < -1e-3 && h > target) {
            return None;
        }
        let t = (target - h) / pose.forward.z;
        let mut centre = pose.position + pose.forward * t;
        let point = |u: u32, v: u32| -> Option<Vec3> {
            let z = frame.data[(v * frame.width + u) as usize];
            z.is_finite().then(|| {
                pose.position + pose.pixel_ray(&k, f64::from(u), f64::from(v)) * f64::from(z)
            })
        };
        if let Some(reach) = front {
            let expected = centre.x - reach;
            let mut near: Vec<(f64, u32)> = Vec::new();
            for v in (0..frame.height).step_by(2) {
                for u in (0..frame.width).step_by(2) {
                    let Some(p) = point(u, v) else { continue };
                    if (p.z - target).abs() <= SURFACE_BAND_M
                        && (p.y - centre.y).abs() <= size_m[1] / 2.0
                        && p.x > expected - EDGE_SEARCH_M
                        && p.x < centre.x
                    {
                        near.push((p.x, v));
                    }
                }
            }
            if near.len() >= 50 {
                near.sort_by(|a, b| a.0.total_cmp(&b.0));
                let q = near.len() / 100 + 1;
                let cut = near[..q].iter().filter(|p| p.1 + 8 >= frame.height).count();
                let shift = near[q - 1].0 - expected;
                if cut * 2 < q {
                    centre.x += shift.clamp(-EDGE_SHIFT_MAX_M, EDGE_SHIFT_MAX_M);
                } else if shift < 0.0 {
                    // The edge is below the view, but the surface seen there reaches
                    // nearer than the map's edge: the edge is at least that near.
                    centre.x += shift.max(-EDGE_SHIFT_MAX_M);
                }
            }
        }
        if let Some(sides) = sides {
            // The same across the view: the head's pan error (0.04 rad, 2-5 cm at the
            // area) slides the window along a board with no edge in front to align to.
            // Each side edge the frame shows (its outermost 1 % of surface points, not
            // on the image's side border) gives a shift; seen both, their mean.
            let mut shifts = [0.0f64; 2];
            let mut seen = 0;
            for (s, offset) in [(-1.0, sides[0]), (1.0, sides[1])] {
                let expected = centre.y + offset;
                let mut far: Vec<(f64, u32)> = Vec::new();
                for v in (0..frame.height).step_by(2) {
                    for u in (0..frame.width).step_by(2) {
                        let Some(p) = point(u, v) else { continue };
                        if (p.z - target).abs() <= SURFACE_BAND_M
                            && (p.x - centre.x).abs() <= size_m[0] / 2.0
                            && (p.y - expected).abs() < SIDE_SEARCH_M
                        {
                            far.push((s * p.y, u));
                        }
                    }
                }
                if far.len() >= 50 {
                    far.sort_by(|a, b| b.0.total_cmp(&a.0));
                    let q = far.len() / 100 + 1;
                    // y grows to the left, u to the right.
                    let on_border = |u: u32| {
                        if s > 0.0 { u < 8 } else { u + 8 >= frame.width }
                    };
                    let cut = far[..q].iter().filter(|p| on_border(p.1)).count();
                    if cut * 2 < q {
                        shifts[seen] = (s * far[q - 1].0 - expected)
                            .clamp(-SIDE_SHIFT_MAX_M, SIDE_SHIFT_MAX_M);
                        seen += 1;
                    }
                }
            }
            if seen > 0 {
                centre.y += shifts[..seen].iter().sum::<f64>() / seen as f64;
            }
        }
        let (nx, ny) = (
            ((size_m[0] / CELL_M).round() as usize).max(1),
            ((size_m[1] / CELL_M).round() as usize).max(1),
        );
        let (x0, y0) = (centre.x - size_m[0] / 2.0, centre.y - size_m[1] / 2.0);
        let mut surface = vec![false; nx * ny];
        let mut blocked = vec![false; nx * ny];
        let mut flat_hole = vec![false; nx * ny];
        let holes = with_flat_holes.then(|| flat_holes(frame, &point, target));
        let on_plane = |u: u32, v: u32| -> Option<Vec3> {
            let ray = pose.pixel_ray(&k, f64::from(u), f64::from(v));
            let incidence = (-ray.z / ray.norm()).clamp(-1.0, 1.0).acos();
            (ray.z < -1e-6 && incidence < FLAT_HOLE_INCIDENCE_DEG.to_radians())
                .then(|| pose.position + ray * ((target - h) / ray.z))
        };
        let hw = frame.width.div_ceil(2);
        for v in (0..frame.height).step_by(GRID_STRIDE_PX as usize) {
            for u in (0..frame.width).step_by(GRID_STRIDE_PX as usize) {
                let Some(p) = point(u, v) else {
                    let Some((flat, bottom)) = &holes else {
                        continue;
                    };
                    // The flat holes are found on every second pixel: a pixel between
                    // those takes the verdict of the one above and left of it.
                    let hi = ((v / 2) * hw + u / 2) as usize;
                    if !flat[hi] {
                        continue;
                    }
                    let Some((p, b)) = on_plane(u, v).zip(on_plane(u, bottom[hi] * 2)) else {
                        continue;
                    };
                    let (cx, cy) = ((p.x - x0) / CELL_M, (p.y - y0) / CELL_M);
                    if (p - b).norm() <= FLAT_HOLE_DEPTH_M
                        && cx >= 0.0
                        && cy >= 0.0
                        && cx < nx as f64
                        && cy < ny as f64
                    {
                        flat_hole[cy as usize * nx + cx as usize] = true;
                    }
                    continue;
                };
                let rel = p.z - target;
                let (cx, cy) = ((p.x - x0) / CELL_M, (p.y - y0) / CELL_M);
                if !(cx >= 0.0 && cy >= 0.0 && cx < nx as f64 && cy < ny as f64) {
                    continue;
                }
                let i = cy as usize * nx + cx as usize;
                if rel.abs() <= SURFACE_BAND_M {
                    surface[i] = true;
                } else if rel > SURFACE_BAND_M && rel < top_m {
                    // Something stands here (the cell straight below the point).
                    blocked[i] = true;
                }
            }
        }
        Some(Self {
            nx,
            ny,
            surface,
            blocked,
            flat_hole,
        })
    }

    /// Largest free square (side, m) and the share of cells observed in the window of
    /// `size_m` centred in the grid. Free = nothing seen above the surface there, and,
    /// when `seen` is set, the surface seen, and when `flat` is set, no flat hole
    /// there; the window's border ([`border_cells`], 2 cm, the rule's margin) counts
    /// as occupied.
    fn free_square(&self, size_m: [f64; 2], seen: bool, flat: bool) -> (f64, f64) {
        let wx = ((size_m[0] / CELL_M).round() as usize).clamp(1, self.nx);
        let wy = ((size_m[1] / CELL_M).round() as usize).clamp(1, self.ny);
        let (ox, oy) = ((self.nx - wx) / 2, (self.ny - wy) / 2);
        let cell = |x: usize, y: usize| (oy + y) * self.nx + ox + x;
        let observed = (0..wx * wy)
            .filter(|i| {
                let c = cell(i % wx, i / wx);
                self.surface[c] || self.blocked[c]
            })
            .count();
        let visible = observed as f64 / (wx * wy) as f64;
        // Largest all-free square by the classic dynamic programme.
        let mut side = vec![0usize; wx * wy];
        let mut best = 0;
        let border = border_cells();
        for y in border..wy.saturating_sub(border) {
            for x in border..wx.saturating_sub(border) {
                let c = cell(x, y);
                if self.blocked[c] || (seen && !self.surface[c]) || (flat && self.flat_hole[c]) {
                    continue;
                }
                let i = y * wx + x;
                side[i] = 1 + side[i - 1].min(side[i - wx]).min(side[i - wx - 1]);
                best = best.max(side[i]);
            }
        }
        (best as f64 * CELL_M, visible)
    }
}

/// Which pixels of the half-resolution grid (every second pixel and row) lie in a
/// hole that neither a projector shadow, a depth edge nor a taller object explains,
/// and for every hole pixel the half-resolution row where its column's hole ends
/// below.
///
/// The Xtion loses most of a dark or shiny object's pixels (a laptop, a keyboard, a
/// remote control: 85 % of a dark surface, in patches) and a band around the loss;
/// what is left is a hole the size of the object on a surface that otherwise reads
/// clear, and the measurement counts holes free. The holes the sensor leaves on free
/// surface are thin (the band along a depth edge, a few pixels) or lie beside
/// something taller (the projector's shadow, left of what stands nearer; the band and
/// the lost silhouette of a tall glass or bottle). So a hole pixel is flat when its
/// hole is at least [`FLAT_HOLE_RUN_PX`] wide along its row and down its column, its
/// row's hole ends on both sides at flat surface (from the surface band below the
/// target height up to [`FLAT_HOLE_TOP_M`] above it), and no point off that band
/// (something taller, or the floor past an edge) lies within [`FLAT_HOLE_CLEAR_PX`].
fn flat_holes(
    frame: &Metres,
    point: &dyn Fn(u32, u32) -> Option<Vec3>,
    target: f64,
) -> (Vec<bool>, Vec<u32>) {
    let run_min = FLAT_HOLE_RUN_PX;
    let (w, h) = (
        frame.width.div_ceil(2) as usize,
        frame.height.div_ceil(2) as usize,
    );
    // Height above the target plane of each half-resolution pixel; NaN = hole.
    let rel: Vec<f64> = (0..w * h)
        .map(|i| {
            let (u, v) = ((i % w) as u32 * 2, (i / w) as u32 * 2);
            point(u, v).map_or(f64::NAN, |p| p.z - target)
        })
        .collect();
    let flat = |r: f64| (-SURFACE_BAND_M..=FLAT_HOLE_TOP_M).contains(&r);
    let mut out = vec![false; w * h];
    // Rows: runs wide enough whose two ends are flat surface.
    for y in 0..h {
        let row = &rel[y * w..(y + 1) * w];
        let mut x = 0;
        while x < w {
            if !row[x].is_nan() {
                x += 1;
                continue;
            }
            let a = x;
            while x < w && row[x].is_nan() {
                x += 1;
            }
            if x - a >= run_min && a > 0 && x < w && flat(row[a - 1]) && flat(row[x]) {
                out[y * w + a..y * w + x].iter_mut().for_each(|o| *o = true);
            }
        }
    }
    // Columns: the same height, or the row's verdict is undone.
    let mut bottom = vec![0u32; w * h];
    for x in 0..w {
        let mut y = 0;
        while y < h {
            if !rel[y * w + x].is_nan() {
                y += 1;
                continue;
            }
            let a = y;
            while y < h && rel[y * w + x].is_nan() {
                y += 1;
            }
            for yy in a..y {
                bottom[yy * w + x] = (y - 1) as u32;
            }
            if y - a < run_min {
                for yy in a..y {
                    out[yy * w + x] = false;
                }
            }
        }
    }
    // Nothing but flat surface near: the holes this close to something taller (or to
    // the floor past an edge) are that thing's shadow, edge band or silhouette.
    let nonflat: Vec<bool> = rel.iter().map(|&r| !r.is_nan() && !flat(r)).collect();
    let near = crate::depth::dilate(&nonflat, w, h, FLAT_HOLE_CLEAR_PX);
    for (o, n) in out.iter_mut().zip(near) {
        *o &= !n;
    }
    (out, bottom)
}

/// The front edge [`PlaneGrid::build`] aligns the grid to: tables, desks and shelf
/// levels, whose top starts at the edge seen in the frame (a level above the camera
/// builds no grid). A drawer's floor starts behind its front wall, which hides it;
/// its aim is kept. On a 6,000-sample large set the baseline's validation accuracy
/// rose from 79.0 % to 83.7 % with the edge on tables and desks, 83.9 % with shelves
/// too (the free square's mean error against what a noise-free frame shows: 3.3 ->
/// 2.5 cm; shelves 4.5 -> 3.7 cm).
fn front_edge(map: &AreaMap) -> Option<f64> {
    matches!(
        map.furniture,
        FurnitureKind::Table | FurnitureKind::Desk | FurnitureKind::Shelf
    )
    .then_some(map.reach_depth_m)
}

/// The side edges [`PlaneGrid::build`] aligns the grid to: those of tables and desks.
/// On a 6,000-sample large set the baseline's validation accuracy rose from 83.9 % to
/// 85.3 % (desks 80.5 -> 83.3 %, tables 79.7 -> 81.4 %); on the 20,000-sample set from
/// 79.9 % to 80.8 %. A drawer's side walls lost a sample (87.9 -> 87.1 %) and a shelf's
/// changed nothing, so their aim is kept.
fn side_edges(map: &AreaMap) -> Option<[f64; 2]> {
    matches!(map.furniture, FurnitureKind::Table | FurnitureKind::Desk)
        .then_some(map.side_edges_m)
        .flatten()
}

/// What the depth frame shows of an area inside the extent its map entry gives, with
/// the map entry and the target height: the facts of the labelling rule that do not
/// come from language, as the robot measures them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredArea {
    pub map: AreaMap,
    pub target_height_m: f64,
    /// Largest free square, unseen cells counted free, m.
    pub free_open_m: f64,
    /// Largest free square, unseen cells counted occupied, m.
    pub free_seen_m: f64,
    /// Largest free square, unseen cells counted free unless a flat hole
    /// ([`flat_holes`]) lies on them, m.
    pub free_flat_m: f64,
    /// Share of the area's cells observed.
    pub visible_fraction: f64,
}

/// Measures an area: the depth frame back-projected onto the plane at the target
/// height, the largest free squares and the share observed inside the map's extent
/// (all zero when the camera does not look down at the plane).
pub fn measure(frame: &Metres, meta: Meta, map: &AreaMap) -> MeasuredArea {
    let top = OBSTACLE_TOP_M.min(map.clearance_m);
    let (mut open, mut seen, mut flat, mut visible) = (0.0, 0.0, 0.0, 0.0);
    if let Some(grid) = PlaneGrid::build(
        frame,
        meta,
        map.size_m,
        top,
        front_edge(map),
        side_edges(map),
        true,
    ) {
        (open, visible) = grid.free_square(map.size_m, false, false);
        seen = grid.free_square(map.size_m, true, false).0;
        flat = grid.free_square(map.size_m, false, true).0;
    }
    MeasuredArea {
        map: *map,
        target_height_m: meta.target_height_m,
        free_open_m: open,
        free_seen_m: seen,
        free_flat_m: flat,
        visible_fraction: visible,
    }
}

/// Largest free square (side, m) and the share of the window observed, from the depth
/// frame back-projected onto the plane at the target height.
pub fn free_square(frame: &Metres, meta: Meta, map: &AreaMap) -> (f64, f64) {
    // Cells with no point at all (sensor holes, the shadow behind an obstacle) count
    // as free: requiring the surface to be seen in every cell was worse on validation
    // (paper preset 69.8 % against 78.3 %, a 6,000-sample large set 74.6 % against
    // 77.8 %), because the Xtion's holes lie mostly on edges and dark or shiny
    // surfaces, not on free table top.
    let m = measure(frame, meta, map);
    (m.free_open_m, m.visible_fraction)
}

/// Windows (along the view, across it; m) centred on the aim point in which
/// [`plane_features`] measures free space without a map: about the areas of a shelf
/// level, a drawer, a table and a desk.
pub const PLANE_WINDOWS_M: [[f64; 2]; 4] = [[0.3, 0.9], [0.34, 0.55], [0.42, 0.55], [0.62, 0.62]];
/// The grid of [`plane_features`] (covers every window), m.
const PLANE_GRID_M: [f64; 2] = [0.8, 1.0];
/// What stands higher than this above the surface is not counted as an obstacle by
/// [`plane_features`]: it has no map to know the head room, and the board above a
/// shelf level (0.3 m or more) must not read as clutter.
const PLANE_TOP_M: f64 = 0.25;
/// Values of [`plane_features`].
pub const PLANE_FEATURES: usize = 3 * PLANE_WINDOWS_M.len();

/// Map-free free-space measurements for the extractor's metadata: per window of
/// [`PLANE_WINDOWS_M`], the largest free square counting unseen cells free and
/// counting them occupied (side / [`SPACE_HEAD_MAX_M`],
/// clamped to 1), and the share of the window observed. What the geometric baseline
/// computes with the map's window, given to the network so that it need not learn a
/// largest-square search from 5,000 images; all zero when the camera does not look
/// down at the target plane.
pub fn plane_features(frame: &Metres, meta: Meta) -> [f32; PLANE_FEATURES] {
    let mut out = [0.0f32; PLANE_FEATURES];
    let Some(grid) = PlaneGrid::build(frame, meta, PLANE_GRID_M, PLANE_TOP_M, None, None, false)
    else {
        return out;
    };
    let scale = SPACE_HEAD_MAX_M;
    for (i, w) in PLANE_WINDOWS_M.iter().enumerate() {
        let (open, visible) = grid.free_square(*w, false, false);
        let (seen, _) = grid.free_square(*w, true, false);
        out[3 * i] = (open / scale).min(1.0) as f32;
        out[3 * i + 1] = (seen / scale).min(1.0) as f32;
        out[3 * i + 2] = visible as f32;
    }
    out
}

/// Values of [`map_features`].
pub const MAP_FEATURES: usize = 13;
/// Extents, head room and reach are divided by this in [`map_features`] (m): the
/// largest area of the catalogue is under a metre, and D standardises its inputs anyway.
const MAP_SCALE_M: f64 = 1.0;

/// What the robot's map says of an area and what the depth frame shows inside the
/// area's own extent there: the furniture kind (one-hot, [`FurnitureKind::ALL`] order),
/// the extent along and across the view, the head room (clamped to 1 m; open above
/// reads 1) and whether it is open above, the reach depth beyond the front edge, and,
/// measured as the geometric baseline measures it, the largest free square counting
/// unseen cells free and counting them occupied (side /
/// [`SPACE_HEAD_MAX_M`], clamped to 1), the share of the
/// area observed, and the free square counting unseen cells free unless a flat hole
/// lies on them ([`MeasuredArea::free_flat_m`], scaled likewise). The map-free [`plane_features`] cannot know where an area ends on a
/// longer board; the map can, and the node's area list states it.
pub fn map_features(frame: &Metres, meta: Meta, map: &AreaMap) -> [f32; MAP_FEATURES] {
    map_features_of(&measure(frame, meta, map))
}

/// [`map_features`] of an area already measured.
pub fn map_features_of(m: &MeasuredArea) -> [f32; MAP_FEATURES] {
    let map = &m.map;
    let mut out = [0.0f32; MAP_FEATURES];
    for (i, k) in FurnitureKind::ALL.iter().enumerate() {
        out[i] = f32::from(u8::from(*k == map.furniture));
    }
    out[4] = (map.size_m[0] / MAP_SCALE_M) as f32;
    out[5] = (map.size_m[1] / MAP_SCALE_M) as f32;
    let open = !map.clearance_m.is_finite();
    out[6] = if open {
        1.0
    } else {
        (map.clearance_m / MAP_SCALE_M).clamp(0.0, 1.0) as f32
    };
    out[7] = f32::from(u8::from(open));
    out[8] = (map.reach_depth_m / MAP_SCALE_M) as f32;
    let scale = SPACE_HEAD_MAX_M;
    out[9] = (m.free_open_m / scale).min(1.0) as f32;
    out[10] = (m.free_seen_m / scale).min(1.0) as f32;
    out[11] = m.visible_fraction as f32;
    out[12] = (m.free_flat_m / scale).min(1.0) as f32;
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baseline::classify;
    use crate::domain::class::Class;

    /// The depth a camera at `pose` sees of a table top at 0.72 m where `on_top` holds
    /// for the point of the top, and of the floor elsewhere.
    fn top_over_floor(pose: &CameraPose, on_top: impl Fn(&Vec3) -> bool) -> Metres {
        let k = Intrinsics::XTION;
        let h = pose.position.z;
        let mut data = vec![f32::NAN; (k.width * k.height) as usize];
        for v in 0..k.height {
            for u in 0..k.width {
                let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                if d.z >= 0.0 {
                    continue;
                }
                let top = (0.72 - h) / d.z;
                let z = if on_top(&(pose.position + d * top)) {
                    top
                } else {
                    -h / d.z
                };
                data[(v * k.width + u) as usize] = z as f32;
            }
        }
        Metres {
            width: k.width,
            height: k.height,
            data,
        }
    }

    /// A camera 1.1 m up, 0.6 rad down, at a table top 0.72 m high: its metadata, its
    /// pose and where its optical axis meets the top.
    fn looking_at_a_table() -> (Meta, CameraPose, Vec3) {
        let meta = Meta {
            camera_height_m: 1.1,
            target_height_m: 0.72,
            camera_angle_rad: -0.6,
        };
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, 1.1), 0.0, -0.6);
        let aim = pose.position + pose.forward * ((0.72 - 1.1) / pose.forward.z);
        (meta, pose, aim)
    }

    /// A table top filling the view, with a box of `box_height` and 0.1 m sides over
    /// the aim point (none at 0), and the rest of the frame as the sensor left it.
    fn top_with_box(pose: &CameraPose, aim: &Vec3, box_height: f64) -> Metres {
        let k = Intrinsics::XTION;
        let mut frame = top_over_floor(pose, |_| true);
        if box_height > 0.0 {
            for v in 0..k.height {
                for u in 0..k.width {
                    let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                    let zb = (0.72 + box_height - pose.position.z) / d.z;
                    let p = pose.position + d * zb;
                    if (p.x - aim.x).abs() < 0.05 && (p.y - aim.y).abs() < 0.05 {
                        frame.data[(v * k.width + u) as usize] = zb as f32;
                    }
                }
            }
        }
        frame
    }

    fn table_at_aim() -> AreaMap {
        AreaMap {
            furniture: FurnitureKind::Table,
            size_m: [0.45, 0.5],
            clearance_m: f64::INFINITY,
            reach_depth_m: 0.3,
            side_edges_m: None,
        }
    }

    /// The table at the aim with a laptop the sensor lost entirely (a dark 23 x 33 cm
    /// top, 23 cm along the view) centred there: every pixel on it is a hole.
    fn lost_laptop_at_aim() -> Metres {
        let (_, pose, aim) = looking_at_a_table();
        let k = Intrinsics::XTION;
        let mut frame = top_with_box(&pose, &aim, 0.0);
        for v in 0..k.height {
            for u in 0..k.width {
                let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                let p = pose.position + d * ((0.72 - pose.position.z) / d.z);
                if (p.x - aim.x).abs() < 0.115 && (p.y - aim.y).abs() < 0.165 {
                    frame.data[(v * k.width + u) as usize] = f32::NAN;
                }
            }
        }
        frame
    }

    #[test]
    fn a_lost_flat_object_is_a_flat_hole() {
        // A laptop the sensor lost entirely (a dark 23 x 33 cm top) lies at the aim:
        // counting holes free, the table reads clear; the flat hole blocks its cells.
        let (meta, _, _) = looking_at_a_table();
        let frame = lost_laptop_at_aim();
        let m = measure(&frame, meta, &table_at_aim());
        assert!(m.free_open_m >= 0.4, "{m:?}");
        // The hole blocks its nearest FLAT_HOLE_DEPTH_M (8 cm) along the view across
        // its 0.33 m width, which leaves 0.26 m of the 0.45 m window behind it (0.22 m
        // inside the margins) and 0.11 m before it.
        assert!(m.free_flat_m <= 0.24, "{m:?}");
        assert!(m.free_flat_m >= 0.2, "{m:?}");
    }

    #[test]
    fn a_flat_hole_blocks_the_cells_at_its_near_end() {
        // The same lost laptop, 23 cm along the view, seen from its near side: the
        // bottom of the hole in the frame is its near edge, and only the cells within
        // FLAT_HOLE_DEPTH_M of it are blocked (a silhouette's footprint).
        let (meta, _, aim) = looking_at_a_table();
        let frame = lost_laptop_at_aim();
        let size = [0.45, 0.5];
        let grid = PlaneGrid::build(&frame, meta, size, OBSTACLE_TOP_M, None, None, true)
            .expect("the camera looks down at the table");
        let (x0, y0) = (aim.x - size[0] / 2.0, aim.y - size[1] / 2.0);
        let at = |x: f64, y: f64| {
            let (cx, cy) = (((x - x0) / CELL_M) as usize, ((y - y0) / CELL_M) as usize);
            grid.flat_hole[cy * grid.nx + cx]
        };
        let near = aim.x - 0.115;
        assert!(at(near + 0.03, aim.y), "near end not blocked");
        assert!(at(near + 0.05, aim.y + 0.1), "near end not blocked across");
        assert!(!at(near + 0.15, aim.y), "far end blocked");
        assert!(!at(near - 0.05, aim.y), "table before the hole blocked");
        // Without the flat holes nothing is blocked, as plane_features builds it.
        let plain = PlaneGrid::build(&frame, meta, size, OBSTACLE_TOP_M, None, None, false)
            .expect("the camera looks down at the table");
        assert!(plain.flat_hole.iter().all(|b| !b));
    }

    #[test]
    fn a_hole_near_something_taller_is_no_flat_hole() {
        // Two square holes of 16 x 16 px on the table right of a 15 cm box, each with
        // table on all four sides: the one 8 px from the box lies within
        // FLAT_HOLE_CLEAR_PX of it, the one 80 px away does not.
        let (meta, pose, aim) = looking_at_a_table();
        let k = Intrinsics::XTION;
        let mut frame = top_with_box(&pose, &aim, 0.15);
        let target = meta.target_height_m;
        let point_of = |f: &Metres, u: u32, v: u32| {
            let z = f.data[(v * k.width + u) as usize];
            z.is_finite().then(|| {
                pose.position + pose.pixel_ray(&k, f64::from(u), f64::from(v)) * f64::from(z)
            })
        };
        let box_px: Vec<(u32, u32)> = (0..k.height)
            .flat_map(|v| (0..k.width).map(move |u| (u, v)))
            .filter(|&(u, v)| point_of(&frame, u, v).is_some_and(|p| p.z > target + 0.1))
            .collect();
        let right = box_px
            .iter()
            .map(|p| p.0)
            .max()
            .expect("the box is in view");
        let (top, bottom) = (
            box_px.iter().map(|p| p.1).min().expect("box"),
            box_px.iter().map(|p| p.1).max().expect("box"),
        );
        let mid = ((top + bottom) / 2) & !1;
        let hole = |f: &mut Metres, u0: u32| {
            for v in mid - 8..mid + 8 {
                for u in u0..u0 + 16 {
                    f.data[(v * k.width + u) as usize] = f32::NAN;
                }
            }
        };
        let (close, far) = ((right + 9) & !1, (right + 80) & !1);
        hole(&mut frame, close);
        hole(&mut frame, far);
        let point = |u: u32, v: u32| point_of(&frame, u, v);
        let (flat, _) = flat_holes(&frame, &point, target);
        let hw = k.width.div_ceil(2);
        let at = |u: u32, v: u32| flat[((v / 2) * hw + u / 2) as usize];
        assert!(!at(close + 8, mid), "the hole beside the box is flat");
        assert!(at(far + 8, mid), "the hole clear of the box is not flat");
    }

    #[test]
    fn shadows_and_bands_beside_a_taller_object_are_no_flat_holes() {
        // A 15 cm box at the aim, with the projector's shadow left of it (12 px of the
        // frame in every row it spans) and a lost band of 4 px under it: the holes lie
        // beside something taller, so the flat-hole square equals the open one.
        let (meta, pose, aim) = looking_at_a_table();
        let k = Intrinsics::XTION;
        let clear = measure(&top_with_box(&pose, &aim, 0.15), meta, &table_at_aim());
        let mut frame = top_with_box(&pose, &aim, 0.15);
        let is_box = |f: &Metres, u: u32, v: u32| {
            let z = f.data[(v * k.width + u) as usize];
            let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
            (pose.position + d * f64::from(z)).z > 0.8
        };
        let reference = frame.clone();
        for v in 0..k.height {
            for u in 0..k.width {
                if !is_box(&reference, u, v) {
                    continue;
                }
                for du in 1..=12 {
                    if u >= du && !is_box(&reference, u - du, v) {
                        frame.data[(v * k.width + u - du) as usize] = f32::NAN;
                    }
                }
                for dv in 1..=4 {
                    if v + dv < k.height && !is_box(&reference, u, v + dv) {
                        frame.data[((v + dv) * k.width + u) as usize] = f32::NAN;
                    }
                }
            }
        }
        let m = measure(&frame, meta, &table_at_aim());
        assert!(clear.free_open_m > 0.1, "{clear:?}");
        assert_eq!(m.free_flat_m, m.free_open_m, "{m:?}");
        assert_eq!(m.free_open_m, clear.free_open_m, "{m:?} against {clear:?}");
    }

    #[test]
    fn the_grid_follows_the_front_edge_seen_on_a_table() {
        // The head aims 8 cm short of the area's centre (a tilt error): the table top
        // starts 8 cm beyond where the map puts its front edge; the floor is below.
        let (meta, pose, aim) = looking_at_a_table();
        // The area starts at the front edge: its centre is half its 0.4 m depth beyond.
        let reach = 0.2;
        let edge = aim.x - reach + 0.08;
        let frame = top_over_floor(&pose, |p| p.x >= edge);
        let table = AreaMap {
            furniture: FurnitureKind::Table,
            size_m: [0.4, 0.5],
            clearance_m: f64::INFINITY,
            reach_depth_m: reach,
            side_edges_m: None,
        };
        // Counting unseen cells occupied: on the table the grid moves onto the top and
        // finds the whole area free (0.4 m less the 2 cm margins); as a drawer (whose
        // edge is not read) the window keeps 8 cm of floor.
        let seen = |map: &AreaMap| f64::from(map_features(&frame, meta, map)[10]) * 0.6;
        let on_table = seen(&table);
        let as_drawer = seen(&AreaMap {
            furniture: FurnitureKind::Drawer,
            ..table
        });
        assert!(on_table >= 0.34, "{on_table}");
        assert!(as_drawer <= 0.30, "{as_drawer}");
    }

    #[test]
    fn the_grid_follows_a_side_edge_seen_on_a_table() {
        // The head aims 8 cm to the left of the area's centre (a pan error): the table's
        // left edge, which the map puts at the area's left side, lies 8 cm inside the
        // window; beyond it is the floor.
        let (meta, pose, aim) = looking_at_a_table();
        let (reach, width) = (0.25, 0.4);
        let (front, left) = (aim.x - reach, aim.y + width / 2.0 - 0.08);
        let frame = top_over_floor(&pose, |p| p.x >= front && p.y <= left);
        let table = AreaMap {
            furniture: FurnitureKind::Table,
            size_m: [0.5, width],
            clearance_m: f64::INFINITY,
            reach_depth_m: reach,
            side_edges_m: Some([-1.0, width / 2.0]),
        };
        // Counting unseen cells occupied: with the side edge the window moves onto the
        // top and finds its whole width free (0.4 m less the 2 cm margins); without it,
        // or on a shelf (whose side edges are not read), 8 cm of floor stay in it.
        let seen = |map: &AreaMap| measure(&frame, meta, map).free_seen_m;
        let aligned = seen(&table);
        let unaligned = seen(&AreaMap {
            side_edges_m: None,
            ..table
        });
        let as_shelf = seen(&AreaMap {
            furniture: FurnitureKind::Shelf,
            ..table
        });
        assert!(aligned >= 0.34, "{aligned}");
        assert!(unaligned <= 0.30, "{unaligned}");
        assert!(as_shelf <= 0.30, "{as_shelf}");
    }

    #[test]
    fn a_flat_empty_plane_is_free_and_a_box_on_it_is_not() {
        // A camera 1.1 m up looking 0.6 rad (34 degrees) down at a table top at 0.72 m.
        let k = Intrinsics::XTION;
        let meta = Meta {
            camera_height_m: 1.1,
            target_height_m: 0.72,
            camera_angle_rad: -0.6,
        };
        let pose = CameraPose::from_pan_tilt(Vec3::new(0.0, 0.0, 1.1), 0.0, -0.6);
        let t = (0.72 - 1.1) / pose.forward.z;
        let centre = pose.position + pose.forward * t;
        let render = |with_box: bool| {
            let mut data = vec![f32::NAN; (k.width * k.height) as usize];
            for v in 0..k.height {
                for u in 0..k.width {
                    let d = pose.pixel_ray(&k, f64::from(u), f64::from(v));
                    if d.z >= 0.0 {
                        continue;
                    }
                    let mut z = (0.72 - 1.1) / d.z;
                    if with_box {
                        // A 20 cm tall box top over the centre, 20 cm wide.
                        let zb = (0.92 - 1.1) / d.z;
                        let p = pose.position + d * zb;
                        if (p.x - centre.x).abs() < 0.1 && (p.y - centre.y).abs() < 0.1 {
                            z = zb;
                        }
                    }
                    data[(v * k.width + u) as usize] = z as f32;
                }
            }
            Metres {
                width: k.width,
                height: k.height,
                data,
            }
        };
        let map = AreaMap {
            furniture: FurnitureKind::Table,
            size_m: [0.45, 0.5],
            clearance_m: f64::INFINITY,
            reach_depth_m: 0.3,
            side_edges_m: None,
        };
        let (free, visible) = free_square(&render(false), meta, &map);
        assert!(free > 0.38 && visible > 0.9, "{free} {visible}");
        let (boxed, _) = free_square(&render(true), meta, &map);
        assert!(boxed < 0.2, "{boxed}");
        let v = classify(&render(false), meta, &map, "Put the cup on the table.", "");
        assert_eq!(v.class, Class::A1);
        let v = classify(&render(false), meta, &map, "Put the cup on the shelf.", "");
        assert_eq!(
            v.class,
            Class::A3,
            "another kind named (docs/decisions/0030)"
        );

        // Without the map: the open plane is free in every window, and the box takes
        // the centre of each.
        let open = plane_features(&render(false), meta);
        let boxed = plane_features(&render(true), meta);
        for (i, w) in PLANE_WINDOWS_M.iter().enumerate() {
            let expect = ((w[0].min(w[1]) - 0.04) / 0.6) as f32;
            assert!(
                (open[3 * i] - expect).abs() < 0.02,
                "window {w:?}: {open:?}"
            );
            // Seen cells only: the edges of the view cut the larger windows a little.
            let seen = open[3 * i + 1];
            assert!(
                seen <= open[3 * i] && seen > expect - 0.15,
                "window {w:?}: {open:?}"
            );
            // The shelf's 0.9 m window is wider than the view 0.67 m away (0.74 m).
            let seen = if w[1] > 0.8 { 0.8 } else { 0.95 };
            assert!(
                open[3 * i + 2] > seen,
                "window {w:?} seen {}",
                open[3 * i + 2]
            );
            // The box takes the square unless the strips beside it hold one as large.
            if (w[1] - 0.2) / 2.0 < w[0] - 0.04 {
                assert!(
                    boxed[3 * i] < open[3 * i] - 0.1,
                    "window {w:?}: {} {}",
                    boxed[3 * i],
                    open[3 * i]
                );
            } else {
                assert_eq!(boxed[3 * i], open[3 * i], "window {w:?}");
            }
        }
        // A camera looking up at the plane measures nothing.
        let up = Meta {
            camera_angle_rad: 0.3,
            ..meta
        };
        assert_eq!(plane_features(&render(false), up), [0.0; PLANE_FEATURES]);
    }
}
