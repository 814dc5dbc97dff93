//! The generator: plans every sample (area, desired class, scene, language), labels it
//! by the rule, assigns the splits, renders the depth frames and writes the data set
//! atomically.
//!
//! Two ways of pairing language with images ([`Pairing`]):
//!
//! - `independent` (the default; the paper's data set section): each sample's
//!   pseudo-instruction and context are drawn at random, their furniture and object
//!   independently of the area in view ("a pseudo-sentence is randomly generated from
//!   a randomly selected target piece of furniture and/or object"), and the rule
//!   labels the pair. Only the image side is steered: each slot is given an area
//!   (the per-kind counts of `tab:data_coll`) and a *vision class* to aim for (the
//!   rule's class with the sentences' furniture removed), and scenes are redrawn,
//!   with the sentences fixed, until the rule gives it. The vision-class proportions
//!   are solved so that the final classes keep `tab:data_table`'s A1:A2:A3 ratios
//!   (the language caps what it caps: another kind named at A3, the object's source
//!   at A4). The solver takes every vision class as reachable, but an object drawn
//!   at random may not fit an area at all, so the totals differ from the paper's
//!   (said by `dataset stats`; docs/decisions/0030).
//! - `quota` (the earlier generator, kept for comparison and for files made with it):
//!   scenes *and sentences* are drawn until the rule gives the slot's class from
//!   `tab:data_table`; it meets the paper's totals exactly but couples the sentence's
//!   furniture to the image (only about 10 % of the labels depend on the language).
//!
//! The label always comes from the rule; the quotas only choose which draws are kept.

use std::io::Write;
use std::path::Path;

use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;

use crate::digest::sha256_hex;

use super::catalog::{Body, Catalog, OBSTACLES};
use super::format::{
    AreaInfo, ClassCounts, DEPTH_DIR, FORMAT_VERSION, MANIFEST, Manifest, SAMPLES, SampleFacts,
    SampleRecord, Split, count_by_split,
};
use super::label::{NoiseKind, NoiseModel, noisy_label};
use super::language;
use super::render::{Renderer, area_visible_fraction, free_square_in_view};
use super::scene::{Layout, Scene, sample_obstacles, sample_robot};
use super::sensor::{XtionModel, capture};
use crate::domain::class::Class;
use crate::domain::furniture::FurnitureKind;
use crate::domain::language::{ContextType, InstructionType, LanguageSpec};
use crate::domain::objects::CARRIED;
use crate::domain::rule::{Facts, NAMED_OTHER_KIND, Verdict, reach_limits, rule};
use crate::error::DatasetError;
use crate::rng::{Rng, derive_seed};

/// `tab:data_coll`: images per furniture kind (table, drawer, desk, shelf).
pub const PAPER_IMAGES: [usize; 4] = [321, 336, 425, 200];
/// `tab:data_table`: train, valid, test counts per class A1..A4.
pub const PAPER_SPLITS: [ClassCounts; 3] =
    [[158, 359, 350, 203], [29, 34, 26, 17], [25, 39, 22, 20]];
pub const PAPER_SAMPLES: usize = 1282;
pub const LARGE_SAMPLES: usize = 20_000;
pub const MIN_SAMPLES: usize = 12;
pub const MAX_SAMPLES: usize = 1_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// The paper's 14 instances and 37 areas, 1,282 samples.
    Paper,
    /// The paper's furniture plus 16 more instances, 20,000 samples.
    Large,
}

impl Preset {
    pub fn parse(s: &str) -> Result<Self, DatasetError> {
        match s {
            "paper" => Ok(Self::Paper),
            "large" => Ok(Self::Large),
            other => Err(DatasetError::UnknownPreset(other.to_string())),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Large => "large",
        }
    }
    pub fn default_samples(self) -> usize {
        match self {
            Self::Paper => PAPER_SAMPLES,
            Self::Large => LARGE_SAMPLES,
        }
    }
    pub fn catalog(self, seed: u64) -> Catalog {
        match self {
            Self::Paper => Catalog::paper(),
            Self::Large => Catalog::extended(seed, 4),
        }
    }
}

/// How sentences are paired with images (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pairing {
    /// The paper's procedure: sentences drawn independently of the area in view.
    Independent,
    /// The earlier generator: sentences drawn until the slot's class is hit.
    Quota,
}

impl Pairing {
    pub fn parse(s: &str) -> Result<Self, DatasetError> {
        match s {
            "independent" => Ok(Self::Independent),
            "quota" => Ok(Self::Quota),
            other => Err(DatasetError::UnknownPairing(other.to_string())),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::Independent => "independent",
            Self::Quota => "quota",
        }
    }
}

/// Share of instructions of type I_Y (naming a furniture): the paper has two sets,
/// Y and N, and gives no proportion; equal sets are the plain reading.
pub const NAMED_SHARE: f64 = 0.5;
/// Context types (holding, on a furniture, elsewhere): the paper's four example
/// contexts are two "holding" and two "on F"; a few "elsewhere" ("on the floor")
/// keep the grammar's third form in use.
pub const CONTEXT_SHARES: [f64; 3] = [0.45, 0.45, 0.10];
/// Share of the slots whose image alone is aimed at A4 (clutter that leaves no room
/// for the object, or no head room): the images must show areas too full to use
/// besides the object's source, which the context makes A4.
pub const VISION_A4_SHARE: f64 = 0.10;

/// What to generate.
#[derive(Debug, Clone)]
pub struct GenOptions {
    pub preset: Preset,
    pub pairing: Pairing,
    pub seed: u64,
    pub samples: usize,
    pub sensor: XtionModel,
    pub noise: NoiseModel,
    pub progress: bool,
}

impl GenOptions {
    pub fn new(preset: Preset, seed: u64) -> Self {
        Self {
            preset,
            pairing: Pairing::Independent,
            seed,
            samples: preset.default_samples(),
            sensor: XtionModel::CALIBRATED,
            noise: NoiseModel::PAPER,
            progress: false,
        }
    }

    pub fn validate(&self) -> Result<(), DatasetError> {
        if self.samples < MIN_SAMPLES {
            return Err(DatasetError::TooFewSamples {
                min: MIN_SAMPLES,
                got: self.samples,
            });
        }
        if self.samples > MAX_SAMPLES {
            return Err(DatasetError::TooManySamples {
                max: MAX_SAMPLES,
                got: self.samples,
            });
        }
        Ok(())
    }
}

/// One planned sample, everything decided but the depth frame.
#[derive(Debug, Clone)]
pub struct Planned {
    pub index: usize,
    pub scene: Scene,
    pub spec: LanguageSpec,
    pub instruction: String,
    pub context: String,
    pub facts: Facts,
    /// [`free_square_in_view`]: the free square an ideal observer of the frame can
    /// bound (unseen cells occupied, unseen cells free).
    pub free_square_in_view: [f64; 2],
    pub verdict: Verdict,
    pub label: Class,
    pub noise: NoiseKind,
    pub split: Split,
    pub split_unseen: Split,
}

/// Splits `total` in proportion to `weights` with largest-remainder rounding.
pub fn apportion(total: usize, weights: &[f64]) -> Vec<usize> {
    let sum: f64 = weights.iter().sum();
    let exact: Vec<f64> = weights.iter().map(|w| total as f64 * w / sum).collect();
    let mut out: Vec<usize> = exact.iter().map(|x| x.floor() as usize).collect();
    let mut rest: Vec<(usize, f64)> = exact
        .iter()
        .enumerate()
        .map(|(i, x)| (i, x - x.floor()))
        .collect();
    rest.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let missing = total - out.iter().sum::<usize>();
    for (i, _) in rest.iter().take(missing) {
        out[*i] += 1;
    }
    out
}

/// The best class an area can take at all, from its height and depth alone.
fn area_floor(cat: &Catalog, area: usize) -> Class {
    let a = &cat.areas[area];
    let (height, depth) = reach_limits(a.height, a.centre().0);
    height.max(depth)
}

/// Draws a language spec leaning towards the desired class (the rule decides).
fn propose_language(kind: FurnitureKind, desired: Class, rng: &mut Rng) -> LanguageSpec {
    let object = rng.below(CARRIED.len());
    let named = rng.chance(0.5);
    let others: Vec<FurnitureKind> = FurnitureKind::ALL
        .into_iter()
        .filter(|k| *k != kind)
        .collect();
    let twin = match kind {
        FurnitureKind::Table => Some(FurnitureKind::Desk),
        FurnitureKind::Desk => Some(FurnitureKind::Table),
        _ => None,
    };
    // (match, table/desk twin, other kind) and (holding, elsewhere, on this kind, on another)
    let (p_inst, p_ctx) = match desired {
        Class::A1 | Class::A2 => ([0.92, 0.06, 0.02], [0.65, 0.12, 0.02, 0.21]),
        Class::A3 => ([0.6, 0.3, 0.1], [0.6, 0.1, 0.08, 0.22]),
        Class::A4 => ([0.55, 0.15, 0.3], [0.5, 0.1, 0.22, 0.18]),
    };
    let instruction_furniture = named.then(|| match rng.weighted(&p_inst) {
        0 => kind,
        1 => twin.unwrap_or(*rng.pick(&others)),
        _ => *rng.pick(&others),
    });
    let (context, context_furniture) = match rng.weighted(&p_ctx) {
        0 => (ContextType::Holding, None),
        1 => (ContextType::Elsewhere, None),
        2 => (ContextType::OnFurniture, Some(kind)),
        _ => (ContextType::OnFurniture, Some(*rng.pick(&others))),
    };
    spec_of(object, instruction_furniture, (context, context_furniture))
}

/// A spec from its drawn parts: an instruction naming a furniture is I_Y.
fn spec_of(
    object: usize,
    instruction_furniture: Option<FurnitureKind>,
    (context, context_furniture): (ContextType, Option<FurnitureKind>),
) -> LanguageSpec {
    LanguageSpec {
        object,
        instruction: if instruction_furniture.is_some() {
            InstructionType::Named
        } else {
            InstructionType::Unnamed
        },
        instruction_furniture,
        context,
        context_furniture,
    }
}

/// Draws a language spec as the paper does, independently of the area in view: the
/// object, whether the instruction names a furniture and which (uniform over the four
/// kinds), the context type and its furniture (uniform too).
pub fn draw_language(rng: &mut Rng) -> LanguageSpec {
    let object = rng.below(CARRIED.len());
    let named = rng.chance(NAMED_SHARE);
    let instruction_furniture = named.then(|| *rng.pick(&FurnitureKind::ALL));
    let (context, context_furniture) = match rng.weighted(&CONTEXT_SHARES) {
        0 => (ContextType::Holding, None),
        1 => (
            ContextType::OnFurniture,
            Some(*rng.pick(&FurnitureKind::ALL)),
        ),
        _ => (ContextType::Elsewhere, None),
    };
    spec_of(object, instruction_furniture, (context, context_furniture))
}

/// The sentences of slot `index` under independent pairing: from a stream of their
/// own, so they never depend on the area or the scene (and the plan's share of
/// capped slots counts exactly what is drawn).
pub fn slot_language(seed: u64, index: usize) -> LanguageSpec {
    draw_language(&mut Rng::for_stream(seed, &[0x1A96, index as u64]))
}

/// The same spec with no furniture in either sentence (the object kept): what the
/// image side of a sample decides on its own.
pub fn without_furniture(spec: LanguageSpec) -> LanguageSpec {
    LanguageSpec {
        instruction: InstructionType::Unnamed,
        instruction_furniture: None,
        context: ContextType::Holding,
        context_furniture: None,
        ..spec
    }
}

/// The best class the sentences' furniture allows on an area of `kind` (A1 = no
/// limit), and whether the labeler may forgive it: another kind named gives
/// [`NAMED_OTHER_KIND`] (forgivable for a table/desk mix-up), the context naming
/// this kind as the object's source A4 (the rule's language rows).
pub fn language_cap(kind: FurnitureKind, spec: &LanguageSpec) -> (Class, bool) {
    let mut cap = (Class::A1, false);
    if spec.instruction == InstructionType::Named
        && let Some(named) = spec.instruction_furniture
        && named != kind
    {
        cap = (
            NAMED_OTHER_KIND,
            named.is_table_like() && kind.is_table_like(),
        );
    }
    if spec.context == ContextType::OnFurniture && spec.context_furniture == Some(kind) {
        cap = (Class::A4, false);
    }
    cap
}

/// Vision-class proportions for independent pairing: given the share of slots whose
/// language caps them at A4 (`l4`) and at A3 (`l3`, after the labeler's leniency),
/// the proportions v (with v4 = [`VISION_A4_SHARE`]) under which the final classes
/// A1:A2:A3 keep the paper's ratios. Final A1 = v1 u, A2 = v2 u with u = 1 - l4 - l3,
/// and A3 = v3 (1 - l4) + (v1 + v2) l3.
pub fn vision_shares(l4: f64, l3: f64) -> [f64; 4] {
    let t: Vec<f64> = (0..4)
        .map(|c| PAPER_SPLITS.iter().map(|s| s[c]).sum::<usize>() as f64)
        .collect();
    let u = (1.0 - l4 - l3).max(1e-6);
    let r2 = t[1] / t[0];
    let r3 = t[2] / t[0];
    // v2 = r2 v1 and v3 = v1 (u r3 - (1 + r2) l3) / (1 - l4); v1 + v2 + v3 = 1 - v4.
    let k3 = ((u * r3 - (1.0 + r2) * l3) / (1.0 - l4).max(1e-6)).max(0.0);
    let v1 = (1.0 - VISION_A4_SHARE) / (1.0 + r2 + k3);
    [v1, r2 * v1, k3 * v1, VISION_A4_SHARE]
}

/// Draws a scene for an area with `count` obstacles aimed for: layout, robot pose,
/// clutter and the wall behind.
pub fn draw_scene(cat: &Catalog, area: usize, count: usize, rng: &mut Rng) -> Scene {
    let a = &cat.areas[area];
    let layout = *rng.pick(&[
        Layout::Scattered,
        Layout::Clustered,
        Layout::AlongBack,
        Layout::Rows,
    ]);
    let robot = sample_robot(cat, a, rng);
    let obstacles = sample_obstacles(cat, a, count, layout, rng);
    let inst = &cat.instances[a.instance];
    // The wall stands behind the whole body (an open drawer's cabinet reaches
    // beyond the drawer) with a gap of a few centimetres to a metre.
    let extent = match inst.body {
        Body::OpenDrawer { pulled_out, .. } => pulled_out + inst.depth + 0.02,
        _ => inst.depth,
    };
    Scene {
        area,
        obstacles,
        layout,
        robot,
        wall_x: robot.standoff + extent + rng.range(0.05, 1.2),
    }
}

/// The facts the rule labels a scene with, for a given instruction and context.
pub fn scene_facts(cat: &Catalog, scene: &Scene, spec: LanguageSpec, opts: &GenOptions) -> Facts {
    let a = &cat.areas[scene.area];
    let carried = &CARRIED[spec.object];
    let renderer = Renderer::new(cat, scene, opts.sensor.intrinsics, opts.sensor.baseline_m);
    Facts {
        furniture: a.kind,
        target_height_m: a.height,
        reach_depth_m: a.centre().0,
        free_square_m: scene.largest_free_square(cat),
        object_size_m: carried.size,
        clearance_m: a.clearance,
        visible_fraction: area_visible_fraction(cat, scene, &renderer),
        language: spec,
    }
}

/// Obstacle counts to draw from when aiming at a class.
fn clutter_range(desired: Class) -> (usize, usize) {
    match desired {
        Class::A1 => (0, 3),
        Class::A2 => (0, 7),
        Class::A3 => (2, 11),
        Class::A4 => (4, 18),
    }
}

/// Tries to build a sample of the desired class for the area; the last draw is kept
/// if none hits (the counts then drift a little from the quotas).
///
/// Under [`Pairing::Independent`] the language is drawn once, from a stream that
/// knows nothing of the area, and `desired` is the *vision* class: only the scene is
/// redrawn. Under [`Pairing::Quota`] both are redrawn until the final label hits.
fn plan_one(
    cat: &Catalog,
    area: usize,
    desired: Class,
    opts: &GenOptions,
    index: usize,
) -> Planned {
    let mut rng = Rng::for_stream(opts.seed, &[0x91A4, index as u64]);
    let a = &cat.areas[area];
    let fixed = match opts.pairing {
        Pairing::Independent => Some(slot_language(opts.seed, index)),
        Pairing::Quota => None,
    };
    let mut last = None;
    for _attempt in 0..400 {
        let spec = match fixed {
            Some(spec) => spec,
            None => propose_language(a.kind, desired, &mut rng),
        };
        let (lo, hi) = clutter_range(desired);
        let count = lo + rng.below(hi - lo + 1);
        let scene = draw_scene(cat, area, count, &mut rng);
        let facts = scene_facts(cat, &scene, spec, opts);
        let verdict = rule(&facts);
        let (label, noise) = noisy_label(&verdict, &opts.noise, &mut rng);
        let hit = match fixed {
            Some(_) => {
                let vision = Facts {
                    language: without_furniture(spec),
                    ..facts
                };
                rule(&vision).class == desired
            }
            None => label == desired,
        };
        last = Some((scene, spec, facts, verdict, label, noise));
        if hit {
            break;
        }
    }
    // 400 attempts always leave a candidate: the loop runs at least once.
    let (scene, spec, facts, verdict, label, noise) = last.expect("at least one attempt");
    let renderer = Renderer::new(cat, &scene, opts.sensor.intrinsics, opts.sensor.baseline_m);
    let free_square_in_view = free_square_in_view(cat, &scene, &renderer);
    let mut text_rng = Rng::for_stream(opts.seed, &[0x7E87, index as u64]);
    let instruction = language::instruction(&spec, &mut text_rng);
    let context = language::context(&spec, &mut text_rng);
    Planned {
        index,
        scene,
        spec,
        instruction,
        context,
        facts,
        free_square_in_view,
        verdict,
        label,
        noise,
        split: Split::Train,
        split_unseen: Split::Train,
    }
}

/// A planned data set: everything but the depth frames.
#[derive(Debug, Clone)]
pub struct Plan {
    pub catalog: Catalog,
    pub samples: Vec<Planned>,
    /// Area ids held out for validation and test in the unseen-areas split.
    pub unseen_valid_areas: Vec<String>,
    pub unseen_test_areas: Vec<String>,
}

/// Plans the whole data set: areas and classes per slot, scenes, labels and splits.
pub fn plan(opts: &GenOptions) -> Result<Plan, DatasetError> {
    opts.validate()?;
    let cat = opts.preset.catalog(opts.seed);
    let n = opts.samples;
    let mut rng = Rng::for_stream(opts.seed, &[0x5107]);

    // Areas per slot: furniture kinds in the paper's proportions, then areas of a kind
    // with uneven weights (some areas were recorded more often than others).
    let per_kind = apportion(n, &PAPER_IMAGES.map(|x| x as f64));
    let mut slots: Vec<usize> = Vec::with_capacity(n);
    for (k, kind) in FurnitureKind::ALL.iter().enumerate() {
        let areas: Vec<usize> = cat.areas_of(*kind).map(|(i, _)| i).collect();
        let weights: Vec<f64> = areas.iter().map(|_| rng.range(0.7, 1.3)).collect();
        for (a, m) in areas.iter().zip(apportion(per_kind[k], &weights)) {
            slots.extend(std::iter::repeat_n(*a, m));
        }
    }
    rng.shuffle(&mut slots);

    // Desired classes, most constrained slots first: under quota pairing the paper's
    // totals; under independent pairing vision classes in the proportions that keep
    // the paper's A1:A2:A3 ratios once the (independently drawn) language has capped
    // what it caps. The shares of capped slots are counted over the whole plan, so no
    // slot's image depends on its own sentences.
    let totals: Vec<f64> = match opts.pairing {
        Pairing::Quota => (0..4)
            .map(|c| PAPER_SPLITS.iter().map(|s| s[c]).sum::<usize>() as f64)
            .collect(),
        Pairing::Independent => {
            let (mut l4, mut l3) = (0.0, 0.0);
            for (i, &area) in slots.iter().enumerate() {
                let spec = slot_language(opts.seed, i);
                match language_cap(cat.areas[area].kind, &spec) {
                    (Class::A4, _) => l4 += 1.0,
                    (Class::A3, forgivable) => {
                        l3 += if forgivable {
                            1.0 - opts.noise.table_desk_leniency
                        } else {
                            1.0
                        }
                    }
                    _ => {}
                }
            }
            vision_shares(l4 / n as f64, l3 / n as f64).to_vec()
        }
    };
    let mut quota = apportion(n, &totals);
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(area_floor(&cat, slots[i])));
    let mut desired = vec![Class::A1; n];
    for &i in &order {
        let floor = area_floor(&cat, slots[i]).index();
        let weights: Vec<f64> = (0..4)
            .map(|c| if c >= floor { quota[c] as f64 } else { 0.0 })
            .collect();
        let c = if weights.iter().sum::<f64>() > 0.0 {
            rng.weighted(&weights)
        } else {
            // Only classes above this area's reach remain: noise may still produce one.
            rng.weighted(&quota.iter().map(|q| *q as f64).collect::<Vec<_>>())
        };
        quota[c] -= 1;
        desired[i] = Class::from_index(c).unwrap_or(Class::A4);
    }

    let mut planned: Vec<Planned> = (0..n)
        .into_par_iter()
        .map(|i| plan_one(&cat, slots[i], desired[i], opts, i))
        .collect();

    // Random split: the paper's split sizes exactly (1,070 / 106 / 106 at 1,282) and,
    // within validation and test, its class proportions (`tab:data_table`).
    let mut by_class: Vec<Vec<usize>> = vec![Vec::new(); 4];
    for p in &planned {
        by_class[p.label.index()].push(p.index);
    }
    let split_totals = apportion(n, &[1070.0, 106.0, 106.0]);
    let mut held = [[0usize; 4]; 3];
    for s in 1..3 {
        let w: Vec<f64> = (0..4)
            .map(|c| {
                let paper_total: usize = PAPER_SPLITS.iter().map(|x| x[c]).sum();
                PAPER_SPLITS[s][c] as f64 * by_class[c].len() as f64 / paper_total as f64
            })
            .collect();
        held[s] = apportion(split_totals[s], &w).try_into().unwrap_or([0; 4]);
    }
    for (c, idx) in by_class.iter_mut().enumerate() {
        rng.shuffle(idx);
        let (nv, nt) = (held[1][c].min(idx.len()), held[2][c]);
        for (j, i) in idx.iter().enumerate() {
            planned[*i].split = if j < nv {
                Split::Valid
            } else if j < nv + nt {
                Split::Test
            } else {
                Split::Train
            };
        }
    }

    // Unseen-areas split: per kind, about 8.5 % of the areas (at least one) held out
    // for validation and as many for test.
    let mut valid_areas = Vec::new();
    let mut test_areas = Vec::new();
    for kind in FurnitureKind::ALL {
        let mut areas: Vec<usize> = cat.areas_of(kind).map(|(i, _)| i).collect();
        rng.shuffle(&mut areas);
        let k = ((areas.len() as f64 * 0.085).round() as usize).max(1);
        if areas.len() > 2 * k {
            valid_areas.extend_from_slice(&areas[..k]);
            test_areas.extend_from_slice(&areas[k..2 * k]);
        }
    }
    for p in planned.iter_mut() {
        p.split_unseen = if valid_areas.contains(&p.scene.area) {
            Split::Valid
        } else if test_areas.contains(&p.scene.area) {
            Split::Test
        } else {
            Split::Train
        };
    }
    let ids = |v: &[usize]| {
        let mut v: Vec<String> = v.iter().map(|a| cat.areas[*a].id.clone()).collect();
        v.sort();
        v
    };
    let (unseen_valid_areas, unseen_test_areas) = (ids(&valid_areas), ids(&test_areas));
    Ok(Plan {
        catalog: cat,
        samples: planned,
        unseen_valid_areas,
        unseen_test_areas,
    })
}

pub fn sample_id(index: usize) -> String {
    format!("s{index:06}")
}

/// The record of a planned sample.
pub fn record(cat: &Catalog, p: &Planned) -> SampleRecord {
    let a = &cat.areas[p.scene.area];
    let id = sample_id(p.index);
    let r = &p.scene.robot;
    SampleRecord {
        depth: format!("{DEPTH_DIR}/{id}.png"),
        id,
        split: p.split,
        split_unseen_areas: p.split_unseen,
        area_id: a.id.clone(),
        furniture: a.kind,
        instance: cat.instances[a.instance].id.clone(),
        target_height_m: round6(a.height),
        camera_height_m: round6(r.camera_height),
        camera_tilt_rad: round6(r.head_tilt),
        instruction: p.instruction.clone(),
        context: p.context.clone(),
        label: p.label,
        label_clean: p.verdict.class,
        label_noise: p.noise,
        facts: SampleFacts {
            instruction_type: p.spec.instruction,
            instruction_furniture: p.spec.instruction_furniture,
            context_type: p.spec.context,
            context_furniture: p.spec.context_furniture,
            object: CARRIED[p.spec.object].key.to_string(),
            object_size_m: p.facts.object_size_m,
            free_square_m: round6(p.facts.free_square_m),
            free_square_in_view_m: Some(p.free_square_in_view.map(round6)),
            space_needed_m: round6(p.verdict.space_needed_m),
            space_ratio: round6(p.verdict.space_ratio),
            occupied_fraction: round6(p.scene.occupied_fraction(cat)),
            area_visible_fraction: round6(p.facts.visible_fraction),
            clearance_m: a.clearance.is_finite().then(|| round6(a.clearance)),
            reach_depth_m: round6(p.facts.reach_depth_m),
            standoff_m: round6(r.standoff),
            arm_lift_m: round6(r.arm_lift),
            camera_pan_rad: round6(r.head_pan),
            layout: p.scene.layout,
            obstacles_on_area: p
                .scene
                .obstacles
                .iter()
                .filter(|o| o.on_area)
                .map(|o| OBSTACLES[o.kind].name.to_string())
                .collect(),
            obstacles_elsewhere: p.scene.obstacles.iter().filter(|o| !o.on_area).count(),
            reasons: p.verdict.reasons.clone(),
        },
    }
}

fn round6(x: f64) -> f64 {
    (x * 1e6).round() / 1e6
}

/// The depth frame of a planned sample.
pub fn render(cat: &Catalog, p: &Planned, opts: &GenOptions) -> crate::depth::DepthImage {
    capture(
        cat,
        &p.scene,
        &opts.sensor,
        derive_seed(opts.seed, &[0xDE97, p.index as u64]),
    )
}

/// What `generate` did.
#[derive(Debug, Clone)]
pub struct GenReport {
    /// Where the data set now is (absolute).
    pub dir: std::path::PathBuf,
    pub manifest: Manifest,
    pub seconds: f64,
}

/// Generates a data set into `out`. It is built in a temporary sibling directory and
/// renamed into place when complete, so an interrupted run never leaves a directory
/// that looks like a data set. An existing non-empty `out` is replaced only with
/// `force`.
pub fn generate(out: &Path, opts: &GenOptions, force: bool) -> Result<GenReport, DatasetError> {
    let start = std::time::Instant::now();
    opts.validate()?;
    // Absolute and without `.` components, so that `--out .` names a directory with a
    // parent to build beside.
    let out = std::path::absolute(out).map_err(|e| DatasetError::io(out, e))?;
    let (Some(parent), Some(name)) = (out.parent(), out.file_name()) else {
        return Err(DatasetError::io(
            &out,
            std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "the output must name a directory",
            ),
        ));
    };
    let name = name.to_string_lossy().into_owned();
    let existing_nonempty = match std::fs::read_dir(&out) {
        Ok(mut it) => it.next().is_some(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => return Err(DatasetError::io(&out, e)),
    };
    if existing_nonempty && !force {
        return Err(DatasetError::OutputExists(out));
    }
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(|e| DatasetError::io(&tmp, e))?;
    }
    std::fs::create_dir_all(tmp.join(DEPTH_DIR)).map_err(|e| DatasetError::io(&tmp, e))?;
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    let result = write_into(&tmp, opts).and_then(|m| install(&tmp, &out, &old).map(|()| m));
    match result {
        Ok(manifest) => Ok(GenReport {
            dir: out,
            manifest,
            seconds: start.elapsed().as_secs_f64(),
        }),
        Err(e) => {
            // Nothing half-written stays behind; an old data set is left in place.
            let _ = std::fs::remove_dir_all(&tmp);
            Err(e)
        }
    }
}

/// Moves the finished data set `tmp` to `out`. An empty `out` is kept (it may be
/// someone's working directory) and filled, the manifest last, so that it looks like a
/// data set only when it is one; a non-empty one (with `--force`) is replaced, kept at
/// `old` until the new one is in place and put back if that fails.
fn install(tmp: &Path, out: &Path, old: &Path) -> Result<(), DatasetError> {
    if !out.exists() {
        return std::fs::rename(tmp, out).map_err(|e| DatasetError::io(out, e));
    }
    let empty = std::fs::read_dir(out)
        .map_err(|e| DatasetError::io(out, e))?
        .next()
        .is_none();
    if empty {
        for entry in [DEPTH_DIR, SAMPLES, MANIFEST] {
            std::fs::rename(tmp.join(entry), out.join(entry))
                .map_err(|e| DatasetError::io(out.join(entry), e))?;
        }
        return std::fs::remove_dir(tmp).map_err(|e| DatasetError::io(tmp, e));
    }
    std::fs::rename(out, old).map_err(|e| DatasetError::io(out, e))?;
    if let Err(e) = std::fs::rename(tmp, out) {
        let _ = std::fs::rename(old, out);
        return Err(DatasetError::io(out, e));
    }
    std::fs::remove_dir_all(old).map_err(|e| DatasetError::io(old, e))
}

fn write_into(dir: &Path, opts: &GenOptions) -> Result<Manifest, DatasetError> {
    let Plan {
        catalog: cat,
        samples: planned,
        unseen_valid_areas: valid_areas,
        unseen_test_areas: test_areas,
    } = plan(opts)?;
    let bar = if opts.progress {
        let b = ProgressBar::new(planned.len() as u64);
        b.set_style(
            ProgressStyle::with_template(
                "{msg} [{elapsed_precise}] {wide_bar} {pos}/{len} ({per_sec}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b.set_message("rendering depth");
        b
    } else {
        ProgressBar::hidden()
    };
    let records: Vec<SampleRecord> = planned.iter().map(|p| record(&cat, p)).collect();
    planned
        .par_iter()
        .zip(records.par_iter())
        .try_for_each(|(p, rec)| {
            let img = render(&cat, p, opts);
            img.write_png(&dir.join(&rec.depth))?;
            bar.inc(1);
            Ok::<(), DatasetError>(())
        })?;
    bar.finish_and_clear();

    let mut jsonl = Vec::new();
    for rec in &records {
        serde_json::to_writer(&mut jsonl, rec)
            .map_err(|e| DatasetError::io(dir.join(SAMPLES), e.into()))?;
        jsonl.push(b'\n');
    }
    let spath = dir.join(SAMPLES);
    std::fs::write(&spath, &jsonl).map_err(|e| DatasetError::io(&spath, e))?;
    let manifest = Manifest {
        format_version: FORMAT_VERSION,
        generator: "mmcgan dataset synth".into(),
        generator_version: env!("CARGO_PKG_VERSION").into(),
        seed: opts.seed,
        preset: opts.preset.name().into(),
        pairing: opts.pairing.name().into(),
        samples: records.len(),
        counts: count_by_split(&records, false),
        counts_unseen_areas: count_by_split(&records, true),
        unseen_valid_areas: valid_areas,
        unseen_test_areas: test_areas,
        areas: cat
            .areas
            .iter()
            .map(|a| AreaInfo {
                id: a.id.clone(),
                furniture: a.kind,
                instance: cat.instances[a.instance].id.clone(),
                height_m: a.height,
                size_m: [round6(a.x1 - a.x0), round6(a.y1 - a.y0)],
                clearance_m: a.clearance.is_finite().then(|| round6(a.clearance)),
            })
            .collect(),
        obstacle_kinds: OBSTACLES.iter().map(|o| o.name.to_string()).collect(),
        sensor: opts.sensor,
        label_noise: opts.noise,
        samples_sha256: sha256_hex(&jsonl),
    };
    let mpath = dir.join(MANIFEST);
    let mut f = std::fs::File::create(&mpath).map_err(|e| DatasetError::io(&mpath, e))?;
    serde_json::to_writer_pretty(&mut f, &manifest)
        .map_err(|e| DatasetError::io(&mpath, e.into()))?;
    f.write_all(b"\n")
        .map_err(|e| DatasetError::io(&mpath, e))?;
    Ok(manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apportion_sums_and_rounds() {
        assert_eq!(apportion(10, &[1.0, 1.0, 1.0]), vec![4, 3, 3]);
        let v = apportion(1282, &PAPER_IMAGES.map(|x| x as f64));
        assert_eq!(v, PAPER_IMAGES.to_vec());
        assert_eq!(apportion(0, &[1.0, 2.0]), vec![0, 0]);
    }

    #[test]
    fn presets_parse() {
        assert_eq!(Preset::parse("paper").ok(), Some(Preset::Paper));
        assert_eq!(Preset::parse("large").ok(), Some(Preset::Large));
        assert!(matches!(
            Preset::parse("huge"),
            Err(DatasetError::UnknownPreset(_))
        ));
    }

    #[test]
    fn independent_pairing_draws_furniture_apart_from_the_image() {
        let opts = GenOptions::new(Preset::Paper, 1);
        let plan = plan(&opts).expect("plan");
        // Per kind in view: how often an I_Y instruction names that same kind. Drawn
        // independently it is one in four whatever is in view; the quota generator
        // named the kind in view for about nine in ten.
        let mut named = [[0usize; 2]; 4];
        let mut decided = 0;
        for p in &plan.samples {
            let kind = plan.catalog.areas[p.scene.area].kind;
            let row = FurnitureKind::ALL
                .iter()
                .position(|k| *k == kind)
                .expect("kind");
            if let Some(k) = p.spec.instruction_furniture {
                named[row][usize::from(k == kind)] += 1;
            }
            let vision = rule(&Facts {
                language: without_furniture(p.spec),
                ..p.facts
            });
            if vision.class != p.verdict.class {
                decided += 1;
            }
            // The language drawn for a slot is the one of its own stream, whatever
            // the area (the scene never steers it).
            let again = slot_language(1, p.index);
            assert_eq!(again, p.spec);
        }
        for (row, [other, own]) in named.iter().enumerate() {
            let share = *own as f64 / (own + other) as f64;
            assert!((0.12..0.40).contains(&share), "kind {row}: {share}");
        }
        // The share of labels the language decides lands where the paper's I-only
        // accuracy puts it (30-50 %).
        let share = decided as f64 / plan.samples.len() as f64;
        assert!((0.28..0.50).contains(&share), "{share}");
    }

    #[test]
    fn quota_plan_meets_the_papers_tables() {
        let mut opts = GenOptions::new(Preset::Paper, 1);
        opts.pairing = Pairing::Quota;
        let Plan {
            catalog: cat,
            samples: planned,
            unseen_valid_areas: va,
            unseen_test_areas: ta,
        } = plan(&opts).expect("plan");
        assert_eq!(planned.len(), 1282);
        let mut per_kind = [0usize; 4];
        let mut per_split = [[0usize; 4]; 3];
        for p in &planned {
            let kind = cat.areas[p.scene.area].kind;
            per_kind[FurnitureKind::ALL
                .iter()
                .position(|k| *k == kind)
                .expect("kind")] += 1;
            per_split[p.split as usize][p.label.index()] += 1;
            // The record's label is the rule's, up to the recorded noise.
            if p.noise == NoiseKind::None {
                assert_eq!(p.label, p.verdict.class);
            }
        }
        assert_eq!(per_kind, PAPER_IMAGES);
        let totals: Vec<usize> = (0..3).map(|s| per_split[s].iter().sum()).collect();
        assert_eq!(totals, vec![1070, 106, 106]);
        for c in 0..4 {
            let paper: usize = PAPER_SPLITS.iter().map(|s| s[c]).sum();
            let ours: usize = per_split.iter().map(|s| s[c]).sum();
            assert!(
                ours.abs_diff(paper) <= paper / 20,
                "class A{}: {ours} vs {paper}",
                c + 1
            );
        }
        assert!(!va.is_empty() && !ta.is_empty());
        assert!(va.iter().all(|a| !ta.contains(a)));
        for p in &planned {
            let id = &cat.areas[p.scene.area].id;
            let held = va.contains(id) || ta.contains(id);
            assert_eq!(held, p.split_unseen != Split::Train, "{id}");
        }
    }
}
