"""The committed scenario JSON Schema as an editor or check-jsonschema reads it: every
shipped scenario passes, and a tagged section with another variant's field is reported
against the variant its `type` names (one error, naming the field), for each tagged
section a user writes most: the controller, the planner, an obstacle, a disturbance.

Usage: python schema_check.py CHECK_JSONSCHEMA openapi/scenario.schema.json scenarios/
"""

import json
import pathlib
import subprocess
import sys
import tempfile

BASE = {
    "initial": {"position_m": [0, 0, -2]},
    "planner": {"type": "poly7", "goal_m": [1, 0, -2]},
    "simulation": {"duration_s": 2},
}

# (section path, the wrong section, the field a validator must name)
CASES = [
    ("controller", {"type": "geometric", "kp": 16, "k_eta_p": 60}, "k_eta_p"),
    ("controller", {"type": "hierarchical", "kr": [1, 1, 1]}, "kr"),
    ("planner", {"type": "poly7", "goal_m": [1, 0, -2], "mean_speed_m_s": 1}, "mean_speed_m_s"),
    ("obstacles", [{"type": "sphere", "center_m": [5, 5, -2], "radius_m": 1, "center_xy_m": [1, 1]}], "center_xy_m"),
    ("disturbances", [{"type": "constant", "force_n": [1, 0, 0], "on_s": 1}], "on_s"),
]


def check(tool: str, schema: str, files: list[str]) -> dict:
    out = subprocess.run(
        [tool, "--schemafile", schema, "-o", "json", *files],
        capture_output=True,
        text=True,
        check=False,
    )
    return json.loads(out.stdout)


def main(tool: str, schema: str, scenarios: str) -> None:
    shipped = sorted(str(p) for p in pathlib.Path(scenarios).glob("*.json"))
    assert shipped, scenarios
    ok = check(tool, schema, shipped)
    assert ok["status"] == "ok", ok
    with tempfile.TemporaryDirectory() as d:
        for i, (section, value, field) in enumerate(CASES):
            doc = dict(BASE, **{section: value})
            path = pathlib.Path(d) / f"case{i}.json"
            path.write_text(json.dumps(doc))
            got = check(tool, schema, [str(path)])
            errors = got["errors"]
            assert got["status"] == "fail" and len(errors) == 1, (section, got)
            e = errors[0]
            assert field in e["message"] and not e["has_sub_errors"], (section, e)
            assert e["path"].startswith(f"$.{section}"), (section, e)
            print(f"{e['path']}: {e['message']}")
    print(f"{len(shipped)} shipped scenarios pass; {len(CASES)} wrong variants named")


if __name__ == "__main__":
    main(*sys.argv[1:4])
