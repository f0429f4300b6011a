//! Shortest Reeds–Shepp and Dubins curves for a class (1,1) robot, and their sampling.
//!
//! The Reeds–Shepp word families (CSC, CCC, CCCC, CCSC, CCSCC with time-flip and
//! reflection symmetries) follow Reeds and Shepp (1990) as restated by Kavraki's group in
//! OMPL; the Dubins words are the six classical ones.

use crate::geom::pose;
use crate::geom::{wrap_angle, Pose};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Kind of elementary motion of a curve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum SegKind {
    /// Arc turning left (counter-clockwise when driving forward).
    Left,
    /// Straight line.
    Straight,
    /// Arc turning right.
    Right,
}

/// One elementary motion: its kind and signed length in metres (negative = reverse).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurveSeg {
    /// Motion kind.
    pub kind: SegKind,
    /// Signed length (m); negative when driven in reverse.
    pub length: f64,
}

/// A sequence of arcs of radius `radius` and straight lines from a start pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// Elementary motions in driving order.
    pub segs: Vec<CurveSeg>,
    /// Turning radius of the arcs (m).
    pub radius: f64,
}

const ZERO: f64 = 10.0 * f64::EPSILON;

impl Curve {
    /// Total driven length (m).
    pub fn length(&self) -> f64 {
        self.segs.iter().map(|s| s.length.abs()).sum()
    }

    /// Number of changes of driving direction.
    pub fn cusps(&self) -> usize {
        let dirs: Vec<bool> = self
            .segs
            .iter()
            .filter(|s| s.length.abs() > 1e-9)
            .map(|s| s.length < 0.0)
            .collect();
        dirs.windows(2).filter(|w| w[0] != w[1]).count()
    }

    /// Pose reached after driving `s` metres (unsigned, along the curve) from `start`,
    /// with a flag telling whether the robot drives in reverse there.
    pub fn pose_at(&self, start: &Pose, s: f64) -> (Pose, bool) {
        let mut q = *start;
        let mut left = s;
        let mut rev = false;
        for seg in &self.segs {
            let l = seg.length.abs();
            if l < 1e-12 {
                continue;
            }
            rev = seg.length < 0.0;
            let take = left.min(l);
            q = advance(&q, seg.kind, take * seg.length.signum(), self.radius);
            left -= take;
            if left <= 0.0 {
                break;
            }
        }
        (q, rev)
    }

    /// End pose of the curve.
    pub fn end(&self, start: &Pose) -> Pose {
        let mut q = *start;
        for seg in &self.segs {
            q = advance(&q, seg.kind, seg.length, self.radius);
        }
        q
    }

    /// The poses of [`Curve::sample`] one by one, in any order, without computing the others: a
    /// collision test can stop at the first colliding pose (most curves that collide do so over
    /// many poses, found by a coarse pass over a few of them).
    pub fn sampler(&self, start: &Pose, step: f64) -> Sampler {
        let mut segs = Vec::with_capacity(self.segs.len());
        let mut q = *start;
        let mut count = 1;
        for seg in &self.segs {
            let l = seg.length.abs();
            if l < 1e-12 {
                continue;
            }
            let n = (l / step).ceil().max(1.0) as usize;
            let (s0, c0) = q.heading.sin_cos();
            segs.push(SampledSeg {
                first: count,
                n,
                start: q,
                s0,
                c0,
                seg: *seg,
            });
            count += n;
            q = advance(&q, seg.kind, seg.length, self.radius);
        }
        Sampler {
            start: *start,
            first_reverse: self.segs.first().map(|s| s.length < 0.0).unwrap_or(false),
            radius: self.radius,
            segs,
            count,
        }
    }

    /// Poses at most `step` metres apart along the curve, both ends included, each with its
    /// reverse flag.
    pub fn sample(&self, start: &Pose, step: f64) -> Vec<(Pose, bool)> {
        let mut out = vec![(
            *start,
            self.segs.first().map(|s| s.length < 0.0).unwrap_or(false),
        )];
        let mut q = *start;
        for seg in &self.segs {
            let l = seg.length.abs();
            if l < 1e-12 {
                continue;
            }
            let n = (l / step).ceil().max(1.0) as usize;
            let rev = seg.length < 0.0;
            // `advance` from `q` at each sample, with the start's sine and cosine computed once
            // (the same numbers: the trigonometry was a tenth of the planning time).
            let (s0, c0) = q.heading.sin_cos();
            for k in 1..=n {
                let d = seg.length * k as f64 / n as f64;
                out.push((along(&q, (s0, c0), seg.kind, d, self.radius), rev));
            }
            q = advance(&q, seg.kind, seg.length, self.radius);
        }
        out
    }
}

/// One motion of a [`Sampler`]: where its poses start in the sequence and from which pose.
#[derive(Debug, Clone, Copy)]
struct SampledSeg {
    /// Index of its first pose (the one after its start).
    first: usize,
    /// Number of poses.
    n: usize,
    /// Pose where the motion starts.
    start: Pose,
    /// Sine of the start heading.
    s0: f64,
    /// Cosine of the start heading.
    c0: f64,
    /// The motion.
    seg: CurveSeg,
}

/// Random access to the poses of [`Curve::sample`]: pose `k` is computed by the same arithmetic,
/// so it is the same number as the `k`-th element of the vector.
#[derive(Debug, Clone)]
pub struct Sampler {
    /// Pose 0.
    start: Pose,
    /// Reverse flag of pose 0.
    first_reverse: bool,
    /// Turning radius of the arcs (m).
    radius: f64,
    /// The motions that have poses, in order.
    segs: Vec<SampledSeg>,
    /// Number of poses.
    count: usize,
}

impl Sampler {
    /// Number of poses (at least one: the start).
    pub fn len(&self) -> usize {
        self.count
    }

    /// Always false: the start is a pose.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Pose `k` (`k < len()`) and its reverse flag.
    pub fn pose(&self, k: usize) -> (Pose, bool) {
        if k == 0 {
            return (self.start, self.first_reverse);
        }
        // The motion holding pose k: the last one whose first pose is at most k.
        let m = self.segs.partition_point(|s| s.first <= k) - 1;
        let SampledSeg {
            first,
            n,
            start: q,
            s0,
            c0,
            seg,
        } = self.segs[m];
        let kk = k - first + 1;
        let d = seg.length * kk as f64 / n as f64;
        (
            along(&q, (s0, c0), seg.kind, d, self.radius),
            seg.length < 0.0,
        )
    }
}

/// The pose `d` signed metres along one elementary motion from `q`, given the sine and cosine of
/// `q`'s heading (computed once per motion by [`Curve::sample`] and [`Sampler`], which must give
/// the same numbers).
pub(crate) fn along(q: &Pose, (s0, c0): (f64, f64), kind: SegKind, d: f64, radius: f64) -> Pose {
    match kind {
        SegKind::Straight => pose(q.x + d * c0, q.y + d * s0, q.heading),
        SegKind::Left | SegKind::Right => {
            let curvature = if kind == SegKind::Left {
                1.0 / radius
            } else {
                -1.0 / radius
            };
            let th = q.heading + curvature * d;
            let (s1, c1) = th.sin_cos();
            pose(
                q.x + (s1 - s0) / curvature,
                q.y - (c1 - c0) / curvature,
                wrap_angle(th),
            )
        }
    }
}

/// Drives `s` signed metres of one elementary motion from `q`.
pub fn advance(q: &Pose, kind: SegKind, s: f64, r: f64) -> Pose {
    match kind {
        SegKind::Straight => pose(
            q.x + s * q.heading.cos(),
            q.y + s * q.heading.sin(),
            q.heading,
        ),
        SegKind::Left | SegKind::Right => {
            let k = if kind == SegKind::Left {
                1.0 / r
            } else {
                -1.0 / r
            };
            let th = q.heading + k * s;
            pose(
                q.x + (th.sin() - q.heading.sin()) / k,
                q.y - (th.cos() - q.heading.cos()) / k,
                wrap_angle(th),
            )
        }
    }
}

fn mod2pi_sym(x: f64) -> f64 {
    // Into [-pi, pi], as the reference formulas expect.
    let mut v = x % (2.0 * PI);
    if v < -PI {
        v += 2.0 * PI;
    } else if v > PI {
        v -= 2.0 * PI;
    }
    v
}

fn polar(x: f64, y: f64) -> (f64, f64) {
    ((x * x + y * y).sqrt(), y.atan2(x))
}

fn tau_omega(u: f64, v: f64, xi: f64, eta: f64, phi: f64) -> (f64, f64) {
    let delta = mod2pi_sym(u - v);
    let a = u.sin() - delta.sin();
    let b = u.cos() - delta.cos() - 1.0;
    let t1 = (eta * a - xi * b).atan2(xi * a + eta * b);
    let t2 = 2.0 * (delta.cos() - v.cos() - u.cos()) + 3.0;
    let tau = if t2 < 0.0 {
        mod2pi_sym(t1 + PI)
    } else {
        mod2pi_sym(t1)
    };
    let omega = mod2pi_sym(tau - u + v - phi);
    (tau, omega)
}

fn lp_sp_lp(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let (u, t) = polar(x - sphi, y - 1.0 + cphi);
    if t >= -ZERO {
        let v = mod2pi_sym(phi - t);
        if v >= -ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_sp_rp(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let (u1, t1) = polar(x + sphi, y - 1.0 - cphi);
    let u1 = u1 * u1;
    if u1 >= 4.0 {
        let u = (u1 - 4.0).sqrt();
        let theta = 2.0f64.atan2(u);
        let t = mod2pi_sym(t1 + theta);
        let v = mod2pi_sym(t - phi);
        if t >= -ZERO && v >= -ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_rm_l(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x - sphi;
    let eta = y - 1.0 + cphi;
    let (u1, theta) = polar(xi, eta);
    if u1 <= 4.0 {
        let u = -2.0 * (0.25 * u1).asin();
        let t = mod2pi_sym(theta + 0.5 * u + PI);
        let v = mod2pi_sym(phi - t + u);
        if t >= -ZERO && u <= ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_rup_lum_rm(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x + sphi;
    let eta = y - 1.0 - cphi;
    let rho = 0.25 * (2.0 + (xi * xi + eta * eta).sqrt());
    if rho <= 1.0 {
        let u = rho.acos();
        let (t, v) = tau_omega(u, -u, xi, eta, phi);
        if t >= -ZERO && v <= ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_rum_lum_rp(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x + sphi;
    let eta = y - 1.0 - cphi;
    let rho = (20.0 - xi * xi - eta * eta) / 16.0;
    if (0.0..=1.0).contains(&rho) {
        let u = -rho.acos();
        if u >= -0.5 * PI {
            let (t, v) = tau_omega(u, u, xi, eta, phi);
            if t >= -ZERO && v >= -ZERO {
                return Some((t, u, v));
            }
        }
    }
    None
}

fn lp_rm_sm_lm(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x - sphi;
    let eta = y - 1.0 + cphi;
    let (rho, theta) = polar(xi, eta);
    if rho >= 2.0 {
        let r = (rho * rho - 4.0).sqrt();
        let u = 2.0 - r;
        let t = mod2pi_sym(theta + r.atan2(-2.0));
        let v = mod2pi_sym(phi - 0.5 * PI - t);
        if t >= -ZERO && u <= ZERO && v <= ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_rm_sm_rm(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x + sphi;
    let eta = y - 1.0 - cphi;
    let (rho, theta) = polar(-eta, xi);
    if rho >= 2.0 {
        let t = theta;
        let u = 2.0 - rho;
        let v = mod2pi_sym(t + 0.5 * PI - phi);
        if t >= -ZERO && u <= ZERO && v <= ZERO {
            return Some((t, u, v));
        }
    }
    None
}

fn lp_rm_s_lm_rp(x: f64, y: f64, phi: f64, (sphi, cphi): (f64, f64)) -> Option<(f64, f64, f64)> {
    let xi = x + sphi;
    let eta = y - 1.0 - cphi;
    let (rho, _theta) = polar(xi, eta);
    if rho >= 2.0 {
        let u = 4.0 - (rho * rho - 4.0).sqrt();
        if u <= ZERO {
            let t = mod2pi_sym(((4.0 - u) * xi - 2.0 * eta).atan2(-2.0 * xi + (u - 4.0) * eta));
            let v = mod2pi_sym(t - phi);
            if t >= -ZERO && v >= -ZERO {
                return Some((t, u, v));
            }
        }
    }
    None
}

use SegKind::{Left as L, Right as R, Straight as S};

/// A Reeds–Shepp word of at most five motions, held inline (the searches ask for thousands of
/// curve sets: a vector per word was a good part of their cost).
#[derive(Clone, Copy)]
struct Word {
    n: usize,
    segs: [(SegKind, f64); 5],
}

impl Word {
    fn segs(&self) -> &[(SegKind, f64)] {
        &self.segs[..self.n]
    }
    /// Total unit length.
    fn len(&self) -> f64 {
        self.segs().iter().map(|(_, l)| l.abs()).sum::<f64>()
    }
}

/// Collects every admissible Reeds–Shepp word between normalised poses (unit radius):
/// each entry is a list of (kind, signed unit length).
fn rs_candidates(x: f64, y: f64, phi: f64) -> Vec<Word> {
    let mut out: Vec<Word> = Vec::with_capacity(48);
    let flip = |k: SegKind| match k {
        L => R,
        R => L,
        S => S,
    };
    // Adds a word found for the transformed problem, undoing time flip and reflection.
    let mut push = |kinds: &[SegKind], lens: &[f64], timeflip: bool, reflect: bool| {
        let mut w = Word {
            n: 0,
            segs: [(S, 0.0); 5],
        };
        for (&k, &l) in kinds.iter().zip(lens) {
            w.segs[w.n] = (
                if reflect { flip(k) } else { k },
                if timeflip { -l } else { l },
            );
            w.n += 1;
        }
        out.push(w);
    };
    let h = 0.5 * PI;
    // The transformed problems' heading is phi or -phi: their sines and cosines, once (each word
    // asked for them again).
    let trig_p = phi.sin_cos();
    let trig_n = (-phi).sin_cos();
    // CSC
    for (tf, rf) in [(false, false), (true, false), (false, true), (true, true)] {
        let (xx, yy, pp) = transform(x, y, phi, tf, rf);
        let trig = if tf == rf { trig_p } else { trig_n };
        if let Some((t, u, v)) = lp_sp_lp(xx, yy, pp, trig) {
            push(&[L, S, L], &[t, u, v], tf, rf);
        }
        if let Some((t, u, v)) = lp_sp_rp(xx, yy, pp, trig) {
            push(&[L, S, R], &[t, u, v], tf, rf);
        }
    }
    // CCC
    let xb = x * trig_p.1 + y * trig_p.0;
    let yb = x * trig_p.0 - y * trig_p.1;
    for (tf, rf) in [(false, false), (true, false), (false, true), (true, true)] {
        let (xx, yy, pp) = transform(x, y, phi, tf, rf);
        let trig = if tf == rf { trig_p } else { trig_n };
        if let Some((t, u, v)) = lp_rm_l(xx, yy, pp, trig) {
            push(&[L, R, L], &[t, u, v], tf, rf);
        }
        let (xx, yy, pp) = transform(xb, yb, phi, tf, rf);
        if let Some((t, u, v)) = lp_rm_l(xx, yy, pp, trig) {
            push(&[L, R, L], &[v, u, t], tf, rf);
        }
    }
    // CCCC
    for (tf, rf) in [(false, false), (true, false), (false, true), (true, true)] {
        let (xx, yy, pp) = transform(x, y, phi, tf, rf);
        let trig = if tf == rf { trig_p } else { trig_n };
        if let Some((t, u, v)) = lp_rup_lum_rm(xx, yy, pp, trig) {
            push(&[L, R, L, R], &[t, u, -u, v], tf, rf);
        }
        if let Some((t, u, v)) = lp_rum_lum_rp(xx, yy, pp, trig) {
            push(&[L, R, L, R], &[t, u, u, v], tf, rf);
        }
    }
    // CCSC
    for (tf, rf) in [(false, false), (true, false), (false, true), (true, true)] {
        let (xx, yy, pp) = transform(x, y, phi, tf, rf);
        let trig = if tf == rf { trig_p } else { trig_n };
        if let Some((t, u, v)) = lp_rm_sm_lm(xx, yy, pp, trig) {
            push(&[L, R, S, L], &[t, -h, u, v], tf, rf);
        }
        if let Some((t, u, v)) = lp_rm_sm_rm(xx, yy, pp, trig) {
            push(&[L, R, S, R], &[t, -h, u, v], tf, rf);
        }
        let (xx, yy, pp) = transform(xb, yb, phi, tf, rf);
        if let Some((t, u, v)) = lp_rm_sm_lm(xx, yy, pp, trig) {
            push(&[L, S, R, L], &[v, u, -h, t], tf, rf);
        }
        if let Some((t, u, v)) = lp_rm_sm_rm(xx, yy, pp, trig) {
            push(&[R, S, R, L], &[v, u, -h, t], tf, rf);
        }
    }
    // CCSCC
    for (tf, rf) in [(false, false), (true, false), (false, true), (true, true)] {
        let (xx, yy, pp) = transform(x, y, phi, tf, rf);
        let trig = if tf == rf { trig_p } else { trig_n };
        if let Some((t, u, v)) = lp_rm_s_lm_rp(xx, yy, pp, trig) {
            push(&[L, R, S, L, R], &[t, -h, u, -h, v], tf, rf);
        }
    }
    out
}

fn transform(x: f64, y: f64, phi: f64, timeflip: bool, reflect: bool) -> (f64, f64, f64) {
    match (timeflip, reflect) {
        (false, false) => (x, y, phi),
        (true, false) => (-x, y, -phi),
        (false, true) => (x, -y, -phi),
        (true, true) => (-x, -y, phi),
    }
}

fn normalise(a: &Pose, b: &Pose, r: f64) -> (f64, f64, f64) {
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let (s, c) = a.heading.sin_cos();
    (
        (c * dx + s * dy) / r,
        (-s * dx + c * dy) / r,
        b.heading - a.heading,
    )
}

fn to_curve(word: &[(SegKind, f64)], r: f64) -> Curve {
    Curve {
        segs: word
            .iter()
            .filter(|(_, l)| l.abs() > 1e-12)
            .map(|&(kind, l)| CurveSeg {
                kind,
                length: l * r,
            })
            .collect(),
        radius: r,
    }
}

/// Every admissible Reeds–Shepp curve from `a` to `b`, shortest first.
pub fn reeds_shepp_all(a: &Pose, b: &Pose, r: f64) -> Vec<Curve> {
    reeds_shepp_shortest(a, b, r, usize::MAX)
}

/// The `k` first curves of [`reeds_shepp_all`] (the same curves in the same order), without
/// building the others.
pub fn reeds_shepp_shortest(a: &Pose, b: &Pose, r: f64, k: usize) -> Vec<Curve> {
    let (x, y, phi) = normalise(a, b, r);
    let mut words: Vec<(f64, Word)> = rs_candidates(x, y, phi)
        .into_iter()
        .map(|w| (w.len(), w))
        .collect();
    // Stable: ties keep the order of the words, as before.
    words.sort_by(|p, q| p.0.total_cmp(&q.0));
    words
        .iter()
        .take(k)
        .map(|(_, w)| to_curve(w.segs(), r))
        .collect()
}

/// Shortest Reeds–Shepp curve from `a` to `b` with turning radius `r`.
pub fn reeds_shepp(a: &Pose, b: &Pose, r: f64) -> Curve {
    let (x, y, phi) = normalise(a, b, r);
    let words = rs_candidates(x, y, phi);
    let best = words.iter().min_by(|p, q| p.len().total_cmp(&q.len()));
    match best {
        Some(w) => to_curve(w.segs(), r),
        None => Curve {
            segs: Vec::new(),
            radius: r,
        },
    }
}

fn mod2pi_pos(x: f64) -> f64 {
    x.rem_euclid(2.0 * PI)
}

/// Every admissible Dubins curve (forward only) from `a` to `b`, shortest first.
pub fn dubins_all(a: &Pose, b: &Pose, r: f64) -> Vec<Curve> {
    dubins_shortest(a, b, r, usize::MAX)
}

/// The `k` first curves of [`dubins_all`] (the same curves in the same order), without building
/// the others.
pub fn dubins_shortest(a: &Pose, b: &Pose, r: f64, k: usize) -> Vec<Curve> {
    let dx = b.x - a.x;
    let dy = b.y - a.y;
    let d = (dx * dx + dy * dy).sqrt() / r;
    let th = if d > 0.0 { dy.atan2(dx) } else { 0.0 };
    let al = mod2pi_pos(a.heading - th);
    let be = mod2pi_pos(b.heading - th);
    let (sa, ca) = al.sin_cos();
    let (sb, cb) = be.sin_cos();
    let c_ab = (al - be).cos();
    let mut words: Vec<[(SegKind, f64); 3]> = Vec::new();
    if d < 1e-10 && (al - be).abs() < 1e-10 {
        return vec![Curve {
            segs: Vec::new(),
            radius: r,
        }];
    }
    // LSL
    let p2 = 2.0 + d * d - 2.0 * c_ab + 2.0 * d * (sa - sb);
    if p2 >= 0.0 {
        let t1 = (cb - ca).atan2(d + sa - sb);
        words.push([
            (L, mod2pi_pos(t1 - al)),
            (S, p2.sqrt()),
            (L, mod2pi_pos(be - t1)),
        ]);
    }
    // RSR
    let p2 = 2.0 + d * d - 2.0 * c_ab + 2.0 * d * (sb - sa);
    if p2 >= 0.0 {
        let t1 = (ca - cb).atan2(d - sa + sb);
        words.push([
            (R, mod2pi_pos(al - t1)),
            (S, p2.sqrt()),
            (R, mod2pi_pos(t1 - be)),
        ]);
    }
    // LSR
    let p2 = -2.0 + d * d + 2.0 * c_ab + 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let t0 = (-ca - cb).atan2(d + sa + sb) - (-2.0f64).atan2(p);
        words.push([(L, mod2pi_pos(t0 - al)), (S, p), (R, mod2pi_pos(t0 - be))]);
    }
    // RSL
    let p2 = -2.0 + d * d + 2.0 * c_ab - 2.0 * d * (sa + sb);
    if p2 >= 0.0 {
        let p = p2.sqrt();
        let t0 = (ca + cb).atan2(d - sa - sb) - 2.0f64.atan2(p);
        words.push([(R, mod2pi_pos(al - t0)), (S, p), (L, mod2pi_pos(be - t0))]);
    }
    // RLR
    let t = (6.0 - d * d + 2.0 * c_ab + 2.0 * d * (sa - sb)) / 8.0;
    if t.abs() <= 1.0 {
        let phi = (ca - cb).atan2(d - sa + sb);
        let p = mod2pi_pos(2.0 * PI - t.acos());
        let t1 = mod2pi_pos(al - phi + mod2pi_pos(p / 2.0));
        let q = mod2pi_pos(al - be - t1 + mod2pi_pos(p));
        words.push([(R, t1), (L, p), (R, q)]);
    }
    // LRL
    let t = (6.0 - d * d + 2.0 * c_ab + 2.0 * d * (sb - sa)) / 8.0;
    if t.abs() <= 1.0 {
        let phi = (ca - cb).atan2(d + sa - sb);
        let p = mod2pi_pos(2.0 * PI - t.acos());
        let t1 = mod2pi_pos(-al - phi + p / 2.0);
        let q = mod2pi_pos(be - al - t1 + mod2pi_pos(p));
        words.push([(L, t1), (R, p), (L, q)]);
    }
    let len = |w: &[(SegKind, f64); 3]| w.iter().map(|(_, l)| l.abs()).sum::<f64>();
    words.sort_by(|p, q| len(p).total_cmp(&len(q)));
    words.iter().take(k).map(|w| to_curve(w, r)).collect()
}

/// Shortest Dubins curve (forward only) from `a` to `b` with turning radius `r`.
pub fn dubins(a: &Pose, b: &Pose, r: f64) -> Curve {
    dubins_all(a, b, r).into_iter().next().unwrap_or(Curve {
        segs: Vec::new(),
        radius: r,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::PoseExt;
    use proptest::prelude::*;

    fn close(a: &Pose, b: &Pose) -> bool {
        (a.x - b.x).abs() < 1e-7
            && (a.y - b.y).abs() < 1e-7
            && wrap_angle(a.heading - b.heading).abs() < 1e-7
    }

    #[test]
    fn straight_ahead_and_behind() {
        let a = pose(0.0, 0.0, 0.0);
        let b = pose(3.0, 0.0, 0.0);
        assert!((reeds_shepp(&a, &b, 0.5).length() - 3.0).abs() < 1e-9);
        assert!((dubins(&a, &b, 0.5).length() - 3.0).abs() < 1e-9);
        let c = pose(-3.0, 0.0, 0.0);
        let rs = reeds_shepp(&a, &c, 0.5);
        assert!((rs.length() - 3.0).abs() < 1e-9);
        assert_eq!(rs.cusps(), 0);
        assert!(dubins(&a, &c, 0.5).length() > 3.0 + 2.0 * PI * 0.5 * 0.9);
    }

    #[test]
    fn u_turn_half_circle() {
        let a = pose(0.0, 0.0, 0.0);
        let b = pose(0.0, 1.0, PI);
        assert!((dubins(&a, &b, 0.5).length() - PI * 0.5).abs() < 1e-9);
        assert!((reeds_shepp(&a, &b, 0.5).length() - PI * 0.5).abs() < 1e-9);
    }

    proptest! {
        #[test]
        fn curves_reach_their_goal(x in -8.0f64..8.0, y in -8.0f64..8.0, t0 in -3.1f64..3.1, t1 in -3.1f64..3.1) {
            let a = pose(0.3, -0.2, t0);
            let b = pose(x, y, t1);
            let rs = reeds_shepp(&a, &b, 0.7);
            prop_assert!(close(&rs.end(&a), &b), "rs end {:?} goal {:?} {:?}", rs.end(&a), b, rs);
            let du = dubins(&a, &b, 0.7);
            prop_assert!(close(&du.end(&a), &b), "dubins end {:?} goal {:?}", du.end(&a), b);
            prop_assert!(rs.length() <= du.length() + 1e-9);
            prop_assert!(rs.length() >= a.point().dist(&b.point()) - 1e-9);
            // Reeds–Shepp distance is symmetric.
            prop_assert!((reeds_shepp(&b, &a, 0.7).length() - rs.length()).abs() < 1e-7);
            let s = rs.sample(&a, 0.05);
            for w in s.windows(2) {
                prop_assert!(w[0].0.point().dist(&w[1].0.point()) <= 0.05 + 1e-9);
            }
        }

        #[test]
        fn the_sampler_gives_the_poses_of_sample(x in -8.0f64..8.0, y in -8.0f64..8.0, t0 in -3.1f64..3.1, t1 in -3.1f64..3.1, step in 0.01f64..0.3) {
            let a = pose(0.3, -0.2, t0);
            let b = pose(x, y, t1);
            for c in reeds_shepp_all(&a, &b, 0.7).into_iter().chain(dubins_all(&a, &b, 0.7)) {
                let all = c.sample(&a, step);
                let sampler = c.sampler(&a, step);
                prop_assert_eq!(sampler.len(), all.len());
                // Bit for bit, in an order other than the vector's.
                for k in (0..all.len()).rev() {
                    let (p, rev) = sampler.pose(k);
                    prop_assert_eq!((p.x.to_bits(), p.y.to_bits(), p.heading.to_bits(), rev),
                        (all[k].0.x.to_bits(), all[k].0.y.to_bits(), all[k].0.heading.to_bits(), all[k].1));
                }
            }
        }
    }
}
