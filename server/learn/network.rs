//! A trained network as it leaves training: the model's weights and the standardisation
//! of its training set, so it takes raw scene features. Networks are stored as safetensors
//! (the format candle reads back), several in one file under prefixes: a model of the
//! registry keeps its cross-validation folds' networks and the one trained on everybody.

use std::collections::HashMap;

use candle_core::{Device, Result, Tensor};

use super::WINDOW;
use super::model::{Architecture, Layers};
use crate::scene::FEATURES;

pub struct Network {
    pub layers: Layers,
    pub mean: [f32; FEATURES],
    pub sd: [f32; FEATURES],
}

impl Network {
    /// Standardised input tensor for raw windows (n × 30 × 28, flattened).
    fn input(&self, raw: &[f32], dev: &Device) -> Result<Tensor> {
        let x: Vec<f32> = raw
            .iter()
            .enumerate()
            .map(|(k, v)| {
                let f = k % FEATURES;
                (v - self.mean[f]) / self.sd[f]
            })
            .collect();
        Tensor::from_vec(x, (raw.len() / (WINDOW * FEATURES), WINDOW, FEATURES), dev)
    }

    /// Probabilities per label for each raw window (n × 30 × 28 values, flattened).
    pub fn probabilities(&self, raw: &[f32]) -> Result<Vec<Vec<f32>>> {
        let dev = Device::Cpu;
        let mut out = Vec::with_capacity(raw.len() / (WINDOW * FEATURES));
        for chunk in raw.chunks(256 * WINDOW * FEATURES) {
            let p = self
                .layers
                .probabilities(&self.input(chunk, &dev)?)?
                .detach();
            out.extend(p.to_vec2::<f32>()?);
        }
        Ok(out)
    }

    /// The most probable label of each raw window.
    pub fn predictions(&self, raw: &[f32]) -> Result<Vec<usize>> {
        Ok(self
            .probabilities(raw)?
            .iter()
            .map(|p| {
                (0..p.len())
                    .max_by(|a, b| p[*a].total_cmp(&p[*b]).then(b.cmp(a)))
                    .unwrap_or(0)
            })
            .collect())
    }

    fn tensors(&self, prefix: &str, out: &mut Vec<(String, Tensor)>) -> Result<()> {
        let dev = Device::Cpu;
        for (name, var) in &self.layers.params.vars {
            out.push((format!("{prefix}.{name}"), var.as_tensor().copy()?));
        }
        out.push((
            format!("{prefix}.normalisation.mean"),
            Tensor::new(&self.mean[..], &dev)?,
        ));
        out.push((
            format!("{prefix}.normalisation.sd"),
            Tensor::new(&self.sd[..], &dev)?,
        ));
        Ok(())
    }
}

/// The names of a registry model's networks: its folds' (`fold1` …) and, last, the one
/// trained on everybody (`all`).
pub fn names(folds: usize) -> Vec<String> {
    (1..=folds)
        .map(|k| format!("fold{k}"))
        .chain(std::iter::once("all".to_owned()))
        .collect()
}

/// One safetensors file holding `networks` under their names.
pub fn save(networks: &[(String, &Network)]) -> Result<Vec<u8>> {
    let mut tensors = Vec::new();
    for (prefix, n) in networks {
        n.tensors(prefix, &mut tensors)?;
    }
    Ok(safetensors::serialize(tensors, None)?)
}

/// The networks of a file written by [`save`], in the order of `names`.
pub fn load(
    bytes: &[u8],
    architecture: Architecture,
    labels: usize,
    names: &[String],
) -> Result<Vec<Network>> {
    let dev = Device::Cpu;
    let mut tensors: HashMap<String, Tensor> = candle_core::safetensors::load_buffer(bytes, &dev)?;
    let mut take = |name: String| {
        tensors
            .remove(&name)
            .ok_or_else(|| candle_core::Error::Msg(format!("the weights lack {name}")))
    };
    let features = |t: Tensor| -> Result<[f32; FEATURES]> {
        let v: Vec<f32> = t.to_vec1()?;
        v.try_into()
            .map_err(|_| candle_core::Error::Msg("a normalisation of 28 features".into()))
    };
    let mut out = Vec::with_capacity(names.len());
    for prefix in names {
        // The architecture gives the names and shapes; the file gives the values.
        let model = Layers::new(architecture, labels, 0, &dev)?;
        for (name, var) in &model.params.vars {
            let t = take(format!("{prefix}.{name}"))?;
            if t.dims() != var.dims() {
                candle_core::bail!(
                    "{prefix}.{name} has shape {:?}, not {:?}",
                    t.dims(),
                    var.dims()
                )
            }
            var.set(&t)?;
        }
        out.push(Network {
            layers: model,
            mean: features(take(format!("{prefix}.normalisation.mean"))?)?,
            sd: features(take(format!("{prefix}.normalisation.sd"))?)?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn networks_come_back_from_their_file_predicting_the_same() {
        let dev = Device::Cpu;
        let raw: Vec<f32> = (0..2 * WINDOW * FEATURES)
            .map(|k| (k % 17) as f32 * 3.0 - 20.0)
            .collect();
        for architecture in [Architecture::Lstm, Architecture::Transformer] {
            let nets: Vec<Network> = (0..2)
                .map(|seed| Network {
                    layers: Layers::new(architecture, 5, seed, &dev).unwrap(),
                    mean: [seed as f32; FEATURES],
                    sd: [2.0; FEATURES],
                })
                .collect();
            let names = names(1);
            assert_eq!(names, ["fold1", "all"]);
            let bytes =
                save(&[(names[0].clone(), &nets[0]), (names[1].clone(), &nets[1])]).unwrap();
            let back = load(&bytes, architecture, 5, &names).unwrap();
            for (a, b) in nets.iter().zip(&back) {
                assert_eq!(
                    a.probabilities(&raw).unwrap(),
                    b.probabilities(&raw).unwrap()
                );
                assert_eq!((a.mean, a.sd), (b.mean, b.sd));
            }
            // A file of another label count or architecture is refused, not misread.
            assert!(load(&bytes, architecture, 13, &names).is_err());
            assert!(load(&bytes, architecture, 5, &["fold2".to_owned()]).is_err());
        }
    }
}
