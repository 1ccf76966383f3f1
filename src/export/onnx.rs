//! `vsn export onnx`: a training checkpoint's actor and critic, with its observation features, as
//! an ONNX policy under vsn's contract ([`crate::agent::POLICY_CONTRACT`]), so that
//! `vsn eval --policy` and any ONNX runtime run vsn's own agents as they run anyone's.
//!
//! The graph (opset 17, IR 8): `obs` uint8 `[N, H, W, 3]` → the `pool:COLSxROWS` features
//! (integer sums in f64, one division, then f32: the same bits as `PooledPixels::encode`) → the
//! features, followed in a house policy by the `goal` one-hot float32 `[N, G]` (as the agent
//! appends it) → the frame stack, kept as the state pair `stack_in`/`stack_out` `[N, n_stack, F]` and filled with
//! copies of the first frame where `first` is true (as the agent does at reset) → each tower's
//! LSTM over the stack (candle's gate order i, f, g, o reordered to ONNX's i, o, f, c), two tanh
//! layers and its output: `probs` (softmax) and `value`.

use std::path::Path;

use prost::Message;

use crate::agent::{Features, PooledPixels, TrainedPolicy};
use crate::record::RecordError;

/// A checkpoint parameter by name: its shape and values.
type Param<'a> = &'a dyn Fn(&str) -> Result<(Vec<usize>, Vec<f32>), RecordError>;

/// What an export wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct OnnxExport {
    /// Bytes written.
    pub bytes: usize,
    /// The observation size the model takes (`[width, height]`).
    pub observe: [usize; 2],
    /// Frames in the stack.
    pub n_stack: usize,
    /// Features per frame (a house policy's include the goal one-hot).
    pub features: usize,
    /// The length of the `goal` input (a house policy's; none for a maze policy).
    pub goal: Option<usize>,
    /// How many actions `probs` has.
    pub actions: usize,
}

/// Writes the policy of `checkpoint` (a training run, or one of its checkpoint files) to `out`,
/// which must not exist.
pub fn export_onnx(checkpoint: &Path, out: &Path) -> Result<OnnxExport, RecordError> {
    if out.exists() {
        return Err(RecordError::output(out, "already exists (accepted: a new file)"));
    }
    let policy = TrainedPolicy::open(checkpoint).map_err(|e| RecordError::Input(e.to_string()))?;
    let [width, height] = policy.observe();
    let pool = match policy.features() {
        Features::Pooled(p) if height % p.rows == 0 && width % p.cols == 0 => *p,
        Features::Pooled(p) => {
            return Err(RecordError::Input(format!(
                "features {} on {width}x{height} frames have cells of unequal size; the export takes grids that divide the frame",
                p.name()
            )));
        }
        other => {
            return Err(RecordError::Input(format!(
                "features {} cannot be exported yet (accepted: pool:COLSxROWS features)",
                other.name()
            )));
        }
    };
    let mut graph = Graph::default();
    let shape = policy.network().shape();
    let tensors = policy.network().tensors();
    let param = |name: &str| -> Result<(Vec<usize>, Vec<f32>), RecordError> {
        let t =
            tensors.get(name).ok_or_else(|| RecordError::Input(format!("the checkpoint has no tensor '{name}'")))?;
        let values =
            t.flatten_all().and_then(|t| t.to_vec1::<f32>()).map_err(|e| RecordError::failed("ONNX export", e))?;
        Ok((t.dims().to_vec(), values))
    };
    let pixels = pooled_features(&mut graph, pool, width, height);
    let goal = policy.house_stop_rule().map(|_| crate::house::GOAL_CATEGORIES.len());
    let features = match goal {
        Some(g) => {
            let row = graph.init_i64("goal.row", &[3], &[-1, 1, g as i64]);
            let goal = graph.op("Reshape", &["goal", &row], "goal.step", vec![]);
            graph.op("Concat", &[&pixels, &goal], "features.goal", vec![attr_int("axis", 2)])
        }
        None => pixels,
    };
    let frame = shape.input;
    let stack = frame_stack(&mut graph, &features, shape.n_stack);
    for (tower, out_name) in [("actor", "logits"), ("critic", "value2d")] {
        let h = lstm_last(&mut graph, tower, &stack, shape.hidden, &param)?;
        let mut y = h;
        for layer in ["d1", "d2"] {
            let z = graph.gemm(&format!("{tower}.{layer}"), &y, &param)?;
            y = graph.op("Tanh", &[&z], &format!("{tower}.{layer}.tanh"), vec![]);
        }
        let out = graph.gemm(&format!("{tower}.out"), &y, &param)?;
        graph.rename(&out, out_name);
    }
    graph.op_into("Softmax", &["logits"], "probs", vec![attr_int("axis", 1)]);
    let flat = graph.init_i64("value.shape", &[1], &[-1]);
    graph.op_into("Reshape", &["value2d", &flat], "value", vec![]);
    let mut inputs =
        vec![value_info("obs", DataType::Uint8, &[Dim::N, Dim::Fixed(height), Dim::Fixed(width), Dim::Fixed(3)])];
    if let Some(g) = goal {
        inputs.push(value_info("goal", DataType::Float, &[Dim::N, Dim::Fixed(g)]));
    }
    inputs.extend([
        value_info("first", DataType::Bool, &[Dim::N]),
        value_info("stack_in", DataType::Float, &[Dim::N, Dim::Fixed(shape.n_stack), Dim::Fixed(frame)]),
    ]);
    let model = graph.model(
        &inputs,
        &[
            value_info("probs", DataType::Float, &[Dim::N, Dim::Fixed(shape.actions)]),
            value_info("value", DataType::Float, &[Dim::N]),
            value_info("stack_out", DataType::Float, &[Dim::N, Dim::Fixed(shape.n_stack), Dim::Fixed(frame)]),
        ],
        &format!("vsn policy {} ({})", policy.checkpoint.display(), policy.params_sha256),
    );
    let bytes = model.encode_to_vec();
    crate::output::write_whole(out, |partial| std::fs::write(partial, &bytes), |_, e| e)
        .map_err(|e| RecordError::io(out, e))?;
    Ok(OnnxExport {
        bytes: bytes.len(),
        observe: [width, height],
        n_stack: shape.n_stack,
        features: frame,
        goal,
        actions: shape.actions,
    })
}

/// `obs` → `[N, 1, F]`: each cell's RGB sums in f64 divided by (pixels · 255), then f32.
fn pooled_features(graph: &mut Graph, pool: PooledPixels, width: usize, height: usize) -> String {
    let (cell_h, cell_w) = (height / pool.rows, width / pool.cols);
    let as_f64 = graph.op("Cast", &["obs"], "obs.f64", vec![attr_int("to", DataType::Double as i64)]);
    let cells = [-1, pool.rows as i64, cell_h as i64, pool.cols as i64, cell_w as i64, 3];
    let cells = graph.init_i64("pool.cells", &[6], &cells);
    let grid = graph.op("Reshape", &[&as_f64, &cells], "pool.grid", vec![]);
    let axes = graph.init_i64("pool.axes", &[2], &[2, 4]);
    let sums = graph.op("ReduceSum", &[&grid, &axes], "pool.sums", vec![attr_int("keepdims", 0)]);
    let scale = graph.init_f64("pool.divisor", &[1], &[(cell_h * cell_w) as f64 * 255.0]);
    let means = graph.op("Div", &[&sums, &scale], "pool.means", vec![]);
    let as_f32 = graph.op("Cast", &[&means], "pool.f32", vec![attr_int("to", DataType::Float as i64)]);
    let row = graph.init_i64("pool.row", &[3], &[-1, 1, pool.dim() as i64]);
    graph.op("Reshape", &[&as_f32, &row], "features", vec![])
}

/// The next frame stack: `stack_in` without its oldest frame, then `features`; where `first`,
/// `n_stack` copies of `features`. Returns `stack_out`.
fn frame_stack(graph: &mut Graph, features: &str, n_stack: usize) -> String {
    let (starts, ends, axes) = (
        graph.init_i64("stack.start", &[1], &[1]),
        graph.init_i64("stack.end", &[1], &[n_stack as i64]),
        graph.init_i64("stack.axis", &[1], &[1]),
    );
    let older = graph.op("Slice", &["stack_in", &starts, &ends, &axes], "stack.older", vec![]);
    let pushed = graph.op("Concat", &[&older, features], "stack.pushed", vec![attr_int("axis", 1)]);
    let reps = graph.init_i64("stack.repeats", &[3], &[1, n_stack as i64, 1]);
    let fresh = graph.op("Tile", &[features, &reps], "stack.fresh", vec![]);
    let axes12 = graph.init_i64("stack.first_axes", &[2], &[1, 2]);
    let first = graph.op("Unsqueeze", &["first", &axes12], "stack.first", vec![]);
    graph.op_into("Where", &[&first, &fresh, &pushed], "stack_out", vec![]);
    "stack_out".to_string()
}

/// The last hidden state `[N, H]` of `tower`'s LSTM over `stack` (`[N, n, F]`).
fn lstm_last(graph: &mut Graph, tower: &str, stack: &str, hidden: usize, param: Param) -> Result<String, RecordError> {
    // candle (as PyTorch) stacks the gates i, f, g, o; ONNX's LSTM reads i, o, f, c.
    let reorder = |values: &[f32], cols: usize| -> Vec<f32> {
        let block = hidden * cols;
        [0, 3, 1, 2].iter().flat_map(|&g| values[g * block..(g + 1) * block].iter().copied()).collect()
    };
    let (wd, w) = param(&format!("{tower}.lstm.weight_ih_l0"))?;
    let (_, r) = param(&format!("{tower}.lstm.weight_hh_l0"))?;
    let (_, bi) = param(&format!("{tower}.lstm.bias_ih_l0"))?;
    let (_, bh) = param(&format!("{tower}.lstm.bias_hh_l0"))?;
    let input = wd[1];
    let w = graph.init_f32(&format!("{tower}.lstm.W"), &[1, 4 * hidden, input], &reorder(&w, input));
    let r = graph.init_f32(&format!("{tower}.lstm.R"), &[1, 4 * hidden, hidden], &reorder(&r, hidden));
    let b: Vec<f32> = reorder(&bi, 1).into_iter().chain(reorder(&bh, 1)).collect();
    let b = graph.init_f32(&format!("{tower}.lstm.B"), &[1, 8 * hidden], &b);
    let seq = graph.op("Transpose", &[stack], &format!("{tower}.lstm.x"), vec![attr_ints("perm", &[1, 0, 2])]);
    let last = format!("{tower}.lstm.y_h");
    graph.nodes.push(node("LSTM", &[&seq, &w, &r, &b], &["", &last], vec![attr_int("hidden_size", hidden as i64)]));
    let axis = graph.init_i64(&format!("{tower}.lstm.squeeze"), &[1], &[0]);
    Ok(graph.op("Squeeze", &[&last, &axis], &format!("{tower}.lstm.h"), vec![]))
}

/// ONNX's tensor element types used here.
#[derive(Clone, Copy)]
enum DataType {
    Float = 1,
    Uint8 = 2,
    Int64 = 7,
    Bool = 9,
    Double = 11,
}

/// A graph input's or output's dimension.
enum Dim {
    /// The batch: dynamic, named `N`.
    N,
    /// A fixed size.
    Fixed(usize),
}

/// Nodes and initializers, built in order.
#[derive(Default)]
struct Graph {
    nodes: Vec<NodeProto>,
    initializers: Vec<TensorProto>,
}

impl Graph {
    fn op(&mut self, op_type: &str, inputs: &[&str], output: &str, attributes: Vec<AttributeProto>) -> String {
        self.op_into(op_type, inputs, output, attributes);
        output.to_string()
    }

    fn op_into(&mut self, op_type: &str, inputs: &[&str], output: &str, attributes: Vec<AttributeProto>) {
        self.nodes.push(node(op_type, inputs, &[output], attributes));
    }

    /// `y = x · Wᵀ + b` of the dense layer `name` (candle's `[out, in]` weight).
    fn gemm(&mut self, name: &str, x: &str, param: Param) -> Result<String, RecordError> {
        let (wd, w) = param(&format!("{name}.weight"))?;
        let (bd, b) = param(&format!("{name}.bias"))?;
        let w = self.init_f32(&format!("{name}.weight"), &wd, &w);
        let b = self.init_f32(&format!("{name}.bias"), &bd, &b);
        Ok(self.op("Gemm", &[x, &w, &b], &format!("{name}.y"), vec![attr_int("transB", 1)]))
    }

    /// Renames the output `from` of the last node that wrote it to `to`.
    fn rename(&mut self, from: &str, to: &str) {
        for n in self.nodes.iter_mut().rev() {
            if let Some(o) = n.output.iter_mut().find(|o| *o == from) {
                *o = to.to_string();
                return;
            }
        }
    }

    fn init(&mut self, name: &str, dims: &[usize], data_type: DataType, raw: Vec<u8>) -> String {
        self.initializers.push(TensorProto {
            dims: dims.iter().map(|&d| d as i64).collect(),
            data_type: data_type as i32,
            name: name.to_string(),
            raw_data: raw,
        });
        name.to_string()
    }

    fn init_f32(&mut self, name: &str, dims: &[usize], values: &[f32]) -> String {
        self.init(name, dims, DataType::Float, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn init_f64(&mut self, name: &str, dims: &[usize], values: &[f64]) -> String {
        self.init(name, dims, DataType::Double, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn init_i64(&mut self, name: &str, dims: &[usize], values: &[i64]) -> String {
        self.init(name, dims, DataType::Int64, values.iter().flat_map(|v| v.to_le_bytes()).collect())
    }

    fn model(self, inputs: &[ValueInfoProto], outputs: &[ValueInfoProto], doc: &str) -> ModelProto {
        ModelProto {
            ir_version: 8,
            producer_name: "vsn".to_string(),
            producer_version: env!("CARGO_PKG_VERSION").to_string(),
            doc_string: doc.to_string(),
            graph: Some(GraphProto {
                node: self.nodes,
                name: "vsn_policy".to_string(),
                initializer: self.initializers,
                input: inputs.to_vec(),
                output: outputs.to_vec(),
            }),
            opset_import: vec![OperatorSetIdProto { domain: String::new(), version: 17 }],
        }
    }
}

fn node(op_type: &str, inputs: &[&str], outputs: &[&str], attribute: Vec<AttributeProto>) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        name: format!("{op_type}:{}", outputs.iter().find(|o| !o.is_empty()).unwrap_or(&"")),
        op_type: op_type.to_string(),
        attribute,
    }
}

fn attr_int(name: &str, value: i64) -> AttributeProto {
    AttributeProto { name: name.to_string(), i: Some(value), ints: Vec::new(), r#type: 2 }
}

fn attr_ints(name: &str, values: &[i64]) -> AttributeProto {
    AttributeProto { name: name.to_string(), i: None, ints: values.to_vec(), r#type: 7 }
}

fn value_info(name: &str, data_type: DataType, dims: &[Dim]) -> ValueInfoProto {
    let dim = dims
        .iter()
        .map(|d| match d {
            Dim::N => Dimension { dim_value: None, dim_param: Some("N".to_string()) },
            Dim::Fixed(n) => Dimension { dim_value: Some(*n as i64), dim_param: None },
        })
        .collect();
    ValueInfoProto {
        name: name.to_string(),
        r#type: Some(TypeProto {
            tensor_type: Some(TensorTypeProto { elem_type: data_type as i32, shape: Some(TensorShapeProto { dim }) }),
        }),
    }
}

// The parts of onnx.proto this export writes (field numbers as there; a oneof with one member
// is written as that optional field, which is the same on the wire).

#[derive(Clone, PartialEq, Message)]
struct ModelProto {
    #[prost(int64, tag = "1")]
    ir_version: i64,
    #[prost(string, tag = "2")]
    producer_name: String,
    #[prost(string, tag = "3")]
    producer_version: String,
    #[prost(string, tag = "6")]
    doc_string: String,
    #[prost(message, optional, tag = "7")]
    graph: Option<GraphProto>,
    #[prost(message, repeated, tag = "8")]
    opset_import: Vec<OperatorSetIdProto>,
}

#[derive(Clone, PartialEq, Message)]
struct OperatorSetIdProto {
    #[prost(string, tag = "1")]
    domain: String,
    #[prost(int64, tag = "2")]
    version: i64,
}

#[derive(Clone, PartialEq, Message)]
struct GraphProto {
    #[prost(message, repeated, tag = "1")]
    node: Vec<NodeProto>,
    #[prost(string, tag = "2")]
    name: String,
    #[prost(message, repeated, tag = "5")]
    initializer: Vec<TensorProto>,
    #[prost(message, repeated, tag = "11")]
    input: Vec<ValueInfoProto>,
    #[prost(message, repeated, tag = "12")]
    output: Vec<ValueInfoProto>,
}

#[derive(Clone, PartialEq, Message)]
struct NodeProto {
    #[prost(string, repeated, tag = "1")]
    input: Vec<String>,
    #[prost(string, repeated, tag = "2")]
    output: Vec<String>,
    #[prost(string, tag = "3")]
    name: String,
    #[prost(string, tag = "4")]
    op_type: String,
    #[prost(message, repeated, tag = "5")]
    attribute: Vec<AttributeProto>,
}

#[derive(Clone, PartialEq, Message)]
struct AttributeProto {
    #[prost(string, tag = "1")]
    name: String,
    #[prost(int64, optional, tag = "3")]
    i: Option<i64>,
    #[prost(int64, repeated, packed = "false", tag = "8")]
    ints: Vec<i64>,
    /// AttributeType: 2 INT, 7 INTS.
    #[prost(int32, tag = "20")]
    r#type: i32,
}

#[derive(Clone, PartialEq, Message)]
struct TensorProto {
    #[prost(int64, repeated, packed = "false", tag = "1")]
    dims: Vec<i64>,
    #[prost(int32, tag = "2")]
    data_type: i32,
    #[prost(string, tag = "8")]
    name: String,
    #[prost(bytes = "vec", tag = "9")]
    raw_data: Vec<u8>,
}

#[derive(Clone, PartialEq, Message)]
struct ValueInfoProto {
    #[prost(string, tag = "1")]
    name: String,
    #[prost(message, optional, tag = "2")]
    r#type: Option<TypeProto>,
}

#[derive(Clone, PartialEq, Message)]
struct TypeProto {
    #[prost(message, optional, tag = "1")]
    tensor_type: Option<TensorTypeProto>,
}

#[derive(Clone, PartialEq, Message)]
struct TensorTypeProto {
    #[prost(int32, tag = "1")]
    elem_type: i32,
    #[prost(message, optional, tag = "2")]
    shape: Option<TensorShapeProto>,
}

#[derive(Clone, PartialEq, Message)]
struct TensorShapeProto {
    #[prost(message, repeated, tag = "1")]
    dim: Vec<Dimension>,
}

#[derive(Clone, PartialEq, Message)]
struct Dimension {
    #[prost(int64, optional, tag = "1")]
    dim_value: Option<i64>,
    #[prost(string, optional, tag = "2")]
    dim_param: Option<String>,
}
