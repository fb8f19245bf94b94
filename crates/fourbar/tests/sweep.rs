//! Sweeps: expansion of a grid (row-major order) and of a Monte Carlo sample (deterministic in
//! its seed), the errors a spec gets before any run, and the executor (every index once, the
//! same rows whatever the thread count or the subset executed, a failed run as a row).
#![allow(missing_docs)]
#![cfg(test)]

use fourbar::Error;
use fourbar::sweep::{ExecOptions, Sweep, SweepRow, execute, run_one};

fn sweep(text: &str) -> Sweep {
    match Sweep::from_toml_str(text, "spec.toml") {
        Ok(s) => s,
        Err(e) => panic!("spec refused: {e}"),
    }
}

fn refused(text: &str) -> String {
    match Sweep::from_toml_str(text, "spec.toml") {
        Ok(_) => panic!("spec accepted:\n{text}"),
        Err(e @ Error::Config(_)) => {
            assert_eq!(e.exit_code(), 2);
            e.to_string()
        }
        Err(e) => panic!("not a configuration error: {e:?}"),
    }
}

fn rows(s: &Sweep, indices: &[usize], threads: usize) -> Vec<SweepRow> {
    let mut out = Vec::new();
    let options = ExecOptions {
        threads: Some(threads),
        ..ExecOptions::default()
    };
    if let Err(e) = execute(s, indices, &options, |r| out.push(r)) {
        panic!("execute failed: {e}");
    }
    out.sort_by_key(|r| r.index);
    out
}

const GRID: &str = r#"
[base.simulation]
iterations = 3
[grid]
"ilc.kp" = [0.1, 0.2]
"controller.model_error.inertia_scale" = [0.8, 1.0, 1.25]
"simulation.plant.seed" = [4, 5]
"#;

#[test]
fn grid_is_the_cartesian_product_row_major_in_the_order_written() {
    let s = sweep(GRID);
    assert_eq!(s.len(), 12);
    assert_eq!(
        s.fields(),
        [
            "ilc.kp",
            "controller.model_error.inertia_scale",
            "simulation.plant.seed"
        ]
    );
    let mut expected = Vec::new();
    for kp in [0.1, 0.2] {
        for scale in [0.8, 1.0, 1.25] {
            for seed in [4, 5] {
                expected.push((kp, scale, seed));
            }
        }
    }
    for (i, (kp, scale, seed)) in expected.into_iter().enumerate() {
        let p = s.params(i);
        assert_eq!(p[0].as_float(), Some(kp), "run {i}");
        assert_eq!(p[1].as_float(), Some(scale), "run {i}");
        assert_eq!(p[2].as_integer(), Some(seed), "run {i}");
        let cfg = s.config(i).unwrap_or_else(|e| panic!("run {i}: {e}"));
        assert_eq!(cfg.ilc.kp, kp);
        assert_eq!(cfg.controller.model_error.inertia_scale, scale);
        assert_eq!(cfg.simulation.plant.seed, seed as u64);
        // What the base sets and the grid does not touch stays.
        assert_eq!(cfg.simulation.iterations, 3);
    }
}

const MC: &str = r#"
[monte_carlo]
n = 500
seed = 42
[monte_carlo.fields]
"ilc.kp" = { dist = "uniform", low = 0.05, high = 0.3 }
"simulation.plant.viscous_nms_per_rad" = { dist = "log_uniform", low = 1e-4, high = 1e-2 }
"controller.model_error.inertia_scale" = { dist = "normal", mean = 1.0, std = 0.1 }
"simulation.plant.seed" = { dist = "uniform_int", low = 0, high = 3 }
"ilc.law" = { dist = "choice", values = ["p", "pd"] }
"#;

#[test]
fn monte_carlo_draws_are_a_function_of_seed_and_index() {
    let a = sweep(MC);
    let b = sweep(MC);
    assert_eq!(a.len(), 500);
    let other = sweep(&MC.replace("seed = 42", "seed = 43"));
    let mut differ = 0;
    let mut seeds = [0_usize; 4];
    let mut laws = [0_usize; 2];
    let (mut kp_sum, mut scale_sum) = (0.0, 0.0);
    // Asking in reverse order gives the same values: nothing carries over between runs.
    for i in (0..500).rev() {
        let p = a.params(i);
        assert_eq!(p, b.params(i), "run {i}");
        if p != other.params(i) {
            differ += 1;
        }
        let kp = p[0].as_float().unwrap_or(f64::NAN);
        assert!((0.05..0.3).contains(&kp), "kp {kp}");
        let visc = p[1].as_float().unwrap_or(f64::NAN);
        assert!((1e-4..1e-2).contains(&visc), "viscous {visc}");
        kp_sum += kp;
        scale_sum += p[2].as_float().unwrap_or(f64::NAN);
        let seed = p[3].as_integer().unwrap_or(-1);
        seeds[usize::try_from(seed).unwrap_or(99)] += 1;
        match p[4].as_str() {
            Some("p") => laws[0] += 1,
            Some("pd") => laws[1] += 1,
            other => panic!("law {other:?}"),
        }
    }
    assert_eq!(differ, 500, "another seed gives other draws");
    // Loose statistical checks (the draws are fixed by the seed, so these cannot flake):
    // standard errors are 0.0032 for kp's mean and 0.0045 for the scale's.
    assert!(
        (kp_sum / 500.0 - 0.175).abs() < 0.015,
        "kp mean {}",
        kp_sum / 500.0
    );
    assert!(
        (scale_sum / 500.0 - 1.0).abs() < 0.02,
        "scale mean {}",
        scale_sum / 500.0
    );
    assert!(seeds.iter().all(|&n| n > 80), "seeds {seeds:?}");
    assert!(laws.iter().all(|&n| n > 200), "laws {laws:?}");
    let cfg = a.config(7).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(cfg.ilc.kp, a.params(7)[0].as_float().unwrap_or(f64::NAN));
}

#[test]
fn an_unknown_field_is_refused_with_its_name() {
    let msg = refused("[grid]\n\"ilc.kpp\" = [0.1]\n");
    assert!(
        msg.contains("spec.toml") && msg.contains("`ilc.kpp`"),
        "{msg}"
    );
    assert!(msg.contains("unknown field `kpp`"), "{msg}");
    let msg = refused("[grid]\n\"ilc.kp.x\" = [0.1]\n");
    assert!(
        msg.contains("`ilc.kp.x`") && msg.contains("`ilc.kp` is a value"),
        "{msg}"
    );
    let msg = refused("[grid]\n\"nosuch.kp\" = [0.1]\n");
    assert!(
        msg.contains("`nosuch.kp`") && msg.contains("unknown field `nosuch`"),
        "{msg}"
    );
}

#[test]
fn a_bad_value_is_refused_before_any_run() {
    // Wrong type, unknown enumeration value, out of range: each names the field.
    let msg = refused("[grid]\n\"simulation.iterations\" = [3, \"many\"]\n");
    assert!(msg.contains("`simulation.iterations`"), "{msg}");
    let msg = refused("[grid]\n\"ilc.law\" = [\"p\", \"magic\"]\n");
    assert!(msg.contains("`ilc.law`") && msg.contains("magic"), "{msg}");
    let msg = refused("[grid]\n\"controller.model_error.inertia_scale\" = [1.0, -1.0]\n");
    assert!(
        msg.contains("`controller.model_error.inertia_scale`") && msg.contains("> 0"),
        "{msg}"
    );
    // A float distribution on an integer field.
    let msg = refused(
        "[monte_carlo]\nn = 2\nseed = 1\n[monte_carlo.fields]\n\
         \"simulation.plant.seed\" = { dist = \"uniform\", low = 0, high = 9 }\n",
    );
    assert!(msg.contains("`simulation.plant.seed`"), "{msg}");
}

#[test]
fn a_malformed_spec_is_refused() {
    let msg = refused("[grid]\n\"ilc.kp\" = []\n");
    assert!(
        msg.contains("`ilc.kp`") && msg.contains("no values"),
        "{msg}"
    );
    let msg = refused("[base.ilc]\nkpp = 1\n[grid]\n\"ilc.kp\" = [0.1]\n");
    assert!(msg.contains("kpp"), "{msg}");
    let msg = refused("");
    assert!(
        msg.contains("`grid`") && msg.contains("`monte_carlo`"),
        "{msg}"
    );
    let msg = refused(
        "[grid]\n\"ilc.kp\" = [0.1]\n[monte_carlo]\nn = 1\nseed = 1\n[monte_carlo.fields]\n",
    );
    assert!(msg.contains("not both"), "{msg}");
    let msg = refused(
        "[monte_carlo]\nn = 0\nseed = 1\n[monte_carlo.fields]\n\"ilc.kp\" = { dist = \"normal\", mean = 0.1, std = 0.01 }\n",
    );
    assert!(msg.contains("monte_carlo.n"), "{msg}");
    let msg = refused(
        "[monte_carlo]\nn = 3\nseed = 1\n[monte_carlo.fields]\n\"ilc.kp\" = { dist = \"uniform\", low = 0.3, high = 0.1 }\n",
    );
    assert!(
        msg.contains("`monte_carlo.fields.ilc.kp`") && msg.contains("low < high"),
        "{msg}"
    );
    let msg = refused(
        "[monte_carlo]\nn = 3\nseed = 1\n[monte_carlo.fields]\n\"ilc.kp\" = { dist = \"gamma\", k = 2 }\n",
    );
    assert!(msg.contains("gamma"), "{msg}");
    let msg = refused("[gird]\n\"ilc.kp\" = [0.1]\n");
    assert!(msg.contains("gird"), "{msg}");
}

#[test]
fn execution_gives_each_index_once_and_the_same_rows_on_any_thread_count() {
    let s = sweep(GRID);
    let all: Vec<usize> = (0..s.len()).collect();
    let one = rows(&s, &all, 1);
    let two = rows(&s, &all, 2);
    assert_eq!(one.iter().map(|r| r.index).collect::<Vec<_>>(), all);
    assert_eq!(one, two);
    // A subset in any order gives those rows.
    let subset = rows(&s, &[11, 3, 5], 2);
    assert_eq!(subset, [one[3].clone(), one[5].clone(), one[11].clone()]);
    assert_eq!(run_one(&s, 4, false), one[4]);
    for r in &one {
        assert_eq!(r.error, None, "run {}", r.index);
        assert_eq!(r.completed_iterations, 3);
        let (first, last) = (
            r.first_rms_rad.unwrap_or(0.0),
            r.last_rms_rad.unwrap_or(0.0),
        );
        assert!(
            first > 0.0 && last < first,
            "run {}: {first} → {last}",
            r.index
        );
        assert_eq!(r.last_over_first, Some(last / first));
        assert!(r.min_rms_rad <= r.last_rms_rad);
        assert!(!r.diverged);
    }
    // An index out of range is refused before any run.
    let err = execute(&s, &[0, 12], &ExecOptions::default(), |_| {}).err();
    assert!(matches!(err, Some(Error::Config(_))), "{err:?}");
}

#[test]
fn the_rms_of_every_iteration_is_kept_when_asked() {
    let s = sweep(GRID);
    let row = run_one(&s, 0, true);
    let rms = row.rms_rad.clone().unwrap_or_default();
    assert_eq!(rms.len(), 3);
    assert_eq!(Some(rms[0]), row.first_rms_rad);
    assert_eq!(Some(rms[2]), row.last_rms_rad);
    assert_eq!(rms.iter().copied().reduce(f64::min), row.min_rms_rad);
    assert_eq!(run_one(&s, 0, false).rms_rad, None);
}

#[test]
fn a_failing_run_is_a_row_with_its_reason() {
    // A learning gain far beyond the stable range: the error grows each iteration until the
    // plant leaves the reachable range (or the watchdog stops the learning).
    let s = sweep(
        "[base.simulation]\niterations = 30\n[base.ilc.watchdog]\nenabled = false\n\
         [grid]\n\"ilc.kp\" = [0.2, 50.0]\n",
    );
    let r = rows(&s, &[0, 1], 2);
    assert_eq!(r.len(), 2);
    assert_eq!(r[0].error, None);
    assert!(!r[0].diverged);
    let bad = &r[1];
    assert!(bad.diverged, "{bad:?}");
    let msg = bad.error.clone().unwrap_or_default();
    assert!(msg.contains("simulation failed at iteration"), "{bad:?}");
    assert!(bad.completed_iterations < 30);
    // The iterations before the failure are summarised.
    assert!(bad.first_rms_rad.is_some());
}

#[test]
fn a_combination_the_configuration_refuses_is_a_row_with_its_reason() {
    // law = "p" and kd = 0.2 are each accepted on the base (law pd, kd 0); together they are
    // refused, which only the run finds.
    let s = sweep(
        "[base.simulation]\niterations = 2\n[base.ilc]\nlaw = \"pd\"\nkd = 0.0\n\
         [grid]\n\"ilc.law\" = [\"pd\", \"p\"]\n\"ilc.kd\" = [0.0, 0.2]\n",
    );
    let r = rows(&s, &(0..4).collect::<Vec<_>>(), 2);
    let errors: Vec<Option<&str>> = r.iter().map(|r| r.error.as_deref()).collect();
    assert!(errors[..3].iter().all(Option::is_none), "{errors:?}");
    let msg = errors[3].unwrap_or_default();
    assert!(
        msg.contains("spec.toml run 3") && msg.contains("`ilc.kd`"),
        "{msg}"
    );
    assert!(msg.contains("has no kd term"), "{msg}");
    assert_eq!(r[3].completed_iterations, 0);
    assert_eq!(r[3].first_rms_rad, None);
    assert!(!r[3].diverged);
}

#[test]
fn a_cancelled_sweep_delivers_no_more_rows() {
    let s = sweep(GRID);
    let cancel = std::sync::atomic::AtomicBool::new(true);
    let options = ExecOptions {
        cancel: Some(&cancel),
        ..ExecOptions::default()
    };
    let mut n = 0;
    let outcome = execute(&s, &[0, 1, 2, 3], &options, |_| n += 1);
    assert!(
        matches!(outcome, Err(Error::Cancelled { completed: 0 })),
        "{outcome:?}"
    );
    assert_eq!(n, 0);
}
