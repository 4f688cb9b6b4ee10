//! What the benches share: the walk their sessions take.

use semmap_grpc::pb;

const WORDS: [&str; 8] = ["bakery", "church", "pharmacy", "pizzeria", "bus stop", "fountain", "school", "cinema"];

/// A deterministic walk over a 10×10 lattice of places 60 m apart, each with
/// a fixed label; session k starts at a different corner of the sequence.
pub fn step_request(session: &str, k: usize, i: usize) -> pb::LocalizeRequest {
    let at = |n: usize| {
        let cell = (n * 7 + k * 13) % 100;
        ((cell % 10) as f64 * 60.0, (cell / 10) as f64 * 60.0, WORDS[(cell * 5) % WORDS.len()])
    };
    let (x0, y0, _) = at(i);
    let (x1, y1, word) = at(i + 1);
    let legs = [
        (if x1 >= x0 { 0.0 } else { std::f64::consts::PI }, (x1 - x0).abs()),
        (std::f64::consts::FRAC_PI_2 * (y1 - y0).signum(), (y1 - y0).abs()),
    ];
    pb::LocalizeRequest {
        session_id: session.into(),
        odometry: Some(pb::Odometry {
            motion: Some(pb::odometry::Motion::Legs(pb::Legs {
                legs: legs
                    .iter()
                    .map(|&(h, d)| pb::Leg { heading_rad: h, distance_m: d, ..Default::default() })
                    .collect(),
            })),
        }),
        labels: vec![word.into()],
    }
}
