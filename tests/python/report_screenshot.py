"""Renders a job's HTML report in headless Chromium and checks the screenshot is not blank.

Usage: python report_screenshot.py BASE_URL OUT_DIR
Submits report-5 (APF round the cylinder), waits, saves GET /v1/jobs/{id}/report, takes a
full-page screenshot with Debian's chromium (--headless --no-sandbox --disable-gpu) and
checks the PNG: the right size, and a real share of it drawn (not a white page).
"""

import json
import pathlib
import subprocess
import sys
import zlib

import requests

base, out = sys.argv[1], pathlib.Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
scenario = json.loads(pathlib.Path("scenarios/report-5-apf-hierarchical.json").read_text())
job = requests.post(f"{base}/v1/jobs", json=scenario, headers={"Prefer": "wait=30"}, timeout=60).json()
job = requests.get(f"{base}/v1/jobs/{job['id']}", params={"wait": 30}, timeout=60).json()
assert job["state"] == "succeeded", job
page = requests.get(f"{base}/v1/jobs/{job['id']}/report", timeout=60)
assert page.status_code == 200 and page.headers["content-type"].startswith("text/html"), page.status_code
html = out / "report.html"
html.write_bytes(page.content)

png = out / "report.png"
subprocess.run(
    ["chromium", "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
     f"--screenshot={png}", "--window-size=900,3000", html.resolve().as_uri()],
    check=True, timeout=120, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
)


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


w, h, ch, rows = decode_png(png.read_bytes())
assert (w, h) == (900, 3000), (w, h)
drawn = sum(1 for row in rows[::4] for i in range(0, w * ch, ch * 4) if min(row[i:i + 3]) < 200)
share = drawn / ((h // 4) * (w // 4))
colours = {bytes(row[i:i + 3]) for row in rows[::16] for i in range(0, w * ch, ch * 8)}
print(f"screenshot {w}x{h}: {share:.1%} of the sampled pixels drawn, {len(colours)} colours")
assert share > 0.01, "the page rendered blank"  # 2.6 % measured: figures are mostly white
assert len(colours) > 20, "the figures did not render (too few colours)"
