"""Regenerate the numeric blocks of docs/fitting.md (Table II, sweep, ablation, real data).

    python3 docs/examples/fitting_numbers.py          # from the checkout's top folder

Runs the exact commands the document gives (``exo-codmp synth``, ``fit``, ``sweep``, the
ablation and the real-data check) in a temporary folder and rewrites the blocks between
``<!-- BEGIN generated: NAME -->`` and ``<!-- END generated: NAME -->``. About a minute.
"""

from __future__ import annotations

import csv
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "fitting.md"
EXAMPLES = Path(__file__).resolve().parent
COLS = ("rmse_p1_codmp_deg", "rmse_p1_baseline_deg", "rmse_p2_codmp_deg",
        "rmse_p2_baseline_deg")


def sh(*argv: str) -> str:
    return subprocess.run(argv, capture_output=True, text=True, check=True).stdout


def _cell(c: float, b: float) -> str:
    return f"**{c:.3f}**" if c < b else f"{c:.3f}"


def table2(tmp: Path, synth: Path) -> str:
    lines: list[str] = []
    for name, args, title in (
        ("fit-paper", ["--method", "paper"],
         "`--method paper` (baseline: LWR batch fit, the paper's):"),
        ("fit-improved", ["--method", "improved"],
         "`--method improved` (baseline: global batch fit):"),
        ("fit-improved-lwr", ["--method", "improved", "--baseline", "lwr"],
         "`--method improved --baseline lwr` (against the paper's baseline):"),
    ):
        sh("exo-codmp", "fit", str(synth), "--out", str(tmp / name), "--no-plots", *args)
        with open(tmp / name / "rmse.csv", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
        lines += [title, "", "| Pair | Trial | P1 Co-DMP | P1 Baseline | P2 Co-DMP |"
                  " P2 Baseline |", "|---|---|---|---|---|---|"]
        wins = 0
        co: list[float] = []
        for r in rows:
            c1, b1, c2, b2 = (float(r[k]) for k in COLS)
            wins += int(c1 < b1) + int(c2 < b2)
            co += [c1, c2]
            lines.append(f"| {r['pair']} | {r['trial']} | {_cell(c1, b1)} | {b1:.3f} | "
                         f"{_cell(c2, b2)} | {b2:.3f} |")
        lines += ["", f"Co-DMP beats the baseline in **{wins} of {2 * len(rows)}** cells "
                  f"(bold); mean Co-DMP RMSE {sum(co) / len(co):.3f} deg.", ""]
    return "\n".join(lines).rstrip()


def sweep(tmp: Path, synth: Path) -> str:
    out = ["| method | best (Q, L, c) | best mean RMSE | mean RMSE at the paper's "
           "(0.9, 0.1, 0.1) |", "|---|---|---|---|"]
    for m in ("paper", "improved"):
        surface = tmp / f"sweep-{m}.csv"
        d = json.loads(sh("exo-codmp", "sweep", str(synth), "--Q", "0.5:0.95:0.05", "--L",
                          "0.02:0.2:0.02", "--c", "0:0.45:0.05", "--jobs", "2", "--method", m,
                          "--out", str(surface), "--quiet", "--json"))
        b = d["best"]
        with open(surface, encoding="utf-8") as fh:
            at = next(r for r in csv.DictReader(fh)
                      if all(abs(float(r[k]) - v) < 1e-9
                             for k, v in (("Q", 0.9), ("L", 0.1), ("c", 0.1))))
        out.append(f"| `{m}` | ({b['Q']:g}, {b['L']:g}, {b['c']:g}) | "
                   f"{b['mean_rmse_deg']:.3f} deg | {float(at['mean_rmse_deg']):.3f} deg |")
    return "\n".join(out)


def moore(tmp: Path) -> str:
    data = tmp / "moore"
    src = Path(__file__).resolve().parents[3] / "shared" / "data" / "moore2015"
    sh("exo-codmp", "import", "moore2015", str(src / "UnpertPre_data.csv"),
       str(src / "UnpertPre__event.csv"), str(data), "--start-s", "5", "--end-s", "50")
    out = ["| method | N = 5 cycles | N = 30 cycles |", "|---|---|---|"]
    for m, label in (("paper", "`paper` (baseline LWR)"),
                     ("improved", "`improved` (baseline global)")):
        cells = []
        for n in (5, 30):
            d = json.loads(sh("exo-codmp", "fit", str(data), "--out", str(tmp / f"m-{m}-{n}"),
                              "--method", m, "--cycles", str(n), "--no-plots", "--json"))
            r = d["rows"]
            cells.append(f"{r[0]['rmse_codmp_deg']:.3f} / {r[0]['rmse_baseline_deg']:.3f}, "
                         f"{r[1]['rmse_codmp_deg']:.3f} / {r[1]['rmse_baseline_deg']:.3f}")
        out.append(f"| {label} | {cells[0]} | {cells[1]} |")
    return "\n".join(out)


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="exo-codmp-doc-") as t:
        tmp = Path(t)
        synth = tmp / "synth"
        sh("exo-codmp", "synth", str(synth))
        blocks = {
            "table2": table2(tmp, synth),
            "sweep": sweep(tmp, synth),
            "ablation": sh(sys.executable, str(EXAMPLES / "fit_ablation.py")).rstrip(),
            "moore": moore(tmp),
        }
    text = DOC.read_text(encoding="utf-8")
    for k, v in blocks.items():
        text, n = re.subn(rf"(<!-- BEGIN generated: {k} -->\n).*?(\n<!-- END generated: {k} -->)",
                          lambda m, v=v: m.group(1) + v + m.group(2), text, flags=re.S)
        if n != 1:
            raise SystemExit(f"{DOC}: block {k!r} not found")
    DOC.write_text(text, encoding="utf-8")
    for k, v in blocks.items():
        print(f"## {k}\n{v}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
