//! The engine's throughput harness: env-steps per second of the engine alone, the stepping
//! loop in Rust (no Python per step), default physics (10 RK4 substeps per step), constant
//! mid-range commands, autoresets included.
//!
//! `cargo run --release -p env-core --bin throughput -- [model] [num_envs] [threads] [steps]`
//! prints one line `<model> car, N = <n>, <threads> threads: <rate> env-steps/s`;
//! `python -m benches.throughput` runs it for its "Rust engine alone" column.
//!
//! `throughput --realism ...` steps with every realism option on: measurement noise on the five
//! sensor signals of every corner, a delay of 2 control steps, the asymmetric damper and a
//! randomised payload and tyre stiffness (the realism issue's throughput target is against the
//! default, same run); with `--mr` the MR damper in place of the asymmetric one. Each option
//! alone: `--noise`, `--delay`, `--asymmetric`, `--mr`, `--randomised` (they combine).
//!
//! `throughput --ops [model]` prints instead the floating-point operations per sub-environment
//! and physics substep: a first line `substeps <n>` (physics substeps per control step), then
//! one line per phase `<ops> <fusable> <phase>` and a last line `<ops> <fusable> total` (see
//! `env_core::env::roofline`), for the report's compute bound.

use env_core::{
    AutoresetMode, EngineBuffers, EnvConfig, EnvKind, ModelKind, Result, SENSOR_SIGNALS, Seeds,
    Value, new_engine,
};

/// Step `n_envs` sub-environments of `config` over `threads` threads for `steps` control steps
/// and return env-steps per second.
fn engine_throughput(
    config: &EnvConfig,
    n_envs: usize,
    threads: usize,
    steps: usize,
) -> Result<f64> {
    let mut engine = new_engine(config.clone(), n_envs, threads, 0)?;
    let mut buffers = EngineBuffers::new(config, n_envs);
    engine.reset(Seeds::Base(0), None, &mut buffers.obs)?;
    let w = config.n_dampers();
    let actions: Vec<f32> = (0..n_envs)
        .flat_map(|_| {
            (0..w).map(|k| {
                let (low, high) = config.options.command_range(&config.params, k);
                if config.normalize_actions {
                    0.0
                } else {
                    (0.5 * (low + high)) as f32
                }
            })
        })
        .collect();
    // Warm up the pool and the caches.
    for _ in 0..3 {
        engine.step(&actions, buffers.step_buffers())?;
    }
    let start = std::time::Instant::now();
    for _ in 0..steps {
        engine.step(&actions, buffers.step_buffers())?;
    }
    Ok((steps * n_envs) as f64 / start.elapsed().as_secs_f64())
}

/// The realism options the harness can switch on, each by its flag (`--noise`, ...).
const OPTIONS: [&str; 5] = ["noise", "delay", "asymmetric", "mr", "randomised"];

/// The keywords of the realism option `option` (one of [`OPTIONS`]).
fn option_keywords(option: &str) -> Vec<(String, Value)> {
    match option {
        "noise" => {
            let noise = SENSOR_SIGNALS
                .iter()
                .map(|(signal, _, _)| (signal.to_string(), 1e-3))
                .collect();
            vec![("observation_noise".to_string(), Value::Map(noise))]
        }
        "delay" => vec![("observation_delay".to_string(), Value::Int(2))],
        "asymmetric" | "mr" => vec![("damper_model".to_string(), Value::Str(option.to_string()))],
        "randomised" => vec![(
            "param_ranges".to_string(),
            Value::MapOfFloats(vec![
                ("payload".to_string(), vec![0.0, 100.0]),
                ("tire_stiffness".to_string(), vec![0.9, 1.1]),
            ]),
        )],
        _ => unreachable!("an option of OPTIONS"),
    }
}

fn main() {
    let mut args: Vec<String> = std::env::args().collect();
    let ops = args.iter().any(|a| a == "--ops");
    let flag = |name: &str| args.iter().any(|a| a == &format!("--{name}"));
    let realism = flag("realism");
    let mr = flag("mr");
    // --realism: every option, the MR damper in place of the asymmetric one with --mr.
    let chosen: Vec<&str> = OPTIONS
        .into_iter()
        .filter(|o| flag(o) || (realism && (*o != "asymmetric" || !mr) && *o != "mr"))
        .collect();
    let keywords: Vec<(String, Value)> = chosen.iter().flat_map(|o| option_keywords(o)).collect();
    args.retain(|a| !a.starts_with("--"));
    let model = ModelKind::parse(args.get(1).map(String::as_str).unwrap_or("half")).expect("model");
    let n: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1024);
    let threads: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(2);
    let steps: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(200);
    let config =
        EnvConfig::from_keywords(model, EnvKind::Vector, keywords, AutoresetMode::NextStep)
            .expect("config")
            .config;
    if ops {
        println!("substeps {}", config.substeps);
        let engine = new_engine(config, 1, 1, 0).expect("engine");
        let counts = engine.operation_counts();
        for c in &counts {
            println!("{:.2} {:.2} {}", c.ops, c.fusable, c.phase);
        }
        let total = |f: fn(&env_core::PhaseCount) -> f64| counts.iter().map(f).sum::<f64>();
        println!("{:.2} {:.2} total", total(|c| c.ops), total(|c| c.fusable));
        return;
    }
    let rate = engine_throughput(&config, n, threads, steps).expect("run");
    println!(
        "{} car, N = {n}, {threads} threads: {rate:.0} env-steps/s",
        model.name()
    );
}
