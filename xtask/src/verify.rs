//! `cargo xtask verify`: opsurf against the stored peer outputs.
//!
//! Each check measures one error (a relative difference, a count mismatch) and compares it with
//! the tolerance stated where the check is defined.
//! The table goes to stdout, the same records to `target/verify.json`
//! (`{"shared": path, "checks": [{"name", "value", "tolerance", "pass", "detail"}], "passed": bool}`).

use crate::shared::{shared_dir, target_dir};
use anyhow::{Context, Result, bail};
use serde::Serialize;

/// One reference check: `pass` is `value <= tolerance` (and `value` finite).
#[derive(Debug, Serialize)]
pub(crate) struct Check {
    /// What is compared, e.g. `tosca_cat0_5k/W vs stiffness_cotan.mtx`.
    pub(crate) name: String,
    /// The measured error.
    pub(crate) value: f64,
    /// The largest acceptable error.
    pub(crate) tolerance: f64,
    /// Whether the check passed.
    pub(crate) pass: bool,
    /// Context: the worst entry, or the error that prevented the check.
    pub(crate) detail: String,
}

impl Check {
    /// A measured check.
    pub(crate) fn measured(
        name: impl Into<String>,
        value: f64,
        tolerance: f64,
        detail: impl Into<String>,
    ) -> Self {
        Self {
            name: name.into(),
            value,
            tolerance,
            pass: value.is_finite() && value <= tolerance,
            detail: detail.into(),
        }
    }

    /// A check that could not run (a file missing or failing to load): always a failure.
    pub(crate) fn failed(name: impl Into<String>, error: &anyhow::Error) -> Self {
        Self { name: name.into(), value: f64::NAN, tolerance: 0.0, pass: false, detail: format!("{error:#}") }
    }
}

#[derive(Serialize)]
struct Report<'a> {
    shared: String,
    passed: bool,
    checks: &'a [Check],
}

/// Runs every check, prints the table, writes `target/verify.json`.
pub(crate) fn run() -> Result<()> {
    let Some(shared) = shared_dir() else {
        bail!(
            "no shared data: set OPSURF_SHARED or place the shared directory at ../shared beside the repository"
        );
    };
    let mut checks = Vec::new();
    // `OPSURF_VERIFY_ONLY=text` runs only the groups whose name contains `text`;
    // `OPSURF_VERIFY_EXTENDED=1` adds the extended groups (long, or goals not yet met).
    let only = std::env::var("OPSURF_VERIFY_ONLY").ok();
    let extended = std::env::var("OPSURF_VERIFY_EXTENDED").is_ok_and(|v| v == "1");
    let extra: &[crate::checks::Group] = if extended { crate::checks::EXTENDED_GROUPS } else { &[] };
    for group in crate::checks::GROUPS.iter().chain(extra) {
        if only.as_deref().is_some_and(|o| !group.name.contains(o)) {
            continue;
        }
        eprintln!("verify: {}", group.name);
        let t = std::time::Instant::now();
        (group.run)(&shared, &mut checks);
        eprintln!("verify: {:.1} s", t.elapsed().as_secs_f64());
    }
    if checks.is_empty() {
        bail!("no checks ran");
    }
    print_table(&checks);
    let passed = checks.iter().all(|c| c.pass);
    let report = Report { shared: shared.display().to_string(), passed, checks: &checks };
    let out = target_dir()?.join("verify.json");
    std::fs::write(&out, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", out.display()))?;
    let n_failed = checks.iter().filter(|c| !c.pass).count();
    eprintln!("verify: {} checks, {} failed; report in {}", checks.len(), n_failed, out.display());
    if n_failed > 0 {
        bail!("{n_failed} of {} reference checks failed", checks.len());
    }
    Ok(())
}

#[allow(clippy::print_stdout)]
fn print_table(checks: &[Check]) {
    let width = checks.iter().map(|c| c.name.len()).max().unwrap_or(5).max(5);
    println!("{:<width$}  {:>11}  {:>9}  pass  detail", "check", "value", "tolerance");
    for c in checks {
        let pass = if c.pass { "ok" } else { "FAIL" };
        println!("{:<width$}  {:>11.3e}  {:>9.1e}  {:<4}  {}", c.name, c.value, c.tolerance, pass, c.detail);
    }
}
