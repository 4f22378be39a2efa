//! Native MuJoCo environments: gymnasium's v5 locomotion and reaching tasks on `mujoco-rs`.
//!
//! Each env loads gymnasium's own XML from the project venv and follows its v5 source:
//! frame skip, observation, every reward term, termination, the reset noise law and the
//! time limit, with its constructor arguments as spec fields. Steps are bit-identical to
//! gymnasium from the same state (`deer env verify`, and the cross-check tests).
//!
//! * [`half_cheetah`], HalfCheetah-v5.
//! * [`hopper`], Hopper-v5.
//! * [`walker2d`], Walker2d-v5.
//! * [`ant`], Ant-v5.
//! * [`swimmer`], Swimmer-v5.
//! * [`reacher`], Reacher-v5.

pub mod ant;
mod common;
pub mod env;
pub mod half_cheetah;
pub mod hopper;
pub mod reacher;
pub mod sim;
pub mod swimmer;
pub mod walker2d;

pub use ant::{Ant, AntSpec, BodyRef};
pub use env::{MujocoEnv, MujocoTask};
pub use half_cheetah::{HalfCheetah, HalfCheetahSpec};
pub use hopper::{Hopper, HopperSpec};
pub use reacher::{Reacher, ReacherSpec};
pub use sim::MujocoSim;
pub use swimmer::{Swimmer, SwimmerSpec};
pub use walker2d::{Walker2d, Walker2dSpec};

#[cfg(test)]
mod tests {
    use std::path::PathBuf;
    use std::sync::atomic::{AtomicUsize, Ordering};

    use deer_core::{EnvSpec, Error};

    use super::*;

    /// A model with no joints (`nq = nv = 0`), a plane only.
    const NO_JOINTS: &str =
        r#"<mujoco><worldbody><geom type="plane" size="1 1 1"/></worldbody></mujoco>"#;

    /// One free body named `torso` (`nq = 7`, `nv = 6`, 2 bodies with the world).
    const ONE_FREE_BODY: &str = r#"<mujoco><worldbody><body name="torso"><freejoint/>
        <geom type="sphere" size="0.1"/></body></worldbody></mujoco>"#;

    /// Writes `xml` to a file of its own in the temp folder, removed on drop.
    struct TempXml(PathBuf);

    impl TempXml {
        fn new(xml: &str) -> Self {
            static COUNT: AtomicUsize = AtomicUsize::new(0);
            let n = COUNT.fetch_add(1, Ordering::Relaxed);
            let path = std::env::temp_dir()
                .join(format!("deer-mujoco-test-{}-{n}.xml", std::process::id()));
            std::fs::write(&path, xml).unwrap();
            Self(path)
        }

        fn xml_file(&self) -> String {
            self.0.to_str().unwrap().to_string()
        }
    }

    impl Drop for TempXml {
        fn drop(&mut self) {
            let _ = std::fs::remove_file(&self.0);
        }
    }

    fn build_err(spec: &dyn EnvSpec) -> Error {
        match spec.build() {
            Ok(_) => panic!("the spec built"),
            Err(e) => e,
        }
    }

    #[test]
    fn a_model_without_joints_is_an_error_not_a_panic() {
        let xml = TempXml::new(NO_JOINTS);
        let xml_file = xml.xml_file();
        let specs: Vec<Box<dyn EnvSpec>> = vec![
            Box::new(HalfCheetahSpec {
                xml_file: xml_file.clone(),
                ..Default::default()
            }),
            Box::new(SwimmerSpec {
                xml_file: xml_file.clone(),
                ..Default::default()
            }),
            Box::new(HopperSpec {
                xml_file: xml_file.clone(),
                ..Default::default()
            }),
            Box::new(Walker2dSpec {
                xml_file: xml_file.clone(),
                ..Default::default()
            }),
            Box::new(AntSpec {
                xml_file: xml_file.clone(),
                ..Default::default()
            }),
            Box::new(ReacherSpec {
                xml_file,
                ..Default::default()
            }),
        ];
        for spec in &specs {
            let err = build_err(spec.as_ref());
            assert!(err.to_string().contains("0 generalized positions"), "{err}");
        }
    }

    #[test]
    fn frame_skip_is_capped() {
        for frame_skip in [0, sim::MAX_FRAME_SKIP + 1, u32::MAX] {
            let spec = HalfCheetahSpec {
                frame_skip,
                ..Default::default()
            };
            let err = build_err(&spec);
            assert!(matches!(err, Error::Spec(_)), "{err:?}");
            let msg = err.to_string();
            assert!(
                msg.contains("half_cheetah") && msg.contains("1000"),
                "{msg}"
            );
        }
    }

    #[test]
    fn an_unknown_main_body_is_a_spec_error_with_a_suggestion() {
        let xml = TempXml::new(ONE_FREE_BODY);
        let ant = |main_body| AntSpec {
            xml_file: xml.xml_file(),
            main_body,
            ..Default::default()
        };
        assert!(ant(BodyRef::Name("torso".into())).build().is_ok());
        assert!(ant(BodyRef::Id(1)).build().is_ok());

        let err = build_err(&ant(BodyRef::Name("torsoo".into())));
        assert!(matches!(err, Error::Spec(_)), "{err:?}");
        let msg = err.to_string();
        assert!(msg.contains("main_body"), "{msg}");
        assert!(msg.contains("did you mean `torso`?"), "{msg}");
        assert!(msg.contains("world, torso"), "{msg}");

        let err = build_err(&ant(BodyRef::Name("to\0rso".into())));
        assert!(matches!(err, Error::Spec(_)), "{err:?}");

        let err = build_err(&ant(BodyRef::Id(2)));
        assert!(matches!(err, Error::Spec(_)), "{err:?}");
        let msg = err.to_string();
        assert!(
            msg.contains("main_body = 2") && msg.contains("world, torso"),
            "{msg}"
        );
    }
}
