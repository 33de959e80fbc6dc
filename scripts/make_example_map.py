"""Draw the project's example map.

Draw the project's own example map (40 x 40 cells, an office: a corridor with rooms and doors)
and write it as a map_server YAML + PGM at 0.5 m per cell. Run once; the output ships in
octnet_core/data/.
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from octnet_core.maps import OccupancyMap, write_map_server_yaml  # noqa: E402

g = np.ones((40, 40), dtype=int)          # rows = y (row 0 at the bottom), cols = x
g[17:24, 2:38] = 0                         # east-west corridor
g[3:14, 3:17] = 0                          # south-west room
g[3:14, 21:37] = 0                         # south-east room
g[27:37, 3:13] = 0                         # north-west room
g[27:37, 16:25] = 0                        # north room
g[27:37, 28:37] = 0                        # north-east room
g[14:17, 7:12] = 0                         # doors onto the corridor
g[14:17, 27:32] = 0
g[24:27, 6:10] = 0
g[24:27, 18:23] = 0
g[24:27, 30:34] = 0
g[6:10, 17:21] = 0                         # a door between the two south rooms
g[7:10, 9:11] = 1                          # a desk block in the south-west room
g[30:33, 19:22] = 1                        # a table in the north room
m = OccupancyMap(np.where(g == 1, 100, 0), resolution=0.5, origin=(-10.0, -10.0, 0.0), name="example_office")
out = Path(__file__).resolve().parents[1] / "octnet_core" / "data" / "example_office.yaml"
write_map_server_yaml(m, out)
print(f"wrote {out} and {out.with_suffix('.pgm')}")
