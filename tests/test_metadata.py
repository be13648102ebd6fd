"""Project metadata agrees with itself: LICENSE, pyproject.toml and CITATION.cff."""

import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _project():
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]


def _citation():
    yaml = pytest.importorskip("yaml")  # installed with dask; the check needs a YAML reader
    return yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))


def test_license_file_is_bsd3_and_declared():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("BSD 3-Clause License")
    assert "Copyright (c) 2026, the lcetaichi developers" in text
    assert "Neither the name of the copyright holder" in text  # clause 3
    project = _project()
    assert project["license"] == "BSD-3-Clause"
    assert project["license-files"] == ["LICENSE"]


def test_citation_matches_pyproject():
    cff, project = _citation(), _project()
    assert cff["cff-version"] == "1.2.0"
    assert cff["title"] == project["name"]
    # the version lives in lcetaichi/version.py alone; pyproject.toml reads it from there
    assert project["dynamic"] == ["version"] and "version" not in project
    from lcetaichi.version import __version__
    assert cff["version"] == __version__, "bump CITATION.cff with the package version"
    assert cff["abstract"] == project["description"]
    assert cff["license"] == project["license"]
    assert cff["authors"] and cff["message"]


def test_citation_references_the_paper():
    paper = _citation()["references"][0]
    assert paper["type"] == "article"
    assert [a["family-names"] for a in paper["authors"]] == ["Waters", "Balazs"]
    assert (paper["journal"], paper["year"], paper["volume"], paper["start"]) == (
        "Soft Matter", 2024, 20, 3256)
    assert "snap-through" in paper["title"]
