"""How fast wscli refuses inputs that would exhaust the machine (issue 16).

Prints one JSON line. Run: python benchmarks/refusals.py

Each case is a whole command in its own process (``wscli check`` for design files,
``wscli sweep --quiet`` for sizes), timed from start to exit, with its exit code. Targets: a
design file over 1 MiB or whose aliases expand past 100,000 values under 1 s; every other
refusal under 2 s. The wall time includes starting Python and loading the libraries (about
0.5 s here); the refusal itself is a few milliseconds.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "configs" / "paper.yaml").read_text()
TARGETS = {"design_file_s": 1.0, "size_s": 2.0}


def _chain(levels: int = 9, width: int = 9) -> str:
    lines = ["a0: &a0 [" + ", ".join(["x"] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]"
              for i in range(1, levels)]
    return "\n".join(lines) + "\n"


def _sweep_case(change: dict) -> str:
    data = yaml.safe_load(PAPER)
    data["sweep"].update(change)
    return yaml.safe_dump(data)


CASES = {
    "alias_chain": ("check", _chain() + PAPER.replace("mounting: below", "mounting: *a8"), []),
    "file_over_1_mib": ("check", PAPER + "#" + "x" * (1 << 20) + "\n", []),
    "theta_step_1e-5_deg": ("sweep", _sweep_case({"theta_step_deg": 1e-5}), []),
    "point_cloud_1e12": ("sweep", _sweep_case({"point_cloud": 10**12}), []),
    "interior_samples_1e12": ("sweep", _sweep_case({"interior_samples": 10**12}), []),
    "voxel_1e-5_m": ("sweep", PAPER, ["--voxel", "1e-5"]),
}


def main() -> None:
    out, worst = {}, {"design_file_s": 0.0, "size_s": 0.0}
    with tempfile.TemporaryDirectory() as tmp:
        for name, (command, text, flags) in CASES.items():
            path = Path(tmp) / f"{name}.yaml"
            path.write_text(text)
            args = [sys.executable, "-m", "wscli", command, str(path), *flags]
            if command == "sweep":
                args += ["--quiet", "--out", str(Path(tmp) / f"out-{name}")]
            start = time.perf_counter()
            proc = subprocess.run(args, capture_output=True, text=True)
            seconds = time.perf_counter() - start
            out[name] = {"seconds": round(seconds, 3), "exit": proc.returncode,
                         "message_chars": len(proc.stderr)}
            kind = "design_file_s" if command == "check" else "size_s"
            worst[kind] = max(worst[kind], seconds)
    print(json.dumps({
        "benchmark": "refusals", "cases": out,
        "worst": {k: round(v, 3) for k, v in worst.items()}, "targets": TARGETS,
        "meets": all(worst[k] < TARGETS[k] for k in TARGETS)
        and all(c["exit"] == 2 for c in out.values()),
    }))


if __name__ == "__main__":
    main()
