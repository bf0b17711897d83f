//! One training step over the threads the training has now: the batch is cut into
//! contiguous parts, each part goes through the forward and backward passes on a thread of
//! its own (its ops on that thread alone), and the parts' gradients, each weighted by its
//! share of the batch, are the batch's; a thread's share of a large batch goes through in
//! pieces of at most 64 windows, joined the same way. The mean loss's gradient is exactly
//! that weighted sum, so only the rounding depends on the cut; a batch of up to 64 windows
//! on one thread is one part, as before. Cutting the whole step rather than each fused op's rows also runs
//! the parts of the step that are not fused ops (candle's, the output layer, the loss) on
//! both cores.

use std::time::Instant;

use candle_core::backprop::GradStore;
use candle_core::{Result, Storage, Tensor};

use super::adam::Adam;
use super::cpu;
use super::model::Layers;
use super::train::{Data, StepTimes, lap};

/// The fewest windows a part of a batch gets: below it a thread's share of the work no
/// longer pays for handing it over (an epoch's last, short batch stays whole).
const MIN_PART: usize = 4;

/// The most windows that go through a pass together: a thread's share of a larger batch goes
/// through in even pieces of at most this many, one after another, joined as the threads'
/// parts are. At 256 rows the LSTM's per-step gates and the states it saves for the backward
/// pass outgrow the core's cache, and a window cost more than at 20 (benches/README.md).
const MAX_PIECE: usize = 64;

/// A part's loss's gradients, with its summed loss, its hits and where its time went.
struct Part {
    grads: GradStore,
    windows: usize,
    loss: f64,
    hits: usize,
    times: StepTimes,
}

/// Trains `model` one step on the windows `rows` of `data`: the batch's summed loss and its
/// hits (top-1), for the epoch's report. `times` gains the step's phases.
pub(super) fn step(
    model: &Layers,
    data: &Data,
    rows: &[usize],
    opt: &mut Adam,
    times: &mut StepTimes,
) -> Result<(f64, usize)> {
    let batch = gradients(model, data, rows, times)?;
    let mut mark = Instant::now();
    opt.step(&batch.grads)?;
    lap(&mut times.optimiser, &mut mark);
    Ok((batch.loss, batch.hits))
}

/// The batch's gradients, loss and hits, from its parts' on the training's threads; the
/// parts' time goes to `times` (their summing to the backward pass).
fn gradients(model: &Layers, data: &Data, rows: &[usize], times: &mut StepTimes) -> Result<Part> {
    if rows.is_empty() {
        candle_core::bail!("a training step needs at least one window");
    }
    let started = Instant::now();
    let parts = cpu::each(cpu::parts(rows.len(), MIN_PART), |range| {
        pieces(range.len())
            .into_iter()
            .map(|piece| part(model, data, &rows[range.start..][piece]))
            .collect::<Vec<_>>()
    })
    .into_iter()
    .flatten()
    .collect::<Result<Vec<Part>>>()?;
    let wall = started.elapsed().as_secs_f64();
    let mut mark = Instant::now();
    let batch = join(parts, model)?;
    account(times, &batch.times, wall);
    lap(&mut times.backward, &mut mark);
    Ok(batch)
}

/// `windows` windows in the fewest even pieces of at most [`MAX_PIECE`].
fn pieces(windows: usize) -> Vec<std::ops::Range<usize>> {
    cpu::split(windows, 1, windows.div_ceil(MAX_PIECE))
}

/// The forward and backward passes of one part of a batch, on the calling thread.
fn part(model: &Layers, data: &Data, rows: &[usize]) -> Result<Part> {
    let mut times = StepTimes::default();
    let mut mark = Instant::now();
    let (x, y) = data.batch(rows)?;
    lap(&mut times.batch, &mut mark);
    let logits = model.forward(&x)?;
    let loss = candle_nn::loss::cross_entropy(&logits, &y)?;
    lap(&mut times.forward, &mut mark);
    let grads = loss.backward()?;
    lap(&mut times.backward, &mut mark);
    let predicted: Vec<u32> = logits.argmax(1)?.to_vec1()?;
    let hits = predicted
        .iter()
        .zip(rows)
        .filter(|(p, i)| **p == data.s.y[**i])
        .count();
    let loss = f64::from(loss.to_scalar::<f32>()?) * rows.len() as f64;
    lap(&mut times.report, &mut mark);
    Ok(Part {
        grads,
        windows: rows.len(),
        loss,
        hits,
        times,
    })
}

/// Adds the parts' wall time to `times`, shared out over the phases as the parts spent
/// theirs (`spent`, their sums: side by side, they add up to more than the wall's).
fn account(times: &mut StepTimes, spent: &StepTimes, wall: f64) {
    times.add(spent, wall / spent.total().max(1e-12));
}

/// The whole batch from its parts: for each parameter, the parts' gradients weighted by
/// their windows' share of the batch (in the first part's store); losses and hits add up.
fn join(mut parts: Vec<Part>, model: &Layers) -> Result<Part> {
    let mut batch = parts.remove(0);
    if parts.is_empty() {
        return Ok(batch);
    }
    let windows = batch.windows + parts.iter().map(|p| p.windows).sum::<usize>();
    for (_, var) in &model.params.vars {
        // A part without a gradient for the parameter adds nothing to its sum.
        let weighted: Vec<(&Tensor, f32)> = std::iter::once(&batch)
            .chain(&parts)
            .filter_map(|p| {
                let g = p.grads.get(var.as_tensor())?;
                Some((g, (p.windows as f64 / windows as f64) as f32))
            })
            .collect();
        if !weighted.is_empty() {
            let sum = weighted_sum(&weighted)?;
            batch.grads.insert(var.as_tensor(), sum);
        }
    }
    for p in parts {
        batch.loss += p.loss;
        batch.hits += p.hits;
        batch.times.add(&p.times, 1.0);
    }
    batch.windows = windows;
    Ok(batch)
}

/// `Σ weight · gradient` as one new tensor, read from the gradients' storage where it lies
/// (a gradient that is not contiguous is copied first): a tensor op per term allocated two
/// tensors per parameter and part.
fn weighted_sum(terms: &[(&Tensor, f32)]) -> Result<Tensor> {
    let (first, _) = terms[0];
    let mut sum = vec![0f32; first.elem_count()];
    for &(g, weight) in terms {
        if g.shape() != first.shape() {
            candle_core::bail!(
                "parts' gradients of shapes {:?} and {:?}",
                g.shape(),
                first.shape()
            )
        }
        let g = g.contiguous()?;
        let (storage, layout) = g.storage_and_layout();
        let Storage::Cpu(values) = &*storage else {
            candle_core::bail!("training runs on the CPU")
        };
        for (s, v) in sum.iter_mut().zip(cpu::contiguous(values, layout)?) {
            *s += weight * v;
        }
    }
    Tensor::from_vec(sum, first.shape(), first.device())
}

#[cfg(test)]
mod tests {
    use candle_core::Device;

    use super::*;
    use crate::ids::VideoId;
    use crate::learn::Samples;
    use crate::learn::model::Architecture;
    use crate::learn::train::standardisation;
    use crate::scene::FEATURES;
    use crate::study::Group;

    /// Four participants' windows over features that vary by frame and feature.
    fn samples() -> Samples {
        let mut s = Samples::default();
        for p in 0..4 {
            let features: Vec<[f32; FEATURES]> = (0..300)
                .map(|k| std::array::from_fn(|f| ((k * 7 + f * 3 + p * 11) % 13) as f32 / 6.0))
                .collect();
            let labels: Vec<Option<usize>> = (0..300).map(|k| Some((k / 5 + p) % 3)).collect();
            s.push_recording(
                &features,
                &labels,
                3,
                (&format!("P{p}"), Group::Child),
                VideoId(1),
            );
        }
        s
    }

    #[test]
    fn a_batch_cut_over_two_threads_and_into_pieces_has_the_whole_batchs_gradients() {
        crate::learn::cpu::set_cores(2);
        let s = samples();
        let dev = Device::Cpu;
        // Shuffled, as an epoch's batches are, and of odd sizes: two parts of one piece each,
        // then two parts of two pieces each.
        for (size, pieces_per_part) in [(19, 1), (157, 2)] {
            let rows: Vec<usize> = (0..s.len()).rev().step_by(2).take(size).collect();
            assert_eq!(rows.len(), size);
            let parts = cpu::parts(rows.len(), MIN_PART);
            assert_eq!(parts.len(), 2, "the batch is cut");
            assert_eq!(pieces(parts[0].len()).len(), pieces_per_part);
            let (mean, sd) = standardisation(&s, &rows);
            let data = Data {
                s: &s,
                mean,
                sd,
                dev: &dev,
            };
            for architecture in [Architecture::Lstm, Architecture::Transformer] {
                let model = Layers::new(architecture, 3, 7, &dev).unwrap();
                let whole = part(&model, &data, &rows).unwrap();
                let mut times = StepTimes::default();
                let cut = gradients(&model, &data, &rows, &mut times).unwrap();
                assert_eq!(cut.windows, rows.len());
                assert_eq!(cut.hits, whole.hits, "{architecture:?}");
                assert!(
                    (cut.loss - whole.loss).abs() < 1e-4 * whole.loss,
                    "{architecture:?}"
                );
                for (name, var) in &model.params.vars {
                    let values = |p: &Part| -> Vec<f32> {
                        let g = p.grads.get(var.as_tensor()).expect("a gradient");
                        g.flatten_all().unwrap().to_vec1().unwrap()
                    };
                    let (a, b) = (values(&cut), values(&whole));
                    let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
                    for (x, y) in a.iter().zip(&b) {
                        assert!(
                            (x - y).abs() <= 1e-4 * scale,
                            "{architecture:?} {size} {name}: {x} vs {y}"
                        );
                    }
                }
                assert!(times.total() > 0.0 && times.forward > 0.0 && times.backward > 0.0);
            }
        }
    }
}
