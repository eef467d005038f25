//! An exact sum of f64 values, rounded once at the end: the same result whatever the order
//! the values come in, so totals gathered piece by piece (components joined as a streamed
//! mesh arrives) equal the totals of one pass over the whole.
//!
//! Values of ordinary magnitude (about 2^-107 to 2^95) are added into a fixed-point
//! accumulator of 32-bit limbs held in 64-bit integers, whose carries are propagated only
//! now and then (a small superaccumulator: Neal, "Fast exact summation using small and
//! large superaccumulators", 2015): a shift and three integer additions per value. Others
//! go to a nonoverlapping expansion: partial sums in increasing magnitude whose exact total
//! is their exact sum, each new value merged in by error-free additions (Knuth's TwoSum),
//! zero parts dropped (Shewchuk, "Adaptive precision floating-point arithmetic and fast
//! robust geometric predicates", 1997, Grow-Expansion with zero elimination). The value is
//! the exact total of both rounded to nearest, ties to even: the limbs joined to the
//! expansion, its top parts added from the largest down until one addition is inexact, and
//! that rounding corrected when the parts below push a halfway case over (the method of
//! Python's `math.fsum`). Non-finite values are summed apart and win, as in ordinary
//! arithmetic.

/// Limbs of the fixed-point part: 32 bits each, the lowest weighing `2^-LOW`.
const LIMBS: usize = 9;
const LOW: i32 = 160;

/// An exact running sum (see the module comment).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct ExactSum {
    /// Fixed point: limb `i` weighs `2^(32 i - LOW)`. Values whose bits all fall in
    /// `2^-LOW..2^(32 LIMBS - 32 - LOW)` go here (one shift and three integer additions).
    limbs: [i64; LIMBS],
    /// Additions to `limbs` since their carries were last propagated.
    unnormalised: u32,
    /// Nonoverlapping parts, increasing in magnitude, for the values outside that range;
    /// the sum is their exact total plus the limbs'.
    parts: Vec<f64>,
    /// The sum of the non-finite values added (and of additions that overflowed).
    special: Option<f64>,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum { limbs: [0; LIMBS], unnormalised: 0, parts: Vec::new(), special: None }
    }
}

impl ExactSum {
    /// Adds `x` exactly.
    pub(crate) fn add(&mut self, x: f64) {
        let bits = x.to_bits();
        let exponent = ((bits >> 52) & 0x7ff) as i32;
        if exponent != 0 && exponent != 0x7ff {
            // x = m 2^e with a 53-bit integer m; its lowest bit at position p above 2^-LOW.
            let m = (bits & ((1 << 52) - 1)) | (1 << 52);
            let p = exponent - 1075 + LOW;
            if p >= 0 && p as usize + 53 <= 32 * (LIMBS - 1) {
                let (k, v) = ((p >> 5) as usize, u128::from(m) << (p & 31));
                let pieces = [(v & 0xffff_ffff) as i64, ((v >> 32) & 0xffff_ffff) as i64, (v >> 64) as i64];
                let negative = bits >> 63 == 1;
                for (limb, piece) in self.limbs[k..k + 3].iter_mut().zip(pieces) {
                    *limb += if negative { -piece } else { piece };
                }
                self.unnormalised += 1;
                if self.unnormalised == 1 << 30 {
                    self.normalise();
                }
                return;
            }
        }
        if x != 0.0 {
            self.add_part(x);
        }
    }

    /// Propagates the limbs' carries: every limb but the top one in `0..2^32`.
    fn normalise(&mut self) {
        for i in 0..LIMBS - 1 {
            let carry = self.limbs[i] >> 32;
            self.limbs[i] -= carry << 32;
            self.limbs[i + 1] += carry;
        }
        self.unnormalised = 0;
    }

    /// Adds `x` to the expansion.
    fn add_part(&mut self, mut x: f64) {
        if !x.is_finite() {
            self.special = Some(self.special.unwrap_or(0.0) + x);
            return;
        }
        let mut kept = 0;
        for j in 0..self.parts.len() {
            let mut y = self.parts[j];
            if x.abs() < y.abs() {
                std::mem::swap(&mut x, &mut y);
            }
            let hi = x + y;
            let lo = y - (hi - x);
            if lo != 0.0 {
                self.parts[kept] = lo;
                kept += 1;
            }
            x = hi;
        }
        self.parts.truncate(kept);
        if x.is_finite() {
            self.parts.push(x);
        } else {
            self.special = Some(self.special.unwrap_or(0.0) + x);
        }
    }

    /// Adds everything `other` holds.
    pub(crate) fn merge(&mut self, other: &ExactSum) {
        let mut other_limbs = other.clone();
        other_limbs.normalise();
        self.normalise();
        for (a, b) in self.limbs.iter_mut().zip(other_limbs.limbs) {
            *a += b;
        }
        self.unnormalised = 1;
        for &p in &other.parts {
            self.add_part(p);
        }
        if let Some(s) = other.special {
            self.add_part(s);
        }
    }

    /// The sum, correctly rounded.
    pub(crate) fn value(&self) -> f64 {
        if let Some(s) = self.special {
            return s;
        }
        // The limbs as exact f64 values (32-bit halves of each), into the expansion.
        let mut all = self.clone();
        all.normalise();
        for (i, limb) in all.limbs.into_iter().enumerate() {
            let scale = 2f64.powi(32 * i as i32 - LOW);
            let (hi, lo) = (limb >> 32, limb & 0xffff_ffff);
            for (half, weight) in [(lo, scale), (hi, scale * 2f64.powi(32))] {
                if half != 0 {
                    all.add_part(half as f64 * weight);
                }
            }
        }
        if let Some(s) = all.special {
            return s;
        }
        let p = &all.parts;
        let Some(mut n) = p.len().checked_sub(1) else {
            return 0.0;
        };
        let mut hi = p[n];
        let mut lo = 0.0;
        while n > 0 {
            let x = hi;
            n -= 1;
            hi = x + p[n];
            lo = p[n] - (hi - x);
            if lo != 0.0 {
                break;
            }
        }
        // `hi` is `lo` away from the total of the parts added; the parts below `n` decide a
        // halfway case in the direction they lean.
        if n > 0 && ((lo < 0.0 && p[n - 1] < 0.0) || (lo > 0.0 && p[n - 1] > 0.0)) {
            let y = 2.0 * lo;
            let x = hi + y;
            if x - hi == y {
                hi = x;
            }
        }
        hi
    }
}

#[cfg(test)]
mod tests {
    use super::ExactSum;

    fn sum(values: &[f64]) -> f64 {
        let mut s = ExactSum::default();
        values.iter().for_each(|&v| s.add(v));
        s.value()
    }

    #[test]
    fn cancellation_and_tiny_terms_are_exact() {
        assert_eq!(sum(&[1e100, 1.0, -1e100]), 1.0);
        assert_eq!(sum(&[0.1; 10]), 1.0);
        assert_eq!(sum(&[]), 0.0);
        // 1 + 2^-53 is a tie that rounds to even (1); a further 2^-100 pushes it up.
        let half_ulp = f64::EPSILON / 2.0;
        assert_eq!(sum(&[1.0, half_ulp]), 1.0);
        assert_eq!(sum(&[1.0, half_ulp, 2f64.powi(-100)]), 1.0 + f64::EPSILON);
        assert!(sum(&[1.0, f64::NAN]).is_nan());
        assert_eq!(sum(&[1.0, f64::INFINITY]), f64::INFINITY);
    }

    #[test]
    fn the_order_does_not_change_the_result() {
        // A deterministic spread of magnitudes and signs.
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let values: Vec<f64> = (0..2000)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let m = (x >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
                m * 10f64.powi((i % 17) - 8)
            })
            .collect();
        let forward = sum(&values);
        let mut reversed = values.clone();
        reversed.reverse();
        assert_eq!(forward.to_bits(), sum(&reversed).to_bits());
        // Two halves summed apart and merged, as components joined late are.
        let (mut a, mut b) = (ExactSum::default(), ExactSum::default());
        values.iter().step_by(2).for_each(|&v| a.add(v));
        values.iter().skip(1).step_by(2).for_each(|&v| b.add(v));
        b.merge(&a);
        assert_eq!(forward.to_bits(), b.value().to_bits());
        // And it is the correctly rounded sum: exact in i128 fixed point for these values.
        let scale = 2f64.powi(80);
        let fixed: i128 = values.iter().map(|&v| (v * scale) as i128).sum();
        assert!((forward - fixed as f64 / scale).abs() <= forward.abs() * f64::EPSILON);
        // Magnitudes from 1e-45 to 1e45, both sides of the fixed-point range, and their
        // negatives: the sum is 0 whatever the order.
        let wide: Vec<f64> =
            values.iter().enumerate().map(|(i, v)| v * 10f64.powi((i % 91) as i32 - 45)).collect();
        let mut both: Vec<f64> =
            wide.iter().chain(wide.iter().map(|v| -v).collect::<Vec<_>>().iter()).copied().collect();
        assert_eq!(sum(&both), 0.0);
        both.reverse();
        assert_eq!(sum(&both), 0.0);
        let mut a = ExactSum::default();
        wide.iter().rev().for_each(|&v| a.add(v));
        assert_eq!(sum(&wide).to_bits(), a.value().to_bits());
        // Each term to one sum, as components joined late are: the same bits.
        let mut parts: Vec<ExactSum> = wide
            .iter()
            .map(|&v| {
                let mut s = ExactSum::default();
                s.add(v);
                s
            })
            .collect();
        let last = parts.pop().unwrap();
        let joined = parts.iter().fold(last, |mut acc, p| {
            acc.merge(p);
            acc
        });
        assert_eq!(joined.value().to_bits(), a.value().to_bits());
    }
}
