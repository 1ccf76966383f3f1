//! Encoding many observations at once over all threads: frames are preprocessed in parallel,
//! then encoded in fixed-size chunks, each by one of several encoder sessions (one per thread,
//! each with one intra-op thread). Every embedding depends only on its own frame — batched
//! inference equals one-by-one inference bit for bit — so the results do not depend on the
//! number of threads or on which session encoded which chunk.

use std::sync::Mutex;

use rayon::prelude::*;

use super::encoder::{Encoder, EncoderError};
use super::preprocess::ClipPreprocessor;
use crate::render::Image;

/// Frames per inference call.
pub const CHUNK: usize = 16;

/// Several sessions of one frozen encoder, used together.
pub struct BatchEncoder {
    sessions: Vec<Mutex<Encoder>>,
    plan: ClipPreprocessor,
    dim: usize,
}

impl std::fmt::Debug for BatchEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BatchEncoder").field("sessions", &self.sessions.len()).field("dim", &self.dim).finish()
    }
}

impl BatchEncoder {
    /// `sessions` sessions made by `make` (at least one), for frames of `width × height`.
    pub fn new(
        make: impl Fn() -> Result<Encoder, EncoderError>,
        sessions: usize,
        (width, height): (usize, usize),
    ) -> Result<Self, EncoderError> {
        let sessions: Vec<Mutex<Encoder>> =
            (0..sessions.max(1)).map(|_| make().map(Mutex::new)).collect::<Result<_, _>>()?;
        let dim = sessions[0].lock().map_or(0, |e| e.dim());
        Ok(BatchEncoder { sessions, plan: ClipPreprocessor::new(width, height), dim })
    }

    /// The embedding dimension.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// The CLIP preprocessing of every frame, in parallel.
    pub fn preprocess(&self, images: &[&Image]) -> Vec<Vec<f32>> {
        images
            .par_iter()
            .map(|img| {
                if (img.width, img.height) == self.plan.size() {
                    self.plan.run(img)
                } else {
                    ClipPreprocessor::new(img.width, img.height).run(img)
                }
            })
            .collect()
    }

    /// The embeddings of preprocessed tensors, in order, encoded in chunks of [`CHUNK`] in
    /// parallel.
    pub fn encode(&self, tensors: &[Vec<f32>]) -> Result<Vec<Vec<f32>>, EncoderError> {
        let chunks: Vec<Vec<Vec<f32>>> = tensors
            .par_chunks(CHUNK)
            .map(|chunk| {
                let slot = rayon::current_thread_index().unwrap_or(0) % self.sessions.len();
                let mut session = self.sessions[slot].lock().unwrap_or_else(|poisoned| poisoned.into_inner());
                session.embed_tensors(chunk)
            })
            .collect::<Result<_, _>>()?;
        Ok(chunks.into_iter().flatten().collect())
    }

    /// Preprocesses and encodes every frame.
    pub fn embed(&self, images: &[&Image]) -> Result<Vec<Vec<f32>>, EncoderError> {
        self.encode(&self.preprocess(images))
    }
}
