//! What the scenes are made of: furniture instances and their target areas, the 19
//! obstacle kinds, the objects a user asks the robot to carry, and surface materials.
//!
//! The paper preset mirrors `tab:data_coll` of the paper: 4 tables with 18 target
//! areas, 4 drawers with 10, 4 desks with 8 and 2 shelves with 5. Those rows add up
//! to 41 areas although the table's total row says 37; the rows are the more specific
//! statement, so we follow them. Dimensions are those of ordinary household and
//! office furniture.

use serde::{Deserialize, Serialize};

use crate::domain::furniture::FurnitureKind;
use crate::measure::AreaMap;
use crate::rng::Rng;

/// How a surface answers the Xtion's infrared pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Material {
    /// Paper, cardboard, painted wood, fabric: returns the pattern well.
    Matte,
    /// Black plastic, dark glass, black fabric: absorbs the infrared, mostly no data.
    Dark,
    /// Metal, glossy plastic: mirror-like, no data near normal incidence and patchy.
    Specular,
    /// Clear glass and PET: partly passes the pattern to what lies behind.
    Transparent,
}

/// The shape of the furniture body around a target area.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "style", rename_all = "snake_case")]
pub enum Body {
    /// A top on four legs (tables).
    Legs { leg: f64 },
    /// A top on two side panels with a modesty panel at the back (desks).
    Panels { panel: f64 },
    /// An open drawer pulled out of a cabinet: the interior floor is the area.
    OpenDrawer {
        wall_height: f64,
        pulled_out: f64,
        cabinet_height: f64,
    },
    /// A bookcase or rack: side panels, back panel, and boards at `levels` heights.
    Boards {
        levels: [f64; 4],
        n_levels: usize,
        top: f64,
        board: f64,
    },
}

/// One piece of furniture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    pub id: String,
    pub kind: FurnitureKind,
    /// Width (along the robot's left-right axis) and depth (away from the robot), m.
    pub width: f64,
    pub depth: f64,
    pub body: Body,
    pub material: Material,
}

/// A target area: a rectangle on one surface of an instance, in the instance frame
/// (x from the front edge away from the robot, y from the left-right centre).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Area {
    pub id: String,
    pub instance: usize,
    pub kind: FurnitureKind,
    pub height: f64,
    pub x0: f64,
    pub x1: f64,
    pub y0: f64,
    pub y1: f64,
    /// Free height above the surface (the next shelf board), infinite when open.
    pub clearance: f64,
}

impl Area {
    pub fn size(&self) -> (f64, f64) {
        (self.x1 - self.x0, self.y1 - self.y0)
    }
    pub fn centre(&self) -> (f64, f64) {
        (0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1))
    }

    /// The map entry of this area on its instance, as the data set's manifest and
    /// records state it (the reach is the area's centre beyond the furniture's front
    /// edge; the side edges are the instance's, from the area's centre).
    pub fn map_entry(&self, inst: &Instance) -> AreaMap {
        let (d, w) = self.size();
        let (_, cy) = self.centre();
        AreaMap {
            furniture: self.kind,
            size_m: [d, w],
            clearance_m: self.clearance,
            reach_depth_m: self.centre().0,
            side_edges_m: Some([-inst.width / 2.0 - cy, inst.width / 2.0 - cy]),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    Box,
    Cylinder,
}

/// An obstacle kind: one of the 19 everyday objects that clutter the areas.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ObstacleKind {
    pub name: &'static str,
    pub shape: Shape,
    /// Footprint (x, y) for boxes, (diameter, diameter) for cylinders, and height, m.
    pub size: [f64; 3],
    pub material: Material,
    /// Sizes vary by this relative amount between instances of the kind.
    pub size_jitter: f64,
}

const fn ob(
    name: &'static str,
    shape: Shape,
    size: [f64; 3],
    material: Material,
    size_jitter: f64,
) -> ObstacleKind {
    ObstacleKind {
        name,
        shape,
        size,
        material,
        size_jitter,
    }
}

/// The paper used 19 objects as obstacles; these are ours.
pub const OBSTACLES: [ObstacleKind; 19] = {
    use Material::*;
    use Shape::*;
    [
        ob("cereal box", Box, [0.07, 0.19, 0.27], Matte, 0.15),
        ob("milk carton", Box, [0.07, 0.07, 0.20], Matte, 0.1),
        ob("book", Box, [0.16, 0.23, 0.03], Matte, 0.2),
        ob("tissue box", Box, [0.12, 0.24, 0.09], Matte, 0.1),
        ob("shoe box", Box, [0.18, 0.30, 0.11], Matte, 0.15),
        ob(
            "plastic bottle",
            Cylinder,
            [0.07, 0.07, 0.22],
            Transparent,
            0.15,
        ),
        ob("wine bottle", Cylinder, [0.08, 0.08, 0.30], Dark, 0.05),
        ob("soda can", Cylinder, [0.066, 0.066, 0.12], Specular, 0.02),
        ob("mug", Cylinder, [0.09, 0.09, 0.10], Matte, 0.1),
        ob(
            "drinking glass",
            Cylinder,
            [0.07, 0.07, 0.12],
            Transparent,
            0.15,
        ),
        ob("bowl", Cylinder, [0.16, 0.16, 0.07], Matte, 0.15),
        ob("plate", Cylinder, [0.24, 0.24, 0.02], Matte, 0.1),
        ob("laptop", Box, [0.23, 0.33, 0.02], Dark, 0.1),
        ob("remote control", Box, [0.17, 0.05, 0.02], Dark, 0.1),
        ob("stuffed toy", Box, [0.12, 0.15, 0.18], Matte, 0.25),
        ob("plant pot", Cylinder, [0.14, 0.14, 0.15], Matte, 0.2),
        ob("lunch box", Box, [0.15, 0.20, 0.10], Matte, 0.1),
        ob("spray bottle", Cylinder, [0.08, 0.08, 0.25], Matte, 0.1),
        ob("keyboard", Box, [0.13, 0.44, 0.03], Dark, 0.05),
    ]
};

/// The furniture and areas of one data set.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Catalog {
    pub instances: Vec<Instance>,
    pub areas: Vec<Area>,
}

impl Catalog {
    /// The 14 instances and 41 areas of the paper's data collection rows (`tab:data_coll`).
    pub fn paper() -> Self {
        let mut c = Catalog {
            instances: Vec::new(),
            areas: Vec::new(),
        };
        // Tables: a dining table, a kitchen table, a low coffee table, a high bar table.
        c.table("table-1", 1.60, 0.90, 0.72, Material::Matte, 3, 2);
        c.table("table-2", 1.20, 0.80, 0.74, Material::Matte, 2, 2);
        c.table("table-3", 1.10, 0.60, 0.42, Material::Matte, 2, 2);
        c.table("table-4", 1.20, 0.70, 0.95, Material::Matte, 2, 2);
        // Drawers: chests and pedestals, drawer floors from knee to chest height.
        c.drawers(
            "drawer-1",
            0.55,
            0.45,
            &[0.25, 0.50, 0.75],
            0.16,
            Material::Matte,
        );
        c.drawers("drawer-2", 0.60, 0.50, &[0.45, 0.70], 0.18, Material::Matte);
        c.drawers(
            "drawer-3",
            0.42,
            0.50,
            &[0.18, 0.38, 0.60],
            0.14,
            Material::Matte,
        );
        c.drawers("drawer-4", 0.70, 0.50, &[0.62, 0.82], 0.12, Material::Matte);
        // Desks: two areas each (left and right half of the top).
        c.desk("desk-1", 1.20, 0.60, 0.70, Material::Matte);
        c.desk("desk-2", 1.40, 0.70, 0.72, Material::Matte);
        c.desk("desk-3", 1.00, 0.55, 0.74, Material::Matte);
        c.desk("desk-4", 1.60, 0.75, 0.70, Material::Matte);
        // Shelves: a bookcase with three levels and a high wall rack with two.
        c.shelf("shelf-1", 0.80, 0.32, &[0.35, 0.75, 1.15], 1.55);
        c.shelf("shelf-2", 1.00, 0.35, &[1.05, 1.45], 1.85);
        c
    }

    /// The paper's furniture plus `extra_per_kind` more instances of each kind with
    /// dimensions drawn from the same ranges, for the large preset.
    pub fn extended(seed: u64, extra_per_kind: usize) -> Self {
        let mut c = Self::paper();
        let mut rng = Rng::for_stream(seed, &[0xCA7A_1065]);
        for i in 0..extra_per_kind {
            let n = i + 5;
            let (w, d) = (rng.range(0.9, 1.8), rng.range(0.55, 0.95));
            let h = *rng.pick(&[0.40, 0.45, 0.70, 0.72, 0.74, 0.76, 0.90, 1.0]);
            let nx = if d > 0.75 { 2 } else { 1 };
            let ny = if w > 1.3 { 3 } else { 2 };
            c.table(&format!("table-{n}"), w, d, h, Material::Matte, ny, nx);

            let k = 2 + rng.below(3);
            let base = rng.range(0.15, 0.35);
            let step = rng.range(0.18, 0.26);
            let levels: Vec<f64> = (0..k).map(|j| base + step * j as f64).collect();
            let (dw, dd) = (rng.range(0.40, 0.75), rng.range(0.40, 0.55));
            c.drawers(
                &format!("drawer-{n}"),
                dw,
                dd,
                &levels,
                rng.range(0.10, 0.20),
                Material::Matte,
            );

            let (w, d) = (rng.range(1.0, 1.7), rng.range(0.55, 0.80));
            c.desk(
                &format!("desk-{n}"),
                w,
                d,
                rng.range(0.68, 0.76),
                Material::Matte,
            );

            let k = 2 + rng.below(3);
            let base = rng.range(0.2, 0.5);
            let step = rng.range(0.32, 0.42);
            let levels: Vec<f64> = (0..k).map(|j| base + step * j as f64).collect();
            let top = levels[k - 1] + step;
            c.shelf(
                &format!("shelf-{n}"),
                rng.range(0.6, 1.2),
                rng.range(0.28, 0.40),
                &levels,
                top,
            );
        }
        c
    }

    pub fn areas_of(&self, kind: FurnitureKind) -> impl Iterator<Item = (usize, &Area)> {
        self.areas
            .iter()
            .enumerate()
            .filter(move |(_, a)| a.kind == kind)
    }

    fn push(&mut self, inst: Instance) -> usize {
        self.instances.push(inst);
        self.instances.len() - 1
    }

    /// A table whose top is split into `ny` x `nx` areas (left-right x near-far).
    #[allow(clippy::too_many_arguments)]
    fn table(&mut self, id: &str, w: f64, d: f64, h: f64, m: Material, ny: usize, nx: usize) {
        let i = self.push(Instance {
            id: id.into(),
            kind: FurnitureKind::Table,
            width: w,
            depth: d,
            body: Body::Legs { leg: 0.05 },
            material: m,
        });
        self.grid_areas(i, id, FurnitureKind::Table, w, d, h, ny, nx);
    }

    fn desk(&mut self, id: &str, w: f64, d: f64, h: f64, m: Material) {
        let i = self.push(Instance {
            id: id.into(),
            kind: FurnitureKind::Desk,
            width: w,
            depth: d,
            body: Body::Panels { panel: 0.025 },
            material: m,
        });
        self.grid_areas(i, id, FurnitureKind::Desk, w, d, h, 2, 1);
    }

    #[allow(clippy::too_many_arguments)]
    fn grid_areas(
        &mut self,
        instance: usize,
        id: &str,
        kind: FurnitureKind,
        w: f64,
        d: f64,
        h: f64,
        ny: usize,
        nx: usize,
    ) {
        let names_y = ["left", "centre", "right"];
        let names_x = ["near", "far"];
        for (ix, x_name) in names_x.iter().enumerate().take(nx) {
            for iy in 0..ny {
                let y_name = if ny == 2 {
                    ["left", "right"][iy]
                } else {
                    names_y[iy]
                };
                let name = if nx == 1 {
                    y_name.to_string()
                } else {
                    format!("{x_name}-{y_name}")
                };
                // y grows to the robot's left, so the "left" area has the largest y.
                let y1 = w / 2.0 - w * iy as f64 / ny as f64;
                self.areas.push(Area {
                    id: format!("{id}/{name}"),
                    instance,
                    kind,
                    height: h,
                    x0: d * ix as f64 / nx as f64,
                    x1: d * (ix + 1) as f64 / nx as f64,
                    y0: y1 - w / ny as f64,
                    y1,
                    clearance: f64::INFINITY,
                });
            }
        }
    }

    /// A chest whose drawers have their floors at `floors`; each open drawer is an area.
    fn drawers(&mut self, id: &str, w: f64, d: f64, floors: &[f64], wall: f64, m: Material) {
        let top = floors.last().copied().unwrap_or(0.5) + wall + 0.08;
        for (j, &f) in floors.iter().enumerate() {
            // Each drawer is rendered pulled out of its cabinet, so each becomes its own
            // instance-level body; they share the cabinet id for the instance count.
            let i = if j == 0 {
                self.push(Instance {
                    id: id.into(),
                    kind: FurnitureKind::Drawer,
                    width: w,
                    depth: d,
                    body: Body::OpenDrawer {
                        wall_height: wall,
                        pulled_out: 0.75 * d,
                        cabinet_height: top,
                    },
                    material: m,
                })
            } else {
                self.instances.len() - 1
            };
            let inner = 0.02;
            self.areas.push(Area {
                id: format!("{id}/drawer-{}", j + 1),
                instance: i,
                kind: FurnitureKind::Drawer,
                height: f,
                x0: inner,
                x1: 0.75 * d - inner,
                y0: -w / 2.0 + inner,
                y1: w / 2.0 - inner,
                clearance: f64::INFINITY,
            });
        }
    }

    fn shelf(&mut self, id: &str, w: f64, d: f64, levels: &[f64], top: f64) {
        let mut lv = [0.0; 4];
        for (k, l) in levels.iter().take(4).enumerate() {
            lv[k] = *l;
        }
        let n = levels.len().min(4);
        let board = 0.02;
        let i = self.push(Instance {
            id: id.into(),
            kind: FurnitureKind::Shelf,
            width: w,
            depth: d,
            body: Body::Boards {
                levels: lv,
                n_levels: n,
                top,
                board,
            },
            material: Material::Matte,
        });
        let side = 0.02;
        for k in 0..n {
            let above = if k + 1 < n { lv[k + 1] } else { top };
            self.areas.push(Area {
                id: format!("{id}/level-{}", k + 1),
                instance: i,
                kind: FurnitureKind::Shelf,
                height: lv[k],
                x0: 0.0,
                x1: d - 0.015,
                y0: -w / 2.0 + side,
                y1: w / 2.0 - side,
                clearance: above - lv[k] - board,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_catalog_matches_tab_data_coll() {
        let c = Catalog::paper();
        let count = |k| {
            let inst = c.instances.iter().filter(|i| i.kind == k).count();
            let areas = c.areas.iter().filter(|a| a.kind == k).count();
            (inst, areas)
        };
        assert_eq!(count(FurnitureKind::Table), (4, 18));
        assert_eq!(count(FurnitureKind::Drawer), (4, 10));
        assert_eq!(count(FurnitureKind::Desk), (4, 8));
        assert_eq!(count(FurnitureKind::Shelf), (2, 5));
        assert_eq!(OBSTACLES.len(), 19);
        let heights: Vec<f64> = c.areas.iter().map(|a| a.height).collect();
        let lo = heights.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = heights.iter().cloned().fold(0.0, f64::max);
        assert!(lo <= 0.2 && hi >= 1.4, "heights span {lo}..{hi}");
        let mut ids: Vec<&str> = c.areas.iter().map(|a| a.id.as_str()).collect();
        ids.sort();
        ids.dedup();
        // The paper's rows (18 + 10 + 8 + 5) sum to 41 though its total row says 37;
        // we follow the rows.
        assert_eq!(ids.len(), 41, "area ids are unique");
    }

    #[test]
    fn areas_lie_on_their_instance() {
        let c = Catalog::extended(5, 3);
        for a in &c.areas {
            let inst = &c.instances[a.instance];
            assert_eq!(inst.kind, a.kind);
            assert!(a.x0 >= 0.0 && a.x1 <= inst.depth + 1e-9, "{}", a.id);
            assert!(a.y0 >= -inst.width / 2.0 - 1e-9 && a.y1 <= inst.width / 2.0 + 1e-9);
            assert!(a.clearance > 0.1, "{}", a.id);
        }
    }
}
