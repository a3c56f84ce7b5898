//! `sweep mpi` in a build without the `mpi` feature says how to get it, instead of failing
//! obscurely; with the feature, outside `mpirun` it runs as a single rank (MPI singleton) and
//! refuses a missing grid by name. The multi-rank tests are `tests/mpi/run.sh`.

use std::process::Command;

const SWEEP: &str = env!("CARGO_BIN_EXE_sweep");

#[cfg(not(feature = "mpi"))]
#[test]
fn without_the_feature_sweep_mpi_says_how_to_rebuild() {
    let out = Command::new(SWEEP)
        .args(["mpi", "sweeps/quickstart.yaml"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("built without MPI: rebuild with --features mpi"),
        "{err}"
    );
}

#[test]
fn sweep_mpi_requires_a_grid_argument() {
    let out = Command::new(SWEEP).arg("mpi").output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("<GRID>"),
        "clap names the missing argument: {err}"
    );
}
