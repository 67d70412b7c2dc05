//! Seraji's adaptive control law, the paper's (9)-(10), for a task of dimension `D`:
//!
//! ```text
//! F = d + Kp E + Kv E' + C Yd + B Yd' + A Yd''                                (9)
//! q = Wp E + Wv E'
//! d = k1 ∫q + h1 q,      Kp = k2 ∫q E' + h2 q E',    Kv = k3 ∫q E'' + h3 q E''   (10)
//! C = k4 ∫q Yd' + h4 q Yd',  B = k5 ∫q Yd'' ..., A = k6 ∫q Yd''' ...
//! ```
//! (primes on vectors in (10) are transposes). All gains start from zero, as in the
//! paper's simulations, and the integrals are trapezoidal at the sample period.

use arm_model::scenario::AdaptiveGains;
use nalgebra::{SMatrix, SVector};

/// What the law sees at one sample: the tracking error, its rate, and the reference
/// with its first two derivatives (zero for constraints, whose feedforward is omitted).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample<const D: usize> {
    pub e: SVector<f64, D>,
    pub e_dot: SVector<f64, D>,
    pub y_d: SVector<f64, D>,
    pub y_d_dot: SVector<f64, D>,
    pub y_d_ddot: SVector<f64, D>,
}

impl<const D: usize> Sample<D> {
    /// No error and no reference: what an unused coordinate of a law sees.
    pub fn zero() -> Self {
        let z = SVector::zeros();
        Sample { e: z, e_dot: z, y_d: z, y_d_dot: z, y_d_ddot: z }
    }

    /// A feedback-only sample, (14): the reference is Z_d = 0.
    pub fn feedback(e: SVector<f64, D>, e_dot: SVector<f64, D>) -> Self {
        let z = SVector::zeros();
        Sample { e, e_dot, y_d: z, y_d_dot: z, y_d_ddot: z }
    }
}

/// The integrands of (10) at one sample: q and q times each signal transposed.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Integrands<const D: usize> {
    q: SVector<f64, D>,
    /// q E', q E'', q Yd', q Yd'', q Yd''' in that order.
    outer: [SMatrix<f64, D, D>; 5],
}

/// The weights of (10)'s q = Wp E + Wv E', diagonal: one per coordinate. A law of one
/// task weighs every coordinate alike (W_p = wp I); the centralized law on Y = [X; Z]
/// weighs each coordinate with its own task's weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights<const D: usize> {
    pub wp: SVector<f64, D>,
    pub wv: SVector<f64, D>,
}

impl<const D: usize> Weights<D> {
    /// W_p = wp I, W_v = wv I.
    pub fn uniform(g: &AdaptiveGains) -> Self {
        Weights { wp: SVector::repeat(g.wp), wv: SVector::repeat(g.wv) }
    }
}

impl<const D: usize> Integrands<D> {
    fn of(w: &Weights<D>, s: &Sample<D>) -> Self {
        // Component by component, as wp * e for a scalar wp: the same bits.
        let q = s.e.component_mul(&w.wp) + s.e_dot.component_mul(&w.wv);
        let signals = [s.e, s.e_dot, s.y_d, s.y_d_dot, s.y_d_ddot];
        Integrands { q, outer: signals.map(|x| q * x.transpose()) }
    }
}

/// The adaptive state of one controller: the running integrals of (10).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveLaw<const D: usize> {
    integral: Integrands<D>,
    last: Option<Integrands<D>>,
}

impl<const D: usize> Default for AdaptiveLaw<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize> AdaptiveLaw<D> {
    /// All gains zero, no history.
    pub fn new() -> Self {
        let zero = Integrands { q: SVector::zeros(), outer: [SMatrix::zeros(); 5] };
        AdaptiveLaw { integral: zero, last: None }
    }

    /// Takes one sample, advances the integrals by the trapezoid rule over the period
    /// `dt` since the last sample (nothing on the first), and returns the force (9).
    pub fn force(&mut self, gains: &AdaptiveGains, s: &Sample<D>, dt: f64) -> SVector<f64, D> {
        self.weighted_force(gains, &Weights::uniform(gains), s, dt)
    }

    /// [`AdaptiveLaw::force`] with the k and h of `gains` and a weight per coordinate.
    pub fn weighted_force(
        &mut self,
        gains: &AdaptiveGains,
        weights: &Weights<D>,
        s: &Sample<D>,
        dt: f64,
    ) -> SVector<f64, D> {
        let now = Integrands::of(weights, s);
        if let Some(last) = &self.last {
            let half = 0.5 * dt;
            self.integral.q += (now.q + last.q) * half;
            for (acc, (a, b)) in self.integral.outer.iter_mut().zip(now.outer.iter().zip(&last.outer)) {
                *acc += (a + b) * half;
            }
        }
        self.last = Some(now);

        let (k, h) = (&gains.k, &gains.h);
        let d = self.integral.q * k[0] + now.q * h[0];
        let gain = |i: usize| self.integral.outer[i] * k[i + 1] + now.outer[i] * h[i + 1];
        let signals = [s.e, s.e_dot, s.y_d, s.y_d_dot, s.y_d_ddot];
        let mut f = d;
        for (i, x) in signals.iter().enumerate() {
            f += gain(i) * x;
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector1, Vector2};

    fn gains(k: [f64; 6], h: [f64; 6], wp: f64, wv: f64) -> AdaptiveGains {
        AdaptiveGains { k, h, wp, wv }
    }

    /// Constant error e = 1, Wp = 2, k1 = k2 = 1, dt = 0.1. By hand: q = 2 each sample,
    /// so after sample k the trapezoid gives ∫q = ∫qE = 0.2 k and F = d + Kp e = 0.4 k.
    #[test]
    fn constant_error_worked_by_hand() {
        let g = gains([1.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0; 6], 2.0, 0.0);
        let mut law = AdaptiveLaw::<1>::new();
        let s = Sample::feedback(Vector1::new(1.0), Vector1::new(0.0));
        for k in 0..5 {
            let f = law.force(&g, &s, 0.1)[0];
            assert!((f - 0.4 * k as f64).abs() < 1e-12, "sample {k}: {f}");
        }
    }

    /// A ramp e = t with Wp = 1, k1 = 1, h1 = 0.5: the trapezoid is exact for a linear
    /// integrand, so F = d = t^2/2 + 0.5 t at every sample.
    #[test]
    fn ramp_error_integrates_exactly_and_h_adds_the_proportional_term() {
        let g = gains([1.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0, 0.0);
        let mut law = AdaptiveLaw::<1>::new();
        for k in 0..6 {
            let t = 0.1 * k as f64;
            let f = law.force(&g, &Sample::feedback(Vector1::new(t), Vector1::new(0.0)), 0.1)[0];
            assert!((f - (t * t / 2.0 + 0.5 * t)).abs() < 1e-12, "t = {t}: {f}");
        }
    }

    /// Two dimensions, feedforward only (k6 = 1, Wv = 1): q = E' = (1, 0), constant
    /// Yd'' = (0, 3). After two samples at dt = 1: A = ∫q Yd''' = [[0, 3], [0, 0]] * 1,
    /// so F = A Yd'' = (9, 0).
    #[test]
    fn feedforward_gain_is_an_outer_product_integral() {
        let g = gains([0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.0; 6], 0.0, 1.0);
        let mut law = AdaptiveLaw::<2>::new();
        let s = Sample {
            e: Vector2::zeros(),
            e_dot: Vector2::new(1.0, 0.0),
            y_d: Vector2::zeros(),
            y_d_dot: Vector2::zeros(),
            y_d_ddot: Vector2::new(0.0, 3.0),
        };
        assert_eq!(law.force(&g, &s, 1.0), Vector2::zeros());
        assert!((law.force(&g, &s, 1.0) - Vector2::new(9.0, 0.0)).norm() < 1e-12);
    }
}
