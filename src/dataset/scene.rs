//! One observation of one target area: where the robot stands and looks, what clutters
//! the area, and the physical facts the label is computed from (free space, reach).

use serde::{Deserialize, Serialize};

use super::catalog::{Area, Body, Catalog, Material, OBSTACLES, Shape};
use crate::domain::furniture::FurnitureKind;
use crate::domain::rule::EDGE_MARGIN;
use crate::geometry::{CameraPose, Vec3, hsr};
use crate::rng::Rng;

/// An obstacle standing on a surface, in the instance frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placed {
    /// Index into [`OBSTACLES`].
    pub kind: usize,
    pub x: f64,
    pub y: f64,
    /// Height of the surface it stands on.
    pub z: f64,
    pub yaw: f64,
    /// Footprint (x, y) and height, after the per-instance size jitter.
    pub size: [f64; 3],
    pub material: Material,
    /// Whether it stands on the target area (and so counts for free space).
    pub on_area: bool,
}

impl Placed {
    pub fn shape(&self) -> Shape {
        OBSTACLES[self.kind].shape
    }

    /// Whether the point (x, y) of the instance frame lies on its footprint.
    pub fn covers(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.x, y - self.y);
        match self.shape() {
            Shape::Cylinder => dx * dx + dy * dy <= 0.25 * self.size[0] * self.size[0],
            Shape::Box => {
                let (s, c) = self.yaw.sin_cos();
                let lx = c * dx + s * dy;
                let ly = -s * dx + c * dy;
                lx.abs() <= 0.5 * self.size[0] && ly.abs() <= 0.5 * self.size[1]
            }
        }
    }

    /// Corners of the footprint rectangle (a cylinder's bounding square).
    fn corners(&self) -> [(f64, f64); 4] {
        let (s, c) = self.yaw.sin_cos();
        let (hx, hy) = (0.5 * self.size[0], 0.5 * self.size[1]);
        [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
            .map(|(a, b)| (self.x + c * a - s * b, self.y + s * a + c * b))
    }

    /// Separating-axis test of the two footprint rectangles, with a small gap.
    pub fn overlaps(&self, other: &Placed, gap: f64) -> bool {
        let (a, b) = (self.corners(), other.corners());
        for rect in [&a, &b] {
            for k in 0..2 {
                let (p, q) = (rect[k], rect[k + 1]);
                let axis = (q.0 - p.0, q.1 - p.1);
                let len = (axis.0 * axis.0 + axis.1 * axis.1).sqrt();
                let axis = (axis.0 / len, axis.1 / len);
                let proj = |r: &[(f64, f64); 4]| {
                    r.iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), pt| {
                            let d = pt.0 * axis.0 + pt.1 * axis.1;
                            (lo.min(d), hi.max(d))
                        })
                };
                let (alo, ahi) = proj(&a);
                let (blo, bhi) = proj(&b);
                if ahi + gap < blo || bhi + gap < alo {
                    return false;
                }
            }
        }
        true
    }

    /// Axis-aligned bounds (x0, x1, y0, y1) of the footprint.
    pub fn bounds(&self) -> (f64, f64, f64, f64) {
        self.corners().iter().fold(
            (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ),
            |(a, b, c, d), p| (a.min(p.0), b.max(p.0), c.min(p.1), d.max(p.1)),
        )
    }
}

/// How the obstacles are arranged on the area.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    Scattered,
    Clustered,
    AlongBack,
    Rows,
}

/// Where the robot stands and how its head joints are set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotPose {
    /// Distance from the base centre to the front edge of the furniture, m.
    pub standoff: f64,
    /// Lateral offset of the area centre from the robot's axis, m (positive = left).
    pub lateral: f64,
    /// Yaw of the furniture relative to the robot, rad.
    pub furniture_yaw: f64,
    pub arm_lift: f64,
    pub head_pan: f64,
    pub head_tilt: f64,
    pub camera_height: f64,
}

/// A complete scene: one area, its clutter and the robot's viewpoint.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub area: usize,
    pub obstacles: Vec<Placed>,
    pub layout: Layout,
    pub robot: RobotPose,
    /// Position of the back wall behind the furniture (world X), m.
    pub wall_x: f64,
}

/// Free-space grid resolution, m.
pub const CELL: f64 = 0.01;

impl Scene {
    /// Maps a point of the instance frame to the world frame.
    pub fn to_world(&self, cat: &Catalog, x: f64, y: f64, z: f64) -> Vec3 {
        let a = &cat.areas[self.area];
        let (_, acy) = a.centre();
        let (s, c) = self.robot.furniture_yaw.sin_cos();
        // The area's front-centre point (x0, acy) sits at (standoff + x0, lateral).
        let (dx, dy) = (x, y - acy);
        Vec3::new(
            self.robot.standoff + c * dx - s * dy,
            self.robot.lateral + s * dx + c * dy,
            z,
        )
    }

    pub fn camera(&self) -> CameraPose {
        let fwd = hsr::camera_forward_offset(self.robot.head_tilt);
        let (sp, cp) = self.robot.head_pan.sin_cos();
        let pos = Vec3::new(fwd * cp, fwd * sp, self.robot.camera_height);
        CameraPose::from_pan_tilt(pos, self.robot.head_pan, self.robot.head_tilt)
    }

    /// Side of the largest square of free cells on the area, m: the room there is to
    /// set an object down in any orientation. Border cells within [`EDGE_MARGIN`] are
    /// not free, so an area with no obstacles still offers less than its size.
    pub fn largest_free_square(&self, cat: &Catalog) -> f64 {
        let a = &cat.areas[self.area];
        let (sx, sy) = a.size();
        let nx = (sx / CELL).floor() as usize;
        let ny = (sy / CELL).floor() as usize;
        let margin = (EDGE_MARGIN / CELL).round() as usize;
        let on: Vec<&Placed> = self.obstacles.iter().filter(|o| o.on_area).collect();
        let mut best = 0usize;
        let mut prev = vec![0usize; ny + 1];
        let mut cur = vec![0usize; ny + 1];
        for i in 0..nx {
            for j in 0..ny {
                let x = a.x0 + (i as f64 + 0.5) * CELL;
                let y = a.y0 + (j as f64 + 0.5) * CELL;
                let border = i < margin || j < margin || i + margin >= nx || j + margin >= ny;
                let free = !border && !on.iter().any(|o| o.covers(x, y));
                cur[j + 1] = if free {
                    1 + prev[j + 1].min(cur[j]).min(prev[j])
                } else {
                    0
                };
                best = best.max(cur[j + 1]);
            }
            std::mem::swap(&mut prev, &mut cur);
        }
        best as f64 * CELL
    }

    /// Share of the area's surface covered by obstacles standing on it.
    pub fn occupied_fraction(&self, cat: &Catalog) -> f64 {
        let a = &cat.areas[self.area];
        let (sx, sy) = a.size();
        let (nx, ny) = ((sx / CELL) as usize, (sy / CELL) as usize);
        let on: Vec<&Placed> = self.obstacles.iter().filter(|o| o.on_area).collect();
        let mut n = 0usize;
        for i in 0..nx {
            for j in 0..ny {
                let x = a.x0 + (i as f64 + 0.5) * CELL;
                let y = a.y0 + (j as f64 + 0.5) * CELL;
                if on.iter().any(|o| o.covers(x, y)) {
                    n += 1;
                }
            }
        }
        n as f64 / (nx * ny).max(1) as f64
    }
}

/// Draws the robot's viewpoint for an area: a plausible standing distance, the arm
/// lifted more for high areas, and the head aimed at the area's centre with the small
/// errors a real controller leaves.
pub fn sample_robot(cat: &Catalog, area: &Area, rng: &mut Rng) -> RobotPose {
    let inst = &cat.instances[area.instance];
    let standoff = match inst.kind {
        FurnitureKind::Table | FurnitureKind::Desk => rng.range(0.40, 0.60),
        // To see into an open drawer the robot looks down from high up, close, but not
        // so close to a high drawer that its face falls inside the 0.45 m minimum range.
        FurnitureKind::Drawer => 0.26 + 0.3 * (area.height - 0.2).max(0.0) + rng.range(0.0, 0.1),
        FurnitureKind::Shelf => rng.range(0.45, 0.75),
    };
    let lateral = 0.06 * rng.normal();
    let furniture_yaw = 0.05 * rng.normal();
    let arm_lift = match inst.kind {
        FurnitureKind::Drawer => rng.range(0.45, hsr::ARM_LIFT_MAX),
        _ => 0.69 * (area.height - 0.35) / 1.1 + 0.08 * rng.normal(),
    }
    .clamp(hsr::ARM_LIFT_MIN, hsr::ARM_LIFT_MAX);
    // Aim at the area's centre: on a table's far row it lies beyond the near row
    // (x0 > 0), not half the area's depth past the front edge.
    let ahead = standoff + area.centre().0;
    // Aim: the camera height depends on the tilt, so iterate to a fixed point.
    let mut tilt = -0.6;
    for _ in 0..4 {
        let h = hsr::camera_height(arm_lift, tilt);
        let dist = ahead - hsr::camera_forward_offset(tilt);
        tilt = -(h - area.height).atan2(dist.max(0.05));
    }
    let head_tilt = (tilt + 0.04 * rng.normal()).clamp(hsr::HEAD_TILT_MIN, hsr::HEAD_TILT_MAX);
    let head_pan = (lateral / ahead).atan() + 0.04 * rng.normal();
    RobotPose {
        standoff,
        lateral,
        furniture_yaw,
        arm_lift,
        head_pan,
        head_tilt,
        camera_height: hsr::camera_height(arm_lift, head_tilt),
    }
}

/// Draws `count` obstacles onto the area in the given layout (fewer where they do not
/// fit), plus a few more elsewhere on the same furniture that the camera also sees.
pub fn sample_obstacles(
    cat: &Catalog,
    area: &Area,
    count: usize,
    layout: Layout,
    rng: &mut Rng,
) -> Vec<Placed> {
    let inst = &cat.instances[area.instance];
    let mut placed: Vec<Placed> = Vec::new();
    let (_, ay) = area.centre();
    let (sx, sy) = area.size();
    let cluster = (rng.range(area.x0, area.x1), rng.range(area.y0, area.y1));
    let row_n = 1 + rng.below(3);
    for n in 0..count {
        for _attempt in 0..40 {
            let kind = rng.below(OBSTACLES.len());
            let k = &OBSTACLES[kind];
            let j = 1.0 + k.size_jitter * (2.0 * rng.uniform() - 1.0);
            let mut size = [k.size[0] * j, k.size[1] * j, k.size[2] * j];
            if k.shape == Shape::Cylinder {
                size[1] = size[0];
            }
            // Nothing taller than the space under the next board fits on a shelf.
            if size[2] > area.clearance - 0.02 {
                continue;
            }
            let (x, y) = match layout {
                Layout::Scattered => (rng.range(area.x0, area.x1), rng.range(area.y0, area.y1)),
                Layout::Clustered => (
                    cluster.0 + 0.10 * rng.normal(),
                    cluster.1 + 0.10 * rng.normal(),
                ),
                Layout::AlongBack => (
                    area.x1 - 0.5 * size[0].max(size[1]) - 0.15 * rng.uniform().powi(2) * sx,
                    rng.range(area.y0, area.y1),
                ),
                Layout::Rows => {
                    let r = (n % row_n) as f64;
                    let x = area.x0 + sx * (r + 0.5) / row_n as f64 + 0.02 * rng.normal();
                    (x, ay + sy * (rng.uniform() - 0.5))
                }
            };
            let yaw = if rng.chance(0.5) {
                *rng.pick(&[0.0, std::f64::consts::FRAC_PI_2])
            } else {
                rng.range(-1.6, 1.6)
            };
            let cand = Placed {
                kind,
                x,
                y,
                z: area.height,
                yaw,
                size,
                material: k.material,
                on_area: true,
            };
            let (bx0, bx1, by0, by1) = cand.bounds();
            // Tops of tables and desks are one surface, so clutter may reach over the
            // area's border but not over the furniture's edge; drawers and shelves have
            // walls, so there everything stays inside.
            let (lx0, lx1, ly0, ly1) = match inst.kind {
                FurnitureKind::Table | FurnitureKind::Desk => {
                    (0.0, inst.depth, -inst.width / 2.0, inst.width / 2.0)
                }
                _ => (area.x0, area.x1, area.y0, area.y1),
            };
            if bx0 < lx0 || bx1 > lx1 || by0 < ly0 || by1 > ly1 {
                continue;
            }
            if !(area.x0..area.x1).contains(&x) || !(area.y0..area.y1).contains(&y) {
                continue;
            }
            if placed.iter().any(|p| p.overlaps(&cand, 0.005)) {
                continue;
            }
            placed.push(cand);
            break;
        }
    }
    // Clutter elsewhere on the same top (tables, desks) or on other shelf levels.
    let extra = rng.below(4);
    for _ in 0..extra {
        let kind = rng.below(OBSTACLES.len());
        let k = &OBSTACLES[kind];
        let mut size = k.size;
        if k.shape == Shape::Cylinder {
            size[1] = size[0];
        }
        let (x, y, z) = match inst.body {
            Body::Legs { .. } | Body::Panels { .. } => (
                rng.range(0.1, inst.depth - 0.1),
                rng.range(-inst.width / 2.0 + 0.1, inst.width / 2.0 - 0.1),
                area.height,
            ),
            Body::Boards {
                levels, n_levels, ..
            } => {
                let lv = levels[rng.below(n_levels)];
                (
                    rng.range(0.1, inst.depth - 0.1),
                    rng.range(-inst.width / 2.0 + 0.1, inst.width / 2.0 - 0.1),
                    lv,
                )
            }
            Body::OpenDrawer { .. } => continue,
        };
        let cand = Placed {
            kind,
            x,
            y,
            z,
            yaw: rng.range(-1.6, 1.6),
            size,
            material: k.material,
            on_area: false,
        };
        let (bx0, bx1, by0, by1) = cand.bounds();
        let same_surface = (z - area.height).abs() < 1e-9;
        let touches_area = bx1 > area.x0 && bx0 < area.x1 && by1 > area.y0 && by0 < area.y1;
        if same_surface && touches_area {
            continue; // only clutter off the area may stand outside the free-space count
        }
        if !same_surface && z < area.height && z + size[2] > area.height - 0.03 {
            continue; // would poke through the area's own board
        }
        if bx0 < 0.0 || bx1 > inst.depth || by0 < -inst.width / 2.0 || by1 > inst.width / 2.0 {
            continue;
        }
        if placed
            .iter()
            .any(|p| p.overlaps(&cand, 0.005) && (p.z - z).abs() < 1e-9)
        {
            continue;
        }
        placed.push(cand);
    }
    placed
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene_with(obstacles: Vec<Placed>) -> (Catalog, Scene) {
        let cat = Catalog::paper();
        let area = cat
            .areas
            .iter()
            .position(|a| a.id == "desk-1/left")
            .expect("area");
        let mut rng = Rng::new(1);
        let robot = sample_robot(&cat, &cat.areas[area], &mut rng);
        let scene = Scene {
            area,
            obstacles,
            layout: Layout::Scattered,
            robot,
            wall_x: 3.0,
        };
        (cat, scene)
    }

    fn block(x: f64, y: f64, sx: f64, sy: f64) -> Placed {
        Placed {
            kind: 0,
            x,
            y,
            z: 0.7,
            yaw: 0.0,
            size: [sx, sy, 0.1],
            material: Material::Matte,
            on_area: true,
        }
    }

    #[test]
    fn empty_area_free_square_is_short_side_less_margins() {
        let (cat, scene) = scene_with(vec![]);
        let a = &cat.areas[scene.area];
        let (sx, sy) = a.size();
        let expect = sx.min(sy) - 2.0 * EDGE_MARGIN;
        let got = scene.largest_free_square(&cat);
        assert!(
            (got - expect).abs() <= 0.015,
            "got {got}, expected {expect}"
        );
        assert_eq!(scene.occupied_fraction(&cat), 0.0);
    }

    #[test]
    fn an_obstacle_in_the_middle_shrinks_the_free_square() {
        // desk-1/left: x in [0, 0.6], y in [0, 0.6]; a 20 cm block in the centre
        // leaves at most the 20 cm bands around it (minus margins).
        let (cat, scene) = scene_with(vec![block(0.3, 0.3, 0.2, 0.2)]);
        let got = scene.largest_free_square(&cat);
        assert!((0.17..=0.21).contains(&got), "{got}");
        let occ = scene.occupied_fraction(&cat);
        assert!((occ - 0.04 / 0.36).abs() < 0.01, "{occ}");
    }

    #[test]
    fn separating_axis_overlap() {
        let a = block(0.0, 0.0, 0.2, 0.2);
        assert!(a.overlaps(&block(0.15, 0.0, 0.2, 0.2), 0.0));
        assert!(!a.overlaps(&block(0.25, 0.0, 0.2, 0.2), 0.0));
        assert!(!a.overlaps(&block(0.23, 0.0, 0.2, 0.2), 0.0));
        let mut r = block(0.23, 0.0, 0.2, 0.2);
        r.yaw = std::f64::consts::FRAC_PI_4; // the rotated corner reaches x = 0.089
        assert!(a.overlaps(&r, 0.0));
    }

    #[test]
    fn sampled_obstacles_do_not_overlap_and_stay_on_the_area() {
        let cat = Catalog::paper();
        let mut rng = Rng::new(9);
        for (i, area) in cat.areas.iter().enumerate() {
            for layout in [
                Layout::Scattered,
                Layout::Clustered,
                Layout::AlongBack,
                Layout::Rows,
            ] {
                let obs = sample_obstacles(&cat, area, 10, layout, &mut rng);
                let on: Vec<_> = obs.iter().filter(|o| o.on_area).collect();
                for (a, p) in on.iter().enumerate() {
                    assert!(p.x >= area.x0 && p.x <= area.x1, "{} {i}", area.id);
                    assert!(p.size[2] < area.clearance);
                    for q in &on[a + 1..] {
                        assert!(!p.overlaps(q, 0.0), "{}", area.id);
                    }
                }
            }
        }
    }

    #[test]
    fn robot_looks_at_the_area() {
        let cat = Catalog::paper();
        let mut rng = Rng::new(4);
        for (i, area) in cat.areas.iter().enumerate() {
            let robot = sample_robot(&cat, area, &mut rng);
            let scene = Scene {
                area: i,
                obstacles: vec![],
                layout: Layout::Scattered,
                robot,
                wall_x: 3.0,
            };
            let (cx, cy) = area.centre();
            let p = scene.to_world(&cat, cx, cy, area.height);
            let k = crate::geometry::Intrinsics::XTION;
            let (u, v, _) = scene.camera().project(&k, &p).expect("in front");
            assert!(
                (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
                "{} {u} {v}",
                area.id
            );
            assert!((0.9..1.40).contains(&robot.camera_height));
        }
    }
}
