//! The checks every native env's spec shares, read from its serialized fields (so a new
//! field is checked without code): every number finite, each `*_range` pair a range
//! (infinite ends allowed, e.g. Hopper's `healthy_z_range = [0.7, inf]`), `frame_skip` in
//! `1..=1000`, `max_episode_steps` at least 1, `xml_file` not empty.

use deer_core::{EnvSpec, Error, Result, bounds};
use serde::Serialize;

/// The most MuJoCo steps per env step.
const MAX_FRAME_SKIP: usize = 1_000;

/// Checks the fields of the native env spec `spec` (see the module docs); errors name the
/// env and the field.
pub(crate) fn validate_native<S: EnvSpec + Serialize>(spec: &S) -> Result<()> {
    let name = spec.typetag_name();
    let value = toml::Value::try_from(spec)
        .map_err(|e| Error::spec(format!("{name}: cannot serialize the spec: {e}")))?;
    let toml::Value::Table(fields) = value else {
        return Err(Error::spec(format!("{name}: the spec is not a table")));
    };
    for (key, value) in &fields {
        let field = format!("{name}: {key}");
        match (key.as_str(), value) {
            (_, toml::Value::Float(v)) => bounds::finite(&field, *v)?,
            (k, toml::Value::Array(pair)) if k.ends_with("_range") => {
                let number = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64));
                match (
                    pair.as_slice(),
                    pair.iter().map(number).collect::<Option<Vec<_>>>(),
                ) {
                    ([_, _], Some(ends)) => bounds::range(&field, ends[0], ends[1])?,
                    _ => {
                        return Err(Error::spec(format!(
                            "{field} must be two numbers [low, high]"
                        )));
                    }
                }
            }
            ("frame_skip", toml::Value::Integer(v)) => {
                bounds::size(&field, usize::try_from(*v).unwrap_or(0), 1, MAX_FRAME_SKIP)?
            }
            ("max_episode_steps", toml::Value::Integer(v)) => {
                bounds::count(&field, u64::try_from(*v).unwrap_or(0), 1)?
            }
            ("xml_file", toml::Value::String(path)) => {
                bounds::path(&field, std::path::Path::new(path))?
            }
            _ => {}
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::pendulum::PendulumSpec;
    use deer_core::EnvSpec;

    fn error(spec: &dyn EnvSpec) -> String {
        spec.validate().unwrap_err().to_string()
    }

    #[test]
    fn pendulum_fields_are_checked() {
        PendulumSpec::default().validate().unwrap();
        let nan_g = PendulumSpec {
            g: f64::NAN,
            ..Default::default()
        };
        assert_eq!(error(&nan_g), "pendulum: g = NaN must be finite");
        let no_steps = PendulumSpec {
            max_episode_steps: 0,
            ..Default::default()
        };
        assert!(error(&no_steps).contains("max_episode_steps = 0"));
    }

    #[cfg(feature = "mujoco")]
    #[test]
    fn mujoco_defaults_pass_and_bad_fields_are_named() {
        use crate::mujoco::{HalfCheetahSpec, HopperSpec};
        HalfCheetahSpec::default().validate().unwrap();
        HopperSpec::default().validate().unwrap();
        let nan_cost = HalfCheetahSpec {
            ctrl_cost_weight: f64::NAN,
            ..Default::default()
        };
        assert_eq!(
            error(&nan_cost),
            "half_cheetah: ctrl_cost_weight = NaN must be finite"
        );
        let inf_noise = HalfCheetahSpec {
            reset_noise_scale: f64::INFINITY,
            ..Default::default()
        };
        assert!(error(&inf_noise).contains("reset_noise_scale = inf"));
        let no_skip = HalfCheetahSpec {
            frame_skip: 0,
            ..Default::default()
        };
        assert!(error(&no_skip).starts_with("half_cheetah: frame_skip = 0 must be between 1"));
        let upside_down = HopperSpec {
            healthy_z_range: (1.0, 0.5),
            ..Default::default()
        };
        assert!(error(&upside_down).contains("healthy_z_range = [1, 0.5]"));
        let open_range = HopperSpec {
            healthy_z_range: (0.7, f64::INFINITY),
            ..Default::default()
        };
        open_range.validate().unwrap();
    }
}
