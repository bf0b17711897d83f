//! What a robot does with a window's probabilities: look at the most probable label, and
//! turn its head to that person's angle in the latest frame of the window that has them
//! (the box stands at 0°).

use serde::Serialize;

use crate::scene::FEATURES;

/// Where a person's angle sits among their 7 features (docs/ARCHITECTURE.md's feature order).
const ANGLE: usize = 5;
const PRESENT: usize = 0;
const PER_PERSON: usize = 7;

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Decision {
    /// The label to look at: the most probable one.
    pub target: String,
    /// … and its index in the label set.
    #[serde(skip)]
    pub index: usize,
    /// The head yaw to turn to, in degrees (negative: left of the viewer's axis); none when
    /// the chosen person is in none of the window's frames.
    pub yaw_deg: Option<f32>,
    /// Every label, most probable first.
    pub ranking: Vec<String>,
    /// The probability of each label, in the model's label order.
    pub probabilities: Vec<f32>,
}

/// The person a label belongs to (`person3`, `person3_right_hand` → 3); none for the box.
pub fn person_of(label: &str) -> Option<usize> {
    let rest = label.strip_prefix("person")?;
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    digits
        .parse()
        .ok()
        .filter(|p| (1..=FEATURES / PER_PERSON).contains(p))
}

/// The decisions for windows `x` (each 30 frames of 28 raw features, one after the other)
/// from their rows of `probabilities`.
pub fn decide_all(labels: &[String], probabilities: &[Vec<f32>], x: &[f32]) -> Vec<Decision> {
    probabilities
        .iter()
        .zip(x.chunks(crate::learn::WINDOW * FEATURES))
        .map(|(p, w)| decide(labels, p, w))
        .collect()
}

/// The decision for one window's `probabilities` over `labels`, with `window` its frames of
/// 28 raw features, oldest first.
pub fn decide(labels: &[String], probabilities: &[f32], window: &[f32]) -> Decision {
    let mut order: Vec<usize> = (0..probabilities.len()).collect();
    // Most probable first; ties go to the earlier label, as in training's top-1.
    order.sort_by(|a, b| {
        probabilities[*b]
            .total_cmp(&probabilities[*a])
            .then(a.cmp(b))
    });
    let name = |k: usize| {
        labels
            .get(k)
            .cloned()
            .unwrap_or_else(|| format!("label{k}"))
    };
    let target = name(order[0]);
    // An absent person's features are all 0, their angle too: the box's direction.
    let yaw_deg = match person_of(&target) {
        None => Some(0.0),
        Some(p) => window
            .chunks(FEATURES)
            .rev()
            .find(|frame| frame[(p - 1) * PER_PERSON + PRESENT] > 0.5)
            .map(|frame| frame[(p - 1) * PER_PERSON + ANGLE]),
    };
    Decision {
        index: order[0],
        yaw_deg,
        ranking: order.iter().map(|k| name(*k)).collect(),
        probabilities: probabilities.to_vec(),
        target,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Vec<f32> {
        let mut f = vec![0.0; FEATURES];
        for (p, angle) in [-60.0, -30.0, 30.0, 60.0].into_iter().enumerate() {
            f[p * PER_PERSON] = 1.0;
            f[p * PER_PERSON + ANGLE] = angle;
        }
        f
    }

    #[test]
    fn the_robot_turns_to_the_chosen_persons_angle_and_to_0_for_the_box() {
        let labels: Vec<String> = ["person1", "person2", "person3", "person4", "box"]
            .map(String::from)
            .to_vec();
        let d = decide(&labels, &[0.1, 0.2, 0.5, 0.1, 0.1], &frame());
        assert_eq!(d.target, "person3");
        assert_eq!(d.yaw_deg, Some(30.0));
        assert_eq!(d.ranking[..2], ["person3", "person2"]);
        let d = decide(&labels, &[0.1, 0.1, 0.1, 0.1, 0.6], &frame());
        assert_eq!((d.target.as_str(), d.yaw_deg), ("box", Some(0.0)));
        // Person 4 left in the last frame: turn to where they were last seen; a person
        // never seen has no angle.
        let mut gone = frame();
        gone[3 * PER_PERSON..4 * PER_PERSON].fill(0.0);
        let mut seen_then = frame();
        seen_then[3 * PER_PERSON + ANGLE] = 55.0;
        let window = [seen_then, gone.clone()].concat();
        let d = decide(&labels, &[0.1, 0.1, 0.1, 0.6, 0.1], &window);
        assert_eq!(d.yaw_deg, Some(55.0));
        let d = decide(&labels, &[0.1, 0.1, 0.1, 0.6, 0.1], &gone);
        assert_eq!(d.yaw_deg, None);
    }

    #[test]
    fn a_hand_belongs_to_its_person() {
        assert_eq!(person_of("person4_left_hand"), Some(4));
        assert_eq!(person_of("person1"), Some(1));
        assert_eq!(person_of("box"), None);
        assert_eq!(person_of("person9"), None);
    }
}
