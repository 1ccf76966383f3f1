//! `vsn bench`'s training figures: the first updates of a shipped configuration on one thread
//! and on all, their env steps per second, where the time goes, the network's effective
//! GFLOP/s from its FLOP count, and the machine's FMA peak measured in the same run.

use std::fmt::Write;
use std::time::Instant;

use serde_json::{Value, json};
use vsn::train::{TrainConfig, Trainer};

/// A shipped configuration and how many of its first updates to time.
struct Recipe {
    path: &'static str,
    text: &'static str,
    updates: usize,
}

/// The S5 recipe (`goldens/s5-cpu-geodesic`) and the paper's own S5 configuration.
const RECIPES: [Recipe; 2] = [
    Recipe {
        path: "configs/s5-cpu-geodesic.toml",
        text: include_str!("../../../configs/s5-cpu-geodesic.toml"),
        updates: 3,
    },
    Recipe { path: "configs/paper-s5.toml", text: include_str!("../../../configs/paper-s5.toml"), updates: 1 },
];

/// One configuration's updates timed on one thread count.
struct Timed {
    threads: usize,
    env_steps: i64,
    /// Wall-clock seconds of the rollouts, of PPO and of writing the records.
    seconds: [f64; 3],
    /// Floating-point operations of the network: every rollout step's forward pass, and
    /// every epoch's forward and backward pass of every sample.
    flops: f64,
}

impl Timed {
    fn total(&self) -> f64 {
        self.seconds.iter().sum::<f64>().max(1e-9)
    }

    fn env_steps_per_s(&self) -> f64 {
        self.env_steps as f64 / self.total()
    }

    fn gflops(&self) -> f64 {
        self.flops / self.total() / 1e9
    }

    fn json(&self, peak: Option<f64>) -> Value {
        let t = self.total();
        json!({
            "threads": self.threads,
            "env_steps": self.env_steps,
            "seconds": t,
            "env_steps_per_s": self.env_steps_per_s(),
            "shares": {"rollout": self.seconds[0] / t, "ppo": self.seconds[1] / t, "records": self.seconds[2] / t},
            "gflops": self.gflops(),
            "peak_ratio": peak.map(|p| self.gflops() / p),
        })
    }
}

/// A recipe's figures on one thread and on all.
struct RecipeFigures {
    path: &'static str,
    updates: usize,
    mflop_per_env_step: f64,
    one: Timed,
    all: Timed,
}

/// The training section of `vsn bench`.
pub struct Training {
    /// f32 FMA peak in GFLOP/s on one thread and on all.
    peak: [Option<f64>; 2],
    threads: usize,
    recipes: Vec<RecipeFigures>,
}

/// Measures the FMA peak, then every recipe on one thread and on `threads`.
pub fn measure(threads: usize) -> anyhow::Result<Training> {
    let peak = [fma_peak(1), fma_peak(threads)];
    let mut recipes = Vec::new();
    for recipe in &RECIPES {
        let one = time_updates(recipe, 1)?;
        let all = time_updates(recipe, threads)?;
        let mflop_per_env_step = one.flops / one.env_steps.max(1) as f64 / 1e6;
        recipes.push(RecipeFigures { path: recipe.path, updates: recipe.updates, mflop_per_env_step, one, all });
    }
    Ok(Training { peak, threads, recipes })
}

impl Training {
    /// The section's keys for `vsn bench --json`.
    pub fn add_to(&self, doc: &mut Value) {
        doc["fma_peak_gflops_1_thread"] = json!(self.peak[0]);
        doc["fma_peak_gflops_all_threads"] = json!(self.peak[1]);
        for (key, r) in ["train_s5", "train_paper_s5"].into_iter().zip(&self.recipes) {
            doc[key] = json!({
                "config": r.path,
                "updates": r.updates,
                "mflop_per_env_step": r.mflop_per_env_step,
                "1_thread": r.one.json(self.peak[0]),
                "all_threads": r.all.json(self.peak[1]),
                "speedup_all_threads": r.all.env_steps_per_s() / r.one.env_steps_per_s(),
            });
        }
    }

    /// The section as text.
    pub fn write(&self, out: &mut String) -> std::fmt::Result {
        let gflops = |p: Option<f64>| p.map_or_else(|| "unmeasured (no AVX2 FMA)".to_string(), |p| format!("{p:.0}"));
        writeln!(
            out,
            "training (the FMA peak, f32 AVX2 fused multiply-adds: {} GFLOP/s on 1 thread, {} on {} threads)",
            gflops(self.peak[0]),
            gflops(self.peak[1]),
            self.threads
        )?;
        for r in &self.recipes {
            writeln!(
                out,
                "  {} ({} update{}, {} env steps, {:.1} MFLOP an env step: forward and backward of both towers, every epoch, and the rollout's forward):",
                r.path,
                r.updates,
                if r.updates == 1 { "" } else { "s" },
                r.one.env_steps,
                r.mflop_per_env_step
            )?;
            for (t, peak) in [(&r.one, self.peak[0]), (&r.all, self.peak[1])] {
                let share = peak.map_or_else(String::new, |p| format!(" ({:.0}% of the peak)", 100.0 * t.gflops() / p));
                let s = t.seconds.map(|x| 100.0 * x / t.total());
                writeln!(
                    out,
                    "    {} thread{}: {:.0} env steps/s, {:.1} GFLOP/s{share}; time: rollout {:.0}%, PPO {:.0}%, records {:.0}%",
                    t.threads,
                    if t.threads == 1 { "" } else { "s" },
                    t.env_steps_per_s(),
                    t.gflops(),
                    s[0],
                    s[1],
                    s[2]
                )?;
            }
            writeln!(
                out,
                "    {} threads: {:.2}x one thread",
                self.threads,
                r.all.env_steps_per_s() / r.one.env_steps_per_s()
            )?;
        }
        Ok(())
    }
}

/// The first `recipe.updates` updates of a fresh run of the recipe on `threads` threads, in
/// a scratch folder (records written as in any run).
fn time_updates(recipe: &Recipe, threads: usize) -> anyhow::Result<Timed> {
    let config = TrainConfig::from_toml(recipe.text, recipe.path)?;
    let scratch = std::env::temp_dir().join(format!("vsn-bench-train-{}-{threads}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
    let timed = pool.install(|| -> anyhow::Result<Timed> {
        let mut trainer = Trainer::create(&scratch, config)?;
        let [forward, backward] = trainer.net().flops();
        let epochs = trainer.config().ppo.epochs as f64;
        let mut timed = Timed { threads, env_steps: 0, seconds: [0.0; 3], flops: 0.0 };
        for _ in 0..recipe.updates {
            let before = timed.env_steps;
            timed.env_steps = trainer.step()?.env_steps;
            let steps = (timed.env_steps - before) as f64;
            timed.flops += steps * forward + epochs * steps * (forward + backward);
            let s = trainer.last_seconds();
            timed.seconds = [0, 1, 2].map(|i| timed.seconds[i] + s[i]);
        }
        Ok(timed)
    });
    let _ = std::fs::remove_dir_all(&scratch);
    timed
}

/// GFLOP/s of `threads` threads each running independent f32 AVX2 fused multiply-adds (2
/// FLOPs a lane) at once, the best of three runs of about 0.2 s; none without AVX2 and FMA.
fn fma_peak(threads: usize) -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // Calibrate the rounds to about 0.2 s on one thread.
        let start = Instant::now();
        // SAFETY: the CPU has the features the loop is compiled for.
        unsafe { fma_loop(std::hint::black_box(20_000)) };
        let per_round = start.elapsed().as_secs_f64() / 20_000.0;
        let rounds = (0.2 / per_round.max(1e-12)) as u64;
        let mut best = 0.0f64;
        for _ in 0..3 {
            let start = Instant::now();
            std::thread::scope(|s| {
                for _ in 0..threads {
                    // SAFETY: as above.
                    s.spawn(move || unsafe { fma_loop(std::hint::black_box(rounds)) });
                }
            });
            let flops = (threads as u64 * rounds * FMA_PER_ROUND * 16) as f64;
            best = best.max(flops / start.elapsed().as_secs_f64() / 1e9);
        }
        return Some(best);
    }
    let _ = threads;
    None
}

/// Fused multiply-add instructions in one round of [`fma_loop`] (eight lanes each).
const FMA_PER_ROUND: u64 = 64 * 12;

/// `rounds` rounds of 64 × 12 independent 8-lane FMAs (twelve accumulators hide the FMA
/// latency), kept from being optimised away.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn fma_loop(rounds: u64) {
    use std::arch::x86_64::{_mm256_fmadd_ps, _mm256_set1_ps};
    let (a, b) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
    let mut acc = [_mm256_set1_ps(1.0); 12];
    for _ in 0..rounds {
        for _ in 0..64 {
            for x in acc.iter_mut() {
                *x = _mm256_fmadd_ps(*x, a, b);
            }
        }
        acc = std::hint::black_box(acc);
    }
    std::hint::black_box(acc);
}
