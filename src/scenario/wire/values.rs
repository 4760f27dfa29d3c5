//! The value types of the format that more than one section uses, each with its own
//! reading and schema: three per-axis gains (a number means the same on every axis) and
//! an inertia (principal moments or a symmetric matrix).

use std::borrow::Cow;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use quadsim_core::bounds;

/// Three gains, one per axis; a single number means the same on every axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Value", into = "[f64; 3]")]
pub struct Gain3(pub [f64; 3]);

impl TryFrom<Value> for Gain3 {
    type Error = String;
    fn try_from(v: Value) -> Result<Gain3, String> {
        const RULE: &str = "expected a number or an array of 3 numbers";
        match &v {
            Value::Number(n) => n
                .as_f64()
                .map(|x| Gain3([x; 3]))
                .ok_or_else(|| RULE.to_string()),
            Value::Array(a) if a.len() == 3 => {
                let mut out = [0.0; 3];
                for (i, x) in a.iter().enumerate() {
                    out[i] = x.as_f64().ok_or_else(|| RULE.to_string())?;
                }
                Ok(Gain3(out))
            }
            _ => Err(RULE.to_string()),
        }
    }
}

impl JsonSchema for Gain3 {
    fn schema_name() -> Cow<'static, str> {
        "Gain3".into()
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "One gain per axis (x, y, z); a single number means the same on every axis.",
            "oneOf": [
                { "type": "number", "minimum": bounds::MIN_POSITIVE },
                { "type": "array", "items": { "type": "number", "minimum": bounds::MIN_POSITIVE }, "minItems": 3, "maxItems": 3 }
            ]
        })
    }
}

impl From<Gain3> for [f64; 3] {
    fn from(g: Gain3) -> [f64; 3] {
        g.0
    }
}

/// Inertia: `[Ixx, Iyy, Izz]` (principal axes) or a full symmetric 3×3 matrix, kg·m².
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Value", into = "[[f64; 3]; 3]")]
pub struct Inertia(pub [[f64; 3]; 3]);

impl TryFrom<Value> for Inertia {
    type Error = String;
    fn try_from(v: Value) -> Result<Inertia, String> {
        const RULE: &str = "expected [Ixx, Iyy, Izz] or a 3x3 array of numbers";
        let Value::Array(rows) = &v else {
            return Err(RULE.into());
        };
        if rows.len() != 3 {
            return Err(RULE.into());
        }
        if rows.iter().all(Value::is_number) {
            let d: Vec<f64> = rows.iter().filter_map(Value::as_f64).collect();
            return Ok(Inertia([
                [d[0], 0.0, 0.0],
                [0.0, d[1], 0.0],
                [0.0, 0.0, d[2]],
            ]));
        }
        let mut m = [[0.0; 3]; 3];
        for (i, row) in rows.iter().enumerate() {
            let Value::Array(r) = row else {
                return Err(RULE.into());
            };
            if r.len() != 3 {
                return Err(RULE.into());
            }
            for (j, x) in r.iter().enumerate() {
                m[i][j] = x.as_f64().ok_or_else(|| RULE.to_string())?;
            }
        }
        Ok(Inertia(m))
    }
}

impl JsonSchema for Inertia {
    fn schema_name() -> Cow<'static, str> {
        "Inertia".into()
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        let row =
            json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 });
        json_schema!({
            "description": "Inertia about the centre of mass in body axes, kg m^2: [Ixx, Iyy, Izz] or a symmetric 3x3 matrix.",
            "oneOf": [
                row.clone(),
                { "type": "array", "items": row, "minItems": 3, "maxItems": 3 }
            ]
        })
    }
}

impl From<Inertia> for [[f64; 3]; 3] {
    fn from(i: Inertia) -> [[f64; 3]; 3] {
        i.0
    }
}
