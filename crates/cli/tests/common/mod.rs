//! Helpers shared by the end-to-end tests of the `opsurf` binary (each test file includes this
//! module; not every file uses every helper).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `opsurf` binary of this build with `args`.
pub(crate) fn opsurf(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_opsurf")).args(args).output().expect("the opsurf binary runs")
}

/// The standard error of a run, as text.
pub(crate) fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A fresh scratch directory under cargo's target directory.
pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch directory");
    dir
}
