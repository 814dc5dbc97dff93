//! Ray casting of a scene through the Xtion's pinhole camera.
//!
//! The scene is a handful of primitives (yawed boxes, vertical cylinders, the floor
//! and the back wall). Each primitive's screen-space bounds are computed once, so a
//! pixel only tests the few primitives that can cover it; that is what lets 307,200
//! rays (and as many projector-shadow rays) per image run in a few milliseconds.

use super::catalog::{Body, Catalog, Material, Shape};
use super::scene::Scene;
use crate::geometry::{CameraPose, Intrinsics, Vec3};

#[derive(Debug, Clone, Copy)]
enum Solid {
    /// A box of half extents `half` around `centre`, turned about Z by the angle
    /// whose sine and cosine are given (precomputed: this is tested per ray).
    Box {
        centre: Vec3,
        half: Vec3,
        sin: f64,
        cos: f64,
    },
    /// A vertical cylinder.
    Cylinder {
        x: f64,
        y: f64,
        r: f64,
        z0: f64,
        z1: f64,
    },
    /// The plane Z = 0, seen from above.
    Floor,
    /// The plane X = x, seen from the robot's side.
    Wall { x: f64 },
}

#[derive(Debug, Clone, Copy)]
struct Prim {
    solid: Solid,
    material: Material,
    /// Screen bounds (u0, u1, v0, v1), conservative.
    screen: [f64; 4],
    /// Smallest camera depth of its bounding corners (0 when unbounded): a primitive
    /// can only shadow points farther than this.
    z_near: f64,
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter along the depth-normalised direction: the depth z of the point.
    pub z: f64,
    pub point: Vec3,
    /// Unit normal facing the ray.
    pub normal: Vec3,
    pub material: Material,
    /// Index of the primitive, to tell objects apart at edges.
    pub prim: u16,
}

/// Candidate primitives of one image row.
pub struct Row {
    camera: Vec<u16>,
    shadow: Vec<u16>,
}

impl Row {
    pub fn camera(&self) -> &[u16] {
        &self.camera
    }
    pub fn shadow(&self) -> &[u16] {
        &self.shadow
    }
}

/// A scene prepared for casting from one camera.
pub struct Renderer {
    prims: Vec<Prim>,
    /// Primitive indices by increasing `z_near`.
    nearest_first: Vec<u16>,
    pub camera: CameraPose,
    pub k: Intrinsics,
    /// The structured-light projector's centre (the camera's right, 75 mm).
    pub projector: Vec3,
}

/// Horizontal margin (px) by which primitives are widened for projector-shadow rays:
/// an occluder at 0.3 m shifts by f * b / z = 143 px between projector and camera.
const SHADOW_MARGIN_PX: f64 = 150.0;

impl Renderer {
    pub fn new(cat: &Catalog, scene: &Scene, k: Intrinsics, baseline: f64) -> Self {
        let camera = scene.camera();
        let mut prims = Vec::new();
        let mut add = |solid: Solid, material: Material| {
            prims.push(Prim {
                solid,
                material,
                screen: [
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                ],
                z_near: 0.0,
            })
        };
        add(Solid::Floor, Material::Matte);
        add(Solid::Wall { x: scene.wall_x }, Material::Matte);
        let area = &cat.areas[scene.area];
        let inst = &cat.instances[area.instance];
        let yaw = scene.robot.furniture_yaw;
        let (w, d) = (inst.width, inst.depth);
        let m = inst.material;
        // A box given by its instance-frame extents.
        let mut boxed = |x0: f64, x1: f64, y0: f64, y1: f64, z0: f64, z1: f64, mat| {
            let c = scene.to_world(cat, 0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1));
            add(
                Solid::Box {
                    centre: c,
                    half: Vec3::new(0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * (z1 - z0)),
                    sin: yaw.sin(),
                    cos: yaw.cos(),
                },
                mat,
            );
        };
        match inst.body {
            Body::Legs { leg } => {
                let h = area.height;
                boxed(0.0, d, -w / 2.0, w / 2.0, h - 0.03, h, m);
                for (x, y) in [
                    (0.0, -w / 2.0),
                    (d - leg, -w / 2.0),
                    (0.0, w / 2.0 - leg),
                    (d - leg, w / 2.0 - leg),
                ] {
                    boxed(x, x + leg, y, y + leg, 0.0, h - 0.03, m);
                }
            }
            Body::Panels { panel } => {
                let h = area.height;
                boxed(0.0, d, -w / 2.0, w / 2.0, h - 0.03, h, m);
                boxed(0.03, d, -w / 2.0, -w / 2.0 + panel, 0.0, h - 0.03, m);
                boxed(0.03, d, w / 2.0 - panel, w / 2.0, 0.0, h - 0.03, m);
                boxed(d - 0.03, d - 0.01, -w / 2.0, w / 2.0, 0.25, h - 0.03, m);
            }
            Body::OpenDrawer {
                wall_height,
                pulled_out,
                cabinet_height,
            } => {
                let f = area.height;
                let t = 0.015;
                boxed(
                    pulled_out,
                    pulled_out + d,
                    -w / 2.0 - 0.02,
                    w / 2.0 + 0.02,
                    0.0,
                    cabinet_height,
                    m,
                );
                boxed(0.0, pulled_out, -w / 2.0, w / 2.0, f - t, f, m); // drawer floor
                boxed(
                    -0.02,
                    0.0,
                    -w / 2.0 - 0.015,
                    w / 2.0 + 0.015,
                    f - 0.04,
                    f + wall_height + 0.02,
                    m,
                ); // face
                boxed(
                    0.0,
                    pulled_out,
                    -w / 2.0,
                    -w / 2.0 + t,
                    f,
                    f + wall_height,
                    m,
                );
                boxed(0.0, pulled_out, w / 2.0 - t, w / 2.0, f, f + wall_height, m);
            }
            Body::Boards {
                levels,
                n_levels,
                top,
                board,
            } => {
                let side = 0.02;
                boxed(0.0, d, -w / 2.0, -w / 2.0 + side, 0.0, top + board, m);
                boxed(0.0, d, w / 2.0 - side, w / 2.0, 0.0, top + board, m);
                boxed(d - 0.015, d, -w / 2.0, w / 2.0, 0.0, top + board, m);
                boxed(0.0, d, -w / 2.0, w / 2.0, top, top + board, m);
                for &lv in &levels[..n_levels] {
                    boxed(
                        0.0,
                        d - 0.015,
                        -w / 2.0 + side,
                        w / 2.0 - side,
                        lv - board,
                        lv,
                        m,
                    );
                }
            }
        }
        for o in &scene.obstacles {
            let c = scene.to_world(cat, o.x, o.y, o.z + 0.5 * o.size[2]);
            match o.shape() {
                Shape::Box => add(
                    Solid::Box {
                        centre: c,
                        half: Vec3::new(0.5 * o.size[0], 0.5 * o.size[1], 0.5 * o.size[2]),
                        sin: (yaw + o.yaw).sin(),
                        cos: (yaw + o.yaw).cos(),
                    },
                    o.material,
                ),
                Shape::Cylinder => add(
                    Solid::Cylinder {
                        x: c.x,
                        y: c.y,
                        r: 0.5 * o.size[0],
                        z0: o.z,
                        z1: o.z + o.size[2],
                    },
                    o.material,
                ),
            }
        }
        // Rays through the image corners (and the jitter margin) bound every ray's
        // direction: a plane's nearest depth in view is reached along one of them.
        let corner_rays: Vec<Vec3> = [(-3.0, -3.0), (-3.0, 1.0), (1.0, -3.0), (1.0, 1.0)]
            .iter()
            .map(|&(a, b)| {
                let u = if a < 0.0 { a } else { f64::from(k.width) + 2.0 };
                let v = if b < 0.0 {
                    b
                } else {
                    f64::from(k.height) + 2.0
                };
                camera.pixel_ray(&k, u, v)
            })
            .collect();
        for p in prims.iter_mut() {
            (p.screen, p.z_near) = screen_bounds(&p.solid, &camera, &k);
            p.z_near = match p.solid {
                Solid::Floor => plane_near(camera.position.z, corner_rays.iter().map(|d| -d.z)),
                Solid::Wall { x } => {
                    plane_near(x - camera.position.x, corner_rays.iter().map(|d| d.x))
                }
                _ => p.z_near,
            };
        }
        let projector = camera.position + camera.right * baseline;
        // Nearest first, so that a ray can stop once the next primitive cannot be
        // nearer than what it already hit.
        let mut nearest_first: Vec<u16> = (0..prims.len() as u16).collect();
        nearest_first.sort_by(|a, b| {
            prims[*a as usize]
                .z_near
                .total_cmp(&prims[*b as usize].z_near)
                .then(a.cmp(b))
        });
        Self {
            prims,
            nearest_first,
            camera,
            k,
            projector,
        }
    }

    /// The primitives that may be hit near image row `v` (within the bounds' margin),
    /// for camera rays and for projector rays: a row's pixels then test only these.
    pub fn row(&self, v: f64) -> Row {
        let camera: Vec<u16> = self
            .nearest_first
            .iter()
            .copied()
            .filter(|&i| {
                let s = &self.prims[i as usize].screen;
                v + 1.0 >= s[2] && v - 1.0 <= s[3]
            })
            .collect();
        // The floor and the wall bound the scene from below and behind: they never
        // stand between the projector and a visible point.
        let shadow = camera
            .iter()
            .copied()
            .filter(|&i| {
                !matches!(
                    self.prims[i as usize].solid,
                    Solid::Floor | Solid::Wall { .. }
                )
            })
            .collect();
        Row { camera, shadow }
    }

    /// Casts the ray through (sub)pixel (u, v); `skip` ignores one primitive (to see
    /// through a transparent object).
    pub fn cast(&self, u: f64, v: f64, skip: Option<u16>) -> Option<Hit> {
        self.cast_among(&self.nearest_first, u, v, skip)
    }

    /// [`Renderer::cast`] restricted to the primitives of a [`Row`] (in its order,
    /// nearest first: the search stops at the first that cannot be nearer).
    pub fn cast_among(&self, cands: &[u16], u: f64, v: f64, skip: Option<u16>) -> Option<Hit> {
        let dir = self.camera.pixel_ray(&self.k, u, v);
        let o = self.camera.position;
        let mut best: Option<(f64, Vec3, usize)> = None;
        for &ci in cands {
            let i = ci as usize;
            let p = &self.prims[i];
            if best.is_some_and(|b| p.z_near > b.0) {
                break;
            }
            let s = &p.screen;
            if u < s[0] || u > s[1] || v < s[2] || v > s[3] || skip == Some(i as u16) {
                continue;
            }
            if let Some((t, n)) = intersect(&p.solid, &o, &dir)
                && t > 1e-4
                && best.is_none_or(|b| t < b.0)
            {
                best = Some((t, n, i));
            }
        }
        best.map(|(t, n, i)| {
            let n = if n.dot(&dir) > 0.0 { -n } else { n };
            Hit {
                z: t,
                point: o + dir * t,
                normal: n,
                material: self.prims[i].material,
                prim: i as u16,
            }
        })
    }

    /// Whether `point` (seen at pixel u, v) is hidden from the projector, i.e. in the
    /// shadow of something nearer: structured light then has no pattern to match.
    pub fn in_projector_shadow(
        &self,
        cands: &[u16],
        point: &Vec3,
        u: f64,
        v: f64,
        own: u16,
    ) -> bool {
        let dir = point - self.projector;
        let z = (point - self.camera.position).dot(&self.camera.forward);
        for &i in cands {
            let p = &self.prims[i as usize];
            let s = &p.screen;
            // An occluder lies between the point and the projector, which is on the
            // camera's right: nearer than the point, and at or right of it in the image.
            if i == own
                || p.z_near >= z
                || v < s[2]
                || v > s[3]
                || u > s[1] + 3.0
                || u < s[0] - SHADOW_MARGIN_PX
            {
                continue;
            }
            if let Some((t, _)) = intersect(&p.solid, &self.projector, &dir)
                && t > 1e-6
                && t < 1.0 - 1e-3
            {
                return true;
            }
        }
        false
    }

    /// Depth of the scene without any sensor effects, m (0 for no surface).
    #[cfg(test)]
    pub fn ideal_depth(&self) -> Vec<f32> {
        let k = self.k;
        let mut out = vec![0.0f32; k.pixels()];
        for v in 0..k.height {
            let row = self.row(f64::from(v));
            for u in 0..k.width {
                if let Some(h) = self.cast_among(row.camera(), f64::from(u), f64::from(v), None) {
                    out[(v * k.width + u) as usize] = h.z as f32;
                }
            }
        }
        out
    }
}

/// Share of the target area whose content the camera sees: for cells of 2 cm, the
/// top of whatever stands there (the surface or an obstacle on it) must be inside the
/// image and the first thing its ray meets. Shelf levels seen from above, drawers
/// seen from the side and areas behind tall clutter score low. The label rule does not
/// judge the free space of an area mostly out of view (`domain::rule::MIN_VISIBLE`).
pub fn area_visible_fraction(cat: &Catalog, scene: &Scene, r: &Renderer) -> f64 {
    let a = &cat.areas[scene.area];
    let step = 0.02;
    let (nx, ny) = (
        ((a.x1 - a.x0) / step) as usize,
        ((a.y1 - a.y0) / step) as usize,
    );
    let (mut seen, mut total) = (0usize, 0usize);
    for i in 0..nx {
        for j in 0..ny {
            let x = a.x0 + (i as f64 + 0.5) * step;
            let y = a.y0 + (j as f64 + 0.5) * step;
            let top = scene
                .obstacles
                .iter()
                .filter(|o| o.on_area && o.covers(x, y))
                .map(|o| o.z + o.size[2])
                .fold(a.height, f64::max);
            total += 1;
            let p = scene.to_world(cat, x, y, top);
            let Some((u, v, z)) = r.camera.project(&r.k, &p) else {
                continue;
            };
            if u < 0.0 || v < 0.0 || u >= f64::from(r.k.width) || v >= f64::from(r.k.height) {
                continue;
            }
            if let Some(hit) = r.cast(u, v, None)
                && hit.z >= z - 0.01
            {
                seen += 1;
            }
        }
    }
    seen as f64 / total.max(1) as f64
}

/// What an ideal observer of this frame could know of the free square: its side (m)
/// with every cell the camera does not see counted occupied, and with every unseen
/// cell counted free (only obstacles whose top is seen block). The label's
/// `largest_free_square` lies between the two; where they differ, the frame does not
/// show the answer. Same cells and margin as the label, the visibility test of
/// [`area_visible_fraction`]. Recorded for the ceiling of image-based models; no
/// input or label reads it.
pub fn free_square_in_view(cat: &Catalog, scene: &Scene, r: &Renderer) -> [f64; 2] {
    use super::scene::CELL;
    use crate::domain::rule::EDGE_MARGIN;
    let a = &cat.areas[scene.area];
    let (sx, sy) = a.size();
    let (nx, ny) = ((sx / CELL).floor() as usize, (sy / CELL).floor() as usize);
    let margin = (EDGE_MARGIN / CELL).round() as usize;
    let on: Vec<_> = scene.obstacles.iter().filter(|o| o.on_area).collect();
    // Per cell: covered by an obstacle, and seen (the top of what stands there is the
    // first thing its pixel's ray meets).
    let mut covered = vec![false; nx * ny];
    let mut seen = vec![false; nx * ny];
    for i in 0..nx {
        for j in 0..ny {
            let x = a.x0 + (i as f64 + 0.5) * CELL;
            let y = a.y0 + (j as f64 + 0.5) * CELL;
            let mut top = a.height;
            for o in &on {
                if o.covers(x, y) {
                    covered[i * ny + j] = true;
                    top = top.max(o.z + o.size[2]);
                }
            }
            let p = scene.to_world(cat, x, y, top);
            let Some((u, v, z)) = r.camera.project(&r.k, &p) else {
                continue;
            };
            if u < 0.0 || v < 0.0 || u >= f64::from(r.k.width) || v >= f64::from(r.k.height) {
                continue;
            }
            seen[i * ny + j] = r.cast(u, v, None).is_some_and(|hit| hit.z >= z - 0.01);
        }
    }
    let square = |free: &dyn Fn(usize) -> bool| {
        let mut best = 0usize;
        let mut prev = vec![0usize; ny + 1];
        let mut cur = vec![0usize; ny + 1];
        for i in 0..nx {
            for j in 0..ny {
                let border = i < margin || j < margin || i + margin >= nx || j + margin >= ny;
                cur[j + 1] = if !border && free(i * ny + j) {
                    1 + prev[j + 1].min(cur[j]).min(prev[j])
                } else {
                    0
                };
                best = best.max(cur[j + 1]);
            }
            std::mem::swap(&mut prev, &mut cur);
        }
        best as f64 * CELL
    };
    [
        square(&|c| seen[c] && !covered[c]),
        square(&|c| !(seen[c] && covered[c])),
    ]
}

/// Conservative pixel bounds of a solid and its nearest corner depth; unbounded when
/// any corner is behind the camera.
fn screen_bounds(s: &Solid, cam: &CameraPose, k: &Intrinsics) -> ([f64; 4], f64) {
    let all = (
        [
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
        ],
        0.0,
    );
    let corners: Vec<Vec3> = match *s {
        Solid::Box {
            centre,
            half,
            sin: sn,
            cos: cs,
        } => {
            let mut v = Vec::with_capacity(8);
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for sz in [-1.0, 1.0] {
                        let (lx, ly) = (sx * half.x, sy * half.y);
                        v.push(
                            centre + Vec3::new(cs * lx - sn * ly, sn * lx + cs * ly, sz * half.z),
                        );
                    }
                }
            }
            v
        }
        Solid::Cylinder { x, y, r, z0, z1 } => {
            let mut v = Vec::with_capacity(8);
            for sx in [-1.0, 1.0] {
                for sy in [-1.0, 1.0] {
                    for z in [z0, z1] {
                        v.push(Vec3::new(x + sx * r, y + sy * r, z));
                    }
                }
            }
            v
        }
        Solid::Floor | Solid::Wall { .. } => return all,
    };
    let mut b = [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut z_near = f64::INFINITY;
    for c in &corners {
        let d = c - cam.position;
        if d.dot(&cam.forward) < 0.02 {
            return all;
        }
        let Some((u, v, z)) = cam.project(k, c) else {
            return all;
        };
        b = [b[0].min(u), b[1].max(u), b[2].min(v), b[3].max(v)];
        z_near = z_near.min(z);
    }
    // Sub-pixel jitter of the rays must not fall outside the bounds.
    ([b[0] - 3.0, b[1] + 3.0, b[2] - 3.0, b[3] + 3.0], z_near)
}

/// Nearest depth at which rays whose component towards a plane lies in `towards`
/// (one per corner ray) can meet a plane `gap` away; infinite when none reaches it.
fn plane_near(gap: f64, towards: impl Iterator<Item = f64>) -> f64 {
    let best = towards.fold(0.0f64, f64::max);
    if gap <= 0.0 {
        0.0
    } else if best <= 1e-12 {
        f64::INFINITY
    } else {
        gap / best
    }
}

/// Ray `o + t d` against a solid: the smallest t > 0 and the outward normal there.
fn intersect(s: &Solid, o: &Vec3, d: &Vec3) -> Option<(f64, Vec3)> {
    match *s {
        Solid::Floor => {
            if d.z >= -1e-12 || o.z <= 0.0 {
                return None;
            }
            Some((-o.z / d.z, Vec3::new(0.0, 0.0, 1.0)))
        }
        Solid::Wall { x } => {
            if d.x <= 1e-12 || o.x >= x {
                return None;
            }
            Some(((x - o.x) / d.x, Vec3::new(-1.0, 0.0, 0.0)))
        }
        Solid::Box {
            centre,
            half,
            sin: sn,
            cos: cs,
        } => {
            // Into the box frame: rotate by -yaw about Z.
            let p = o - centre;
            let lo = Vec3::new(cs * p.x + sn * p.y, -sn * p.x + cs * p.y, p.z);
            let ld = Vec3::new(cs * d.x + sn * d.y, -sn * d.x + cs * d.y, d.z);
            let (mut tmin, mut tmax) = (f64::NEG_INFINITY, f64::INFINITY);
            let mut axis = 0usize;
            let mut sign = 1.0;
            for a in 0..3 {
                if ld[a].abs() < 1e-12 {
                    if lo[a].abs() > half[a] {
                        return None;
                    }
                    continue;
                }
                let inv = 1.0 / ld[a];
                let mut t0 = (-half[a] - lo[a]) * inv;
                let mut t1 = (half[a] - lo[a]) * inv;
                let mut sg = -1.0;
                if t0 > t1 {
                    std::mem::swap(&mut t0, &mut t1);
                    sg = 1.0;
                }
                if t0 > tmin {
                    tmin = t0;
                    axis = a;
                    sign = sg;
                }
                tmax = tmax.min(t1);
                if tmin > tmax {
                    return None;
                }
            }
            if tmin <= 0.0 {
                return None; // camera inside the box: nothing sensible to see
            }
            let mut ln = Vec3::zeros();
            ln[axis] = sign;
            let n = Vec3::new(cs * ln.x - sn * ln.y, sn * ln.x + cs * ln.y, ln.z);
            Some((tmin, n))
        }
        Solid::Cylinder { x, y, r, z0, z1 } => {
            let mut best: Option<(f64, Vec3)> = None;
            let (px, py) = (o.x - x, o.y - y);
            let a = d.x * d.x + d.y * d.y;
            if a > 1e-12 {
                let b = 2.0 * (px * d.x + py * d.y);
                let c = px * px + py * py - r * r;
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / (2.0 * a);
                    let z = o.z + t * d.z;
                    if t > 0.0 && z >= z0 && z <= z1 {
                        let hp = Vec3::new(px + t * d.x, py + t * d.y, 0.0) / r;
                        best = Some((t, hp));
                    }
                }
            }
            for (zc, nz) in [(z1, 1.0), (z0, -1.0)] {
                if d.z.abs() > 1e-12 {
                    let t = (zc - o.z) / d.z;
                    let (hx, hy) = (px + t * d.x, py + t * d.y);
                    if t > 0.0 && hx * hx + hy * hy <= r * r && best.is_none_or(|b| t < b.0) {
                        best = Some((t, Vec3::new(0.0, 0.0, nz)));
                    }
                }
            }
            best
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::scene::{Layout, Placed, RobotPose};

    fn desk_scene(obstacles: Vec<Placed>) -> (Catalog, Scene) {
        let cat = Catalog::paper();
        let area = cat
            .areas
            .iter()
            .position(|a| a.id == "desk-1/left")
            .expect("area");
        let robot = RobotPose {
            standoff: 0.45,
            lateral: 0.0,
            furniture_yaw: 0.0,
            arm_lift: 0.1,
            head_pan: 0.0,
            head_tilt: -0.7,
            camera_height: crate::geometry::hsr::camera_height(0.1, -0.7),
        };
        let scene = Scene {
            area,
            obstacles,
            layout: Layout::Scattered,
            robot,
            wall_x: 2.5,
        };
        (cat, scene)
    }

    #[test]
    fn desk_top_is_rendered_at_its_height() {
        let (cat, scene) = desk_scene(vec![]);
        let r = Renderer::new(&cat, &scene, Intrinsics::XTION, 0.075);
        let a = &cat.areas[scene.area];
        let (cx, cy) = a.centre();
        let p = scene.to_world(&cat, cx, cy, a.height);
        let (u, v, z) = r.camera.project(&r.k, &p).expect("visible");
        let hit = r.cast(u, v, None).expect("hits the desk");
        assert!((hit.z - z).abs() < 1e-6, "{} vs {z}", hit.z);
        assert!((hit.point.z - a.height).abs() < 1e-6);
        assert!(hit.normal.z > 0.99, "the top faces up");
    }

    #[test]
    fn an_obstacle_rises_above_the_surface_and_casts_a_projector_shadow() {
        let (cat, scene0) = desk_scene(vec![]);
        let a = cat.areas[scene0.area].clone();
        let (cx, cy) = a.centre();
        let box_ = Placed {
            kind: 0,
            x: cx,
            y: cy,
            z: a.height,
            yaw: 0.0,
            size: [0.1, 0.1, 0.25],
            material: Material::Matte,
            on_area: true,
        };
        let (_, scene) = desk_scene(vec![box_]);
        let r = Renderer::new(&cat, &scene, Intrinsics::XTION, 0.075);
        let top = scene.to_world(&cat, cx, cy, a.height + 0.25);
        let (u, v, _) = r.camera.project(&r.k, &top).expect("visible");
        let hit = r.cast(u, v + 2.0, None).expect("hits");
        assert!(
            (hit.point.z - (a.height + 0.25)).abs() < 0.02,
            "{:?}",
            hit.point
        );
        // Left of the box on the desk: shadowed for a projector on the right.
        let mut shadowed = 0;
        for du in 1..40 {
            let uu = u - 0.05 * 570.3 / hit.z - f64::from(du);
            if let Some(h) = r.cast(uu, v + 30.0, None)
                && r.in_projector_shadow(r.row(v + 30.0).shadow(), &h.point, uu, v + 30.0, h.prim)
            {
                shadowed += 1;
            }
        }
        assert!(
            shadowed > 3,
            "some pixels left of the box are in shadow: {shadowed}"
        );
        let ideal = r.ideal_depth();
        assert!(ideal.iter().all(|z| z.is_finite() && *z >= 0.0));
        let seen = area_visible_fraction(&cat, &scene, &r);
        assert!(
            (0.5..=1.0).contains(&seen),
            "most of a desk top is in view: {seen}"
        );
        let (_, empty) = desk_scene(vec![]);
        let r0 = Renderer::new(&cat, &empty, Intrinsics::XTION, 0.075);
        assert!(
            area_visible_fraction(&cat, &empty, &r0) >= seen,
            "the box hides some"
        );
        // What the frame shows brackets the label's free square; the tall box hides
        // cells behind it, so the bounds differ.
        let [lo, hi] = free_square_in_view(&cat, &scene, &r);
        let truth = scene.largest_free_square(&cat);
        assert!(lo <= truth && truth <= hi, "{lo} <= {truth} <= {hi}");
        assert!(lo < hi, "{lo} {hi}");
        let [lo0, hi0] = free_square_in_view(&cat, &empty, &r0);
        assert!(
            lo0 <= hi0 && hi0 == empty.largest_free_square(&cat),
            "{lo0} {hi0}"
        );
    }

    #[test]
    fn cylinder_and_box_intersections() {
        let o = Vec3::new(0.0, 0.0, 0.5);
        let d = Vec3::new(1.0, 0.0, 0.0);
        let cyl = Solid::Cylinder {
            x: 2.0,
            y: 0.0,
            r: 0.1,
            z0: 0.0,
            z1: 1.0,
        };
        let (t, n) = intersect(&cyl, &o, &d).expect("hit");
        assert!((t - 1.9).abs() < 1e-9 && (n.x + 1.0).abs() < 1e-9);
        let bx = Solid::Box {
            centre: Vec3::new(2.0, 0.0, 0.5),
            half: Vec3::new(0.1, 0.1, 0.1),
            sin: std::f64::consts::FRAC_PI_4.sin(),
            cos: std::f64::consts::FRAC_PI_4.cos(),
        };
        let (t, _) = intersect(&bx, &o, &d).expect("hit");
        assert!((t - (2.0 - 0.1 * 2f64.sqrt())).abs() < 1e-9, "{t}");
        assert!(intersect(&bx, &o, &(-d)).is_none());
    }
}
