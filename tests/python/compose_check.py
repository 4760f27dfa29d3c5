"""docker-compose.yml held to what its header says: every service restarts, is limited,
has descriptors for the connection cap and a healthcheck; the API is published on
loopback unless QUADSIM_BIND says otherwise; no secret is written in the file (each comes
from `.env` by interpolation, and compose refuses to start without it). The compose
specification's schema is checked beside this by check-jsonschema (.ci/run).

Usage: python compose_check.py docker-compose.yml
"""

import re
import sys

import yaml

SECRET = re.compile(r"(PASSWORD|KEYS?|SECRET|TOKEN)$")
REQUIRED = re.compile(r"^\$\{[A-Z_]+:\?[^}]+\}$")


def main(path: str) -> None:
    with open(path, encoding="utf-8") as f:
        compose = yaml.safe_load(f)
    services = compose["services"]
    assert set(services) == {"postgres", "api", "worker"}, sorted(services)
    for name, service in services.items():
        assert service.get("restart") == "unless-stopped", f"{name}: restart"
        test = service.get("healthcheck", {}).get("test")
        assert isinstance(test, list) and test, f"{name}: no healthcheck"
        assert not service["healthcheck"].get("disable"), f"{name}: healthcheck disabled"
        limits = service.get("deploy", {}).get("resources", {}).get("limits", {})
        assert limits.get("memory") and limits.get("cpus"), f"{name}: limits {limits}"
        nofile = service.get("ulimits", {}).get("nofile", {})
        assert min(nofile.get("soft", 0), nofile.get("hard", 0)) >= 65536, f"{name}: nofile {nofile}"
        for port in service.get("ports", []):
            assert port.startswith("${QUADSIM_BIND:-127.0.0.1}:"), f"{name}: port {port}"
        for key, value in (service.get("environment") or {}).items():
            value = str(value)
            if SECRET.search(key):
                assert REQUIRED.match(value), f"{name}: {key} is not a required interpolation: {value}"
            if "://" in value and "@" in value:
                userinfo = value.split("://", 1)[1].split("@", 1)[0]
                secret = userinfo.split(":", 1)[1] if ":" in userinfo else ""
                assert REQUIRED.match(secret), f"{name}: {key} writes its password: {value}"
    for name in ("api", "worker"):
        assert services[name]["healthcheck"]["test"] == ["CMD", "quadsim", "healthcheck"], name
    assert services["worker"]["environment"].get("QUADSIM_HEALTH_FILE"), "worker: no health file"
    print(f"{path}: {len(services)} services checked")


if __name__ == "__main__":
    main(sys.argv[1])
