//! What the JSON Schema of scenario files adds to the derived one: the single-value bounds
//! (the core's `bounds`) each field states for the validator's checks, and titles for the
//! variants of tagged sections.

use serde_json::{Value, json};

/// Names each variant of a tagged union (`ControllerFile`'s `{"type": "geometric", …}` is
/// `GeometricController`), so that generated clients name their classes after what they
/// are rather than `Type0`, `Type1`.
pub fn title_variants(name: &str, schema: &mut Value) {
    let base = name.strip_suffix("File").unwrap_or(name);
    let Some(variants) = schema.get_mut("oneOf").and_then(Value::as_array_mut) else {
        return;
    };
    for v in variants {
        let tag = v["properties"].as_object().and_then(|props| {
            props
                .values()
                .find_map(|p| p.get("const").and_then(Value::as_str))
        });
        if let (Some(tag), None) = (tag, v.get("title")) {
            let pascal: String = tag
                .split('_')
                .map(|w| {
                    let mut c = w.chars();
                    c.next()
                        .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                        .unwrap_or_default()
                })
                .collect();
            v["title"] = Value::String(format!("{pascal}{base}"));
        }
    }
}

/// Rewrites every tagged union of `schema` (a `oneOf` whose variants each fix one
/// property to a string `const`, the same property in all) as a discriminated one: the tag
/// is required and enumerated, and one `if`/`then` per variant applies that variant's
/// schema to an object carrying its tag. The two accept the same documents, but a
/// validator given a `oneOf` reports an object against every variant (check-jsonschema
/// named the hierarchical branch's fields for a geometric section), while an `if`/`then`
/// reports it against the variant its tag names only.
pub(super) fn discriminate(schema: &mut Value) {
    match schema {
        Value::Object(node) => {
            if let Some((tag, variants)) = node.get("oneOf").and_then(tagged) {
                let tags: Vec<Value> = variants.iter().map(|(t, _)| json!(t)).collect();
                let branches: Vec<Value> = variants
                    .into_iter()
                    .map(|(t, v)| {
                        json!({
                            "if": { "properties": { &tag: { "const": t } }, "required": [&tag] },
                            "then": v,
                        })
                    })
                    .collect();
                node.remove("oneOf");
                node.insert("type".into(), json!("object"));
                node.insert("required".into(), json!([&tag]));
                node.insert(
                    "properties".into(),
                    json!({ &tag: { "type": "string", "enum": tags } }),
                );
                node.insert("allOf".into(), Value::Array(branches));
            }
            for v in node.values_mut() {
                discriminate(v);
            }
        }
        Value::Array(items) => items.iter_mut().for_each(discriminate),
        _ => {}
    }
}

/// A tagged union's tag property and its variants by tag, or `None` for any other `oneOf`.
fn tagged(one_of: &Value) -> Option<(String, Vec<(String, Value)>)> {
    let variants = one_of.as_array()?;
    let mut key: Option<String> = None;
    let mut out = Vec::new();
    for v in variants {
        let (k, t) = v["properties"].as_object()?.iter().find_map(|(k, p)| {
            p.get("const")
                .and_then(Value::as_str)
                .map(|t| (k.clone(), t.to_string()))
        })?;
        if key.get_or_insert_with(|| k.clone()) != &k {
            return None;
        }
        out.push((t, v.clone()));
    }
    Some((key?, out))
}

// ---- The validator's single-value bounds, in the schema --------------------------------

/// Schema transforms stating the bounds the core checks one value against (its
/// [`bounds`]): `tests/it/scenario_format.rs` proves the schema and the validator agree at
/// each bound, and that no field the validator bounds lacks one here.
pub(crate) mod bound {
    use quadsim_core::bounds as b;
    use schemars::Schema;
    use serde_json::{Value, json};

    fn range(s: &mut Schema, min: Option<f64>, max: Option<f64>) {
        if let Some(m) = min {
            s.insert("minimum".into(), json!(m));
        }
        if let Some(m) = max {
            s.insert("maximum".into(), json!(m));
        }
    }
    /// A gain, a length, a time: finite, normal and > 0.
    pub(crate) fn positive(s: &mut Schema) {
        range(s, Some(b::MIN_POSITIVE), None);
    }
    pub(crate) fn non_negative(s: &mut Schema) {
        range(s, Some(0.0), None);
    }
    pub(crate) fn mass(s: &mut Schema) {
        range(s, Some(b::MASS_KG.0), Some(b::MASS_KG.1));
    }
    pub(crate) fn gravity(s: &mut Schema) {
        range(s, Some(b::GRAVITY_M_S2.0), Some(b::GRAVITY_M_S2.1));
    }
    pub(crate) fn dt(s: &mut Schema) {
        range(s, Some(b::DT_S.0), Some(b::DT_S.1));
    }
    /// Within ±[`b::MAX_COORDINATE_M`].
    pub(crate) fn coordinate(s: &mut Schema) {
        range(s, Some(-b::MAX_COORDINATE_M), Some(b::MAX_COORDINATE_M));
    }
    /// Each component within ±[`b::MAX_COORDINATE_M`].
    pub(crate) fn coordinates(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(-b::MAX_COORDINATE_M));
            items.insert("maximum".into(), json!(b::MAX_COORDINATE_M));
        }
    }
    /// A list of points: at most [`b::MAX_WAYPOINTS`], each component within
    /// ±[`b::MAX_COORDINATE_M`].
    pub(crate) fn waypoints(s: &mut Schema) {
        s.insert("maxItems".into(), json!(b::MAX_WAYPOINTS));
        if let Some(Value::Object(row)) = s.get_mut("items")
            && let Some(Value::Object(items)) = row.get_mut("items")
        {
            items.insert("minimum".into(), json!(-b::MAX_COORDINATE_M));
            items.insert("maximum".into(), json!(b::MAX_COORDINATE_M));
        }
    }
    /// [`b::MIN_SAMPLES`] to [`b::MAX_SAMPLES`] sample times.
    pub(crate) fn sample_times(s: &mut Schema) {
        s.insert("minItems".into(), json!(b::MIN_SAMPLES));
        s.insert("maxItems".into(), json!(b::MAX_SAMPLES));
    }
    /// At most [`b::MAX_SAMPLES`] points, each coordinate within ±[`b::MAX_COORDINATE_M`].
    pub(crate) fn sample_points(s: &mut Schema) {
        waypoints(s);
        s.insert("maxItems".into(), json!(b::MAX_SAMPLES));
    }
    /// Each component of a pinned velocity within ±[`b::PINNED_SPEED_M_S`].
    pub(crate) fn pinned_velocity(s: &mut Schema) {
        items_within(s, b::PINNED_SPEED_M_S);
    }
    /// Each component of a pinned acceleration within ±[`b::PINNED_ACCELERATION_M_S2`].
    pub(crate) fn pinned_acceleration(s: &mut Schema) {
        items_within(s, b::PINNED_ACCELERATION_M_S2);
    }
    /// A list of pinned velocities, as [`pinned_velocity`] each.
    pub(crate) fn pinned_velocities(s: &mut Schema) {
        rows_within(s, b::PINNED_SPEED_M_S);
    }
    /// A list of pinned accelerations, as [`pinned_acceleration`] each.
    pub(crate) fn pinned_accelerations(s: &mut Schema) {
        rows_within(s, b::PINNED_ACCELERATION_M_S2);
    }
    fn items_within(s: &mut Schema, max: f64) {
        // An optional vector is `"type": ["array", "null"]`: its components are `items`.
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(-max));
            items.insert("maximum".into(), json!(max));
        }
    }
    fn rows_within(s: &mut Schema, max: f64) {
        // An optional list is `"type": ["array", "null"]`: its rows are `items`.
        if let Some(Value::Object(row)) = s.get_mut("items")
            && let Some(Value::Object(items)) = row.get_mut("items")
        {
            items.insert("minimum".into(), json!(-max));
            items.insert("maximum".into(), json!(max));
        }
    }
    /// A non-empty list of at most [`b::MAX_WAYPOINTS`].
    pub(crate) fn waypoint_list(s: &mut Schema) {
        s.insert("minItems".into(), json!(1));
        s.insert("maxItems".into(), json!(b::MAX_WAYPOINTS));
    }
    /// Each component of a wind vector within ±[`b::WIND_SPEED_M_S`].
    pub(crate) fn wind_vector(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(-b::WIND_SPEED_M_S));
            items.insert("maximum".into(), json!(b::WIND_SPEED_M_S));
        }
    }
    /// A wind speed > 0, at most [`b::WIND_SPEED_M_S`].
    pub(crate) fn wind_speed(s: &mut Schema) {
        range(s, Some(b::MIN_POSITIVE), Some(b::WIND_SPEED_M_S));
    }
    /// Taylor's airspeed: at least [`b::DRYDEN_MIN_AIRSPEED_M_S`], at most
    /// [`b::WIND_SPEED_M_S`].
    pub(crate) fn airspeed(s: &mut Schema) {
        range(s, Some(b::DRYDEN_MIN_AIRSPEED_M_S), Some(b::WIND_SPEED_M_S));
    }
    /// Each component ≥ 0.
    pub(crate) fn non_negative_items(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(0.0));
        }
    }
    /// A latency: 0 to [`b::MAX_LATENCY_S`].
    pub(crate) fn latency(s: &mut Schema) {
        range(s, Some(0.0), Some(b::MAX_LATENCY_S));
    }
    /// A probability in [0, 1): the largest f64 below 1 is the maximum (the schema has
    /// no exclusive bound the validator's agreement test reads).
    pub(crate) fn probability(s: &mut Schema) {
        range(s, Some(0.0), Some(f64::from_bits(1.0f64.to_bits() - 1)));
    }
    pub(crate) fn estimator_order(s: &mut Schema) {
        s.insert("minimum".into(), json!(b::ESTIMATOR_ORDERS.0));
        s.insert("maximum".into(), json!(b::ESTIMATOR_ORDERS.1));
    }
    pub(crate) fn estimator_c0(s: &mut Schema) {
        range(s, Some(b::ESTIMATOR_C0_1_S.0), Some(b::ESTIMATOR_C0_1_S.1));
    }
    pub(crate) fn ema_alpha(s: &mut Schema) {
        range(s, Some(b::EMA_ALPHA.0), Some(b::EMA_ALPHA.1));
    }
    pub(crate) fn gamma(s: &mut Schema) {
        s.insert("enum".into(), json!(b::APF_GAMMAS));
    }
    pub(crate) fn attempts(s: &mut Schema) {
        s.insert("minimum".into(), json!(b::ESCAPE_ATTEMPTS.0));
        s.insert("maximum".into(), json!(b::ESCAPE_ATTEMPTS.1));
    }
    /// At most so many characters, none a control character (JSON Schema counts code
    /// points, as the check does).
    pub(crate) fn name(s: &mut Schema) {
        s.insert("maxLength".into(), json!(b::NAME_MAX_CHARS));
        s.insert(
            "pattern".into(),
            json!("^[^\\u0000-\\u001f\\u007f-\\u009f]*$"),
        );
    }
}
