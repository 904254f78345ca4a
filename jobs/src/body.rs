//! The one parser of request bodies: a JSON object in which no object repeats a key.
//!
//! serde_json keeps the last of two equal keys when it builds a `Value`, while a typed struct refuses
//! them; the public endpoints read a `Value` first (a sweep's `kind` selects its type) and the worker
//! protocol reads structs, so `{"kind": "lift", …, "kind": "probe"}` was stored as a probe on one and
//! refused on the other. Every endpoint now reads its body through [`object`], which refuses a
//! repeated key naming the object it is in.

use std::fmt;

use serde::de::{self, DeserializeSeed, MapAccess, SeqAccess, Visitor};
use serde_json::{Map, Value};

use crate::field::FieldError;

/// A `Value` built by a visitor that refuses a key an object already has.
struct Strict;

impl<'de> DeserializeSeed<'de> for Strict {
    type Value = Value;

    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Value, D::Error> {
        d.deserialize_any(StrictVisitor)
    }
}

impl<'de> de::Deserialize<'de> for StrictValue {
    fn deserialize<D: de::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Strict.deserialize(d).map(StrictValue)
    }
}

/// The value [`Strict`] builds, as a `Deserialize` type so that serde_path_to_error can track where a
/// duplicate is.
struct StrictValue(Value);

struct StrictVisitor;

impl<'de> Visitor<'de> for StrictVisitor {
    type Value = Value;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a JSON value")
    }

    fn visit_bool<E>(self, v: bool) -> Result<Value, E> {
        Ok(Value::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<Value, E> {
        Ok(Value::from(v))
    }
    fn visit_str<E>(self, v: &str) -> Result<Value, E> {
        Ok(Value::String(v.to_owned()))
    }
    fn visit_string<E>(self, v: String) -> Result<Value, E> {
        Ok(Value::String(v))
    }
    fn visit_unit<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_none<E>(self) -> Result<Value, E> {
        Ok(Value::Null)
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Value, A::Error> {
        let mut out = Vec::new();
        while let Some(StrictValue(v)) = seq.next_element()? {
            out.push(v);
        }
        Ok(Value::Array(out))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Value, A::Error> {
        let mut out = Map::new();
        while let Some(key) = map.next_key::<String>()? {
            if out.contains_key(&key) {
                return Err(de::Error::custom(format!("duplicate key `{key}`")));
            }
            let StrictValue(v) = map.next_value()?;
            out.insert(key, v);
        }
        Ok(Value::Object(out))
    }
}

/// Parses `body` as one JSON object with no repeated key in any of its objects.
///
/// # Errors
/// `body` for text that is not JSON or not an object; for a repeated key, the path of the object
/// that repeats it (`body` at the top level) and the key in the reason.
pub fn object(body: &[u8]) -> Result<Value, FieldError> {
    if body.iter().find(|b| !b.is_ascii_whitespace()) != Some(&b'{') {
        return Err(FieldError::new("body", "must be a JSON object"));
    }
    let mut de = serde_json::Deserializer::from_slice(body);
    let parsed: Result<StrictValue, _> = serde_path_to_error::deserialize(&mut de);
    let v = match parsed {
        Ok(StrictValue(v)) => v,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let reason = inner.to_string();
            if reason.starts_with("duplicate key") {
                let field = if path == "." || path == "?" {
                    "body".into()
                } else {
                    path
                };
                return Err(FieldError::new(field, reason));
            }
            return Err(FieldError::new("body", format!("not valid JSON: {reason}")));
        }
    };
    de.end()
        .map_err(|e| FieldError::new("body", format!("not valid JSON: {e}")))?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_key_is_refused_naming_where() {
        let e = object(br#"{"kind": "lift", "lz": 12, "kind": "probe"}"#).unwrap_err();
        assert_eq!(e.field, "body");
        assert!(e.reason.contains("duplicate key `kind`"), "{e:?}");
        let e = object(br#"{"grid": {"dz": [1], "dz": [2]}}"#).unwrap_err();
        assert_eq!(e.field, "grid");
        assert!(e.reason.contains("duplicate key `dz`"), "{e:?}");
        let v = object(br#"{"a": [1, {"b": 2}], "c": null, "d": -0.0}"#).unwrap();
        assert_eq!(v["a"][1]["b"], 2);
        assert!(object(b"[1]").is_err());
        assert!(object(br#"{"a": 1} trailing"#).is_err());
    }
}
