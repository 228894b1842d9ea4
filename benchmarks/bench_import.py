"""pNEUMA import: throughput (MB/s) and peak memory on a large synthetic file in the raw format.

Run: .venv/bin/python benchmarks/bench_import.py [--size-mb 500] [--keep]
The file is built from the shipped SUMO set's noisy pNEUMA file: its 320 tracks once as they are
(on the corridor), then copies moved 0.1 deg (11 km) north with fresh track ids until the size is
reached, like a real pNEUMA file whose tracks are mostly elsewhere in the city. The import runs in a
child process (`sictl data import-pneuma`), whose peak resident memory is read from the kernel.
"""

from __future__ import annotations

import argparse
import gzip
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT.parent / "shared" / "data" / "sumo_signalised_approach" / "pneuma_format_noisy.csv.gz"
CORRIDOR = ROOT / "data" / "corridors" / "sumo_signalised_approach.yaml"
LATITUDE = re.compile(r"; 37\.9(\d{5,});")


def build(path: Path, size_mb: float) -> int:
    with gzip.open(SOURCE, "rt") as f:
        header, *lines = f.read().splitlines(keepends=True)
    target = size_mb * 1e6
    written, copy, n_tracks = 0, 0, 0
    with open(path, "w") as out:
        out.write(header)
        while written < target:
            for line in lines:
                tid, rest = line.split(";", 1)
                if copy:  # latitudes (6+ decimals; times have 2) 0.1 deg north: off the corridor
                    rest = LATITUDE.sub(r"; 38.0\1;", rest)
                text = f"{copy * 100000 + int(tid)};{rest}"
                out.write(text)
                written += len(text)
                n_tracks += 1
                if written >= target:
                    break
            copy += 1
    return n_tracks


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--size-mb", type=float, default=500)
    ap.add_argument("--keep", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "synthetic_pneuma.csv"
        t0 = time.perf_counter()
        n_tracks = build(raw, args.size_mb)
        size = raw.stat().st_size / 1e6
        print(f"built {raw.name}: {size:.0f} MB, {n_tracks} tracks in {time.perf_counter() - t0:.0f} s")
        out = Path(tmp) / "pairs"
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "sicontrol.cli", "data", "import-pneuma", str(raw),
                            "--corridor", str(CORRIDOR), "--out", str(out)],
                           capture_output=True, text=True)
        elapsed = time.perf_counter() - t0
        peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        if r.returncode != 0:
            print(r.stdout, r.stderr)
            raise SystemExit(r.returncode)
        print(f"import: {elapsed:.1f} s, {size / elapsed:.1f} MB/s, peak resident memory "
              f"{peak_mb:.0f} MB (limit 1024 MB)")
        print(r.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
