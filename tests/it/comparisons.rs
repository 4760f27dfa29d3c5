//! A comparison's controllers by the names a user gives them: `label` on each entry (by
//! type alone or with gains), used in the view, the table and the stacked results;
//! refused when it repeats another's, is empty, too long or has control characters.

use serde_json::json;

use crate::support::{Backend, short_scenario, test_app};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn compared_controllers_carry_the_labels_they_are_given() {
    let app = test_app(Backend::Sqlite, "compare-labels", 2, |_| {}, None).await;
    let body = json!({ "scenario": short_scenario("labels"), "controllers": [
        { "type": "hierarchical", "label": "soft", "kp": 10, "kv": 4, "k_eta_p": 30, "k_eta_v": 11 },
        { "type": "hierarchical", "label": "stiff" },
        { "type": "geometric" } ] });
    let r = app
        .post_json("/v1/comparisons", &body, &[("prefer", "wait=20")])
        .await;
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let c = r.json();
    assert_eq!(c["controllers"], json!(["soft", "stiff", "geometric"]));
    assert_eq!(c["table"]["controllers"], c["controllers"]);
    let row = c["table"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["metric"] == "position_error_max_m")
        .unwrap()
        .clone();
    assert!(row["values"]["soft"].is_number() && row["values"]["stiff"].is_number());
    assert_ne!(
        row["values"]["soft"], row["values"]["stiff"],
        "the gains differ"
    );
    let id = c["id"].as_str().unwrap();
    let result = app
        .get(&format!("/v1/comparisons/{id}/result"))
        .await
        .json();
    let controllers = result["columns"]["controller"].as_array().unwrap();
    assert!(controllers.iter().any(|l| l == "soft") && controllers.iter().any(|l| l == "stiff"));

    for (entries, pointer) in [
        (
            json!([{ "type": "geometric", "label": "a" }, { "type": "hierarchical", "label": "a" }]),
            "/controllers/1/label",
        ),
        // A given label may not take the name another controller has by default.
        (
            json!([{ "type": "geometric" }, { "type": "hierarchical", "label": "geometric" }]),
            "/controllers/1/label",
        ),
        (
            json!([{ "type": "geometric", "label": "" }, { "type": "hierarchical" }]),
            "/controllers/0/label",
        ),
        (
            json!([{ "type": "geometric", "label": "x".repeat(65) }, { "type": "hierarchical" }]),
            "/controllers/0/label",
        ),
        (
            json!([{ "type": "geometric", "label": "a\nb" }, { "type": "hierarchical" }]),
            "/controllers/0/label",
        ),
        (
            json!([{ "type": "geometric", "label": 3 }, { "type": "hierarchical" }]),
            "/controllers/0/label",
        ),
    ] {
        let bad = json!({ "scenario": short_scenario("labels"), "controllers": entries });
        let r = app.post_json("/v1/comparisons", &bad, &[]).await;
        assert_eq!(r.status, 422, "{entries}");
        assert_eq!(r.json()["errors"][0]["pointer"], pointer, "{entries}");
    }
}

/// A comparison's scenario (read from the parsed body, not from bytes) and a job's get
/// the same one answer: the structural problem and the value rule of another section,
/// each at its pointer; and a comparison's controllers are all checked, every bad entry
/// in the same answer.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scenario_with_a_structural_and_a_value_fault_gets_both_in_one_422() {
    let app = test_app(Backend::Sqlite, "compare-one-answer", 2, |_| {}, None).await;
    let mut scenario = short_scenario("one-answer");
    scenario["vehicle"] = json!({ "mass_kg": -1 });
    scenario["simulation"]["seeed"] = json!(3);
    let pointers = |r: &crate::support::Reply| -> Vec<String> {
        assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
        let errors = r.json()["errors"].as_array().unwrap().clone();
        errors
            .iter()
            .map(|e| e["pointer"].as_str().unwrap().to_owned())
            .collect()
    };
    let body = json!({ "scenario": scenario, "controllers": [{ "type": "geometric" }, { "type": "hierarchical" }] });
    let r = app.post_json("/v1/comparisons", &body, &[]).await;
    assert_eq!(
        pointers(&r),
        ["/scenario/simulation/seeed", "/scenario/vehicle/mass_kg"]
    );
    let r = app.post_json("/v1/jobs", &scenario, &[]).await;
    assert_eq!(pointers(&r), ["/simulation/seeed", "/vehicle/mass_kg"]);
    // Every compared controller is checked: each bad entry's problem, in one answer.
    let body = json!({ "scenario": short_scenario("one-answer"), "controllers": [
        { "type": "pid" },
        { "type": "geometric", "kp": -1 },
        { "type": "geometric", "label": "" },
        { "type": "hierarchical", "gain": 3 } ] });
    let r = app.post_json("/v1/comparisons", &body, &[]).await;
    assert_eq!(
        pointers(&r),
        [
            "/controllers/0/type",
            "/controllers/1/kp/0",
            "/controllers/1/kp/1",
            "/controllers/1/kp/2",
            "/controllers/2/label",
            "/controllers/3/gain"
        ]
    );
    assert_eq!(r.json()["detail"], "6 problems, listed in `errors`");
}
