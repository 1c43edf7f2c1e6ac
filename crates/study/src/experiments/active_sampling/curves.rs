//! The rounds' rows and each rule's curve over the metres driven, pooled over the images at
//! equal shares of random's distance, and what the summary reads off them.

/// The rules compared, in the tables' order.
pub(super) const RULES: [&str; 4] = ["random", "gp_variance", "network_uncertainty", "suggest"];
/// Points of each rule's mean curve over the metres driven.
const CURVE_POINTS: usize = 48;

/// The map after one round of one rule on one image.
#[derive(Debug, Clone)]
pub(super) struct RoundRow {
    pub(super) site: &'static str,
    pub(super) rule: &'static str,
    pub(super) image: usize,
    pub(super) round: usize,
    pub(super) transects: usize,
    pub(super) metres: f64,
    /// Pooled sums of the map's relative error and of its pixels, and of the regret of the
    /// pairs planned on it.
    pub(super) rel_sum: f64,
    pub(super) pixels: usize,
    pub(super) regret_pct_sum: f64,
    pub(super) pairs: usize,
}

/// One rule's standing on one site: where it ends, and the metres it needs to reach the
/// error random transects reach at their full distance. `final_metres` is the mean over the
/// images of the metres driven; `metres_to_random_final` is in the curves' metres (a share
/// of random's distance on each image times random's mean distance), so that over
/// `random_final_metres` it is the share of random's metres.
pub(super) struct SummaryRow {
    pub(super) site: &'static str,
    pub(super) rule: &'static str,
    pub(super) final_metres: f64,
    pub(super) final_mare_pct: f64,
    pub(super) random_final_metres: f64,
    pub(super) random_final_mare_pct: f64,
    pub(super) metres_to_random_final: Option<f64>,
}

/// Each rule's curve over the metres driven: (metres, error %, regret %), pooled over the
/// images at equal shares of the distance random drove on each. Each image's sums are
/// interpolated between its rounds (held at its first round before it and at its last after
/// it), since images end their rounds at different distances. The metres are those shares
/// times random's mean distance, so random ends at its mean distance and a rule's metres
/// over random's are its share of random's metres.
pub(super) fn curve(rows: &[RoundRow], site: &str, rule: &str) -> Vec<(f64, f64, f64)> {
    let of_rule = |rule: &str| -> Vec<Vec<&RoundRow>> {
        let mut images: Vec<Vec<&RoundRow>> = Vec::new();
        for r in rows.iter().filter(|r| r.site == site && r.rule == rule) {
            match images.iter_mut().find(|i| i[0].image == r.image) {
                Some(i) => i.push(r),
                None => images.push(vec![r]),
            }
        }
        for i in &mut images {
            i.sort_by_key(|r| r.round);
        }
        images
    };
    // Images random drove no distance on (or did not run on) cannot be put in its shares.
    let random: Vec<Vec<&RoundRow>> = of_rule("random")
        .into_iter()
        .filter(|i| {
            let d = i[i.len() - 1].metres;
            d.is_finite() && d > 0.0
        })
        .collect();
    let distance = |image: usize| {
        random
            .iter()
            .find(|i| i[0].image == image)
            .map(|i| i[i.len() - 1].metres)
    };
    let images: Vec<(Vec<&RoundRow>, f64)> = of_rule(rule)
        .into_iter()
        .filter_map(|i| distance(i[0].image).map(|d| (i, d)))
        .collect();
    let mean_distance =
        random.iter().map(|i| i[i.len() - 1].metres).sum::<f64>() / random.len().max(1) as f64;
    let share = |r: &RoundRow, d: f64| r.metres / d;
    let lo = images
        .iter()
        .map(|(i, d)| share(i[0], *d))
        .fold(f64::INFINITY, f64::min);
    let hi = images
        .iter()
        .map(|(i, d)| share(i[i.len() - 1], *d))
        .fold(f64::NEG_INFINITY, f64::max);
    if !(lo.is_finite() && hi.is_finite()) {
        return Vec::new();
    }
    (0..CURVE_POINTS)
        .map(|j| {
            let at = lo + (hi - lo) * j as f64 / (CURVE_POINTS - 1) as f64;
            let mut sums = [0.0f64; 4];
            for (image, d) in &images {
                for (sum, v) in sums.iter_mut().zip(sums_at(image, at * d)) {
                    *sum += v;
                }
            }
            let [rel, pixels, regret, pairs] = sums;
            (
                at * mean_distance,
                100.0 * rel / pixels.max(1.0),
                regret / pairs.max(1.0),
            )
        })
        .collect()
}

/// One image's error and regret sums (relative error, pixels, regret %, pairs) after
/// `metres`, interpolated between the rounds around it.
fn sums_at(rounds: &[&RoundRow], metres: f64) -> [f64; 4] {
    let of = |r: &RoundRow| [r.rel_sum, r.pixels as f64, r.regret_pct_sum, r.pairs as f64];
    let after = rounds.iter().position(|r| r.metres > metres);
    match after {
        None => of(rounds[rounds.len() - 1]),
        Some(0) => of(rounds[0]),
        Some(k) => {
            let (a, b) = (rounds[k - 1], rounds[k]);
            let t = (metres - a.metres) / (b.metres - a.metres).max(1e-12);
            let (va, vb) = (of(a), of(b));
            std::array::from_fn(|i| va[i] + t * (vb[i] - va[i]))
        }
    }
}

pub(super) fn summarise(rows: &[RoundRow]) -> Vec<SummaryRow> {
    let mut sites: Vec<&'static str> = rows.iter().map(|r| r.site).collect();
    sites.dedup();
    let mut out = Vec::new();
    for site in sites {
        let random = curve(rows, site, "random");
        let Some(&(rm, re, _)) = random.last() else {
            continue;
        };
        for rule in RULES {
            let c = curve(rows, site, rule);
            let Some(&(_, fe, _)) = c.last() else {
                continue;
            };
            out.push(SummaryRow {
                site,
                rule,
                final_metres: mean_final_metres(rows, site, rule),
                final_mare_pct: fe,
                random_final_metres: rm,
                random_final_mare_pct: re,
                metres_to_random_final: metres_to_reach(&c, re),
            });
        }
    }
    out
}

/// The mean over images of the metres a rule had driven after its last round.
fn mean_final_metres(rows: &[RoundRow], site: &str, rule: &str) -> f64 {
    let mut last: Vec<(usize, usize, f64)> = Vec::new();
    for r in rows.iter().filter(|r| r.site == site && r.rule == rule) {
        match last.iter_mut().find(|l| l.0 == r.image) {
            Some(l) if r.round > l.1 => *l = (r.image, r.round, r.metres),
            Some(_) => {}
            None => last.push((r.image, r.round, r.metres)),
        }
    }
    last.iter().map(|l| l.2).sum::<f64>() / last.len().max(1) as f64
}

/// The metres at which a curve first reaches `target` error, interpolated between rounds.
fn metres_to_reach(curve: &[(f64, f64, f64)], target: f64) -> Option<f64> {
    let first = curve.first()?;
    if first.1 <= target {
        return Some(first.0);
    }
    curve.windows(2).find_map(|w| {
        let ((m0, e0, _), (m1, e1, _)) = (w[0], w[1]);
        (e1 <= target).then(|| m0 + (m1 - m0) * (e0 - target) / (e0 - e1).max(1e-12))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(rule: &'static str, image: usize, round: usize, metres: f64, rel: f64) -> RoundRow {
        RoundRow {
            site: "s",
            rule,
            image,
            round,
            transects: 2 + 2 * round,
            metres,
            rel_sum: rel,
            pixels: 100,
            regret_pct_sum: 0.0,
            pairs: 0,
        }
    }

    /// Random drives 100 m on one image and 50 m on the other; suggest drives half as far
    /// per round and gets one more round on each. Pooled at equal shares of random's
    /// distance, suggest's error goes from 9 % at half of it to 6 % at all of it, so it
    /// reaches random's final 7.5 % at three quarters of random's metres.
    #[test]
    fn rules_are_pooled_at_equal_shares_of_randoms_distance() {
        let rows = vec![
            row("random", 0, 0, 0.0, 10.0),
            row("random", 0, 1, 100.0, 5.0),
            row("random", 1, 0, 0.0, 20.0),
            row("random", 1, 1, 50.0, 10.0),
            row("suggest", 0, 0, 0.0, 10.0),
            row("suggest", 0, 1, 50.0, 6.0),
            row("suggest", 0, 2, 100.0, 4.0),
            row("suggest", 1, 0, 0.0, 20.0),
            row("suggest", 1, 1, 25.0, 12.0),
            row("suggest", 1, 2, 50.0, 8.0),
        ];
        let random = curve(&rows, "s", "random");
        let &(m, e, _) = random.last().unwrap();
        assert!((m - 75.0).abs() < 1e-9 && (e - 7.5).abs() < 1e-9, "{m} {e}");
        let summary = summarise(&rows);
        let s = summary.iter().find(|s| s.rule == "suggest").unwrap();
        assert!((s.final_metres - 75.0).abs() < 1e-9);
        assert!((s.final_mare_pct - 6.0).abs() < 1e-9);
        let share = s.metres_to_random_final.unwrap() / s.random_final_metres;
        assert!((share - 0.75).abs() < 1e-6, "{share}");
        let r = summary.iter().find(|s| s.rule == "random").unwrap();
        assert!((r.metres_to_random_final.unwrap() - 75.0).abs() < 1e-6);
    }
}
