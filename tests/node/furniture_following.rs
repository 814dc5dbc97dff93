//! Does the answer follow what the operator says and what the camera sees? On the
//! shipped models and the default areas (issue 11): an instruction naming a kind of
//! furniture ranks a suitable area of that kind first, and a clear table beats the
//! same table cluttered.

use crate::common::root;

use std::collections::BTreeMap;
use std::time::Instant;

use mmcgan::dataset::format::Dataset;
use mmcgan::dataset::generate::{self, GenOptions, Pairing, Preset};
use mmcgan::dataset::scene::sample_obstacles;
use mmcgan::dataset::sensor::capture;
use mmcgan::domain::class::Class;
use mmcgan::domain::objects::CARRIED;
use mmcgan::domain::rule::rule;
use mmcgan::geometry::Meta;
use mmcgan::measure::AreaMap;
use mmcgan::model::predictor::Predictor;
use mmcgan::node::core::Settings;
use mmcgan::rng::Rng;

/// The generator's samples behind `config/observations` (config/observations/make.sh).
const OBSERVED: [(&str, &str); 7] = [
    ("s000040", "table-1/near-left"),
    ("s000037", "desk-3/left"),
    ("s000008", "shelf-1/level-2"),
    ("s000015", "shelf-2/level-2"),
    ("s000002", "drawer-2/drawer-1"),
    ("s000021", "table-4/near-right"),
    ("s000023", "shelf-2/level-1"),
];

/// The rule's class of each default area for an object, with no furniture named:
/// what the scene behind the observation allows (from the generator's own facts).
fn suitability() -> BTreeMap<(String, &'static str), Class> {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("set");
    let o = crate::common::run(&[
        "dataset",
        "synth",
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "4242",
        "--samples",
        "60",
        "--pairing",
        "quota",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", crate::common::text(&o));
    let ds = Dataset::open(&out).unwrap();
    let mut m = BTreeMap::new();
    for (id, area) in OBSERVED {
        let r = ds.samples.iter().find(|r| r.id == id).unwrap();
        assert_eq!(r.area_id, area, "make.sh's sample ids moved");
        for o in &CARRIED {
            let mut f = r.rule_facts();
            f.language = generate::without_furniture(f.language);
            f.object_size_m = o.size;
            m.insert((area.to_string(), o.key), rule(&f).class);
        }
    }
    m
}

/// An instruction from an object name and a furniture word.
type Phrase = fn(&str, &str) -> String;

#[test]
fn named_furniture_ranks_a_suitable_area_of_that_kind_first() {
    let suitable = suitability();
    let areas = root().join("config/areas.toml");
    let p = Predictor::load(&root().join("models")).unwrap();
    let mut core = mmcgan::config::core_from_files(p, &areas, Settings::default()).unwrap();
    let kind_of = |id: &str| id.split('-').next().unwrap().to_string();
    let phrasings: [(&str, Phrase); 3] = [
        ("put", |o, k| format!("Put the {o} on the {k}.")),
        ("place", |o, k| {
            format!("Please place the {o} on top of the {k}.")
        }),
        ("bring", |o, k| {
            format!("Bring the {o} to the {k} and put it down there.")
        }),
    ];
    let objects = [("cup", "cup"), ("book", "book"), ("water", "water bottle")];
    let (mut asked, mut first, mut n) = (0, 0, 0.0);
    let mut misses = Vec::new();
    let mut per_kind: BTreeMap<&str, usize> = BTreeMap::new();
    for kind in ["table", "desk", "shelf", "drawer"] {
        for (key, name) in objects {
            for (pname, phrase) in &phrasings {
                // "in the drawer" reads as people say it; the grammar has both.
                let mut text = phrase(name, kind);
                if kind == "drawer" {
                    text = text.replace("on the drawer", "in the drawer");
                    text = text.replace("on top of the drawer", "into the drawer");
                }
                let has_suitable = OBSERVED.iter().any(|(_, a)| {
                    kind_of(a) == kind && suitable[&(a.to_string(), key)] <= Class::A2
                });
                if !has_suitable {
                    continue;
                }
                n += 1.0;
                *per_kind.entry(kind).or_insert(0) += 1;
                let a = core.on_instruction(Ok(text.clone()), n, Instant::now());
                assert!(a.status <= 1, "{}: {}", text, a.message);
                asked += 1;
                let top = &a.areas[0];
                if kind_of(&top.area_id) == kind {
                    first += 1;
                } else {
                    misses.push(format!("{pname}/{key}/{kind}: first {}", top.area_id));
                }
            }
        }
    }
    println!(
        "named kind ranked first: {first} of {asked} (asked per kind: {per_kind:?}); misses: {misses:?}"
    );
    assert!(asked >= 24, "too few kinds with a suitable area: {asked}");
    // Issue 11 asks for 11 of 12. The shipped models (language heads alone as the
    // sentence blocks, the areas' map entries after x_v) rank the named kind first for
    // 30 of 30 (27 of 27 before shelf-2/level-1 joined the default areas); the earlier
    // ones for 12 of 27 and, before the data set followed the
    // paper's pairing, 3 of 12 (an area drawn at random is of the named kind for about
    // 0.28 of these instructions).
    assert!(
        first * 12 >= asked * 11,
        "{first} of {asked} ranked the named kind first: {misses:?}"
    );
}

#[test]
fn a_clear_table_beats_the_same_table_cluttered() {
    let p = Predictor::load(&root().join("models")).unwrap();
    let mut opts = GenOptions::new(Preset::Paper, 7);
    opts.samples = 40;
    opts.pairing = Pairing::Independent;
    let plan = generate::plan(&opts).unwrap();
    let cat = &plan.catalog;
    let mut wins = 0;
    let mut tried = 0;
    for planned in plan
        .samples
        .iter()
        .filter(|s| cat.areas[s.scene.area].kind.name() == "table")
        .filter(|s| (0.6..=0.8).contains(&cat.areas[s.scene.area].height))
        .take(4)
    {
        let rec = generate::record(cat, planned);
        let meta = Meta {
            camera_height_m: rec.camera_height_m,
            target_height_m: rec.target_height_m,
            camera_angle_rad: rec.camera_tilt_rad,
        };
        let mut clear = planned.scene.clone();
        clear.obstacles.clear();
        let mut full = planned.scene.clone();
        let mut rng = Rng::for_stream(99, &[planned.index as u64]);
        full.obstacles = sample_obstacles(cat, &cat.areas[full.area], 16, full.layout, &mut rng);
        let a = &cat.areas[planned.scene.area];
        // The map entry as the data set's manifest and catalogue give it.
        let map = AreaMap {
            reach_depth_m: rec.facts.reach_depth_m,
            ..a.map_entry(&cat.instances[a.instance])
        };
        let feature = |scene| {
            let img = capture(cat, scene, &opts.sensor, 5);
            p.area_feature(&img.to_metres(), meta, Some(&map)).unwrap()
        };
        let (fc, ff) = (feature(&clear), feature(&full));
        let s = p
            .score(
                "Put the cup on the table.",
                "The robot is holding the cup.",
                &[&fc, &ff],
            )
            .unwrap();
        let score = |q: [f32; 4]| q[0] + q[1];
        println!(
            "{}: clear {:?} cluttered {:?} ({} obstacles)",
            rec.area_id,
            s.probs[0],
            s.probs[1],
            full.obstacles.len()
        );
        tried += 1;
        if score(s.probs[0]) > score(s.probs[1]) {
            wins += 1;
        }
    }
    assert!(tried >= 3, "too few tables in the plan: {tried}");
    assert_eq!(wins, tried, "the clear table won {wins} of {tried}");
}
