//! Bookkeeping of a label image (`gdil.perception.organized`'s regions): bounding
//! boxes, counted label pairs, the continuous-depth contacts between regions and
//! the labels seen around each region's border, each in one pass over the image
//! (instead of one numpy or `scipy.ndimage` pass per quantity and region).
//!
//! Labels are `i32`, row-major `h × w`; 0 is "no region". Pair lists come back
//! sorted by (first, second) label, as the numpy code's `bincount` keys did.

use crate::error::{GdilError, Result};

fn check_len(arg: &'static str, len: usize, expected: usize) -> Result<()> {
    if len != expected {
        return Err(GdilError::Shape {
            arg,
            expected: format!("(h, w) ({expected} values)"),
            got: format!("{len} values"),
        });
    }
    Ok(())
}

/// Distinct label pairs, sorted, with how often each occurs (or the sum of its weights).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Pairs {
    pub a: Vec<i64>,
    pub b: Vec<i64>,
    pub count: Vec<i64>,
}

/// The bounding box of every label `1..=max` as `[r0, r1, c0, c1]` (half-open,
/// `scipy.ndimage.find_objects`); `None` for a label with no pixel.
pub fn bounding_boxes(labels: &[i32], h: usize, w: usize) -> Result<Vec<Option<[usize; 4]>>> {
    check_len("labels", labels.len(), h * w)?;
    let n = labels.iter().copied().max().unwrap_or(0).max(0) as usize;
    let mut boxes: Vec<Option<[usize; 4]>> = vec![None; n];
    for r in 0..h {
        let row = &labels[r * w..(r + 1) * w];
        // labels come in runs along a row: one update per run
        let mut c = 0;
        while c < w {
            let l = row[c];
            let start = c;
            while c < w && row[c] == l {
                c += 1;
            }
            if l <= 0 {
                continue;
            }
            let b = &mut boxes[l as usize - 1];
            match b {
                None => *b = Some([r, r + 1, start, c]),
                Some(bb) => {
                    bb[1] = r + 1; // rows come in order
                    bb[2] = bb[2].min(start);
                    bb[3] = bb[3].max(c);
                }
            }
        }
    }
    Ok(boxes)
}

/// `organized._pair_counts`: the distinct pairs `(a, b)` (both in `0..n1`), sorted
/// by `a` then `b`, and their counts, or with `weights` their summed weights.
pub fn pair_counts(a: &[i64], b: &[i64], n1: i64, weights: Option<&[i64]>) -> Result<Pairs> {
    if b.len() != a.len() {
        return Err(GdilError::Shape {
            arg: "b",
            expected: format!("({},) like a", a.len()),
            got: format!("({},)", b.len()),
        });
    }
    if let Some(wt) = weights
        && wt.len() != a.len()
    {
        return Err(GdilError::Shape {
            arg: "weights",
            expected: format!("({},) like a", a.len()),
            got: format!("({},)", wt.len()),
        });
    }
    if !(1..=i64::from(i32::MAX)).contains(&n1) {
        return Err(GdilError::invalid(
            "n1",
            format!("must lie in 1..=2^31 - 1, got {n1}"),
        ));
    }
    if let Some(bad) = a.iter().chain(b).find(|&&v| v < 0 || v >= n1) {
        return Err(GdilError::invalid(
            "a",
            format!("labels must lie in 0..{n1}, got {bad}"),
        ));
    }
    let mut keyed: Vec<(i64, i64)> = a
        .iter()
        .zip(b)
        .enumerate()
        .map(|(i, (&x, &y))| (x * n1 + y, weights.map_or(1, |wt| wt[i])))
        .collect();
    keyed.sort_unstable_by_key(|&(k, _)| k);
    let mut out = Pairs::default();
    for (k, wgt) in keyed {
        if out.a.last().is_some_and(|_| {
            let last = out.a.len() - 1;
            out.a[last] * n1 + out.b[last] == k
        }) {
            if let Some(c) = out.count.last_mut() {
                *c += wgt;
            }
        } else {
            out.a.push(k / n1);
            out.b.push(k % n1);
            out.count.push(wgt);
        }
    }
    Ok(out)
}

/// Label pairs as they are found, a run of the same pair stored once with its count
/// (neighbouring pixels mostly see the same pair: far fewer keys to sort).
#[derive(Default)]
struct Keys {
    a: Vec<i64>,
    b: Vec<i64>,
    count: Vec<i64>,
}

impl Keys {
    fn push(&mut self, a: i64, b: i64) {
        if let (Some(&la), Some(&lb), Some(c)) =
            (self.a.last(), self.b.last(), self.count.last_mut())
            && la == a
            && lb == b
        {
            *c += 1;
            return;
        }
        self.a.push(a);
        self.b.push(b);
        self.count.push(1);
    }

    fn counted(self, n1: i64) -> Result<Pairs> {
        pair_counts(&self.a, &self.b, n1, Some(&self.count))
    }
}

/// `organized._contacts`: region pairs (both ways) of 4-neighbour pixels of two
/// different regions (labels > 0) whose depths are continuous,
/// `|d_a - d_b| <= jump · min(d_a, d_b)` (float32), with their counts.
pub fn contacts(labels: &[i32], depth: &[f32], h: usize, w: usize, jump: f32) -> Result<Pairs> {
    check_len("labels", labels.len(), h * w)?;
    check_len("depth", depth.len(), h * w)?;
    let n1 = i64::from(labels.iter().copied().max().unwrap_or(0).max(0)) + 1;
    let mut fwd = Keys::default();
    let mut back = Keys::default();
    let mut pair = |ka: usize, kb: usize| {
        let (a, b) = (labels[ka], labels[kb]);
        if a != b && a > 0 && b > 0 {
            let (da, db) = (depth[ka], depth[kb]);
            if (da - db).abs() <= jump * da.min(db) {
                fwd.push(i64::from(a), i64::from(b));
                back.push(i64::from(b), i64::from(a));
            }
        }
    };
    for i in 0..h {
        for j in 0..w {
            let k = i * w + j;
            if j + 1 < w {
                pair(k, k + 1);
            }
            if i + 1 < h {
                pair(k, k + w);
            }
        }
    }
    fwd.a.extend(back.a);
    fwd.b.extend(back.b);
    fwd.count.extend(back.count);
    fwd.counted(n1)
}

/// The ring of `organized._enclosed`: for every labelled pixel within 2 pixels
/// (4-neighbourhood, twice) of a border between labels, the labels of the 8 pixels
/// 2 away (rows and columns ±2, 0) that differ from its own: 0 unlabelled, `max + 1`
/// unlabelled and `blind` (what is there is not seen), none outside the image.
/// Returns the pairs (own, other) with their counts.
pub fn ring_pairs(labels: &[i32], blind: Option<&[bool]>, h: usize, w: usize) -> Result<Pairs> {
    check_len("labels", labels.len(), h * w)?;
    if let Some(b) = blind {
        check_len("blind", b.len(), h * w)?;
    }
    let n1 = i64::from(labels.iter().copied().max().unwrap_or(0).max(0)) + 1;
    let n = h * w;
    // pixels beside a label change, then grown by the 4-neighbourhood
    let mut edge = vec![false; n];
    for i in 0..h {
        for j in 0..w {
            let k = i * w + j;
            if j + 1 < w && labels[k] != labels[k + 1] {
                edge[k] = true;
                edge[k + 1] = true;
            }
            if i + 1 < h && labels[k] != labels[k + w] {
                edge[k] = true;
                edge[k + w] = true;
            }
        }
    }
    let near = |k: usize, i: usize, j: usize| {
        edge[k]
            || (j > 0 && edge[k - 1])
            || (j + 1 < w && edge[k + 1])
            || (i > 0 && edge[k - w])
            || (i + 1 < h && edge[k + w])
    };
    let seen_label = |k: usize| -> i64 {
        let l = labels[k];
        if l == 0 && blind.is_some_and(|b| b[k]) {
            n1
        } else {
            i64::from(l)
        }
    };
    let mut keys = Keys::default();
    for i in 0..h {
        for j in 0..w {
            let k = i * w + j;
            if labels[k] <= 0 || !near(k, i, j) {
                continue;
            }
            let a = i64::from(labels[k]);
            for dy in [-2isize, 0, 2] {
                for dx in [-2isize, 0, 2] {
                    if dy == 0 && dx == 0 {
                        continue;
                    }
                    let (y, x) = (i as isize + dy, j as isize + dx);
                    if y < 0 || x < 0 || y >= h as isize || x >= w as isize {
                        continue;
                    }
                    let b = seen_label(y as usize * w + x as usize);
                    if a != b && b >= 0 {
                        keys.push(a, b);
                    }
                }
            }
        }
    }
    keys.counted(n1 + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_of_two_labels() {
        let lab = [0, 1, 1, 0, 2, 0, 0, 0, 2];
        let b = bounding_boxes(&lab, 3, 3).unwrap_or_default();
        assert_eq!(b, vec![Some([0, 1, 1, 3]), Some([1, 3, 1, 3])]);
        assert_eq!(bounding_boxes(&[0, 0], 1, 2).unwrap_or_default(), vec![]);
    }

    #[test]
    fn pairs_sorted_and_counted() {
        let p = pair_counts(&[2, 1, 2, 1], &[0, 3, 0, 1], 4, None).unwrap_or_default();
        assert_eq!(p.a, vec![1, 1, 2]);
        assert_eq!(p.b, vec![1, 3, 0]);
        assert_eq!(p.count, vec![1, 1, 2]);
        let q = pair_counts(&[2, 2], &[0, 0], 4, Some(&[3, 4])).unwrap_or_default();
        assert_eq!(q.count, vec![7]);
        assert!(pair_counts(&[5], &[0], 4, None).is_err());
        assert!(pair_counts(&[1, 2], &[0], 4, None).is_err());
    }

    #[test]
    fn contacts_need_continuous_depth() {
        let lab = [1, 2, 2, 3];
        let d = [0.5, 0.5, 0.5, 0.9];
        let p = contacts(&lab, &d, 1, 4, 0.012).unwrap_or_default();
        assert_eq!((p.a, p.b, p.count), (vec![1, 2], vec![2, 1], vec![1, 1]));
        assert!(contacts(&lab, &d[..3], 1, 4, 0.012).is_err());
    }
}
