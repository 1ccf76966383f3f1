//! Exports: runs and checkpoints written in other tools' formats. A LeRobot v3.0 dataset and a
//! Rerun recording from a verified run of any task, and (`onnx`) a training checkpoint's actor as an ONNX
//! policy that `vsn eval --policy` and any ONNX runtime run.

mod lerobot;
#[cfg(feature = "train")]
mod onnx;
#[cfg(feature = "rerun")]
mod rerun;

pub use lerobot::{LEROBOT_VERSION, export_lerobot};
#[cfg(feature = "train")]
pub use onnx::{OnnxExport, export_onnx};
#[cfg(feature = "rerun")]
pub use rerun::{RERUN_VERSION, RerunExport, RrdSummary, export_rerun, read_rrd};
