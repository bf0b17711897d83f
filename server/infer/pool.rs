//! Sessions per model, made once and reused: creating an ONNX Runtime session parses and
//! optimises the graph (milliseconds), running one window takes about a hundred
//! microseconds. `Session::run` needs the session to itself, so each model keeps a small
//! pool that grows with the requests running it at once, up to [`MAX_SESSIONS`]; beyond
//! that a request waits for a session to come back.

use std::sync::{Condvar, Mutex};

use ort::session::builder::GraphOptimizationLevel;
use ort::session::{RunOptions, Session};
use ort::value::TensorRef;

use super::{InferError, InferResult, Runtime};
use crate::learn::WINDOW;
use crate::scene::FEATURES;

/// Sessions one model may have: each holds its own copy of the weights, and more than a few
/// per core only queue inside ONNX Runtime.
pub const MAX_SESSIONS: usize = 8;

struct Sessions {
    idle: Vec<Session>,
    /// Sessions made, idle or running.
    made: usize,
}

/// A model file ready to run, with the names and size of what it takes and gives.
pub struct Loaded {
    runtime: Runtime,
    bytes: Vec<u8>,
    sessions: Mutex<Sessions>,
    returned: Condvar,
    input: String,
    output: String,
    /// The number of probabilities per window.
    pub labels: usize,
}

impl Loaded {
    /// Checks the file by running it on windows of zeros: a model must take one float input
    /// [batch, 30, 28] of any batch size and give one output [batch, labels] of
    /// probabilities. `stop` ends the run when set (the caller's time bound).
    pub fn new(runtime: Runtime, bytes: Vec<u8>, stop: &RunOptions) -> InferResult<Loaded> {
        let session = session(runtime, &bytes)
            .map_err(|e| InferError::Model(format!("ONNX Runtime cannot load it: {e}")))?;
        let (inputs, outputs) = (session.inputs(), session.outputs());
        let [input] = inputs else {
            return Err(InferError::Model(format!(
                "a gaze model takes one input (a batch of {WINDOW}×{FEATURES} windows), this one takes {}",
                inputs.len()
            )));
        };
        let [output] = outputs else {
            return Err(InferError::Model(format!(
                "a gaze model gives one output (probabilities per label), this one gives {}",
                outputs.len()
            )));
        };
        let mut loaded = Loaded {
            runtime,
            input: input.name().to_owned(),
            output: output.name().to_owned(),
            sessions: Mutex::new(Sessions {
                idle: vec![session],
                made: 1,
            }),
            returned: Condvar::new(),
            bytes,
            labels: 0,
        };
        let zeros = vec![0.0; 2 * WINDOW * FEATURES];
        // Two windows: a model fixed to batches of one would fail robots' batches later.
        let probabilities = loaded.probabilities(&zeros, stop).map_err(|e| {
            InferError::Model(format!(
                "it does not run on a batch of [2, {WINDOW}, {FEATURES}] float windows: {e}"
            ))
        })?;
        let row = &probabilities[0];
        let sum: f32 = row.iter().sum();
        if row.iter().any(|p| !(0.0..=1.0).contains(p)) || (sum - 1.0).abs() > 1e-3 {
            return Err(InferError::Model(format!(
                "its output is not a probability per label (a softmax): one window gave {row:?}"
            )));
        }
        loaded.labels = row.len();
        Ok(loaded)
    }

    /// The probabilities of each window (`windows` holds n × 30 × 28 raw features), until
    /// `stop` is set. May make a session or wait for one: call it off the async threads
    /// ([`super::Pools::call`]).
    pub fn probabilities(&self, windows: &[f32], stop: &RunOptions) -> InferResult<Vec<Vec<f32>>> {
        let n = whole_windows(windows)?;
        // Take an idle session, or the right to make one, or wait; the lock is let go
        // before the run.
        let idle = {
            let mut sessions = self.sessions.lock().expect("pool lock");
            loop {
                if let Some(s) = sessions.idle.pop() {
                    break Some(s);
                }
                if sessions.made < MAX_SESSIONS {
                    sessions.made += 1;
                    break None;
                }
                sessions = self.returned.wait(sessions).expect("pool lock");
            }
        };
        let mut session = match idle {
            Some(s) => s,
            None => session(self.runtime, &self.bytes).map_err(|e| {
                self.sessions.lock().expect("pool lock").made -= 1;
                InferError::Run(e)
            })?,
        };
        let result = run(&mut session, &self.input, &self.output, windows, n, stop);
        self.give_back(session);
        result
    }

    /// The model file.
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    fn give_back(&self, session: Session) {
        self.sessions.lock().expect("pool lock").idle.push(session);
        self.returned.notify_one();
    }
}

fn whole_windows(windows: &[f32]) -> InferResult<usize> {
    let n = windows.len() / (WINDOW * FEATURES);
    if n == 0 || !windows.len().is_multiple_of(WINDOW * FEATURES) {
        return Err(InferError::Model(format!(
            "{} values are not whole windows of {WINDOW}×{FEATURES}",
            windows.len()
        )));
    }
    Ok(n)
}

fn session(runtime: Runtime, bytes: &[u8]) -> Result<Session, String> {
    let env = runtime.environment().map_err(|e| e.to_string())?;
    Session::builder(env)
        .and_then(|b| Ok(b.with_optimization_level(GraphOptimizationLevel::Level3)?))
        // One thread per session: a request is one small window, and the machine's cores
        // are shared by the web server, other sessions and training jobs.
        .and_then(|b| Ok(b.with_intra_threads(1)?))
        .and_then(|b| Ok(b.with_inter_threads(1)?))
        .and_then(|mut b| b.commit_from_memory(bytes))
        .map_err(|e| e.to_string())
}

fn run(
    session: &mut Session,
    input: &str,
    output: &str,
    windows: &[f32],
    n: usize,
    stop: &RunOptions,
) -> InferResult<Vec<Vec<f32>>> {
    let run_error = |e: ort::Error| InferError::Run(e.to_string());
    let tensor = TensorRef::from_array_view(([n, WINDOW, FEATURES], windows)).map_err(run_error)?;
    let outputs = session
        .run_with_options(ort::inputs![input => tensor], stop)
        .map_err(run_error)?;
    let (shape, values) = outputs[output]
        .try_extract_tensor::<f32>()
        .map_err(run_error)?;
    match **shape {
        [rows, labels] if rows as usize == n && labels > 0 => Ok(values
            .chunks(labels as usize)
            .map(<[f32]>::to_vec)
            .collect()),
        _ => Err(InferError::Model(format!(
            "its output has shape {:?} for {n} windows, not [{n}, labels]",
            &**shape
        ))),
    }
}

#[cfg(test)]
pub(super) mod tests {
    use std::sync::Arc;

    use candle_core::Device;
    use prost::Message;

    use super::*;
    use crate::learn::model::{Architecture, Layers};
    use crate::learn::network::Network;
    use crate::learn::onnx::{self, Description, proto};

    pub(crate) fn runtime() -> Runtime {
        let r = Runtime::load(None);
        if let Err(e) = r.environment() {
            panic!("these tests run the real ONNX Runtime: {e}");
        }
        r
    }

    /// The ONNX file of a seeded, untrained 5-label LSTM without standardisation.
    pub(crate) fn lstm_file(seed: u64) -> Vec<u8> {
        let network = Network {
            layers: Layers::new(Architecture::Lstm, 5, seed, &Device::Cpu).unwrap(),
            mean: [0.0; FEATURES],
            sd: [1.0; FEATURES],
        };
        let names: Vec<String> = (0..5).map(|k| format!("l{k}")).collect();
        let description = Description {
            labels: &names,
            label_set: "L5",
            provenance: &serde_json::json!({}),
        };
        onnx::export(&network, &description).unwrap()
    }

    /// Run options no one stops.
    pub(crate) fn unbounded() -> RunOptions {
        RunOptions::new().unwrap()
    }

    /// Raw windows in the features' ranges: presence 0/1, distances, flags, angles ±60°.
    pub(crate) fn windows(n: usize) -> Vec<f32> {
        (0..n * WINDOW * FEATURES)
            .map(|k| {
                let (f, step) = (k % FEATURES, k / FEATURES);
                match f % 7 {
                    0 => ((step / 7 + f) % 3 != 0) as u8 as f32,
                    1 => 1.0 + ((k * 37) % 23) as f32 / 10.0,
                    5 => -60.0 + ((f / 7) * 40) as f32 + (step % 5) as f32,
                    6 => ((k / 13) % 3) as f32,
                    _ => ((k * 7 + step) % 2) as f32,
                }
            })
            .collect()
    }

    #[test]
    fn exported_models_give_the_training_engines_probabilities_in_onnx_runtime() {
        let runtime = runtime();
        let raw = windows(40);
        for architecture in [Architecture::Lstm, Architecture::Transformer] {
            for labels in [5, 13] {
                let mut mean = [0.0; FEATURES];
                let mut sd = [1.0; FEATURES];
                for f in 0..FEATURES {
                    mean[f] = (f as f32 * 0.7).sin() * 3.0;
                    sd[f] = 0.5 + f as f32 / 10.0;
                }
                let network = Network {
                    layers: Layers::new(architecture, labels, 11, &Device::Cpu).unwrap(),
                    mean,
                    sd,
                };
                let names: Vec<String> = (0..labels).map(|k| format!("label{k}")).collect();
                let provenance = serde_json::json!({"test": true});
                let bytes = onnx::export(
                    &network,
                    &Description {
                        labels: &names,
                        label_set: "test",
                        provenance: &provenance,
                    },
                )
                .unwrap();
                let loaded = Loaded::new(runtime, bytes.clone(), &unbounded()).unwrap();
                assert_eq!(loaded.labels, labels);
                let theirs = loaded.probabilities(&raw, &unbounded()).unwrap();
                let ours = network.probabilities(&raw).unwrap();
                let worst = ours
                    .iter()
                    .flatten()
                    .zip(theirs.iter().flatten())
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                assert!(
                    worst <= 1e-5,
                    "{architecture:?} with {labels} labels differs by {worst}"
                );
                let meta = onnx::metadata(&bytes).unwrap();
                let get = |k: &str| {
                    meta.iter()
                        .find(|(key, _)| key == k)
                        .map(|(_, v)| v.as_str())
                };
                assert_eq!(get("window"), Some("30"));
                assert_eq!(get("architecture"), Some(architecture.slug()));
                let features: Vec<String> = serde_json::from_str(get("features").unwrap()).unwrap();
                assert_eq!((features.len(), features[5].as_str()), (28, "p1.angle_deg"));
            }
        }
    }

    #[test]
    fn concurrent_callers_share_a_bounded_pool_and_get_the_same_answers() {
        let loaded = Arc::new(Loaded::new(runtime(), lstm_file(3), &unbounded()).unwrap());
        let raw = windows(2);
        let alone = loaded.probabilities(&raw, &unbounded()).unwrap();
        // More callers than sessions: some wait for a session to come back.
        let same: Vec<bool> = std::thread::scope(|s| {
            let calls: Vec<_> = (0..2 * MAX_SESSIONS)
                .map(|_| {
                    s.spawn(|| {
                        (0..20).all(|_| loaded.probabilities(&raw, &unbounded()).unwrap() == alone)
                    })
                })
                .collect();
            calls.into_iter().map(|c| c.join().unwrap()).collect()
        });
        assert!(same.iter().all(|s| *s));
        let sessions = loaded.sessions.lock().unwrap();
        assert!(sessions.made <= MAX_SESSIONS);
        assert_eq!(sessions.idle.len(), sessions.made);
    }

    /// An ONNX file of one node from `features` to `probabilities`.
    fn one_node(op: &str, output_rank: usize) -> Vec<u8> {
        let value = |name: &str, rank: usize| proto::ValueInfoProto {
            name: name.into(),
            r#type: Some(proto::TypeProto {
                value: Some(proto::Value::TensorType(proto::TensorType {
                    elem_type: proto::FLOAT,
                    shape: Some(proto::TensorShapeProto {
                        dim: (0..rank)
                            .map(|_| proto::Dimension { value: None })
                            .collect(),
                    }),
                })),
            }),
        };
        proto::ModelProto {
            ir_version: 8,
            opset_import: vec![proto::OperatorSetIdProto {
                domain: String::new(),
                version: 17,
            }],
            graph: Some(proto::GraphProto {
                node: vec![proto::NodeProto {
                    input: vec!["features".into()],
                    output: vec!["probabilities".into()],
                    name: "only".into(),
                    op_type: op.into(),
                    ..Default::default()
                }],
                name: "g".into(),
                input: vec![value("features", 3)],
                output: vec![value("probabilities", output_rank)],
                ..Default::default()
            }),
            ..Default::default()
        }
        .encode_to_vec()
    }

    #[test]
    fn a_file_that_is_not_a_gaze_model_is_refused_with_the_reason() {
        let runtime = runtime();
        let refused = |bytes: Vec<u8>| match Loaded::new(runtime, bytes, &unbounded()) {
            Err(InferError::Model(why)) => why,
            Ok(_) => panic!("accepted"),
            Err(e) => panic!("{e}"),
        };
        assert!(refused(b"not a model".to_vec()).contains("cannot load"));
        // A model fixed to batches of one would fail robots' batches later.
        let mut fixed = proto::ModelProto::decode(&lstm_file(1)[..]).unwrap();
        let graph = fixed.graph.as_mut().unwrap();
        if let Some(proto::TypeProto {
            value: Some(proto::Value::TensorType(t)),
        }) = &mut graph.input[0].r#type
        {
            t.shape.as_mut().unwrap().dim[0].value = Some(proto::DimensionValue::DimValue(1));
        }
        assert!(refused(fixed.encode_to_vec()).contains("batch of [2, 30, 28]"));
        // [batch, 30, 28] out: not a probability per label.
        assert!(refused(one_node("Identity", 3)).contains("output has shape"));
    }
}
