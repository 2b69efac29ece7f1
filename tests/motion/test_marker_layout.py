"""The belt markers' layout (`MarkerRows`): rows of ids in sequence at a fixed spacing,
learnt from the markers decoded, predict where the hidden ones are."""

from __future__ import annotations

import numpy as np

from motionstereo.motion.marker_layout import MarkerRows

SIDE = np.array([[-13.0, -13.0], [13.0, -13.0], [13.0, 13.0], [-13.0, 13.0]])


def _quads(ids: list[int], *, first_id: int, u0: float, v: float, spacing: float
           ) -> dict[int, np.ndarray]:
    """``{id: quad}`` of a row whose id ``first_id`` lies at ``u0``, ``spacing`` px apart."""
    return {i: np.array([u0 + spacing * k, v]) + SIDE
            for k, i in enumerate(range(first_id, max(ids) + 1)) if i in ids}


def test_rows_predict_the_hidden_markers_also_where_a_strips_ids_start_again() -> None:
    # top row: ... 36, 37 then 0, 1, 2, 3 (a belt loop's strip of 38), 31 and 2 hidden;
    # bottom row: 64..67 with 66 hidden; the belt moved 12.5 px between the two frames
    rows = MarkerRows()
    top = {**_quads([30, 32, 33, 34, 35, 36, 37], first_id=30, u0=40.0, v=60.0, spacing=80.0),
           **_quads([0, 1, 3], first_id=0, u0=680.0, v=60.5, spacing=80.0)}
    bottom = _quads([64, 65, 67], first_id=64, u0=100.0, v=310.0, spacing=80.0)
    for shift in (0.0, 12.5):
        rows.learn({i: q + (shift, 0.0) for i, q in {**top, **bottom}.items()},
                   np.array([shift, 0.0]))
    hidden = rows.predict(np.array([25.0, 0.0]), set(top) | set(bottom))
    for i, (u, v) in {31: (40.0 + 80.0 + 25.0, 60.0), 2: (680.0 + 160.0 + 25.0, 60.5),
                      66: (100.0 + 160.0 + 25.0, 310.0)}.items():
        assert i in hidden, (i, sorted(hidden))
        np.testing.assert_allclose(hidden[i].mean(axis=0), (u, v), atol=0.01)
        np.testing.assert_allclose(hidden[i] - hidden[i].mean(axis=0), SIDE, atol=1e-9)
    # beyond a run's end where the next run lies (38, 39 would fall on 0, 1): none
    assert 38 not in hidden and 39 not in hidden


def test_markers_in_no_row_predict_nothing() -> None:
    rows = MarkerRows()
    scattered = {5: np.array([50.0, 40.0]) + SIDE, 17: np.array([300.0, 45.0]) + SIDE,
                 2: np.array([420.0, 60.0]) + SIDE, 9: np.array([90.0, 250.0]) + SIDE}
    rows.learn(scattered, np.zeros(2))
    assert rows.predict(np.zeros(2), set(scattered)) == {}


def test_a_belt_loop_bringing_the_markers_round_again_is_followed() -> None:
    """A 38-marker strip on a belt loop 3040 px long: after a loop ids 0..3 come into view
    again where they were, the summed position 3040 px on, so their belt coordinates are
    3040 px less. Averaged with their first pass they would lie 1520 px off and no row
    would fit; they start afresh."""
    rows = MarkerRows()
    first = _quads([0, 1, 2, 3], first_id=0, u0=100.0, v=60.0, spacing=80.0)
    rows.learn(first, np.zeros(2))
    for k in range(1, 62):  # the belt runs on (other rows, elsewhere, keep the clip going)
        rows.learn({}, np.array([50.0 * k, 0.0]))
    position = np.array([3040.0, 0.0])
    again = _quads([0, 1, 3], first_id=0, u0=100.0, v=60.0, spacing=80.0)
    rows.learn(again, position)
    hidden = rows.predict(position, set(again))
    assert 2 in hidden
    np.testing.assert_allclose(hidden[2].mean(axis=0), (100.0 + 160.0, 60.0), atol=0.01)


def test_an_id_is_placed_in_its_own_row_not_where_another_strip_starts_again() -> None:
    """Two strips: the top one's ids 0..33, the bottom one's 34..67, each starting again
    along the view (..., 31, 32, 33, 0, 1, ...; ..., 66, 67, 34, 35, ...). A light box hides
    32 at the top, a fish 65 and 66 at the bottom. Extrapolated two places down from 34,
    32 would land where 66 lies hidden and be drawn there (the `markers` preset at
    1280x720 with a fish across the bottom row: the top box read 147-160 mm for 80 before
    the layout, 114-118 with 32 put in the bottom row; 2026-12-22)."""
    rows = MarkerRows()
    top = {**_quads([29, 30, 31, 33], first_id=29, u0=40.0, v=60.0, spacing=80.0),
           **_quads([0, 1, 2, 3], first_id=0, u0=440.0, v=60.0, spacing=80.0)}
    bottom = {**_quads([62, 63, 64, 67], first_id=62, u0=40.0, v=310.0, spacing=80.0),
              **_quads([34, 35, 36, 37], first_id=34, u0=520.0, v=310.0, spacing=80.0)}
    rows.learn({**top, **bottom}, np.zeros(2))
    hidden = rows.predict(np.zeros(2), set(top) | set(bottom))
    np.testing.assert_allclose(hidden[32].mean(axis=0), (40.0 + 3 * 80.0, 60.0), atol=0.01)
    for i, u in ((65, 40.0 + 3 * 80.0), (66, 40.0 + 4 * 80.0)):
        np.testing.assert_allclose(hidden[i].mean(axis=0), (u, 310.0), atol=0.01)
    # nothing else is drawn between the bottom strip's runs
    between = [i for i, q in hidden.items()
               if abs(q.mean(axis=0)[1] - 310.0) < 1 and 300.0 < q.mean(axis=0)[0] < 500.0]
    assert sorted(between) == [66], between
