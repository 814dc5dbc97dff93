//! The labelling rule's own factors, evaluated on what the robot measures and what the
//! language heads read, as one more block of D's input (issue 11).
//!
//! Why: the data set's label is the worst of a few factors (free space against the
//! object's size, head room, reach, a named furniture of another kind, the object's
//! source; `domain::rule`). Given the map features and the heads' readings, D has to
//! learn that max of thresholded ratios from 5,000 noisy labels, and it falls short of
//! the rule itself: on a 6,000-sample large set, gradient boosting on the heads and map
//! features reached 76.4 / 75.0 % (valid / test), the rule applied to the same measured
//! facts 83.9 / 81.7 %. This block hands D each factor, evaluated softly over what the
//! heads believe (the object's size weighted by the object head's probabilities, a
//! mismatch by the furniture head's), plus the rule's class on keyword-matched
//! language (the geometric baseline's verdict), so that D learns how far to trust each
//! from the data. The factors are computed, not learned, from the same inputs the other
//! blocks carry: no fact the node does not have at answer time.

use crate::baseline::classify_read;
use crate::domain::class::Class;
use crate::domain::furniture::FurnitureKind;
use crate::domain::language::TextReading;
use crate::domain::language::{ContextType, InstructionType, LanguageSpec};
use crate::domain::rule::{
    Facts, HEAD_ROOM, MIN_VISIBLE, reach_limits, rule, space_class, space_needed,
};
use crate::error::ModelError;
use crate::measure::MeasuredArea;

/// Values of [`rule_features`].
pub const RULE_FEATURES: usize = 33;

/// Free-space ratios above this read as this (a clear table against a small object is
/// 10 or more, and D standardises its inputs).
pub(crate) const RATIO_MAX: f64 = 3.0;

fn one_hot(c: Class, out: &mut [f32]) {
    out[c.index()] += 1.0;
}

fn argmax(p: &[f32]) -> usize {
    p.iter()
        .enumerate()
        .fold(
            (0, f32::NEG_INFINITY),
            |b, (k, v)| if *v > b.1 { (k, *v) } else { b },
        )
        .0
}

/// The furniture kind of a head class (0 = none, then [`FurnitureKind::ALL`]).
fn kind_of(class: usize) -> Option<FurnitureKind> {
    class
        .checked_sub(1)
        .and_then(|k| FurnitureKind::ALL.get(k).copied())
}

/// The space factor's class for a free square against the space needed.
fn space_of(free_m: f64, need_m: f64) -> Class {
    space_class(free_m / need_m)
}

/// The rule's factors for one area and one instruction/context pair.
///
/// `instruction` and `context` are the language heads' values
/// (`LanguageHeads::instruction_values` / `context_values`: furniture named (none, then
/// [`FurnitureKind::ALL`]), I_N / I_Y, one probability per object of `sizes`, the
/// expected size; context type (holding, on furniture, elsewhere), its furniture);
/// `sizes` the object classes' sizes (m). The values, in order:
///
/// - 0-3: the space factor's class (A1..A4) with unseen cells free, weighted over the
///   object head; 4-7: the same with unseen cells occupied;
/// - 8: less than [`MIN_VISIBLE`] of the area observed;
/// - 9: probability that the object does not fit under the head room;
/// - 10-12: the reach factor of the target height (A1, A2, A3); 13: the area's centre
///   lies too deep;
/// - 14: probability that the instruction names another kind (not a table/desk mix-up),
///   15: a table/desk mix-up, 16: that the context says the object is already here;
/// - 17-20: the rule's class, weighted over the object head, with the other heads' most
///   likely readings;
/// - 21-24: the rule's class with keyword-matched language (the geometric baseline);
///   25: whether the keywords found an object;
/// - 26, 27: the free squares (unseen free, unseen occupied) over the space the object
///   head expects, clamped to [`RATIO_MAX`];
/// - 28-31: the space factor's class with unseen cells free unless a flat hole lies
///   on them ([`MeasuredArea::free_flat_m`]), weighted over the object head; 32: that
///   free square over the space the object head expects, clamped likewise.
pub fn rule_features(
    area: &MeasuredArea,
    instruction: &[f32],
    context: &[f32],
    sizes: &[[f32; 3]],
    instruction_text: &str,
    context_text: &str,
) -> Result<[f32; RULE_FEATURES], ModelError> {
    let text = TextReading::of(instruction_text, context_text);
    rule_features_read(area, instruction, context, sizes, &text)
}

/// [`rule_features`] with the sentences already read by the keyword matcher (one
/// reading for all the areas of an answer).
pub fn rule_features_read(
    area: &MeasuredArea,
    instruction: &[f32],
    context: &[f32],
    sizes: &[[f32; 3]],
    text: &TextReading,
) -> Result<[f32; RULE_FEATURES], ModelError> {
    let kinds = FurnitureKind::ALL.len() + 1;
    let n = sizes.len();
    if instruction.len() != kinds + 2 + n + 3 || context.len() != 3 + kinds {
        return Err(ModelError::BadInput(format!(
            "rule features from {} instruction and {} context head values; {} and {} expected",
            instruction.len(),
            context.len(),
            kinds + 2 + n + 3,
            3 + kinds
        )));
    }
    // f64::max drops a NaN, so a NaN size would pass through the sums unseen.
    if instruction.iter().chain(context).any(|v| !v.is_finite())
        || sizes.iter().flatten().any(|v| !v.is_finite())
    {
        return Err(ModelError::BadInput(
            "rule features from language head values or object sizes that are not finite".into(),
        ));
    }
    let named = &instruction[..kinds];
    let itype = &instruction[kinds..kinds + 2];
    let objects = &instruction[kinds + 2..kinds + 2 + n];
    let ctype = &context[..3];
    let cfurn = &context[3..];
    let map = &area.map;
    let mut out = [0.0f32; RULE_FEATURES];

    let need = |s: &[f32; 3]| space_needed([f64::from(s[0]), f64::from(s[1]), f64::from(s[2])]);
    let unseen = area.visible_fraction < MIN_VISIBLE;
    for (p, s) in objects.iter().zip(sizes) {
        let need = need(s);
        let open = space_of(area.free_open_m, need);
        let seen = space_of(area.free_seen_m, need);
        let flat = space_of(area.free_flat_m, need);
        out[open.index()] += p;
        out[4 + seen.index()] += p;
        out[28 + flat.index()] += p;
        if map.clearance_m - f64::from(s[2]) < HEAD_ROOM {
            out[9] += p;
        }
    }
    out[8] = f32::from(u8::from(unseen));
    let (height, depth) = reach_limits(area.target_height_m, map.reach_depth_m);
    out[10 + height.index().min(2)] = 1.0;
    out[13] = f32::from(u8::from(depth > Class::A1));
    let here = FurnitureKind::ALL
        .iter()
        .position(|k| *k == map.furniture)
        .map_or(0, |i| i + 1);
    for (c, p) in named.iter().enumerate().skip(1) {
        let Some(k) = kind_of(c) else { continue };
        if k == map.furniture {
            continue;
        }
        if k.is_table_like() && map.furniture.is_table_like() {
            out[15] += p;
        } else {
            out[14] += p;
        }
    }
    out[16] = ctype[1] * cfurn.get(here).copied().unwrap_or(0.0);

    // The rule itself, with the heads' most likely readings and each object in turn.
    let named_kind = kind_of(argmax(named));
    let context_type = [
        ContextType::Holding,
        ContextType::OnFurniture,
        ContextType::Elsewhere,
    ][argmax(ctype).min(2)];
    let language = LanguageSpec {
        object: 0,
        instruction: if named_kind.is_some() && argmax(itype) == 1 {
            InstructionType::Named
        } else {
            InstructionType::Unnamed
        },
        instruction_furniture: named_kind,
        context: context_type,
        context_furniture: kind_of(argmax(cfurn)),
    };
    for (p, s) in objects.iter().zip(sizes) {
        let facts = Facts {
            furniture: map.furniture,
            target_height_m: area.target_height_m,
            reach_depth_m: map.reach_depth_m,
            free_square_m: area.free_open_m,
            object_size_m: [f64::from(s[0]), f64::from(s[1]), f64::from(s[2])],
            clearance_m: map.clearance_m,
            visible_fraction: area.visible_fraction,
            language,
        };
        out[17 + rule(&facts).class.index()] += p;
    }
    let keyword = classify_read(area, text);
    one_hot(keyword.class, &mut out[21..25]);
    out[25] = f32::from(u8::from(keyword.object.is_some()));

    let expected = &instruction[kinds + 2 + n..];
    let need = need(&[expected[0], expected[1], expected[2]]);
    out[26] = (area.free_open_m / need).clamp(0.0, RATIO_MAX) as f32;
    out[27] = (area.free_seen_m / need).clamp(0.0, RATIO_MAX) as f32;
    out[32] = (area.free_flat_m / need).clamp(0.0, RATIO_MAX) as f32;
    if out.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::BadInput(
            "rule features are not finite (NaN or infinity in the measured area)".into(),
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::domain::objects::CARRIED;
    use crate::measure::AreaMap;

    fn table(free_m: f64) -> MeasuredArea {
        MeasuredArea {
            map: AreaMap {
                furniture: FurnitureKind::Table,
                size_m: [0.5, 0.6],
                clearance_m: f64::INFINITY,
                reach_depth_m: 0.25,
                side_edges_m: None,
            },
            target_height_m: 0.72,
            free_open_m: free_m,
            free_seen_m: free_m,
            free_flat_m: free_m,
            visible_fraction: 0.9,
        }
    }

    /// Heads' values that are certain: `named` (None or a kind), I_Y when named, the
    /// object `object`, context "holding".
    fn certain(named: Option<FurnitureKind>, object: usize) -> (Vec<f32>, Vec<f32>, Vec<[f32; 3]>) {
        let sizes: Vec<[f32; 3]> = CARRIED.iter().map(|o| o.size.map(|v| v as f32)).collect();
        let mut inst = vec![0.0f32; 5 + 2 + sizes.len() + 3];
        let k = named.map_or(0, |n| {
            FurnitureKind::ALL.iter().position(|x| *x == n).unwrap() + 1
        });
        inst[k] = 1.0;
        inst[5 + usize::from(named.is_some())] = 1.0;
        inst[7 + object] = 1.0;
        inst[7 + sizes.len()..].copy_from_slice(&sizes[object]);
        let mut ctx = vec![0.0f32; 8];
        ctx[0] = 1.0;
        ctx[3] = 1.0;
        (inst, ctx, sizes)
    }

    #[test]
    fn factors_follow_the_free_space_and_the_named_kind() {
        let (inst, ctx, sizes) = certain(None, 0);
        let need = space_needed(CARRIED[0].size);
        let clear = rule_features(
            &table(2.0 * need),
            &inst,
            &ctx,
            &sizes,
            "put away the milk",
            "",
        )
        .unwrap();
        assert_eq!(
            clear[0], 1.0,
            "a square twice the need is A1 space: {clear:?}"
        );
        assert_eq!(clear[17], 1.0, "and the rule's class A1");
        let tight = rule_features(&table(1.1 * need), &inst, &ctx, &sizes, "", "").unwrap();
        assert_eq!(tight[2], 1.0, "1.1 times the need is A3 space: {tight:?}");
        assert_eq!(tight[19], 1.0);
        let (inst, ctx, sizes) = certain(Some(FurnitureKind::Shelf), 0);
        let shelf = rule_features(&table(2.0 * need), &inst, &ctx, &sizes, "", "").unwrap();
        assert_eq!(
            shelf[14], 1.0,
            "a shelf named over a table is a mismatch: {shelf:?}"
        );
        assert_eq!(
            shelf[19], 1.0,
            "and the rule's class A3 (docs/decisions/0030)"
        );
        let (inst, ctx, sizes) = certain(Some(FurnitureKind::Desk), 0);
        let desk = rule_features(&table(2.0 * need), &inst, &ctx, &sizes, "", "").unwrap();
        assert_eq!(
            (desk[14], desk[15]),
            (0.0, 1.0),
            "a desk named over a table is a mix-up"
        );
        assert_eq!(desk[19], 1.0, "A3");
    }

    #[test]
    fn the_keyword_verdict_reads_the_text() {
        let (inst, ctx, sizes) = certain(None, 0);
        let f = rule_features(
            &table(0.5),
            &inst,
            &ctx,
            &sizes,
            "Put the milk on the shelf.",
            "The robot is holding the milk.",
        )
        .unwrap();
        assert_eq!(
            f[23], 1.0,
            "the keywords find the shelf: A3 on a table {f:?}"
        );
        assert_eq!(f[25], 1.0, "and the milk");
    }

    #[test]
    fn wrong_lengths_and_nan_are_errors() {
        let (inst, ctx, sizes) = certain(None, 0);
        assert!(rule_features(&table(0.3), &inst[1..], &ctx, &sizes, "", "").is_err());
        let mut bad = inst.clone();
        bad[7 + sizes.len()] = f32::NAN;
        assert!(rule_features(&table(0.3), &bad, &ctx, &sizes, "", "").is_err());
        let mut bad = inst.clone();
        bad[7] = f32::NAN;
        assert!(rule_features(&table(0.3), &bad, &ctx, &sizes, "", "").is_err());
        let mut area = table(0.3);
        area.free_open_m = f64::NAN;
        assert!(rule_features(&area, &inst, &ctx, &sizes, "", "").is_err());
    }
}
