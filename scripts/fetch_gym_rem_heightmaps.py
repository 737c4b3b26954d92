"""Fetch gym-rem 3D's four arena heightmaps into .cache/gym-rem/heightmaps (envs/rem3d/arena.py).

The study's files carry no licence, so coopt ships none of them; this copies
them from a checkout of the study's repository (``--study DIR``, the one
benchmarks/rem3d_reference.py uses) or downloads them from GitHub at the
study's commit, into ``--out`` (default: the folder arena.py reads, or
``$COOPT_GYM_REM_HEIGHTMAPS``).

    .venv/bin/python scripts/fetch_gym_rem_heightmaps.py [--study "$PWD/.cache/study"] [--out DIR]
"""

from __future__ import annotations

import argparse
import shutil
import sys
import urllib.request
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from coopt.envs.rem3d.arena import ARENAS, heightmaps  # noqa: E402

STUDY_COMMIT = "0c4a823fa59f0f0eef09649863119088573c09fb"
FOLDER = "other_repos/jorgenrem/assets/heightmaps"
URL = f"https://raw.githubusercontent.com/EtorArza/co-optimization-two-phase/{STUDY_COMMIT}/{FOLDER}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, help="a checkout of the study's repository to copy from")
    parser.add_argument("--out", type=Path, default=heightmaps())
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in sorted({arena.heightmap for arena in ARENAS.values()}):
        target = args.out / name
        if args.study is not None:
            shutil.copyfile(args.study / FOLDER / name, target)
        else:
            with urllib.request.urlopen(f"{URL}/{name}", timeout=60) as response:
                target.write_bytes(response.read())
        print(target)


if __name__ == "__main__":
    main()
