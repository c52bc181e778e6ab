"""armnav view: the re-run round trip on the paper's example, page redraw included.

    PYTHONPATH=src python benchmarks/viewer.py [--repeat 30]      # ~20 s

Starts the viewer on a free port of 127.0.0.1 and Debian's Chromium (Playwright), then times,
over ``--repeat`` runs each (median and best; the machine is shared):

- ``simulate``: armnav.simulate(paper_example()) in this process (the baseline);
- ``simulate + payload``: the same plus the player's frames and their JSON (what the worker does);
- ``POST /api/simulate``: one request from Python (HTTP, the worker process, JSON);
- ``page re-run``: in the page, ``armnav.rerun()`` until the new run is drawn (fetch, JSON
  parse, SVG rebuilt, layout forced), and until the next frame is painted.

Each line gives its ratio to ``simulate``. Target of issue #11: the page re-run under 50 ms.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time
import urllib.request

import armnav
from armnav.viewer.payload import run_payload, to_json
from armnav.viewer.server import Running

ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", "--no-first-run"]

PAGE_RUN = """async (n) => {
  const out = [], paint = [];
  for (let i = 0; i < n; i++) {
    const t0 = performance.now();
    const ok = await window.armnav.rerun();
    document.querySelector('#workspace').getBBox();  // force layout of the redrawn SVG
    out.push(performance.now() - t0);
    await new Promise((r) => requestAnimationFrame(() => setTimeout(r, 0)));
    paint.push(performance.now() - t0);
    if (!ok) throw new Error('run failed');
  }
  return [out, paint];
}"""


def times(fn, n):
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1e3)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    n = ap.parse_args().repeat
    sc = armnav.paper_example()
    armnav.simulate(sc)
    rows = [("simulate (in process)", times(lambda: armnav.simulate(sc), n))]
    rows.append(("simulate + payload + JSON", times(lambda: to_json(run_payload(armnav.simulate(sc))), n)))
    from playwright.sync_api import sync_playwright
    with Running() as srv, sync_playwright() as p:
        body = json.dumps({"scenario": sc.to_dict()}).encode()

        def post():
            req = urllib.request.Request(srv.url + "api/simulate", data=body,
                                         headers={"content-type": "application/json"})
            with urllib.request.urlopen(req) as r:
                size[0] = len(r.read())
        size = [0]
        post()
        rows.append(("POST /api/simulate (Python client)", times(post, n)))
        browser = p.chromium.launch(executable_path=shutil.which("chromium") or "/usr/bin/chromium", args=ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.goto(srv.url)
        page.wait_for_function("+(document.body.dataset.runs || 0) >= 1", timeout=120_000)
        page.evaluate(PAGE_RUN, 3)
        drawn, painted = page.evaluate(PAGE_RUN, n)
        rows.append(("page re-run, drawn (fetch..layout)", drawn))
        rows.append(("page re-run, to the next paint", painted))
        browser.close()
    base = statistics.median(rows[0][1])
    print(f"paper example, {n} repeats each; response {size[0] / 1024:.0f} KiB of JSON")
    print(f"{'figure':<40} {'median':>9} {'best':>9}   ratio to simulate (median)")
    print("-" * 84)
    for name, ts in rows:
        med = statistics.median(ts)
        print(f"{name:<40} {med:7.1f} ms {min(ts):6.1f} ms   {med / base:5.1f}x")
    target = statistics.median(rows[-2][1])
    print(f"target: page re-run under 50 ms: {'met' if target < 50 else 'NOT met'} ({target:.1f} ms drawn)")


if __name__ == "__main__":
    main()
