//! The native ports against gymnasium itself, through the embedded interpreter: from the same
//! states, the same 300 random actions give bit-identical observations, rewards and flags.
#![allow(clippy::unwrap_used)]

/// Built without Python or MuJoCo there is no gymnasium to compare with: the test is
/// ignored (so it counts as neither a pass nor a failure), with the reason.
#[cfg(not(all(feature = "mujoco", feature = "python")))]
#[test]
#[ignore = "the cross-checks need the `mujoco` and `python` features (the defaults) and the \
            project venv (scripts/setup-python)"]
fn cross_checks_need_python_and_mujoco() {}

#[cfg(all(feature = "mujoco", feature = "python"))]
mod cross_check {
    use deer_core::EnvSpec;
    use deer_envs::PendulumSpec;
    use deer_envs::mujoco::{
        AntSpec, HalfCheetahSpec, HopperSpec, ReacherSpec, SwimmerSpec, Walker2dSpec,
    };
    use deer_envs::python::{Differences, verify};

    fn check(spec: &dyn EnvSpec) -> Differences {
        let (id, diff) = verify(spec, 300, 7).unwrap();
        eprintln!("{id}: {diff:?}");
        assert!(diff.identical(), "{id}: {diff:#?}");
        assert_eq!(diff.steps, 300);
        diff
    }

    #[test]
    fn pendulum_matches_gymnasium() {
        check(&PendulumSpec::default());
    }

    #[test]
    fn half_cheetah_matches_gymnasium() {
        check(&HalfCheetahSpec::default());
    }

    #[test]
    fn hopper_matches_gymnasium_across_terminations() {
        assert!(check(&HopperSpec::default()).terminations > 0);
    }

    #[test]
    fn walker2d_matches_gymnasium_across_terminations() {
        assert!(check(&Walker2dSpec::default()).terminations > 0);
    }

    #[test]
    fn ant_matches_gymnasium_across_terminations() {
        assert!(check(&AntSpec::default()).terminations > 0);
    }

    #[test]
    fn swimmer_matches_gymnasium() {
        check(&SwimmerSpec::default());
    }

    #[test]
    fn reacher_matches_gymnasium_across_time_limits() {
        assert!(check(&ReacherSpec::default()).truncations > 0);
    }
}
