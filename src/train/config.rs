//! A training run's configuration (`configs/*.toml`, resolved into `train.json`): the task (a
//! maze `[task]` or a house `[house]`), the network, exploration and PPO's settings, each value
//! checked against its accepted range.

use serde::{Deserialize, Serialize};

use super::{EpsilonSchedule, PpoConfig, RatioOf, TrainError};
use crate::agent::{Features, PolicyShape, PooledPixels, Selection};
use crate::env::{MazeConfig, RewardKind, default_max_steps};
use crate::house::{GOAL_CATEGORIES, HouseSetName};
use crate::objectnav::{ObjectNavConfig, StopRule};
use crate::render::RenderSettings;

/// The maze task trained on (a `vsn`-profile maze stream per env).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskConfig {
    /// Rooms per side.
    pub size: usize,
    /// Reward name: distance, geodesic or navigation.
    #[serde(default = "default_reward")]
    pub reward: String,
    /// Forward step, metres.
    #[serde(default = "default_forward")]
    pub forward_step: f64,
    /// Turn step, degrees.
    #[serde(default = "default_turn")]
    pub turn_step: f64,
    /// Step limit [default: the paper's for the size].
    #[serde(default)]
    pub max_steps: Option<usize>,
    /// Observation size `[width, height]`.
    #[serde(default = "default_observe")]
    pub observe: [usize; 2],
}

/// The house task trained on (`[house]`): ObjectNav in a new generated house every episode, or
/// from random starts in `house-one`'s house, with Habitat's dynamics and pyRIL's reward
/// ([`ObjectNavConfig`]'s defaults for the rest).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HouseTaskConfig {
    /// What to find: `chair` (episodes as `house-chair` draws them) or `multi` (one of the six
    /// goal categories present, as `house-multi`).
    #[serde(default = "default_goals")]
    pub goals: String,
    /// Where episodes play: `fresh` (a new generated house every episode, never a test house)
    /// or `one` (`house-one`'s house from random starts, the paper's one-scene protocol).
    #[serde(default = "default_houses", skip_serializing_if = "is_fresh")]
    pub houses: String,
    /// How success is decided: `oracle` (5 actions, success within the success distance) or
    /// `action` (6 actions with STOP).
    #[serde(default = "default_stop")]
    pub stop: String,
    /// Step limit (the paper: 500).
    #[serde(default = "default_house_steps")]
    pub max_steps: usize,
    /// Success distance to the nearest view point, metres (pyRIL 0.2).
    #[serde(default = "default_success_distance")]
    pub success_distance: f64,
    /// Observation size `[width, height]` (the paper: 224x224).
    #[serde(default = "default_house_observe")]
    pub observe: [usize; 2],
}

fn default_goals() -> String {
    "chair".to_string()
}
fn default_houses() -> String {
    "fresh".to_string()
}
fn is_fresh(houses: &str) -> bool {
    houses == "fresh"
}
fn default_stop() -> String {
    "oracle".to_string()
}
fn default_house_steps() -> usize {
    500
}
fn default_success_distance() -> f64 {
    0.2
}
fn default_house_observe() -> [usize; 2] {
    [224, 224]
}

impl HouseTaskConfig {
    /// The episodes' goal rule, as the test set of the same rule draws them (`house-one`'s for
    /// `houses = "one"`).
    pub fn goal_rule(&self) -> Result<HouseSetName, TrainError> {
        match (self.goals.as_str(), self.houses.as_str()) {
            ("chair", "fresh") => Ok(HouseSetName::Chair),
            ("multi", "fresh") => Ok(HouseSetName::Multi),
            ("chair", "one") => Ok(HouseSetName::One),
            ("multi", "one") => Err(TrainError::Config(
                "house.goals = 'multi' with houses = 'one' (accepted: goals = 'chair', house-one's task)".into(),
            )),
            (_, "fresh" | "one") => {
                Err(TrainError::Config(format!("house.goals = '{}' (accepted: chair, multi)", self.goals)))
            }
            (_, other) => Err(TrainError::Config(format!("house.houses = '{other}' (accepted: fresh, one)"))),
        }
    }

    /// The task's settings.
    pub fn objectnav(&self) -> Result<ObjectNavConfig, TrainError> {
        let stop = StopRule::parse(&self.stop).map_err(|e| TrainError::Config(format!("house.stop: {e}")))?;
        let config = ObjectNavConfig {
            max_steps: self.max_steps,
            success_distance: self.success_distance,
            stop,
            observation: Some(self.observe),
            ..ObjectNavConfig::default()
        };
        config.validate().map_err(|e| TrainError::Config(format!("[house]: {e}")))?;
        Ok(config)
    }
}

fn default_reward() -> String {
    "distance".to_string()
}
fn default_forward() -> f64 {
    0.7
}
fn default_turn() -> f64 {
    45.0
}
fn default_observe() -> [usize; 2] {
    [80, 60]
}

/// A training run's configuration (a TOML file; see `configs/`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Root seed.
    pub seed: u64,
    /// The maze task (`[task]`); a run has this or `[house]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<TaskConfig>,
    /// The house task (`[house]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub house: Option<HouseTaskConfig>,
    /// Observation features: `pool:COLSxROWS`, or `encoder:MODEL` (an ONNX encoder file such as
    /// an exported CLIP RN50, or `builtin:tiny`) after the CLIP preprocessing.
    #[serde(default = "default_features")]
    pub features: String,
    /// Observations per input sequence (the paper: 10).
    #[serde(default = "default_n_stack")]
    pub n_stack: usize,
    /// LSTM and dense width (the paper: 128).
    #[serde(default = "default_hidden")]
    pub hidden: usize,
    /// Action selection while training: egreedy, egreedy-sample, sample, argmax or random
    /// (ε from `epsilon`).
    #[serde(default = "default_selection")]
    pub selection: String,
    /// The ε schedule.
    #[serde(default = "default_epsilon")]
    pub epsilon: EpsilonSchedule,
    /// PPO's settings.
    #[serde(default)]
    pub ppo: PpoConfig,
    /// Environments stepping together.
    #[serde(default = "default_envs")]
    pub envs: usize,
    /// Steps collected per update, at least, in whole episodes (the paper: 5000).
    #[serde(default = "default_steps_per_update")]
    pub steps_per_update: usize,
    /// Updates to run.
    pub updates: usize,
    /// A checkpoint every this many updates (and after the last).
    #[serde(default = "default_checkpoint_every")]
    pub checkpoint_every: usize,
    /// Record every env step (`steps/`, `log/`); off only to save disk.
    #[serde(default = "default_record_steps")]
    pub record_steps: bool,
}

fn default_record_steps() -> bool {
    true
}

fn default_features() -> String {
    "pool:8x6".to_string()
}
fn default_n_stack() -> usize {
    10
}
fn default_hidden() -> usize {
    128
}
fn default_selection() -> String {
    "egreedy".to_string()
}
fn default_epsilon() -> EpsilonSchedule {
    EpsilonSchedule { start: 1.0, decay: 0.97, floor: 0.2 }
}
fn default_envs() -> usize {
    8
}
fn default_steps_per_update() -> usize {
    5000
}
fn default_checkpoint_every() -> usize {
    10
}

impl TrainConfig {
    /// The configuration without its seed: what runs of one recipe over several seeds share
    /// (`vsn table` and `vsn report` group runs by it).
    pub fn recipe(&self) -> serde_json::Value {
        let mut config = serde_json::to_value(self).unwrap_or_default();
        if let Some(fields) = config.as_object_mut() {
            fields.remove("seed");
        }
        config
    }

    /// Parses a TOML configuration; an error names the line (quoted) as well as what is wrong.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, TrainError> {
        let config: TrainConfig = toml::from_str(text).map_err(|e| {
            let at = e.span().map(|span| line_at(text, span.start)).unwrap_or_default();
            TrainError::Config(format!("{origin}{at}: {}", e.message()))
        })?;
        if let Some(invalid) = config.first_out_of_range() {
            let at = value_start(text, invalid.field).map(|start| line_at(text, start)).unwrap_or_default();
            return Err(TrainError::Config(format!("{origin}{at}: {}", invalid.message)));
        }
        config.check_choices()?;
        Ok(config)
    }

    /// Checks every value, naming the first that cannot run.
    pub fn check(&self) -> Result<(), TrainError> {
        if let Some(invalid) = self.first_out_of_range() {
            return Err(TrainError::Config(invalid.message));
        }
        self.check_choices()
    }

    /// Checks the named choices (task, features, selection, ratio) of a configuration whose
    /// numbers are in range.
    fn check_choices(&self) -> Result<(), TrainError> {
        self.one_task()?;
        match &self.house {
            Some(house) => {
                house.goal_rule()?;
                house.objectnav()?;
            }
            None => self.maze()?.validate()?,
        }
        if PooledPixels::parse(&self.features).is_none() && !self.features.starts_with("encoder:") {
            return Err(TrainError::Config(format!(
                "features = '{}' (accepted: {})",
                self.features,
                crate::agent::FEATURES_ACCEPTED
            )));
        }
        self.selection(1.0)?;
        if self.ppo.ratio == RatioOf::Behaviour && self.selection == "egreedy" {
            return Err(TrainError::Config("ppo.ratio = \"behaviour\" needs a selection that samples from the policy (accepted: egreedy-sample, sample)".to_string()));
        }
        Ok(())
    }

    /// The first numeric field outside its accepted range (NaN and infinities are outside every
    /// range).
    fn first_out_of_range(&self) -> Option<OutOfRange> {
        let (p, e) = (&self.ppo, &self.epsilon);
        let unit_open = |v: f64| v > 0.0 && v <= 1.0;
        let unit = |v: f64| (0.0..=1.0).contains(&v);
        let mut reals: Vec<RealRange> = Vec::new();
        let mut counts: Vec<(&'static str, usize, std::ops::RangeInclusive<usize>)> = Vec::new();
        if let Some(t) = &self.task {
            reals.extend([
                ("task.forward_step", t.forward_step, &|v| v > 0.0 && v <= 10.0, "greater than 0, at most 10 (metres)"),
                ("task.turn_step", t.turn_step, &|v| v > 0.0 && v <= 180.0, "greater than 0, at most 180 (degrees)"),
            ] as [RealRange; 2]);
            counts.extend([
                ("task.size", t.size, crate::world::MIN_SIZE..=crate::world::MAX_SIZE),
                ("task.max_steps", t.max_steps.unwrap_or(1), 1..=1_000_000),
            ]);
        }
        if let Some(h) = &self.house {
            reals.push((
                "house.success_distance",
                h.success_distance,
                &|v| v > 0.0 && v <= 5.0,
                "greater than 0, at most 5 (metres)",
            ));
            counts.push(("house.max_steps", h.max_steps, 1..=100_000));
        }
        let observe = self.observe();
        reals.extend([
            ("ppo.gamma", p.gamma, &unit_open, "greater than 0, at most 1"),
            ("ppo.lambda", p.lambda, &unit, "0 to 1"),
            ("ppo.clip", p.clip, &|v| v > 0.0 && v < 1.0, "greater than 0, less than 1"),
            ("ppo.actor_lr", p.actor_lr, &unit_open, "greater than 0, at most 1"),
            ("ppo.critic_lr", p.critic_lr, &unit_open, "greater than 0, at most 1"),
            ("ppo.entropy", p.entropy, &unit, "0 to 1"),
            ("epsilon.start", e.start, &unit, "0 to 1"),
            ("epsilon.decay", e.decay, &unit, "0 to 1"),
            ("epsilon.floor", e.floor, &unit, "0 to 1"),
        ] as [RealRange; 9]);
        if let Some(t) = p.target_kl {
            reals.push(("ppo.target_kl", t, &|v| v > 0.0 && v <= 10.0, "greater than 0, at most 10"));
        }
        let observe_field = if self.house.is_some() { "house.observe" } else { "task.observe" };
        counts.extend([
            (observe_field, observe[0].min(observe[1]), 1..=4096),
            (observe_field, observe[0].max(observe[1]), 1..=4096),
            ("n_stack", self.n_stack, 1..=64),
            ("hidden", self.hidden, 1..=1024),
            ("envs", self.envs, 1..=2048),
            ("steps_per_update", self.steps_per_update, 1..=10_000_000),
            ("updates", self.updates, 1..=1_000_000),
            ("checkpoint_every", self.checkpoint_every, 1..=1_000_000),
            ("ppo.epochs", p.epochs, 1..=1000),
            ("ppo.minibatch", p.minibatch, 1..=1_000_000),
        ]);
        let real = reals.iter().find(|(_, v, ok, _)| !ok(*v)).map(|&(field, v, _, accepted)| OutOfRange {
            field,
            message: format!("{field} = {v} (accepted: {accepted})"),
        });
        real.or_else(|| {
            counts.iter().find(|(_, v, range)| !range.contains(v)).map(|(field, v, range)| OutOfRange {
                field,
                message: match *field {
                    "task.observe" | "house.observe" => format!("{field} = {observe:?} (accepted: each 1 to 4096)"),
                    _ => format!("{field} = {v} (accepted: {} to {})", range.start(), range.end()),
                },
            })
        })
    }

    /// Checks that the configuration names exactly one task.
    fn one_task(&self) -> Result<(), TrainError> {
        match (&self.task, &self.house) {
            (Some(_), None) | (None, Some(_)) => Ok(()),
            (None, None) => Err(TrainError::Config(
                "no task: the configuration needs a [task] table (a maze) or a [house] table (accepted: one of them)"
                    .to_string(),
            )),
            (Some(_), Some(_)) => {
                Err(TrainError::Config("both [task] (a maze) and [house] are set (accepted: one of them)".to_string()))
            }
        }
    }

    /// The observation size of the task.
    pub fn observe(&self) -> [usize; 2] {
        match (&self.house, &self.task) {
            (Some(h), _) => h.observe,
            (None, Some(t)) => t.observe,
            (None, None) => default_observe(),
        }
    }

    /// The maze task (an error for a house run).
    pub fn maze(&self) -> Result<MazeConfig, TrainError> {
        let t = self.task.as_ref().ok_or_else(|| TrainError::Config("the run trains on houses, not mazes".into()))?;
        if !(crate::world::MIN_SIZE..=crate::world::MAX_SIZE).contains(&t.size) {
            return Err(TrainError::Config(format!(
                "task.size = {} (accepted: {} to {})",
                t.size,
                crate::world::MIN_SIZE,
                crate::world::MAX_SIZE
            )));
        }
        Ok(MazeConfig {
            size: t.size,
            forward_step: t.forward_step,
            turn_step: t.turn_step,
            max_steps: t.max_steps.unwrap_or_else(|| default_max_steps(t.size)),
            reward: RewardKind::parse(&t.reward).map_err(|e| TrainError::Config(format!("task.reward: {e}")))?,
            observation: Some(RenderSettings::sized(t.observe[0], t.observe[1])),
        })
    }

    /// The observation features, opened (an encoder's sessions are made here).
    pub fn features(&self) -> Result<Features, TrainError> {
        let [w, h] = self.observe();
        Features::open(&self.features, (w, h)).map_err(|e| TrainError::Config(format!("features: {e}")))
    }

    /// The SHA-256 of the features' encoder model, if they have one.
    pub(super) fn features_sha256(&self) -> Result<Option<String>, TrainError> {
        self.features
            .strip_prefix("encoder:")
            .map(|model| crate::agent::model_sha256(model).map_err(|e| TrainError::Config(format!("features: {e}"))))
            .transpose()
    }

    /// The action selection with ε = `eps`.
    pub fn selection(&self, eps: f64) -> Result<Selection, TrainError> {
        let name = match self.selection.as_str() {
            s @ ("egreedy" | "egreedy-sample") => format!("{s}:{eps}"),
            s => s.to_string(),
        };
        Selection::parse(&name).map_err(|e| TrainError::Config(e.to_string()))
    }

    /// The network's shape over `features`: in a house, each observation's features are
    /// followed by the goal category's one-hot (six values), and the actions are the stop
    /// rule's 5 or 6.
    pub fn shape(&self, features: &Features) -> PolicyShape {
        let (goal, actions) = match &self.house {
            Some(h) => (GOAL_CATEGORIES.len(), StopRule::parse(&h.stop).map_or(5, StopRule::action_count)),
            None => (0, 3),
        };
        PolicyShape { input: features.dim() + goal, n_stack: self.n_stack, hidden: self.hidden, actions }
    }
}

/// A real-valued field's check: its TOML path, its value, whether the value is accepted, and
/// what is accepted (in words).
type RealRange<'a> = (&'static str, f64, &'a dyn Fn(f64) -> bool, &'static str);

/// A field of the configuration outside its accepted range.
struct OutOfRange {
    /// The field's TOML path, e.g. `ppo.actor_lr`.
    field: &'static str,
    /// What is wrong and what is accepted.
    message: String,
}

/// `:LINE ('the line')` for the byte offset `start` of `text`.
fn line_at(text: &str, start: usize) -> String {
    let line = text[..start.min(text.len())].matches('\n').count();
    format!(":{} ('{}')", line + 1, text.lines().nth(line).unwrap_or_default().trim())
}

/// Where the value of the dotted `field` starts in the TOML `text`, if the text sets it.
fn value_start(text: &str, field: &str) -> Option<usize> {
    let document = toml::de::DeTable::parse(text).ok()?;
    let mut table = document.get_ref();
    let mut keys = field.split('.').peekable();
    while let Some(key) = keys.next() {
        let value = table.get(key)?;
        if keys.peek().is_none() {
            return Some(value.span().start);
        }
        match value.get_ref() {
            toml::de::DeValue::Table(inner) => table = inner,
            _ => return None,
        }
    }
    None
}
