//! `f64` fields in the JSON files deer writes and reads back (`summary.json`, a
//! checkpoint's `trainer_state.json`): finite values as JSON numbers, NaN and infinities
//! as the strings `"NaN"`, `"inf"` and `"-inf"`. serde_json would write those as `null`,
//! which no `f64` field can read back, so one NaN return made a run folder unreadable.
//!
//! Use with `#[serde(with = "crate::json_float")]` on an `f64`, or the [`option`] and
//! [`vec`](mod@vec) modules on `Option<f64>` and `Vec<f64>`.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// One value: a number, or the text of a non-finite one.
#[derive(Serialize, Deserialize)]
#[serde(untagged)]
enum Repr {
    Number(f64),
    Text(String),
}

impl From<f64> for Repr {
    fn from(v: f64) -> Self {
        if v.is_finite() {
            Repr::Number(v)
        } else {
            Repr::Text(format!("{v}"))
        }
    }
}

impl Repr {
    fn value<E: serde::de::Error>(self) -> Result<f64, E> {
        match self {
            Repr::Number(v) => Ok(v),
            Repr::Text(t) => match t.as_str() {
                "NaN" => Ok(f64::NAN),
                "inf" => Ok(f64::INFINITY),
                "-inf" => Ok(f64::NEG_INFINITY),
                _ => Err(E::custom(format!(
                    "`{t}` is neither a number nor NaN, inf or -inf"
                ))),
            },
        }
    }
}

/// Writes `v` (see the module docs).
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    Repr::from(*v).serialize(s)
}

/// Reads what [`serialize`] wrote, or any JSON number.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Repr::deserialize(d)?.value()
}

/// The same for `Option<f64>` (`None` is `null`).
pub mod option {
    use super::*;

    /// Writes `v`.
    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        v.map(Repr::from).serialize(s)
    }

    /// Reads what [`serialize`] wrote.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        Option::<Repr>::deserialize(d)?.map(Repr::value).transpose()
    }
}

/// The same for `Vec<f64>`.
pub mod vec {
    use super::*;

    /// Writes `v`.
    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        v.iter()
            .copied()
            .map(Repr::from)
            .collect::<Vec<_>>()
            .serialize(s)
    }

    /// Reads what [`serialize`] wrote.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        Vec::<Repr>::deserialize(d)?
            .into_iter()
            .map(Repr::value)
            .collect::<Result<_, _>>()
            .map_err(|e: D::Error| D::Error::custom(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Serialize, Deserialize)]
    struct Row {
        #[serde(with = "super")]
        x: f64,
        #[serde(with = "super::option")]
        best: Option<f64>,
        #[serde(with = "super::vec")]
        all: Vec<f64>,
    }

    #[test]
    fn non_finite_values_round_trip_as_text_and_finite_ones_as_numbers() {
        let row = Row {
            x: f64::NAN,
            best: Some(f64::NEG_INFINITY),
            all: vec![1.5, f64::INFINITY, -0.0],
        };
        let json = serde_json::to_string(&row).unwrap();
        assert_eq!(json, r#"{"x":"NaN","best":"-inf","all":[1.5,"inf",-0.0]}"#);
        let back: Row = serde_json::from_str(&json).unwrap();
        assert!(back.x.is_nan());
        assert_eq!(back.best, Some(f64::NEG_INFINITY));
        assert_eq!(back.all[..2], [1.5, f64::INFINITY]);
        let none: Row = serde_json::from_str(r#"{"x":2,"best":null,"all":[]}"#).unwrap();
        assert_eq!((none.x, none.best), (2.0, None));
        let bad = serde_json::from_str::<Row>(r#"{"x":"lots","best":null,"all":[]}"#);
        assert!(bad.is_err());
    }
}
