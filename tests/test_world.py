"""Worlds: the built-in paper world, JSON round trip and validation, random worlds, geometry."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from grr_env.geometry import (
    min_wall_distance,
    path_crosses_walls,
    point_segment_distance,
    polyline_length,
    round_corners,
    segments_intersect,
)
from grr_env.simulate import simulate
from grr_env.world import (
    WORLD_KEYS,
    World,
    available_worlds,
    load_world,
    random_world,
    walls_from_free_cells,
)


@pytest.fixture(scope="module")
def paper() -> World:
    return load_world("paper")


def _paper_dict() -> dict[str, Any]:
    return load_world("paper").to_dict()


# --- the paper world -------------------------------------------------------------------------
def test_paper_world_is_built_in(paper: World) -> None:
    assert "paper" in available_worlds()
    assert paper.name == "paper"
    assert paper.bounds == (0.0, 25.0, 0.0, 37.0)
    assert paper.size == (25.0, 37.0)
    assert paper.n_landmarks == 50
    assert set(paper.routes) == {"lap"}
    assert set(paper.points) == {"A", "B", "C"}
    np.testing.assert_array_equal(paper.start_pose("lap"), [10.0, 10.75, 0.0])
    assert "25 m x 37 m" in paper.description


def test_paper_landmarks_lie_in_the_corridors(paper: World) -> None:
    d = paper.wall_distance(paper.landmarks)
    assert d.min() >= 0.25 - 1e-9  # 0.25 m inside the walls
    assert d.max() <= 1.25 + 1e-9  # in a 2.5 m corridor, never deep inside a room
    # none inside the solid core or the closed rooms between the rings
    x, y = paper.landmarks.T
    core = (x > 10) & (x < 15) & (y > 12) & (y < 25)
    rooms = (
        (x > 2.5)
        & (x < 22.5)
        & (y > 2.5)
        & (y < 34.5)
        & ~((x > 7.5) & (x < 17.5) & (y > 9.5) & (y < 27.5))
        & ~((x > 11.25) & (x < 13.75) & (y < 9.5))
    )
    assert not core.any()
    assert not rooms.any()
    # distinct positions, spread along the corridors
    dist = np.hypot(*(paper.landmarks[:, None] - paper.landmarks[None]).transpose(2, 0, 1))
    assert dist[~np.eye(50, dtype=bool)].min() > 1.0


def test_paper_route_stays_in_corridor_centres(paper: World) -> None:
    wp = paper.route("lap")
    # the rounded corners keep 1.25 m (half the corridor) from every wall
    assert paper.wall_distance(wp).min() >= 1.25 - 1e-3
    assert np.hypot(*np.diff(wp, axis=0).T).max() <= 0.5 + 1e-9
    assert 170.0 < paper.route_length("lap") < 185.0
    # ends where it starts (A)
    np.testing.assert_allclose(wp[-1], paper.points["A"], atol=1e-9)


# --- round trip ------------------------------------------------------------------------------
def test_dict_round_trip(paper: World) -> None:
    again = World.from_dict(paper.to_dict())
    assert again == paper
    np.testing.assert_array_equal(again.walls, paper.walls)
    np.testing.assert_array_equal(again.landmarks, paper.landmarks)
    np.testing.assert_array_equal(again.route("lap"), paper.route("lap"))


def test_json_file_round_trip(paper: World, tmp_path: Path) -> None:
    path = tmp_path / "copy.json"
    paper.to_json(path)
    assert load_world(path) == paper
    assert load_world(str(path)) == paper
    assert load_world(paper) is paper


def test_global_start_pose_applies_to_every_route() -> None:
    d = _paper_dict()
    d["routes"]["back"] = d["routes"]["lap"][::-1]
    d["start_pose"] = [10.0, 10.75, 0.0]
    w = World.from_dict(d)
    np.testing.assert_array_equal(w.start_pose("back"), [10.0, 10.75, 0.0])


def test_start_pose_derived_from_waypoints() -> None:
    d = _paper_dict()
    del d["start_pose"]
    w = World.from_dict(d)
    wp = w.route("lap")
    assert w.start_pose("lap")[:2].tolist() == wp[0].tolist()
    assert w.start_pose("lap")[2] == pytest.approx(math.atan2(*(wp[1] - wp[0])[::-1]))


def test_arrays_are_read_only(paper: World) -> None:
    with pytest.raises(ValueError):
        paper.landmarks[0, 0] = 1.0
    with pytest.raises(ValueError):
        paper.walls[0, 0] = 1.0
    with pytest.raises(ValueError):
        paper.routes["lap"][0, 0] = 1.0


# --- validation ------------------------------------------------------------------------------
def _set(path: str, value: Any) -> dict[str, Any]:
    d = _paper_dict()
    keys = path.split(".")
    node = d
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return d


MALFORMED: list[tuple[str, Any, str]] = [
    (
        "walls",
        [[0, 0, 1, 1], [0, 0, 1, 2], [0, 0, 2, 2], [1, 2, 3]],
        r"walls\[3\]: expected 4 numbers",
    ),
    ("walls", [[0, 0, 1, "a"]], r"walls\[0\]: expected 4 numbers"),
    ("walls", [[1, 1, 1, 1]], r"walls\[0\]: zero-length"),
    ("walls", [[0, 0, 30, 0]], r"walls\[0\]: outside bounds"),
    ("walls", "none", r"walls: expected a list"),
    ("landmarks", [[1.0, float("nan")]], r"landmarks: NaN"),
    ("landmarks", [[1.0, float("inf")]], r"landmarks: infinite"),
    ("landmarks", [], r"landmarks: expected at least 1"),
    ("landmarks", [[1.0, 2.0, 3.0]], r"landmarks\[0\]: expected 2 numbers"),
    ("landmarks", [[1.0, 50.0]], r"landmarks\[0\]: outside bounds"),
    ("routes.lap", [[12.5, 1.25]], r"routes\.lap: fewer than 2 waypoints"),
    (
        "routes.lap",
        [[1.25, 1.25], [1.25, 35.75], [8.75, 26.25]],
        r"routes\.lap\[1\]->\[2\]: leg crosses walls",
    ),
    ("routes", {}, r"routes: expected an object with at least one route"),
    ("bounds", [0, 25, 0], r"bounds: expected 4 numbers"),
    ("bounds", [25, 0, 0, 37], r"bounds: need xmin < xmax"),
    ("name", "", r"name: expected a non-empty string"),
    ("start_pose", {"nope": [1, 1, 0]}, r"start_pose\.nope: no such route"),
    ("start_pose", [1, 1], r"start_pose: expected 3 numbers"),
    ("points", {"A": [1]}, r"points\.A: expected 2 numbers"),
    ("description", 3, r"description: expected a string"),
]


@pytest.mark.parametrize(("field", "value", "message"), MALFORMED)
def test_malformed_field_is_named(field: str, value: Any, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        World.from_dict(_set(field, value))


def test_malformed_file_error_names_file_and_field(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_set("landmarks", [[1.0, float("nan")]])))  # json writes NaN
    with pytest.raises(ValueError, match=r"bad\.json: landmarks: NaN"):
        load_world(path)


def test_unknown_and_missing_top_level_keys() -> None:
    d = _paper_dict()
    d["colour"] = "red"
    with pytest.raises(ValueError, match=r"unknown top-level key\(s\) 'colour'") as exc:
        World.from_dict(d)
    assert all(k in str(exc.value) for k in WORLD_KEYS)
    d = _paper_dict()
    del d["walls"]
    with pytest.raises(ValueError, match=r"walls: missing required field"):
        World.from_dict(d)
    with pytest.raises(ValueError, match=r"world: expected a JSON object"):
        World.from_dict([1, 2])


def test_bad_files_and_names(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown world 'nowhere'.*paper"):
        load_world("nowhere")
    with pytest.raises(FileNotFoundError):
        load_world(tmp_path / "missing.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"not valid JSON"):
        load_world(tmp_path / "junk.json")


def test_unknown_route_lists_valid_ones(paper: World) -> None:
    with pytest.raises(ValueError, match=r"unknown route 'loop'.*valid: lap"):
        paper.route("loop")


# --- random worlds ---------------------------------------------------------------------------
def test_random_world_is_seeded() -> None:
    a = random_world(np.random.default_rng(7))
    b = random_world(np.random.default_rng(7))
    c = random_world(np.random.default_rng(8))
    assert a == b
    assert a != c


@pytest.mark.parametrize("seed", range(6))
def test_random_world_is_valid_and_drivable(seed: int) -> None:
    w = random_world(np.random.default_rng(seed))
    assert World.from_dict(w.to_dict()) == w  # passes the strict validation
    assert 20 <= w.n_landmarks <= 50
    assert 15.0 <= w.size[0] <= 35.0 and 15.0 <= w.size[1] <= 35.0
    assert w.wall_distance(w.landmarks).min() >= 0.15
    # the follower drives the lap without collision, and sees every landmark on the way
    tr = simulate(w, seed=seed)
    assert tr.true_poses is not None
    assert tr.meta["collisions"] == 0
    assert set(np.unique(tr.obs[:, 0]).astype(int)) == set(range(w.n_landmarks))
    assert np.hypot(*(tr.true_poses[-1, :2] - tr.true_poses[0, :2])) < 1.0
    assert w.wall_distance(tr.true_poses[:, :2]).min() > 0.5


def test_random_world_parameters_are_checked() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(TypeError, match="Generator"):
        random_world(0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="size_range"):
        random_world(rng, size_range=(20.0, 10.0))
    with pytest.raises(ValueError, match="corridor_width_range"):
        random_world(rng, corridor_width_range=(3.0, 6.0))
    with pytest.raises(ValueError, match="n_landmarks_range"):
        random_world(rng, n_landmarks_range=(0, 5))


def test_walls_from_free_cells() -> None:
    one = walls_from_free_cells(np.ones((1, 1), dtype=bool), 2.0, origin=(1.0, 1.0))
    assert sorted(map(tuple, one.tolist())) == sorted(
        [(1.0, 1.0, 3.0, 1.0), (1.0, 3.0, 3.0, 3.0), (1.0, 1.0, 1.0, 3.0), (3.0, 1.0, 3.0, 3.0)]
    )
    # an L of three cells: 6 maximal segments, perimeter 8 cells
    free = np.array([[True, True], [True, False]])
    segs = walls_from_free_cells(free, 1.0)
    assert segs.shape == (6, 4)
    assert np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum() == pytest.approx(8.0)


# --- geometry --------------------------------------------------------------------------------
def _reference_intersect(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> bool:
    """Slow parametric test for segments in general position."""
    r, q, d = a1 - a0, b1 - b0, b0 - a0
    den = r[0] * q[1] - r[1] * q[0]
    t = (d[0] * q[1] - d[1] * q[0]) / den
    u = (d[0] * r[1] - d[1] * r[0]) / den
    return bool(0 <= t <= 1 and 0 <= u <= 1)


def test_segments_intersect_matches_reference() -> None:
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 10, (200, 4))
    b = rng.uniform(0, 10, (30, 4))
    got = segments_intersect(a[:, :2], a[:, 2:], b)
    assert got.shape == (200, 30)
    want = np.array([[_reference_intersect(s[:2], s[2:], w[:2], w[2:]) for w in b] for s in a])
    np.testing.assert_array_equal(got, want)
    assert 0 < got.mean() < 1


@pytest.mark.parametrize(
    ("seg", "wall", "hit"),
    [
        ((0, 0, 2, 0), (1, -1, 1, 1), True),  # crossing
        ((0, 0, 1, 0), (1, -1, 1, 1), True),  # endpoint touches
        ((0, 0, 0.99, 0), (1, -1, 1, 1), False),  # stops short
        ((0, 0, 2, 0), (1, 0, 3, 0), True),  # collinear overlap
        ((0, 0, 1, 0), (2, 0, 3, 0), False),  # collinear, disjoint
        ((0, 0, 2, 0), (0, 1, 2, 1), False),  # parallel
        ((1, 0, 1, 0), (0, 0, 2, 0), True),  # a point on the wall
        ((1, 0.5, 1, 0.5), (0, 0, 2, 0), False),  # a point off the wall
        ((0, 0, 2, 2), (2, 0, 1.01, 0.99), False),  # near miss
    ],
)
def test_segments_intersect_cases(seg: tuple, wall: tuple, hit: bool) -> None:
    s = np.asarray(seg, dtype=float)
    assert bool(segments_intersect(s[:2], s[2:], np.asarray(wall, float))[0, 0]) is hit
    assert bool(path_crosses_walls(s[:2], s[2:], np.asarray([wall], float))[0]) is hit


def test_point_segment_distance() -> None:
    walls = np.array([[0.0, 0.0, 2.0, 0.0], [3.0, 0.0, 3.0, 4.0]])
    d = point_segment_distance(np.array([[1.0, 1.0], [-1.0, 0.0], [3.0, 5.0]]), walls)
    np.testing.assert_allclose(d, [[1.0, 2.0], [1.0, 4.0], [math.hypot(1, 5), 1.0]])
    np.testing.assert_allclose(min_wall_distance([[1.0, 1.0]], walls), [1.0])
    assert np.isinf(min_wall_distance([[0.0, 0.0]], np.empty((0, 4))))[0]


def test_round_corners() -> None:
    corners = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    wp = round_corners(corners, 1.25, 0.5)
    np.testing.assert_allclose(wp[0], corners[0])
    np.testing.assert_allclose(wp[-1], corners[-1])
    assert np.hypot(*np.diff(wp, axis=0).T).max() <= 0.5 + 1e-9
    # the arc is centred on (8.75, 1.25): no waypoint cuts inside it
    arc = (wp[:, 0] > 8.75) & (wp[:, 1] < 1.25)
    np.testing.assert_allclose(np.hypot(wp[arc, 0] - 8.75, wp[arc, 1] - 1.25), 1.25)
    assert polyline_length(wp) < 20.0
    assert polyline_length(wp) == pytest.approx(20.0 - 2 * 1.25 + 1.25 * math.pi / 2, abs=0.02)
    with pytest.raises(ValueError, match="corners"):
        round_corners(corners[:1], 1.0)


def test_random_world_mirror_reverses_the_lap_and_keeps_the_default_stream() -> None:
    """``mirror_probability=1`` reflects the world left-right (landmarks, walls, lap, start
    heading ``pi - theta``), so the lap turns the other way round; ``0`` (default) draws no
    extra number, so the worlds are those of before the option; bad values are refused."""
    from grr_env.geometry import polyline_length

    for seed in range(4):
        a = random_world(np.random.default_rng(seed))
        again = random_world(np.random.default_rng(seed), mirror_probability=0.0)
        np.testing.assert_array_equal(a.landmarks, again.landmarks)
        b = random_world(np.random.default_rng(seed), mirror_probability=1.0)
        width = a.bounds[1]
        np.testing.assert_allclose(b.landmarks[:, 0], width - a.landmarks[:, 0])
        np.testing.assert_allclose(b.landmarks[:, 1], a.landmarks[:, 1])
        np.testing.assert_allclose(b.route("lap")[:, 0], width - a.route("lap")[:, 0])
        ta, tb = a.start_pose("lap")[2], b.start_pose("lap")[2]
        assert math.isclose(math.cos(tb), -math.cos(ta), abs_tol=1e-12)
        assert math.isclose(math.sin(tb), math.sin(ta), abs_tol=1e-12)
        # the signed area of the lap changes sign: the sense of rotation is reversed
        def area(r: np.ndarray) -> float:
            x, y = r[:, 0], r[:, 1]
            return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))

        assert np.sign(area(a.route("lap"))) == -np.sign(area(b.route("lap")))
        assert polyline_length(a.route("lap")) == pytest.approx(polyline_length(b.route("lap")))
        assert b.wall_distance(b.start_pose("lap")[None, :2])[0] > 0.5
    with pytest.raises(ValueError, match="mirror_probability"):
        random_world(np.random.default_rng(0), mirror_probability=1.5)
