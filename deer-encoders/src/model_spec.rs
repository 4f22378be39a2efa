//! [`ModelSpec`]: the `[model]` table of a pretraining spec and of online-DEER, read as the
//! model plugin its `type` names, or the built-in `gru` when it names none.

use deer_core::registry::{self, PluginKind};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::seq2seq_model::Seq2SeqModelSpec;

/// The model a spec's `[model]` table names; without a `type`, the built-in `gru` (so
/// specs written before models were plugins read as they did).
#[derive(Debug)]
pub struct ModelSpec(pub Box<dyn Seq2SeqModelSpec>);

/// The model of a `[model]` table without `type`.
pub const DEFAULT_MODEL: &str = "gru";

impl ModelSpec {
    /// The spec of `value` (a `[model]` table), checking its `type` against the registry
    /// ("unknown model `gr`; did you mean `gru`?").
    pub fn from_value(mut value: toml::Value) -> std::result::Result<Self, String> {
        let found = value.type_str();
        let table = value
            .as_table_mut()
            .ok_or_else(|| format!("`model` must be a table, found {found}"))?;
        let name = match table.get("type") {
            None => {
                table.insert("type".into(), toml::Value::String(DEFAULT_MODEL.into()));
                DEFAULT_MODEL.to_string()
            }
            Some(toml::Value::String(name)) => name.clone(),
            Some(other) => {
                return Err(format!(
                    "`model.type` must be a string naming a model, found {}",
                    other.type_str()
                ));
            }
        };
        registry::check_known(PluginKind::Model, &name)?;
        value
            .try_into::<Box<dyn Seq2SeqModelSpec>>()
            .map(Self)
            .map_err(|e| format!("in [model] (`{name}`): {}", e.to_string().trim_end()))
    }
}

impl Default for ModelSpec {
    fn default() -> Self {
        Self(Box::new(crate::gru_model::GruModelSpec::default()))
    }
}

impl Clone for ModelSpec {
    fn clone(&self) -> Self {
        Self(self.0.clone_spec())
    }
}

impl Serialize for ModelSpec {
    fn serialize<S: Serializer>(&self, serializer: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for ModelSpec {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> std::result::Result<Self, D::Error> {
        let value = toml::Value::deserialize(deserializer)?;
        Self::from_value(value).map_err(serde::de::Error::custom)
    }
}
