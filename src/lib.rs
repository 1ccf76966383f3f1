//! `vsn`: the maze benchmark of "Towards Clear Evaluation of Robotic Visual Semantic
//! Navigation", made deterministic, replayable and fast.
//!
//! The flow runs one way: [`seed`] → [`world`] → [`sim`] → [`env`] → [`agent`] / [`eval`] →
//! [`record`] → [`replay`], [`report`] and [`export`].

pub mod agent;
pub mod env;
pub mod eval;
pub mod export;
pub mod hash;
pub mod house;
pub mod limits;
pub mod objectnav;
pub mod output;
pub mod record;
pub mod render;
pub mod replay;
pub mod report;
pub mod scene;
pub mod seed;
pub mod sim;
pub mod stats;
pub mod task;
#[cfg(feature = "train")]
pub mod train;
pub mod world;
