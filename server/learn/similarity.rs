//! How alike two sets of models decide (docs/ARCHITECTURE.md, "Similarity"): the share of identical
//! top-1 predictions on the same inputs, for every pair of one set's fold networks with the
//! other's (6 × 6 pairs for 6 folds), and its mean ± SD. The paper found 73–78 % between
//! the children's and the adults' models. Pure.

use serde::Serialize;

use super::network::Network;

#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Similarity {
    /// `pairs[i][j]`: the agreement of fold i of the first set with fold j of the second.
    pub pairs: Vec<Vec<f64>>,
    pub mean: f64,
    pub sd: f64,
    /// Windows the networks were compared on.
    pub windows: usize,
}

/// Compares every network of `a` with every network of `b` on the raw windows `x`
/// (n × 30 × 28, flattened).
pub fn similarity(a: &[Network], b: &[Network], x: &[f32]) -> candle_core::Result<Similarity> {
    // Agreement over no windows is undefined, not 0 % (callers refuse it first).
    if x.is_empty() || a.is_empty() || b.is_empty() {
        return Err(candle_core::Error::Msg(
            "no windows or networks to compare".into(),
        ));
    }
    let predict = |nets: &[Network]| -> candle_core::Result<Vec<Vec<usize>>> {
        nets.iter().map(|n| n.predictions(x)).collect()
    };
    let (pa, pb) = (predict(a)?, predict(b)?);
    let windows = pa.first().map_or(0, Vec::len);
    let pairs: Vec<Vec<f64>> = pa
        .iter()
        .map(|p| {
            pb.iter()
                .map(|q| {
                    let same = p.iter().zip(q).filter(|(u, v)| u == v).count();
                    same as f64 / windows.max(1) as f64
                })
                .collect()
        })
        .collect();
    let all: Vec<f64> = pairs.iter().flatten().copied().collect();
    let n = all.len().max(1) as f64;
    let mean = all.iter().sum::<f64>() / n;
    let sd = (all.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    Ok(Similarity {
        pairs,
        mean,
        sd,
        windows,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learn::WINDOW;
    use crate::learn::model::{Architecture, Layers};
    use crate::scene::FEATURES;
    use candle_core::Device;

    fn net(seed: u64) -> Network {
        Network {
            layers: Layers::new(Architecture::Lstm, 5, seed, &Device::Cpu).unwrap(),
            mean: [0.0; FEATURES],
            sd: [1.0; FEATURES],
        }
    }

    #[test]
    fn a_set_agrees_fully_with_itself_and_less_with_strangers() {
        let x: Vec<f32> = (0..40 * WINDOW * FEATURES)
            .map(|k| ((k * 7919) % 101) as f32 / 25.0 - 2.0)
            .collect();
        let a = [net(1), net(2)];
        let same = similarity(&a, &[net(1), net(2)], &x).unwrap();
        assert_eq!(same.pairs.len(), 2);
        assert_eq!((same.pairs[0][0], same.pairs[1][1]), (1.0, 1.0));
        assert_eq!(same.windows, 40);
        let other = similarity(&a, &[net(3), net(4), net(5)], &x).unwrap();
        assert_eq!((other.pairs.len(), other.pairs[0].len()), (2, 3));
        assert!(other.mean < 1.0, "{other:?}");
        assert!(
            similarity(&a, &a, &[]).is_err(),
            "nothing to compare is not 0 %"
        );
        assert!(
            other
                .pairs
                .iter()
                .flatten()
                .all(|v| (0.0..=1.0).contains(v))
        );
    }
}
