//! Frozen visual encoders as ONNX models run by ONNX Runtime (`ort`, loaded dynamically from
//! a shared library: nothing is downloaded at build or run time).
//!
//! The encoder contract: one float32 input of shape `[N, 3, 224, 224]` (N free; RGB,
//! CLIP-normalised, see [`super::preprocess`]), and a float32 output of shape `[N, D]` with a
//! fixed D. A model that does not fit is refused at load time with what it has and what is
//! accepted. Thread counts are explicit; with one intra-op thread and sequential execution
//! the same machine reproduces every embedding bit for bit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};
use sha2::{Digest, Sha256};
use thiserror::Error;

use super::preprocess::{ClipPreprocessor, INPUT_SIDE};
use crate::hash::hex;
use crate::render::Image;

/// The built-in model's bytes.
const BUILTIN_MODEL: &[u8] = include_bytes!("../../fixtures/encoder_tiny.onnx");
/// The built-in model's name.
pub const BUILTIN_NAME: &str = "builtin:tiny";

/// The ONNX Runtime version whose library `scripts/install-ort.sh` installs.
pub const ORT_VERSION: &str = "1.31.1";

/// Errors of loading and running encoders.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum EncoderError {
    /// The ONNX Runtime library is missing or cannot be loaded.
    #[error(
        "ONNX Runtime is not available ({0}); install it with `bash scripts/install-ort.sh` and set ORT_DYLIB_PATH to the libonnxruntime.so it prints"
    )]
    Runtime(String),
    /// The model file cannot be read or is not a valid ONNX model.
    #[error("{path}: {message}")]
    Model {
        /// The model file.
        path: String,
        /// What is wrong.
        message: String,
    },
    /// The model does not fit the encoder contract.
    #[error("{path}: {message} (accepted: one float32 input [N, 3, 224, 224] and a float32 output [N, D])")]
    Contract {
        /// The model file.
        path: String,
        /// What does not fit.
        message: String,
    },
    /// The model does not fit the ONNX policy contract ([`super::POLICY_CONTRACT`]).
    #[error("{path}: {message} (accepted: {contract})", contract = super::POLICY_CONTRACT)]
    PolicyContract {
        /// The model file.
        path: String,
        /// What does not fit.
        message: String,
    },
    /// Inference failed.
    #[error("running the encoder: {0}")]
    Run(String),
    /// A file's hash is not the one a run recorded.
    #[error(
        "{path}: SHA-256 {found} differs from the run's encoder {expected}; replay with the encoder the run was recorded with"
    )]
    HashMismatch {
        /// The model file.
        path: String,
        /// Its hash.
        found: String,
        /// The recorded hash.
        expected: String,
    },
}

/// Where the ONNX Runtime library is looked for: `ORT_DYLIB_PATH`, else the place
/// `scripts/install-ort.sh` installs it by default.
pub fn runtime_library() -> PathBuf {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH") {
        return PathBuf::from(p);
    }
    // The install script's folder: $VSN_ORT_DIR, else ~/.cache/vsn/onnxruntime-VERSION.
    let dir = std::env::var_os("VSN_ORT_DIR").map(PathBuf::from).unwrap_or_else(|| {
        let home = std::env::var_os("HOME").map_or_else(|| PathBuf::from("."), PathBuf::from);
        home.join(format!(".cache/vsn/onnxruntime-{ORT_VERSION}"))
    });
    dir.join(format!("onnxruntime/capi/libonnxruntime.so.{ORT_VERSION}"))
}

/// The process's ONNX Runtime environment, loaded once.
fn environment() -> Result<&'static ort::environment::Environment, EncoderError> {
    static ENV: OnceLock<Result<ort::environment::Environment, String>> = OnceLock::new();
    ENV.get_or_init(|| {
        let lib = runtime_library();
        if !lib.is_file() {
            return Err(format!("no library at {}", lib.display()));
        }
        ort::init_from(&lib)
            .map_err(|e| format!("{}: {e}", lib.display()))?
            .with_name("vsn")
            .build()
            .map_err(|e| format!("{}: {e}", lib.display()))
    })
    .as_ref()
    .map_err(|e| EncoderError::Runtime(e.clone()))
}

/// SHA-256 of a file, hex.
pub fn file_sha256(path: &Path) -> Result<String, EncoderError> {
    let bytes = std::fs::read(path)
        .map_err(|e| EncoderError::Model { path: path.display().to_string(), message: e.to_string() })?;
    Ok(hex(&Sha256::digest(&bytes)))
}

/// SHA-256 of a model named as runs name them: a file, or [`BUILTIN_NAME`].
pub fn model_sha256(name: &str) -> Result<String, EncoderError> {
    if name == BUILTIN_NAME { Ok(hex(&Sha256::digest(BUILTIN_MODEL))) } else { file_sha256(Path::new(name)) }
}

/// An ONNX Runtime session of the model `bytes` (named `label` in errors) with the
/// deterministic options: one intra-op thread, sequential execution, deterministic compute.
pub(crate) fn ort_session(bytes: &[u8], label: &str) -> Result<Session, EncoderError> {
    session_with(bytes, label, EncoderOptions::default())
}

/// An ONNX Runtime session of the model `bytes` run as `options` say.
fn session_with(bytes: &[u8], label: &str, options: EncoderOptions) -> Result<Session, EncoderError> {
    let env = environment()?;
    let model_err = |e: &dyn std::fmt::Display| EncoderError::Model {
        path: label.to_string(),
        message: format!("not a loadable ONNX model ({e})"),
    };
    let threads = if options.deterministic { 1 } else { options.intra_threads.max(1) };
    let mut builder = Session::builder(env).map_err(|e| EncoderError::Runtime(e.to_string()))?;
    builder = builder.with_intra_threads(threads).map_err(|e| model_err(&e))?;
    builder = builder.with_inter_threads(1).map_err(|e| model_err(&e))?;
    builder = builder.with_parallel_execution(false).map_err(|e| model_err(&e))?;
    if options.deterministic {
        builder = builder.with_deterministic_compute(true).map_err(|e| model_err(&e))?;
    }
    builder.commit_from_memory(bytes).map_err(|e| model_err(&e))
}

/// How an encoder runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EncoderOptions {
    /// Intra-op threads.
    pub intra_threads: usize,
    /// Pin everything that can change results on one machine: one thread, sequential
    /// execution, ONNX Runtime's deterministic compute.
    pub deterministic: bool,
}

impl Default for EncoderOptions {
    fn default() -> Self {
        EncoderOptions { intra_threads: 1, deterministic: true }
    }
}

/// A loaded encoder.
pub struct Encoder {
    session: Session,
    input: String,
    output: String,
    dim: usize,
    sha256: String,
    /// The preprocessing plan of the last image size seen.
    preprocessor: Option<ClipPreprocessor>,
}

impl std::fmt::Debug for Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Encoder").field("dim", &self.dim).field("sha256", &self.sha256).finish_non_exhaustive()
    }
}

fn tensor_dims(v: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match v {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.to_vec())),
        _ => None,
    }
}

impl Encoder {
    /// Loads `path` and checks it against the contract.
    pub fn load(path: &Path, options: EncoderOptions) -> Result<Encoder, EncoderError> {
        let bytes = std::fs::read(path)
            .map_err(|e| EncoderError::Model { path: path.display().to_string(), message: e.to_string() })?;
        Encoder::from_bytes(&bytes, &path.display().to_string(), options)
    }

    /// The built-in encoder: the tiny fixture model (`fixtures/encoder_tiny.onnx`, random
    /// weights), so everything runs with no download. It is not CLIP.
    pub fn builtin(options: EncoderOptions) -> Result<Encoder, EncoderError> {
        Encoder::from_bytes(BUILTIN_MODEL, BUILTIN_NAME, options)
    }

    /// Loads a model from bytes; `label` names it in errors.
    pub fn from_bytes(bytes: &[u8], label: &str, options: EncoderOptions) -> Result<Encoder, EncoderError> {
        let path = Path::new(label);
        let sha256 = hex(&Sha256::digest(bytes));
        let session = session_with(bytes, label, options)?;
        let contract = |message: String| EncoderError::Contract { path: path.display().to_string(), message };
        let [input] = session.inputs() else {
            return Err(contract(format!("the model has {} inputs", session.inputs().len())));
        };
        let (ity, ishape) =
            tensor_dims(input.dtype()).ok_or_else(|| contract(format!("input '{}' is not a tensor", input.name())))?;
        let side = INPUT_SIDE as i64;
        if ity != TensorElementType::Float32 || ishape.len() != 4 || ishape[1..] != [3, side, side] {
            return Err(contract(format!("input '{}' is {ity:?} {ishape:?}", input.name())));
        }
        let output = session.outputs().first().ok_or_else(|| contract("the model has no output".to_string()))?;
        let (oty, oshape) = tensor_dims(output.dtype())
            .ok_or_else(|| contract(format!("output '{}' is not a tensor", output.name())))?;
        if oty != TensorElementType::Float32 || oshape.len() != 2 || oshape[1] <= 0 {
            return Err(contract(format!("output '{}' is {oty:?} {oshape:?}", output.name())));
        }
        Ok(Encoder {
            input: input.name().to_string(),
            output: output.name().to_string(),
            dim: oshape[1] as usize,
            sha256,
            session,
            preprocessor: None,
        })
    }

    /// The embedding dimension D.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// SHA-256 of the model file.
    pub fn sha256(&self) -> &str {
        &self.sha256
    }

    /// Embeds preprocessed `3 × 224 × 224` tensors, in one batch.
    pub fn embed_tensors(&mut self, tensors: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, EncoderError> {
        if tensors.is_empty() {
            return Ok(Vec::new());
        }
        let plane = 3 * INPUT_SIDE * INPUT_SIDE;
        if let Some(bad) = tensors.iter().find(|t| t.len() != plane) {
            return Err(EncoderError::Run(format!("an input has {} values, expected {plane}", bad.len())));
        }
        let n = tensors.len();
        let data: Vec<f32> = tensors.concat();
        let run = |e: ort::Error| EncoderError::Run(e.to_string());
        let input = Tensor::from_array(([n, 3, INPUT_SIDE, INPUT_SIDE], data)).map_err(run)?;
        let outputs = self.session.run(ort::inputs![self.input.as_str() => input]).map_err(run)?;
        let (shape, values) = outputs[self.output.as_str()].try_extract_tensor::<f32>().map_err(run)?;
        if shape.len() != 2 || shape[0] as usize != n || shape[1] as usize != self.dim {
            return Err(EncoderError::Run(format!("output shape {:?}, expected [{n}, {}]", &shape[..], self.dim)));
        }
        Ok(values.chunks_exact(self.dim).map(<[f32]>::to_vec).collect())
    }

    /// Preprocesses and embeds observations, in one batch.
    pub fn embed(&mut self, images: &[&Image]) -> Result<Vec<Vec<f32>>, EncoderError> {
        let tensors: Vec<Vec<f32>> = images.iter().map(|img| self.preprocess(img)).collect();
        self.embed_tensors(&tensors)
    }

    /// The CLIP preprocessing of `img`, reusing the plan for its size.
    pub fn preprocess(&mut self, img: &Image) -> Vec<f32> {
        let size = (img.width, img.height);
        let plan = match &mut self.preprocessor {
            Some(p) if p.size() == size => p,
            slot => slot.insert(ClipPreprocessor::new(img.width, img.height)),
        };
        plan.run(img)
    }
}

/// Embeddings by observation hash: the encoder is frozen, so an identical frame has an
/// identical embedding. Counts hits and misses.
#[derive(Debug, Default)]
pub struct EmbeddingCache {
    entries: BTreeMap<[u8; 32], Vec<f32>>,
    /// Lookups answered from the cache.
    pub hits: u64,
    /// Lookups that had to encode.
    pub misses: u64,
}

impl EmbeddingCache {
    /// The embedding of each image (hashes given), encoding only those not cached yet, in one batch.
    pub fn embed(
        &mut self,
        encoder: &mut Encoder,
        images: &[(&[u8; 32], &Image)],
    ) -> Result<Vec<Vec<f32>>, EncoderError> {
        self.embed_with(images, |todo| encoder.embed(todo))
    }

    /// [`EmbeddingCache::embed`] with any way of encoding the frames not cached yet (for
    /// example a [`super::BatchEncoder`] over all threads).
    pub fn embed_with(
        &mut self,
        images: &[(&[u8; 32], &Image)],
        encode: impl FnOnce(&[&Image]) -> Result<Vec<Vec<f32>>, EncoderError>,
    ) -> Result<Vec<Vec<f32>>, EncoderError> {
        let mut todo: Vec<(&[u8; 32], &Image)> = Vec::new();
        for &(hash, img) in images {
            if self.entries.contains_key(hash) || todo.iter().any(|(h, _)| *h == hash) {
                self.hits += 1;
            } else {
                self.misses += 1;
                todo.push((hash, img));
            }
        }
        let fresh = encode(&todo.iter().map(|(_, img)| *img).collect::<Vec<_>>())?;
        for ((hash, _), emb) in todo.into_iter().zip(fresh) {
            self.entries.insert(*hash, emb);
        }
        Ok(images.iter().map(|(h, _)| self.entries.get(*h).cloned().unwrap_or_default()).collect())
    }

    /// Fraction of lookups answered from the cache.
    pub fn hit_rate(&self) -> f64 {
        let total = self.hits + self.misses;
        if total == 0 { 0.0 } else { self.hits as f64 / total as f64 }
    }
}
