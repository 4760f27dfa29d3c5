//! A study's tables read clean: a swept string is a string, a swept object its JSON
//! marked as such, an index and a count are integers, a drawn path carries its unit, and
//! every metric a child has is a column (Parquet types and field metadata as pyarrow and
//! polars see them, and the same values in the JSON tables).

use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use serde_json::{Value, json};

use crate::support::{Backend, quadsim, quadsim_ok, short_scenario, test_app};

#[test]
fn swept_strings_objects_counts_and_drawn_units_have_their_types() {
    let dir = crate::support::scratch("study-tables");
    let body = json!({
        "base": short_scenario("typed"),
        "keep": "summary",
        "sweep": {
            "name": ["first", "second"],
            "controller": [{ "type": "geometric" }, { "type": "hierarchical" }],
        },
        "draws": { "count": 2, "seed": 4, "parameters": {
            "vehicle.mass_kg": { "type": "uniform", "low": 1.0, "high": 1.2 },
        } },
    });
    let doc = dir.join("study.json");
    std::fs::write(&doc, body.to_string()).unwrap();
    let batch = |metrics: &str, summary: &str| {
        let (m, s) = (dir.join(metrics), dir.join(summary));
        quadsim_ok([
            "batch".as_ref(),
            doc.as_os_str(),
            "--workers".as_ref(),
            "2".as_ref(),
            "--metrics".as_ref(),
            m.as_os_str(),
            "--summary".as_ref(),
            s.as_os_str(),
        ]);
    };
    batch("metrics.json", "summary.json");
    // With no output file, a line per cell.
    let printed = quadsim(["batch".as_ref(), doc.as_os_str()]);
    let text = String::from_utf8(printed.stdout).unwrap();
    assert_eq!(text.lines().count(), 5, "a header and four cells: {text}");
    let header: Vec<&str> = text.lines().next().unwrap().split_whitespace().collect();
    assert_eq!(
        header[..7],
        [
            "controller",
            "name",
            "jobs",
            "failed",
            "success",
            "95%",
            "CI"
        ],
        "{text}"
    );
    assert!(
        text.contains("{\"type\":\"geometric\"}  "),
        "a swept object is its JSON: {text}"
    );
    batch("metrics.parquet", "summary.parquet");
    let read = |name: &str| -> Value {
        serde_json::from_slice(&std::fs::read(dir.join(name)).unwrap()).unwrap()
    };

    let m = read("metrics.json");
    assert_eq!(m["rows"], 8);
    let col = |name: &str| m["columns"][name].as_array().unwrap().clone();
    assert_eq!(
        col("name")[0],
        "first",
        "a swept string is itself, not its JSON"
    );
    let controller: Value = serde_json::from_str(col("controller")[0].as_str().unwrap()).unwrap();
    assert_eq!(controller["type"], "geometric");
    assert_eq!(m["encodings"], json!({ "controller": "json" }));
    assert_eq!(m["units"]["vehicle.mass_kg"], "kg");
    assert!(col("draw").iter().all(|d| d.is_u64()), "{:?}", col("draw"));
    assert!(
        col("steps").iter().all(|s| s.is_u64()),
        "{:?}",
        col("steps")
    );
    for metric in [
        "singular_steps",
        "rotor_saturation_time_s",
        "torque_max_z_nm",
        "nav_attitude_error_max_rad",
    ] {
        assert!(m["columns"].get(metric).is_some(), "no column {metric}");
    }

    let s = read("summary.json");
    let scol = |name: &str| s["columns"][name].as_array().unwrap().clone();
    assert_eq!(scol("jobs"), vec![json!(2); 4], "counts are integers");
    assert!(scol("steps_count").iter().all(Value::is_u64));
    assert_eq!(scol("name")[0], "first");
    assert_eq!(s["encodings"], json!({ "controller": "json" }));

    let schema = |name: &str| {
        let bytes = bytes::Bytes::from(std::fs::read(dir.join(name)).unwrap());
        ParquetRecordBatchReaderBuilder::try_new(bytes)
            .unwrap()
            .schema()
            .clone()
    };
    use arrow_schema::DataType;
    let metrics = schema("metrics.parquet");
    let field = |n: &str| metrics.field_with_name(n).unwrap().clone();
    assert_eq!(field("draw").data_type(), &DataType::Int64);
    assert_eq!(field("steps").data_type(), &DataType::Int64);
    assert_eq!(field("name").data_type(), &DataType::Utf8);
    assert_eq!(field("vehicle.mass_kg").data_type(), &DataType::Float64);
    assert_eq!(field("vehicle.mass_kg").metadata()["unit"], "kg");
    assert_eq!(field("controller").metadata()["quadsim.encoding"], "json");
    let summary = schema("summary.parquet");
    assert_eq!(
        summary.field_with_name("jobs").unwrap().data_type(),
        &DataType::Int64
    );
    assert_eq!(
        summary.field_with_name("success_rate").unwrap().data_type(),
        &DataType::Float64
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_summary_has_a_long_form_with_a_row_per_cell_and_statistic() {
    let app = test_app(Backend::Sqlite, "study-long", 2, |_| {}, None).await;
    let body = json!({
        "base": short_scenario("long"),
        "keep": "summary",
        "sweep": { "controller.kp": [4.0, 16.0] },
    });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let location = r.header("location").unwrap().to_string();
    app.wait(&location).await;
    let wide = app.get(&format!("{location}/summary")).await.json();
    let long = app
        .get(&format!("{location}/summary?form=long"))
        .await
        .json();
    let columns = wide["column_order"].as_array().unwrap().len();
    assert_eq!(
        long["rows"],
        2 * (columns - 1),
        "every value but the swept one, per cell"
    );
    assert_eq!(
        long["column_order"],
        json!(["cell", "controller.kp", "metric", "stat", "value", "unit"])
    );
    let col = |n: &str| long["columns"][n].as_array().unwrap().clone();
    let row = (0..col("cell").len())
        .find(|&i| {
            col("cell")[i] == 1
                && col("metric")[i] == "position_error_max_m"
                && col("stat")[i] == "p50"
        })
        .unwrap();
    assert_eq!(
        col("value")[row],
        wide["columns"]["position_error_max_m_p50"][1]
    );
    assert_eq!(col("unit")[row], "m");
    assert_eq!(col("controller.kp")[row], 16.0);
    // The Parquet path keeps the form; an unknown form is a bad request.
    let pq = app
        .get(&format!("{location}/summary.parquet?form=long"))
        .await;
    assert_eq!(pq.status, 200);
    let (cols, _) = quadsim::output::read_parquet_columns(pq.body).unwrap();
    assert_eq!(
        cols.iter().find(|(n, _)| n == "value").unwrap().1.len(),
        col("value").len()
    );
    assert_eq!(
        app.get(&format!("{location}/summary?form=tall"))
            .await
            .status,
        400
    );
}
