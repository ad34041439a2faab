"""The global occupancy grid: map.pgm + map.yaml read back as the ROS map_server reads them
(Pillow and PyYAML, independent of fsgslam), against the segment map, and from Python."""

import json
import subprocess

import numpy as np
import pytest

import fsgslam

Image = pytest.importorskip("PIL.Image", reason="Pillow is not installed")
yaml = pytest.importorskip("yaml", reason="PyYAML is not installed")


def load_map_server(yaml_path):
    """(grid, origin, resolution) as map_server loads the pair: trinary mode, rows bottom-up,
    100 occupied, 0 free, -1 unknown."""
    meta = yaml.safe_load(yaml_path.read_text())
    assert meta["mode"] == "trinary" and meta["negate"] == 0
    img = Image.open(yaml_path.parent / meta["image"])
    assert img.format == "PPM" and img.mode == "L"  # Pillow's reader of binary PGM (P5)
    px = np.asarray(img, dtype=np.float64)
    occ = (255.0 - px) / 255.0
    grid = np.full(px.shape, -1, dtype=np.int8)
    grid[occ > meta["occupied_thresh"]] = 100
    grid[occ < meta["free_thresh"]] = 0
    return grid[::-1], meta["origin"], meta["resolution"]


@pytest.fixture(scope="module")
def demo(fsg_cli, tmp_path_factory):
    out = tmp_path_factory.mktemp("occ") / "demo"
    subprocess.run(
        [fsg_cli, "demo", "--scenario", "corridor-people", "--out", str(out)],
        check=True,
        capture_output=True,
    )
    return out


def test_pgm_yaml_pair_loads_and_matches_the_segment_map(demo):
    grid, origin, res = load_map_server(demo / "map.yaml")
    assert res == pytest.approx(0.05)
    assert len(origin) == 3 and origin[2] == 0.0
    h, w = grid.shape
    assert w > 300 and h > 40
    # Only the three values; the pixels themselves only 0, 254, 205.
    px = np.unique(np.asarray(Image.open(demo / "map.pgm")))
    assert set(px.tolist()) <= {0, 205, 254}
    assert (grid == 100).sum() > 500 and (grid == 0).sum() > 10 * (grid == 100).sum()
    # Points along every map segment (every 2 cm) fall mostly in occupied cells (or the next
    # cell across the wall: an end point on a cell boundary).
    segs = json.loads((demo / "map.json").read_text())["segments"]
    near, total = 0, 0
    for s in segs:
        a, b = (np.array(p) for p in s["endpoints"])
        n = max(2, int(np.linalg.norm(b - a) / 0.02))
        for t in np.linspace(0.0, 1.0, n):
            p = a + t * (b - a)
            c = np.floor((p - np.array(origin[:2])) / res).astype(int)
            win = grid[max(c[1] - 1, 0) : c[1] + 2, max(c[0] - 1, 0) : c[0] + 2]
            total += 1
            near += int((win == 100).any())
    assert total > 1000
    assert near / total > 0.9, near / total


def test_occupancy_grid_from_python_agrees_with_the_cli(demo):
    run = fsgslam.run_scenario("corridor-people", seed=1, mode="hierarchical")
    data, origin, res = run.pipeline.occupancy_grid()
    assert data.dtype == np.int8 and data.ndim == 2
    assert set(np.unique(data).tolist()) <= {-1, 0, 100}
    assert res == pytest.approx(0.05)
    cli, cli_origin, _ = load_map_server(demo / "map.yaml")
    # Same cell lattice (both multiples of the cell size), compared where both overlap.
    dx, dy = (int(round((o - c) / res)) for o, c in zip(origin, cli_origin[:2]))
    assert dx >= -2 and dy >= -2
    ys, xs = np.nonzero(data == 100)
    cy, cx = ys + dy, xs + dx
    inside = (cy >= 0) & (cy < cli.shape[0]) & (cx >= 0) & (cx < cli.shape[1])
    agree = (cli[cy[inside], cx[inside]] == 100).mean()
    assert inside.mean() > 0.99 and agree > 0.9, (inside.mean(), agree)
    # An empty pipeline has an empty grid.
    empty = fsgslam.Pipeline()
    d, _, _ = empty.occupancy_grid()
    assert d.shape == (0, 0)


def test_map_topic_in_results_mcap_is_the_file_pair(demo):
    pytest.importorskip("rosbags", reason="rosbags is not installed")
    from rosbags.highlevel import AnyReader

    grids = []
    with AnyReader([demo / "results.mcap"]) as reader:
        for conn, _t, raw in reader.messages():
            if conn.topic == "/map":
                grids.append(reader.deserialize(raw, conn.msgtype))
    (g,) = grids
    assert g.header.frame_id == "map"
    data = np.asarray(g.data, dtype=np.int8).reshape(g.info.height, g.info.width)
    grid, origin, res = load_map_server(demo / "map.yaml")
    assert np.array_equal(data, grid)
    assert g.info.resolution == pytest.approx(res)
    assert (g.info.origin.position.x, g.info.origin.position.y) == pytest.approx(tuple(origin[:2]))
