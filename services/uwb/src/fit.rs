//! The platform pose from the tags it carries: a rigid-body least-squares fit.
//!
//! Each tag sits at a known position on the rigid platform (platform frame). Given where the Ubisense
//! system saw the tags (site frame), the pose (x, y, a) minimising the sum of squared distances is the
//! 2-D Procrustes solution: the heading from the cross-covariance of the centred point sets, then the
//! translation from the centroids. With four or more tags, one tag whose residual spoils the fit (a
//! multipath reflection) is dropped when the others agree; with fewer, the whole set is refused. A single tag needs the heading the module
//! reported.

use transhumus_proto::geometry::wrap_pi;
use transhumus_proto::geometry::Pose;

/// One tag seen: where it sits on the platform and where the localisation system saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TagObservation {
    /// Tag position in the platform frame, metres.
    pub platform: (f64, f64),
    /// Tag position measured in the site frame, metres.
    pub site: (f64, f64),
    /// Heading reported with the record, radians (angle correction applied); used for a single tag.
    pub heading: f64,
}

/// A pose fitted from one set of tags.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// The fitted platform pose, site frame.
    pub pose: Pose,
    /// Root-mean-square distance between the measured tags and the fitted ones, metres (0 for 1 tag).
    pub rms: f64,
    /// Tags used in the fit (after dropping at most one outlier).
    pub used: usize,
    /// Spread of the used tags around their centroid, metres² (Σ|p − p̄|²; sets the heading accuracy).
    pub spread: f64,
}

/// Why no pose could be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    /// No tag was seen.
    #[error("no tag to fit")]
    NoTags,
    /// The tags disagree with the platform geometry by more than the allowed residual.
    #[error("tags inconsistent with the platform geometry (rms {rms:.3} m > {max:.3} m)")]
    Inconsistent {
        /// The best residual found, metres.
        rms: f64,
        /// The allowed residual, metres.
        max: f64,
    },
}

/// Fits the pose to `tags`; a fit whose residual exceeds `max_rms` (metres) is refused, after trying
/// without each tag in turn when there are four or more (kept only when exactly one tag is to blame).
pub fn fit_pose(tags: &[TagObservation], max_rms: f64) -> Result<Fit, FitError> {
    let fit = procrustes(tags).ok_or(FitError::NoTags)?;
    if fit.rms <= max_rms {
        return Ok(fit);
    }
    // Without one tag: only when at least three remain (a pair always fits unless its distance is
    // wrong, so it proves little) and exactly one tag can be blamed.
    let mut passing = Vec::new();
    let mut best_rms = fit.rms;
    if tags.len() >= 4 {
        for skip in 0..tags.len() {
            let rest: Vec<TagObservation> = tags
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, t)| *t)
                .collect();
            if let Some(candidate) = procrustes(&rest) {
                best_rms = best_rms.min(candidate.rms);
                if candidate.rms <= max_rms {
                    passing.push(candidate);
                }
            }
        }
    }
    match passing.as_slice() {
        [only] => Ok(*only),
        _ => Err(FitError::Inconsistent {
            rms: best_rms,
            max: max_rms,
        }),
    }
}

/// The least-squares rigid transform, `None` without tags.
fn procrustes(tags: &[TagObservation]) -> Option<Fit> {
    let n = tags.len();
    if n == 0 {
        return None;
    }
    if n == 1 {
        let t = tags[0];
        let a = t.heading;
        let (s, c) = a.sin_cos();
        let (px, py) = t.platform;
        return Some(Fit {
            pose: Pose {
                x: t.site.0 - (c * px - s * py),
                y: t.site.1 - (s * px + c * py),
                heading: wrap_pi(a),
            },
            rms: 0.0,
            used: 1,
            spread: 0.0,
        });
    }
    let nf = n as f64;
    let (mut pcx, mut pcy, mut qcx, mut qcy) = (0.0, 0.0, 0.0, 0.0);
    for t in tags {
        pcx += t.platform.0 / nf;
        pcy += t.platform.1 / nf;
        qcx += t.site.0 / nf;
        qcy += t.site.1 / nf;
    }
    let (mut dot, mut cross, mut spread) = (0.0, 0.0, 0.0);
    for t in tags {
        let (px, py) = (t.platform.0 - pcx, t.platform.1 - pcy);
        let (qx, qy) = (t.site.0 - qcx, t.site.1 - qcy);
        dot += px * qx + py * qy;
        cross += px * qy - py * qx;
        spread += px * px + py * py;
    }
    // Tags all at one point of the platform carry no heading: use the reported one.
    let a = if spread > 1e-9 {
        cross.atan2(dot)
    } else {
        tags.iter().map(|t| t.heading).sum::<f64>() / nf
    };
    let (s, c) = a.sin_cos();
    let x = qcx - (c * pcx - s * pcy);
    let y = qcy - (s * pcx + c * pcy);
    let mut sum = 0.0;
    for t in tags {
        let (px, py) = t.platform;
        let ex = x + c * px - s * py - t.site.0;
        let ey = y + s * px + c * py - t.site.1;
        sum += ex * ex + ey * ey;
    }
    Some(Fit {
        pose: Pose {
            x,
            y,
            heading: wrap_pi(a),
        },
        rms: (sum / nf).sqrt(),
        used: n,
        spread,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAYOUT: [(f64, f64); 3] = [(1.0, 0.0), (-0.5, 0.8), (-0.5, -0.8)];

    fn seen(pose: Pose, layout: &[(f64, f64)]) -> Vec<TagObservation> {
        layout
            .iter()
            .map(|&(px, py)| {
                let (s, c) = pose.heading.sin_cos();
                TagObservation {
                    platform: (px, py),
                    site: (pose.x + c * px - s * py, pose.y + s * px + c * py),
                    heading: pose.heading,
                }
            })
            .collect()
    }

    #[test]
    fn exact_tags_give_the_exact_pose() {
        for a in [-3.0, -1.0, 0.0, 0.7, 3.1] {
            let pose = Pose {
                x: 12.0,
                y: -4.0,
                heading: a,
            };
            let fit = fit_pose(&seen(pose, &LAYOUT), 0.1).expect("fit");
            assert!((fit.pose.x - 12.0).abs() < 1e-9 && (fit.pose.y + 4.0).abs() < 1e-9);
            assert!(wrap_pi(fit.pose.heading - a).abs() < 1e-9);
            assert!(fit.rms < 1e-9 && fit.used == 3);
        }
    }

    #[test]
    fn a_single_tag_uses_the_reported_heading() {
        let pose = Pose {
            x: 1.0,
            y: 2.0,
            heading: 0.5,
        };
        let fit = fit_pose(&seen(pose, &LAYOUT[..1]), 0.1).expect("fit");
        assert!((fit.pose.x - 1.0).abs() < 1e-9 && (fit.pose.y - 2.0).abs() < 1e-9);
        assert_eq!(fit.used, 1);
        assert_eq!(fit_pose(&[], 0.1), Err(FitError::NoTags));
    }

    #[test]
    fn one_reflected_tag_is_dropped() {
        let pose = Pose {
            x: 5.0,
            y: 5.0,
            heading: 1.0,
        };
        let layout = [(1.0, 0.0), (-0.5, 0.8), (-0.5, -0.8), (0.0, 0.0)];
        let mut tags = seen(pose, &layout);
        tags[1].site.0 += 3.0;
        let fit = fit_pose(&tags, 0.1).expect("fit without the outlier");
        assert_eq!(fit.used, 3);
        assert!((fit.pose.x - 5.0).abs() < 1e-9 && wrap_pi(fit.pose.heading - 1.0).abs() < 1e-9);
        // With three tags a pair is all that would be left: the set is refused instead.
        let mut tags = seen(pose, &LAYOUT);
        tags[1].site.1 += 2.0;
        let three = fit_pose(&tags, 0.1);
        assert!(
            matches!(three, Err(FitError::Inconsistent { .. })),
            "{three:?}"
        );
    }

    proptest::proptest! {
        #[test]
        fn noisy_tags_stay_close(x in -50.0f64..50.0, y in -50.0f64..50.0, a in -3.1f64..3.1,
                                 noise in proptest::collection::vec(-0.02f64..0.02, 6)) {
            let pose = Pose { x, y, heading: a };
            let mut tags = seen(pose, &LAYOUT);
            for (i, t) in tags.iter_mut().enumerate() {
                t.site.0 += noise[2 * i];
                t.site.1 += noise[2 * i + 1];
            }
            let fit = fit_pose(&tags, 0.1).expect("fit");
            proptest::prop_assert!((fit.pose.x - x).abs() < 0.05 && (fit.pose.y - y).abs() < 0.05);
            proptest::prop_assert!(wrap_pi(fit.pose.heading - a).abs() < 0.05);
        }
    }
}
