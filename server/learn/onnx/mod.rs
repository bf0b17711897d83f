//! A trained network as an ONNX model (docs/ARCHITECTURE.md, "ONNX export"), for ONNX Runtime and for
//! robots: input `features` [batch, 30, 28] of raw scene features, output `probabilities`
//! [batch, labels]. The training set's standardisation is the graph's first two nodes, so a
//! robot sends what its sensors measure. The LSTM runs through ONNX's own `LSTM` operator;
//! the Transformer through standard operators of opset 17.
//!
//! Neither candle nor any maintained crate writes ONNX, so the graph is built here from the
//! schema's messages ([`proto`]).

pub mod proto;

use candle_core::{Result, Tensor};
use prost::Message;

use super::WINDOW;
use super::model::{Architecture, FF, HEADS, HIDDEN, KEY_DIM, Params};
use super::network::Network;
use crate::scene::FEATURES;
use crate::scene::table::feature_names;
use proto::*;

/// Opset 17 is the first with `LayerNormalization`; ONNX Runtime 1.31 runs it.
pub const OPSET: i64 = 17;
/// The IR version opset 17 belongs to.
const IR_VERSION: i64 = 8;
pub const INPUT: &str = "features";
pub const OUTPUT: &str = "probabilities";

/// What the exported file says about itself in its `metadata_props`, besides the graph.
pub struct Description<'a> {
    /// The label names in the order of the outputs.
    pub labels: &'a [String],
    pub label_set: &'a str,
    /// Where the network came from (study, job, run, dataset, configuration): any JSON.
    pub provenance: &'a serde_json::Value,
}

/// The ONNX file of `network`.
pub fn export(network: &Network, description: &Description) -> Result<Vec<u8>> {
    let labels = network.layers.labels;
    if description.labels.len() != labels {
        candle_core::bail!(
            "{} label names for a network of {labels} outputs",
            description.labels.len()
        )
    }
    let mut g = Graph::default();
    let mean = g.floats("normalisation.mean", &[FEATURES], &network.mean);
    let sd = g.floats("normalisation.sd", &[FEATURES], &network.sd);
    let centred = g.node("Sub", &[INPUT, &mean], vec![]);
    let x = g.node("Div", &[&centred, &sd], vec![]);
    let p = &network.layers.params;
    let logits = match network.layers.architecture {
        Architecture::Lstm => lstm(&mut g, p, &x)?,
        Architecture::Transformer => transformer(&mut g, p, &x)?,
    };
    g.nodes.push(node(
        "Softmax",
        &[&logits],
        &[OUTPUT],
        vec![int("axis", -1)],
    ));

    let dims = |d: &[Option<i64>]| -> Vec<Dimension> {
        d.iter()
            .map(|v| Dimension {
                value: Some(match v {
                    Some(n) => DimensionValue::DimValue(*n),
                    None => DimensionValue::DimParam("batch".into()),
                }),
            })
            .collect()
    };
    let value = |name: &str, shape: Vec<Dimension>| ValueInfoProto {
        name: name.into(),
        r#type: Some(TypeProto {
            value: Some(Value::TensorType(TensorType {
                elem_type: FLOAT,
                shape: Some(TensorShapeProto { dim: shape }),
            })),
        }),
    };
    let features = feature_names();
    let props = [
        ("labels", serde_json::to_string(description.labels)),
        ("label_set", Ok(description.label_set.to_owned())),
        ("window", Ok(WINDOW.to_string())),
        ("features", serde_json::to_string(&features)),
        (
            "input",
            Ok("raw scene features; the standardisation is inside the graph".to_owned()),
        ),
        (
            "architecture",
            Ok(network.layers.architecture.slug().to_owned()),
        ),
        ("provenance", Ok(description.provenance.to_string())),
    ];
    let model = ModelProto {
        ir_version: IR_VERSION,
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        producer_name: "gazelab".into(),
        producer_version: env!("CARGO_PKG_VERSION").into(),
        domain: String::new(),
        model_version: 1,
        doc_string: format!(
            "{} gaze model: where to look, from {WINDOW} frames of {FEATURES} scene features",
            network.layers.architecture.title()
        ),
        graph: Some(GraphProto {
            node: g.nodes,
            name: "gaze".into(),
            initializer: g.initializers,
            sparse_initializer: Vec::new(),
            doc_string: String::new(),
            input: vec![value(
                INPUT,
                dims(&[None, Some(WINDOW as i64), Some(FEATURES as i64)]),
            )],
            output: vec![value(OUTPUT, dims(&[None, Some(labels as i64)]))],
        }),
        metadata_props: props
            .into_iter()
            .map(|(key, value)| {
                Ok(StringStringEntryProto {
                    key: key.into(),
                    value: value.map_err(candle_core::Error::wrap)?,
                })
            })
            .collect::<Result<_>>()?,
        functions: Vec::new(),
    };
    Ok(model.encode_to_vec())
}

/// Two stacked LSTM layers, the last step's hidden state, the output layer: Transpose → LSTM
/// → Squeeze → LSTM → Squeeze → Gemm. ONNX Runtime's CPU LSTM takes time-major input.
fn lstm(g: &mut Graph, p: &Params, x: &str) -> Result<String> {
    let steps_first = g.node("Transpose", &[x], vec![ints("perm", &[1, 0, 2])]);
    // Y [steps, directions, batch, hidden] of the first layer feeds the second.
    let all = lstm_layer(g, p, "lstm1", &steps_first, &["lstm1.y", ""])?;
    let one_direction = g.ints("axes.direction", &[1]);
    let seq = g.node("Squeeze", &[&all, &one_direction], vec![]);
    // Y_h [directions, batch, hidden] of the second: its last step.
    let last = lstm_layer(g, p, "lstm2", &seq, &["", "lstm2.y_h"])?;
    let directions = g.ints("axes.directions", &[0]);
    let h = g.node("Squeeze", &[&last, &directions], vec![]);
    gemm(g, p, "out", &h)
}

/// One ONNX `LSTM` node from a Keras-convention layer: Keras's gates i, f, c, o become
/// ONNX's i, o, f, c; kernels are transposed per gate; the one Keras bias is ONNX's input
/// bias, with a zero recurrent bias.
fn lstm_layer(
    g: &mut Graph,
    p: &Params,
    name: &str,
    x: &str,
    outputs: &[&str; 2],
) -> Result<String> {
    const ONNX_ORDER: [usize; 4] = [0, 3, 1, 2];
    let gates = |t: &Tensor| -> Result<Vec<f32>> {
        // [from, 4·hidden] → [4·hidden, from] with the gate blocks reordered.
        let t = t.t()?.contiguous()?;
        let rows: Vec<Vec<f32>> = t.to_vec2()?;
        Ok(ONNX_ORDER
            .iter()
            .flat_map(|k| rows[k * HIDDEN..(k + 1) * HIDDEN].concat())
            .collect())
    };
    let kernel = p.get(&format!("{name}.kernel"));
    let input = kernel.dim(0)?;
    let w = gates(kernel)?;
    let r = gates(p.get(&format!("{name}.recurrent")))?;
    let bias: Vec<f32> = p.get(&format!("{name}.bias")).to_vec1()?;
    let mut b: Vec<f32> = ONNX_ORDER
        .iter()
        .flat_map(|k| bias[k * HIDDEN..(k + 1) * HIDDEN].to_vec())
        .collect();
    b.resize(8 * HIDDEN, 0.0);
    let w = g.floats(&format!("{name}.W"), &[1, 4 * HIDDEN, input], &w);
    let r = g.floats(&format!("{name}.R"), &[1, 4 * HIDDEN, HIDDEN], &r);
    let b = g.floats(&format!("{name}.B"), &[1, 8 * HIDDEN], &b);
    let used = outputs.iter().find(|o| !o.is_empty()).expect("one output");
    g.nodes.push(node(
        "LSTM",
        &[x, &w, &r, &b],
        outputs,
        vec![int("hidden_size", HIDDEN as i64)],
    ));
    Ok((*used).to_owned())
}

/// The encoder block of `model::Layers::transformer`, operator by operator.
fn transformer(g: &mut Graph, p: &Params, x: &str) -> Result<String> {
    let position = g.weight(p, "position")?;
    let x = g.node("Add", &[x, &position], vec![]);
    let normed = layer_norm(g, p, "ln1", &x)?;
    let split = g.ints(
        "shape.heads",
        &[0, WINDOW as i64, HEADS as i64, KEY_DIM as i64],
    );
    let heads = |g: &mut Graph, w: &str, perm: &[i64]| -> Result<String> {
        let projected = dense(g, p, &format!("attention.{w}"), &normed)?;
        let split = g.node("Reshape", &[&projected, &split], vec![]);
        Ok(g.node("Transpose", &[&split], vec![ints("perm", perm)]))
    };
    // q, v [batch, heads, steps, key]; k already transposed to [batch, heads, key, steps].
    let q = heads(g, "query", &[0, 2, 1, 3])?;
    let k = heads(g, "key", &[0, 2, 3, 1])?;
    let v = heads(g, "value", &[0, 2, 1, 3])?;
    let scores = g.node("MatMul", &[&q, &k], vec![]);
    let scale = g.floats("attention.scale", &[], &[(KEY_DIM as f32).sqrt()]);
    let scores = g.node("Div", &[&scores, &scale], vec![]);
    let weights = g.node("Softmax", &[&scores], vec![int("axis", -1)]);
    let attended = g.node("MatMul", &[&weights, &v], vec![]);
    let attended = g.node("Transpose", &[&attended], vec![ints("perm", &[0, 2, 1, 3])]);
    let joined = g.ints(
        "shape.joined",
        &[0, WINDOW as i64, (HEADS * KEY_DIM) as i64],
    );
    let attended = g.node("Reshape", &[&attended, &joined], vec![]);
    let attended = dense(g, p, "attention.output", &attended)?;
    let x = g.node("Add", &[&x, &attended], vec![]);
    let normed = layer_norm(g, p, "ln2", &x)?;
    let hidden = dense(g, p, "ff1", &normed)?;
    let gate = g.node("Sigmoid", &[&hidden], vec![]);
    let swish = g.node("Mul", &[&hidden, &gate], vec![]);
    debug_assert_eq!(p.get("ff1.kernel").dim(1)?, FF);
    let ff = dense(g, p, "ff2", &swish)?;
    let x = g.node("Add", &[&x, &ff], vec![]);
    let pooled = g.node(
        "ReduceMax",
        &[&x],
        vec![ints("axes", &[1]), int("keepdims", 0)],
    );
    gemm(g, p, "out", &pooled)
}

fn layer_norm(g: &mut Graph, p: &Params, name: &str, x: &str) -> Result<String> {
    let gamma = g.weight(p, &format!("{name}.gamma"))?;
    let beta = g.weight(p, &format!("{name}.beta"))?;
    // The epsilon of `model::Layers::transformer`.
    Ok(g.node(
        "LayerNormalization",
        &[x, &gamma, &beta],
        vec![int("axis", -1), float("epsilon", 1e-6)],
    ))
}

/// `x · kernel + bias` over the last axis of a tensor of any rank.
fn dense(g: &mut Graph, p: &Params, name: &str, x: &str) -> Result<String> {
    let kernel = g.weight(p, &format!("{name}.kernel"))?;
    let bias = g.weight(p, &format!("{name}.bias"))?;
    let product = g.node("MatMul", &[x, &kernel], vec![]);
    Ok(g.node("Add", &[&product, &bias], vec![]))
}

/// `x · kernel + bias` for a matrix `x`.
fn gemm(g: &mut Graph, p: &Params, name: &str, x: &str) -> Result<String> {
    let kernel = g.weight(p, &format!("{name}.kernel"))?;
    let bias = g.weight(p, &format!("{name}.bias"))?;
    Ok(g.node("Gemm", &[x, &kernel, &bias], vec![]))
}

/// The nodes and weights of a graph under construction; every node has one output, named
/// after the node.
#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
}

impl Graph {
    fn node(&mut self, op: &str, inputs: &[&str], attributes: Vec<AttributeProto>) -> String {
        let output = format!("{}_{}", op.to_lowercase(), self.nodes.len());
        self.nodes.push(node(op, inputs, &[&output], attributes));
        output
    }

    fn floats(&mut self, name: &str, dims: &[usize], values: &[f32]) -> String {
        debug_assert_eq!(dims.iter().product::<usize>(), values.len());
        self.initializer(
            name,
            FLOAT,
            dims,
            values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        )
    }

    fn ints(&mut self, name: &str, values: &[i64]) -> String {
        self.initializer(
            name,
            INT64,
            &[values.len()],
            values.iter().flat_map(|v| v.to_le_bytes()).collect(),
        )
    }

    fn initializer(&mut self, name: &str, data_type: i32, dims: &[usize], raw: Vec<u8>) -> String {
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|d| *d as i64).collect(),
            data_type,
            name: name.into(),
            raw_data: raw,
            ..Default::default()
        });
        name.to_owned()
    }

    /// A trained tensor as an initializer of its own name and shape.
    fn weight(&mut self, p: &Params, name: &str) -> Result<String> {
        let t = p.get(name);
        let values: Vec<f32> = t.flatten_all()?.to_vec1()?;
        Ok(self.floats(name, t.dims(), &values))
    }
}

fn node(op: &str, inputs: &[&str], outputs: &[&str], attribute: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| (*s).to_owned()).collect(),
        output: outputs.iter().map(|s| (*s).to_owned()).collect(),
        name: outputs
            .iter()
            .find(|o| !o.is_empty())
            .copied()
            .unwrap_or(op)
            .to_owned(),
        op_type: op.into(),
        domain: String::new(),
        attribute,
    }
}

fn int(name: &str, i: i64) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: ATTRIBUTE_INT,
        i,
        ..Default::default()
    }
}

fn float(name: &str, f: f32) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: ATTRIBUTE_FLOAT,
        f,
        ..Default::default()
    }
}

fn ints(name: &str, values: &[i64]) -> AttributeProto {
    AttributeProto {
        name: name.into(),
        r#type: ATTRIBUTE_INTS,
        ints: values.to_vec(),
        ..Default::default()
    }
}

/// The `metadata_props` of an ONNX file, or why it is not one (or not one to run here).
pub fn metadata(bytes: &[u8]) -> std::result::Result<Vec<(String, String)>, String> {
    let model = ModelProto::decode(bytes).map_err(|e| format!("not an ONNX model: {e}"))?;
    let Some(graph) = &model.graph else {
        return Err("not an ONNX model: it has no graph".into());
    };
    // A tensor stored "outside" the file names a path ONNX Runtime would read on the
    // server: an uploaded model must carry all its values.
    let functions = model.functions.iter().flat_map(|f| &f.node);
    if external(graph) || functions.flat_map(|n| &n.attribute).any(attribute_external) {
        return Err(
            "the model keeps tensors in external files: save it with all its weights inside".into(),
        );
    }
    Ok(model
        .metadata_props
        .into_iter()
        .map(|e| (e.key, e.value))
        .collect())
}

fn tensor_external(t: &TensorProto) -> bool {
    !t.external_data.is_empty() || t.data_location != 0
}

fn sparse_external(s: &SparseTensorProto) -> bool {
    s.values.iter().chain(&s.indices).any(tensor_external)
}

fn attribute_external(a: &AttributeProto) -> bool {
    a.t.iter().chain(&a.tensors).any(tensor_external)
        || a.sparse_tensor
            .iter()
            .chain(&a.sparse_tensors)
            .any(sparse_external)
        || a.g.iter().chain(&a.graphs).any(external)
}

/// Whether any tensor of the graph, its nodes' attributes or its subgraphs is external.
fn external(g: &GraphProto) -> bool {
    g.initializer.iter().any(tensor_external)
        || g.sparse_initializer.iter().any(sparse_external)
        || g.node
            .iter()
            .flat_map(|n| &n.attribute)
            .any(attribute_external)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_with_tensors_outside_it_is_refused() {
        let tensor = |external: bool| TensorProto {
            name: "w".into(),
            data_type: FLOAT,
            external_data: if external {
                vec![StringStringEntryProto {
                    key: "location".into(),
                    value: "data/gazelab.db".into(),
                }]
            } else {
                vec![]
            },
            data_location: external as i32,
            ..Default::default()
        };
        let inside_a_subgraph = |external: bool| GraphProto {
            node: vec![NodeProto {
                op_type: "If".into(),
                attribute: vec![AttributeProto {
                    name: "then_branch".into(),
                    g: Some(GraphProto {
                        initializer: vec![tensor(external)],
                        ..Default::default()
                    }),
                    ..Default::default()
                }],
                ..Default::default()
            }],
            ..Default::default()
        };
        let file = |graph: GraphProto| {
            ModelProto {
                graph: Some(graph),
                ..Default::default()
            }
            .encode_to_vec()
        };
        assert!(metadata(&file(inside_a_subgraph(false))).is_ok());
        let refused = metadata(&file(inside_a_subgraph(true))).unwrap_err();
        assert!(refused.contains("external files"), "{refused}");
        let top = GraphProto {
            initializer: vec![tensor(true)],
            ..Default::default()
        };
        assert!(metadata(&file(top)).is_err());
        assert!(
            metadata(b"not a model")
                .unwrap_err()
                .contains("not an ONNX model")
        );
    }
}
