"""Every report kind in headless Chromium (Debian's chromium): a run, a three-controller
comparison, a grid study and a Monte Carlo over controllers. Each page is screenshotted
(a PNG that is not blank) and checked from the page as the browser laid it out, not by
eye: a script added to a copy of the page (the served page's CSP allows none) measures
every figure and writes what it found into the DOM, which `--dump-dom` prints.

Checked in every figure: no `<text>` element's box leaves its SVG; the legend box
overlaps no plotted point (it lies outside the plot box, and no vertex of a drawn series
falls in it); each legend-labelled series has its own (colour, dash) pair; no figure is
empty (each draws a series, a bar, a point, a box or a cell, and none says "no data").

Usage: python report_pages.py BASE_URL OUT_DIR
"""

import json
import pathlib
import re
import subprocess
import sys
import zlib

import requests

base, out = sys.argv[1], pathlib.Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)


def scenario(name, duration_s=None):
    doc = json.loads(pathlib.Path(f"scenarios/{name}.json").read_text())
    if duration_s is not None:
        doc["simulation"]["duration_s"] = duration_s
    return doc


def finished(path, doc):
    r = requests.post(f"{base}{path}", json=doc, timeout=60)
    assert r.status_code in (201, 202), (path, r.status_code, r.text[:500])
    job = r.json()
    kind = {"/v1/jobs": "jobs", "/v1/comparisons": "comparisons", "/v1/batches": "batches"}[path]
    for _ in range(60):
        job = requests.get(f"{base}/v1/{kind}/{job['id']}", params={"wait": 30}, timeout=60).json()
        if job["state"] in ("succeeded", "failed", "cancelled"):
            break
    assert job["state"] == "succeeded", job
    return f"{base}/v1/{kind}/{job['id']}/report"


mc_base = scenario("report-4-geometric", 2.0)
pages = {
    "run": finished("/v1/jobs", scenario("report-5-apf-hierarchical")),
    "comparison": finished(
        "/v1/comparisons",
        {"scenario": scenario("gust-2-poly7-compensated"), "controllers": [{"type": "hierarchical"}, {"type": "geometric"}, {"type": "passivity"}]},
    ),
    "grid": finished(
        "/v1/batches",
        {"base": scenario("report-4-geometric", 2.0), "sweep": {"controller.kp": [4.0, 9.0, 16.0], "controller.kv": [2.0, 5.0]}, "keep": "summary"},
    ),
    "monte-carlo": finished(
        "/v1/batches",
        {
            "base": mc_base,
            "sweep": {"controller": [{"type": "hierarchical"}, {"type": "geometric"}, {"type": "passivity"}]},
            "draws": {"count": 12, "seed": 7, "parameters": {"vehicle.mass_kg": {"type": "uniform", "low": 0.9, "high": 1.3}}},
            "keep": "summary",
        },
    ),
}

# Runs in the page once it is laid out; its findings go into <pre id="qs-check">.
CHECK = r"""
<script>
(function () {
  const found = [];
  const within = (a, b, tol) => a.left >= b.left - tol && a.right <= b.right + tol && a.top >= b.top - tol && a.bottom <= b.bottom + tol;
  const meets = (a, b) => a.left < b.right && b.left < a.right && a.top < b.bottom && b.top < a.bottom;
  document.querySelectorAll('svg[data-title]').forEach((svg, k) => {
    // A figure of panels (the replay) is checked panel by panel.
    if (svg.querySelector('svg')) return;
    const name = ((svg.closest('figure') && svg.closest('figure').id) || 'figure ' + k) + ' / ' + svg.getAttribute('data-title');
    const box = svg.getBoundingClientRect();
    const scale = box.width / svg.viewBox.baseVal.width;
    svg.querySelectorAll('text').forEach(t => {
      const r = t.getBoundingClientRect();
      if (r.width > 0 && !within(r, box, 0.5)) found.push(name + ': text "' + t.textContent + '" leaves its figure');
    });
    const legend = svg.querySelector('g.legend');
    const plot = svg.querySelector('g.plot');
    if (legend && plot) {
      const l = legend.getBoundingClientRect();
      const [x, y, w, h] = plot.getAttribute('data-px').split(' ').map(Number);
      const p = { left: box.left + x * scale, top: box.top + y * scale, right: box.left + (x + w) * scale, bottom: box.top + (y + h) * scale };
      if (meets(l, p)) found.push(name + ': the legend overlaps the plot box');
      plot.querySelectorAll('path, circle').forEach(el => {
        const r = el.getBoundingClientRect();
        if (r.width > 0 && meets(l, r)) found.push(name + ': the legend covers a plotted mark');
      });
    }
    const styles = new Map();
    svg.querySelectorAll('g.series').forEach(s => {
      if (!s.getAttribute('data-label')) return;
      const key = s.getAttribute('data-color') + ' / ' + s.getAttribute('data-dash');
      if (styles.has(key)) found.push(name + ': "' + s.getAttribute('data-label') + '" and "' + styles.get(key) + '" share ' + key);
      styles.set(key, s.getAttribute('data-label'));
    });
    const drawn = [...svg.querySelectorAll('g.series path')].some(p => (p.getAttribute('d') || '').includes('L'))
      || svg.querySelector('rect.bar, g.point, circle.point, g.box, rect.cell[data-value]:not([data-value=""])');
    if (!drawn) found.push(name + ': draws nothing');
    svg.querySelectorAll('text.note').forEach(n => found.push(name + ': says "' + n.textContent + '"'));
  });
  const figures = document.querySelectorAll('figure').length;
  const pre = document.createElement('pre');
  pre.id = 'qs-check';
  pre.textContent = JSON.stringify({ figures: figures, problems: found });
  document.body.appendChild(pre);
})();
</script>
"""


def chromium(*args):
    return subprocess.run(
        ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=1280,3000", *args],
        check=True, timeout=180, capture_output=True, text=True,
    ).stdout


def decode_png(data):
    """(width, height, rows of RGB(A) bytes) of an 8-bit non-interlaced PNG."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width = 8, b"", 0
    while pos < len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height = int.from_bytes(body[0:4], "big"), int.from_bytes(body[4:8], "big")
            depth, colour = body[8], body[9]
            assert depth == 8 and colour in (2, 6), (depth, colour)
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw, stride, rows, prev = zlib.decompress(idat), width * channels, [], bytearray(width * channels)
    for y in range(height):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b, c = prev[i], prev[i - channels] if i >= channels else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return width, height, channels, rows



failures = []
for kind, url in pages.items():
    page = requests.get(url, timeout=120)
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html"), (kind, page.status_code)
    html = out / f"{kind}.html"
    html.write_bytes(page.content)
    assert "<script" not in page.text, f"{kind}: the served report has a script"
    png = out / f"{kind}.png"
    chromium(f"--screenshot={png}", html.resolve().as_uri())
    w, h, ch, rows = decode_png(png.read_bytes())
    assert (w, h) == (1280, 3000), (w, h)
    drawn = sum(1 for row in rows[::4] for i in range(0, w * ch, ch * 4) if min(row[i:i + 3]) < 200)
    share = drawn / ((h // 4) * (w // 4))
    colours = {bytes(row[i:i + 3]) for row in rows[::16] for i in range(0, w * ch, ch * 8)}
    checked = out / f"{kind}.check.html"
    checked.write_text(page.text.replace("</body>", CHECK + "</body>"))
    dom = chromium("--virtual-time-budget=5000", "--dump-dom", checked.resolve().as_uri())
    m = re.search(r'<pre id="qs-check">(.*?)</pre>', dom, re.S)
    assert m, f"{kind}: the check did not run"
    result = json.loads(m.group(1).replace("&quot;", '"').replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"))
    print(f"{kind}: {result['figures']} figures, screenshot {share:.1%} drawn, {len(colours)} colours, {len(result['problems'])} problems")
    if share <= 0.01 or len(colours) <= 20:
        failures.append(f"{kind}: the page rendered blank")
    if result["figures"] < 2:
        failures.append(f"{kind}: only {result['figures']} figures")
    failures += [f"{kind}: {p}" for p in result["problems"]]

for f in failures:
    print(f)
sys.exit(1 if failures else 0)
