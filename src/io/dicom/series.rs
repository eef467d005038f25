//! From slice headers to candidate volumes: grouping, splitting, ordering and choosing.
//!
//! Slices are grouped by SeriesInstanceUID, orientation, rows/columns and pixel spacing. A
//! group in which positions repeat (a time series, several echoes or acquisitions) is split
//! by the first attribute that separates the repeats (temporal position, acquisition
//! number, echo, trigger time, stack). Each candidate's slices are ordered by the
//! projection of ImagePositionPatient on the slice normal (row x column direction), never
//! by InstanceNumber or file name. This module also measures each stack (steps along the
//! normal, gantry tilt, gaps) and picks the default candidate; it reads no pixels.

use super::header::SliceHeader;
use crate::geom::{cross, dot, norm, normalize, scale, sub};

/// Positions closer than this along the normal are the same slice position, mm.
pub const SAME_POSITION_MM: f64 = 1e-3;
/// A step this many times the median step (and its neighbours') is a missing slice.
pub const GAP_FACTOR: f64 = 1.9;

/// Slices that may form one volume.
#[derive(Clone, Debug)]
pub struct Candidate {
    /// How a caller names it (`DicomOptions::series`): the SeriesNumber, with ".k" when several candidates share it.
    pub label: String,
    /// SeriesInstanceUID.
    pub series_uid: String,
    /// SeriesNumber.
    pub series_number: Option<i64>,
    /// Modality.
    pub modality: String,
    /// SeriesDescription.
    pub description: String,
    /// What split this candidate from the rest of its series ("acquisition 2"), if anything.
    pub part: Option<String>,
    /// A localizer: marked LOCALIZER, a single slice, or oriented unlike its series' main stack.
    pub localizer: bool,
    /// The slices, ordered along the normal.
    pub slices: Vec<SliceHeader>,
}

impl Candidate {
    /// Samples per slice, `[columns, rows]` = `[x, y]`.
    pub fn slice_dims(&self) -> [usize; 2] {
        [self.slices[0].columns as usize, self.slices[0].rows as usize]
    }

    /// Unit normal of the slices: row direction x column direction.
    pub fn normal(&self) -> [f64; 3] {
        let [r, c] = self.slices[0].orientation;
        normalize(cross(r, c))
    }

    /// Transfer syntax UIDs used by the slices, each once, in order of first use.
    pub fn transfer_syntaxes(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for s in &self.slices {
            if !out.contains(&s.transfer_syntax.as_str()) {
                out.push(&s.transfer_syntax);
            }
        }
        out
    }

    /// What the slice positions say: heights, repeats, steps, gaps, tilt.
    pub fn positions(&self) -> SlicePositions {
        SlicePositions::measure(&self.slices, self.normal())
    }
}

/// What the positions of a candidate's slices say.
#[derive(Clone, Debug, PartialEq)]
pub struct SlicePositions {
    /// Each slice's distance along the normal, mm, ascending.
    pub heights: Vec<f64>,
    /// Pairs of slice indices at the same position.
    pub duplicates: Vec<(usize, usize)>,
    /// Steps between successive distinct positions, mm.
    pub steps: Vec<f64>,
    /// Angle between the stacking direction and the slice normal, degrees, from the
    /// positions (unsigned: vendors sign GantryDetectorTilt differently for the same
    /// geometry).
    pub tilt_deg: f64,
    /// Indices `k` (into the distinct positions) where the step from `k` to `k + 1` is a gap.
    pub gaps: Vec<usize>,
}

impl SlicePositions {
    fn measure(slices: &[SliceHeader], normal: [f64; 3]) -> SlicePositions {
        let heights: Vec<f64> = slices.iter().map(|s| dot(s.position, normal)).collect();
        let mut duplicates = Vec::new();
        let mut distinct: Vec<usize> = Vec::new();
        for k in 0..slices.len() {
            match distinct.last() {
                Some(&last) if heights[k] - heights[last] < SAME_POSITION_MM => duplicates.push((last, k)),
                _ => distinct.push(k),
            }
        }
        let steps: Vec<f64> = distinct.windows(2).map(|w| heights[w[1]] - heights[w[0]]).collect();
        let tilt_deg = match (distinct.first(), distinct.last()) {
            (Some(&a), Some(&b)) if a != b => {
                let d = sub(slices[b].position, slices[a].position);
                let along = dot(d, normal);
                let across = norm(sub(d, scale(normal, along)));
                across.atan2(along).to_degrees()
            }
            _ => 0.0,
        };
        let gaps = find_gaps(&steps);
        SlicePositions { heights, duplicates, steps, tilt_deg, gaps }
    }

    /// Smallest, median and largest step, mm (`None` for a single position).
    pub fn step_stats(&self) -> Option<(f64, f64, f64)> {
        if self.steps.is_empty() {
            return None;
        }
        let mut s = self.steps.clone();
        s.sort_by(f64::total_cmp);
        Some((s[0], median_sorted(&s), s[s.len() - 1]))
    }

    /// Distinct positions.
    pub fn distinct_count(&self) -> usize {
        self.heights.len() - self.duplicates.len()
    }

    /// Whether the steps differ by more than 1 % of the median (or 0.01 mm).
    pub fn is_irregular(&self) -> bool {
        self.step_stats().is_some_and(|(lo, med, hi)| hi - lo > (0.01 * med).max(0.01))
    }
}

fn median_sorted(s: &[f64]) -> f64 {
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Steps more than `GAP_FACTOR` times the median step and each neighbouring step: one or
/// more slices are missing there. A change of spacing between two parts of a series
/// (4 mm, then 7 mm) is not a gap.
fn find_gaps(steps: &[f64]) -> Vec<usize> {
    if steps.len() < 2 {
        return Vec::new();
    }
    let mut sorted = steps.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = median_sorted(&sorted);
    (0..steps.len())
        .filter(|&k| {
            let big = |other: f64| steps[k] > GAP_FACTOR * other;
            big(median) && (k == 0 || big(steps[k - 1])) && (k + 1 == steps.len() || big(steps[k + 1]))
        })
        .collect()
}

/// Series UID, orientation (1e-4), rows, columns, pixel spacing (1e-4 mm).
type GroupKey = (String, [i64; 6], u32, u32, [i64; 2]);

/// Groups slice headers into candidate volumes, ordered by series number, then label.
pub fn group(slices: Vec<SliceHeader>) -> Vec<Candidate> {
    use std::collections::BTreeMap;
    // Exact geometry key: orientation to 1e-4, spacing to 1e-4 mm.
    let q = |v: f64| (v * 1e4).round() as i64;
    let mut groups: BTreeMap<GroupKey, Vec<SliceHeader>> = BTreeMap::new();
    for s in slices {
        let [r, c] = s.orientation;
        let key = (
            s.series_uid.clone(),
            [q(r[0]), q(r[1]), q(r[2]), q(c[0]), q(c[1]), q(c[2])],
            s.rows,
            s.columns,
            [q(s.pixel_spacing[0]), q(s.pixel_spacing[1])],
        );
        groups.entry(key).or_default().push(s);
    }
    let mut candidates = Vec::new();
    for (_, group) in groups {
        for (part, slices) in split_repeats(group) {
            candidates.push(candidate(slices, part));
        }
    }
    mark_localizers(&mut candidates);
    label(&mut candidates);
    candidates
}

fn candidate(mut slices: Vec<SliceHeader>, part: Option<String>) -> Candidate {
    let [r, c] = slices[0].orientation;
    let normal = normalize(cross(r, c));
    // Along the normal; ties (duplicates) by instance number, then file and frame.
    slices.sort_by(|a, b| {
        dot(a.position, normal)
            .total_cmp(&dot(b.position, normal))
            .then(a.instance_number.cmp(&b.instance_number))
            .then(a.path.cmp(&b.path))
            .then(a.frame.cmp(&b.frame))
    });
    let first = &slices[0];
    let localizer = slices.len() == 1 || slices.iter().any(|s| s.image_type.iter().any(|t| t == "LOCALIZER"));
    Candidate {
        label: String::new(),
        series_uid: first.series_uid.clone(),
        series_number: first.series_number,
        modality: first.modality.clone(),
        description: first.series_description.clone(),
        part,
        localizer,
        slices,
    }
}

/// Whether some position appears twice among `slices`.
fn has_repeats(slices: &[SliceHeader]) -> bool {
    let [r, c] = slices[0].orientation;
    let normal = normalize(cross(r, c));
    let mut h: Vec<f64> = slices.iter().map(|s| dot(s.position, normal)).collect();
    h.sort_by(f64::total_cmp);
    h.windows(2).any(|w| w[1] - w[0] < SAME_POSITION_MM)
}

type SplitKey = fn(&SliceHeader) -> Option<String>;

/// Splits a group whose positions repeat by the first attribute that separates the repeats.
fn split_repeats(group: Vec<SliceHeader>) -> Vec<(Option<String>, Vec<SliceHeader>)> {
    if !has_repeats(&group) {
        return vec![(None, group)];
    }
    let keys: [(&str, SplitKey); 5] = [
        ("temporal position", |s| s.acquisition.temporal_position.map(|v| v.to_string())),
        ("acquisition", |s| s.acquisition.acquisition_number.map(|v| v.to_string())),
        ("echo", |s| s.acquisition.echo_number.map(|v| v.to_string())),
        ("trigger time", |s| s.acquisition.trigger_time.clone()),
        ("stack", |s| s.acquisition.stack.clone()),
    ];
    for (name, key) in keys {
        let mut parts: std::collections::BTreeMap<Option<String>, Vec<SliceHeader>> = Default::default();
        for s in &group {
            parts.entry(key(s)).or_default().push(s.clone());
        }
        if parts.len() > 1 && parts.values().all(|p| !has_repeats(p)) {
            let numeric = |k: &Option<String>| k.as_deref().and_then(|v| v.parse::<f64>().ok());
            let mut parts: Vec<_> = parts.into_iter().collect();
            parts.sort_by(|a, b| {
                numeric(&a.0).partial_cmp(&numeric(&b.0)).unwrap_or(std::cmp::Ordering::Equal)
            });
            return parts
                .into_iter()
                .map(|(k, slices)| (Some(format!("{name} {}", k.unwrap_or_else(|| "none".into()))), slices))
                .collect();
        }
    }
    if let Some(parts) = split_by_instance_order(&group) {
        return parts;
    }
    // Nothing separates them: the loader drops identical repeats and refuses different ones.
    vec![(None, group)]
}

/// When every position repeats the same number of times k and no attribute tells the
/// repeats apart (GE fMRI: only InstanceNumber differs), the j-th slice of each position in
/// InstanceNumber order goes to time point j.
fn split_by_instance_order(group: &[SliceHeader]) -> Option<Vec<(Option<String>, Vec<SliceHeader>)>> {
    let [r, c] = group[0].orientation;
    let normal = normalize(cross(r, c));
    let mut order: Vec<&SliceHeader> = group.iter().collect();
    if order.iter().any(|s| s.instance_number.is_none()) {
        return None;
    }
    order.sort_by(|a, b| dot(a.position, normal).total_cmp(&dot(b.position, normal)));
    let mut positions: Vec<Vec<&SliceHeader>> = Vec::new();
    for s in order {
        match positions.last_mut() {
            Some(p) if dot(s.position, normal) - dot(p[0].position, normal) < SAME_POSITION_MM => p.push(s),
            _ => positions.push(vec![s]),
        }
    }
    let k = positions[0].len();
    if k < 2 || positions.len() < 2 || positions.iter().any(|p| p.len() != k) {
        return None;
    }
    let mut parts: Vec<(Option<String>, Vec<SliceHeader>)> =
        (0..k).map(|j| (Some(format!("time point {} by InstanceNumber", j + 1)), Vec::new())).collect();
    for mut p in positions {
        p.sort_by_key(|s| s.instance_number);
        for (j, s) in p.into_iter().enumerate() {
            parts[j].1.push(s.clone());
        }
    }
    Some(parts)
}

/// Marks as localizers the candidates oriented unlike the largest stack of their series.
fn mark_localizers(candidates: &mut [Candidate]) {
    for i in 0..candidates.len() {
        let main = (0..candidates.len())
            .filter(|&j| candidates[j].series_uid == candidates[i].series_uid)
            .max_by_key(|&j| candidates[j].slices.len())
            .unwrap_or(i);
        let parallel = dot(candidates[i].normal(), candidates[main].normal()).abs() > 1.0 - 1e-6;
        if !parallel && candidates[i].slices.len() < candidates[main].slices.len() {
            candidates[i].localizer = true;
        }
    }
}

/// Orders candidates and names them: "N", or "N.k" when several share series number N.
fn label(candidates: &mut [Candidate]) {
    candidates.sort_by(|a, b| {
        a.series_number
            .unwrap_or(i64::MAX)
            .cmp(&b.series_number.unwrap_or(i64::MAX))
            .then(a.series_uid.cmp(&b.series_uid))
    });
    let name = |c: &Candidate| c.series_number.map_or_else(|| "?".to_string(), |n| n.to_string());
    for i in 0..candidates.len() {
        let base = name(&candidates[i]);
        let same: Vec<usize> = (0..candidates.len()).filter(|&j| name(&candidates[j]) == base).collect();
        candidates[i].label = if same.len() > 1 {
            let k = same.iter().position(|&j| j == i).unwrap_or(0) + 1;
            format!("{base}.{k}")
        } else {
            base
        };
    }
}

/// Another candidate of the same series and orientation whose slices have another size or
/// pixel spacing (a broken series, not a localizer), if there is one.
pub fn mixed_with(candidates: &[Candidate], i: usize) -> Option<usize> {
    let c = &candidates[i];
    (0..candidates.len()).find(|&j| {
        let o = &candidates[j];
        j != i
            && o.series_uid == c.series_uid
            && o.part.is_none()
            && c.part.is_none()
            && dot(o.normal(), c.normal()).abs() > 1.0 - 1e-6
            && (o.slice_dims() != c.slice_dims() || o.slices[0].pixel_spacing != c.slices[0].pixel_spacing)
    })
}

/// Whether a candidate can be the default: a stack of two or more positions, not a localizer.
pub fn is_volume(c: &Candidate) -> bool {
    !c.localizer && c.positions().distinct_count() >= 2
}

/// The default candidate: the volume with the most slices, CT and MR before other
/// modalities; `None` when no candidate is a volume.
pub fn default_choice(candidates: &[Candidate]) -> Option<usize> {
    let ct_mr = |c: &Candidate| matches!(c.modality.as_str(), "CT" | "MR");
    (0..candidates.len())
        .filter(|&i| is_volume(&candidates[i]))
        // max_by_key keeps the last maximum; iterate in reverse so the first wins ties.
        .rev()
        .max_by_key(|&i| (ct_mr(&candidates[i]), candidates[i].positions().distinct_count()))
}

/// Candidates that a series choice names: an exact label, a SeriesNumber, or a unique
/// SeriesInstanceUID prefix (all parts of that series).
pub fn matching(candidates: &[Candidate], asked: &str) -> Vec<usize> {
    let exact: Vec<usize> = (0..candidates.len()).filter(|&i| candidates[i].label == asked).collect();
    if !exact.is_empty() {
        return exact;
    }
    if let Ok(n) = asked.parse::<i64>() {
        let by_number: Vec<usize> =
            (0..candidates.len()).filter(|&i| candidates[i].series_number == Some(n)).collect();
        if !by_number.is_empty() {
            return by_number;
        }
    }
    let by_uid: Vec<usize> = (0..candidates.len())
        .filter(|&i| candidates[i].series_uid.starts_with(asked) && asked.len() >= 2)
        .collect();
    if uids_with_prefix(candidates, asked).len() == 1 {
        by_uid
    } else {
        Vec::new()
    }
}

/// The distinct SeriesInstanceUIDs that start with `asked` (at least 2 characters), sorted.
pub fn uids_with_prefix<'a>(candidates: &'a [Candidate], asked: &str) -> Vec<&'a str> {
    let uids: std::collections::BTreeSet<&str> = candidates
        .iter()
        .filter(|c| asked.len() >= 2 && c.series_uid.starts_with(asked))
        .map(|c| c.series_uid.as_str())
        .collect();
    uids.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_local_jumps_not_spacing_changes() {
        assert_eq!(find_gaps(&[5.0, 5.0, 10.0]), vec![2]);
        assert_eq!(find_gaps(&[4.0, 4.0, 4.0, 1.08, 7.0, 7.0, 7.0]), Vec::<usize>::new());
        assert_eq!(find_gaps(&[2.0, 2.0, 2.0, 5.0, 5.0, 5.0]), Vec::<usize>::new());
        assert_eq!(find_gaps(&[1.0, 1.0, 3.0, 1.0, 1.0]), vec![2]);
    }
}
