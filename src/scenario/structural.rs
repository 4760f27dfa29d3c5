//! Every structural problem of a scenario document at once, read from the scenario
//! files' JSON Schema (`scenario::scenario_schema`, derived from the serde types): a
//! wrong type, a missing or unknown field, an unknown kind, a list of the wrong length,
//! each at its path, with what the field takes in the file's terms ("a number in kg,
//! between 1e-5 and 1e5"). serde stops at the first problem; this walk is run only when
//! serde found one, so a valid file pays nothing for it. It knows the few keywords the
//! derived schema uses (`$ref`, `oneOf`/`anyOf`, `type`, `properties`, `required`,
//! `additionalProperties`, `items`, `minItems`/`maxItems`, `const`, `enum`, bounds), and
//! checks shapes only: the bounds are the core's to check, once the shape is right.

use serde_json::{Map, Value};

use crate::scenario::problem::Problem;

/// The structural problems of `doc` against `schema` (a root with `$defs`), in the
/// document's order.
pub fn problems(schema: &Value, doc: &Value) -> Vec<Problem> {
    let mut walk = Walk {
        root: schema,
        found: Vec::new(),
    };
    walk.check(schema, doc, String::new());
    // By path: serde_json's maps are sorted, so this is the order of the keys, with each
    // object's missing fields among its present ones.
    walk.found.sort_by(|a, b| a.path.cmp(&b.path));
    walk.found
}

struct Walk<'a> {
    root: &'a Value,
    found: Vec<Problem>,
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

fn types(node: &Value) -> Vec<&str> {
    match &node["type"] {
        Value::String(t) => vec![t.as_str()],
        Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
        _ => Vec::new(),
    }
}

fn is_type(t: &str, v: &Value) -> bool {
    match t {
        "null" => v.is_null(),
        "boolean" => v.is_boolean(),
        "string" => v.is_string(),
        "number" => v.is_number(),
        "integer" => v.is_i64() || v.is_u64(),
        "array" => v.is_array(),
        "object" => v.is_object(),
        _ => true,
    }
}

fn what_value_is(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        Value::String(s) if s.chars().count() <= 24 => format!("the string {s:?}"),
        Value::String(_) => "a string".into(),
        Value::Array(a) => format!("an array of {}", a.len()),
        Value::Object(_) => "an object".into(),
    }
}

/// The unit of a field, when its description starts with one (`kg. Default 1.2.`).
fn unit(node: &Value) -> Option<&str> {
    let d = node["description"].as_str()?;
    let first = d.split(". ").next()?.trim_end_matches('.');
    let unit_like = first
        .chars()
        .all(|c| c.is_alphanumeric() || "/·^²³".contains(c));
    (!first.is_empty() && first.len() <= 12 && unit_like).then_some(first)
}

fn number(x: &Value) -> String {
    x.as_f64()
        .map_or_else(|| x.to_string(), |v| format!("{v:e}"))
}

/// The bounds of a number, as a reader says them.
fn bounds(node: &Value) -> Option<String> {
    let min = node.get("minimum").filter(|m| m.is_number());
    let max = node.get("maximum").filter(|m| m.is_number());
    // The smallest normal double is how the schema says "> 0" (a subnormal is no value).
    let positive = |m: &Value| m.as_f64().is_some_and(|m| m > 0.0 && m < 1e-300);
    match (min, max) {
        (Some(lo), Some(hi)) if positive(lo) => Some(format!("> 0 and <= {}", number(hi))),
        (Some(lo), Some(hi)) => Some(format!("between {} and {}", number(lo), number(hi))),
        (Some(lo), None) if lo.as_f64() == Some(0.0) => Some(">= 0".into()),
        (Some(lo), None) if positive(lo) => Some("> 0".into()),
        (Some(lo), None) => Some(format!(">= {}", number(lo))),
        (None, Some(hi)) => Some(format!("<= {}", number(hi))),
        (None, None) => None,
    }
}

impl<'a> Walk<'a> {
    fn deref(&self, mut node: &'a Value) -> &'a Value {
        let root: &'a Value = self.root;
        while let Some(r) = node.get("$ref").and_then(Value::as_str) {
            let name = r.rsplit('/').next().unwrap_or_default();
            node = &root["$defs"][name];
        }
        node
    }

    /// What a node takes, in a few words: "a number in kg, > 0", "an array of 3 numbers
    /// in m, each between -1e6 and 1e6", "one of `cylinder`, `sphere`".
    fn takes(&self, node: &'a Value) -> String {
        let node = self.deref(node);
        if let Some(variants) = node
            .get("oneOf")
            .or_else(|| node.get("anyOf"))
            .and_then(Value::as_array)
        {
            let variants: Vec<&Value> = variants
                .iter()
                .map(|v| self.deref(v))
                .filter(|v| v["type"] != "null")
                .collect();
            // Named values (a documented enum is a `oneOf` of `const`s): say which.
            let names: Option<Vec<String>> = variants
                .iter()
                .map(|v| {
                    v.get("const").map(|c| {
                        format!(
                            "`{}`",
                            c.as_str().map_or_else(|| c.to_string(), str::to_string)
                        )
                    })
                })
                .collect();
            if let Some(names) = names.filter(|n| !n.is_empty()) {
                return format!("one of {}", names.join(", "));
            }
            let mut shapes: Vec<String> = variants.into_iter().map(|v| self.takes(v)).collect();
            shapes.dedup();
            return shapes.join(" or ");
        }
        if let Some(values) = node["enum"].as_array() {
            let names: Vec<String> = values
                .iter()
                .map(|v| {
                    format!(
                        "`{}`",
                        v.as_str().map_or_else(|| v.to_string(), str::to_string)
                    )
                })
                .collect();
            return format!("one of {}", names.join(", "));
        }
        let (one, _, bound) = self.noun(node);
        match bound {
            Some(b) => format!("{one}, {b}"),
            None => one,
        }
    }

    /// A node's noun, singular and plural (with its unit), and its bounds.
    fn noun(&self, node: &'a Value) -> (String, String, Option<String>) {
        let node = self.deref(node);
        let ts: Vec<&str> = types(node).into_iter().filter(|t| *t != "null").collect();
        let (one, many) = match ts.first().copied() {
            Some("number") => ("a number", "numbers"),
            Some("integer") => ("an integer", "integers"),
            Some("string") => ("a string", "strings"),
            Some("boolean") => return ("true or false".into(), "booleans".into(), None),
            Some("object") => ("an object", "objects"),
            Some("array") => {
                let (_, items, each) = self.noun(&node["items"]);
                let n = match (node["minItems"].as_u64(), node["maxItems"].as_u64()) {
                    (Some(a), Some(b)) if a == b => format!("{a} "),
                    _ => String::new(),
                };
                return (
                    format!("an array of {n}{items}"),
                    format!("arrays of {n}{items}"),
                    each.map(|b| format!("each {b}")),
                );
            }
            _ => ("a value", "values"),
        };
        let numeric = matches!(ts.first().copied(), Some("number" | "integer"));
        match unit(node).filter(|_| numeric) {
            Some(u) => (
                format!("{one} in {u}"),
                format!("{many} in {u}"),
                bounds(node),
            ),
            None => (
                one.to_string(),
                many.to_string(),
                numeric.then(|| bounds(node)).flatten(),
            ),
        }
    }

    fn push(&mut self, path: String, message: String) {
        self.found.push(Problem { path, message });
    }

    fn check(&mut self, node: &'a Value, v: &Value, path: String) {
        let node = self.deref(node);
        if let Some(variants) = node
            .get("oneOf")
            .or_else(|| node.get("anyOf"))
            .and_then(Value::as_array)
        {
            self.variants(node, variants, v, path);
            return;
        }
        let ts = types(node);
        if !ts.is_empty() && !ts.iter().any(|t| is_type(t, v)) {
            let message = format!("expected {}, not {}", self.takes(node), what_value_is(v));
            self.push(path, message);
            return;
        }
        if let Some(c) = node.get("const")
            && c != v
        {
            self.push(path, format!("expected {c}, not {}", what_value_is(v)));
            return;
        }
        if let Some(values) = node["enum"].as_array()
            && v.is_string()
            && !values.contains(v)
        {
            let message = format!("expected {}, not {}", self.takes(node), what_value_is(v));
            self.push(path, message);
            return;
        }
        match v {
            Value::Object(map) => self.object(node, map, &path),
            Value::Array(items) => {
                let (lo, hi) = (node["minItems"].as_u64(), node["maxItems"].as_u64());
                let n = items.len() as u64;
                if lo.is_some_and(|lo| n < lo) || hi.is_some_and(|hi| n > hi) {
                    let message =
                        format!("expected {}, not {}", self.takes(node), what_value_is(v));
                    self.push(path, message);
                    return;
                }
                if let Some(item) = node.get("items").filter(|i| i.is_object()) {
                    for (i, x) in items.iter().enumerate() {
                        self.check(item, x, format!("{path}[{i}]"));
                    }
                }
            }
            _ => {}
        }
    }

    fn object(&mut self, node: &'a Value, map: &Map<String, Value>, path: &str) {
        let props = node["properties"].as_object();
        for name in node["required"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(Value::as_str)
        {
            if !map.contains_key(name) {
                let takes = props
                    .and_then(|p| p.get(name))
                    .map(|n| self.takes(n))
                    .unwrap_or_default();
                self.push(join(path, name), format!("missing field `{name}`: {takes}"));
            }
        }
        for (key, value) in map {
            match props.and_then(|p| p.get(key)) {
                Some(child) => self.check(child, value, join(path, key)),
                None if node["additionalProperties"] == Value::Bool(false) => {
                    let known: Vec<String> = props
                        .into_iter()
                        .flat_map(|p| p.keys())
                        .map(|k| format!("`{k}`"))
                        .collect();
                    let message = if known.is_empty() {
                        format!("unknown field `{key}`, there are no fields")
                    } else {
                        format!(
                            "unknown field `{key}`, expected one of {}",
                            known.join(", ")
                        )
                    };
                    self.push(join(path, key), message);
                }
                None => {
                    if let Some(extra) = node.get("additionalProperties").filter(|a| a.is_object())
                    {
                        self.check(extra, value, join(path, key));
                    }
                }
            }
        }
    }

    /// A union: a tagged one (each variant an object whose tag property is a `const`) is
    /// checked as the variant the tag names; any other takes the first variant that fits.
    fn variants(&mut self, node: &'a Value, variants: &'a [Value], v: &Value, path: String) {
        let tag = variants.iter().find_map(|var| {
            self.deref(var)["properties"]
                .as_object()?
                .iter()
                .find_map(|(k, p)| p.get("const").map(|_| k.clone()))
        });
        if let Some(tag) = tag {
            let names: Vec<String> = variants
                .iter()
                .filter_map(|var| {
                    self.deref(var)["properties"][&tag]["const"]
                        .as_str()
                        .map(|n| format!("`{n}`"))
                })
                .collect();
            let Some(map) = v.as_object() else {
                self.push(
                    path,
                    format!(
                        "expected an object with `{tag}` one of {}, not {}",
                        names.join(", "),
                        what_value_is(v)
                    ),
                );
                return;
            };
            let Some(kind) = map.get(&tag) else {
                self.push(
                    join(&path, &tag),
                    format!("missing field `{tag}`: one of {}", names.join(", ")),
                );
                return;
            };
            let chosen = variants
                .iter()
                .find(|var| self.deref(var)["properties"][&tag]["const"] == *kind);
            match chosen {
                Some(var) => self.check(var, v, path),
                None => self.push(
                    join(&path, &tag),
                    format!(
                        "unknown {tag} {}, expected one of {}",
                        kind.as_str()
                            .map_or_else(|| what_value_is(kind), |k| format!("`{k}`")),
                        names.join(", ")
                    ),
                ),
            }
            return;
        }
        // Untagged: a variant of the value's type (a gain: a number or three; an inertia:
        // three moments or a matrix; an optional field: null or its value). One such
        // variant: its problems; several: the first that fits, else what they all take.
        let fitting: Vec<&'a Value> = variants
            .iter()
            .filter(|var| {
                let ts = types(self.deref(var));
                ts.is_empty() || ts.iter().any(|t| is_type(t, v))
            })
            .collect();
        if let [only] = fitting[..] {
            self.check(only, v, path);
            return;
        }
        let fits = fitting.iter().any(|var| {
            let mut trial = Walk {
                root: self.root,
                found: Vec::new(),
            };
            trial.check(var, v, path.clone());
            trial.found.is_empty()
        });
        if !fits {
            let message = format!("expected {}, not {}", self.takes(node), what_value_is(v));
            self.push(path, message);
        }
    }
}
