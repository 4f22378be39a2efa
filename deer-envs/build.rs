//! Links the venv's MuJoCo and libpython into this package's tests (see `deer-build`).
fn main() {
    deer_build::link_native_runtime(deer_build::Runtime::from_features());
}
