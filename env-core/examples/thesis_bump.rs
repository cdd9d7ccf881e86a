//! Print the chapter 6 bump comparison (60 km/h, linear tyre) for both models.
use env_core::vehicle::ModelOptions;
use env_core::{
    Bump, Controller, LAWS, Law, ModelKind, RoadSpec, SimulationConfig, VehicleParams, simulate,
};

fn main() {
    for model in [ModelKind::Quarter, ModelKind::Half] {
        println!("{} car, half-sine bump at 60 km/h", model.name());
        println!(
            "{:<22} {:>10} {:>10} {:>12} {:>10} {:>8} {:>8}",
            "law", "heave_acc", "pitch_acc", "wheel_acc_f", "heave(mm)", "ts_x(s)", "T_peak"
        );
        for law in LAWS.iter().filter(|s| s.build.is_some()).map(|s| s.name) {
            let cfg = SimulationConfig {
                params: VehicleParams::preset(model.default_preset(), model).unwrap(),
                options: ModelOptions::linear(),
                road: RoadSpec::Bump(Bump::default()),
                seed: 0,
                speed: 60.0 / 3.6,
                duration: 10.0,
                dt: 1e-4,
                damper_tau: 0.0,
                controller: Controller::Law(Law::from_name(law, &[]).unwrap()),
                preview: Default::default(),
            };
            let r = simulate(&cfg).unwrap();
            let m = |n: &str| {
                r.metrics
                    .iter()
                    .find(|(k, _)| k == n)
                    .map(|x| x.1)
                    .unwrap_or(f64::NAN)
            };
            let sfx = if model == ModelKind::Half {
                "_front"
            } else {
                ""
            };
            let tp = if model == ModelKind::Half {
                "transmissibility_peak_rear"
            } else {
                "transmissibility_peak"
            };
            println!(
                "{:<22} {:>10.2} {:>10.2} {:>12.1} {:>10.2} {:>8.2} {:>8.2}",
                law,
                m("heave_acc_peak"),
                m("pitch_acc_peak"),
                m(&format!("wheel_acc_peak{sfx}")),
                1e3 * m("heave_peak"),
                m("heave_settling_time"),
                m(tp)
            );
        }
    }
}
