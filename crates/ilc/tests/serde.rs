//! Config round trip through TOML, the application's config format (feature `serde`).
#![allow(missing_docs)]
#![cfg(test)]

use ilc::{Derivative, Edge, IlcConfig, Injection, LawConfig, QFilter, WatchdogAction};

#[test]
fn config_from_toml_with_defaults_for_missing_fields() {
    let text = r#"
        ts_s = 0.001
        edge = "hold"
        injection = "serial_full"
        q_filter = { butterworth = { cutoff_hz = 20.0, order = 4 } }
        [law]
        kp = 0.2
        kd = 0.2
        derivative = "measured_velocity_error"
        lead_samples = 10
        [watchdog]
        action = "freeze"
    "#;
    let cfg: IlcConfig = toml::from_str(text).unwrap();
    assert_eq!(cfg.edge, Edge::Hold);
    assert_eq!(cfg.injection, Injection::SerialFull);
    assert_eq!(
        cfg.q_filter,
        QFilter::Butterworth {
            cutoff_hz: 20.0,
            order: 4
        }
    );
    assert_eq!(
        cfg.law,
        LawConfig {
            lead_samples: 10,
            ..LawConfig::pd_type(0.2, 0.2, Derivative::MeasuredVelocityError)
        }
    );
    assert_eq!(cfg.watchdog.action, WatchdogAction::Freeze);
    assert_eq!(cfg.watchdog.window_iterations, 10);
    let back: IlcConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    // Empty document = all defaults.
    assert_eq!(toml::from_str::<IlcConfig>("").unwrap(), IlcConfig::DEFAULT);
    // Typos are errors, not silently ignored.
    assert!(toml::from_str::<IlcConfig>("[law]\nkpp = 1.0").is_err());
    let gauss: IlcConfig = toml::from_str("q_filter = { gaussian = { cutoff_hz = 5.0 } }").unwrap();
    assert_eq!(gauss.q_filter, QFilter::Gaussian { cutoff_hz: 5.0 });
}

#[test]
fn norm_optimal_config_from_toml() {
    use ilc::NormOptimalConfig;
    let cfg: NormOptimalConfig =
        toml::from_str("change_weight = 0.1\ncorrection_limit = 0.002").unwrap();
    assert_eq!(
        cfg,
        NormOptimalConfig {
            change_weight: 0.1,
            correction_limit: Some(0.002),
            ..NormOptimalConfig::DEFAULT
        }
    );
    let back: NormOptimalConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
    // Empty document = defaults (no limit); typos are errors.
    assert_eq!(
        toml::from_str::<NormOptimalConfig>("").unwrap(),
        NormOptimalConfig::DEFAULT
    );
    assert!(toml::from_str::<NormOptimalConfig>("change_wieght = 1.0").is_err());
}
