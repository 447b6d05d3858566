"""The viewer on a run folder: one self-contained HTML file of a mission, without a server.

:func:`fleetsync.run_mission` does what ``fleetsync run`` does (plan, certify, fly, report)
into a run folder; :func:`fleetsync.web.load_run` reads that folder the way the viewer does
(plan.json, sim.npz, scene.json, metrics.json: never the mission schema), and
:func:`fleetsync.web.export_html` writes one HTML file that plays the mission offline in a
browser (``fleetsync view RUN/ --export mission.html`` from the shell). To serve the live
viewer instead, ``fleetsync view RUN/`` (or :func:`fleetsync.web.serve`).

    python examples/python/view_run_folder.py                 # swap8-certified, in a temporary folder
    python examples/python/view_run_folder.py -o out/         # into out/run and out/mission.html
    python examples/python/view_run_folder.py --run runs/swap8-certified   # an existing run folder
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import fleetsync
from fleetsync.web import export_html, load_run

MISSION = Path(__file__).resolve().parents[1] / "swap8-certified.yaml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--out", type=Path, help="output folder (default: a new temporary one)"
    )
    parser.add_argument("--run", type=Path, help="an existing run folder to export")
    parser.add_argument("--mission", type=Path, default=MISSION, help="the mission to run")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="fleetsync-view-"))
    out.mkdir(parents=True, exist_ok=True)

    folder = args.run
    if folder is None:
        # plan, certify and fly into out/run (a second call reuses every stage: stages.json)
        result = fleetsync.run_mission(args.mission, out / "run")
        verdict = "promised" if result.promised else "not promised: " + "; ".join(result.reasons)
        print(f"run folder {result.folder}: {verdict}")
        folder = result.folder

    run = load_run(folder)  # raises fleetsync.web.RunDataError, naming the file, if it is bad
    flown = "flown" if run.sim is not None else "planned only"
    print(f"{run.mission_name}: {len(run.names)} vehicles, {flown}")
    html = export_html(run, out / "mission.html")  # paused at t = 0; opens from file://
    print(f"wrote {html} ({html.stat().st_size / 1e6:.1f} MB): open it in a browser")


if __name__ == "__main__":
    main()
