//! Engine tests: thread and chunk invariance, autoreset modes, invalid actions, snapshots,
//! non-finite states, hostile configurations.

use super::*;
use crate::error::Result;
use crate::keywords::{self as config, EnvKind};
use crate::real::Real;
use crate::vehicle::ModelKind;

type Buffers = EngineBuffers;

impl EngineBuffers {
    fn step(&mut self, engine: &mut AnyEngine, actions: &[f32]) -> Result<()> {
        engine.step(actions, self.step_buffers())
    }
}

fn make_engine(config: EnvConfig, n: usize, threads: usize, entropy: u64) -> AnyEngine {
    new_engine(config, n, threads, entropy).unwrap()
}

fn settings(extra: Vec<(String, config::Value)>, mode: AutoresetMode) -> EnvConfig {
    let mut kw = vec![
        ("episode_duration".to_string(), config::Value::Float(0.3)),
        (
            "road_class_choices".to_string(),
            config::Value::Strs(vec!["B".into(), "D".into()]),
        ),
        (
            "speed_kmh_range".to_string(),
            config::Value::Floats(vec![40.0, 90.0]),
        ),
    ];
    kw.extend(extra);
    EnvConfig::from_keywords(ModelKind::Half, EnvKind::Vector, kw, mode)
        .unwrap()
        .config
}

/// Actions that depend on the step and the sub-environment index, within and beyond bounds
/// (of a damper's coefficient, N*s/m).
fn actions(n: usize, step: usize) -> Vec<f32> {
    scaled_actions(n, step, 1.0)
}

/// [`actions`] times `scale` (1e-3 for the MR damper's voltage: 0 to 4 V).
fn scaled_actions(n: usize, step: usize, scale: f32) -> Vec<f32> {
    (0..2 * n)
        .map(|k| ((k * 7919 + step * 104_729) % 4000) as f32 * scale)
        .collect()
}

/// The MR damper's settings.
fn mr() -> Vec<(String, config::Value)> {
    vec![("damper_model".to_string(), config::Value::Str("mr".into()))]
}

fn scaled_rollout(
    config: &EnvConfig,
    n: usize,
    threads: usize,
    steps: usize,
    scale: f32,
) -> Vec<(Vec<f32>, Vec<f64>, Vec<bool>, Vec<bool>)> {
    let mut engine = make_engine(config.clone(), n, threads, 99);
    let mut b = Buffers::new(config, n);
    engine.reset(Seeds::Base(1000), None, &mut b.obs).unwrap();
    let mut out = vec![(b.obs.clone(), vec![], vec![], vec![])];
    for step in 0..steps {
        b.step(&mut engine, &scaled_actions(n, step, scale))
            .unwrap();
        out.push((
            b.obs.clone(),
            b.reward.clone(),
            b.terminated.clone(),
            b.truncated.clone(),
        ));
    }
    out
}

#[test]
fn results_do_not_depend_on_threads_or_chunking() {
    check_thread_and_chunk_invariance(vec![], 1.0);
}

#[test]
fn results_do_not_depend_on_threads_or_chunking_with_the_mr_damper() {
    check_thread_and_chunk_invariance(mr(), 1e-3);
}

fn check_thread_and_chunk_invariance(extra: Vec<(String, config::Value)>, scale: f32) {
    let config = settings(extra, AutoresetMode::NextStep);
    let n = 9; // two full chunks and a partial one
    let one = scaled_rollout(&config, n, 1, 70, scale);
    for threads in [2, 4] {
        assert_eq!(
            one,
            scaled_rollout(&config, n, threads, 70, scale),
            "{threads} threads"
        );
    }
    // Sub-environment i of the batch is the single environment seeded 1000 + i.
    let obs_dim = config.obs_dim();
    for i in [0, 4, 8] {
        let mut single = make_engine(config.clone(), 1, 1, 5);
        let mut b = Buffers::new(&config, 1);
        single
            .reset(Seeds::Base(1000 + i as u64), None, &mut b.obs)
            .unwrap();
        assert_eq!(b.obs[..], one[0].0[i * obs_dim..(i + 1) * obs_dim]);
        for step in 0..70 {
            let a = scaled_actions(n, step, scale);
            b.step(&mut single, &a[2 * i..2 * i + 2]).unwrap();
            let (obs, reward, terminated, truncated) = &one[step + 1];
            assert_eq!(
                b.obs[..],
                obs[i * obs_dim..(i + 1) * obs_dim],
                "env {i} step {step}"
            );
            assert_eq!(b.reward[0].to_bits(), reward[i].to_bits());
            assert_eq!(
                (b.terminated[0], b.truncated[0]),
                (terminated[i], truncated[i])
            );
            if b.terminated[0] || b.truncated[0] {
                // A single env is reset by its user; NEXT_STEP does the same one step later.
                single.reset(Seeds::Continue, None, &mut b.obs).unwrap();
                let (next_obs, next_reward, ..) = &one[step + 2];
                assert_eq!(b.obs[..], next_obs[i * obs_dim..(i + 1) * obs_dim]);
                assert_eq!(next_reward[i], 0.0);
                break;
            }
        }
    }
}

/// Every parameter `param_ranges` draws, over wide ranges.
fn randomised() -> Vec<(String, config::Value)> {
    vec![(
        "param_ranges".to_string(),
        config::Value::MapOfFloats(vec![
            ("payload".into(), vec![0.0, 150.0]),
            ("payload_position".into(), vec![-0.3, 0.6]),
            ("spring_stiffness".into(), vec![0.9, 1.1]),
            ("tire_stiffness".into(), vec![0.8, 1.2]),
            ("unsprung_mass".into(), vec![0.8, 1.2]),
        ]),
    )]
}

#[test]
fn results_do_not_depend_on_threads_or_chunking_with_randomised_vehicles() {
    check_thread_and_chunk_invariance(randomised(), 1.0);
    let mut mr_randomised = randomised();
    mr_randomised.extend(mr());
    check_thread_and_chunk_invariance(mr_randomised, 1e-3);
}

/// Measurement noise on every sensor signal (an odd number of noisy entries, so that a
/// generator word's second deviate goes unused) and a delay of 2 control steps.
fn sensors() -> Vec<(String, config::Value)> {
    vec![
        (
            "observation_noise".to_string(),
            config::Value::Map(vec![
                ("body_acc".into(), 0.3),
                ("stroke_velocity".into(), 0.02),
                ("stroke_rear".into(), 1e-3),
            ]),
        ),
        ("observation_delay".to_string(), config::Value::Int(2)),
    ]
}

#[test]
fn results_do_not_depend_on_threads_or_chunking_with_sensor_noise_and_delay() {
    check_thread_and_chunk_invariance(sensors(), 1.0);
}

#[test]
fn a_restored_engine_with_sensor_noise_and_delay_continues_bit_identically() {
    check_restore(sensors(), 1.0);
}

#[test]
fn a_restored_engine_with_randomised_vehicles_continues_bit_identically() {
    check_restore(randomised(), 1.0);
}

/// Each sub-environment drives its own drawn vehicle, reported with its episode; a seed names
/// the same road with and without randomisation.
#[test]
fn randomised_vehicles_differ_per_lane_and_keep_the_road_of_their_seed() {
    let config = settings(randomised(), AutoresetMode::NextStep);
    let n = 6;
    let mut engine = Engine::<2, 8>::new(config.clone(), n, 1, 0).unwrap();
    let mut b = Buffers::new(&config, n);
    engine.reset(Seeds::Base(7), None, &mut b.obs).unwrap();
    let masses: Vec<f64> = (0..n)
        .map(|i| 1.0 / engine.chunks[0].vehicle.inv_sprung_mass.lane(i))
        .collect();
    let nominal = config.params.sprung_mass;
    for (i, mass) in masses.iter().enumerate() {
        let draws = engine.parameter_draws(i);
        assert_eq!(draws.len(), 5);
        assert!((mass - nominal - draws[0]).abs() < 1e-9, "lane {i}");
    }
    assert!(masses.windows(2).all(|m| m[0] != m[1]));
    let plain = settings(vec![], AutoresetMode::NextStep);
    let mut reference = Engine::<2, 8>::new(plain.clone(), n, 1, 0).unwrap();
    let mut c = Buffers::new(&plain, n);
    reference.reset(Seeds::Base(7), None, &mut c.obs).unwrap();
    let offsets: Vec<f64> = (0..50).map(|k| k as f64 * 0.3).collect();
    for i in 0..n {
        assert_eq!(
            engine.road_around(i, &offsets),
            reference.road_around(i, &offsets)
        );
    }
    // The episode's values end with its draws.
    let names = config.info_names();
    let first = names.iter().position(|n| n == "param_payload").unwrap();
    assert_eq!(names.len(), first + 5);
    let draws: Vec<Vec<f64>> = (0..n).map(|i| engine.parameter_draws(i).to_vec()).collect();
    for step in 0..config.episode_steps {
        engine.step(&actions(n, step), b.step_buffers()).unwrap();
    }
    let width = names.len();
    for i in 0..n {
        assert!(b.info_mask[i]);
        assert_eq!(b.info[i * width + first..(i + 1) * width], draws[i][..]);
    }
}

#[test]
fn next_step_autoreset_and_episode_info() {
    let config = settings(vec![], AutoresetMode::NextStep);
    let names = config.info_names();
    let mut engine = make_engine(config.clone(), 3, 1, 0);
    let mut b = Buffers::new(&config, 3);
    engine.reset(Seeds::Base(0), None, &mut b.obs).unwrap();
    for step in 0..30 {
        b.step(&mut engine, &actions(3, step)).unwrap();
        assert_eq!(b.truncated.iter().all(|t| *t), step == 29);
        assert_eq!(b.info_mask.iter().all(|m| *m), step == 29);
    }
    let length = names.iter().position(|n| n == "episode_length").unwrap();
    assert_eq!(b.info[length], 30.0);
    let ret = names.iter().position(|n| n == "episode_return").unwrap();
    assert!(b.info[ret] < 0.0);
    b.step(&mut engine, &actions(3, 30)).unwrap();
    assert!(b.reward.iter().all(|r| *r == 0.0) && !b.truncated[0] && !b.info_mask[0]);
    b.step(&mut engine, &actions(3, 31)).unwrap();
    assert!(b.reward.iter().all(|r| *r < 0.0));
}

#[test]
fn same_step_autoreset_reports_the_final_observation() {
    let next = settings(vec![], AutoresetMode::NextStep);
    let same = settings(vec![], AutoresetMode::SameStep);
    let (mut a, mut b) = (
        make_engine(next.clone(), 2, 1, 0),
        make_engine(same.clone(), 2, 1, 0),
    );
    let (mut ba, mut bb) = (Buffers::new(&next, 2), Buffers::new(&same, 2));
    a.reset(Seeds::Base(3), None, &mut ba.obs).unwrap();
    b.reset(Seeds::Base(3), None, &mut bb.obs).unwrap();
    for step in 0..30 {
        ba.step(&mut a, &actions(2, step)).unwrap();
        bb.step(&mut b, &actions(2, step)).unwrap();
    }
    assert!(bb.truncated[0] && ba.truncated[0]);
    assert_eq!(bb.final_obs, ba.obs);
    assert_eq!(bb.reward, ba.reward);
    ba.step(&mut a, &actions(2, 30)).unwrap();
    assert_eq!(
        bb.obs, ba.obs,
        "SAME_STEP returns at once the observation NEXT_STEP returns a step later"
    );
}

#[test]
fn invalid_actions_change_nothing() {
    let config = settings(vec![], AutoresetMode::NextStep);
    let mut engine = make_engine(config.clone(), 2, 1, 0);
    let mut reference = make_engine(config.clone(), 2, 1, 0);
    let (mut b, mut r) = (Buffers::new(&config, 2), Buffers::new(&config, 2));
    assert_eq!(
        b.step(&mut engine, &actions(2, 0)).unwrap_err().message,
        "step() called before reset()"
    );
    engine.reset(Seeds::Base(8), None, &mut b.obs).unwrap();
    reference.reset(Seeds::Base(8), None, &mut r.obs).unwrap();
    for bad in [
        vec![f32::NAN, 0.0, 0.0, 0.0],
        vec![0.0, f32::INFINITY, 0.0, 0.0],
        vec![1000.0; 3],
    ] {
        assert_eq!(b.step(&mut engine, &bad).unwrap_err().name, "action");
    }
    b.step(&mut engine, &actions(2, 0)).unwrap();
    r.step(&mut reference, &actions(2, 0)).unwrap();
    assert_eq!(b.obs, r.obs);
    assert_eq!(b.reward, r.reward);
}

#[test]
fn out_of_range_actions_saturate() {
    let config = settings(vec![], AutoresetMode::NextStep);
    let mut high = make_engine(config.clone(), 1, 1, 0);
    let mut clipped = make_engine(config.clone(), 1, 1, 0);
    let (mut a, mut b) = (Buffers::new(&config, 1), Buffers::new(&config, 1));
    high.reset(Seeds::Base(1), None, &mut a.obs).unwrap();
    clipped.reset(Seeds::Base(1), None, &mut b.obs).unwrap();
    a.step(&mut high, &[1e9, -5.0]).unwrap();
    let c_max = config.params.axles[0].c_max as f32;
    let c_min = config.params.axles[1].c_min as f32;
    b.step(&mut clipped, &[c_max, c_min]).unwrap();
    assert_eq!(a.obs, b.obs);
    // The normalised damping entries read 1 and 0.
    assert_eq!((a.obs[10], a.obs[11]), (1.0, 0.0));
}

#[test]
fn a_restored_engine_continues_bit_identically() {
    check_restore(vec![], 1.0);
}

/// The MR damper's hysteresis is part of the saved state: an engine restored mid-episode
/// continues as the original, and one restored without it would not.
#[test]
fn a_restored_engine_with_the_mr_damper_continues_bit_identically() {
    check_restore(mr(), 1e-3);
    let config = settings(mr(), AutoresetMode::NextStep);
    let mut engine = Engine::<2, 8>::new(config.clone(), 5, 1, 0).unwrap();
    let mut b = Buffers::new(&config, 5);
    engine.reset(Seeds::Base(21), None, &mut b.obs).unwrap();
    for step in 0..17 {
        engine
            .step(&scaled_actions(5, step, 1e-3), b.step_buffers())
            .unwrap();
    }
    let saved = engine.save_state();
    let mut forgetful = Engine::<2, 8>::new(config.clone(), 5, 1, 0).unwrap();
    forgetful.load_state(&saved).unwrap();
    assert_ne!(forgetful.chunks[0].mr.hysteresis[0].lane(0), 0.0);
    forgetful.chunks[0].mr.hysteresis[0].set_lane(0, 0.0);
    let mut c = Buffers::new(&config, 5);
    engine
        .step(&scaled_actions(5, 17, 1e-3), b.step_buffers())
        .unwrap();
    forgetful
        .step(&scaled_actions(5, 17, 1e-3), c.step_buffers())
        .unwrap();
    let obs_dim = config.obs_dim();
    assert_ne!(b.obs[..obs_dim], c.obs[..obs_dim]);
    assert_eq!(b.obs[obs_dim..], c.obs[obs_dim..]);
}

fn check_restore(extra: Vec<(String, config::Value)>, scale: f32) {
    let actions = |n, step| scaled_actions(n, step, scale);
    let config = settings(extra, AutoresetMode::NextStep);
    let mut engine = make_engine(config.clone(), 5, 2, 0);
    let mut b = Buffers::new(&config, 5);
    engine.reset(Seeds::Base(21), None, &mut b.obs).unwrap();
    for step in 0..17 {
        b.step(&mut engine, &actions(5, step)).unwrap();
    }
    let saved = engine.save_state();
    let mut restored = make_engine(config.clone(), 5, 1, 12345);
    assert!(restored.load_state(&saved[..saved.len() - 1]).is_err());
    restored.load_state(&saved).unwrap();
    let mut c = Buffers::new(&config, 5);
    for step in 17..80 {
        b.step(&mut engine, &actions(5, step)).unwrap();
        c.step(&mut restored, &actions(5, step)).unwrap();
        assert_eq!(b.obs, c.obs, "step {step}");
        assert_eq!(b.reward, c.reward);
        assert_eq!(b.info_mask, c.info_mask);
    }
}

#[test]
fn a_non_finite_state_terminates_with_a_finite_penalty() {
    let config = settings(vec![], AutoresetMode::NextStep);
    let mut engine = make_engine(config.clone(), 3, 1, 0);
    let mut b = Buffers::new(&config, 3);
    engine.reset(Seeds::Base(0), None, &mut b.obs).unwrap();
    // Corrupt sub-environment 1 (nothing valid can produce this; it stands for any
    // numerical blow-up).
    let mut typed = Engine::<2, 8>::new(config.clone(), 3, 1, 0).unwrap();
    typed.reset(Seeds::Base(0), None, &mut b.obs).unwrap();
    typed.chunks[0].state[1].set_lane(1, f64::NAN);
    let mut engine: AnyEngine = Box::new(typed);
    b.step(&mut engine, &actions(3, 0)).unwrap();
    assert_eq!(b.terminated, vec![false, true, false]);
    assert!(!b.truncated[1]);
    assert_eq!(b.reward[1], NON_FINITE_PENALTY);
    assert!(b.reward.iter().all(|r| r.is_finite()));
    assert!(b.obs.iter().all(|o| o.is_finite()));
    assert!(b.info_mask[1] && !b.info_mask[0]);
    // The next step resets it and all continues.
    b.step(&mut engine, &actions(3, 1)).unwrap();
    assert!(!b.terminated[1] && b.reward[1] == 0.0);
    b.step(&mut engine, &actions(3, 2)).unwrap();
    assert!(b.reward.iter().all(|r| r.is_finite() && *r < 0.0));
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
    #[test]
    fn random_configurations_and_hostile_actions_stay_finite(
        class in 0usize..8,
        speed in 5.0f64..200.0,
        substeps in 1usize..20,
        tau_index in 0usize..4,
        liftoff: bool,
        mass_scale in 0.3f64..3.0,
        stiffness_scale in 0.3f64..3.0,
        bump_stop in 0usize..3,
        damper in 0usize..3,
        randomise: bool,
        actions in proptest::collection::vec(-1e12f32..1e12f32, 2 * 3 * 40),
    ) {
        let mut kw = vec![
            ("road_class".to_string(), config::Value::Str(["A", "B", "C", "D", "E", "F", "G", "H"][class].into())),
            ("speed_kmh".to_string(), config::Value::Float(speed)),
            ("control_dt".to_string(), config::Value::Float(1e-3 * substeps as f64)),
            ("physics_dt".to_string(), config::Value::Float(1e-3)),
            ("episode_duration".to_string(), config::Value::Float(1e-3 * substeps as f64 * 15.0)),
            ("damper_tau".to_string(), config::Value::Float([0.0, 0.0015, 0.008, 0.02][tau_index])),
            ("tire_liftoff".to_string(), config::Value::Bool(liftoff)),
            ("bump_stop_stiffness".to_string(), config::Value::Float([0.0, 1e5, 1e6][bump_stop])),
            ("damper_model".to_string(), config::Value::Str(["linear", "asymmetric", "mr"][damper].into())),
            ("params".to_string(), config::Value::Map(vec![
                ("sprung_mass".into(), 730.0 * mass_scale),
                ("spring_stiffness_front".into(), 19_960.0 * stiffness_scale),
                ("tire_stiffness_rear".into(), 175_500.0 * stiffness_scale),
            ])),
        ];
        if randomise {
            // Room for the sag of a soft, heavily laden car.
            kw.push(("travel_limit".to_string(), config::Value::Float(1.0)));
            kw.push(("param_ranges".to_string(), config::Value::MapOfFloats(vec![
                ("payload".into(), vec![0.0, 200.0]),
                ("payload_position".into(), vec![-0.8, 1.5]),
                ("spring_stiffness".into(), vec![0.9, 1.1]),
                ("tire_stiffness".into(), vec![0.7, 1.3]),
                ("unsprung_mass".into(), vec![0.7, 1.3]),
            ])));
        }
        let config = EnvConfig::from_keywords(ModelKind::Half, EnvKind::Vector, kw, AutoresetMode::NextStep).unwrap().config;
        let mut engine = make_engine(config.clone(), 3, 2, 7);
        let mut b = Buffers::new(&config, 3);
        engine.reset(Seeds::Base(3), None, &mut b.obs).unwrap();
        for step in 0..40 {
            b.step(&mut engine, &actions[6 * step..6 * step + 6]).unwrap();
            proptest::prop_assert!(b.obs.iter().all(|o| o.is_finite()));
            proptest::prop_assert!(b.reward.iter().all(|r| r.is_finite()));
            proptest::prop_assert!(!b.terminated.iter().any(|t| *t));
            // The normalised damping entries stay within [0, 1]: the commands saturate.
            for env in 0..3 {
                for k in [10, 11] {
                    let c = b.obs[env * 12 + k];
                    proptest::prop_assert!((0.0..=1.0).contains(&c));
                }
            }
        }
    }
}

#[test]
fn disabled_autoreset_refuses_to_step_an_ended_episode() {
    let config = settings(vec![], AutoresetMode::Disabled);
    let mut engine = make_engine(config.clone(), 1, 1, 0);
    let mut b = Buffers::new(&config, 1);
    engine.reset(Seeds::Base(0), None, &mut b.obs).unwrap();
    for step in 0..30 {
        b.step(&mut engine, &actions(1, step)).unwrap();
    }
    assert!(b.truncated[0]);
    assert!(
        b.step(&mut engine, &actions(1, 30))
            .unwrap_err()
            .message
            .contains("reset()")
    );
}

/// Keyword list from pairs.
fn kw(pairs: &[(&str, config::Value)]) -> Vec<(String, config::Value)> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

#[test]
fn defaults() {
    let s = EnvConfig::from_keywords(
        ModelKind::Half,
        EnvKind::Vector,
        vec![],
        AutoresetMode::NextStep,
    )
    .unwrap();
    let c = s.config;
    assert_eq!(c.substeps, 10);
    assert_eq!(c.episode_steps, 1000);
    assert!(c.options.tire_liftoff);
    assert_eq!(c.obs_dim(), 12);
    assert_eq!(c.observation_names().len(), 12);
}

#[test]
fn errors_name_their_keyword() {
    let cases: Vec<(Vec<(String, config::Value)>, &str)> = vec![
        (
            kw(&[("physics_dt", config::Value::Float(0.003))]),
            "physics_dt",
        ),
        (
            kw(&[("control_dt", config::Value::Float(-0.01))]),
            "control_dt",
        ),
        (
            kw(&[("episode_duration", config::Value::Float(10.005))]),
            "episode_duration",
        ),
        (
            kw(&[("speed_kmh_range", config::Value::Floats(vec![80.0, 40.0]))]),
            "speed_kmh_range",
        ),
        (
            kw(&[("speed_kmh_range", config::Value::Floats(vec![40.0]))]),
            "speed_kmh_range",
        ),
        (
            kw(&[(
                "road_class_choices",
                config::Value::Strs(vec!["A".into(), "Q".into()]),
            )]),
            "road_class_choices",
        ),
        (
            kw(&[(
                "reward_weights",
                config::Value::Map(vec![("comfort".into(), 1.0)]),
            )]),
            "reward_weights[\"comfort\"]",
        ),
        (
            kw(&[(
                "reward_weights",
                config::Value::Map(vec![("heave".into(), -1.0)]),
            )]),
            "reward_weights[\"heave\"]",
        ),
        (
            kw(&[("observation_mode", config::Value::Str("pixels".into()))]),
            "observation_mode",
        ),
        (
            kw(&[("autoreset_mode", config::Value::Str("never".into()))]),
            "autoreset_mode",
        ),
        (kw(&[("num_threads", config::Value::Int(0))]), "num_threads"),
        (
            kw(&[("max_episode_steps", config::Value::Int(0))]),
            "max_episode_steps",
        ),
        (
            kw(&[("damper_tau", config::Value::Float(-1.0))]),
            "damper_tau",
        ),
        (
            kw(&[("normalize_actions", config::Value::Str("yes".into()))]),
            "normalize_actions",
        ),
        (
            kw(&[("action_mode", config::Value::Str("torque".into()))]),
            "action_mode",
        ),
        (
            kw(&[("force_scale", config::Value::Float(500.0))]),
            "force_scale",
        ),
        (
            kw(&[
                ("action_mode", config::Value::Str("force".into())),
                ("normalize_actions", config::Value::Bool(true)),
                ("force_scale", config::Value::Float(-1.0)),
            ]),
            "force_scale",
        ),
        (
            kw(&[("action_mode", config::Value::Str("force".into()))]),
            "action_mode",
        ),
        (kw(&[("whatever", config::Value::Int(3))]), "whatever"),
        (
            kw(&[
                ("road", config::Value::Str("bump".into())),
                ("road_class_choices", config::Value::Strs(vec!["A".into()])),
            ]),
            "road_class_choices",
        ),
    ];
    for (args, name) in cases {
        let err = EnvConfig::from_keywords(
            ModelKind::Half,
            EnvKind::Vector,
            args.clone(),
            AutoresetMode::NextStep,
        )
        .unwrap_err();
        assert_eq!(err.name, name, "{args:?}: {err}");
    }
}

#[test]
fn run_episodes_steps_rows_that_ended_early_on_without_counting_them() {
    use crate::control::policy::ObservationPolicy;
    use crate::control::{Controller, Law};
    let config = settings(vec![], AutoresetMode::NextStep);
    let names = config.observation_layout().names();
    let law = Controller::Law(Law::from_name("skyhook_on_off", &[]).unwrap());
    let mut policy = ObservationPolicy::new(law, &config.params, &names, false).unwrap();
    let mut obs = vec![0.0; 3 * config.obs_dim()];
    let mut clean = make_engine(config.clone(), 3, 1, 0);
    clean.reset(Seeds::Base(0), None, &mut obs).unwrap();
    let reference = crate::run_episodes(
        clean.as_mut(),
        crate::Actor::Law(&mut policy),
        &mut obs,
        true,
    )
    .unwrap();
    // Sub-environment 1 blows up at the first step (see the test above), ends there, is reset
    // by the next step and stepped on until the others end.
    let mut typed = Engine::<2, 8>::new(config.clone(), 3, 1, 0).unwrap();
    typed.reset(Seeds::Base(0), None, &mut obs).unwrap();
    typed.chunks[0].state[1].set_lane(1, f64::NAN);
    let mut broken: AnyEngine = Box::new(typed);
    let record = crate::run_episodes(
        broken.as_mut(),
        crate::Actor::Law(&mut policy),
        &mut obs,
        true,
    )
    .unwrap();
    let steps = config.episode_steps;
    assert_eq!((record.steps, reference.steps), (steps, steps));
    assert_eq!(record.returns[1], NON_FINITE_PENALTY);
    assert_eq!(
        [record.returns[0], record.returns[2]],
        [reference.returns[0], reference.returns[2]]
    );
    let width = config.info_names().len();
    let length = config
        .info_names()
        .iter()
        .position(|n| n == "episode_length");
    assert_eq!(record.infos[width + length.unwrap()], 1.0);
    let row =
        |r: &crate::EpisodeRecord, i: usize| r.actions[i * steps * 2..(i + 1) * steps * 2].to_vec();
    let ended = row(&record, 1);
    assert!(ended[..2].iter().all(|a| a.is_finite()) && ended[2..].iter().all(|a| a.is_nan()));
    assert_eq!(row(&record, 0), row(&reference, 0));
    assert!(!record.terminated[1] && record.truncated[0] && record.truncated[2]);
}

/// A network acts in `run_episodes` as in a loop that steps the engine with its actions; a
/// residual agent whose corrections are zero sends the law's commands, and one whose
/// corrections are large sends them clipped to [-1, 1].
#[test]
fn run_episodes_steps_networks_and_residual_agents_as_a_loop_of_steps_does() {
    use crate::control::network::{Activation, DenseLayer, NetworkPolicy, NetworkShaping};
    use crate::control::policy::ObservationPolicy;
    use crate::control::{Controller, Law};
    let normalised = vec![("normalize_actions".to_string(), config::Value::Bool(true))];
    let config = settings(normalised, AutoresetMode::NextStep);
    let (dim, dampers, n) = (config.obs_dim(), config.n_dampers(), 3);
    let network = |weight: f64| {
        let layers = vec![
            DenseLayer {
                weight: (0..4 * dim)
                    .map(|k| weight * ((k % 7) as f64 - 3.0))
                    .collect(),
                bias: vec![0.1, -0.2, 0.3, 0.0],
            },
            DenseLayer {
                weight: (0..dampers * 4)
                    .map(|k| weight * (k as f64 - 3.5))
                    .collect(),
                bias: vec![0.05; dampers],
            },
        ];
        let shaping = NetworkShaping {
            activation: Activation::Tanh,
            squash: true,
            obs_mean: vec![0.01; dim],
            obs_var: vec![0.5; dim],
            clip_obs: 10.0,
            epsilon: 1e-8,
            action_low: vec![-1.0; dampers],
            action_high: vec![1.0; dampers],
        };
        NetworkPolicy::new(layers, shaping).unwrap()
    };
    let agent = network(0.3);
    let mut obs = vec![0.0; n * dim];
    let mut engine = make_engine(config.clone(), n, 1, 0);
    engine.reset(Seeds::Base(0), None, &mut obs).unwrap();
    let record = crate::run_episodes(
        engine.as_mut(),
        crate::Actor::Network(&agent),
        &mut obs,
        true,
    )
    .unwrap();
    let mut reference = make_engine(config.clone(), n, 1, 0);
    let mut buffers = Buffers::new(&config, n);
    reference
        .reset(Seeds::Base(0), None, &mut buffers.obs)
        .unwrap();
    let (mut actions, mut returns) = (vec![0.0f32; n * dampers], vec![0.0; n]);
    let mut stepped = vec![Vec::new(); n];
    for _ in 0..record.steps {
        agent.act(&buffers.obs, &mut actions).unwrap();
        for i in 0..n {
            stepped[i].extend_from_slice(&actions[i * dampers..(i + 1) * dampers]);
        }
        buffers.step(&mut reference, &actions).unwrap();
        for i in 0..n {
            returns[i] += buffers.reward[i];
        }
    }
    assert_eq!(record.returns, returns);
    assert_eq!(record.actions, stepped.concat());
    assert!(record.actions.iter().any(|&a| a != record.actions[0]));

    let names = config.observation_layout().names();
    let law = || Controller::Law(Law::from_name("skyhook_continuous", &[]).unwrap());
    let mut policy = ObservationPolicy::new(law(), &config.params, &names, true).unwrap();
    let run = |actor: crate::Actor<'_>| {
        let mut engine = make_engine(config.clone(), n, 1, 0);
        let mut obs = vec![0.0; n * dim];
        engine.reset(Seeds::Base(0), None, &mut obs).unwrap();
        crate::run_episodes(engine.as_mut(), actor, &mut obs, true).unwrap()
    };
    let alone = run(crate::Actor::Law(&mut policy));
    let zero = network(0.0);
    let corrected = run(crate::Actor::Residual {
        law: &mut policy,
        network: &zero,
        scale: 0.5,
    });
    // The zero network's outputs are tanh(tanh(0.05)) squashed: not exactly zero, so compare
    // with the law's commands shifted by that correction.
    let mut shift = [0.0f32; 2];
    zero.act(&vec![0.0; dim], &mut shift[..dampers]).unwrap();
    for (c, a) in corrected.actions.iter().zip(&alone.actions).take(dampers) {
        assert_eq!(
            *c,
            (f64::from(*a) + 0.5 * f64::from(shift[0])).clamp(-1.0, 1.0) as f32
        );
    }
    let strong = network(50.0);
    let clipped = run(crate::Actor::Residual {
        law: &mut policy,
        network: &strong,
        scale: 2.0,
    });
    assert!(clipped.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
    assert!(clipped.actions.iter().any(|&a| a == 1.0 || a == -1.0));
    let refused = |actor: crate::Actor<'_>| {
        let mut engine = make_engine(config.clone(), n, 1, 0);
        let mut obs = vec![0.0; n * dim];
        engine.reset(Seeds::Base(0), None, &mut obs).unwrap();
        crate::run_episodes(engine.as_mut(), actor, &mut obs, false)
            .unwrap_err()
            .name
    };
    assert_eq!(
        refused(crate::Actor::Residual {
            law: &mut policy,
            network: &zero,
            scale: 3.0
        }),
        "scale"
    );
    let short = NetworkShaping {
        activation: Activation::Identity,
        squash: false,
        obs_mean: vec![0.0; dim - 1],
        obs_var: vec![1.0; dim - 1],
        clip_obs: f64::INFINITY,
        epsilon: 0.0,
        action_low: vec![-1.0; dampers],
        action_high: vec![1.0; dampers],
    };
    let layers = vec![DenseLayer {
        weight: vec![0.0; dampers * (dim - 1)],
        bias: vec![0.0; dampers],
    }];
    let small = NetworkPolicy::new(layers, short).unwrap();
    assert_eq!(refused(crate::Actor::Network(&small)), "policy");
}

/// The force mode's settings (its actions normalised).
fn force_mode() -> Vec<(String, config::Value)> {
    vec![
        (
            "action_mode".to_string(),
            config::Value::Str("force".into()),
        ),
        ("normalize_actions".to_string(), config::Value::Bool(true)),
    ]
}

#[test]
fn the_force_mode_is_thread_invariant_and_restores_bit_identically() {
    // Actions from 0 to 1 (the last ones demand as hard as the damper goes).
    let scale = 2.5e-4;
    let mut noisy = force_mode();
    noisy.extend(sensors());
    check_thread_and_chunk_invariance(noisy.clone(), scale);
    check_restore(noisy, scale);
    let mut mr_force = force_mode();
    mr_force.extend(mr());
    check_restore(mr_force, scale);
}

/// A force-mode action commands what the damping mode's user would command for that force:
/// the dissipative coefficient of the passive damper's force plus the demand, at the stroke
/// velocity the observation showed (noise and delay included), through the damper's command
/// (the asymmetric damper's ratio, the MR damper's inverse). The damping-mode twin is given
/// that command as an f32, so the two agree to its rounding, not bit for bit.
#[test]
fn a_force_is_the_damping_command_of_its_dissipative_coefficient() {
    let cases: Vec<(&str, Vec<(String, config::Value)>)> = vec![
        ("linear", vec![]),
        (
            "asymmetric",
            vec![
                (
                    "damper_model".to_string(),
                    config::Value::Str("asymmetric".into()),
                ),
                ("compression_ratio".to_string(), config::Value::Float(0.5)),
            ],
        ),
        ("mr", mr()),
    ];
    for (name, damper) in cases {
        let mut extra = damper.clone();
        extra.extend(sensors());
        let damping = settings(extra.clone(), AutoresetMode::NextStep);
        extra.extend(force_mode());
        let force = settings(extra, AutoresetMode::NextStep);
        let n = 3;
        let mut f_engine = make_engine(force.clone(), n, 1, 0);
        let mut d_engine = make_engine(damping.clone(), n, 1, 0);
        let (mut f, mut d) = (Buffers::new(&force, n), Buffers::new(&damping, n));
        f_engine.reset(Seeds::Base(40), None, &mut f.obs).unwrap();
        d_engine.reset(Seeds::Base(40), None, &mut d.obs).unwrap();
        let car = crate::vehicle::Vehicle::<2, 8>::new(&force.params, force.options).unwrap();
        let scale = match force.action_mode {
            ActionMode::Force { scale } => scale,
            ActionMode::Damping => unreachable!(),
        };
        let obs_dim = force.obs_dim();
        let (mut f_return, mut d_return) = (0.0, 0.0);
        for step in 0..25 {
            let mut demands = Vec::new();
            let mut commands = Vec::new();
            for i in 0..n {
                for w in 0..2 {
                    // Both signs, up to 0.95 (1.8 times the force scale).
                    let phase = (step * 7 + i * 3 + w) as f64;
                    let action = (0.95 * phase.sin()) as f32;
                    let demanded = ActionMode::demanded_force(scale, action as f64);
                    let v = f.obs[i * obs_dim + 5 * w + 1] as f64;
                    let axle = force.params.axle_of_wheel(w);
                    let c = if v.abs() <= crate::control::STROKE_VELOCITY_EPSILON {
                        axle.c_sky
                    } else {
                        crate::control::dissipative_coefficient(
                            axle.c_sky * v + demanded,
                            v,
                            axle.c_min,
                            axle.c_max,
                        )
                    };
                    demands.push(action);
                    commands.push(car.command_for(c, v) as f32);
                }
            }
            f.step(&mut f_engine, &demands).unwrap();
            d.step(&mut d_engine, &commands).unwrap();
            f_return += f.reward.iter().sum::<f64>();
            d_return += d.reward.iter().sum::<f64>();
            for (a, b) in f.obs.iter().zip(&d.obs) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                    "{name} step {step}: {a} vs {b}"
                );
            }
        }
        assert!(
            ((f_return - d_return) / d_return).abs() < 1e-4,
            "{name}: {f_return} vs {d_return}"
        );
    }
}

#[test]
fn the_normalised_force_is_linear_about_zero_and_saturates_at_the_bounds() {
    let scale = DEFAULT_FORCE_SCALE;
    assert_eq!(ActionMode::demanded_force(scale, 0.0), 0.0);
    assert!((ActionMode::demanded_force(scale, 0.01) - 10.0).abs() < 1e-3);
    assert_eq!(ActionMode::demanded_force(scale, 1.0), f64::INFINITY);
    assert_eq!(ActionMode::demanded_force(scale, 7.0), f64::INFINITY);
    assert_eq!(ActionMode::demanded_force(scale, -7.0), f64::NEG_INFINITY);
    // An infinite demand is the damper's hardest, on either side of the stroke.
    for v in [0.3f64, -0.3] {
        let c =
            crate::control::dissipative_coefficient(f64::INFINITY * v.signum(), v, 300.0, 3000.0);
        assert_eq!(c, 3000.0);
        let c =
            crate::control::dissipative_coefficient(-f64::INFINITY * v.signum(), v, 300.0, 3000.0);
        assert_eq!(c, 300.0);
    }
}

#[test]
fn the_force_mode_refuses_what_plans_or_commands_damping() {
    let config = settings(force_mode(), AutoresetMode::NextStep);
    let err = crate::env::ClairvoyantEpisode::new(config, 3).unwrap_err();
    assert_eq!(err.name, "action_mode");
}
