//! Exact search over tabulated task costs.
//!
//! Each task's cost `g_m(x)` is tabulated over its feasible box
//! `{0 ≤ x_s ≤ min(a_s, hi_m), lo_m ≤ Σx ≤ hi_m}` once. Teams are packed into one `u64`
//! with a guard bit above every species' field, so "`x ≤ r` componentwise" and `r − x` are
//! one subtraction each. The bound is the Lagrangian dual of the availability constraints,
//! exact per task on the tables; the search runs depth first over all tasks but the
//! largest, whose best answer for the remaining availability `r` is looked up: the prefix
//! minimum of its table over `x ≤ r` (or its entry at `x = r` under `assign_all`).
//!
//! This module builds the tables; the bound and the search over them are in `search`.

mod search;

use super::NormProblem;

pub use search::solve;

/// Most integer points of one task's feasible box for the table path.
pub const TABLE_LIMIT: u64 = 1 << 16;
/// Most table entries over all tasks.
const TOTAL_LIMIT: u64 = 1 << 18;
/// Most remaining-availability states `Π(a_s + 1)` for a dense lookup table of the last task.
const DENSE_LIMIT: u64 = 1 << 16;

/// Packing of teams into a `u64`, and the dense index of the availability grid.
struct Layout {
    shift: Vec<u32>,
    guard: u64,
    /// Strides of the dense mixed-radix index (radix `a_s + 1`), when the grid is small.
    stride: Option<Vec<u64>>,
    states: u64,
}

impl Layout {
    fn new(avail: &[u32]) -> Option<Layout> {
        let mut shift = Vec::with_capacity(avail.len());
        let (mut pos, mut guard) = (0u32, 0u64);
        for &a in avail {
            let bits = 32 - a.leading_zeros();
            if pos + bits + 1 > 64 {
                return None;
            }
            shift.push(pos);
            guard |= 1u64 << (pos + bits);
            pos += bits + 1;
        }
        let states = avail
            .iter()
            .fold(1u64, |acc, &a| acc.saturating_mul(a as u64 + 1));
        let stride = (states <= DENSE_LIMIT).then(|| {
            let mut st = Vec::with_capacity(avail.len());
            let mut acc = 1u64;
            for &a in avail {
                st.push(acc);
                acc *= a as u64 + 1;
            }
            st
        });
        Some(Layout {
            shift,
            guard,
            stride,
            states,
        })
    }
    fn pack(&self, x: &[u32]) -> u64 {
        x.iter()
            .zip(&self.shift)
            .map(|(&v, &sh)| (v as u64) << sh)
            .sum()
    }
    fn dense(&self, x: &[u32]) -> u64 {
        match &self.stride {
            Some(st) => x.iter().zip(st).map(|(&v, &s)| v as u64 * s).sum(),
            None => 0,
        }
    }
    /// `x ≤ r` componentwise, both packed.
    #[inline]
    fn le(&self, x: u64, r: u64) -> bool {
        ((r | self.guard) - x) & self.guard == self.guard
    }
}

/// One task's table.
struct Table {
    /// Entries' teams, N×S.
    xs: Vec<u32>,
    /// The same as f64, for pricing.
    xf: Vec<f64>,
    cost: Vec<f64>,
    packed: Vec<u64>,
    dense: Vec<u64>,
    count: Vec<u64>,
}

/// Every task's table and the packing they share.
pub struct Tables {
    layout: Layout,
    tables: Vec<Table>,
}

/// Number of integer points of `{0 ≤ x ≤ caps, lo ≤ Σx ≤ hi}`, saturating at `limit + 1`.
fn box_count(caps: &[u32], lo: u32, hi: u32, limit: u64) -> u64 {
    let product = caps
        .iter()
        .fold(1u64, |acc, &c| acc.saturating_mul(c as u64 + 1));
    let sum_caps: u64 = caps.iter().map(|&c| c as u64).sum();
    let hi = (hi as u64).min(sum_caps);
    if product > limit && hi > 1 << 14 {
        return limit + 1;
    }
    // ways[c]: points of the first species with sum c (saturating).
    let mut ways = vec![0u64; hi as usize + 1];
    ways[0] = 1;
    for &c in caps {
        let mut prefix = vec![0u64; ways.len() + 1];
        for i in 0..ways.len() {
            prefix[i + 1] = prefix[i].saturating_add(ways[i]);
        }
        for t in 0..ways.len() {
            let from = t.saturating_sub(c as usize);
            ways[t] = prefix[t + 1] - prefix[from];
        }
    }
    ways[(lo as u64).min(hi + 1) as usize..]
        .iter()
        .fold(0u64, |a, &b| a.saturating_add(b))
        .min(limit + 1)
}

struct Builder<'a> {
    s_n: usize,
    k_n: usize,
    dq: &'a [f64],
    caps: &'a [u32],
    suffix: Vec<u64>,
    lo: u64,
    hi: u64,
    levels: Vec<f64>,
    x: Vec<u32>,
    /// Packed and dense codes of the prefix, per level.
    codes: Vec<(u64, u64)>,
    layout: &'a Layout,
    dense_stride: Vec<u64>,
    squared: bool,
    out: Table,
}

impl Builder<'_> {
    fn rec(&mut self, s: usize, count: u64) {
        let (s_n, k_n) = (self.s_n, self.k_n);
        if s == s_n {
            let r = &self.levels[s_n * k_n..];
            let mut n2 = 0.0;
            for &v in r {
                n2 += v * v;
            }
            self.out
                .cost
                .push(if self.squared { n2 } else { n2.sqrt() });
            self.out.xs.extend_from_slice(&self.x);
            self.out.xf.extend(self.x.iter().map(|&v| v as f64));
            let (pk, dn) = self.codes[s_n];
            self.out.packed.push(pk);
            self.out.dense.push(dn);
            self.out.count.push(count);
            return;
        }
        let max_v = (self.caps[s] as u64).min(self.hi - count);
        let (pk, dn) = self.codes[s];
        let (sh, st) = (self.layout.shift[s], self.dense_stride[s]);
        for v in 0..=max_v {
            if count + v + self.suffix[s + 1] < self.lo {
                continue;
            }
            self.x[s] = v as u32;
            self.codes[s + 1] = (pk + (v << sh), dn + v * st);
            let vf = v as f64;
            let (head, tail) = self.levels.split_at_mut((s + 1) * k_n);
            let from = &head[s * k_n..];
            let d = &self.dq[s * k_n..(s + 1) * k_n];
            for k in 0..k_n {
                tail[k] = from[k] - vf * d[k];
            }
            self.rec(s + 1, count + v);
        }
        self.x[s] = 0;
    }
}

/// Each task's caps `min(a_s, hi_m)` and the number of table entries of all tasks, when
/// every task's box and all of them together are within the table path's limits (and the
/// teams pack into a `u64`).
fn caps_within_limits(available: &[u32], task_size: &[(u32, u32)]) -> Option<(Vec<Vec<u32>>, u64)> {
    Layout::new(available)?;
    let mut total = 0u64;
    let mut caps_all = Vec::with_capacity(task_size.len());
    for &(lo, hi) in task_size {
        let caps: Vec<u32> = available.iter().map(|&a| a.min(hi)).collect();
        let n = box_count(&caps, lo, hi, TABLE_LIMIT);
        if n > TABLE_LIMIT {
            return None;
        }
        total += n;
        if total > TOTAL_LIMIT {
            return None;
        }
        caps_all.push(caps);
    }
    Some((caps_all, total))
}

/// The number of table entries (teams of all tasks' boxes) of a problem of this
/// availability and these task sizes, or `None` when it does not fit the table path.
pub fn entries(available: &[u32], task_size: &[(u32, u32)]) -> Option<u64> {
    caps_within_limits(available, task_size).map(|(_, n)| n)
}

impl Tables {
    /// Tabulate every task, or `None` when a box is too large for the table path.
    pub fn build(p: &NormProblem) -> Option<Tables> {
        let layout = Layout::new(p.available())?;
        let (m_n, s_n) = (p.tasks(), p.species());
        let (caps_all, _) = caps_within_limits(p.available(), p.task_size())?;
        let mut tables = Vec::with_capacity(m_n);
        for m in 0..m_n {
            let (lo, hi) = p.task_size()[m];
            let caps = &caps_all[m];
            let k_n = p.dy[m].len();
            let mut suffix = vec![0u64; s_n + 1];
            for s in (0..s_n).rev() {
                suffix[s] = suffix[s + 1] + caps[s] as u64;
            }
            let mut levels = vec![0.0; (s_n + 1) * k_n];
            levels[..k_n].copy_from_slice(&p.dy[m]);
            let n_est = box_count(caps, lo, hi, TABLE_LIMIT) as usize;
            let mut b = Builder {
                s_n,
                k_n,
                dq: &p.dq[m],
                caps,
                suffix,
                lo: lo as u64,
                hi: hi as u64,
                levels,
                x: vec![0; s_n],
                codes: vec![(0, 0); s_n + 1],
                layout: &layout,
                dense_stride: layout.stride.clone().unwrap_or_else(|| vec![0; s_n]),
                squared: p.squared,
                out: Table {
                    xs: Vec::with_capacity(n_est * s_n),
                    xf: Vec::with_capacity(n_est * s_n),
                    cost: Vec::with_capacity(n_est),
                    packed: Vec::with_capacity(n_est),
                    dense: Vec::with_capacity(n_est),
                    count: Vec::with_capacity(n_est),
                },
            };
            b.rec(0, 0);
            tables.push(b.out);
        }
        Some(Tables { layout, tables })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_compares_componentwise() {
        let l = Layout::new(&[15, 1, 0, 3]).unwrap();
        let r = l.pack(&[7, 1, 0, 2]);
        assert!(l.le(l.pack(&[7, 1, 0, 2]), r));
        assert!(l.le(l.pack(&[0, 0, 0, 0]), r));
        assert!(!l.le(l.pack(&[8, 0, 0, 0]), r));
        assert!(!l.le(l.pack(&[0, 0, 0, 3]), r));
        assert_eq!(r - l.pack(&[3, 1, 0, 1]), l.pack(&[4, 0, 0, 1]));
        assert!(Layout::new(&[u32::MAX; 3]).is_none());
    }

    #[test]
    fn box_counts_match_enumeration() {
        assert_eq!(box_count(&[15, 15, 15], 0, 45, TABLE_LIMIT), 4096);
        assert_eq!(box_count(&[1; 11], 4, 4, TABLE_LIMIT), 330);
        assert_eq!(box_count(&[2, 3], 2, 3, TABLE_LIMIT), 6);
        assert_eq!(box_count(&[1; 40], 0, 40, 1000), 1001);
        assert_eq!(box_count(&[1; 40], 2, 2, 1000), 780);
    }
}
