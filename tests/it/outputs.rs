//! Outputs read back: Parquet columns, units and metadata; columnar JSON; the recorded
//! vehicle is exactly the scenario's (prior-art bug 9: a simulator that silently replaced
//! the inertia).

use quadsim::output::{COLUMNS, read_parquet_columns, write_parquet, write_run_json};
use quadsim::runner::{run_collect, run_parquet};
use quadsim::scenario::parse;
use quadsim_core::ResourceLimits;
use serde_json::Value;

fn report_run(name: &str) -> quadsim::runner::RunResult {
    let bytes = std::fs::read(crate::support::root().join("scenarios").join(name)).unwrap();
    let (file, scenario) = parse(&bytes, &ResourceLimits::default()).unwrap();
    run_collect(&file, &scenario, |_| std::ops::ControlFlow::Continue(()))
}

#[test]
fn parquet_round_trips_columns_units_and_provenance() {
    let r = report_run("report-5-apf-hierarchical.json");
    let bytes = write_parquet(&r.meta, &r.summary, r.trajectory.clone()).unwrap();
    assert_eq!(&bytes[..4], b"PAR1");
    let (columns, kv) = read_parquet_columns(bytes.clone()).unwrap();
    assert_eq!(columns.len(), COLUMNS.len() + 1);
    for ((name, values), (def, expected)) in columns
        .iter()
        .zip(COLUMNS.iter().zip(&r.trajectory.columns))
    {
        assert_eq!(name, def.name);
        assert_eq!(values, expected, "{name}");
    }
    let (clearance_name, clearance) = columns.last().unwrap();
    assert_eq!(clearance_name, "min_clearance_m");
    assert_eq!(clearance.len(), r.trajectory.len());
    assert!(clearance.iter().all(|c| c.is_finite()));
    assert_eq!(kv["quadsim.frame"], "NED");
    assert_eq!(kv["quadsim.engine_version"], quadsim_core::ENGINE_VERSION);
    assert_eq!(kv["quadsim.seed"], "0");
    let summary: Value = serde_json::from_str(&kv["quadsim.summary"]).unwrap();
    assert_eq!(summary["outcome"], "goal_reached");
    let scenario: Value = serde_json::from_str(&kv["quadsim.scenario"]).unwrap();
    assert_eq!(
        scenario["obstacles"][0]["center_xy_m"],
        serde_json::json!([8.0, 0.0])
    );
    // Units live in each field's metadata.
    let builder = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(
        bytes::Bytes::from(bytes),
    )
    .unwrap();
    let schema = builder.schema();
    assert_eq!(
        schema.field_with_name("thrust_n").unwrap().metadata()["unit"],
        "N"
    );
    assert_eq!(
        schema.field_with_name("z_m").unwrap().metadata()["unit"],
        "m"
    );
}

#[test]
fn json_result_is_columnar_with_units_and_the_exact_vehicle() {
    let r = report_run("report-1-hierarchical-low-gains.json");
    let parquet = write_parquet(&r.meta, &r.summary, r.trajectory.clone()).unwrap();
    let mut text = Vec::new();
    write_run_json(bytes::Bytes::from(parquet), &mut text).unwrap();
    let doc: Value = serde_json::from_slice(&text).unwrap();
    // The streamed text is the document serde_json writes for the same value (sorted
    // keys, shortest round-trip numbers): clients see no difference from a built one.
    assert_eq!(serde_json::to_vec(&doc).unwrap(), text);
    for (def, col) in COLUMNS.iter().zip(&r.trajectory.columns) {
        let got: Vec<f64> = doc["columns"][def.name]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert!(
            got.iter().zip(col).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{} differs",
            def.name
        );
    }
    assert_eq!(doc["rows"], 5001);
    assert_eq!(doc["meta"]["rows"], 5001);
    assert_eq!(
        doc["summary"],
        quadsim::output::summary_json(&r.meta, &r.summary)
    );
    let cols = doc["columns"].as_object().unwrap();
    assert_eq!(cols.len(), COLUMNS.len() + 1);
    assert_eq!(cols["t_s"].as_array().unwrap().len(), 5001);
    assert!(
        cols["min_clearance_m"]
            .as_array()
            .unwrap()
            .iter()
            .all(Value::is_null)
    );
    assert_eq!(doc["units"]["tau_x_nm"], "N m");
    assert_eq!(doc["meta"]["vehicle"]["mass_kg"], 1.2);
    assert_eq!(
        doc["meta"]["vehicle"]["inertia_kg_m2"],
        serde_json::json!([[1.2416, 0.0, 0.0], [0.0, 1.2416, 0.0], [0.0, 0.0, 2.4832]])
    );
    assert_eq!(doc["meta"]["frame"], "NED");
}

/// A run longer than one buffered chunk (8 192 rows) and one row group (65 536 rows):
/// Parquet written sample by sample as the run goes is byte for byte the Parquet of the
/// collected run, so streaming changes memory, not results.
#[test]
fn parquet_streamed_during_the_run_equals_the_collected_encoding() {
    let bytes =
        std::fs::read(crate::support::root().join("scenarios/report-4-geometric.json")).unwrap();
    let mut doc: Value = serde_json::from_slice(&bytes).unwrap();
    doc["simulation"]["duration_s"] = serde_json::json!(70.0);
    doc["simulation"]["output_rate_hz"] = serde_json::json!(1000.0);
    let (file, scenario) = parse(
        &serde_json::to_vec(&doc).unwrap(),
        &ResourceLimits::default(),
    )
    .unwrap();
    let collected = run_collect(&file, &scenario, |_| std::ops::ControlFlow::Continue(()));
    assert_eq!(collected.trajectory.len(), 70_001);
    let whole = write_parquet(
        &collected.meta,
        &collected.summary,
        collected.trajectory.clone(),
    )
    .unwrap();
    let meta = quadsim::runner::meta_for(&file, &scenario, file.canonical_json());
    let (_, _, streamed) = run_parquet(meta, &scenario, Vec::new(), |_| {
        std::ops::ControlFlow::Continue(())
    })
    .unwrap();
    assert!(
        whole == streamed,
        "streamed Parquet differs from the collected encoding"
    );
    let meta = parquet::file::reader::FileReader::metadata(
        &parquet::file::serialized_reader::SerializedFileReader::new(bytes::Bytes::from(streamed))
            .unwrap(),
    )
    .clone();
    assert_eq!(meta.num_row_groups(), 2, "row groups of 65 536 rows");
}
