"""Write the stand-in maps of ``real_maps.toml`` in Moving AI's ``.map`` format (python THIS_FILE).

They are NOT the Moving AI benchmark's maps (those cannot be downloaded here): they are uavbench's own
generators at the benchmark's names' sizes and densities, written in the benchmark's file format so the
import path (header, symbols, corner starts, pockets) is the one a real file takes. A user with the real
files puts them in ``real_maps.toml`` instead.
"""

from pathlib import Path

import numpy as np

from envs.maps import maze_map, random_map, rooms_map

HERE = Path(__file__).parent


def write(name: str, blocked: np.ndarray) -> None:
    h, w = blocked.shape
    rows = ["".join("@" if b else "." for b in row) for row in blocked]
    (HERE / f"{name}.map").write_text(f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n")


def main() -> None:
    write("standin-random-32-32-20", random_map(32, 32, 20, obstacle_density=0.2, nfz_density=0.0).obstacle)
    write("standin-maze-32-32-2", maze_map(32, 32, 2, nfz_density=0.0).obstacle)
    write("standin-room-32-32-4", rooms_map(32, 32, 4, nfz_density=0.0).obstacle)
    # random-64-64-10 with its pockets: cells walled off as a raw crop leaves them (unreachable = "ignore")
    rng = np.random.default_rng(10)
    blocked = rng.random((64, 64)) < 0.10
    blocked[0, :8] = False  # room for the corner starts
    write("standin-random-64-64-10", blocked)


if __name__ == "__main__":
    main()
