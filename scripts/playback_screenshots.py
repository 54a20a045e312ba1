"""Render the README's playback screenshots in headless Chromium and report the HTML sizes."""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from pathlib import Path

from fixedtime_robot.sim.build import build_run
from fixedtime_robot.viz.playback import write_html

DOCS = Path(__file__).resolve().parents[1] / "docs" / "figures"
RUNS = {"su2020_2dof": dict(scenario="paper-B", duration=10.0),
        "panda": dict(scenario="generic", duration=10.0, armature=0.1)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=str(DOCS), help="where to write the PNGs")
    p.add_argument("--at-ms", type=int, default=500, help="animation time of the shot [ms]")
    args = p.parse_args()
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    tmp = Path(tempfile.mkdtemp())
    for name, kw in RUNS.items():
        scenario = kw.pop("scenario")
        res = build_run(name, scenario, **kw).simulate()
        html = write_html(res, tmp / f"{name}.html", fps=30)
        print(f"{name}: {res.t[-1]:g} s at 30 fps -> {html.stat().st_size / 1e6:.2f} MB HTML")
        if chromium is None:
            print("no chromium: skipping the screenshot (apt-get install chromium)")
            continue
        png = Path(args.out) / f"playback_{name}.png"
        png.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu",
                        "--disable-quic", "--no-first-run", "--disable-background-networking",
                        "--disable-component-update", "--disable-sync",
                        f"--user-data-dir={tempfile.mkdtemp()}", "--window-size=640,480",
                        f"--virtual-time-budget={args.at_ms}", f"--screenshot={png}",
                        html.as_uri()], check=True, capture_output=True, timeout=180)
        print(f"wrote {png} ({png.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
