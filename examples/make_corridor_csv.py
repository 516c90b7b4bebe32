"""Regenerate examples/corridor_contacts.csv: a scripted walk down a short corridor.

The robot walks the centre line of a 0.6 m-wide corridor (the 0.6 m confined class) at
0.2 m/s while its tentacle (mount 0.22 m ahead of the body centre, arm 0.35 m) sweeps ±70°
at 1 Hz; a brick (0.2 × 0.12 m) stands against the left wall at x = 1.6–1.8 m.
Every 83 Hz tick whose
tip reaches a wall or the brick logs a contact at the touched point, with a force that
rises with the tip's overtravel. Run: `python examples/make_corridor_csv.py`.
"""

import csv
import math
from pathlib import Path

HALF_WIDTH_M = 0.30
BRICK = (1.6, 0.18, 1.8, 0.30)  # x0, y0, x1, y1
MOUNT_M, ARM_M, AMP_RAD, RATE_HZ, V_MPS, TICK_HZ = 0.22, 0.35, math.radians(70), 1.0, 0.2, 83.0


def main() -> None:
    rows = []
    t = 0.0
    dt = 1.0 / TICK_HZ
    while True:
        x = V_MPS * t
        if x > 2.3:
            break
        phi = AMP_RAD * math.sin(2 * math.pi * RATE_HZ * t)
        tx, ty = x + MOUNT_M + ARM_M * math.cos(phi), ARM_M * math.sin(phi)
        hit = None
        if abs(ty) >= HALF_WIDTH_M:
            over = abs(ty) - HALF_WIDTH_M
            hit = (tx, math.copysign(HALF_WIDTH_M, ty), 2.0 + 200.0 * over)
        x0, y0, x1, y1 = BRICK
        if x0 <= tx <= x1 + 0.05 and y0 - 0.05 <= ty <= y1:
            hit = (min(max(tx, x0), x1), min(max(ty, y0), y1), 5.0)
        if hit is not None:
            rows.append((round(t, 4), round(hit[0], 4), round(hit[1], 4),
                         round(min(hit[2], 98.0), 1)))
        t += dt
    out = Path(__file__).with_name("corridor_contacts.csv")
    with out.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "x_m", "y_m", "force_n"])
        w.writerows(rows)
    print(f"wrote {out}: {len(rows)} contacts")


if __name__ == "__main__":
    main()
