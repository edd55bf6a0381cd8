"""The recordings ship with the project and are found without ../shared: the repository's
data/ by default, the folder SPRINGLINE_DATA names when it is set (and only that one)."""

from __future__ import annotations

from pathlib import Path

import pytest

from springline.engine.examples import (
    DataMissing,
    data_dir,
    find_data_dir,
    find_reference_dir,
    jaco_box_problem,
    recording,
)
from springline.engine.examples.data import ENV, RECORDINGS

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """No SPRINGLINE_DATA, and a current directory with no shared/data beside it."""
    monkeypatch.delenv(ENV, raising=False)
    cwd = tmp_path / "somewhere"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    return cwd


def test_the_repository_data_folder_is_found_first(elsewhere: Path) -> None:
    assert data_dir() == find_data_dir() == REPO / "data"
    for name in RECORDINGS:
        assert recording(name) == REPO / "data" / name
    assert (REPO / "data" / "README.md").is_file()


def test_springline_data_is_the_only_folder_read_when_set(
    elsewhere: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    own = elsewhere.parent / "own"
    own.mkdir()
    (own / "jaco_box_pushing.h5").write_bytes((REPO / "data" / "jaco_box_pushing.h5").read_bytes())
    monkeypatch.setenv(ENV, str(own))
    assert recording("jaco_box_pushing.h5") == own / "jaco_box_pushing.h5"
    assert len(jaco_box_problem().demonstrations[0].points) == 50
    # box2.h5 is not there: missing, not quietly taken from the repository
    with pytest.raises(DataMissing, match=r"box2\.h5") as err:
        recording("box2.h5")
    assert str(own) in str(err.value) and f"{ENV} is set" in str(err.value)
    assert find_data_dir() is None
    with pytest.raises(DataMissing):
        data_dir()


def test_reference_answers_are_not_in_the_repository(elsewhere: Path) -> None:
    assert not (REPO / "data" / "reference").exists()
    found = find_reference_dir()
    assert found is None or not found.is_relative_to(REPO)
